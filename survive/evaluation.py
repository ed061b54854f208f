"""Greedy evaluation of an agent on its own seeded env (the same protocol everywhere in survive)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

DEFAULT_SCHEDULE: tuple[tuple[int, int], ...] = ((250, 5_000), (2_500, 100_000), (10_000, 10**12))
"""The default evaluation schedule as (every, until) pieces: every 250 steps up to 5,000 (Survive's
steps-to-solve), every 2,500 up to 100,000 (the baselines' zoo budgets), then every 10,000."""


def evaluate(agent: Any, env: gym.Env, n_episodes: int, seed: int | None = None) -> np.ndarray:
    """Run n_episodes greedy episodes and return their returns, (n_episodes,) float.

    agent: anything with SB3's ``predict(obs, deterministic=True) -> (action, state)``.
    env: an env used for nothing else; ``seed`` seeds its first reset (the following resets continue
    its generator), so evaluation episodes never replay training's start states. (Survive's planner
    draws its samples from the agent's generator, so evaluating during training does shift the rest of
    training; results stay reproducible for a given evaluation schedule.)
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

    Each chunk is a new ``learn`` call, so SB3 schedules that follow ``progress_remaining`` (linear
    learning rates, DQN's exploration) restart in every chunk; :class:`CurveRecorder` inside one
    ``learn`` call avoids that.
    """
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


def eval_schedule(budget: int, every: int | None = None) -> list[int]:
    """The environment steps at which to evaluate, ending at ``budget``.

    ``every=None`` is :data:`DEFAULT_SCHEDULE`: it resolves a fast learner's steps-to-solve finely
    without letting evaluation dominate a 100,000-step (or A2C's 500,000-step) run.
    """
    if budget < 1 or (every is not None and every < 1):
        raise ValueError(f"budget and the evaluation interval must be >= 1, got {budget} and {every}")
    pieces = ((every, budget),) if every is not None else DEFAULT_SCHEDULE
    points: list[int] = []
    for step, until in pieces:
        start = points[-1] if points else 0
        points += list(range(start + step, min(until, budget) + 1, step))
    if not points or points[-1] != budget:
        points.append(budget)
    return points


class CurveRecorder:
    """Greedy evaluations at the points of a schedule, called from inside one training run.

    A training loop (an SB3 or a survive callback) calls :meth:`due` after every step and, when it says
    so, :meth:`record`. A vectorized learner may pass a point by a few steps: the point is recorded at
    the real step count, once, and points skipped over are not evaluated twice.

    Args:
        eval_env: an env used for nothing else, reset with ``eval_seed`` at every evaluation, so every
            point is scored on the same start states.
        schedule: increasing environment steps, e.g. from :func:`eval_schedule`.
        n_eval_episodes: greedy episodes per point.
        eval_seed: seed of the evaluation env.
    """

    def __init__(self, eval_env: gym.Env, schedule: Sequence[int], n_eval_episodes: int, eval_seed: int | None):
        if list(schedule) != sorted(set(schedule)) or not schedule:
            raise ValueError(f"schedule must be increasing and non-empty, got {list(schedule)[:5]}...")
        self.eval_env, self.schedule = eval_env, list(schedule)
        self.n_eval_episodes, self.eval_seed = n_eval_episodes, eval_seed
        self.points: list[dict[str, float]] = []
        self.episodes: list[tuple[int, float, int]] = []  # (timesteps at its end, return, length) per training episode
        self._next = 0
        self._episodes_seen = 0
        self._start = time.perf_counter()
        self._eval_s = 0.0

    def add_episode(self, timesteps: int, episode_return: float, length: int) -> None:
        """Note one finished training episode."""
        self.episodes.append((int(timesteps), float(episode_return), int(length)))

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
        returns = evaluate(agent, self.eval_env, self.n_eval_episodes, self.eval_seed)
        self._eval_s += time.perf_counter() - start
        new = [r for _, r, _ in self.episodes[self._episodes_seen :]]
        self._episodes_seen = len(self.episodes)
        wall_s = time.perf_counter() - self._start
        point = {
            "timesteps": int(num_timesteps),
            "target_timesteps": int(target),
            "eval_return_mean": float(returns.mean()),
            "eval_return_std": float(returns.std()),
            "train_episodes": len(self.episodes),
            # mean return of the training episodes that ended since the previous point (NaN if none did)
            "train_return_mean": float(np.mean(new)) if new else float("nan"),
            "train_s": wall_s - self._eval_s,
            "wall_s": wall_s,
        }
        self.points.append(point)
        return point
