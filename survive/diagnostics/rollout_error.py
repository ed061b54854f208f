"""How far the learned transition models drift from what the env does, h steps into an open-loop rollout.

One-step errors can be small while plans are useless: a model that has only seen the data's own states
(the bird's pipes move on a 4-pixel lattice) may answer nonsense for states slightly off them, and a
rollout feeds it its own slightly-off predictions. This plays greedy episodes of the agent in the real
env, then rolls the agent's models from each visited state through the actions the episode actually took
and compares each predicted state with the one the env reached (mbrl-lib's model-on-dataset check,
stepped through time).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class RolloutErrors:
    """What :func:`rollout_errors` measured.

    absolute: (horizon, obs_dim) the median over start states of |predicted - reached| after each step;
    relative: (horizon,) the median over start states of the largest feature error after each step, each
        feature's error divided by its spread (standard deviation) in the data the models learned from
        (their state normalizer's), so 1 is "off by a typical difference between the states it has seen";
    starts: (horizon,) how many start states had that many steps left in their episode.
    """

    absolute: np.ndarray
    relative: np.ndarray
    starts: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {
            "absolute": self.absolute.tolist(),
            "relative": self.relative.tolist(),
            "starts": self.starts.tolist(),
        }


def greedy_episode(agent: Any, env: gym.Env, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One greedy episode, ``predict``'s state passed back: (T + 1, obs_dim) states and (T,) env actions."""
    obs, _ = env.reset(seed=seed)
    states, actions, state, done = [np.asarray(obs, np.float32).ravel()], [], None, False
    while not done:
        action, state = agent.predict(obs, state=state, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        states.append(np.asarray(obs, np.float32).ravel())
        actions.append(action)
        done = bool(terminated or truncated)
    return np.stack(states), np.asarray(actions)


def rollout_errors(
    agent: Any,
    env_id: str,
    seeds: Iterable[int],
    horizon: int,
    env_kwargs: dict[str, Any] | None = None,
    model: Any = None,
) -> RolloutErrors:
    """Play one greedy episode per start seed of ``env_id`` (made with ``env_kwargs``), then from every state
    it visited roll the agent's models open-loop through the episode's next ``horizon`` actions (fewer
    where it ends sooner), and measure how far each predicted state lies from the one reached.

    model: what is rolled out, anything with the snapshots' ``rollout(states, actions)`` (one member of an
    ensemble, a simulator); None: the agent's own models. The episodes are the agent's either way."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    if agent.num_timesteps == 0:
        raise ValueError("the models have learned nothing yet: call agent.learn(...) first")
    env = gym.make(env_id, **(env_kwargs or {}))
    snapshot = agent.models.snapshot() if model is None else model
    errors: list[list[np.ndarray]] = [[] for _ in range(horizon)]  # per step ahead, (obs_dim,) per start
    try:
        for seed in seeds:
            states, env_actions = greedy_episode(agent, env, int(seed))
            internal = agent.actions.from_env(env_actions)
            steps = len(internal)
            # every start's next ``horizon`` actions, the last repeated past the episode's end (those
            # predictions have no reached state to be compared with and are dropped)
            padded = np.concatenate([internal, np.repeat(internal[-1:], horizon, axis=0)])
            windows = np.stack([padded[t : t + horizon] for t in range(steps)])
            predicted = snapshot.rollout(states[:steps], windows)  # (horizon, steps, obs_dim)
            for ahead in range(1, min(horizon, steps) + 1):  # the starts with ``ahead`` steps after them
                starts = steps - ahead + 1
                errors[ahead - 1].extend(np.abs(predicted[ahead - 1, :starts] - states[ahead : ahead + starts]))
    finally:
        env.close()
    # the spread of what the models learned from (a standing body's own episode barely moves)
    spread = agent.models.transition.state_normalizer.std.detach().cpu().numpy().astype(np.float64)
    absolute = np.array([np.median(e, axis=0) if e else np.full(agent.obs_dim, np.nan) for e in errors])
    relative = np.array([np.median((np.array(e) / spread).max(axis=1)) if e else np.nan for e in errors])
    return RolloutErrors(absolute, relative, np.array([len(e) for e in errors]))
