"""When a comparison evaluates: the environment steps of every run's evaluation points."""

from __future__ import annotations

FIRST_POINT = 250
"""The first evaluation of the default schedule (no algorithm here solves CartPole sooner)."""
RELATIVE_SPACING = 0.10
"""The default schedule's points lie at most this fraction of the step count apart."""
AUTO = f"{RELATIVE_SPACING:.0%} apart"
"""How a results folder names the default schedule (folders from before it say "auto": another schedule)."""


def eval_schedule(budget: int, every: int | None = None) -> list[int]:
    """The environment steps at which to evaluate, ending at ``budget``.

    ``every=None``, the default: from :data:`FIRST_POINT` on, each point lies 10% of its step count
    (rounded down to a multiple of 10, at least 10) past the previous one: 250, 270, 290, 310, 340,
    ... 9,000, 9,900, ... So every algorithm's steps-to-solve is resolved to within 10%, a slow
    learner's as finely as a fast one's, with about 25 points per tenfold of steps. (The schedule
    before it evaluated every 250 steps up to 5,000 and every 2,500 after, which rounded a baseline's
    steps-to-solve up by as much as 2,500 and Survive's by 250.) ``every``: a point every that many.
    """
    if budget < 1 or (every is not None and every < 1):
        raise ValueError(f"budget and the evaluation interval must be >= 1, got {budget} and {every}")
    points: list[int] = []
    if every is not None:
        points = list(range(every, budget + 1, every))
    else:
        step = FIRST_POINT
        while step <= budget:
            points.append(step)
            step += max(10, int(step * RELATIVE_SPACING) // 10 * 10)
    if not points or points[-1] != budget:
        points.append(budget)
    return points
