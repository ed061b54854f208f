"""rollout_errors: the learned models' drift h steps into open-loop rollouts of the episodes' own actions."""

import json

import gymnasium as gym
import numpy as np
import pytest

from survive import Survive
from survive.diagnostics import body_of
from survive.diagnostics.rollout_error import greedy_episode, rollout_errors


class _TrueRollouts:
    """A snapshot whose rollouts are CartPole's own physics: every error must then be float rounding."""

    def __init__(self, agent):
        self.body, self.actions = body_of("CartPole-v1"), agent.actions

    def rollout(self, states, actions):
        return self.body.rollout(states.astype(np.float64), self.actions.to_env(actions.ravel()).reshape(actions.shape))


def test_a_perfect_model_drifts_nowhere_and_every_step_ahead_compares_like_with_like(trained_agent):
    states, _ = greedy_episode(trained_agent, gym.make("CartPole-v1"), 300)
    errors = rollout_errors(trained_agent, "CartPole-v1", [300], horizon=5, model=_TrueRollouts(trained_agent))
    assert errors.absolute.shape == (5, 4)
    assert errors.relative.shape == (5,)
    steps = len(states) - 1
    np.testing.assert_array_equal(errors.starts, [steps, steps - 1, steps - 2, steps - 3, steps - 4])
    assert np.abs(errors.absolute).max() < 1e-5  # float32 observations against float64 physics
    assert np.abs(errors.relative).max() < 1e-4


def test_the_learned_models_errors_grow_with_the_steps_ahead_and_are_measured_in_the_datas_spread(trained_agent):
    errors = rollout_errors(trained_agent, "CartPole-v1", [300, 301], horizon=10)
    assert (errors.absolute >= 0).all()
    assert errors.relative[-1] > errors.relative[0] > 0  # compounding: a rollout feeds the model its own errors
    assert set(errors.to_dict()) == {"absolute", "relative", "starts"}


def test_rollout_errors_need_a_trained_agent_and_a_horizon(trained_agent):
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        rollout_errors(trained_agent, "CartPole-v1", [0], horizon=0)
    with pytest.raises(ValueError, match="learned nothing yet"):
        rollout_errors(Survive("CartPole-v1", seed=0), "CartPole-v1", [0], horizon=3)


def test_the_benchmark_writes_each_agents_errors_and_refuses_a_folder_that_holds_none(trained_agent, tmp_path, capsys):
    from tests.test_benchmarks import load

    script = load("rollout_error")
    script.RESULTS = tmp_path
    folder = trained_agent.save(tmp_path / "agent")
    argv = [str(folder), "--env", "CartPole-v1", "--seeds", "300,", "--horizon", "4", "--name", "t"]
    assert script.main(argv) == 0
    written = json.loads((tmp_path / "rollout_error_t.json").read_text())
    assert written["horizon"] == 4
    assert written["seeds"] == [300]
    assert np.array(written["agents"][str(folder)]["absolute"]).shape == (4, 4)
    assert written["median_relative_over_agents"] == written["agents"][str(folder)]["relative"]
    with pytest.raises(SystemExit):
        script.main([str(tmp_path), "--env", "CartPole-v1", "--name", "t"])
    assert "not agent folders (no agent.json)" in capsys.readouterr().err
