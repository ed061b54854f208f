"""The games' registration (survive.games) and what Survive says about their failures."""

import gymnasium as gym
import pytest

from survive import Survive, games
from survive.failure import failure_warning


def test_installed_says_which_game_packages_are_here(monkeypatch):
    assert set(games.installed()) == set(games.PACKAGES)
    monkeypatch.setattr(games, "PACKAGES", {"here": "json", "not-here": "no_such_game_package"})
    assert games.installed() == {"here": True, "not-here": False}


@pytest.mark.parametrize(
    "env_id, failure, says",
    [
        ("MinAtar/Freeway-v1", "terminated", "terminates on a timer"),
        ("ALE/Pong-v5", "terminated", "failure_event='negative_reward'"),
        ("MinAtar/Breakout-v1", "terminated", None),
        ("ALE/Pong-v5", "terminated_with_penalty", None),  # what the warning asks for
    ],
)
def test_games_whose_termination_is_not_a_failure_are_warned_about(env_id, failure, says):
    warning = failure_warning(env_id, failure)
    assert (warning is None) if says is None else (says in warning)


def test_minatar_breakout_is_made_by_its_id_and_learned_from(tiny_config):
    pytest.importorskip("minatar")
    env = gym.make("survive.games:MinAtar/Breakout-v1")
    assert env.observation_space.shape == (10, 10, 4)
    agent = Survive(env, tiny_config, seed=0).learn(60)  # the ball passes the paddle within a few steps
    assert agent.failures >= 1
    assert agent.obs_dim == 400
