"""Learning for real: the default agent solves CartPole-v1 within a small budget (marked, slower)."""

import gymnasium as gym
import pytest

from survive import EvalCallback, Survive
from survive.evaluation import EVAL_SEED_OFFSET, evaluate


@pytest.mark.learning
@pytest.mark.parametrize("seed", [0, 1])
def test_default_agent_solves_cartpole(seed):
    # a smoke test with a margin, not a coin flip: the benchmark's 20 seeds say how reliably it solves
    solved = EvalCallback(gym.make("CartPole-v1"), 250, 10, seed=seed + EVAL_SEED_OFFSET, stop_at_return=475)
    agent = Survive("CartPole-v1", seed=seed).learn(4_000, callback=solved)
    assert solved.evaluations[-1][1] >= 475, solved.evaluations
    assert agent.failures < 30  # it learned from a few failures, not thousands
    # and it plays as well when the caller drops predict's state (SB3's README loop)
    stateless = evaluate(agent, gym.make("CartPole-v1"), 10, seed + EVAL_SEED_OFFSET, pass_state=False)
    assert stateless.mean() >= 450, stateless
