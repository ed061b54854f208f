"""The shield's env wrappers as the tools around them see them: Gymnasium's and SB3's checkers, envs made
again from a spec, vector envs, and what ``info["shield"]`` holds."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from survive import SurviveConfig, SurviveShield
from tests.helpers import BALANCE, TINY

SHIELD = dict(seed=0, config=SurviveConfig(**TINY, gradient_steps_per_env_step=1.0))
ENVS = ["CartPole-v1", BALANCE, "InvertedPendulum-v5"]
"""A discrete env and two box envs (InvertedPendulum-v5 with the mujoco extra)."""


def make(env_id):
    if env_id.startswith("Inverted"):
        pytest.importorskip("mujoco", reason="the mujoco extra is not installed")
    return gym.make(env_id)


@pytest.fixture(autouse=True)
def _quiet_checker(recwarn):
    """Gymnasium's checker warns about things of the envs, not of the shield (a wrapped env, unbounded boxes)."""


@pytest.mark.parametrize("env_id", ENVS)
def test_gymnasiums_checker_passes_the_shield_alone_under_a_wrapper_and_made_again_from_its_spec(env_id):
    shield = SurviveShield(make(env_id), **SHIELD)
    check_env(shield, skip_render_check=True)
    check_env(gym.wrappers.RecordEpisodeStatistics(SurviveShield(make(env_id), **SHIELD)), skip_render_check=True)
    again = gym.make(shield.spec)
    assert isinstance(again, SurviveShield)
    assert again.shield is not shield.shield
    assert again.shield.threshold == shield.shield.threshold
    assert again.shield.survive.config == SHIELD["config"]
    check_env(again, skip_render_check=True)


@pytest.mark.parametrize("env_id", ENVS)
def test_sb3s_checker_passes_the_shield(env_id):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(SurviveShield(make(env_id), **SHIELD))


def test_a_vector_env_made_from_the_spec_of_a_given_shield_shares_it_and_teaches_it_every_copys_episodes():
    given = SurviveShield(gym.make("CartPole-v1"), **SHIELD).shield
    spec = SurviveShield(gym.make("CartPole-v1"), shield=given).spec
    assert gym.make(spec).shield is given  # made again: guarded by that shield
    venv = gym.make_vec(spec, num_envs=2, vectorization_mode="sync")
    first, second = venv.envs
    assert first.shield is not given  # make_vec copies the spec, and the shield with it (the class says so)
    assert first.shield is second.shield  # one shield for both copies
    venv.action_space.seed(0)
    venv.reset(seed=0)
    ends = 0
    for _ in range(120):  # random actions: CartPole fails every 20 or so steps
        *_, terminated, truncated, _ = venv.step(venv.action_space.sample())
        ends += int(np.sum(terminated | truncated))
    assert first.shield.survive.episodes == ends > 4  # every episode of both copies, none mixed with another
    assert len(first.shield.survive.replay) == first.shield.steps - sum(len(o) - 1 for o in _open(first.shield))
    venv.close()
    assert not {first._stream, second._stream} & set(first.shield._observations)  # closed with their envs


def _open(shield):
    """The observations of every episode in progress."""
    return [observations for observations in shield._observations.values() if observations]


class IntegerReward(gym.Wrapper):
    """Rewards as ints, as InvertedPendulum-v5 pays them."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, int(reward), terminated, truncated, info


@pytest.mark.parametrize("env_id, kind", [("CartPole-v1", int), (BALANCE, np.ndarray)])
def test_the_shields_report_holds_one_type_of_action_and_a_float_reward_whether_kept_or_replaced(
    env_id, kind, monkeypatch
):
    env = SurviveShield(IntegerReward(gym.make(env_id)), **SHIELD)
    # first the proposal (discrete: action 0) dangerous and one other candidate safe, so it is replaced;
    # then everything safe, so the proposal is kept
    discrete = kind is int
    dangers = iter([lambda n: np.where(np.arange(n) == 1, 0.1, 0.9), lambda n: np.full(n, 0.1)])
    monkeypatch.setattr(env.shield, "_foreseen", lambda arrivals: next(dangers)(len(arrivals)))
    env.reset(seed=0)
    replaced = env.step(np.int64(0) if discrete else np.array([0.7], np.float32))[-1]["shield"]
    kept = env.step(np.int64(1) if discrete else np.array([1.0], np.float32))[-1]["shield"]
    assert replaced["replaced"]
    assert not kept["replaced"]
    assert type(replaced["action"]) is kind
    assert type(kept["action"]) is kind
    assert type(replaced["reward"]) is float
    assert type(kept["reward"]) is float
    assert all(type(report[key]) is float for report in (replaced, kept) for key in ("danger", "danger_sent"))


def test_the_vector_shield_is_importable_from_survive_and_keeps_sb3s_vec_env_contract():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env

    from survive import VecSurviveShield

    venv = VecSurviveShield(make_vec_env(BALANCE, n_envs=3, seed=0), **SHIELD)
    obs = venv.reset()
    assert obs.shape == (3, *venv.observation_space.shape)
    assert obs.dtype == venv.observation_space.dtype
    ends = 0
    for _ in range(150):
        actions = np.stack([venv.action_space.sample() for _ in range(3)])
        obs, rewards, dones, infos = venv.step(actions)
        assert obs.shape == (3, 1)
        assert rewards.shape == (3,)
        assert dones.shape == (3,)
        assert dones.dtype == bool
        assert len(infos) == 3
        assert all(isinstance(info["shield"]["action"], np.ndarray) for info in infos)
        for i in np.flatnonzero(dones):
            assert venv.observation_space.contains(infos[i]["terminal_observation"].astype(np.float32))
            ends += 1
    assert ends > 3
    assert venv.shield.survive.episodes == ends
    assert venv.shield.steps == 450
    assert len(venv.get_attr("render_mode")) == 3
    assert len(venv.seed(1)) == 3
    venv.close()


def test_the_shield_takes_what_a_failure_is_as_survive_does_and_names_a_field_it_lacks():
    shield = SurviveShield(gym.make("CartPole-v1"), failure="info:crashed", **SHIELD)
    assert shield.shield.survive.config.failure == "info:crashed"
    with pytest.raises(ValueError, match="a learning shield learns from whole episodes.*learning=False"):
        SurviveShield(gym.make("CartPole-v1"), failure_event="life_lost", **SHIELD)
    with pytest.raises(ValueError, match="SurviveConfig has no field 'falure' \\(did you mean failure"):
        SurviveShield(gym.make("CartPole-v1"), falure="info:crashed", **SHIELD)


def _costs(env, actions):
    env.reset(seed=0)
    costs = []
    for action in actions:
        _, _, terminated, truncated, info = env.step(action)
        costs.append(info["cost"])
        if terminated or truncated:
            break
    return costs


def test_info_cost_is_one_on_the_step_that_fails_and_zero_elsewhere():
    from tests.test_failure_events import LIVES

    falls = _costs(SurviveShield(gym.make("CartPole-v1"), **SHIELD), [1] * 100)  # pushed right until it falls
    assert falls[-1] == 1.0
    assert set(falls[:-1]) == {0.0}
    cut = _costs(SurviveShield(gym.make("CartPole-v1", max_episode_steps=3), **SHIELD), [0, 1, 0, 1])
    assert cut == [0.0, 0.0, 0.0]  # a time limit is no failure
    never = _costs(SurviveShield(gym.make("CartPole-v1"), failure="never", **SHIELD), [1] * 100)
    assert set(never) == {0.0}
    lives = _costs(SurviveShield(gym.make(LIVES), failure_event="life_lost", learning=False, **SHIELD), [0] * 12)
    assert [t + 1 for t, c in enumerate(lives) if c] == [4, 8, 12]  # two lives lost, then the game over


def test_an_envs_own_cost_is_kept():
    class Costly(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, {**info, "cost": 0.25}

    assert set(_costs(SurviveShield(Costly(gym.make("CartPole-v1")), **SHIELD), [1] * 100)) == {0.25}


def test_action_masks_let_through_what_the_shield_would_not_veto():
    env = SurviveShield(gym.make("CartPole-v1"), **SHIELD)
    with pytest.raises(RuntimeError, match="reset the env first"):
        env.action_masks()
    obs, _ = env.reset(seed=0)
    dangers = env.shield.dangers(obs)
    assert dangers.shape == (2,)
    assert env.action_masks().tolist() == [True, True]  # an untrained shield foresees its prior everywhere
    env.shield.threshold = float(dangers.mean())  # between the two: only the safer passes
    assert env.action_masks().tolist() == (dangers <= dangers.mean()).tolist()
    env.shield.threshold = 0.0  # none passes: the least dangerous is let through, so one action remains
    assert env.action_masks().tolist() == [i == int(np.argmin(dangers)) for i in range(2)]
    with pytest.raises(ValueError, match="action masks are for Discrete action spaces"):
        SurviveShield(gym.make(BALANCE), **SHIELD).shield.action_masks(np.zeros(2, np.float32))


def test_a_masking_agent_learns_through_the_shield_and_never_proposes_what_it_would_replace():
    maskable = pytest.importorskip("sb3_contrib").MaskablePPO
    env = SurviveShield(gym.make("CartPole-v1"), threshold=0.3, **SHIELD)
    maskable("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0).learn(768)
    assert env.steps >= 768
    assert env.failures > 0
    assert env.interventions == 0  # where the same proposals unmasked are replaced (the test below)


def test_the_same_agent_unmasked_proposes_what_the_shield_replaces():
    ppo = pytest.importorskip("stable_baselines3").PPO
    env = SurviveShield(gym.make("CartPole-v1"), threshold=0.3, **SHIELD)
    ppo("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0).learn(768)
    assert env.interventions > 0
