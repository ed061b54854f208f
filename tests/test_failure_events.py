"""Failures inside an episode that goes on (``failure_event``): a life lost, a point conceded."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

from survive import Survive, SurviveConfig
from survive.failure import failure_event_predicate


class LivesGame(gym.Env):
    """Three lives, one lost every 4 steps (reward -1 on that step, 0 otherwise); the game is over, and
    the episode terminates, when the last one goes (step 12). The observation counts the steps."""

    observation_space = gym.spaces.Box(0.0, 100.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.lives = 0, 3
        return np.zeros(1, np.float32), {"lives": self.lives}

    def step(self, action):
        self.t += 1
        lost = self.t % 4 == 0
        self.lives -= lost
        return np.array([self.t], np.float32), -1.0 if lost else 0.0, self.lives == 0, False, {"lives": self.lives}


LIVES = "tests/LivesGame-v0"
if LIVES not in gym.registry:
    gym.register(LIVES, entry_point=LivesGame)


def dangerous_states(agent):
    return sorted(agent.danger_memory.dangerous.view("states")[:, 0].tolist())


@pytest.mark.parametrize("event", ["life_lost", "negative_reward"])
def test_each_life_lost_labels_the_states_before_it_and_play_goes_on(event, tiny_config):
    config = tiny_config.replace(failure_event=event, reverse_horizon=1, gamma=0.5)
    agent = Survive(LIVES, config, seed=0).learn(12)  # one game: two lives lost, then the third ends it
    assert agent.episodes == 1
    assert agent.failures == 3
    assert agent.num_timesteps == 12
    # with H_r = 1 the last two states before each loss are dangerous: the loss's own state (1) and the one before (0.5)
    assert dangerous_states(agent) == [3.0, 4.0, 7.0, 8.0, 11.0, 12.0]
    dangerous = agent.danger_memory.dangerous
    labels = dict(zip(dangerous.view("states")[:, 0], dangerous.view("labels")))
    assert labels[4.0] == 1.0
    assert labels[3.0] == 0.5
    # each loss cuts the episode: the next stretch starts from the state the loss led to, which keeps the
    # label it got as the last of its stretch, so no state is labelled twice, and none both ways
    safe = sorted(agent.danger_memory.safe.view("states")[:, 0].tolist())
    assert safe == [0.0, 1.0, 2.0, 5.0, 6.0, 9.0, 10.0]
    assert not set(safe) & set(dangerous_states(agent))
    assert len(agent.replay) == 12  # every transition is stored, across the losses too


def test_without_a_failure_event_only_the_game_over_is_a_failure(tiny_config):
    agent = Survive(LIVES, tiny_config.replace(reverse_horizon=1), seed=0).learn(12)
    assert agent.failures == 1
    assert dangerous_states(agent) == [11.0, 12.0]


def test_a_vec_env_judges_each_copys_events(tiny_config):
    env_util = pytest.importorskip("stable_baselines3.common.env_util")
    config = tiny_config.replace(failure_event="negative_reward", reverse_horizon=1)
    agent = Survive(env_util.make_vec_env(LIVES, n_envs=2), config, seed=0).learn(24)
    assert agent.episodes == 2
    assert agent.failures == 6


def test_life_lost_on_an_env_without_lives_says_what_it_needs(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(failure_event="life_lost"), seed=0)
    with pytest.raises(ValueError, match=r"needs info\['lives'\].*has keys \[\]; use 'negative_reward'"):
        agent.learn(5)


def test_a_failure_event_is_saved_as_its_name_and_an_unknown_one_refused(tmp_path, tiny_config):
    agent = Survive(LIVES, tiny_config.replace(failure_event="info:crashed"), seed=0)
    assert Survive.load(agent.save(tmp_path / "agent")).config.failure_event == "info:crashed"
    assert failure_event_predicate("info:crashed")({}, 0.0, {"crashed": True})
    with pytest.raises(ValueError, match="failure_event='lives' is invalid: expected None, one of 'life_lost'"):
        SurviveConfig(failure_event="lives")


def test_observe_episode_refuses_what_it_cannot_judge(tiny_config):
    agent = Survive(LIVES, tiny_config.replace(failure_event="life_lost"), seed=0)
    with pytest.raises(ValueError, match="judged on every step's info"):
        agent.observe_episode(np.zeros((3, 1), np.float32), np.array([0, 1]), 0.0, True, False)


def test_ten_episodes_without_a_failure_say_how_else_a_failure_is_marked(tiny_config):
    config = tiny_config.replace(failure="info:crashed")  # this game never sets it: nothing fails
    with pytest.warns(
        UserWarning, match=r"10 episodes ended and none failed \(failure='info:crashed'\).*failure_event"
    ):
        Survive(LIVES, config, seed=0).learn(120)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Survive(LIVES, config, seed=0).learn(108)  # 9 episodes: not yet
        Survive(LIVES, config.replace(failure_event="life_lost"), seed=0).learn(120)  # its losses are failures
        Survive(LIVES, tiny_config, seed=0).learn(120)  # the game over is one
