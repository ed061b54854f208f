"""Callbacks in Stable-Baselines3's style: ``on_step`` returning False stops ``learn``.

After every environment step a callback's ``locals`` is a dict with SB3's keys, documented here rather
than the loop's local variables, so that renaming a variable in ``learn`` breaks no callback. With one
env every value holds one entry (n = 1); with an SB3 VecEnv of n copies, one per copy, and a callback is
called once per step of all of them, as SB3 calls it:

- ``new_obs``: (n, *obs_shape) in the env's dtype, what the step returned, as a VecEnv returns it (a
  finished copy's first observation of its next episode; its last is ``infos[i]["terminal_observation"]``);
- ``actions``: (n,) int64 or (n, *action_shape) float, the action taken, as the env took it;
- ``rewards``: (n,) float, the env's reward (Survive does not learn from it);
- ``dones``: (n,) bool, terminated or truncated;
- ``terminated``, ``truncated``: (n,) bool, kept apart as Gymnasium does (only ``terminated`` is failure);
- ``infos``: a list of n info dicts (``info["episode"]`` where the env is wrapped in
  ``gymnasium.wrappers.RecordEpisodeStatistics`` or SB3's Monitor).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from survive.evaluation import evaluate_until_decided, make_eval_envs, step_reward_of
from survive.failure import EpisodeEnd


class BaseCallback:
    """Hooks called by :meth:`survive.Survive.learn`; override ``_on_step`` (and the others if needed).

    Attributes: ``model`` (the agent), ``n_calls`` (steps seen by this callback), ``num_timesteps``
    (the agent's step count), ``locals`` (``{"total_timesteps": n}`` at the start of training, then the
    step's dict described in this module's docstring).
    """

    def __init__(self, verbose: int = 0) -> None:
        self.verbose = verbose
        self.model: Any = None
        self.n_calls = 0
        self.num_timesteps = 0
        self.locals: dict[str, Any] = {}

    def init_callback(self, model: Any) -> None:
        self.model = model
        self._init_callback()

    def on_training_start(self, locals_: dict[str, Any]) -> None:
        self.locals = locals_
        self.num_timesteps = self.model.num_timesteps
        self._on_training_start()

    def on_step(self, locals_: dict[str, Any]) -> bool:
        """Called after every environment step; False stops training."""
        self.n_calls += 1
        self.num_timesteps = self.model.num_timesteps
        self.locals = locals_
        return self._on_step()

    def on_training_end(self) -> None:
        self._on_training_end()

    def _init_callback(self) -> None:
        pass

    def _on_training_start(self) -> None:
        pass

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        pass


class CallbackList(BaseCallback):
    """Several callbacks in order; training stops as soon as one asks to."""

    def __init__(self, callbacks: list[BaseCallback]) -> None:
        super().__init__()
        self.callbacks = callbacks

    def _init_callback(self) -> None:
        for callback in self.callbacks:
            callback.init_callback(self.model)

    def _on_training_start(self) -> None:
        for callback in self.callbacks:
            callback.on_training_start(self.locals)

    def _on_step(self) -> bool:
        return all([callback.on_step(self.locals) for callback in self.callbacks])

    def _on_training_end(self) -> None:
        for callback in self.callbacks:
            callback.on_training_end()


class ProgressBarCallback(BaseCallback):
    """A tqdm progress bar over the steps of one ``learn`` call, with episodes and failures so far."""

    def __init__(self) -> None:
        super().__init__()
        self._bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self._bar = tqdm(total=self.locals["total_timesteps"], unit="step", desc="Survive")

    def _on_step(self) -> bool:
        self._bar.update(len(self.locals["dones"]))  # a VecEnv's step is a step of every copy
        if self.locals["dones"].any():
            self._bar.set_postfix(episodes=self.model.episodes, failures=self.model.failures, refresh=False)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


class FunctionCallback(BaseCallback):
    """A plain function ``fn(locals, globals) -> bool | None`` as a callback (SB3 accepts these too)."""

    def __init__(self, fn: Callable[[dict[str, Any], dict[str, Any]], bool | None]) -> None:
        super().__init__()
        self.fn = fn

    def _on_step(self) -> bool:
        return self.fn(self.locals, globals()) is not False


class EvalCallback(BaseCallback):
    """Evaluate greedily every ``eval_freq`` steps on an env of its own; optionally stop once solved.

    Args:
        eval_env: an env id (its episodes are then played all at once, one env each, one ``predict``
            call per step), a list of ``n_eval_episodes`` envs (the same), or one env (episodes one
            after another); used only for evaluation.
        eval_freq: steps between evaluations.
        n_eval_episodes: episodes per evaluation.
        seed: episode i of every evaluation starts from ``reset(seed=seed + i)`` (the same start states each time).
        stop_at_return: stop training once the mean return reaches it (e.g. the env's reward threshold).
        decide_early: with ``stop_at_return``, stop each evaluation as soon as its mean can no longer
            reach it (:func:`survive.evaluation.evaluate_until_decided`): when training stops, and at
            which step, is the same as with full evaluations; the evaluations that miss cost less.
        step_reward: with ``decide_early``, the most one step can earn, where the env's is not known
            (:func:`survive.evaluation.step_reward_bound`).

    After training, ``evaluations`` holds one (timesteps, mean return, std return) per evaluation; as in
    SB3, ``last_mean_reward`` is the last evaluation's mean return and ``best_mean_reward`` the highest
    so far (both ``-inf`` before the first). An evaluation decided early holds the best mean it could
    still have reached (an upper bound on its mean, below ``stop_at_return``) and a NaN std, and is marked
    True in ``decided_early``; ``last_mean_reward`` and ``best_mean_reward`` may then be such bounds.
    With ``seed=None`` an evaluation stopped early draws fewer start states, so the next ones differ
    from those of full evaluations: give a ``seed`` for the same evaluations either way.
    """

    def __init__(
        self,
        eval_env: str | gym.Env | Sequence[gym.Env],
        eval_freq: int = 250,
        n_eval_episodes: int = 20,
        seed: int | None = None,
        stop_at_return: float | None = None,
        decide_early: bool = False,
        step_reward: float | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if decide_early and stop_at_return is None:
            raise ValueError(
                "EvalCallback: decide_early stops an evaluation that cannot reach stop_at_return; give one"
            )
        if eval_freq < 1 or n_eval_episodes < 1:
            raise ValueError(f"eval_freq and n_eval_episodes must be >= 1, got {eval_freq}, {n_eval_episodes}")
        if isinstance(eval_env, str):
            eval_env = make_eval_envs(eval_env, n_eval_episodes)
        elif not isinstance(eval_env, gym.Env) and len(eval_env) != n_eval_episodes:
            raise ValueError(f"EvalCallback: {len(eval_env)} envs for {n_eval_episodes} episodes; give one per episode")
        self.eval_env, self.eval_freq, self.n_eval_episodes = eval_env, eval_freq, n_eval_episodes
        self.seed, self.stop_at_return = seed, stop_at_return
        if decide_early and step_reward is None:  # refused now, not at the first evaluation
            assert stop_at_return is not None
            step_reward = step_reward_of(eval_env, stop_at_return)
        self.decide_early, self.step_reward = decide_early, step_reward
        self.evaluations: list[tuple[int, float, float]] = []
        self.decided_early: list[bool] = []
        self.last_mean_reward = self.best_mean_reward = -np.inf

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq:
            return True
        threshold = self.stop_at_return if self.decide_early else None  # None: played in full
        result = evaluate_until_decided(
            self.model, self.eval_env, self.n_eval_episodes, threshold, self.seed, step_reward=self.step_reward
        )
        self.evaluations.append((self.num_timesteps, result.best_mean, result.std))
        self.decided_early.append(result.decided_early)
        self.last_mean_reward = result.best_mean
        self.best_mean_reward = max(self.best_mean_reward, self.last_mean_reward)
        if self.verbose:
            told = (
                f"at most {result.best_mean:.1f} (decided early)" if result.decided_early else f"{result.best_mean:.1f}"
            )
            print(f"step {self.num_timesteps}: eval return {told} +/- {result.std:.1f}")
        return bool(self.stop_at_return is None or result.best_mean < self.stop_at_return)  # SB3: a plain bool


class CheckpointCallback(BaseCallback):
    """Save the agent into ``save_path`` every ``save_freq`` environment steps (counted as ``num_timesteps``,
    all copies of a VecEnv together), so that a process killed while it learns loses at most that many.

    SB3's ``CheckpointCallback`` writes a new file per checkpoint; a Survive agent's save holds its replay
    memory too, so this one keeps one checkpoint, the newest, replaced whole each time
    (:mod:`survive.serialization`: a kill during a save leaves the one before). ``on_save(agent)``, if
    given, runs after each save (the CLI updates its run's summary there).
    """

    def __init__(
        self,
        save_freq: int,
        save_path: str | Path,
        on_save: Callable[[Any], None] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if isinstance(save_freq, bool) or not isinstance(save_freq, int) or save_freq < 1:
            raise ValueError(f"CheckpointCallback: save_freq must be an integer >= 1, got {save_freq!r}")
        self.save_freq, self.save_path, self.on_save = save_freq, Path(save_path), on_save
        self.saved_at: list[int] = []
        """The step counts of the checkpoints written, oldest first."""
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.save_freq + 1) * self.save_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.model.save(self.save_path)
            self.saved_at.append(self.num_timesteps)
            self._next = (self.num_timesteps // self.save_freq + 1) * self.save_freq
            if self.on_save is not None:
                self.on_save(self.model)
            if self.verbose:
                print(f"step {self.num_timesteps}: checkpoint saved to {self.save_path}")
        return True


def as_callback(
    callback: BaseCallback | Callable[..., Any] | list[Any] | None, progress_bar: bool = False
) -> BaseCallback:
    """Whatever ``learn(callback=...)`` accepts, as one BaseCallback; with ``progress_bar``, a progress bar after it."""
    if progress_bar:
        return CallbackList([as_callback(callback), ProgressBarCallback()])
    if callback is None:
        return BaseCallback()
    if isinstance(callback, BaseCallback):
        return callback
    if isinstance(callback, list):
        return CallbackList([as_callback(c) for c in callback])
    if callable(callback):
        return FunctionCallback(callback)
    raise ValueError(f"callback must be a BaseCallback, a function, a list of them or None, got {callback!r}")


def step_locals(new_obs: np.ndarray, actions: np.ndarray, ends: list[EpisodeEnd]) -> dict[str, Any]:
    """What a callback sees after a step of every copy of the env (the module docstring lists the keys): one
    row per copy, in SB3's keys; ``new_obs`` is what the env returned, as a VecEnv returns it (for a finished
    copy the first observation of its next episode), ``actions`` as the env took them, ``ends`` each copy's
    step (:func:`survive.vec_env.copy_ends`)."""
    terminated, truncated = np.array([e.terminated for e in ends]), np.array([e.truncated for e in ends])
    return {
        "new_obs": new_obs,
        "actions": actions,
        "rewards": np.array([e.reward for e in ends], dtype=np.float64),
        "dones": terminated | truncated,
        "terminated": terminated,
        "truncated": truncated,
        "infos": [e.info for e in ends],
    }
