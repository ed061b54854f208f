"""``survive report``: the figures and the table of a comparison's results folder.

Writes, beside the results: ``learning_curves.png`` and ``.svg`` (IQM of the greedy evaluation return
across seeds with 95% bootstrap bands, and the training-episode return), ``sample_efficiency.png``
(steps-to-solve per algorithm, unsolved runs shown at their budget) and ``report.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from survive.compare.results import ResultsDir
from survive.compare.stats import (
    Estimate,
    curve_matrix,
    interval_estimates,
    probability_fewer_steps,
    steps_to_solve,
)
from survive.compare.versions import REPORT_PACKAGES, versions
from survive.plots.figure import pyplot

OURS = "survive"
COLORS = {"survive": "#d62728", "ppo": "#1f77b4", "dqn": "#2ca02c", "a2c": "#9467bd", "trpo": "#ff7f0e"}


@dataclass
class AlgoSummary:
    """What the report says about one algorithm."""

    algo: str
    runs: list[dict[str, Any]]  # finished without error
    failed: list[dict[str, Any]]
    steps: np.ndarray  # steps-to-solve per finished run, inf when unsolved
    budget: int

    @property
    def solved(self) -> int:
        return int(np.isfinite(self.steps).sum())

    def steps_at_budget(self) -> np.ndarray:
        """Steps-to-solve with unsolved runs counted at the budget (a lower bound for them)."""
        return np.where(np.isfinite(self.steps), self.steps, self.budget)


def threshold_for(env_id: str, given: float | None) -> float:
    """The return that counts as solved: ``given``, else the env's registered reward threshold."""
    if given is not None:
        return given
    import gymnasium as gym

    threshold = gym.spec(env_id).reward_threshold
    if threshold is None:
        raise ValueError(f"{env_id} has no reward_threshold; pass --threshold")
    return float(threshold)


def summarize(results: ResultsDir, threshold: float) -> dict[str, AlgoSummary]:
    """Per algorithm (in the order of the comparison's --algos), its runs and steps-to-solve."""
    manifest = results.manifest() or {}
    all_runs = results.runs()
    order = list(dict.fromkeys([*manifest.get("algos", []), *(run["algo"] for run in all_runs)]))
    summaries = {}
    for algo in order:
        runs = [run for run in all_runs if run["algo"] == algo]
        if not runs:
            continue
        done = [run for run in runs if run["status"] == "ok"]
        steps = np.array([steps_to_solve(run["points"], threshold) for run in done], dtype=float)
        summaries[algo] = AlgoSummary(algo, done, [r for r in runs if r["status"] != "ok"], steps, runs[0]["budget"])
    return summaries


def make_report(path: str | Path, x_scale: str = "log", reps: int = 2_000, threshold: float | None = None) -> Path:
    """Write the figures and ``report.md`` into the results folder ``path``; returns report.md's path."""
    results = ResultsDir(path)
    manifest = results.manifest()
    if manifest is None:
        raise FileNotFoundError(f"{results.path}: no comparison there (no compare.json); run survive compare first")
    if x_scale not in ("log", "linear"):
        raise ValueError(f"--x-scale must be 'log' or 'linear', got {x_scale!r}")
    solve_at = threshold_for(manifest["env"], threshold)
    summaries = summarize(results, solve_at)
    if not any(s.runs for s in summaries.values()):
        raise ValueError(f"{results.path}: no run has finished yet, so there is nothing to report")
    _plot_curves(summaries, manifest["env"], solve_at, x_scale, reps, results.path)
    _plot_sample_efficiency(summaries, manifest["env"], solve_at, reps, results.path)
    report = results.path / "report.md"
    report.write_text(_markdown(summaries, manifest, solve_at, reps))
    return report


def _plain_steps(ax: Any) -> None:
    """Step counts as 2,500 rather than 2.5x10^3, on linear and log axes alike."""
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda value, _: f"{value:,.0f}")
    ax.xaxis.set_major_formatter(plain)
    ax.xaxis.set_minor_formatter(FuncFormatter(lambda value, _: f"{value:,.0f}" if str(int(value))[0] in "25" else ""))


def _color(algo: str, index: int) -> str:
    return COLORS.get(algo, f"C{index % 10}")


def _plot_curves(summaries: dict[str, AlgoSummary], env: str, solve_at: float, x_scale: str, reps: int, out: Path):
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
        fig.savefig(out / f"learning_curves.{suffix}", dpi=130)
    plt.close(fig)


def _plot_sample_efficiency(summaries: dict[str, AlgoSummary], env: str, solve_at: float, reps: int, out: Path):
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


def _fmt(estimate: Estimate, lower_bound: bool = False, digits: int = 0) -> str:
    if not math.isfinite(estimate.value):
        return "n/a"
    mark = "≥ " if lower_bound else ""
    return f"{mark}{estimate.value:,.{digits}f} [{estimate.low:,.{digits}f}, {estimate.high:,.{digits}f}]"


def _markdown(summaries: dict[str, AlgoSummary], manifest: dict[str, Any], solve_at: float, reps: int) -> str:
    env = manifest["env"]
    lines = [
        f"# {env}: {', '.join(summaries)}",
        "",
        f"Solved: the first evaluation whose mean greedy return over {manifest['eval_episodes']} episodes reaches "
        f"{solve_at:g}. Steps-to-solve of unsolved runs count at their budget, so with any unsolved run the "
        "median and IQM are lower bounds (≥). Intervals: 95% stratified-bootstrap CIs over runs "
        f"(rliable, {reps} resamples). Final return: IQM of the last evaluation's mean return.",
        "",
        "| algorithm | runs | solved | median steps-to-solve | IQM steps-to-solve | final return"
        " | wall-clock per run |",
        "|---|---|---|---|---|---|---|",
    ]
    for algo, s in summaries.items():
        runs = f"{len(s.runs)}" + (f" (+{len(s.failed)} failed)" if s.failed else "")
        if not s.runs:
            lines.append(f"| {algo} | {runs} | – | – | – | – | – |")
            continue
        steps, unsolved = s.steps_at_budget()[:, None], s.solved < len(s.runs)
        median = interval_estimates(steps, "median", reps)[0]
        iqm = interval_estimates(steps, "iqm", reps)[0]
        final = interval_estimates(np.array([[r["points"][-1]["eval_return_mean"]] for r in s.runs]), "iqm", reps)[0]
        wall = np.median([r["wall_s"] for r in s.runs])
        lines.append(
            f"| {algo} | {runs} | {s.solved}/{len(s.runs)} ({s.solved / len(s.runs):.0%}) | {_fmt(median, unsolved)}"
            f" | {_fmt(iqm, unsolved)} | {_fmt(final, digits=1)} | {wall:,.0f} s (median; budget {s.budget:,}) |"
        )
    ours = summaries.get(OURS)
    if ours is not None and ours.runs and len(summaries) > 1:
        lines += [
            "",
            "## Probability that Survive needs fewer steps to solve",
            "",
            "P(a Survive run solves in fewer steps than a run of the baseline); ties count half; an unsolved run "
            "needs more steps than any solved one and ties with other unsolved runs (no budget is assumed "
            "for it). 0.5 means no difference.",
            "",
            "| baseline | P(Survive fewer steps) [95% CI] |",
            "|---|---|",
        ]
        for algo, s in summaries.items():
            if algo != OURS and s.runs:
                p = probability_fewer_steps(ours.steps, s.steps, reps)
                lines.append(f"| {algo} | {p.value:.2f} [{p.low:.2f}, {p.high:.2f}] |")
    failed = [run for s in summaries.values() for run in s.failed]
    if failed:
        lines += ["", "## Failed runs (rerun the same command to retry them)", ""]
        lines += [f"- `{run['name']}`: {run['error']}" for run in failed]
    lines += ["", "## How it was made", "", "```"]
    lines += manifest.get("commands", [])
    lines += ["```", "", f"Settings: `{_settings(manifest)}`", ""]
    if manifest.get("stop_at_return") is not None:  # then "final" return and wall-clock are those at solving
        lines += [
            f"Every run stopped at its first evaluation reaching {manifest['stop_at_return']:g} "
            "(`--stop-when-solved`): its final return and wall-clock are those at that point.",
            "",
        ]
    lines += ["Versions:", ""]
    seen = {tuple(sorted(run.get("versions", {}).items())) for s in summaries.values() for run in s.runs}
    lines += [f"- {', '.join(f'{k} {v}' for k, v in found)}" for found in sorted(seen)]
    report_versions = versions(REPORT_PACKAGES, python=False)
    lines += [f"- report: {', '.join(f'{k} {v}' for k, v in report_versions.items())}", ""]
    return "\n".join(lines)


def _settings(manifest: dict[str, Any]) -> str:
    keys = ("env", "budget", "eval_every", "eval_episodes", "eval_stateless", "eval_seed_offset", "backend")
    return ", ".join(f"{k}={manifest.get(k)}" for k in keys if k in manifest)
