"""Greedy evaluation of an agent on its own seeded env (the same protocol everywhere in survive)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

EVAL_SEED_OFFSET = 10_000
"""Evaluation envs are seeded with the training seed plus this, so they never replay training's start states."""


def evaluate(agent: Any, env: gym.Env, n_episodes: int, seed: int | None = None, pass_state: bool = True) -> np.ndarray:
    """Run n_episodes greedy episodes and return their returns, (n_episodes,) float.

    agent: anything with SB3's ``predict(obs, state=None, deterministic=True) -> (action, state)``.
    env: an env used for nothing else; ``seed`` seeds its first reset (the following resets continue
    its generator), so evaluation episodes never replay training's start states. (Survive's greedy
    decisions draw on generators of their own, so evaluating during training does not change it.)
    pass_state: True passes the state ``predict`` returned back in with the next observation, from
    None at each episode's start, as SB3's ``evaluate_policy`` does (Survive's state is its plan);
    False is the plain loop of SB3's README, ``action, _ = model.predict(obs, deterministic=True)``,
    which drops it.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    returns = np.zeros(n_episodes)
    obs, _ = env.reset(seed=seed)
    for episode in range(n_episodes):
        if episode:
            obs, _ = env.reset()
        done, state = False, None  # SB3's recurrent state; Survive's is its plan
        while not done:
            if pass_state:
                action, state = agent.predict(obs, state=state, deterministic=True)
            else:
                action, _ = agent.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            returns[episode] += float(reward)
            done = terminated or truncated
    return returns
