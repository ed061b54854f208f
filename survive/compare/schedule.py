"""When a comparison evaluates: the environment steps of every run's evaluation points."""

from __future__ import annotations

DEFAULT_SCHEDULE: tuple[tuple[int, int], ...] = ((250, 5_000), (2_500, 100_000), (10_000, 10**12))
"""The default evaluation schedule as (every, until) pieces: every 250 steps up to 5,000 (Survive's
steps-to-solve), every 2,500 up to 100,000 (the baselines' zoo budgets), then every 10,000."""


def eval_schedule(budget: int, every: int | None = None) -> list[int]:
    """The environment steps at which to evaluate, ending at ``budget``.

    ``every=None`` is :data:`DEFAULT_SCHEDULE`: it resolves a fast learner's steps-to-solve finely
    without letting evaluation dominate a 100,000-step (or A2C's 500,000-step) run.
    """
    if budget < 1 or (every is not None and every < 1):
        raise ValueError(f"budget and the evaluation interval must be >= 1, got {budget} and {every}")
    pieces = ((every, budget),) if every is not None else DEFAULT_SCHEDULE
    points: list[int] = []
    for step, until in pieces:
        start = points[-1] if points else 0
        points += list(range(start + step, min(until, budget) + 1, step))
    if not points or points[-1] != budget:
        points.append(budget)
    return points
