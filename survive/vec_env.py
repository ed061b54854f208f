"""The one learning loop's view of an env: every env is stepped as Stable-Baselines3 steps a VecEnv.

SB3 wraps every env into a VecEnv (``base_class._wrap_env``) and so has one loop; :class:`OneCopy` does the
same for Survive without SB3 (an optional extra): a ``gymnasium.Env`` as a VecEnv of one copy, with
DummyVecEnv's contract (observations batched, a finished copy reset at once, its episode's last
observation in ``info["terminal_observation"]``, a time limit's cut in ``info["TimeLimit.truncated"]``).
:func:`copy_ends` reads a VecEnv step back as each copy's :class:`~survive.failure.EpisodeEnd`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from survive.envs import flatten_observations, is_vec_env
from survive.episodes import Episode
from survive.failure import EpisodeEnd


class OneCopy:
    """A ``gymnasium.Env`` stepped as a VecEnv of one copy (SB3's DummyVecEnv of one env, without SB3).

    ``seed(s)`` seeds the next :meth:`reset`, as DummyVecEnv's does; the resets that follow a finished
    episode are unseeded, so the env's own generator goes on.
    """

    num_envs = 1
    vectorized = False  # errors name it as the user's env ("env.step"), not as a VecEnv

    def __init__(self, env: gym.Env) -> None:
        self.env = env
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self.reset_infos: list[dict[str, Any]] = [{}]
        self._seed: int | None = None

    def seed(self, seed: int | None) -> None:
        self._seed = seed

    def reset(self) -> np.ndarray:
        obs, self.reset_infos[0] = self.env.reset(seed=self._seed)
        self._seed = None
        return np.asarray(obs)[None]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, reward, terminated, truncated, info = self.env.step(actions[0])
        done = bool(terminated or truncated)
        if done:  # a copy: an env may reuse its observation buffer, and the reset below would overwrite it
            last = np.array(obs)
            info = {**info, "terminal_observation": last, "TimeLimit.truncated": bool(truncated and not terminated)}
            obs, self.reset_infos[0] = self.env.reset()
        return np.array(obs)[None], np.array([float(reward)]), np.array([done]), [info]


def as_vec_env(env: Any) -> Any:
    """``env`` as the learning loop steps it: an SB3 VecEnv as it is, a ``gymnasium.Env`` as :class:`OneCopy`."""
    return env if is_vec_env(env) else OneCopy(env)


def copy_ends(obs: np.ndarray, rewards: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> list[EpisodeEnd]:
    """Each copy's step of a VecEnv step, as ``env.step`` would have returned it: its observation (for a
    finished copy its episode's last, from ``info["terminal_observation"]``: the VecEnv has already reset
    it), reward, terminated and truncated (SB3 says truncation in the info; the rest of a done is a
    termination) and info."""
    ends = []
    for copy, (done, info) in enumerate(zip(dones, infos)):
        truncated = bool(done and info.get("TimeLimit.truncated", False))
        last = _terminal_observation(info, copy) if done else obs[copy]
        ends.append(EpisodeEnd(last, float(rewards[copy]), bool(done) and not truncated, truncated, info))
    return ends


def reset_info(env: Any, copy: int) -> dict[str, Any]:
    """The info of a copy's last reset (SB3's ``reset_infos``; empty where the VecEnv keeps none)."""
    infos = getattr(env, "reset_infos", None)
    return dict(infos[copy]) if infos is not None and copy < len(infos) else {}


def _terminal_observation(info: dict[str, Any], copy: int) -> Any:
    if "terminal_observation" not in info:
        raise ValueError(
            f"VecEnv.step: copy {copy} finished an episode but its info has no 'terminal_observation' (where "
            f"Stable-Baselines3's VecEnvs put the episode's last observation); its keys: {sorted(info)}"
        )
    return info["terminal_observation"]


def first_episodes(env: Any, seed: int | None, obs_shape: tuple[int, ...]) -> list[Episode]:
    """Reset every copy of ``env`` (SB3 seeds copy i with ``seed + i``; None: unseeded) and start an episode
    in each, from its state as the models see it (an :class:`~survive.envs.ObservationError` if it is none)."""
    if seed is not None:
        env.seed(seed)
    states = flatten_observations(env.reset(), obs_shape, where(env, "reset"))[0]
    return [Episode([state], info=reset_info(env, i)) for i, state in enumerate(states)]


def next_episode(env: Any, obs: np.ndarray, copy: int, obs_shape: tuple[int, ...]) -> Episode:
    """The episode a copy starts after finishing one, from ``obs``, what the VecEnv's reset returned."""
    state = flatten_observations(obs, obs_shape, where(env, "reset", copy=copy))[0][0]
    return Episode([state], info=reset_info(env, copy))


def where(env: Any, call: str, step: int | None = None, copy: int | None = None) -> str:
    """Where an observation came from, for its errors: ``env.step (training step 60)`` for a gymnasium.Env,
    ``VecEnv.step (training step 60, copy 2)`` for a copy of a VecEnv, ``VecEnv.step's reset of copy 2``
    for the reset that follows a copy's episode; ``call``: 'step' or 'reset'."""
    if not getattr(env, "vectorized", True):
        return f"env.{call}" if step is None else f"env.{call} (training step {step})"
    if step is not None:
        return f"VecEnv.{call} (training step {step}, copy {copy})"
    return f"VecEnv.step's reset of copy {copy}" if copy is not None else f"VecEnv.{call}"
