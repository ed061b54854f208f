"""Making and checking environments: Survive needs a flat Box observation and Discrete actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def make_env(env: str | gym.Env, render_mode: str | None = None) -> gym.Env:
    """An env instance from an id (``"CartPole-v1"``) or the env itself, checked by :func:`check_spaces`."""
    if isinstance(env, str):
        try:
            env = gym.make(env, render_mode=render_mode)
        except gym.error.Error as error:
            raise ValueError(f"cannot make env {env!r}: {error}") from error
    elif not isinstance(env, gym.Env):
        hint = " (a vectorized env? pass one gymnasium.Env)" if hasattr(env, "num_envs") else ""
        raise ValueError(f"expected an env id or a gymnasium.Env, got {type(env).__name__}{hint}")
    check_spaces(env.observation_space, env.action_space)
    return env


def check_spaces(observation_space: gym.Space, action_space: gym.Space) -> None:
    """Raise a ValueError that says what is supported unless observations are a flat Box and actions Discrete."""
    if not isinstance(action_space, gym.spaces.Discrete):
        hint = (
            " For continuous actions, wrap the env in gymnasium.wrappers.DiscretizeAction(env, bins=...)."
            if isinstance(action_space, gym.spaces.Box)
            else ""
        )
        raise ValueError(
            f"Survive needs a Discrete action space (one transition model per action), got {action_space}.{hint}"
        )
    if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
        raise ValueError(
            "Survive needs a flat Box observation space of shape (obs_dim,), got "
            f"{observation_space}. Flatten it first, e.g. gymnasium.wrappers.FlattenObservation(env)."
        )


def check_observations(observations: np.ndarray, obs_dim: int, where: str) -> np.ndarray:
    """Observations as a float32 (batch, obs_dim) copy (an env may reuse its observation buffer); a wrong
    shape or a NaN/inf raises a ValueError."""
    batch = np.array(observations, dtype=np.float32)
    if batch.ndim == 1:
        batch = batch[None]
    if batch.ndim != 2 or batch.shape[1] != obs_dim:
        raise ValueError(
            f"{where}: expected an observation of shape ({obs_dim},) or a batch (n, {obs_dim}), "
            f"got shape {np.shape(observations)}"
        )
    if not np.isfinite(batch).all():
        bad = np.argwhere(~np.isfinite(batch))[0]
        raise ValueError(
            f"{where}: observation contains {batch[tuple(bad)]} at index {tuple(int(i) for i in bad)}; "
            "Survive only learns from finite observations"
        )
    return batch
