"""survive.diagnostics: the simulator and the env's rule in place of what Survive learns."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from survive import Survive
from survive.diagnostics import Counted, Judged, RuleDanger, SimulatorWorld, body_of, play, world_for
from survive.diagnostics.worlds import RULE_LOGIT

pytest.importorskip("mujoco")

BODIES = ["CartPole-v1", "InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Hopper-v5"]


def _random_episode(env_id: str, seed: int, steps: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first observation, the actions, the observations after them and the env's terminated flags."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    first, _ = env.reset(seed=seed)
    actions, seen, ends = [], [], []
    for _ in range(steps):
        action = env.action_space.sample()
        observation, _, terminated, truncated, _ = env.step(action)
        actions.append(action), seen.append(observation), ends.append(terminated)
        if terminated or truncated:
            break
    return np.asarray(first, np.float64), np.array(actions), np.array(seen, np.float64), np.array(ends)


@pytest.mark.parametrize("env_id", BODIES)
def test_the_simulator_set_from_an_observation_steps_as_the_env_does_and_its_rule_is_the_envs(env_id):
    body = body_of(env_id)
    for seed in range(3):
        first, actions, seen, ends = _random_episode(env_id, seed)
        visited = body.rollout(first[None], actions.reshape(1, len(actions), -1))[:, 0]
        np.testing.assert_allclose(visited, seen, atol=1e-6)
        np.testing.assert_array_equal(body.terminated(seen), ends)
        assert ends[-1] or len(ends) == 40  # the rule is seen to fire, or the episode ran its 40 steps
    # one step from each visited observation, decoded afresh, is the env's next one too
    np.testing.assert_allclose(body.step(seen[0], actions[1]), seen[1], atol=1e-5)


def test_the_rule_fires_on_some_random_episode_of_every_body():
    for env_id in BODIES:
        body = body_of(env_id)
        fired = [body.terminated(_random_episode(env_id, seed, 200)[2]).any() for seed in range(5)]
        assert any(fired), env_id


def test_the_double_pendulums_tip_height_is_mujocos():
    import mujoco

    body = body_of("InvertedDoublePendulum-v5")
    env = body.env
    for angles in ((0.0, 0.0), (0.3, -0.2), (1.0, 0.5), (-2.0, 2.5)):
        env.data.qpos[:] = [0.1, *angles]
        mujoco.mj_kinematics(env.model, env.data)
        observation = np.asarray(env._get_obs(), np.float64)
        assert body.tip_height(observation[None])[0] == pytest.approx(env.data.site_xpos[0][2], abs=1e-9)


def test_bodies_whose_observation_does_not_hold_the_state_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="Walker2d-v5 cannot be simulated.*clips joint velocities"):
        body_of("Walker2d-v5")
    with pytest.raises(ValueError, match="Acrobot-v1.*no simulator here.*InvertedDoublePendulum-v5 and Hopper-v5"):
        body_of("Acrobot-v1")


def test_the_rule_as_a_danger_map_is_a_step_and_graded_is_linear_between_rest_and_the_bound():
    body = body_of("CartPole-v1")
    states = np.array([[0.0, 0, 0, 0], [1.2, 0, 0, 0], [2.4, 0, 0, 0], [2.5, 0, 0, 0], [0.0, 0, -0.3, 0]])
    np.testing.assert_array_equal(RuleDanger(body).danger_logits(states), [-10, -10, -10, 10, 10])
    graded = RuleDanger(body, graded=True).danger_logits(states)
    np.testing.assert_allclose(graded[:3], [-RULE_LOGIT, 0.0, RULE_LOGIT], atol=1e-5)
    assert graded[3] > RULE_LOGIT  # past the bound, more dangerous still
    assert graded[4] > RULE_LOGIT
    assert RuleDanger(body, graded=True).danger_logits(np.array([[np.nan, 0, 0, 0]]))[0] == RULE_LOGIT
    assert RuleDanger(body).value_logits(states) is None


@pytest.mark.parametrize("env_id", ["CartPole-v1", "InvertedDoublePendulum-v5"])
def test_the_simulator_world_predicts_every_candidate_and_counts_what_it_rolled_out(env_id):
    agent = Survive(env_id, seed=0)
    body = body_of(env_id)
    world = Counted(SimulatorWorld(body, agent.actions, RuleDanger(body)))
    first = _random_episode(env_id, 0, 1)[0][None].astype(np.float32)
    after = world.next_states_all(first)
    assert after.shape == (agent.actions.n_candidates, 1, first.shape[1])
    for c in range(agent.actions.n_candidates):
        move = agent.actions.to_env(agent.actions.candidates[c : c + 1])[0]
        np.testing.assert_allclose(after[c, 0], body.step(first[0].astype(np.float64), move), atol=1e-6)
    assert after[0, 0].tolist() != after[1, 0].tolist()  # the candidates lead apart
    plans = np.zeros((1, 5), np.int64) if not agent.actions.continuous else np.zeros((1, 5, 1), np.float32)
    assert world.rollout(first, plans).shape == (5, 1, first.shape[1])
    assert world.model_steps == agent.actions.n_candidates + 5


def test_a_judged_world_moves_by_one_world_and_judges_by_the_other():
    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")
    simulator = SimulatorWorld(body, agent.actions, RuleDanger(body))
    graded = RuleDanger(body, graded=True)
    judged = Judged(simulator, graded)
    states = np.array([[1.2, 0, 0, 0]], np.float32)
    np.testing.assert_array_equal(judged.next_states_all(states), simulator.next_states_all(states))
    assert judged.danger_logits(states)[0] == pytest.approx(0.0, abs=1e-5)  # the graded judge's, not the rule's
    assert simulator.danger_logits(states)[0] == -RULE_LOGIT


def test_predict_through_the_agents_own_models_is_predict(trained_agent):
    agent = trained_agent
    observation = gym.make("CartPole-v1").reset(seed=3)[0]
    action, plans = agent.predict(observation, deterministic=True)
    through, plans_through = agent.predict_through(agent.models.snapshot(), observation, deterministic=True)
    assert action == through
    np.testing.assert_array_equal(plans, plans_through)


def test_with_the_simulator_and_a_graded_rule_the_planner_balances_cartpole_where_the_step_rule_does_not():
    # a measured property of the default planner (benchmarks/README.md, round 10): a danger that is 0 or
    # 1 ties every plan that survives the horizon, so it drifts into states no plan survives
    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")
    graded = play(agent, "CartPole-v1", world_for(agent, body, "true", "graded"), [300], max_steps=200)[0]
    assert graded.steps == 200
    assert not graded.terminated
    assert graded.model_steps_per_decision == 32 * 30 + 2 * 90  # 32 sequences, then the greedy continuations
    rule = play(agent, "CartPole-v1", world_for(agent, body, "true", "rule"), [300], max_steps=200)[0]
    assert rule.terminated
    assert rule.steps < 200


def test_learned_parts_need_a_trained_agent_and_the_choices_are_named():
    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")
    with pytest.raises(ValueError, match="needs a trained agent"):
        world_for(agent, body, "true", "learned")
    with pytest.raises(ValueError, match=r"model must be one of \('true', 'learned'\)"):
        world_for(agent, body, "perfect", "rule")


@pytest.mark.parametrize("env_id", BODIES)
def test_every_margin_is_1_at_the_envs_rest_pose(env_id):
    body = body_of(env_id)
    env = body.env
    if env_id == "CartPole-v1":
        rest = np.zeros(4)
    else:
        env.data.qpos[:], env.data.qvel[:] = env.init_qpos, 0.0
        import mujoco

        mujoco.mj_forward(env.model, env.data)
        rest = np.asarray(env._get_obs(), np.float64)
    np.testing.assert_allclose(body.margins(rest[None]), 1.0, atol=1e-9)


def test_an_observation_with_a_velocity_at_the_clip_is_counted_as_inexact():
    body = body_of("Hopper-v5")
    first = _random_episode("Hopper-v5", 0, 1)[0]
    body.set(first)
    assert body.inexact == 0
    for velocity in (9.99, 10.0, -10.0):
        clipped = first.copy()
        clipped[7] = velocity
        body.set(clipped)
    assert body.inexact == 2  # the two at the clip: their true velocity may have been larger


def test_the_world_for_each_choice_holds_the_parts_named(trained_agent):
    agent = trained_agent
    body = body_of("CartPole-v1")
    states = np.array([[0.0, 0, 0, 0], [2.5, 0, 0, 0], [1.0, 0.5, 0.1, 0]], np.float32)
    truth = "".join(["tr", "ue"])  # a string made at run time, as a command line's is: equal, not the same object
    for danger, expected in (
        ("rule", RuleDanger(body).danger_logits(states)),
        ("graded", RuleDanger(body, graded=True).danger_logits(states)),
        ("learned", agent.models.snapshot().danger_logits(states)),
    ):
        for model in (truth, "learned"):
            world = world_for(agent, body, model, danger)
            np.testing.assert_array_equal(world.danger_logits(states), expected)
            assert isinstance(world.dynamics, SimulatorWorld) == (model == "true"), (model, danger)


def test_each_episode_counts_its_own_inexact_decodes():
    agent = Survive("InvertedDoublePendulum-v5", seed=0)
    body = body_of("InvertedDoublePendulum-v5")
    episodes = play(agent, "InvertedDoublePendulum-v5", world_for(agent, body, "true", "rule"), [300, 301])
    assert body.inexact > 0  # falling, the planner's predictions pass the clip
    assert sum(episode.inexact for episode in episodes) == body.inexact
    assert all(episode.inexact > 0 for episode in episodes)


def test_a_value_fitted_on_the_simulator_grades_states_by_how_near_they_are_to_failing(tmp_path):
    from survive.diagnostics import FitSettings, FittedValue, fit_survival_value

    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")
    settings = FitSettings(rounds=4, episodes=2, targets=300, fit_steps=150, hidden=(32,))
    value, record = fit_survival_value("CartPole-v1", body, agent.actions, settings)
    assert len(record["rounds"]) == 4
    assert record["candidates"] == 2
    upright = np.zeros((1, 4))
    tilted = np.array([[0.0, 0.0, 0.18, 1.0]])  # near the 12-degree bound and falling further
    assert value.value_logits(tilted)[0] > value.value_logits(upright)[0] + 1.0
    value.save(tmp_path / "v.safetensors")
    again = FittedValue.load(tmp_path / "v.safetensors")
    states = np.random.default_rng(0).normal(0.0, 0.1, (20, 4))
    np.testing.assert_array_equal(again.value_logits(states), value.value_logits(states))
    # beside the rule, the planner's world scores with it; beside the agent's own danger map, it is refused
    world = world_for(agent, body, "true", "graded", value)
    np.testing.assert_array_equal(world.value_logits(states), value.value_logits(states))
    assert world_for(agent, body, "true", "graded").value_logits(states) is None
    with pytest.raises(ValueError, match="needs a trained agent"):
        world_for(agent, body, "true", "graded", "learned")
    agent.learn(50)
    # beside the agent's own danger map: the map is the agent's, the value the fitted one
    mixed = world_for(agent, body, "true", "learned", value)
    np.testing.assert_array_equal(mixed.danger_logits(states), agent.models.snapshot().danger_logits(states))
    np.testing.assert_array_equal(mixed.value_logits(states), value.value_logits(states))
    with pytest.raises(ValueError, match="'learned' takes the agent's own value"):
        world_for(agent, body, "true", "graded", "learned")  # this agent learned no value


def test_the_agents_own_value_can_be_judged_beside_the_rule():
    agent = Survive("CartPole-v1", seed=0, survival_value=True, plan_sequences=4, plan_horizon=3)
    agent.learn(60)
    body = body_of("CartPole-v1")
    states = np.random.default_rng(1).normal(0.0, 0.1, (8, 4)).astype(np.float32)
    world = world_for(agent, body, "true", "graded", "learned")
    np.testing.assert_array_equal(world.danger_logits(states), RuleDanger(body, graded=True).danger_logits(states))
    np.testing.assert_array_equal(world.value_logits(states), agent.models.snapshot().value_logits(states))


def test_a_fit_killed_part_way_goes_on_from_its_last_checkpoint(tmp_path, monkeypatch):
    from survive.diagnostics import FitSettings, fitted_value

    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")
    settings = FitSettings(rounds=6, episodes=1, targets=50, fit_steps=5, hidden=(8,))
    checkpoint = tmp_path / "fit.safetensors"
    played = []
    real = fitted_value._episode

    def dies_in_round_5(*args, **kwargs):
        if len(played) == 4:  # one episode a round: rounds 1-4 done (checkpoints after 2 and 4)
            raise KeyboardInterrupt
        played.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(fitted_value, "_episode", dies_in_round_5)
    with pytest.raises(KeyboardInterrupt):
        fitted_value.fit_survival_value(
            "CartPole-v1", body, agent.actions, settings, checkpoint=checkpoint, checkpoint_every=2
        )
    monkeypatch.setattr(fitted_value, "_episode", lambda *a, **k: (played.append(1), real(*a, **k))[1])
    value, record = fitted_value.fit_survival_value(
        "CartPole-v1", body, agent.actions, settings, checkpoint=checkpoint, checkpoint_every=2
    )
    assert len(record["rounds"]) == 6
    assert len(played) == 6  # rounds 5 and 6 only were played again
    assert not list(tmp_path.glob("*.tmp"))
    longer = FitSettings(rounds=8, episodes=1, targets=50, fit_steps=5, hidden=(8,))  # a finished fit, extended
    _, extended = fitted_value.fit_survival_value("CartPole-v1", body, agent.actions, longer, checkpoint=checkpoint)
    assert len(extended["rounds"]) == 8
    assert len(played) == 8
    other = FitSettings(rounds=6, episodes=2, targets=50, fit_steps=5, hidden=(8,))
    with pytest.raises(ValueError, match="holds a fit with other settings"):
        fitted_value.fit_survival_value("CartPole-v1", body, agent.actions, other, checkpoint=checkpoint)


def test_a_fit_that_keeps_the_best_returns_the_value_whose_episodes_stood_longest(monkeypatch):
    from survive.diagnostics import FitSettings, fitted_value

    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")

    def fit(keep):  # both fits see the same episodes
        lengths, rng = iter([3, 40, 5, 5]), np.random.default_rng(0)  # round 1's, played by round 0's value, longest
        monkeypatch.setattr(fitted_value, "_episode", lambda *a, **k: rng.normal(0.0, 0.05, (next(lengths), 4)))
        settings = FitSettings(rounds=4, episodes=1, targets=30, fit_steps=20, hidden=(8,), keep=keep)
        return fitted_value.fit_survival_value("CartPole-v1", body, agent.actions, settings)

    best, record = fit("best")
    last, _ = fit("last")
    assert record["kept_round"] == 0
    assert record["kept_round_steps"] == 40
    states = np.random.default_rng(1).normal(0.0, 0.1, (10, 4))
    assert not np.allclose(best.value_logits(states), last.value_logits(states))
    with pytest.raises(ValueError, match="keep must be 'last' or 'best'"):
        fitted_value.fit_survival_value("CartPole-v1", body, agent.actions, FitSettings(keep="first"))


def test_a_resumed_fit_keeps_the_best_round_from_before_it_was_killed(tmp_path, monkeypatch):
    from survive.diagnostics import FitSettings, fitted_value

    agent = Survive("CartPole-v1", seed=0)
    body = body_of("CartPole-v1")
    lengths, rng = iter([3, 40, 5, 5]), np.random.default_rng(0)

    def episode(*args, **kwargs):
        n = next(lengths, None)
        if n is None:
            raise KeyboardInterrupt  # killed in round 5, after the checkpoint of round 4
        return rng.normal(0.0, 0.05, (n, 4))

    monkeypatch.setattr(fitted_value, "_episode", episode)
    settings = FitSettings(rounds=6, episodes=1, targets=30, fit_steps=5, hidden=(8,), keep="best")
    checkpoint = tmp_path / "fit.safetensors"
    with pytest.raises(KeyboardInterrupt):
        fitted_value.fit_survival_value(
            "CartPole-v1", body, agent.actions, settings, checkpoint=checkpoint, checkpoint_every=2
        )
    lengths = iter([5, 5])
    _, record = fitted_value.fit_survival_value(
        "CartPole-v1", body, agent.actions, settings, checkpoint=checkpoint, checkpoint_every=2
    )
    assert record["kept_round"] == 0
    assert record["kept_round_steps"] == 40
