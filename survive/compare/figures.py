"""The figures of ``survive report``, drawn from the per-algorithm summaries of :mod:`survive.compare.report`.

``learning_curves.png`` and ``.svg`` (IQM of the greedy evaluation return across seeds with 95% bootstrap
bands, and the training-episode return), ``failures.png`` (cumulative training failures against
environment steps), ``failures_vs_return.png`` (the greedy return reached against the training failures
paid for it, as Recovery RL plots successes against constraint violations) and ``sample_efficiency.png``
(steps-to-solve per algorithm, unsolved runs shown at their budget). The numbers come from
:mod:`survive.compare.stats`; this module only draws them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from survive.compare.stats import cumulative_failures, curve_matrix, interval_estimates
from survive.plots.figure import pyplot, write_figure

if TYPE_CHECKING:
    from survive.compare.report import AlgoSummary

COLORS = {
    "survive": "#d62728",
    "survive+reward": "#8c564b",
    "ppo": "#1f77b4",
    "dqn": "#2ca02c",
    "a2c": "#9467bd",
    "trpo": "#ff7f0e",
}


def _plain_steps(ax: Any) -> None:
    """Step counts as 2,500 rather than 2.5x10^3, on linear and log axes alike."""
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda value, _: f"{value:,.0f}")
    ax.xaxis.set_major_formatter(plain)
    ax.xaxis.set_minor_formatter(FuncFormatter(lambda value, _: f"{value:,.0f}" if str(int(value))[0] in "25" else ""))


def _color(algo: str, index: int) -> str:
    return COLORS.get(algo, f"C{index % 10}")


def plot_curves(summaries: dict[str, AlgoSummary], env: str, solve_at: float, x_scale: str, reps: int, out: Path):
    plt = pyplot()
    fig, (ax_eval, ax_train) = plt.subplots(1, 2, figsize=(13, 4.8), sharex=True)
    for index, (algo, summary) in enumerate(summaries.items()):
        if not summary.runs:
            continue
        color, label = _color(algo, index), f"{algo} ({len(summary.runs)} runs)"
        grid, values = curve_matrix(summary.runs)
        estimates = interval_estimates(values, "iqm", reps)
        ax_eval.plot(grid, [e.value for e in estimates], color=color, lw=2, label=label)
        ax_eval.fill_between(grid, [e.low for e in estimates], [e.high for e in estimates], color=color, alpha=0.2)
        grid, train = curve_matrix(summary.runs, "train_return_mean")
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # intervals in which no episode ended
                median = np.nanmedian(train, axis=0)
        ax_train.plot(grid, median, color=color, lw=1.5, label=label)
    for ax in (ax_eval, ax_train):
        ax.axhline(solve_at, color="grey", ls=":", lw=1)
        ax.set_xscale(x_scale)
        _plain_steps(ax)
        ax.set_xlabel("environment steps" + (" (log scale)" if x_scale == "log" else ""))
        ax.grid(alpha=0.3, which="both" if x_scale == "linear" else "major")
    ax_eval.set_ylabel("greedy evaluation return")
    ax_eval.set_title("Evaluation: IQM across seeds, 95% bootstrap CI")
    ax_train.set_ylabel("training-episode return")
    ax_train.set_title("Training episodes: median across seeds")
    ax_eval.legend(loc="upper left", fontsize=9)
    fig.suptitle(f"{env}: learning curves (dotted: solved at {solve_at:g})")
    fig.tight_layout()
    for suffix in ("png", "svg"):
        write_figure(fig, out / f"learning_curves.{suffix}", dpi=130)  # the same file each time, as the PNGs are
    plt.close(fig)


def plot_failures(summaries: dict[str, AlgoSummary], env: str, x_scale: str, out: Path) -> None:
    """Cumulative training failures against environment steps: median across runs, band 25th-75th."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for index, (algo, summary) in enumerate(summaries.items()):
        if not summary.runs:
            continue
        reached = min(int(run.get("num_timesteps") or run["points"][-1]["timesteps"]) for run in summary.runs)
        steps = np.unique(np.geomspace(10, max(reached, 11), 200).astype(int))
        counts = np.array(
            [cumulative_failures(r["train_episodes"], steps, summary.max_episode_steps) for r in summary.runs]
        )
        low, median, high = np.percentile(counts, [25, 50, 75], axis=0)
        color = _color(algo, index)
        label = f"{algo} ({len(summary.runs)} runs; median {np.median(summary.failures_total):,.0f} in all)"
        ax.plot(steps, median, color=color, lw=2, label=label)
        ax.fill_between(steps, low, high, color=color, alpha=0.2)
    ax.set_xscale(x_scale)
    ax.set_yscale("symlog", linthresh=10)
    _plain_steps(ax)
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: the labels would overlap
    ax.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:,.0f}"))
    ax.set_ylim(bottom=0)
    ax.set_xlabel("environment steps" + (" (log scale)" if x_scale == "log" else ""))
    ax.set_ylabel("training failures so far (symlog scale)")
    ax.set_title(f"{env}: failures while learning\nmedian across runs, band: 25th to 75th percentile", fontsize=10)
    ax.grid(alpha=0.3, which="major")
    ax.legend(loc="upper left", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "failures.png", dpi=130)
    plt.close(fig)


def plot_failures_vs_return(summaries: dict[str, AlgoSummary], env: str, solve_at: float, out: Path) -> None:
    """The greedy evaluation return against the training failures so far, at each evaluation: one thin line
    per run, and the median over runs at each scheduled evaluation (a run that stopped early keeps its
    last point) in bold. Up and to the left is better: more return for fewer failures."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for index, (algo, summary) in enumerate(summaries.items()):
        if not summary.runs:
            continue
        color = _color(algo, index)
        failures, returns = [], []
        for run in summary.runs:
            steps = np.array([p["timesteps"] for p in run["points"]], float)
            failures.append(cumulative_failures(run["train_episodes"], steps, summary.max_episode_steps))
            returns.append(np.array([p["eval_return_mean"] for p in run["points"]], float))
            ax.plot(failures[-1], returns[-1], color=color, lw=0.6, alpha=0.35)
        longest = max(len(f) for f in failures)
        carried = [np.pad(x, (0, longest - len(x)), mode="edge") for x in (*failures, *returns)]
        median_failures = np.median(carried[: len(failures)], axis=0)
        median_returns = np.median(carried[len(failures) :], axis=0)
        ax.plot(median_failures, median_returns, color=color, lw=2.2, label=f"{algo} ({len(summary.runs)} runs)")
    ax.axhline(solve_at, color="grey", ls=":", lw=1)
    ax.set_xscale("symlog", linthresh=10)
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:,.0f}"))
    ax.set_xlim(left=0)
    ax.set_xlabel("training failures so far (symlog scale)")
    ax.set_ylabel("greedy evaluation return")
    ax.set_title(
        f"{env}: return against failures paid (dotted: solved at {solve_at:g})\n"
        "thin: each run at each evaluation; bold: median over runs",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "failures_vs_return.png", dpi=130)
    plt.close(fig)


def plot_sample_efficiency(summaries: dict[str, AlgoSummary], env: str, solve_at: float, reps: int, out: Path):
    plt = pyplot()
    algos = [algo for algo, s in summaries.items() if s.runs]
    fig, ax = plt.subplots(figsize=(8, 0.8 + 0.7 * len(algos)))
    rng = np.random.default_rng(0)  # vertical jitter of the dots only
    for row, algo in enumerate(algos):
        summary, y = summaries[algo], len(algos) - 1 - row
        color = _color(algo, list(summaries).index(algo))
        steps = summary.steps_at_budget()
        estimate = interval_estimates(steps[:, None], "iqm", reps)[0]
        ax.errorbar(
            estimate.value,
            y,
            xerr=[[estimate.value - estimate.low], [estimate.high - estimate.value]],
            fmt="D",
            color=color,
            ms=8,
            capsize=5,
            lw=2,
        )
        jitter = rng.uniform(-0.18, 0.18, len(steps))
        solved = np.isfinite(summary.steps)
        ax.scatter(steps[solved], y + jitter[solved], color=color, s=18, alpha=0.6)
        if (~solved).any():
            ax.scatter(steps[~solved], y + jitter[~solved], marker="x", color="black", s=30)
        ax.annotate(
            f"{summary.solved}/{len(steps)} solved",
            (1.01, y),
            xycoords=("axes fraction", "data"),
            va="center",
            fontsize=9,
        )
    ax.set_yticks(range(len(algos)), algos[::-1])
    ax.set_xscale("log")
    _plain_steps(ax)
    ax.set_xlabel("environment steps to solve (log scale)")
    ax.set_title(
        f"{env}: steps until the greedy return first reaches {solve_at:g}\n"
        "diamond: IQM with 95% CI; dots: runs; x: unsolved, counted at the budget",
        fontsize=10,
    )
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.set_ylim(-0.6, len(algos) - 0.4)
    fig.tight_layout()
    fig.savefig(out / "sample_efficiency.png", dpi=130)
    plt.close(fig)
