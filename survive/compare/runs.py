"""What a ``survive compare`` command asks for, as the list of runs to make."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from survive.compare.algos import AlgoSpec
from survive.compare.schedule import eval_schedule
from survive.compare.task import RunTask


def parse_seeds(text: str) -> list[int]:
    """``"10"`` -> seeds 0..9; ``"3,7,11"`` -> those seeds; ``"42,"`` -> seed 42 alone; ``"100-109"`` ->
    seeds 100 to 109."""
    try:
        if "-" in text:
            first, last = (int(part) for part in text.split("-"))
            if last < first:
                raise ValueError
            return list(range(first, last + 1))
        if "," not in text:
            count = int(text)
            if count < 1:
                raise ValueError
            return list(range(count))
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ValueError(
            "--seeds must be a count >= 1 (10: seeds 0-9), a list (3,7,11; one seed: 42,) or a range "
            f"(100-109), got {text!r}"
        ) from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds must list seeds >= 0, got {text!r}")
    return list(dict.fromkeys(seeds))


def runs_to_make(
    env_id: str,
    algos: list[AlgoSpec],
    seeds: list[int],
    budget: int | None,
    eval_every: int | None,
    eval_episodes: int,
    eval_seed_offset: int,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    eval_stateless: bool = False,
    agent_dir: str | None = None,
    stop_at_return: float | None = None,
    decide_at: float | None = None,
) -> list[RunTask]:
    """One task per (algorithm, seed), algorithm-major. ``budget=None``: each algorithm's default budget.

    overrides: per algorithm name, settings that replace its own (``{"survive": {"config": {...}}}``).
    eval_stateless, agent_dir, stop_at_return, decide_at: as in :class:`RunTask`, for every task.
    """
    if budget is not None and budget < 1:
        raise ValueError(f"--budget must be >= 1, got {budget}")
    if eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be >= 1, got {eval_episodes}")
    tasks = []
    for spec in algos:
        hyperparams = spec.hyperparams(env_id, (overrides or {}).get(spec.name))
        # --budget caps each algorithm's own budget (the zoo's), so no baseline is given more than it was tuned for
        default = spec.default_budget(env_id)
        steps = default if budget is None else (budget if default is None else min(budget, default))
        if steps is None:
            raise ValueError(f"{spec.name} has no default budget for {env_id} (not in the zoo); pass --budget")
        schedule = tuple(eval_schedule(steps, eval_every))
        for seed in seeds:
            tasks.append(
                RunTask(
                    spec.name,
                    seed,
                    env_id,
                    steps,
                    schedule,
                    eval_episodes,
                    seed + eval_seed_offset,
                    hyperparams,
                    eval_stateless,
                    agent_dir,
                    stop_at_return,
                    decide_at,
                )
            )
    return tasks
