import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import BaseCallback, EvalCallback, Survive, SurviveConfig
from tests.helpers import BALANCE, CORRIDOR, TINY, Glitch, progress_rows


def test_learn_returns_self_and_counts_steps(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    assert agent.learn(np.int64(120)) is agent
    assert agent.num_timesteps == 120
    assert agent.episodes >= 1
    assert agent.failures >= 1
    agent.learn(30, reset_num_timesteps=False)
    assert agent.num_timesteps == 150
    agent.learn(10)
    assert agent.num_timesteps == 10


def test_continuing_learn_keeps_the_episode_in_progress(tiny_config):
    class Counting(gym.Wrapper):
        resets = 0

        def reset(self, **kwargs):
            Counting.resets += 1
            return self.env.reset(**kwargs)

    agent = Survive(Counting(gym.make(CORRIDOR)), config=tiny_config, seed=0)
    agent.learn(3)
    agent.learn(2, reset_num_timesteps=False)  # steps 4 and 5 of the same 5-step episode
    assert Counting.resets == 2
    assert agent.episodes == 1
    agent.learn(2)  # a fresh count starts a new episode
    assert Counting.resets == 3


def test_keyword_overrides_and_env_instance():
    agent = Survive(gym.make("CartPole-v1"), seed=0, reverse_horizon=7, **{k: v for k, v in TINY.items()})
    assert agent.config.reverse_horizon == 7
    assert agent.env_id == "CartPole-v1"


def test_predict_single_and_batch(trained_agent, states):
    action, plans = trained_agent.predict(states[0], deterministic=True)
    assert np.ndim(action) == 0
    assert trained_agent.action_space.contains(int(action))
    assert plans.shape == (1, trained_agent.config.plan_horizon)
    assert plans[0, 0] == action
    actions, plans = trained_agent.predict(states, deterministic=True)
    assert actions.shape == (32,)
    assert set(actions.tolist()) <= {0, 1}
    # the plans go back in as SB3's recurrent state; a finished episode's plan is dropped
    again, _ = trained_agent.predict(states, state=plans, episode_start=np.ones(32, bool), deterministic=True)
    assert again.shape == (32,)
    with pytest.raises(ValueError, match="plans returned by the previous call"):
        trained_agent.predict(states, state=plans[:, :2])


@pytest.mark.parametrize("planner", ["shooting", "cem"])
def test_a_batch_of_greedy_decisions_equals_the_same_decisions_one_by_one(tiny_config, states, planner):
    # what lets an evaluation step all its episodes through one predict call and score what users get
    agent = Survive("CartPole-v1", config=tiny_config.replace(planner=planner, plan_persistence=0.5), seed=0)
    agent.learn(200)
    batch, plans = agent.predict(states, deterministic=True)
    alone = [agent.predict(state, deterministic=True) for state in states]
    np.testing.assert_array_equal(batch, [action for action, _ in alone])
    np.testing.assert_array_equal(plans, np.concatenate([plan for _, plan in alone]))
    # warm-started from the plans, with some rows starting a new episode
    restart = np.arange(len(states)) % 3 == 0
    warm, _ = agent.predict(states, state=plans, episode_start=restart, deterministic=True)
    one_by_one = [
        agent.predict(state, state=None if start else plan[None], deterministic=True)[0]
        for state, plan, start in zip(states, plans, restart)
    ]
    np.testing.assert_array_equal(warm, one_by_one)


def test_a_batch_of_box_decisions_equals_the_same_decisions_one_by_one(tiny_config):
    from tests.helpers import Balance

    agent = Survive(Balance(), config=tiny_config, seed=0).learn(20)  # early: many ties, broken at random
    states = np.random.default_rng(0).uniform(-0.5, 0.5, (12, *agent.obs_shape)).astype(np.float32)
    batch, _ = agent.predict(states, deterministic=True)
    np.testing.assert_array_equal(batch, np.stack([agent.predict(s, deterministic=True)[0] for s in states]))


def test_planned_dangers_are_what_the_planner_foresees_after_each_first_action(trained_agent, states, tiny_config):
    planned = trained_agent.planned_dangers(states)
    assert planned.shape == (32, 2)
    assert ((planned >= 0) & (planned <= 1)).all()
    one_step = trained_agent.danger(trained_agent.predict_next_states(states).reshape(-1, 4)).reshape(2, 32).T
    # the worst danger along a rollout includes its first state's, and looks further
    assert (planned >= one_step - 1e-6).all()
    assert (planned > one_step + 1e-3).any()
    greedy = Survive.from_spaces(
        trained_agent.observation_space, trained_agent.action_space, trained_agent.config.replace(planner="greedy")
    )
    greedy.load_state_dict(*trained_agent.state_dict())
    np.testing.assert_allclose(greedy.planned_dangers(states), one_step, rtol=1e-5, atol=1e-6)  # the paper's rule
    # the one-step rule needs no rollout, so linear transition models (no hidden layer) work too
    linear = Survive("CartPole-v1", config=tiny_config.replace(planner="greedy", transition_hidden=()), seed=0)
    assert linear.learn(40).planned_dangers(states).shape == (32, 2)


def test_danger_shape_and_range(trained_agent, states):
    danger = trained_agent.danger(states)
    assert danger.shape == (32,)
    assert danger.dtype == np.float32
    assert ((danger >= 0) & (danger <= 1)).all()
    assert trained_agent.danger(states[0]) == pytest.approx(danger[0])


def test_a_new_agent_starts_with_the_danger_prior_everywhere(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config.replace(danger_prior=0.05), seed=0)
    states = np.random.default_rng(0).normal(0, 1, (50, 4)).astype(np.float32)
    np.testing.assert_allclose(agent.danger(states), 0.05, rtol=1e-4)


def test_failures_teach_danger(trained_agent):
    # states where the last episodes failed are more dangerous than their safe beginnings
    dangerous = trained_agent.danger_memory.dangerous.view("states")
    safe = trained_agent.danger_memory.safe.view("states")
    assert trained_agent.danger(dangerous).mean() > trained_agent.danger(safe).mean()


def test_truncation_is_never_danger(tiny_config):
    env = gym.wrappers.TimeLimit(gym.make("CartPole-v1").unwrapped, max_episode_steps=5)
    agent = Survive(env, config=tiny_config.replace(reverse_horizon=2), seed=0).learn(50)
    assert agent.failures == 0
    assert len(agent.danger_memory.dangerous) == 0
    # each 5-step episode has 6 states; the last reverse_horizon + 1 = 3 are unknown, 3 are safe
    assert len(agent.danger_memory.safe) == 10 * 3


def test_models_learn_from_episodes_cut_by_a_time_limit_too(tiny_config):
    agent = Survive(CORRIDOR, config=tiny_config, seed=0)  # never fails, cut at 5 steps
    before = {k: v.clone() for k, v in agent.models.transition.state_dict().items()}
    agent.learn(20)
    assert agent.failures == 0
    assert agent.episodes == 4
    after = agent.models.transition.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_forgetful_memory_keeps_only_last_failure(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config.replace(keep_danger_memory=False), seed=0).learn(200)
    assert len(agent.danger_memory.dangerous) <= agent.config.reverse_horizon + 1


def test_evaluate_policy_from_stable_baselines3(trained_agent):
    from stable_baselines3.common.evaluation import evaluate_policy

    mean, std = evaluate_policy(trained_agent, gym.make("CartPole-v1"), n_eval_episodes=2)
    assert mean > 0
    assert std >= 0


def test_callback_can_stop_learning_and_sees_steps(tiny_config):
    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 25

    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(100, callback=StopAt())
    assert agent.num_timesteps == 25
    seen = []
    agent.learn(5, callback=lambda locals_, globals_: seen.append(locals_["actions"]))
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


def test_tensorboard_gets_the_episode_scalars(tmp_path, tiny_config):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    Survive("CartPole-v1", config=tiny_config, seed=0, log_dir=tmp_path).learn(100)
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"charts/episode_length", "charts/failures", "charts/epsilon"} <= tags
    assert len(events.Scalars("charts/episode_length")) >= 2


def test_the_log_holds_both_losses_after_a_failure(tmp_path, tiny_config):
    from survive.plots.curves import read_progress

    agent = Survive("CartPole-v1", config=tiny_config, seed=0, log_dir=tmp_path).learn(100)
    log = read_progress(tmp_path)
    assert agent.failures >= 1
    assert np.isfinite(log["transition_loss"][-1])
    assert np.isfinite(log["danger_loss"][-1])


def test_unsupported_spaces_are_explained():
    with pytest.raises(ValueError, match="Box observation space.*FlattenObservation"):
        Survive("Blackjack-v1")  # a Tuple of Discretes
    unbounded = gym.spaces.Box(-np.inf, np.inf, (2,))
    with pytest.raises(ValueError, match="bounded Box action space.*RescaleAction"):
        Survive.from_spaces(gym.spaces.Box(-1, 1, (3,)), unbounded)
    with pytest.raises(ValueError, match="Discrete or a bounded Box action space"):
        Survive.from_spaces(gym.spaces.Box(-1, 1, (3,)), gym.spaces.MultiBinary(3))
    with pytest.raises(ValueError, match="transition_model='per_action' needs a Discrete action space"):
        Survive.from_spaces(
            gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (1,)), SurviveConfig(transition_model="per_action")
        )


def test_unknown_env_id_and_wrong_type():
    with pytest.raises(ValueError, match="cannot make env"):
        Survive("NoSuchEnv-v0")
    with pytest.raises(ValueError, match="gymnasium.Env"):
        Survive(42)  # type: ignore[arg-type]


def test_auto_picks_per_action_networks_for_discrete_and_conditioned_works_there_too(tmp_path, tiny_config):
    from survive.models import ConditionedTransitionModel, PerActionTransitionModel

    assert isinstance(Survive("CartPole-v1", config=tiny_config).models.transition, PerActionTransitionModel)
    config = tiny_config.replace(transition_model="conditioned")
    agent = Survive("CartPole-v1", config=config, seed=0).learn(120)
    assert isinstance(agent.models.transition, ConditionedTransitionModel)
    states = agent.replay.view("states")[:16]
    actions, _ = agent.predict(states, deterministic=True)
    assert set(actions.tolist()) <= {0, 1}
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    np.testing.assert_array_equal(loaded.predict(states, deterministic=True)[0], actions)


def test_a_nan_observation_stops_learn_naming_its_step_and_entry_and_the_next_learn_starts_a_new_episode(
    tiny_config, tmp_path
):
    env = Glitch(nan_step=60, nan_index=2)
    agent = Survive(env, config=tiny_config, seed=0)
    with pytest.raises(
        ValueError, match=r"env.step \(training step 60\): observation contains nan at \(flattened\) index \(0, 2\)"
    ):
        agent.learn(100)
    assert agent.num_timesteps == 59
    assert agent.episodes >= 1
    agent.save(tmp_path / "agent")
    resets, stored = env.resets, len(agent.replay)
    agent.learn(3, reset_num_timesteps=False)
    assert env.resets == resets + 1  # a new episode, not a step on from the state before the NaN
    assert len(agent.replay) == stored + 3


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


def test_deterministic_predict_gives_the_same_action_on_every_call(trained_agent, states):
    first, plans = trained_agent.predict(states, deterministic=True)
    for _ in range(3):
        again, again_plans = trained_agent.predict(states, deterministic=True)
        np.testing.assert_array_equal(again, first)
        np.testing.assert_array_equal(again_plans, plans)
    single = [int(trained_agent.predict(states[0], deterministic=True)[0]) for _ in range(5)]
    assert len(set(single)) == 1


def test_deterministic_plans_differ_between_observations(trained_agent, states):
    # the samples are seeded by the observation too, so each decision does not reuse one fixed set
    plans = [trained_agent.predict(s, deterministic=True)[1][0] for s in states[:8]]
    assert len({p.tobytes() for p in plans}) > 1


def test_predicting_and_evaluating_never_shift_training(tiny_config, states):
    quiet = Survive("CartPole-v1", config=tiny_config, seed=4).learn(150)
    busy = Survive("CartPole-v1", config=tiny_config, seed=4)
    busy.learn(60, callback=lambda *_: bool(busy.predict(states) is not None))  # stochastic predicts mid-training
    busy.predict(states, deterministic=True)
    busy.learn(90, reset_num_timesteps=False)
    assert [r["length"] for r in busy.logger.records] == [r["length"] for r in quiet.logger.records]
    np.testing.assert_array_equal(busy.danger(states), quiet.danger(states))


def test_stochastic_predict_explores_with_epsilon(tiny_config, states):
    always = Survive("CartPole-v1", config=tiny_config.replace(epsilon_start=1.0, epsilon_end=1.0), seed=0)
    greedy = always.predict(np.repeat(states, 8, axis=0), deterministic=True)[0]
    explored = always.predict(np.repeat(states, 8, axis=0), deterministic=False)[0]
    assert 0.3 < (explored != greedy).mean() < 0.7  # random actions: half of them differ from the plan's
    never = Survive("CartPole-v1", config=tiny_config.replace(epsilon_start=0.0, epsilon_end=0.0), seed=0)
    batch = np.repeat(states, 8, axis=0)
    assert (never.predict(batch)[0] != never.predict(batch, deterministic=True)[0]).mean() < 0.5


def test_epsilon_decays_linearly_over_its_steps_then_stays(tiny_config):
    config = tiny_config.replace(epsilon_start=1.0, epsilon_end=0.2, epsilon_decay_steps=100)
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


def test_episode_start_plans_those_rows_from_scratch(trained_agent, states):
    _, fresh_plans = trained_agent.predict(states, deterministic=True)
    others = fresh_plans[::-1].copy()  # plans of other episodes
    _, restarted_plans = trained_agent.predict(
        states, state=others, episode_start=np.ones(len(states), bool), deterministic=True
    )
    np.testing.assert_array_equal(restarted_plans, fresh_plans)  # the other episodes' plans are ignored
    _, warm_plans = trained_agent.predict(states, state=others, deterministic=True)
    assert not np.array_equal(warm_plans, fresh_plans)  # without episode_start, they are tried
    # some rows restarting, the others warm-started: an all-zero plan, shifted, competes in every warm row
    warm = np.zeros_like(fresh_plans[:4])
    restart = np.array([True, False, True, False])
    actions, new_plans = trained_agent.predict(states[:4], state=warm, episode_start=restart, deterministic=True)
    fresh_rows, fresh_rows_plans = trained_agent.predict(states[:4][restart], deterministic=True)
    np.testing.assert_array_equal(new_plans[restart], fresh_rows_plans)
    np.testing.assert_array_equal(actions[restart], fresh_rows)


def test_from_spaces_predicts_and_learns_once_given_an_env(tiny_config, states):
    env = gym.make("CartPole-v1")
    agent = Survive.from_spaces(env.observation_space, env.action_space, config=tiny_config, seed=0)
    assert agent.predict(states, deterministic=True)[0].shape == (32,)
    with pytest.raises(ValueError, match="no env to learn in"):
        agent.learn(10)
    agent.set_env(env)
    assert agent.learn(20).num_timesteps == 20
    with pytest.raises(ValueError, match="do not match"):
        agent.set_env("Acrobot-v1")
    with pytest.raises(ValueError, match="from_spaces"):
        Survive(None)  # type: ignore[arg-type]


def test_state_dict_round_trip_in_memory(trained_agent, tiny_config, states):
    tensors, meta = trained_agent.state_dict()
    json_ready = __import__("json").loads(__import__("json").dumps(meta))
    copy = Survive.from_spaces(trained_agent.observation_space, trained_agent.action_space, config=tiny_config, seed=9)
    copy.load_state_dict(tensors, json_ready)
    assert copy.num_timesteps == trained_agent.num_timesteps
    assert copy.failures == trained_agent.failures
    np.testing.assert_array_equal(copy.danger(states), trained_agent.danger(states))
    np.testing.assert_array_equal(copy.danger_memory.labelled()[0], trained_agent.danger_memory.labelled()[0])
    assert copy.random.training.bit_generator.state == trained_agent.random.training.bit_generator.state
    assert copy.random.predict.bit_generator.state == trained_agent.random.predict.bit_generator.state
    del tensors["memory"]["torch_rng"]
    with pytest.raises(KeyError):
        copy.load_state_dict(tensors, json_ready)


@pytest.mark.parametrize("threads, inside", [("not given", 1), (1, 1), (None, 2)])
def test_learn_runs_on_its_own_torch_threads_one_unless_told_and_restores_the_setting(tiny_config, threads, inside):
    given = {} if threads == "not given" else {"torch_threads": threads}  # None: the library's own setting
    seen = []
    torch.set_num_threads(2)
    try:
        agent = Survive("CartPole-v1", config=tiny_config, seed=0, **given)
        agent.learn(5, callback=lambda *_: seen.append(torch.get_num_threads()))
        assert set(seen) == {inside}
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(1)


def test_callback_locals_follow_sb3_keys(tiny_config):
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("CartPole-v1"))
    seen = []
    Survive(env, config=tiny_config, seed=0).learn(60, callback=lambda locals_, _: seen.append(locals_))
    assert {"new_obs", "actions", "rewards", "dones", "terminated", "truncated", "infos"} <= set(seen[0])
    ends = [s for s in seen if s["dones"][0]]
    assert ends
    assert all("episode" in s["infos"][0] for s in ends)
    assert all(s["new_obs"].shape == (1, 4) for s in seen)


class ReusedBuffer(gym.Wrapper):
    """Returns one float32 array for every observation, overwritten in place (as some envs do)."""

    def __init__(self, env):
        super().__init__(env)
        self.buffer = np.zeros(4, np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.buffer[:] = obs
        return self.buffer, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.buffer[:] = obs
        return self.buffer, reward, terminated, truncated, info


def test_an_env_that_reuses_its_observation_buffer_is_stored_step_by_step(tiny_config):
    agent = Survive(ReusedBuffer(gym.make("CartPole-v1")), config=tiny_config, seed=0).learn(60)
    states, _ = agent.danger_memory.labelled()
    assert len(np.unique(states, axis=0)) == len(states)  # no episode's states collapsed into its last one


def test_grid_and_bool_observations_are_flattened_and_cast(tiny_config):
    from tests.helpers import GridWorld

    agent = Survive(GridWorld(), config=tiny_config.replace(reverse_horizon=1), seed=0).learn(30)
    assert agent.obs_shape == (2, 3)
    assert agent.obs_dim == 6
    assert agent.replay.view("states").dtype == np.float32
    assert agent.replay.view("states").max() == 1.0
    grid = GridWorld().reset()[0]
    action, _ = agent.predict(grid, deterministic=True)
    assert np.ndim(action) == 0
    assert agent.predict(np.stack([grid, grid, grid]), deterministic=True)[0].shape == (3,)
    assert np.ndim(agent.danger(grid)) == 0
    assert agent.danger(np.stack([grid, grid])).shape == (2,)
    # flattened states (as the plots make them) are the same states
    assert agent.danger(grid.reshape(-1)) == agent.danger(grid)
    with pytest.raises(ValueError, match=r"shape \(2, 3\) or a batch \(n, 2, 3\), got shape \(5,\)"):
        agent.predict(np.zeros(5))


@pytest.mark.parametrize("ratio, expected", [(None, [7, 7]), (0.5, [2, 3]), (10.0, [7, 7])])
def test_gradient_steps_follow_the_episode_length(ratio, expected, tiny_config):
    # two episodes of 3 and 5 steps: ceil(0.5 * 3) = 2 and ceil(0.5 * 5) = 3 gradient steps, at most 7
    config = tiny_config.replace(transition_gradient_steps=7, gradient_steps_per_env_step=ratio)
    agent = Survive("CartPole-v1", config=config, seed=0)
    agent.replay.add(np.zeros(4, np.float32), 0, np.ones(4, np.float32))
    steps = []
    for length in (3, 5):
        before = (
            agent.models.transition_optimizer.state_dict()["state"].get(0, {}).get("step", torch.tensor(0.0)).item()
        )
        agent.models.update(agent.experience.memories, length)
        steps.append(int(agent.models.transition_optimizer.state_dict()["state"][0]["step"].item() - before))
    assert steps == expected


def test_predict_plans_on_one_blas_thread_and_restores_the_setting(trained_agent, states):
    from threadpoolctl import ThreadpoolController

    blas = ThreadpoolController().select(user_api="blas")
    seen = []
    plan = trained_agent.planner.plan
    # every BLAS loaded (NumPy's, and SciPy's, which numba loads), each library's count
    trained_agent.planner.plan = lambda *a: seen.append([i["num_threads"] for i in blas.info()]) or plan(*a)
    try:
        with blas.limit(limits=2):
            trained_agent.predict(states, deterministic=True)
            after = [i["num_threads"] for i in blas.info()]
    finally:
        del trained_agent.planner.plan
    assert seen == [[1] * len(after)]
    assert after == [2] * len(after)


def test_a_discrete_space_with_a_start_is_learned_predicted_and_saved_in_its_own_numbers(tmp_path, tiny_config):
    class Shifted(gym.ActionWrapper):  # CartPole's actions renumbered 5 and 6
        def __init__(self, env):
            super().__init__(env)
            self.action_space = gym.spaces.Discrete(2, start=5)

        def action(self, action):
            assert action in (5, 6), action
            return int(action) - 5

    seen = []
    agent = Survive(Shifted(gym.make("CartPole-v1")), config=tiny_config, seed=0)
    agent.learn(60, callback=lambda local, _: seen.append(int(local["actions"][0])) or True)
    assert set(seen) <= {5, 6}
    assert set(np.unique(agent.replay.view("actions"))) <= {0, 1}
    states = np.zeros((3, 4), np.float32)
    actions, plans = agent.predict(states, deterministic=True)
    assert set(actions.tolist()) <= {5, 6}
    assert plans.min() >= 0
    assert plans.max() <= 1
    again, _ = agent.predict(states, state=plans, episode_start=np.array([True, False, False]), deterministic=True)
    assert set(again.tolist()) <= {5, 6}
    with pytest.raises(ValueError, match="one bool per observation"):
        agent.predict(states, state=plans, episode_start=np.array([True, False]))
    agent.save(tmp_path / "agent")
    loaded = Survive.load(tmp_path / "agent", env=Shifted(gym.make("CartPole-v1")))
    np.testing.assert_array_equal(loaded.predict(states, deterministic=True)[0], actions)


def test_the_log_and_verbose_lines_give_each_episodes_length_and_whether_it_failed(tiny_config, tmp_path, capsys):
    env = gym.make("CartPole-v1", max_episode_steps=12)  # some episodes fail, some reach the limit
    agent = Survive(env, config=tiny_config, seed=0, log_dir=tmp_path, verbose=1).learn(150)
    agent.logger.flush()
    rows = progress_rows(tmp_path)
    ends = [int(r["timesteps"]) for r in rows]
    assert [int(r["length"]) for r in rows] == [b - a for a, b in zip([0, *ends], ends)]  # steps since the last end
    failed = [r["failed"] == "1" for r in rows]
    assert any(failed)
    assert not all(failed)
    printed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("episode ")]
    expected = [
        f"episode {i + 1}: {r['length']} steps, {'failed' if f else 'survived'}"
        for i, (r, f) in enumerate(zip(rows, failed))
    ]
    assert printed == expected


def _given_a_new_env(agent):
    """Give ``agent`` a new CartPole env that notes the seed of each reset; returns those seeds (filled as
    the agent learns) and the seed the agent's generator will draw for it next."""
    import copy

    env = gym.make("CartPole-v1")
    given = []
    original = env.reset
    env.reset = lambda seed=None, options=None: given.append(seed) or original(seed=seed, options=options)
    agent.set_env(env)
    return given, int(copy.deepcopy(agent.random.training).integers(2**31))


def test_an_env_given_later_is_seeded_once_from_the_agents_own_generator(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(20)
    given, expected = _given_a_new_env(agent)  # expected: its next draw, over every seed an env takes
    agent.learn(40, reset_num_timesteps=False)
    assert given[0] == expected
    assert expected > 1
    assert all(s is None for s in given[1:])


def test_box_actions_are_planned_on_the_grid_only_when_asked(tiny_config):
    env = gym.make("Pendulum-v1")
    for sampling, grid in (("grid", True), ("uniform", False)):
        assert Survive(env, config=tiny_config.replace(plan_box_sampling=sampling)).actions.grid is grid


def test_gradient_steps_per_env_step_follow_each_episodes_length_in_learn(tmp_path, tiny_config):
    config = tiny_config.replace(transition_gradient_steps=10_000, gradient_steps_per_env_step=0.5)
    agent = Survive(gym.make("CartPole-v1", max_episode_steps=15), config=config, seed=0, log_dir=tmp_path).learn(80)
    agent.logger.flush()
    lengths = [int(row["length"]) for row in progress_rows(tmp_path)]
    steps = agent.models.transition_optimizer.state_dict()["state"][0]["step"].item()
    assert len(lengths) >= 3
    assert steps == sum(-(-length // 2) for length in lengths)


def test_a_box_plan_passed_back_is_accepted_and_one_outside_the_box_is_refused(tiny_config):
    agent = Survive("Pendulum-v1", config=tiny_config, seed=0).learn(30)
    obs = np.zeros(3, np.float32)
    _, plan = agent.predict(obs, deterministic=True)
    assert plan.shape == (1, agent.planner.plan_length, 1)
    assert np.all(np.abs(plan) <= 1)
    edge = np.where(plan >= 0, 1.0, -1.0).astype(plan.dtype)  # on the bounds themselves
    agent.predict(obs, state=edge, deterministic=True)
    for bad in (plan * 0 + 1.5, plan * np.nan):
        with pytest.raises(ValueError, match=r"floats in \[-1, 1\]"):
            agent.predict(obs, state=bad, deterministic=True)


def test_learns_warnings_point_at_the_line_that_called_learn(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config.replace(failure="never"), seed=0)
    with pytest.warns(UserWarning, match="no episode can fail") as record:
        agent.learn(5)
    assert record[0].filename == __file__


@pytest.mark.parametrize("epsilon", [0.0, 0.2, 1.0])
def test_a_stochastic_decision_replaces_the_planned_action_with_probability_epsilon(tiny_config, states, epsilon):
    agent = Survive("CartPole-v1", config=tiny_config.replace(epsilon_start=epsilon, epsilon_end=epsilon), seed=0)
    plan = agent.planner.plan

    def always_left(*args):
        actions, plans = plan(*args)
        return np.zeros_like(actions), plans

    agent.planner.plan = always_left
    actions, _ = agent.predict(np.repeat(states, 64, axis=0))  # 2,048 decisions
    # a random action is one of the two, so it differs from the plan half the time it is taken
    assert abs(actions.mean() - epsilon / 2) < 0.03


def test_only_the_very_first_episode_is_seeded_with_the_agents_seed(tiny_config):
    agent = Survive(gym.make("CartPole-v1", max_episode_steps=5), config=tiny_config, seed=7).learn(20)
    assert agent.episodes > 0
    given, expected = _given_a_new_env(agent)
    agent.learn(10)  # the step count starts again, the agent's history does not
    assert given[0] == expected != 7


def test_learn_is_quiet_by_default_and_warns_only_when_no_episode_can_fail(tiny_config, capsys):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default failure ('terminated') on CartPole: nothing to warn about
        Survive("CartPole-v1", config=tiny_config, seed=0).learn(30)
    captured = capsys.readouterr()
    assert captured.err == ""
    assert captured.out == ""


def test_the_agent_explores_on_the_grid_unless_told_otherwise(tiny_config):
    def explored(sampling):
        config = tiny_config.replace(epsilon_start=1.0, epsilon_end=1.0, plan_box_sampling=sampling)
        return np.unique(Survive(BALANCE, config=config, seed=0).learn(50).replay.view("actions"))

    assert set(explored("grid")) <= {-1.0, 0.0, 1.0}
    assert len(explored("uniform")) > 40
    with pytest.raises(ValueError, match="plan_box_sampling='cube' is invalid"):
        SurviveConfig(plan_box_sampling="cube")


def test_a_mujoco_task_with_native_continuous_actions_trains_and_predicts(tiny_config):
    pytest.importorskip("mujoco")
    agent = Survive("InvertedPendulum-v5", config=tiny_config, seed=0).learn(60)
    assert agent.failures >= 1
    assert agent.replay.view("actions").shape == (60, 1)
    action, _ = agent.predict(agent.env.reset(seed=1)[0], deterministic=True)
    assert agent.action_space.contains(action)


@pytest.mark.learning
def test_box_agent_learns_to_push_against_the_fall(tiny_config):
    from survive.evaluation import evaluate

    balancer = Survive(BALANCE, config=tiny_config.replace(transition_gradient_steps=50), seed=0).learn(1500)
    # once trained, it pushes left right of 0 and right left of 0, and survives the time limit
    actions, _ = balancer.predict(np.array([[0.6], [-0.6]], np.float32), deterministic=True)
    assert actions[0, 0] < 0 < actions[1, 0]
    returns = evaluate(balancer, gym.make(BALANCE), 5, seed=10_000, pass_state=False)
    assert (returns == 100).all()


def test_set_planning_changes_how_a_trained_agent_decides_and_nothing_it_learned(trained_agent, states):
    weights = {k: v.clone() for k, v in trained_agent.models.danger.state_dict().items()}
    _, plans = trained_agent.predict(states, deterministic=True)
    trained_agent.set_planning(planner="greedy")
    actions, greedy_plans = trained_agent.predict(states, deterministic=True)
    assert plans.shape[1] == trained_agent.config.plan_horizon != 1
    assert greedy_plans.shape == (len(states), 1)
    assert trained_agent.config.planner == "greedy"
    assert trained_agent.models.config.planner == "shooting"  # the models keep the config they learn with
    best = trained_agent.planned_dangers(states).argmin(axis=1)
    np.testing.assert_array_equal(actions, best)  # the one-step rule, without ties in these states
    assert all(torch.equal(v, trained_agent.models.danger.state_dict()[k]) for k, v in weights.items())
    with pytest.raises(ValueError, match=r"\['gamma'\] are not planning fields"):
        trained_agent.set_planning(gamma=0.5)
    with pytest.raises(ValueError, match="plan_horizon=0 is invalid"):
        trained_agent.set_planning(plan_horizon=0)


@pytest.mark.parametrize("keep", [True, False])
def test_the_danger_memory_keeps_every_failed_episode_unless_told_to_keep_only_the_last(tiny_config, keep):
    agent = Survive("CartPole-v1", tiny_config.replace(keep_danger_memory=keep), seed=0)
    states = np.zeros((4, 4), np.float32)
    for _ in range(2):  # two failed episodes of three steps: four dangerous states each
        agent.observe_episode(states, np.array([0, 1, 0]), 1.0, True, False)
    assert len(agent.danger_memory.dangerous) == (8 if keep else 4)


def test_learn_refuses_a_negative_step_count(tiny_config):
    with pytest.raises(ValueError, match="total_timesteps must be an integer >= 0, got -1"):
        Survive("CartPole-v1", tiny_config).learn(-1)


def test_an_observed_episode_is_judged_on_its_last_observation(tiny_config):
    from survive.failure import FAILURES, register_failure

    register_failure("test_ends_right", lambda end: bool(end.observation[0] > 0))
    try:
        agent = Survive("CartPole-v1", tiny_config.replace(failure="test_ends_right"), seed=0)
        states = np.array([[-1.0, 0, 0, 0], [0.0, 0, 0, 0], [1.0, 0, 0, 0]], np.float32)  # ends right of 0
        agent.observe_episode(states, np.array([1, 1]), 1.0, True, False)
        assert agent.failures == 1
        agent.observe_episode(states[::-1].copy(), np.array([0, 0]), 1.0, True, False)  # ends left of it
        assert agent.failures == 1
    finally:
        FAILURES.pop("test_ends_right")


def test_survive_imports_no_optional_extra_to_learn():
    import subprocess
    import sys

    extras = "('stable_baselines3', 'ray', 'optuna')"
    code = f"import sys, survive.agent; print(sorted(m for m in {extras} if m in sys.modules))"
    assert (
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "[]"
    )


def test_a_state_whose_plans_name_no_candidate_action_is_refused(trained_agent, states):
    _, plans = trained_agent.predict(states[:2], deterministic=True)
    for bad in (2, 7, -1):  # CartPole has two candidate actions: 0 and 1
        wrong = plans.copy()
        wrong[0, 3] = bad
        with pytest.raises(ValueError, match=r"integers in \[0, 2\) of shape \(2, 4\)"):
            trained_agent.predict(states[:2], state=wrong, deterministic=True)
