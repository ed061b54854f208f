"""Statistics of a comparison across seeds (Agarwal et al. 2021): IQMs with stratified-bootstrap CIs.

Every interval comes from ``rliable.library.get_interval_estimates`` (95% percentile bootstrap over
runs). Steps-to-solve is the first evaluation point whose mean greedy return reaches the threshold; a run
that never gets there is *unsolved*: counted at its budget in medians and IQMs (so those are lower bounds,
marked as such), and as needing more steps than any solved run when two algorithms are compared.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

UNSOLVED = float("inf")


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its 95% confidence interval."""

    value: float
    low: float
    high: float


def steps_to_solve(points: Sequence[dict[str, Any]], threshold: float, key: str = "eval_return_mean") -> float:
    """The real step count of the first point whose ``key`` reaches ``threshold``, else inf.

    key: which evaluation counts, e.g. ``"eval_return_mean_stateless"`` (predict's state dropped); a
    point without it (or with None) does not count as solved.
    """
    for point in points:
        value = point.get(key)
        if value is not None and value >= threshold:
            return float(point["timesteps"])
    return UNSOLVED


def stable_steps_to_solve(points: Sequence[dict[str, Any]], threshold: float, key: str = "eval_return_mean") -> float:
    """The step of the first point that reaches ``threshold`` *and whose next new evaluation does too*.

    Touching the threshold once rewards an unstable learner; this asks for two evaluations in a row of
    policies that differ: points that reused the last evaluation (``eval_reused``: nothing predict reads
    had changed) confirm nothing and are skipped. A reaching point with no new evaluation after it does
    not count. Returns inf when no point qualifies.
    """
    fresh = [point for point in points if not point.get("eval_reused")]
    for now, after in zip(fresh, fresh[1:]):
        if all(p.get(key) is not None and p[key] >= threshold for p in (now, after)):
            return float(now["timesteps"])
    return UNSOLVED


def train_s_at(points: Sequence[dict[str, Any]], timesteps: float) -> float:
    """The training seconds (evaluations excluded) of the point at real step ``timesteps``, else inf.

    timesteps: a :func:`steps_to_solve` of the same points. An unsolved run (inf, which no point has) gives
    inf (:data:`UNSOLVED`), as its steps-to-solve does: the report keeps these in float arrays, where
    ``np.isfinite`` marks the unsolved runs (None would turn into NaN there). A writer of JSON, which has no
    inf, makes it None (benchmarks/sample_efficiency.py).
    """
    for point in points:
        if point["timesteps"] == timesteps:
            return float(point["train_s"])
    return UNSOLVED


def cumulative_failures(
    train_episodes: Sequence[Sequence[Any]], steps: np.ndarray, max_episode_steps: int | None = None
) -> np.ndarray:
    """Failed training episodes ended by each of ``steps``: (len(steps),); failed as in :func:`failures_before`."""
    ends = np.sort([float(e[0]) for e in train_episodes if _failed(e, max_episode_steps)])
    return np.searchsorted(ends, np.asarray(steps, dtype=float), side="right").astype(float)


def failures_before(
    train_episodes: Sequence[Sequence[Any]], timesteps: float, max_episode_steps: int | None = None
) -> int:
    """How many training episodes failed by step ``timesteps`` (their end step <= it; inf: all of them).

    train_episodes: a run's (timesteps at its end, return, length[, terminated]) per episode. An
    episode's ``terminated`` flag is what counts; an entry without one (a run recorded before the
    flag) counts as failed when it is shorter than ``max_episode_steps`` (the time limit), or always
    when there is no time limit.
    """
    return sum(_failed(episode, max_episode_steps) for episode in train_episodes if episode[0] <= timesteps)


def _failed(episode: Sequence[Any], max_episode_steps: int | None) -> bool:
    if len(episode) > 3:
        return bool(episode[3])
    return max_episode_steps is None or int(episode[2]) < max_episode_steps


def curve_matrix(runs: Sequence[dict[str, Any]], key: str = "eval_return_mean") -> tuple[np.ndarray, np.ndarray]:
    """Runs' ``key`` on the evaluation points they all share: (points,) target steps, (runs, points) values.

    Points are aligned by their scheduled step (``target_timesteps``); the real step may lie a few steps
    past it for vectorized learners. Missing values (no training episode ended in an interval) are NaN.
    """
    shared = set.intersection(*({p["target_timesteps"] for p in run["points"]} for run in runs))
    grid = np.array(sorted(shared), dtype=float)
    values = np.full((len(runs), len(grid)), np.nan)
    for i, run in enumerate(runs):
        by_target = {p["target_timesteps"]: p.get(key) for p in run["points"]}
        values[i] = [np.nan if by_target[t] is None else by_target[t] for t in grid]
    return grid, values


def _iqm_columns(scores: np.ndarray) -> np.ndarray:
    from scipy.stats import trim_mean

    return np.atleast_1d(trim_mean(scores.reshape(scores.shape[0], -1), 0.25, axis=0))


def _median_columns(scores: np.ndarray) -> np.ndarray:
    return np.atleast_1d(np.median(scores.reshape(scores.shape[0], -1), axis=0))


def interval_estimates(values: np.ndarray, statistic: str = "iqm", reps: int = 2_000, seed: int = 0) -> list[Estimate]:
    """IQM (25% trimmed mean) or median of each column of ``values`` (runs, columns), with 95% CIs."""
    func = {"iqm": _iqm_columns, "median": _median_columns}[statistic]
    scores = np.asarray(values, dtype=float).reshape(len(values), 1, -1)  # rliable's (runs, tasks, points)
    point, interval = _bootstrap({"x": scores}, func, reps, seed)
    low, high = interval["x"]
    return [Estimate(float(v), float(lo), float(hi)) for v, lo, hi in zip(point["x"], low, high)]


def probability_fewer(steps_x: np.ndarray, steps_y: np.ndarray, reps: int = 2_000, seed: int = 0) -> Estimate:
    """P(a run of X needs fewer steps (or fewer failures) to solve than a run of Y), ties counting half,
    with a 95% CI.

    Unsolved runs (inf) need more than any solved run and tie with each other: no budget is guessed
    for them, so an algorithm with a short budget gains nothing from its unsolved runs.
    """
    from rliable import metrics

    finite = np.concatenate([steps_x[np.isfinite(steps_x)], steps_y[np.isfinite(steps_y)], [0.0]])
    beyond = finite.max() + 1.0  # ranks are all that matter: any value above every solved run
    x = -np.where(np.isfinite(steps_x), steps_x, beyond)[:, None]  # "improvement" = fewer steps
    y = -np.where(np.isfinite(steps_y), steps_y, beyond)[:, None]

    def func(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([metrics.probability_of_improvement(a, b)])

    point, interval = _bootstrap({"p": [x, y]}, func, reps, seed)
    return Estimate(float(point["p"][0]), float(interval["p"][0][0]), float(interval["p"][1][0]))


def paired_difference(
    x: np.ndarray, y: np.ndarray, statistic: str = "mean", reps: int = 2_000, seed: int = 0
) -> Estimate:
    """The mean (or median) of ``x - y`` over paired runs (the same seeds), with a 95% paired-bootstrap CI.

    x, y: (runs,) values of the same runs' seeds, in the same order, finite (count unsolved runs at the
    budget first). Seeds are resampled with replacement, keeping each pair together, so the interval
    reflects the seed-to-seed spread of the difference rather than of each side.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or not len(x):
        raise ValueError(f"paired values must be two (runs,) arrays of one length, got shapes {x.shape} and {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("paired values must be finite: count unsolved runs at the budget first")
    func: Any = {"mean": np.mean, "median": np.median}[statistic]
    diff = x - y
    resampled = diff[np.random.default_rng(seed).integers(len(diff), size=(reps, len(diff)))]
    low, high = np.percentile(func(resampled, axis=1), [2.5, 97.5])
    return Estimate(float(func(diff)), float(low), float(high))


def _bootstrap(scores: dict[str, Any], func: Any, reps: int, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """rliable's stratified bootstrap, reproducible (seeded), quiet about arch's RandomState deprecation.

    rliable 1.2 draws its resamples from NumPy's global generator whatever ``random_state`` it is
    given, so the same folder gave different intervals on every report: the global generator is
    seeded here for the call and given back as it was, so nothing outside sees a change.
    """
    import warnings

    from rliable import library

    outside = np.random.get_state()  # noqa: NPY002 (rliable reads the global one)
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            return library.get_interval_estimates(scores, func, reps=reps, random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(outside)  # noqa: NPY002
