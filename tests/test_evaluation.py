"""evaluate: the greedy evaluation protocol, with predict's state passed back or dropped."""

import gymnasium as gym
import numpy as np
import pytest

from survive.evaluation import evaluate
from tests.helpers import CORRIDOR, StateReader


def test_pass_state_gives_predict_its_state_back_from_each_episodes_start():
    agent = StateReader()
    returns = evaluate(agent, gym.make(CORRIDOR), 3, seed=0)
    # the first step of every episode has no state yet (None), the four others get the returned one
    np.testing.assert_array_equal(returns, [4.0, 4.0, 4.0])
    assert agent.states_given == 3 * 4


def test_without_pass_state_predict_never_gets_a_state():
    agent = StateReader()
    returns = evaluate(agent, gym.make(CORRIDOR), 3, seed=0, pass_state=False)
    np.testing.assert_array_equal(returns, [0.0, 0.0, 0.0])
    assert agent.states_given == 0


def test_evaluate_needs_an_episode():
    with pytest.raises(ValueError, match="n_episodes must be >= 1"):
        evaluate(StateReader(), gym.make(CORRIDOR), 0)
