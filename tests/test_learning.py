"""Learning for real: the default agent learns CartPole-v1 within a small budget (marked, slower).

A smoke test with a margin, not a coin flip: random play averages about 22, and training stops at the
first evaluation that reaches 400 (seeds 0-3 reach it within 1,500 steps, with 4-8 failures, and then
play 414-500 with predict's state dropped); an agent that does not learn trains the whole 3,000 steps
and fails. The benchmarks, on 10-20 seeds, say how reliably and how fast it solves.
"""

import pytest

from survive import EvalCallback, Survive
from survive.evaluation import EVAL_SEED_OFFSET, evaluate, make_eval_envs


@pytest.mark.learning
@pytest.mark.parametrize("seed", [0, 1])
def test_default_agent_learns_cartpole_from_a_few_failures(seed):
    evaluations = EvalCallback("CartPole-v1", 250, 10, seed=seed + EVAL_SEED_OFFSET, stop_at_return=400)
    agent = Survive("CartPole-v1", seed=seed).learn(3_000, callback=evaluations)
    assert max(mean for _, mean, _ in evaluations.evaluations) >= 400, evaluations.evaluations
    assert agent.failures < 30  # it learned from a few failures, not thousands
    # and it still plays when the caller drops predict's state (SB3's README loop)
    envs = make_eval_envs("CartPole-v1", 10)
    stateless = evaluate(agent, envs, 10, seed + EVAL_SEED_OFFSET, pass_state=False)
    assert stateless.mean() >= 200, stateless
