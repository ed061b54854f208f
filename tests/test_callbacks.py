"""Callbacks as SB3 users know them: when they run, what they see, and when they stop learn."""

import gymnasium as gym
import numpy as np
import pytest

from survive import BaseCallback, CallbackList, EvalCallback, Survive
from survive.callbacks import as_callback
from survive.evaluation import evaluate, make_eval_envs
from tests.helpers import CORRIDOR, StateReader


class Recorder(BaseCallback):
    """Notes every hook it gets, and stops learn at ``stop_at`` steps (None: never)."""

    def __init__(self, name, log, stop_at=None):
        super().__init__()
        self.name, self.log, self.stop_at = name, log, stop_at

    def _init_callback(self):
        self.log.append((self.name, "init"))

    def _on_training_start(self):
        self.log.append((self.name, "start", self.num_timesteps, self.locals["total_timesteps"]))

    def _on_step(self):
        self.log.append((self.name, "step", self.num_timesteps))
        return self.stop_at is None or self.num_timesteps < self.stop_at

    def _on_training_end(self):
        self.log.append((self.name, "end", self.num_timesteps))


def test_every_callback_of_a_list_sees_every_hook_even_the_step_another_stops_at(tiny_config):
    log = []
    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(20)
    agent.learn(10, reset_num_timesteps=False, callback=CallbackList([Recorder("a", log, 23), Recorder("b", log)]))
    assert log[:4] == [("a", "init"), ("b", "init"), ("a", "start", 20, 10), ("b", "start", 20, 10)]
    steps = [entry for entry in log if entry[1] == "step"]
    assert steps == [(name, "step", t) for t in (21, 22, 23) for name in ("a", "b")]
    assert log[-2:] == [("a", "end", 23), ("b", "end", 23)]
    assert agent.num_timesteps == 23


def test_a_function_stops_learn_by_returning_false_and_only_then(tiny_config):
    seen = []
    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    agent.learn(30, callback=lambda step, _: seen.append(step["dones"][0]) or (None if len(seen) < 12 else False))
    assert agent.num_timesteps == 12
    assert len(seen) == 12
    agent.learn(5, callback=[lambda step, _: 0, lambda step, _: None])  # falsy is not False: go on
    assert agent.num_timesteps == 5


def test_callbacks_may_be_a_plain_list_and_any_member_stops_learning(tiny_config):
    calls = []

    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 7

    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    agent.learn(100, callback=[lambda step_locals, _: calls.append(1), StopAt()])
    assert agent.num_timesteps == 7
    assert len(calls) == 7


def test_callbacks_see_termination_and_truncation_apart(tiny_config):
    seen = []
    record = lambda step_locals, _: seen.append(  # noqa: E731
        (bool(step_locals["terminated"][0]), bool(step_locals["truncated"][0]), bool(step_locals["dones"][0]))
    )
    Survive(CORRIDOR, config=tiny_config, seed=0).learn(5, callback=record)
    assert seen[-1] == (False, True, True)
    assert seen[0] == (False, False, False)
    seen.clear()
    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(60, callback=record)
    assert agent.failures >= 1
    assert (True, False, True) in seen


def test_anything_else_as_a_callback_is_refused_by_name():
    with pytest.raises(ValueError, match="callback must be a BaseCallback, a function, a list of them or None, got 3"):
        as_callback(3)


def _driven(callback, model):
    """Drive a callback as learn does, for one step at ``model.num_timesteps``."""
    callback.init_callback(model)
    callback.on_training_start({"total_timesteps": 1})
    return callback.on_step({"dones": np.array([False])})


def test_eval_callback_stops_at_a_mean_return_equal_to_its_target_not_below():
    model = StateReader()  # passes the state back: every corridor episode scores 4
    model.num_timesteps = 10
    at = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=1, n_eval_episodes=2, seed=0, stop_at_return=4.0)
    above = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=1, n_eval_episodes=2, seed=0, stop_at_return=4.5)
    assert _driven(at, model) is False
    assert _driven(above, model) is True
    assert at.evaluations == [(10, 4.0, 0.0)]


def test_eval_callback_stops_training_once_the_return_is_reached(tiny_config):
    stop = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=10, n_eval_episodes=2, seed=0, stop_at_return=0.0)
    agent = Survive(CORRIDOR, config=tiny_config, seed=0).learn(100, callback=stop)
    assert agent.num_timesteps == 10
    assert len(stop.evaluations) == 1
    goes_on = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=10, n_eval_episodes=2, seed=0)
    assert Survive(CORRIDOR, config=tiny_config, seed=0).learn(30, callback=goes_on).num_timesteps == 30


def test_eval_callback_records_the_mean_and_spread_of_episodes_seeded_from_its_seed(capsys):
    model = StateReader()
    model.num_timesteps = 7
    callback = EvalCallback("CartPole-v1", eval_freq=1, n_eval_episodes=5, seed=40, verbose=1)
    assert _driven(callback, model) is True
    returns = evaluate(StateReader(), make_eval_envs("CartPole-v1", 5), 5, seed=40)
    assert returns.std() > 0
    assert callback.evaluations == [(7, float(returns.mean()), float(returns.std()))]
    assert f"step 7: eval return {returns.mean():.1f} +/- {returns.std():.1f}" in capsys.readouterr().out


@pytest.mark.parametrize("freq, episodes", [(0, 1), (1, 0), (-3, 5)])
def test_eval_callback_needs_a_step_and_an_episode(freq, episodes):
    with pytest.raises(ValueError, match="eval_freq and n_eval_episodes must be >= 1"):
        EvalCallback(gym.make("CartPole-v1"), eval_freq=freq, n_eval_episodes=episodes)


def test_the_progress_bar_shows_episodes_and_failures(capsys, tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(60, progress_bar=True)
    err = capsys.readouterr().err
    assert "60/60" in err
    assert f"episodes={agent.episodes}" in err
    assert f"failures={agent.failures}" in err


def test_eval_callback_takes_one_env_per_episode_and_by_default_20_episodes_every_250_steps():
    for envs in (2, 4):
        with pytest.raises(ValueError, match=f"EvalCallback: {envs} envs for 3 episodes; give one per episode"):
            EvalCallback(make_eval_envs(CORRIDOR, envs), n_eval_episodes=3)
    default = EvalCallback("CartPole-v1")
    assert (default.eval_freq, default.n_eval_episodes, len(default.eval_env)) == (250, 20, 20)


def test_eval_callback_is_quiet_unless_verbose(capsys):
    model = StateReader()
    _driven(EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=1, n_eval_episodes=2, seed=0), model)
    assert capsys.readouterr().out == ""


def test_the_progress_bar_counts_the_episode_that_ends_on_the_last_step(capsys, tiny_config):
    agent = Survive(CORRIDOR, config=tiny_config, seed=0)  # cut at 5 steps, never fails
    agent.learn(15, progress_bar=True)
    last = capsys.readouterr().err.rstrip().rsplit("\r", 1)[-1]  # the bar as it was left
    assert agent.episodes == 3
    assert "15/15" in last
    assert "episodes=3" in last


def test_eval_callback_accepts_one_step_and_one_episode():
    model = StateReader()
    one = EvalCallback(make_eval_envs(CORRIDOR, 1), eval_freq=1, n_eval_episodes=1, seed=0)
    assert _driven(one, model)
    assert one.evaluations == [(0, 4.0, 0.0)]


def test_a_callback_is_quiet_unless_made_verbose_as_in_sb3():
    assert BaseCallback().verbose == 0
    assert BaseCallback(verbose=2).verbose == 2
    assert EvalCallback(gym.make("CartPole-v1")).verbose == 0


def test_eval_callback_takes_one_env_per_episode_for_any_number_of_episodes():
    envs = [gym.make(CORRIDOR)] * 300  # past the small ints Python caches, where `is not` would differ from !=
    assert len(EvalCallback(envs, n_eval_episodes=300).eval_env) == 300
    with pytest.raises(ValueError, match="301 envs for 300 episodes"):
        EvalCallback(envs + envs[:1], n_eval_episodes=300)


def test_eval_callback_keeps_a_negative_first_mean_as_its_best_as_sb3s_does():
    model = StateReader()
    model.num_timesteps = 3
    envs = [gym.wrappers.TransformReward(env, lambda r: r - 10.0) for env in make_eval_envs(CORRIDOR, 2)]
    callback = EvalCallback(envs, eval_freq=1, n_eval_episodes=2, seed=0)
    assert callback.best_mean_reward == callback.last_mean_reward == -np.inf  # before any evaluation
    _driven(callback, model)
    assert callback.last_mean_reward < 0
    assert callback.best_mean_reward == callback.last_mean_reward
