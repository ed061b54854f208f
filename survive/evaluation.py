"""Greedy evaluation of an agent on its own seeded env (the same protocol everywhere in survive)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def evaluate(agent: Any, env: gym.Env, n_episodes: int, seed: int | None = None) -> np.ndarray:
    """Run n_episodes greedy episodes and return their returns, (n_episodes,) float.

    agent: anything with SB3's ``predict(obs, deterministic=True) -> (action, state)``.
    env: an env used for nothing else; ``seed`` seeds its first reset (the following resets continue
    its generator), so evaluation never shares randomness with training.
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
            action, state = agent.predict(obs, state=state, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            returns[episode] += float(reward)
            done = terminated or truncated
    return returns


def learning_curve(
    agent: Any,
    eval_env: gym.Env,
    budget: int,
    eval_every: int,
    n_eval_episodes: int = 20,
    eval_seed: int | None = None,
    stop_at_return: float | None = None,
) -> list[dict[str, float]]:
    """Train ``agent`` in chunks of ``eval_every`` steps up to ``budget``, evaluating greedily after each.

    Works for any agent with SB3's ``learn(n, reset_num_timesteps=False)``, ``num_timesteps`` and
    ``predict``. Training time excludes evaluation. Stops early once the mean return reaches
    ``stop_at_return``. Returns one point per evaluation: timesteps, eval_return_mean,
    eval_return_std, train_s (cumulative).
    """
    import time

    points: list[dict[str, float]] = []
    train_s = 0.0
    while agent.num_timesteps < budget:
        start = time.perf_counter()
        agent.learn(min(eval_every, budget - agent.num_timesteps), reset_num_timesteps=not points)
        train_s += time.perf_counter() - start
        returns = evaluate(agent, eval_env, n_eval_episodes, eval_seed)
        points.append(
            {
                "timesteps": agent.num_timesteps,
                "eval_return_mean": float(returns.mean()),
                "eval_return_std": float(returns.std()),
                "train_s": train_s,
            }
        )
        if stop_at_return is not None and returns.mean() >= stop_at_return:
            break
    return points
