"""The learning curve of one run: greedy evaluations at the points of a schedule, from inside training.

Every algorithm of a comparison is recorded by the same code: :meth:`CurveRecorder.on_step` reads the
step's ``locals`` in SB3's form (``infos``, one info dict per env, ``info["episode"]`` when an episode
ended, as SB3's Monitor and Gymnasium's RecordEpisodeStatistics write it), which Stable-Baselines3's
callbacks and survive's both see; :func:`recording_callback` makes either library's callback of it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from survive.evaluation import evaluate_until_decided, step_reward_of

EVAL_KEYS = {"state_passed": "eval_return_mean", "stateless": "eval_return_mean_stateless"}
"""The point key of each calling pattern of ``predict``: its state passed back (SB3's evaluate_policy),
or dropped (SB3's README loop; recorded with ``stateless=True`` only)."""
DECIDED_KEYS = {"state_passed": "eval_decided_early", "stateless": "eval_decided_early_stateless"}
"""The point key that marks an evaluation decided early (``decide_at``): its mean is then an upper bound."""


class CurveRecorder:
    """Greedy evaluations at the points of a schedule, called from inside one training run.

    A training loop (an SB3 or a survive callback) calls :meth:`on_step` after every step, which notes
    the training episodes that ended, evaluates when a point is due and says whether to go on. A
    vectorized learner may pass a point by a few steps: the point is recorded at the real step count,
    once, and points skipped over are not evaluated twice.

    Args:
        eval_env: the envs of a batched evaluation (:func:`survive.evaluation.make_eval_envs`, one per
            episode, stepped together), or one env; used for nothing else and reset with ``eval_seed``
            (episode i: ``eval_seed + i``) at every evaluation, so every point is scored on the same
            start states.
        schedule: increasing environment steps, e.g. from :func:`survive.compare.schedule.eval_schedule`;
            the last one is the run's budget.
        n_eval_episodes: greedy episodes per point.
        eval_seed: seed of the evaluation env.
        stateless: also evaluate each point with the state ``predict`` returns dropped (SB3's README
            loop; ``pass_state=False`` of :func:`survive.evaluation.evaluate`), on the same start states,
            recorded as ``eval_return_mean_stateless`` and ``eval_return_std_stateless``. (For an agent
            whose greedy ``predict`` drew on its training generator, the second evaluation would shift the
            rest of training; Survive's does not.)
        stop_at_return: stop the run at the first point where every recorded pattern's mean return
            reaches it (steps-to-solve is then known; later points are not made). None: run the schedule.
        decide_at: stop each evaluation once its mean can no longer reach this return
            (:func:`survive.evaluation.evaluate_until_decided`): every point's solved verdict is the full
            evaluation's, and a point decided early records the best mean it could still have reached (an
            upper bound) with a NaN std and ``eval_decided_early`` (``..._stateless``) True. None: evaluate
            in full. It needs the env's most reward a step (:func:`survive.evaluation.step_reward_bound`).
    """

    def __init__(
        self,
        eval_env: gym.Env | Sequence[gym.Env],
        schedule: Sequence[int],
        n_eval_episodes: int,
        eval_seed: int | None,
        stateless: bool = False,
        stop_at_return: float | None = None,
        decide_at: float | None = None,
    ):
        if list(schedule) != sorted(set(schedule)) or not schedule:
            raise ValueError(f"schedule must be increasing and non-empty, got {list(schedule)[:5]}...")
        self.eval_env, self.schedule = eval_env, list(schedule)
        self.n_eval_episodes, self.eval_seed, self.stateless = n_eval_episodes, eval_seed, stateless
        if decide_at is not None and stop_at_return is not None and decide_at > stop_at_return:
            raise ValueError(
                f"decide_at={decide_at:g} above stop_at_return={stop_at_return:g}: a bound between them would stop "
                "the run as solved; decide at the return the run stops at, or below"
            )
        self.stop_at_return, self.decide_at = stop_at_return, decide_at
        self.step_reward = None if decide_at is None else step_reward_of(eval_env, decide_at)
        self.stopped_early = False
        self.points: list[dict[str, float]] = []
        # (timesteps at its end, return, length, terminated) per training episode
        self.episodes: list[tuple[int, float, int, bool]] = []
        self._next = 0
        self._episodes_seen = 0
        self._start = time.perf_counter()
        self._eval_s = 0.0
        self._last: tuple[str, dict[str, float]] | None = None  # (fingerprint, evaluation) of the last point

    def add_episode(self, timesteps: int, episode_return: float, length: int, terminated: bool) -> None:
        """Note one finished training episode; ``terminated``: it failed (False: cut by a time limit)."""
        self.episodes.append((int(timesteps), float(episode_return), int(length), bool(terminated)))

    def on_step(self, agent: Any, num_timesteps: int, step_locals: dict[str, Any]) -> bool:
        """After one training step: note the episodes that ended, evaluate if a point is due.

        step_locals: the step's variables in SB3's form: ``infos`` (a list, one info dict per env) and,
        where the loop keeps Gymnasium's flags apart (survive's), ``terminated`` (one bool per env).
        Returns False once the last point (the budget) is recorded: training should stop.
        """
        for index, info in enumerate(step_locals["infos"]):
            episode = info.get("episode")
            if episode is not None:
                terminated = _terminated(step_locals, info, index)
                self.add_episode(num_timesteps, float(episode["r"]), int(episode["l"]), terminated)
        if self.due(num_timesteps):
            self.record(agent, num_timesteps)
        return not self.done

    def due(self, num_timesteps: int) -> bool:
        return self._next < len(self.schedule) and num_timesteps >= self.schedule[self._next]

    @property
    def done(self) -> bool:
        """Whether every point of the schedule has been recorded."""
        return self._next >= len(self.schedule)

    def record(self, agent: Any, num_timesteps: int) -> dict[str, float]:
        """Evaluate ``agent`` now; returns (and keeps) the point."""
        target = self.schedule[self._next]
        while self._next < len(self.schedule) and self.schedule[self._next] <= num_timesteps:
            self._next += 1
        start = time.perf_counter()
        fingerprint = policy_fingerprint(agent)
        if fingerprint is not None and self._last is not None and self._last[0] == fingerprint:
            # nothing greedy predict reads has changed since the last point: its evaluation is this one's
            scores, reused = dict(self._last[1]), True
        else:
            scores, reused = self._evaluate(agent), False
            self._last = None if fingerprint is None else (fingerprint, scores)
        self._eval_s += time.perf_counter() - start
        new = [episode[1] for episode in self.episodes[self._episodes_seen :]]
        self._episodes_seen = len(self.episodes)
        wall_s = time.perf_counter() - self._start
        point = {"timesteps": int(num_timesteps), "target_timesteps": int(target), **scores, "eval_reused": reused}
        point.update(
            train_episodes=len(self.episodes),
            # mean return of the training episodes that ended since the previous point (NaN if none did)
            train_return_mean=float(np.mean(new)) if new else float("nan"),
            train_s=wall_s - self._eval_s,
            wall_s=wall_s,
        )
        self.points.append(point)
        if self.stop_at_return is not None and all(
            point[key] >= self.stop_at_return for key in EVAL_KEYS.values() if key in point
        ):
            self._next, self.stopped_early = len(self.schedule), True
        return point

    def _evaluate(self, agent: Any) -> dict[str, float]:
        scores: dict[str, float] = {}
        for pattern in ("state_passed", "stateless") if self.stateless else ("state_passed",):
            result = evaluate_until_decided(  # decide_at None: played in full
                agent,
                self.eval_env,
                self.n_eval_episodes,
                self.decide_at,
                self.eval_seed,
                pattern == "state_passed",
                self.step_reward,
            )
            suffix = "" if pattern == "state_passed" else "_stateless"
            scores[f"eval_return_mean{suffix}"], scores[f"eval_return_std{suffix}"] = result.best_mean, result.std
            if self.decide_at is not None:
                scores[DECIDED_KEYS[pattern]] = result.decided_early
        return scores


def policy_fingerprint(agent: Any) -> str | None:
    """A hash of every tensor greedy ``predict`` reads, or None when that is not known for ``agent``.

    Survive: its transition and danger models (normalizers included; it trains only at episode ends, so
    many early points see the same models). Stable-Baselines3: its ``policy`` module. Greedy play is a
    function of these and of the evaluation seeds alone, so equal fingerprints give equal evaluations.
    """
    import hashlib

    import torch

    from survive.agent import Survive
    from survive.shield import ShieldedPolicy

    if isinstance(agent, ShieldedPolicy):  # the agent's policy, then the shield's models
        parts = (policy_fingerprint(agent.model), policy_fingerprint(agent.shield.survive))
        return None if None in parts else "+".join(str(part) for part in parts)
    if isinstance(agent, Survive):
        modules: list[torch.nn.Module] = [agent.models.transition, agent.models.danger]
        if agent.models.reward is not None:  # the reward-aware objective's plans read it too
            modules.append(agent.models.reward)
    elif isinstance(getattr(agent, "policy", None), torch.nn.Module):
        modules = [agent.policy]
    else:
        return None
    digest = hashlib.sha1()
    for module in modules:
        for name, tensor in module.state_dict().items():
            digest.update(name.encode())
            digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def recording_callback(base: Any, recorder: CurveRecorder, evaluated: Any = None) -> Any:
    """A callback of ``base``'s library (SB3's or survive's ``BaseCallback``) that calls ``recorder.on_step``.

    Both libraries give a callback ``model``, ``num_timesteps`` and the step's ``locals``, and stop
    ``learn`` when ``_on_step`` returns False. ``evaluated``: what the evaluations play, if not the
    model itself (a shielded policy: the model's actions through the shield).
    """

    class Record(base):
        def _on_step(self) -> bool:
            return recorder.on_step(self.model if evaluated is None else evaluated, self.num_timesteps, self.locals)

    return Record()


def _terminated(step_locals: dict[str, Any], info: dict[str, Any], index: int) -> bool:
    """Whether the episode that ended in env ``index`` failed, rather than being cut by a time limit."""
    if "terminated" in step_locals:  # survive's loop keeps Gymnasium's two flags apart
        return bool(np.asarray(step_locals["terminated"]).reshape(-1)[index])
    # SB3's VecEnv folds them into ``dones`` and notes a truncation in the info
    return not info.get("TimeLimit.truncated", False)
