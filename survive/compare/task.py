"""One run of the comparison: one algorithm, one seed, trained once and evaluated on the shared schedule."""

from __future__ import annotations

import dataclasses
import platform
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from survive.compare.recorder import CurveRecorder
from survive.compare.versions import versions


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs to make one run; plain data, so it crosses process and Ray boundaries.

    algo, seed, env_id: what to run. budget: environment steps to train (the run stops at the first
    step >= budget). schedule: the evaluation points. eval_episodes, eval_seed: the greedy evaluation.
    hyperparams: the algorithm's settings (:meth:`AlgoSpec.hyperparams`). eval_stateless: also evaluate
    every point with predict's state dropped (:class:`CurveRecorder`'s ``stateless``). agent_dir: a
    folder to save the final agent in, as ``agent_dir/<name>`` (its ``save``), or None. stop_at_return:
    end the run once solved (:class:`CurveRecorder`'s ``stop_at_return``), or None to train the budget.
    decide_at: stop each evaluation once it cannot reach this return (:class:`CurveRecorder`'s), or None.
    """

    algo: str
    seed: int
    env_id: str
    budget: int
    schedule: tuple[int, ...]
    eval_episodes: int
    eval_seed: int
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_stateless: bool = False
    agent_dir: str | None = None
    stop_at_return: float | None = None
    decide_at: float | None = None

    @property
    def name(self) -> str:
        return f"{self.algo}__seed{self.seed}"


def run_task(task: RunTask) -> dict[str, Any]:
    """Train and evaluate ``task``; never raises: an error is returned in the result with its traceback.

    Every algorithm goes through the same steps: its :class:`AlgoSpec` builds the agent and trains it
    in one ``learn`` call that the recorder follows. Returns a JSON-ready dict: the task's fields,
    ``status`` ("ok" or "error"), ``error``, ``points`` (one per evaluation, see :class:`CurveRecorder`),
    ``train_episodes`` (timesteps, return, length, terminated per training episode), ``num_timesteps``
    (real, a vectorized learner may pass the budget by a few steps), ``wall_s``, ``host``, ``versions`` and,
    for a baseline trained through the shield, ``shield``: its training steps and the actions it replaced.
    """
    import torch

    torch.set_num_threads(1)  # runs go in parallel, one per core
    result: dict[str, Any] = {**dataclasses.asdict(task), "schedule": list(task.schedule), "name": task.name}
    result.update(host=platform.node(), versions=versions(), status="ok", error=None)
    start = time.perf_counter()
    recorder: CurveRecorder | None = None
    try:
        from survive.compare.algos import ALGOS
        from survive.evaluation import make_eval_envs

        spec = ALGOS[task.algo]
        agent, train_env = spec.build(task.env_id, task.seed, task.hyperparams)
        recorder = CurveRecorder(
            make_eval_envs(task.env_id, task.eval_episodes, task.hyperparams.get("env_kwargs")),
            task.schedule,
            task.eval_episodes,
            task.eval_seed,
            task.eval_stateless,
            task.stop_at_return,
            task.decide_at,
        )
        # schedules that follow the run length (SB3's) follow the algorithm's own budget, even when capped
        horizon = max(task.budget, int(task.hyperparams.get("n_timesteps") or task.budget))
        spec.train(agent, train_env, recorder, task.budget, horizon)
        result["num_timesteps"] = int(agent.num_timesteps)
        result["stopped_early"] = recorder.stopped_early
        if hasattr(train_env, "interventions"):  # a baseline through the shield: how much of its play it replaced
            result["shield"] = {"steps": int(train_env.steps), "interventions": int(train_env.interventions)}
        if not recorder.done:
            raise RuntimeError(f"training stopped at step {agent.num_timesteps} before the budget {task.budget}")
        if task.agent_dir is not None:
            agent.save(Path(task.agent_dir) / task.name)
    except Exception as error:  # a failed run is a result too: recorded, and the others go on
        from survive.signals import stop_within

        stop = stop_within(error)  # Ctrl-C or SIGTERM that a library wrapped in an error of its own: a stop
        if stop is not None:
            raise stop from error
        result.update(status="error", error=f"{type(error).__name__}: {error}", traceback=traceback.format_exc())
    result["wall_s"] = time.perf_counter() - start
    result["points"] = recorder.points if recorder is not None else []
    result["train_episodes"] = recorder.episodes if recorder is not None else []
    return result


def failed_result(task: RunTask, error: BaseException) -> dict[str, Any]:
    """The result of a run whose worker died (killed, out of memory) before :func:`run_task` returned."""
    return {
        **dataclasses.asdict(task),
        "schedule": list(task.schedule),
        "name": task.name,
        "status": "error",
        "error": f"{type(error).__name__}: {error}",
        "points": [],
        "train_episodes": [],
    }
