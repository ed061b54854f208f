"""Each option does what it says: tests that fail if the agent ignores a config field or a callback rule.

Found by breaking one behaviour at a time (issue 12): these stayed green before. Tiny configs, fast.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import CallbackList, EvalCallback, Survive, SurviveConfig
from survive.callbacks import BaseCallback
from survive.evaluation import make_eval_envs
from tests.helpers import CORRIDOR, TINY


def test_epsilon_decays_linearly_over_its_steps_then_stays():
    config = SurviveConfig(**TINY, epsilon_start=1.0, epsilon_end=0.2, epsilon_decay_steps=100)
    agent = Survive("CartPole-v1", config=config, seed=0)
    assert agent.epsilon == 1.0
    agent.learn(50)
    assert agent.epsilon == pytest.approx(0.6)
    agent.learn(100, reset_num_timesteps=False)
    assert agent.epsilon == pytest.approx(0.2)
    # and the log records the epsilon each episode ended with
    logged = agent.logger.records[-1]
    expected = max(0.2, 1.0 - 0.8 * logged["timesteps"] / 100)
    assert logged["epsilon"] == pytest.approx(expected)


@pytest.mark.parametrize(
    ("field", "value", "attribute"),
    [
        ("plan_horizon", 7, "plan_length"),
        ("plan_sequences", 33, "optimizer.sequences"),
        ("plan_persistence", 0.4, "optimizer.sampler.persistence"),
        ("plan_score", "mean", "objective.score"),
        ("plan_discount", 0.9, "objective.discount"),
        ("plan_warm_start", False, "warm_start"),
        ("plan_greedy_rollouts", False, "greedy_rollouts"),
    ],
)
def test_every_planner_field_reaches_the_agents_planner(field, value, attribute):
    for planner in ("shooting", "cem"):
        agent = Survive("CartPole-v1", config=SurviveConfig(**{**TINY, field: value}, planner=planner), seed=0)
        reached = agent.planner
        for name in attribute.split("."):  # the planner, its search, or its objective
            reached = getattr(reached, name)
        assert reached == value, (planner, field)


def test_cem_fields_reach_the_planner():
    config = SurviveConfig(**TINY, planner="cem", plan_iterations=4, plan_elites=3, plan_smoothing=0.3)
    search = Survive("CartPole-v1", config=config, seed=0).planner.optimizer
    assert (search.iterations, search.elites, search.smoothing) == (4, 3, 0.3)


def test_plan_score_and_persistence_change_the_decisions():
    states = np.random.default_rng(0).normal(0, 0.05, (64, 4)).astype(np.float32)
    base = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0).learn(300)
    actions, plans = base.predict(states, deterministic=True)
    for change in ({"plan_score": "mean"}, {"plan_persistence": 0.9}):
        other = Survive.from_spaces(base.observation_space, base.action_space, base.config.replace(**change), seed=0)
        other.load_state_dict(*base.state_dict())
        _, other_plans = other.predict(states, deterministic=True)
        assert not np.array_equal(other_plans, plans), change
    # persistence makes plans repeat their actions more often
    persistent = Survive.from_spaces(
        base.observation_space, base.action_space, base.config.replace(plan_persistence=0.9), seed=0
    )
    persistent.load_state_dict(*base.state_dict())
    _, sticky = persistent.predict(states, deterministic=True)
    assert (np.diff(sticky, axis=1) == 0).mean() > (np.diff(plans, axis=1) == 0).mean()


def test_the_danger_backup_raises_labels_only_when_enabled():
    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0).learn(200)
    with torch.no_grad():
        agent.models.danger.network.biases[-1].fill_(8.0)  # every predicted next state looks deadly
    states = torch.from_numpy(agent.replay.view("states")[:32])
    labels = torch.zeros(32)
    with_backup = agent.models.danger_loss(states, labels)
    agent.models.config = agent.models.config.replace(danger_bootstrap=False)
    without = agent.models.danger_loss(states, labels)
    assert with_backup < without  # the backup raised the labels towards gamma * D(s') ~ gamma


def test_models_learn_from_episodes_cut_by_a_time_limit_too():
    agent = Survive(CORRIDOR, config=SurviveConfig(**TINY), seed=0)  # never fails, cut at 5 steps
    before = {k: v.clone() for k, v in agent.models.transition.state_dict().items()}
    agent.learn(20)
    assert agent.failures == 0 and agent.episodes == 4
    after = agent.models.transition.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_a_callback_list_stops_as_soon_as_one_callback_asks():
    class StopAt(BaseCallback):
        def __init__(self, step):
            super().__init__()
            self.step = step

        def _on_step(self):
            return self.num_timesteps < self.step

    class Always(BaseCallback):
        def _on_step(self):
            return True

    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0)
    agent.learn(100, callback=CallbackList([Always(), StopAt(7), Always()]))
    assert agent.num_timesteps == 7


def test_eval_callback_stops_training_once_the_return_is_reached():
    stop = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=10, n_eval_episodes=2, seed=0, stop_at_return=0.0)
    agent = Survive(CORRIDOR, config=SurviveConfig(**TINY), seed=0).learn(100, callback=stop)
    assert agent.num_timesteps == 10 and len(stop.evaluations) == 1
    goes_on = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=10, n_eval_episodes=2, seed=0)
    assert Survive(CORRIDOR, config=SurviveConfig(**TINY), seed=0).learn(30, callback=goes_on).num_timesteps == 30


def test_tensorboard_gets_the_episode_scalars(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0, log_dir=tmp_path).learn(100)
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"charts/episode_length", "charts/failures", "charts/epsilon"} <= tags
    assert len(events.Scalars("charts/episode_length")) >= 2


def test_a_loaded_agent_holds_the_same_memories_optimizers_and_generators(tmp_path):
    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0).learn(150)
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    (tensors, meta), (loaded_tensors, loaded_meta) = agent.state_dict(), loaded.state_dict()
    for group in ("weights", "memory"):
        assert tensors[group].keys() == loaded_tensors[group].keys()
        for name, tensor in tensors[group].items():
            assert torch.equal(tensor, loaded_tensors[group][name]), name
    assert meta == loaded_meta  # counters, NumPy generators, optimizer step counts
    # and so both go on identically
    agent.set_env(gym.make("CartPole-v1"))
    loaded.set_env(gym.make("CartPole-v1"))
    agent.learn(50, reset_num_timesteps=False)
    loaded.learn(50, reset_num_timesteps=False)
    for name, tensor in agent.state_dict()[0]["weights"].items():
        assert torch.equal(tensor, loaded.state_dict()[0]["weights"][name]), name


def test_continuing_learn_keeps_the_episode_in_progress():
    class Counting(gym.Wrapper):
        resets = 0

        def reset(self, **kwargs):
            Counting.resets += 1
            return self.env.reset(**kwargs)

    agent = Survive(Counting(gym.make(CORRIDOR)), config=SurviveConfig(**TINY), seed=0)
    agent.learn(3)
    agent.learn(2, reset_num_timesteps=False)  # steps 4 and 5 of the same 5-step episode
    assert Counting.resets == 2 and agent.episodes == 1  # one reset to start, one after the episode ended
    agent.learn(2)  # a fresh count starts a new episode
    assert Counting.resets == 3


def test_predict_plans_restarting_rows_from_scratch(trained_agent, states):
    _, plans = trained_agent.predict(states, deterministic=True)
    fresh, fresh_plans = trained_agent.predict(states, deterministic=True)
    restarted, restarted_plans = trained_agent.predict(
        states, state=plans[::-1].copy(), episode_start=np.ones(len(states), bool), deterministic=True
    )
    np.testing.assert_array_equal(restarted_plans, fresh_plans)  # the other episodes' plans are ignored
    warm, warm_plans = trained_agent.predict(states, state=plans[::-1].copy(), deterministic=True)
    assert not np.array_equal(warm_plans, fresh_plans)  # without episode_start, they are tried


def test_a_nan_from_step_leaves_no_stale_episode_either():
    from tests.helpers import Glitch

    env = Glitch(nan_step=30)
    agent = Survive(env, config=SurviveConfig(**TINY), seed=0)
    with pytest.raises(ValueError, match="training step 30"):
        agent.learn(100)
    resets, stored = env.resets, len(agent.replay)
    agent.learn(3, reset_num_timesteps=False)
    assert env.resets == resets + 1  # a new episode, not a step on from the state before the NaN
    assert len(agent.replay) == stored + 3


def test_callbacks_may_be_a_plain_list_and_any_member_stops_learning():
    calls = []

    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 7

    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0)
    agent.learn(100, callback=[lambda step_locals, _: calls.append(1), StopAt()])
    assert agent.num_timesteps == 7 and len(calls) == 7


def test_callbacks_see_termination_and_truncation_apart():
    seen = []
    record = lambda step_locals, _: seen.append(  # noqa: E731
        (bool(step_locals["terminated"][0]), bool(step_locals["truncated"][0]), bool(step_locals["dones"][0]))
    )
    Survive(CORRIDOR, config=SurviveConfig(**TINY), seed=0).learn(5, callback=record)
    assert seen[-1] == (False, True, True) and seen[0] == (False, False, False)  # Corridor is cut at 5 steps
    seen.clear()
    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0).learn(60, callback=record)
    assert agent.failures >= 1 and (True, False, True) in seen


def test_the_log_holds_both_losses_after_a_failure(tmp_path):
    from survive.plots.curves import read_progress

    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0, log_dir=tmp_path).learn(100)
    log = read_progress(tmp_path)
    assert agent.failures >= 1
    assert np.isfinite(log["transition_loss"][-1]) and np.isfinite(log["danger_loss"][-1])


def test_auto_picks_per_action_networks_for_discrete_and_conditioned_works_there_too(tmp_path):
    from survive.models import ConditionedTransitionModel, PerActionTransitionModel

    assert isinstance(Survive("CartPole-v1", config=SurviveConfig(**TINY)).models.transition, PerActionTransitionModel)
    config = SurviveConfig(**TINY, transition_model="conditioned")
    agent = Survive("CartPole-v1", config=config, seed=0).learn(120)
    assert isinstance(agent.models.transition, ConditionedTransitionModel)
    states = agent.replay.view("states")[:16]
    actions, _ = agent.predict(states, deterministic=True)
    assert set(actions.tolist()) <= {0, 1}
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    np.testing.assert_array_equal(loaded.predict(states, deterministic=True)[0], actions)


def test_a_new_agent_starts_with_the_danger_prior_everywhere():
    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY, danger_prior=0.05), seed=0)
    states = np.random.default_rng(0).normal(0, 1, (50, 4)).astype(np.float32)
    np.testing.assert_allclose(agent.danger(states), 0.05, rtol=1e-4)


def test_learn_runs_on_one_thread_by_default_and_restores_the_setting():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        seen = []
        agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0)  # no torch_threads given
        agent.learn(5, callback=lambda step_locals, _: seen.append(torch.get_num_threads()))
        assert set(seen) == {1} and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
