"""Learning for real: a fixed seed solves CartPole-v1 within a small budget (marked, ~20 s)."""

import gymnasium as gym
import pytest

from survive import Survive
from survive.evaluation import learning_curve


@pytest.mark.learning
def test_default_agent_solves_cartpole_within_2000_steps():
    agent = Survive("CartPole-v1", seed=0)
    curve = learning_curve(agent, gym.make("CartPole-v1"), 2000, 250, 10, eval_seed=10_000, stop_at_return=475)
    assert curve[-1]["eval_return_mean"] >= 475, curve
    assert agent.failures < 30  # it learned from a few failures, not thousands
