"""Training curves from ``progress.csv``: the scalars ``survive train`` also sends to TensorBoard."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from survive.logger import EPISODE_FIELDS

PANELS = (
    ("length", "episode length (steps)", "linear"),
    ("failures", "failures (episodes the failure rule counts, cumulative)", "linear"),
    ("danger_loss", "danger-model loss", "log"),
    ("transition_loss", "transition-model loss", "log"),
    ("epsilon", "exploration epsilon", "linear"),
    ("wall_s", "training time (s)", "linear"),
)
"""(column, axis title, y scale) per panel; x is always the column ``timesteps``."""


def read_progress(path: str | Path) -> dict[str, np.ndarray]:
    """``progress.csv`` (or a run folder holding it) -> column -> (episodes,) float, NaN where empty."""
    path = Path(path)
    if path.is_dir():
        path = path / "progress.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no training log here (survive train --out RUN writes RUN/progress.csv)")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    missing = [k for k in ("timesteps", "length") if rows and k not in rows[0]]
    if missing:
        raise ValueError(f"{path}: not a survive training log, it lacks the columns {missing}")
    columns = rows[0].keys() if rows else EPISODE_FIELDS
    return {k: np.array([float(r[k]) if r.get(k) not in ("", None) else np.nan for r in rows]) for k in columns}


def plot_training_curves(runs: str | Path | Sequence[str | Path], window: int | None = None) -> Any:
    """One panel per logged scalar against environment steps, one line per run.

    Args:
        runs: run folders (or progress.csv files); several are overlaid, labelled by folder name.
        window: episodes in the centred moving average drawn over each noisy curve (1 draws the raw values
            only); None: a fifth of the run's episodes, at most 20 (a 12-episode run gets 2, not a
            20-episode mean that lags the whole run).

    Returns:
        the matplotlib figure.
    """
    from survive.plots.figure import pyplot

    plt = pyplot()
    if window is not None and window < 1:
        raise ValueError(f"window must be >= 1 episode, got {window}")
    paths = [Path(runs)] if isinstance(runs, str | Path) else [Path(r) for r in runs]
    if not paths:
        raise ValueError("give at least one run folder")
    logs = [read_progress(p) for p in paths]
    if not any(len(log["timesteps"]) for log in logs):
        raise ValueError(f"{', '.join(map(str, paths))}: the training log has no episodes yet")
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5), layout="constrained")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (path, log) in enumerate(zip(paths, logs)):
        name, color = _run_name(path), colors[k % len(colors)]
        x = log["timesteps"]
        width = window if window is not None else auto_window(len(x))
        for ax, (column, _, yscale) in zip(axes.flat, PANELS):
            y = log.get(column)
            if y is None or not np.isfinite(y).any():
                continue
            smooth = column in ("length", "danger_loss", "transition_loss") and width > 1
            ax.plot(x, y, color=color, alpha=0.3 if smooth else 1.0, linewidth=0.8,
                    label=None if smooth else name)  # fmt: skip
            if smooth:
                ax.plot(x, moving_average(y, width), color=color, linewidth=1.8, label=f"{name} ({width}-ep mean)")
            if yscale == "log" and np.nanmin(y) > 0:
                ax.set_yscale("log")
    for ax, (_, title, _) in zip(axes.flat, PANELS):
        ax.set_title(title)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
        if ax.has_data():
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "not logged yet", ha="center", va="center", transform=ax.transAxes, color="gray")
    fig.suptitle("Survive training curves", fontsize=13)
    return fig


def auto_window(episodes: int) -> int:
    """The default moving-average width: a fifth of the episodes, between 1 and 20."""
    return max(1, min(20, episodes // 5))


def moving_average(y: np.ndarray, window: int) -> np.ndarray:
    """Centred mean of the ``window`` finite values around each point (fewer at the ends), NaN-aware.

    Centred rather than trailing, so a curve that rises is not drawn ``window / 2`` episodes late.
    """
    finite = np.isfinite(y)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, y, 0.0))])
    counts = np.concatenate([[0], np.cumsum(finite)])
    index = np.arange(len(y))
    low = np.clip(index - window // 2, 0, len(y))
    high = np.clip(index + (window - 1) // 2 + 1, 0, len(y))
    total, count = sums[high] - sums[low], counts[high] - counts[low]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _run_name(path: Path) -> str:
    return path.parent.name if path.name == "progress.csv" else path.name
