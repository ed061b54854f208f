"""``survive report``: the figures and the table of a comparison's results folder.

Writes, beside the results, the figures of :mod:`survive.compare.figures` and ``report.md``, which leads
with failures while learning: the measure of the safe-RL field (Safety Gym's cumulative cost) and the
point of learning to survive. This module computes every number the report gives.

A failure is a training episode that ended by termination (not by a time limit), counted per env for
vectorized learners. The same folder gives the same report, byte for byte.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from survive.compare.algos import SHIELDED
from survive.compare.figures import plot_curves, plot_failures, plot_failures_vs_return, plot_sample_efficiency
from survive.compare.recorder import DECIDED_KEYS
from survive.compare.results import ResultsDir
from survive.compare.schedule import AUTO, FIRST_POINT, RELATIVE_SPACING
from survive.compare.stats import (
    UNSOLVED,
    Estimate,
    failures_before,
    interval_estimates,
    probability_fewer,
    stable_steps_to_solve,
    steps_to_solve,
    train_s_at,
)
from survive.compare.summary import AlgoSummary
from survive.compare.versions import REPORT_PACKAGES, versions

OURS = "survive"


def threshold_for(env_id: str, given: float | None) -> float:
    """The return that counts as solved: ``given``, else the env's registered reward threshold."""
    if given is not None:
        return given
    from survive.envs import env_spec, file_env_id, untrusted_module_message

    registered = file_env_id(env_id)  # the id may come from a results folder's manifest
    if registered is None:
        raise ValueError(f"{untrusted_module_message(env_id)}, or pass --threshold")
    threshold = env_spec(registered).reward_threshold
    if threshold is None:
        raise ValueError(f"{env_id} has no reward_threshold; pass --threshold")
    return float(threshold)


def _shield_lines(summaries: dict[str, AlgoSummary]) -> list[str]:
    """The share of their training actions the shield replaced, for the baselines trained through it: fewer
    failures bought by replacing most of what a learner proposes is another result than by replacing few."""
    rows = []
    for algo, s in summaries.items():
        shielded = [run["shield"] for run in s.runs if run.get("shield")]
        if not shielded:
            continue
        shares = [100 * r["interventions"] / max(1, r["steps"]) for r in shielded]
        replaced = int(np.median([r["interventions"] for r in shielded]))
        lines = f"{np.median(shares):.1f}% ({min(shares):.1f}-{max(shares):.1f}%)"
        rows.append(f"| {algo} | {len(shielded)} | {lines} | {replaced:,} |")
    if not rows:
        return []
    return [
        "",
        "Actions the shield replaced while the baselines learned through it (the share of their training steps; "
        "a run recorded before survive kept this has none):",
        "",
        "| algorithm | runs | actions replaced: median share (range) | actions replaced: median count |",
        "|---|---|---|---|",
        *rows,
    ]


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
        limit = _time_limit(manifest["env"]) if "env" in manifest else None
        steps = np.array([steps_to_solve(run["points"], threshold) for run in done], dtype=float)
        stable = np.array([stable_steps_to_solve(run["points"], threshold) for run in done], dtype=float)
        to_solve = [
            float(failures_before(run["train_episodes"], at, limit)) if np.isfinite(at) else UNSOLVED
            for run, at in zip(done, steps)
        ]
        total = [float(failures_before(run["train_episodes"], float("inf"), limit)) for run in done]
        seconds = [train_s_at(run["points"], at) for run, at in zip(done, steps)]
        summaries[algo] = AlgoSummary(
            algo,
            done,
            [r for r in runs if r["status"] != "ok"],
            steps,
            int(next((run["budget"] for run in runs if "budget" in run), manifest.get("budget", 0))),
            stable,
            np.array(to_solve, dtype=float),
            np.array(total, dtype=float),
            np.array(seconds, dtype=float),
            limit,
        )
    return summaries


def _time_limit(env_id: str) -> int | None:
    """The env's registered time limit: what tells a failure from a cut in runs recorded before the flag."""
    import gymnasium as gym

    from survive.envs import env_spec, file_env_id

    registered = file_env_id(env_id)  # read from the manifest: no module imported on its word
    if registered is None:
        return None
    try:
        return env_spec(registered).max_episode_steps
    except gym.error.Error:
        return None


def make_report(path: str | Path, x_scale: str = "log", reps: int = 2_000, threshold: float | None = None) -> Path:
    """Write the figures and ``report.md`` into the results folder ``path``; returns report.md's path."""
    results = ResultsDir(path)
    manifest = results.manifest()
    if manifest is None:
        raise FileNotFoundError(f"{results.path}: no comparison there (no compare.json); run survive compare first")
    if x_scale not in ("log", "linear"):
        raise ValueError(f"--x-scale must be 'log' or 'linear', got {x_scale!r}")
    # a comparison that stopped its runs at a return is judged by it unless told otherwise
    given = threshold
    for setting in ("stop_at_return", "decide_at"):  # the return the runs stopped at, else the one evaluations did
        given = manifest.get(setting) if given is None else given
    solve_at = threshold_for(manifest["env"], given)
    decided_at = manifest.get("decide_at")
    if decided_at is not None and solve_at < decided_at:  # a bound below decide_at may still pass solve_at
        raise ValueError(
            f"{results.path}'s evaluations stopped once they could not reach {decided_at:g} (--decide-early), so "
            f"they cannot be judged against a lower threshold {solve_at:g}: report at {decided_at:g} or above"
        )
    summaries = summarize(results, solve_at)
    if not any(s.runs for s in summaries.values()):
        raise ValueError(f"{results.path}: no run has finished yet, so there is nothing to report")
    plot_curves(summaries, manifest["env"], solve_at, x_scale, reps, results.path)
    plot_sample_efficiency(summaries, manifest["env"], solve_at, reps, results.path)
    plot_failures(summaries, manifest["env"], x_scale, results.path)
    plot_failures_vs_return(summaries, manifest["env"], solve_at, results.path)
    report = results.path / "report.md"
    report.write_text(_markdown(summaries, manifest, solve_at, reps))
    return report


def _fmt(estimate: Estimate, lower_bound: bool = False, digits: int = 0) -> str:
    if not math.isfinite(estimate.value):
        return "n/a"
    mark = "≥ " if lower_bound else ""
    return f"{mark}{estimate.value:,.{digits}f} [{estimate.low:,.{digits}f}, {estimate.high:,.{digits}f}]"


def _config_source_words(manifest: dict[str, Any]) -> str:
    """Where Survive's config came from, in a sentence (folders from before the zoo did not record it)."""
    source = manifest.get("survive_config_source")
    if source is None:
        return "Survive's config: as the settings above say (this folder does not record where it came from)."
    if source.get("kind") == "zoo":
        fields = ", ".join(f"`{key}={value!r}`" for key, value in source["fields"].items())
        words = f"Survive's config: the zoo's entry for {source['env_id']} (`{source['file']}`): {fields}"
    else:
        words = f"Survive's config: the {source.get('kind', 'library default')}"
    options = source.get("options")
    return words + (f", then `--survive-config`'s {', '.join(options)}." if options else ".")


def _markdown(summaries: dict[str, AlgoSummary], manifest: dict[str, Any], solve_at: float, reps: int) -> str:
    env, stopped = manifest["env"], manifest.get("stop_at_return") is not None
    ready = {algo: s for algo, s in summaries.items() if s.runs}
    lines = [
        f"# {env}: {', '.join(summaries)}",
        "",
        f"Solved: the first evaluation whose mean greedy return over {manifest['eval_episodes']} episodes reaches "
        f"{solve_at:g}. {_schedule_words(manifest)} A failure is a training episode that ended by termination, "
        "not by the time limit (per env for vectorized learners). Unsolved runs count at their budget (steps, "
        "seconds) or over their whole run (failures), so with any unsolved run the median and IQM are lower "
        f"bounds (≥). Intervals: 95% stratified-bootstrap CIs over runs (rliable, {reps} resamples, seeded: "
        "the same folder gives the same report). Failures in the whole run are Safety Gym's cumulative cost "
        "(a failure costs 1), and the cost rate is its rate per environment step (given per 1,000 steps), "
        "the median over runs; "
        "`failures_vs_return.png` plots the return reached against the failures paid, as Recovery RL plots "
        "successes against constraint violations.",
        "",
        "## Failures while learning",
        "",
        "| algorithm | runs | solved | failures before solving: median | IQM | failures in the whole run: median"
        " | cost rate: failures per 1,000 steps |",
        "|---|---|---|---|---|---|---|",
    ]
    for algo, s in summaries.items():
        runs = f"{len(s.runs)}" + (f" (+{len(s.failed)} failed)" if s.failed else "")
        if not s.runs:
            lines.append(f"| {algo} | {runs} | – | – | – | – | – |")
            continue
        unsolved = s.solved < len(s.runs)
        before = s.failures_at_budget()[:, None]
        steps_run = np.array([run.get("num_timesteps") or run["points"][-1]["timesteps"] for run in s.runs], float)
        rate = np.median(s.failures_total / steps_run * 1000)
        median, iqm = (interval_estimates(before, statistic, reps)[0] for statistic in ("median", "iqm"))
        total = interval_estimates(s.failures_total[:, None], "median", reps)[0]
        lines.append(
            f"| {algo} | {runs} | {s.solved}/{len(s.runs)} | {_fmt(median, unsolved, 1)} | {_fmt(iqm, unsolved, 1)}"
            f" | {_fmt(total, digits=1)} | {rate:.2f} |"
        )
    lines += _shield_lines(summaries)
    lines += [
        "",
        "## Steps and time to solve",
        "",
        "| algorithm | median steps-to-solve | IQM steps-to-solve | stable: solved, median | final return"
        " | training time to solve (median) | wall-clock per run |",
        "|---|---|---|---|---|---|---|",
    ]
    for algo, s in ready.items():
        steps, unsolved = s.steps_at_budget()[:, None], s.solved < len(s.runs)
        median = interval_estimates(steps, "median", reps)[0]
        iqm = interval_estimates(steps, "iqm", reps)[0]
        if stopped:
            stable = "n/a (runs stopped at solving)"
        else:
            n_stable = int(np.isfinite(s.stable).sum())
            stable_at = np.median(np.where(np.isfinite(s.stable), s.stable, s.budget))
            stable = f"{n_stable}/{len(s.runs)}, {'≥ ' if n_stable < len(s.runs) else ''}{stable_at:,.0f}"
        final = interval_estimates(np.array([[r["points"][-1]["eval_return_mean"]] for r in s.runs]), "iqm", reps)[0]
        final_bound = any(r["points"][-1].get(DECIDED_KEYS["state_passed"], False) for r in s.runs)
        seconds = np.median(s.train_s_at_budget())
        wall = np.median([r["wall_s"] for r in s.runs])
        lines.append(
            f"| {algo} | {_fmt(median, unsolved)} | {_fmt(iqm, unsolved)} | {stable} | "
            f"{'≤ ' if final_bound else ''}{_fmt(final, digits=1)}"
            f" | {'≥ ' if unsolved else ''}{seconds:,.1f} s | {wall:,.0f} s (budget {s.budget:,}) |"
        )
    lines += [
        "",
        "Stable: the first of two evaluations in a row that reach the threshold (touching it once rewards an "
        "unstable learner). Training time: the run's own seconds up to the solving evaluation, evaluations "
        "excluded; wall-clock: the whole run, evaluations included (runs went in parallel, one per core).",
    ]
    ours = summaries.get(OURS)
    if ours is not None and ours.runs and len(ready) > 1:
        lines += [
            "",
            "## Probability that Survive does better",
            "",
            "P(a Survive run needs fewer than a run of the baseline), ties counting half; an unsolved run needs "
            "more (steps, and failures before solving) than any solved one and ties with other unsolved runs "
            "(no budget is assumed for it). 0.5 means no difference.",
            "",
            "| baseline | P(fewer failures before solving) [95% CI] | P(fewer steps to solve) [95% CI] |",
            "|---|---|---|",
        ]
        for algo, s in ready.items():
            if algo != OURS:
                fewer_failures = probability_fewer(ours.failures_to_solve, s.failures_to_solve, reps)
                fewer_steps = probability_fewer(ours.steps, s.steps, reps)
                lines.append(f"| {algo} | {_fmt_p(fewer_failures)} | {_fmt_p(fewer_steps)} |")
    lines += _shield_section(ready, reps)
    failed = [run for s in summaries.values() for run in s.failed]
    if failed:
        lines += ["", "## Failed runs (rerun the same command to retry them)", ""]
        lines += [f"- `{run['name']}`: {run['error']}" for run in failed]
    lines += ["", "## How it was made", "", "```"]
    lines += manifest.get("commands", [])
    lines += ["```", "", f"Settings: `{_settings(manifest)}`", "", _config_source_words(manifest), ""]
    if stopped:  # then "final" return and wall-clock are those at solving
        lines += [
            f"Every run stopped at its first evaluation reaching {manifest['stop_at_return']:g} "
            "(`--stop-when-solved`): its final return, failures in the whole run and wall-clock are those at "
            "that point.",
            "",
        ]
    if manifest.get("decide_at") is not None:
        points = [p for s in summaries.values() for run in s.runs for p in run["points"]]
        bounds = sum(bool(p.get(key)) for p in points for key in DECIDED_KEYS.values())
        patterns = 2 if manifest.get("eval_stateless") else 1
        lines += [
            f"Evaluations stopped once their mean could no longer reach {manifest['decide_at']:g} "
            f"(`--decide-early`): {bounds} of {patterns * len(points)} hold the best mean still possible then, an "
            "upper bound on the mean a full evaluation would have measured (marked `eval_decided_early` in the "
            "runs' points; the curves draw it as it is, and a final return that is one is marked ≤). Steps "
            "and failures to solve are the full evaluations'.",
            "",
        ]
    lines += ["Versions:", ""]
    seen = {tuple(sorted(run.get("versions", {}).items())) for s in summaries.values() for run in s.runs}
    lines += [f"- {', '.join(f'{k} {v}' for k, v in found)}" for found in sorted(seen)]
    report_versions = versions(REPORT_PACKAGES, python=False)
    lines += [f"- report: {', '.join(f'{k} {v}' for k, v in report_versions.items())}", ""]
    return "\n".join(lines)


def _shield_section(ready: dict[str, AlgoSummary], reps: int) -> list[str]:
    """Each ``<algo>+shield`` against ``<algo>`` alone, where the comparison has both."""
    pairs = [(algo, algo.removesuffix(SHIELDED)) for algo in ready if algo.endswith(SHIELDED)]
    pairs = [(shielded, alone) for shielded, alone in pairs if alone in ready]
    if not pairs:
        return []
    lines = [
        "",
        "## What the shield changes",
        "",
        "Each algorithm trained through Survive's danger shield against the same algorithm alone: the ratio of "
        "their median failures before solving (≥ when some plain runs did not solve, ≤ when some shielded ones "
        "did not, ? when both), and P(a shielded run needs fewer than a plain one), ties counting half.",
        "",
        "| shielded | failures before solving, median: plain / shielded | P(fewer failures before solving) [95% CI]"
        " | P(fewer steps to solve) [95% CI] |",
        "|---|---|---|---|",
    ]
    for shielded, alone in pairs:
        mine, theirs = ready[shielded], ready[alone]
        plain, shielded_median = np.median(theirs.failures_at_budget()), np.median(mine.failures_at_budget())
        if shielded_median > 0:
            ratio = f"{plain / shielded_median:.1f}×"
        else:
            ratio = "–" if plain == 0 else "∞"  # none failed with the shield: no finite ratio
        plain_open, shielded_open = theirs.solved < len(theirs.runs), mine.solved < len(mine.runs)
        bound = {(True, False): "≥ ", (False, True): "≤ ", (True, True): "? "}.get((plain_open, shielded_open), "")
        fewer_failures = probability_fewer(mine.failures_to_solve, theirs.failures_to_solve, reps)
        fewer_steps = probability_fewer(mine.steps, theirs.steps, reps)
        bound = "" if shielded_median == 0 else bound
        lines.append(
            f"| {shielded} | {plain:.1f} / {shielded_median:.1f} = {bound}{ratio} | {_fmt_p(fewer_failures)} "
            f"| {_fmt_p(fewer_steps)} |"
        )
    return lines


def _fmt_p(estimate: Estimate) -> str:
    return f"{estimate.value:.2f} [{estimate.low:.2f}, {estimate.high:.2f}]"


def _schedule_words(manifest: dict[str, Any]) -> str:
    every = str(manifest.get("eval_every"))
    if every == AUTO:
        return (
            f"Evaluations lie at most {RELATIVE_SPACING:.0%} of the step count apart, from {FIRST_POINT} steps on, "
            "for every algorithm, so every steps-to-solve is resolved to within 10%."
        )
    if every == "auto":
        return (
            "Evaluations every 250 steps up to 5,000 and every 2,500 after (the schedule before the 10% rule): "
            "steps-to-solve past 5,000 are rounded up by as much as 2,500."
        )
    return f"Evaluations every {every} steps."


def _settings(manifest: dict[str, Any]) -> str:
    keys = ("env", "budget", "eval_every", "eval_episodes", "eval_stateless", "eval_seed_offset", "backend")
    return ", ".join(f"{k}={manifest.get(k)}" for k in keys if k in manifest)
