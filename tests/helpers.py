"""What several test files share: tiny settings, a fake env and a fake agent (fixtures live in conftest.py)."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

TINY = dict(
    plan_sequences=16, plan_horizon=4, transition_gradient_steps=5, danger_gradient_steps=5, value_gradient_steps=5
)
"""Small and fast SurviveConfig fields: unit tests check behaviour, not learning quality."""

TINY_FLAGS = [flag for name, value in TINY.items() for flag in ("--" + name.replace("_", "-"), str(value))]
"""TINY as ``survive train`` options."""


class Corridor(gym.Env):
    """Reward 1 for action 1, 0 for action 0; registered as ``tests/Corridor-v0``, cut at 5 steps."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, render_mode=None):
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), float(action), False, False, {}


CORRIDOR = "tests/Corridor-v0"
if CORRIDOR not in gym.registry:
    gym.register(CORRIDOR, entry_point=Corridor, max_episode_steps=5)


class StateReader:
    """An agent that plays 1 only when ``predict`` was given back the state it returned, else 0.

    In a Corridor episode, passing the state back scores 4 (the first step has no state yet); dropping it
    scores 0: the two calling patterns of :func:`survive.evaluation.evaluate` cannot be confused.
    """

    def __init__(self):
        self.num_timesteps = 0
        self.states_given = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        rows = len(observation) if np.ndim(observation) == 2 else None  # a batch: one action per row
        self.states_given += (state is not None) * (rows or 1)
        if rows is None:
            return np.int64(state is not None), np.zeros(1)
        return np.full(rows, int(state is not None)), np.zeros((rows, 1))


class Balance(gym.Env):
    """An unstable 1-D system with a continuous push: x' = 1.2 x + 0.1 a, a in [-2, 2]; it fails when
    |x| > 1 and is cut at 100 steps (``tests/Balance-v0``). Pushing against x keeps it alive forever.
    ``discrete``: the pushes -2, 0 and 2 are actions 0, 1 and 2 of a Discrete(3) (``tests/BalanceDiscrete-v0``)."""

    observation_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)

    def __init__(self, discrete: bool = False, render_mode=None):
        self.discrete, self.render_mode = discrete, render_mode
        self.action_space = gym.spaces.Discrete(3) if discrete else gym.spaces.Box(-2.0, 2.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-0.3, 0.3))
        return np.array([self.x], np.float32), {}

    def step(self, action):
        if self.discrete:
            assert self.action_space.contains(action), action
            push = 2.0 * (int(action) - 1)
        else:
            assert self.action_space.contains(np.asarray(action, np.float32)), action
            push = float(np.asarray(action).reshape(-1)[0])
        self.x = 1.2 * self.x + 0.1 * push
        failed = abs(self.x) > 1.0
        return np.array([self.x], np.float32), 1.0, failed, False, {"fell": failed}


BALANCE = "tests/Balance-v0"
if BALANCE not in gym.registry:
    gym.register(BALANCE, entry_point=Balance, max_episode_steps=100)
BALANCE_DISCRETE = "tests/BalanceDiscrete-v0"
if BALANCE_DISCRETE not in gym.registry:
    gym.register(BALANCE_DISCRETE, entry_point=Balance, kwargs={"discrete": True}, max_episode_steps=100)


class Ledge(gym.Env):
    """Survival against reward: x' = x + 0.1 (a - 1) for a in {0, 1, 2}, a wall at x = -1, a fall past
    x = 1 (terminated), and a reward of x per step, so the view pays most at the edge; cut at 50 steps
    (``tests/Ledge-v0``). Staying alive anywhere survives; earning needs to stand near the edge."""

    observation_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(3)

    def __init__(self, render_mode=None):
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0.0
        return np.array([self.x], np.float32), {}

    def step(self, action):
        self.x = max(-1.0, self.x + 0.1 * (int(action) - 1))
        return np.array([self.x], np.float32), self.x, self.x > 1.0, False, {}


LEDGE = "tests/Ledge-v0"
if LEDGE not in gym.registry:
    gym.register(LEDGE, entry_point=Ledge, max_episode_steps=50)


class GridWorld(gym.Env):
    """Observations a user has: a (2, 3) grid of bools; every action moves the agent's cell right (action
    1 by two cells), and leaving the grid's row terminates. ``land`` makes reaching the end a success (reward +1) rather
    than a crash (reward -1)."""

    observation_space = gym.spaces.Box(0, 1, (2, 3), np.bool_)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, land: bool = False, render_mode=None):
        self.land, self.render_mode = land, render_mode

    def _obs(self):
        grid = np.zeros((2, 3), np.bool_)
        grid[0, min(self.cell, 2)] = True
        return grid

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = 0
        return self._obs(), {}

    def step(self, action):
        self.cell += 1 + int(action)
        done = self.cell > 2
        reward = (1.0 if self.land else -1.0) if done else 0.0
        return self._obs(), reward, done, False, {"crashed": done and not self.land}


class Glitch(gym.Wrapper):
    """CartPole whose observation turns NaN: at training step ``nan_step`` (counted over all episodes) or
    at reset number ``nan_reset`` (1 is the first), in every entry or only at ``nan_index``;
    ``tests/Glitch-v0`` turns NaN at step 150."""

    def __init__(self, nan_step=None, nan_reset=None, nan_index=None, render_mode=None):
        super().__init__(gym.make("CartPole-v1", render_mode=render_mode))
        self.nan_step, self.nan_reset, self.nan_index, self.steps, self.resets = nan_step, nan_reset, nan_index, 0, 0

    def _nan(self, obs):
        obs = np.array(obs)
        obs[... if self.nan_index is None else self.nan_index] = np.nan
        return obs

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.resets += 1
        return (self._nan(obs) if self.resets == self.nan_reset else obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        return (self._nan(obs) if self.steps == self.nan_step else obs), reward, terminated, truncated, info


GLITCH = "tests/Glitch-v0"
if GLITCH not in gym.registry:
    gym.register(GLITCH, entry_point=Glitch, kwargs={"nan_step": 150})


def fit_transitions(model, states, actions, next_states, steps: int = 300, lr: float = 1e-2) -> None:
    """Train a transition model on fixed transitions with Adam: what its learning tests share."""
    model.fit_normalizers(states, next_states)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    for _ in range(steps):
        loss = model.loss(states, actions, next_states)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()


def progress_rows(folder):
    """A run folder's progress.csv as one dict (column -> text) per finished episode."""
    lines = (Path(folder) / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    return [dict(zip(header, line.split(","))) for line in lines[1:]]


def sequence_scores(models, states, sequences, score="max", discount=1.0):
    """Open-loop sequences scored by the paper's objective with these settings, as the planners score them:
    (batch, obs_dim), (batch, n, horizon[, d]) -> (batch, n)."""
    from survive.planning import LeastDanger

    return LeastDanger(score, discount)(models, states, sequences)
