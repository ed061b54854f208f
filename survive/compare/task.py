"""One run of the comparison: one algorithm, one seed, trained once and evaluated on the shared schedule."""

from __future__ import annotations

import dataclasses
import platform
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

from survive.evaluation import CurveRecorder


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs to make one run; plain data, so it crosses process and Ray boundaries.

    algo, seed, env_id: what to run. budget: environment steps to train (the run stops at the first
    step >= budget). schedule: the evaluation points. eval_episodes, eval_seed: the greedy evaluation.
    hyperparams: the algorithm's settings (:meth:`AlgoSpec.hyperparams`).
    """

    algo: str
    seed: int
    env_id: str
    budget: int
    schedule: tuple[int, ...]
    eval_episodes: int
    eval_seed: int
    hyperparams: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.algo}__seed{self.seed}"


def versions() -> dict[str, str]:
    """Versions of Python and of the packages a result depends on (those importable here)."""
    from importlib import metadata

    found = {"python": platform.python_version()}
    for package in ("survive", "torch", "numpy", "gymnasium", "stable-baselines3", "sb3-contrib"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    return found


def run_task(task: RunTask) -> dict[str, Any]:
    """Train and evaluate ``task``; never raises: an error is returned in the result with its traceback.

    Returns a JSON-ready dict: the task's fields, ``status`` ("ok" or "error"), ``error``, ``points``
    (one per evaluation, see :class:`CurveRecorder`), ``train_episodes`` (timesteps, return, length per
    training episode), ``num_timesteps`` (real, a vectorized learner may pass the budget by a few
    steps), ``wall_s``, ``host`` and ``versions``.
    """
    import torch

    torch.set_num_threads(1)  # runs go in parallel, one per core
    result: dict[str, Any] = {**dataclasses.asdict(task), "schedule": list(task.schedule), "name": task.name}
    result.update(host=platform.node(), versions=versions(), status="ok", error=None)
    start = time.perf_counter()
    recorder: CurveRecorder | None = None
    try:
        import gymnasium as gym

        from survive.compare.algos import ALGOS

        agent, train_env = ALGOS[task.algo].build(task.env_id, task.seed, task.hyperparams)
        recorder = CurveRecorder(gym.make(task.env_id), task.schedule, task.eval_episodes, task.eval_seed)
        if task.algo == "survive":
            _train_survive(agent, train_env, recorder, task.budget)
        else:
            horizon = max(task.budget, int(task.hyperparams.get("n_timesteps") or task.budget))
            _train_sb3(agent, recorder, task.budget, horizon)
        result["num_timesteps"] = int(agent.num_timesteps)
        if not recorder.done:
            raise RuntimeError(f"training stopped at step {agent.num_timesteps} before the budget {task.budget}")
    except Exception as error:  # a failed run is a result too: recorded, and the others go on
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


def _train_survive(agent: Any, train_env: Any, recorder: CurveRecorder, budget: int) -> None:
    from survive.callbacks import BaseCallback

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            if self.locals["terminated"] or self.locals["truncated"]:
                episode = train_env.return_queue[-1], train_env.length_queue[-1]
                recorder.add_episode(self.num_timesteps, float(episode[0]), int(episode[1]))
            if recorder.due(self.num_timesteps):
                recorder.record(self.model, self.num_timesteps)
            return True

    agent.learn(budget, callback=Record())


def _train_sb3(agent: Any, recorder: CurveRecorder, budget: int, horizon: int) -> None:
    """One ``learn(horizon)`` call stopped at ``budget``: schedules follow the zoo's full run length, so
    a capped run is the first ``budget`` steps of the zoo's run, not a compressed copy of it."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:  # written by make_vec_env's Monitor when an episode ends
                    recorder.add_episode(self.num_timesteps, float(info["episode"]["r"]), int(info["episode"]["l"]))
            if recorder.due(self.num_timesteps):
                recorder.record(self.model, self.num_timesteps)
            return self.num_timesteps < budget

    agent.learn(horizon, callback=Record())
