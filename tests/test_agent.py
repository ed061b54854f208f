import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import BaseCallback, EvalCallback, Survive, SurviveConfig
from tests.conftest import TINY


def weights(agent):
    return {k: v.clone() for k, v in {**agent.transition.state_dict(), **agent.danger_model.state_dict()}.items()}


def test_learn_returns_self_and_counts_steps(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    assert agent.learn(np.int64(120)) is agent
    assert agent.num_timesteps == 120 and agent.episodes >= 1 and agent.failures >= 1
    agent.learn(30, reset_num_timesteps=False)
    assert agent.num_timesteps == 150
    agent.learn(10)
    assert agent.num_timesteps == 10


def test_keyword_overrides_and_env_instance():
    agent = Survive(gym.make("CartPole-v1"), seed=0, reverse_horizon=7, **{k: v for k, v in TINY.items()})
    assert agent.config.reverse_horizon == 7 and agent.env_id == "CartPole-v1"


def test_predict_single_and_batch(trained_agent, states):
    action, plans = trained_agent.predict(states[0], deterministic=True)
    assert np.ndim(action) == 0 and trained_agent.action_space.contains(int(action))
    assert plans.shape == (1, trained_agent.config.plan_horizon) and plans[0, 0] == action
    actions, plans = trained_agent.predict(states, deterministic=True)
    assert actions.shape == (32,) and set(actions.tolist()) <= {0, 1}
    # the plans go back in as SB3's recurrent state; a finished episode's plan is dropped
    again, _ = trained_agent.predict(states, state=plans, episode_start=np.ones(32, bool), deterministic=True)
    assert again.shape == (32,)
    with pytest.raises(ValueError, match="plans returned by the previous call"):
        trained_agent.predict(states, state=plans[:, :2])


def test_danger_shape_and_range(trained_agent, states):
    danger = trained_agent.danger(states)
    assert danger.shape == (32,) and danger.dtype == np.float32
    assert ((danger >= 0) & (danger <= 1)).all()
    assert trained_agent.danger(states[0]) == pytest.approx(danger[0])


def test_failures_teach_danger(trained_agent):
    # states where the last episodes failed are more dangerous than their safe beginnings
    head = trained_agent.danger_memory.head.view("states")
    tail = trained_agent.danger_memory.tail.view("states")
    assert trained_agent.danger(head).mean() > trained_agent.danger(tail).mean()


def test_truncation_is_never_danger(tiny_config):
    env = gym.wrappers.TimeLimit(gym.make("CartPole-v1").unwrapped, max_episode_steps=5)
    agent = Survive(env, config=tiny_config.replace(reverse_horizon=2), seed=0).learn(50)
    assert agent.failures == 0 and len(agent.danger_memory.head) == 0
    # each 5-step episode has 6 states; the last reverse_horizon + 1 = 3 are unknown, 3 are safe
    assert len(agent.danger_memory.tail) == 10 * 3


def test_forgetful_memory_keeps_only_last_failure(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config.replace(keep_danger_memory=False), seed=0).learn(200)
    assert len(agent.danger_memory.head) <= agent.config.reverse_horizon + 1


def test_evaluate_policy_from_stable_baselines3(trained_agent):
    from stable_baselines3.common.evaluation import evaluate_policy

    mean, std = evaluate_policy(trained_agent, gym.make("CartPole-v1"), n_eval_episodes=2)
    assert mean > 0 and std >= 0


def test_callback_can_stop_learning_and_sees_steps(tiny_config):
    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 25

    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(100, callback=StopAt())
    assert agent.num_timesteps == 25
    seen = []
    agent.learn(5, callback=lambda locals_, globals_: seen.append(locals_["action"]))
    assert len(seen) == 5


def test_eval_callback_records_evaluations(tiny_config):
    callback = EvalCallback(gym.make("CartPole-v1"), eval_freq=40, n_eval_episodes=2, seed=1)
    Survive("CartPole-v1", config=tiny_config, seed=0).learn(120, callback=callback)
    assert [t for t, _, _ in callback.evaluations] == [40, 80, 120]


def test_progress_bar_and_csv_log(tiny_config, tmp_path, capsys):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0, log_dir=tmp_path)
    agent.learn(100, progress_bar=True)
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    assert lines[0].startswith("timesteps,episode,length,terminated")
    assert len(lines) == agent.episodes + 1
    assert "100/100" in capsys.readouterr().err


def test_same_seed_same_results_different_seed_differs(tiny_config, states):
    runs = [Survive("CartPole-v1", config=tiny_config, seed=s).learn(250) for s in (5, 5, 6)]
    a, b, c = runs
    assert [r["length"] for r in a.logger.records] == [r["length"] for r in b.logger.records]
    for key, value in weights(a).items():
        assert torch.equal(value, weights(b)[key]), key
    np.testing.assert_array_equal(a.danger(states), b.danger(states))
    np.testing.assert_array_equal(a.predict(states, deterministic=True)[0], b.predict(states, deterministic=True)[0])
    assert any(not torch.equal(v, weights(c)[k]) for k, v in weights(a).items())


@pytest.mark.parametrize(
    "env_id, message",
    [("Pendulum-v1", "Discrete action space.*DiscretizeAction"), ("Blackjack-v1", "flat Box observation")],
)
def test_unsupported_spaces_are_explained(env_id, message):
    with pytest.raises(ValueError, match=message):
        Survive(env_id)


def test_unknown_env_id_and_wrong_type():
    with pytest.raises(ValueError, match="cannot make env"):
        Survive("NoSuchEnv-v0")
    with pytest.raises(ValueError, match="gymnasium.Env"):
        Survive(42)  # type: ignore[arg-type]


class NaNAfter(gym.Wrapper):
    def __init__(self, env, steps):
        super().__init__(env)
        self.steps, self.count = steps, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.count += 1
        if self.count >= self.steps:
            obs = obs.copy()
            obs[2] = np.nan
        return obs, reward, terminated, truncated, info


def test_nan_observation_stops_with_clear_error_and_keeps_progress(tiny_config, tmp_path):
    agent = Survive(NaNAfter(gym.make("CartPole-v1"), 60), config=tiny_config, seed=0)
    with pytest.raises(ValueError, match=r"env.step \(training step 60\): observation contains nan at index \(0, 2\)"):
        agent.learn(100)
    assert agent.num_timesteps == 59 and agent.episodes >= 1  # what was learned is still there
    agent.save(tmp_path / "agent")


def test_predict_rejects_bad_observations(trained_agent):
    with pytest.raises(ValueError, match=r"shape \(4,\) or a batch \(n, 4\)"):
        trained_agent.predict(np.zeros(3))
    with pytest.raises(ValueError, match="inf"):
        trained_agent.danger(np.array([0.0, np.inf, 0.0, 0.0]))


def test_bad_learn_arguments(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    with pytest.raises(ValueError, match="total_timesteps"):
        agent.learn(-5)
    with pytest.raises(ValueError, match="callback"):
        agent.learn(5, callback=3)


def test_paper_preset_runs(tmp_path):
    agent = Survive(
        "CartPole-v1", config=SurviveConfig.paper(**{k: v for k, v in TINY.items() if "plan" not in k}), seed=0
    )
    agent.learn(100)
    assert agent.predict(np.zeros(4, np.float32), deterministic=True)[0] in (0, 1)
