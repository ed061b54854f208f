"""Continuous (Box) actions: their internal form, the action-conditioned model, the continuous planner,
and the agent end to end on an unstable system."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.actions import BoxActions, DiscreteActions, action_set
from survive.models import ConditionedTransitionModel, DangerModel
from survive.models.snapshot import ConditionedSnapshot, snapshot
from survive.planning import BoxSampler, GreedyPlanner, SequencePlanner, box_planner, make_planner
from tests.helpers import BALANCE, TINY, fit_transitions


def test_box_actions_scale_to_the_bounds_and_offer_grid_or_axis_candidates():
    actions = BoxActions(gym.spaces.Box(np.array([0, -4], np.float32), np.array([2, 4], np.float32)))
    np.testing.assert_allclose(
        actions.to_env(np.array([[-1.0, -1.0], [0.0, 0.5], [1.0, 3.0]])), [[0, -4], [1, 2], [2, 4]]
    )
    assert actions.to_env(np.array([[1.0, 0.0]])).dtype == np.float32
    # up to 3 dimensions the candidates are the grid {-1, 0, 1}^d, no push first
    assert actions.n_candidates == 9 and (actions.candidates[0] == 0).all()
    assert {tuple(c) for c in actions.candidates.tolist()} == {(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)}
    wide = BoxActions(gym.spaces.Box(-1, 1, (6,), np.float32))  # past that: no push, then each axis both ways
    np.testing.assert_array_equal(wide.candidates, np.concatenate([np.zeros((1, 6)), np.eye(6), -np.eye(6)]))
    assert wide.candidate_labels()[:3] == ["0", "+a0", "+a1"]
    draws = actions.random(np.random.default_rng(0), 1000)
    assert draws.shape == (1000, 2) and draws.min() >= -1 and draws.max() <= 1 and draws.min() < -0.99


def test_discrete_actions_keep_the_space_start():
    actions = action_set(gym.spaces.Discrete(3, start=-1))
    assert isinstance(actions, DiscreteActions) and actions.to_env(np.array([0]))[0] == -1
    np.testing.assert_array_equal(actions.encode(torch.tensor([2, 0])), [[0, 0, 1], [1, 0, 0]])


def _models(actions, hidden=(16,)):
    generator = torch.Generator().manual_seed(0)
    transition = ConditionedTransitionModel(2, actions, hidden, generator)
    transition.fit_normalizers(torch.randn(50, 2) * 3 + 1, torch.randn(50, 2) * 2)
    danger = DangerModel(2, (8,), 0.1, generator)
    danger.normalizer.fit(torch.randn(50, 2))
    torch.nn.init.normal_(danger.network.weights[-1])
    return transition, danger


@pytest.mark.parametrize("hidden", [(), (16,), (16, 8)])
def test_conditioned_snapshot_matches_the_torch_model(hidden):
    actions = BoxActions(gym.spaces.Box(-1, 1, (3,), np.float32))
    transition, danger = _models(actions, hidden)
    frozen = snapshot(transition, danger)
    assert isinstance(frozen, ConditionedSnapshot) and frozen.n_candidates == 27
    x = torch.randn(5, 2)
    with torch.no_grad():
        np.testing.assert_allclose(frozen.next_states_all(x.numpy()), transition.predict_all(x).numpy(), atol=1e-5)
        np.testing.assert_allclose(frozen.danger(x.numpy()), danger(x).numpy(), atol=1e-6)
        sequence = torch.rand(5, 4, 3) * 2 - 1  # float internal actions
        expected, state = [], x
        for t in range(4):
            state = transition(state, sequence[:, t])
            expected.append(state)
        np.testing.assert_allclose(
            frozen.rollout(x.numpy(), sequence.numpy()), torch.stack(expected).numpy(), atol=1e-4
        )
        # int sequences index the candidate actions
        indices = np.array([[1, 2, 0, 6]] * 5)
        as_floats = frozen.rollout(x.numpy(), actions.candidates[indices])
        np.testing.assert_allclose(frozen.rollout(x.numpy(), indices), as_floats, atol=1e-6)


def test_conditioned_model_learns_how_the_action_moves_the_state():
    actions = BoxActions(gym.spaces.Box(-1, 1, (1,), np.float32))
    model = ConditionedTransitionModel(1, actions, (32,), torch.Generator().manual_seed(0))
    states, pushes = torch.randn(512, 1), torch.rand(512, 1) * 2 - 1
    next_states = states + 0.5 * pushes  # the push, not the state, sets the change
    fit_transitions(model, states, pushes, next_states)
    with torch.no_grad():
        predicted = model(torch.tensor([[0.3], [0.3]]), torch.tensor([[-1.0], [1.0]]))
    np.testing.assert_allclose(predicted.numpy().ravel(), [-0.2, 0.8], atol=0.05)


class Slide:
    """A continuous stand-in for the models: the action moves the state; danger grows to the right of 0."""

    candidates = np.array([[0.0], [1.0], [-1.0]], np.float32)
    n_candidates = 3

    def next_states_all(self, states):
        return states[None] + self.candidates[:, None]

    def rollout(self, states, actions):
        pushes = self.candidates[actions] if np.issubdtype(actions.dtype, np.integer) else actions
        return (states[:, None] + np.cumsum(pushes, axis=1)).transpose(1, 0, 2).astype(np.float32)

    def danger_logits(self, states):
        return 3.0 * states[:, 0]

    def value_logits(self, states):
        return None  # no survival value


@pytest.mark.parametrize(
    "planner",
    [
        GreedyPlanner(box=True),
        box_planner(horizon=3, sequences=16),
        box_planner(horizon=3, sequences=16, iterations=3, elites=4, greedy_rollouts=True),
    ],
    ids=["greedy", "shooting", "cem"],
)
def test_continuous_planners_push_away_from_danger(planner):
    states = np.array([[0.5], [2.0]], np.float32)
    actions, plans = planner.plan(Slide(), states, np.random.default_rng(0))
    assert actions.shape == (2, 1) and plans.shape == (2, planner.plan_length, 1) and plans.dtype == np.float32
    assert (actions < -0.9).all()  # the hardest push left
    np.testing.assert_array_equal(plans[:, 0], actions)


def test_continuous_warm_start_keeps_the_previous_plan():
    planner = box_planner(horizon=3, sequences=2)
    previous = np.full((1, 3, 1), -1.0, np.float32)  # the best possible plan; two random samples rarely match it
    actions, plans = planner.plan(Slide(), np.array([[0.0]], np.float32), np.random.default_rng(0), previous)
    np.testing.assert_array_equal(plans[0, :2], previous[0, 1:])


def test_make_planner_picks_the_continuous_planners():
    greedy = make_planner(SurviveConfig(planner="greedy"), continuous=True)
    assert isinstance(greedy, GreedyPlanner) and greedy.box
    cem = make_planner(SurviveConfig(planner="cem", plan_iterations=4), continuous=True)
    assert isinstance(cem, SequencePlanner) and isinstance(cem.optimizer.sampler, BoxSampler)
    assert (cem.optimizer.iterations, cem.optimizer.crowded, cem.repeat_last) == (4, "append", True)
    shooting = make_planner(SurviveConfig(planner="shooting", plan_iterations=4), continuous=True)
    assert isinstance(shooting.optimizer.sampler, BoxSampler) and shooting.optimizer.iterations == 1


@pytest.fixture(scope="module")
def balancer():
    torch.set_num_threads(1)
    return Survive(BALANCE, config=SurviveConfig(**{**TINY, "transition_gradient_steps": 50}), seed=0).learn(1500)


def test_box_agent_predicts_actions_in_the_env_units(balancer):
    assert isinstance(balancer.models.transition, ConditionedTransitionModel)  # 'auto' for a Box
    action, plans = balancer.predict(np.array([0.5], np.float32), deterministic=True)
    assert action.shape == (1,) and action.dtype == np.float32 and balancer.action_space.contains(action)
    assert plans.shape == (1, balancer.config.plan_horizon, 1)
    batch, _ = balancer.predict(np.zeros((6, 1), np.float32), state=np.repeat(plans, 6, axis=0))
    assert batch.shape == (6, 1) and (np.abs(batch) <= 2).all()
    with pytest.raises(ValueError, match=r"floats in \[-1, 1\]"):
        balancer.predict(np.array([0.5], np.float32), state=plans * 3)


def test_box_agent_learns_to_push_against_the_fall(balancer):
    # once trained, it pushes left right of 0 and right left of 0, and survives the time limit
    actions, _ = balancer.predict(np.array([[0.6], [-0.6]], np.float32), deterministic=True)
    assert actions[0, 0] < 0 < actions[1, 0]
    from survive.evaluation import evaluate

    returns = evaluate(balancer, gym.make(BALANCE), 5, seed=10_000, pass_state=False)
    assert (returns == 100).all()


def test_box_agent_saves_and_loads(balancer, tmp_path):
    balancer.save(tmp_path / "agent")
    loaded = Survive.load(tmp_path / "agent")
    assert loaded.action_space == balancer.action_space
    states = np.linspace(-1, 1, 9, dtype=np.float32)[:, None]
    np.testing.assert_array_equal(
        loaded.predict(states, deterministic=True)[0], balancer.predict(states, deterministic=True)[0]
    )
    np.testing.assert_array_equal(loaded.replay.view("actions"), balancer.replay.view("actions"))


def test_a_mujoco_task_with_native_continuous_actions_trains_and_predicts():
    pytest.importorskip("mujoco")
    agent = Survive("InvertedPendulum-v5", config=SurviveConfig(**TINY), seed=0).learn(60)
    assert agent.failures >= 1 and agent.replay.view("actions").shape == (60, 1)
    action, _ = agent.predict(agent.env.reset(seed=1)[0], deterministic=True)
    assert agent.action_space.contains(action)


def test_grid_sampling_pushes_fully_or_not_at_all():
    actions = BoxActions(gym.spaces.Box(-1, 1, (2,), np.float32), grid=True)
    assert set(np.unique(actions.random(np.random.default_rng(0), 200))) == {-1.0, 0.0, 1.0}
    drawn = BoxSampler(grid=True).draw(np.random.default_rng(0), Slide(), None, (2, 64, 4))
    assert set(np.unique(drawn)) == {-1.0, 0.0, 1.0}
    uniform = BoxSampler().draw(np.random.default_rng(0), Slide(), None, (2, 64, 4))
    assert len(np.unique(uniform)) > 100


def test_the_agent_explores_on_the_grid_unless_told_otherwise():
    def explored(sampling):
        config = SurviveConfig(**TINY, epsilon_start=1.0, epsilon_end=1.0, plan_box_sampling=sampling)
        return np.unique(Survive(BALANCE, config=config, seed=0).learn(50).replay.view("actions"))

    assert set(explored("grid")) <= {-1.0, 0.0, 1.0}
    assert len(explored("uniform")) > 40
    with pytest.raises(ValueError, match="plan_box_sampling='cube' is invalid"):
        SurviveConfig(plan_box_sampling="cube")


class Target(Slide):
    """Safe only where the state lands at 0.6: the best push from s is 0.6 - s."""

    def danger_logits(self, states):
        return 50.0 * np.abs(states[:, 0] - 0.6) - 5.0


TARGET_STATES = np.linspace(-0.3, 0.3, 20, dtype=np.float32)[:, None]


def _cem_rounds(seed, smoothing=0.5, iterations=6):
    """The samples of each round of a continuous CEM on Target: (rounds) of (batch, drawn, 1, 1)."""
    planner = box_planner(1, 12, iterations=iterations, elites=3, smoothing=smoothing, warm_start=False)
    rounds = []
    sampler = planner.optimizer.sampler
    sample = sampler.draw

    def spy(*args):
        drawn = sample(*args)
        rounds.append(drawn[:, 3:].copy())  # past the forced candidate rows; the planner writes into drawn later
        return drawn

    sampler.draw = spy
    planner.plan(Target(), TARGET_STATES, np.random.default_rng(seed))
    return rounds


@pytest.mark.parametrize("seed, smoothing", [(0, 0.5), (1, 0.5), (2, 1.0), (3, 1.0)])
def test_continuous_cem_moves_its_samples_onto_the_safest_push_and_narrows_them(seed, smoothing):
    rounds = _cem_rounds(seed, smoothing)
    best = 0.6 - TARGET_STATES[:, 0]
    off = [float(np.abs(drawn.mean(axis=1)[:, 0, 0] - best).mean()) for drawn in rounds]
    spreads = [float(drawn.std(axis=1).mean()) for drawn in rounds]
    assert len(rounds) == 6 and off[0] > 0.2 and off[-1] < 0.08, off  # uniform at first, then around the best
    assert all(later < earlier for earlier, later in zip(spreads[1:], spreads[2:])), spreads


@pytest.mark.parametrize("sequences", [3, 4])
def test_the_warm_plan_joins_every_candidate_never_takes_one_s_place(sequences):
    class OnlyBack(Slide):
        """Only the last candidate (a push of -1) is safe; the previous plan (pushes of +1) is not."""

        def danger_logits(self, states):
            return np.where(states[:, 0] < -0.5, -10.0, 10.0)

    previous = np.ones((1, 1, 1), np.float32)
    planner = box_planner(horizon=1, sequences=sequences)  # the three candidates, and one draw with 4
    for seed in range(10):
        actions, _ = planner.plan(OnlyBack(), np.zeros((1, 1), np.float32), np.random.default_rng(seed), previous)
        assert actions.tolist() == [[-1.0]], seed


def test_box_sampling_reaches_the_continuous_planner():
    for sampling, grid in (("grid", True), ("uniform", False)):
        config = SurviveConfig(planner="shooting", plan_box_sampling=sampling)
        assert make_planner(config, continuous=True).optimizer.sampler.grid is grid
    drawn = BoxSampler(grid=True).draw(np.random.default_rng(0), Slide(), None, (2, 64, 4))
    for value in (-1.0, 0.0, 1.0):  # all three, in every row
        assert ((drawn[:, 3:] == value).mean(axis=(1, 2, 3)) > 0.2).all()


def test_continuous_persistence_repeats_the_whole_action_of_the_step_before():
    class Still(Slide):
        candidates = np.zeros((1, 2), np.float32)

    drawn = BoxSampler(persistence=0.8).draw(np.random.default_rng(0), Still(), None, (1, 200, 20))[:, 1:]
    repeated = np.all(drawn[:, :, 1:] == drawn[:, :, :-1], axis=-1)  # both dimensions at once
    moved = np.any(drawn[:, :, 1:] != drawn[:, :, :-1], axis=-1)
    assert 0.75 < repeated.mean() < 0.85 and np.array_equal(moved, ~repeated)


def test_the_continuous_planners_defaults_are_the_configs():
    config, planner = SurviveConfig(), box_planner(horizon=5, sequences=64, iterations=2)
    assert (planner.optimizer.elites, planner.optimizer.smoothing, planner.warm_start) == (
        config.plan_elites,
        config.plan_smoothing,
        config.plan_warm_start,
    )


def test_continuous_cem_adds_the_greedy_continuations_to_its_first_round_only(monkeypatch):
    from survive import planning

    scored = []
    score = planning.sequence_scores

    def spy(models, states, sequences, *args):
        scored.append(sequences.shape[1])
        return score(models, states, sequences, *args)

    monkeypatch.setattr(planning, "sequence_scores", spy)
    cem = box_planner(horizon=3, sequences=8, iterations=3, elites=2, warm_start=False, greedy_rollouts=True)
    cem.plan(Slide(), np.zeros((2, 1), np.float32), np.random.default_rng(0))
    assert scored == [3 + 8, 8, 8]  # the 3 candidates' greedy continuations, then the rounds' own samples
