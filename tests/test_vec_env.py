"""Learning from a Stable-Baselines3 VecEnv: ``Survive(make_vec_env(id, n_envs=n))`` steps every copy with
one batched plan, and learns from each copy's episodes as it would from one env's."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive
from tests.helpers import CORRIDOR

env_util = pytest.importorskip("stable_baselines3.common.env_util")


def test_a_vec_env_of_one_copy_learns_exactly_what_the_env_itself_does(tiny_config):
    single = Survive("CartPole-v1", tiny_config, seed=3).learn(300)
    vectorized = Survive(env_util.make_vec_env("CartPole-v1", n_envs=1), tiny_config, seed=3).learn(300)
    assert (single.num_timesteps, single.episodes, single.failures) == (
        vectorized.num_timesteps,
        vectorized.episodes,
        vectorized.failures,
    )
    for column in ("states", "actions", "next_states"):
        np.testing.assert_array_equal(single.replay.view(column), vectorized.replay.view(column))
    for mine, theirs in zip(single.models.danger.parameters(), vectorized.models.danger.parameters()):
        assert torch.equal(mine, theirs)
    assert vectorized.env_id == "CartPole-v1"


def test_every_copy_is_learned_from_with_its_episodes_last_observation(tiny_config):
    agent = Survive(env_util.make_vec_env("CartPole-v1", n_envs=3), tiny_config, seed=0).learn(301)
    assert agent.num_timesteps == 303
    assert len(agent.replay) == 303
    states, next_states = agent.replay.view("states"), agent.replay.view("next_states")
    past = lambda s: (np.abs(s[:, 0]) > 2.4) | (np.abs(s[:, 2]) > 0.2095)  # noqa: E731 - CartPole's failure
    # a failure's last observation is stored as its next state (not the reset the VecEnv gives after it),
    # and no transition starts from one
    assert past(next_states).sum() == agent.failures > 0
    assert not past(states).any()


def test_a_copy_cut_by_its_time_limit_has_survived(tiny_config):
    agent = Survive(env_util.make_vec_env(CORRIDOR, n_envs=2), tiny_config, seed=0).learn(20)
    assert agent.episodes == 4
    assert agent.failures == 0


def test_callbacks_see_every_copy_once_per_step(tiny_config):
    seen = []
    agent = Survive(env_util.make_vec_env("CartPole-v1", n_envs=4), tiny_config, seed=0)
    agent.learn(40, callback=lambda local, _: seen.append((local["dones"].shape, local["actions"].shape)))
    assert seen == [((4,), (4,))] * 10


def test_gymnasiums_vector_envs_are_refused_with_what_to_pass_instead(tiny_config):
    envs = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2)
    with pytest.raises(ValueError, match="Stable-Baselines3's VecEnv, e.g. make_vec_env"):
        Survive(envs, tiny_config)


class FallsAtOnce(gym.Env):
    """Terminates every second step; its ``bad_reset``-th reset returns a NaN observation."""

    observation_space = gym.spaces.Box(-10.0, 10.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, bad_reset=None):
        self.resets, self.bad_reset = 0, bad_reset

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.resets, self.t = self.resets + 1, 0
        return np.full(1, np.nan if self.resets == self.bad_reset else 0.0, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.full(1, float(self.t), np.float32), 0.0, self.t == 2, False, {}


def test_a_bad_reset_of_a_copy_leaves_no_episode_to_go_on_from(tiny_config):
    from survive.envs import ObservationError

    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    agent = Survive(vec_env.DummyVecEnv([lambda: FallsAtOnce(bad_reset=2)]), tiny_config, seed=0)
    with pytest.raises(ObservationError, match="reset of copy 0"):
        agent.learn(10)
    stored = len(agent.replay)
    agent.learn(4, reset_num_timesteps=False)  # every copy is reset: no step from the finished episode's end
    assert agent.replay.view("states")[stored, 0] == 0.0


def test_set_random_seed_resets_every_copy_from_the_new_seed(tiny_config, monkeypatch):
    agent = Survive(env_util.make_vec_env("CartPole-v1", n_envs=2), tiny_config, seed=0).learn(20)
    seeds = []
    monkeypatch.setattr(agent.env, "seed", lambda seed=None: seeds.append(seed))
    agent.set_random_seed(7)
    agent.learn(4, reset_num_timesteps=False)
    assert len(seeds) == 1
    assert seeds[0] is not None


def test_a_vec_env_without_terminal_observations_is_refused_by_name(tiny_config):
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")

    class Forgetful(vec_env.DummyVecEnv):
        def step_wait(self):
            obs, rewards, dones, infos = super().step_wait()
            return obs, rewards, dones, [{k: v for k, v in i.items() if k != "terminal_observation"} for i in infos]

    agent = Survive(Forgetful([FallsAtOnce]), tiny_config, seed=0)
    with pytest.raises(ValueError, match="copy 0 finished an episode but its info has no 'terminal_observation'"):
        agent.learn(4)


def test_a_vec_env_that_cannot_reach_its_copies_attributes_has_no_id_and_still_learns(tiny_config):
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    from survive.envs import env_id_of

    class Sealed(vec_env.DummyVecEnv):
        def get_attr(self, attr_name, indices=None):
            raise AttributeError(f"{attr_name} is not reachable through this wrapper")

    sealed = Sealed([lambda: gym.make("CartPole-v1")])
    assert env_id_of(sealed) is None
    assert env_id_of(vec_env.DummyVecEnv([lambda: gym.make("CartPole-v1")])) == "CartPole-v1"
    agent = Survive(sealed, tiny_config, seed=0).learn(20)
    assert agent.num_timesteps == 20
