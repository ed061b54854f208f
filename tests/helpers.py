"""What several test files share: tiny settings, a fake env and a fake agent (fixtures live in conftest.py)."""

import gymnasium as gym
import numpy as np

TINY = dict(plan_sequences=16, plan_horizon=4, transition_gradient_steps=5, danger_gradient_steps=5)
"""Small and fast SurviveConfig fields: unit tests check behaviour, not learning quality."""

TINY_FLAGS = [flag for name, value in TINY.items() for flag in ("--" + name.replace("_", "-"), str(value))]
"""TINY as ``survive train`` options."""


class Corridor(gym.Env):
    """Reward 1 for action 1, 0 for action 0; registered as ``tests/Corridor-v0``, cut at 5 steps."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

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
        self.states_given += state is not None
        return np.int64(state is not None), np.zeros(1)
