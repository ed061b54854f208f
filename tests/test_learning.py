"""Learning for real: the default agent learns CartPole-v1 within a small budget (marked, slower).

A smoke test with a margin, not a coin flip: random play averages about 22, and these bounds hold on
seeds 0-5 (best evaluation 456-500, final stateless 303-500, 5-18 failures in 4,000 steps); the
benchmarks, on 10-20 seeds, say how reliably and how fast it solves.
"""

import pytest

from survive import EvalCallback, Survive
from survive.evaluation import EVAL_SEED_OFFSET, evaluate, make_eval_envs


@pytest.mark.learning
@pytest.mark.parametrize("seed", [0, 1])
def test_default_agent_learns_cartpole_from_a_few_failures(seed):
    evaluations = EvalCallback("CartPole-v1", 250, 10, seed=seed + EVAL_SEED_OFFSET)
    agent = Survive("CartPole-v1", seed=seed).learn(4_000, callback=evaluations)
    assert max(mean for _, mean, _ in evaluations.evaluations) >= 400, evaluations.evaluations
    assert agent.failures < 30  # it learned from a few failures, not thousands
    # and it still plays when the caller drops predict's state (SB3's README loop)
    envs = make_eval_envs("CartPole-v1", 10)
    stateless = evaluate(agent, envs, 10, seed + EVAL_SEED_OFFSET, pass_state=False)
    assert stateless.mean() >= 200, stateless
