"""Planners on fake models that make their behaviour obvious: ``LineWorld`` and its variants for discrete
actions, ``Slide`` and ``Target`` for box actions; and how the config builds the planner."""

import numpy as np
import pytest

from survive import Survive
from survive.config import SurviveConfig
from survive.models.logits import log_danger, sigmoid
from survive.planning import (
    BoxSampler,
    CategoricalSampler,
    GreedyPlanner,
    LeastDanger,
    SequencePlanner,
    TreePlanner,
    WorldModel,
    danger_limit,
    foreseen_danger,
    greedy_continuations,
    join,
    lookahead_scores,
    make_planner,
    pick_least,
    sample_sequences,
    sequence_planner,
    shifted,
    uniform,
)
from survive.planning.samplers import persist
from tests.helpers import sequence_scores


class LineWorld:
    """A stand-in for the models: action 0 moves left, 1 right; danger grows to the right of 0."""

    n_candidates = 2

    def next_states_all(self, states):
        return np.stack([states - 1.0, states + 1.0])

    def rollout(self, states, actions):
        steps = np.where(actions == 1, 1.0, -1.0).cumsum(axis=1).T[..., None]
        return states[None] + steps.astype(np.float32)

    def danger_logits(self, states):
        return np.maximum(states[:, 0], 0.0)

    def value_logits(self, states):
        return None  # no survival value

    def policy_logits(self, states):
        return None  # no amortized policy


class Corridor(LineWorld):
    """Safe only at 0 and 1: from 0, the one safe plan alternates right and left."""

    def danger_logits(self, states):
        return np.where((states[:, 0] < -0.5) | (states[:, 0] > 1.5), 10.0, -10.0)


PLANNERS = [
    GreedyPlanner(),
    sequence_planner(horizon=3, sequences=16),
    sequence_planner(horizon=3, sequences=16, iterations=2, elites=4),
    TreePlanner(depth=3),
]


def test_models_satisfy_the_protocol():
    model: WorldModel = LineWorld()  # a structural type: the fake needs no base class
    assert model.n_candidates == 2


def test_pick_least_breaks_ties_at_random():
    rng = np.random.default_rng(0)
    picks = [pick_least(np.array([[0.3, 0.1, 0.1, 0.5]]), rng)[0] for _ in range(200)]
    assert set(picks) == {1, 2}
    assert pick_least(np.array([[2.0, 1.0], [0.0, 1.0]]), rng).tolist() == [1, 0]


@pytest.mark.parametrize("planner", PLANNERS, ids=["greedy", "shooting", "cem", "tree"])
def test_every_planner_moves_away_from_danger_and_returns_its_plan(planner):
    states = np.array([[2.0], [5.0]], dtype=np.float32)
    actions, plans = planner.plan(LineWorld(), states, np.random.default_rng(1))
    assert actions.tolist() == [0, 0]
    assert plans.shape == (2, planner.plan_length)
    assert plans.dtype == np.int64
    assert (plans[:, 0] == actions).all()


def test_shooting_tries_every_first_action_even_with_two_sequences():
    states = np.array([[3.0]], dtype=np.float32)
    planner = sequence_planner(horizon=1, sequences=2)
    actions = {int(planner.plan(LineWorld(), states, np.random.default_rng(s))[0][0]) for s in range(10)}
    assert actions == {0}


def test_warm_start_keeps_a_good_plan():
    # one sequence besides the forced first actions: the shifted previous plan must be among them
    states = np.array([[0.5]], dtype=np.float32)
    previous = np.zeros((1, 4), dtype=np.int64)  # all-left: the safest plan
    for name, warm in (("shooting", sequence_planner(4, 3)), ("cem", sequence_planner(4, 3, iterations=1, elites=1))):
        _, plans = warm.plan(LineWorld(), states, np.random.default_rng(0), previous)
        assert plans[0, :3].tolist() == [0, 0, 0], name
    # without the warm start, three random sequences almost never find all-left
    cold = sequence_planner(4, 3, warm_start=False)
    found = [cold.plan(LineWorld(), states, np.random.default_rng(s), previous)[1][0, :3].tolist() for s in range(20)]
    assert found.count([0, 0, 0]) < 20


def test_cem_refines_towards_a_plan_that_random_sampling_misses():
    # staying inside the corridor for 8 steps needs the one alternating plan of 256; discounting makes
    # a later failure score better, which is what lets the rounds climb towards it
    states = np.zeros((1, 1), dtype=np.float32)
    safe = lambda plan: sequence_scores(Corridor(), states, plan[None, None])[0, 0] < -5  # noqa: E731
    # the same number of rollouts for both: 4 rounds of 32 against 128 at once
    later = LeastDanger(discount=0.9)
    shooting = sequence_planner(horizon=8, sequences=128, objective=later, warm_start=False)
    cem = sequence_planner(
        horizon=8, sequences=32, iterations=4, elites=4, smoothing=0.7, objective=later, warm_start=False
    )
    found = {
        name: sum(safe(planner.plan(Corridor(), states, np.random.default_rng(s))[1][0]) for s in range(20))
        for name, planner in (("shooting", shooting), ("cem", cem))
    }
    assert found["cem"] >= 15 > found["shooting"], found


def test_discount_prefers_the_later_failure():
    states = np.zeros((1, 1), dtype=np.float32)
    # both sequences reach x = 3 (the same worst danger): the first after 3 steps, the second after 5
    sequences = np.array([[[1, 1, 1, 0, 0, 0, 0], [0, 1, 1, 1, 1, 0, 0]]])
    flat = sequence_scores(LineWorld(), states, sequences, "max", discount=1.0)
    discounted = sequence_scores(LineWorld(), states, sequences, "max", discount=0.8)
    assert flat[0, 0] == pytest.approx(flat[0, 1])
    assert discounted[0, 1] < discounted[0, 0]


class Cliff(LineWorld):
    """Sure failure (logit 30, D = 1 - 1e-13) right of x = 1.5: 'max' scores any sequence that gets there 0."""

    def danger_logits(self, states):
        return np.where(states[:, 0] > 1.5, 30.0, -30.0)


def test_the_survival_score_tells_a_near_sure_failure_from_a_far_one_where_max_cannot():
    states = np.zeros((1, 1), dtype=np.float32)
    # both reach the cliff: the first at step 2 and stays (5 steps there), the second at its last step
    sequences = np.array([[[1, 1, 1, 1, 1, 1], [1, 0, 1, 0, 1, 1]]])
    worst = sequence_scores(Cliff(), states, sequences, "max")
    assert worst[0, 0] == worst[0, 1] > -1e-12  # both saturate at log D = 0
    survival = sequence_scores(Cliff(), states, sequences, "survival")
    np.testing.assert_allclose(survival, [[5 * 30.0, 30.0]], rtol=1e-9)
    objective = LeastDanger("survival")
    assert all(pick_least(objective(Cliff(), states, sequences), np.random.default_rng(k)) == 1 for k in range(5))


def test_the_survival_score_is_minus_the_log_chance_of_surviving_every_step_and_the_value():
    class Valued(LineWorld):
        def value_logits(self, states):
            return np.full(len(states), -1.0)

    states = np.array([[0.0]], dtype=np.float32)
    sequences = np.array([[[1, 1, 0]]])  # visits x = 1, 2, 1: danger logits 1, 2, 1, then the value's -1
    survived = (1 - sigmoid(np.array([1.0, 2.0, 1.0]))).prod()
    score = sequence_scores(LineWorld(), states, sequences, "survival")
    np.testing.assert_allclose(foreseen_danger(score, "survival"), [[1 - survived]], rtol=1e-12)
    discounted = sequence_scores(LineWorld(), states, sequences, "survival", discount=0.5)
    np.testing.assert_allclose(discounted, [[np.log1p(np.e) + 0.5 * np.log1p(np.e**2) + 0.25 * np.log1p(np.e)]])
    valued = sequence_scores(Valued(), states, sequences, "survival")
    np.testing.assert_allclose(foreseen_danger(valued, "survival"), [[1 - survived * (1 - sigmoid(np.array(-1.0)))]])
    assert danger_limit(0.3, "survival") == pytest.approx(-np.log(0.7))
    assert foreseen_danger(np.array([danger_limit(0.3, "survival")]), "survival") == pytest.approx([0.3])


def test_persistent_sequences_repeat_actions_and_follow_the_distribution():
    rng = np.random.default_rng(0)
    plain = sample_sequences(rng, uniform(1, 20, 2), 500, 0.0)
    sticky = sample_sequences(rng, uniform(1, 20, 2), 500, 0.9)
    switches = lambda s: (np.diff(s, axis=2) != 0).mean()  # noqa: E731
    assert switches(sticky) < 0.1 < 0.4 < switches(plain)
    assert sticky[0, :2, 0].tolist() == [0, 1]
    skewed = np.tile([0.1, 0.0, 0.9], (1, 20, 1))
    draws = sample_sequences(rng, skewed, 1000, 0.0)[:, 3:]  # past the forced first actions
    assert (draws != 1).all()
    assert 0.85 < (draws == 2).mean() < 0.95


@pytest.mark.parametrize("persistence", [0.0, 0.6])
def test_compiled_sampling_draws_the_sequences_numpys_calls_drew(persistence):
    # the formulation before the compiled loop: the same draws, the same sequences
    def reference(rng, probs, n, persistence):
        cumulative = np.cumsum(probs, axis=2)[:, None]
        sequences = np.minimum(
            (rng.random((len(probs), n, probs.shape[1], 1)) > cumulative).sum(axis=3), probs.shape[2] - 1
        )
        sequences = persist(rng, sequences, persistence)
        sequences[:, : min(probs.shape[2], n), 0] = np.arange(min(probs.shape[2], n))
        return sequences

    probs = np.random.default_rng(3).dirichlet(np.ones(4), size=(5, 12))  # (batch, horizon, n_actions)
    compiled = sample_sequences(np.random.default_rng(9), probs, 40, persistence)
    np.testing.assert_array_equal(compiled, reference(np.random.default_rng(9), probs, 40, persistence))
    assert compiled.dtype == np.int64


def test_make_planner_follows_the_config():
    assert isinstance(make_planner(SurviveConfig(planner="greedy")), GreedyPlanner)
    cem = make_planner(SurviveConfig(planner="cem", plan_iterations=4, plan_horizon=7, plan_elites=3))
    assert isinstance(cem, SequencePlanner)
    assert cem.plan_length == 7
    assert (cem.optimizer.iterations, cem.optimizer.elites) == (4, 3)
    shooting = make_planner(SurviveConfig(planner="shooting", plan_discount=0.9, plan_warm_start=False))
    assert isinstance(shooting.optimizer.sampler, CategoricalSampler)
    assert shooting.optimizer.iterations == 1
    assert type(shooting.objective) is LeastDanger
    assert shooting.objective.discount == 0.9
    assert not shooting.warm_start


def test_make_planner_picks_the_continuous_planners():
    greedy = make_planner(SurviveConfig(planner="greedy"), continuous=True)
    assert isinstance(greedy, GreedyPlanner)
    assert greedy.box
    cem = make_planner(SurviveConfig(planner="cem", plan_iterations=4), continuous=True)
    assert isinstance(cem, SequencePlanner)
    assert isinstance(cem.optimizer.sampler, BoxSampler)
    assert cem.optimizer.iterations == 4
    shooting = make_planner(SurviveConfig(planner="shooting", plan_iterations=4), continuous=True)
    assert isinstance(shooting.optimizer.sampler, BoxSampler)
    assert shooting.optimizer.iterations == 1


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
def test_every_planner_field_reaches_the_agents_planner(field, value, attribute, tiny_config):
    for planner in ("shooting", "cem"):
        agent = Survive("CartPole-v1", config=tiny_config.replace(**{field: value}, planner=planner), seed=0)
        reached = agent.planner
        for name in attribute.split("."):  # the planner, its search, or its objective
            reached = getattr(reached, name)
        assert reached == value, (planner, field)


def test_cem_fields_reach_the_planner(tiny_config):
    config = tiny_config.replace(planner="cem", plan_iterations=4, plan_elites=3, plan_smoothing=0.3)
    search = Survive("CartPole-v1", config=config, seed=0).planner.optimizer
    assert (search.iterations, search.elites, search.smoothing) == (4, 3, 0.3)


def test_plan_score_and_persistence_change_the_decisions(tiny_config):
    states = np.random.default_rng(0).normal(0, 0.05, (64, 4)).astype(np.float32)
    base = Survive("CartPole-v1", config=tiny_config, seed=0).learn(300)
    actions, plans = base.predict(states, deterministic=True)
    for change in ({"plan_score": "mean"}, {"plan_score": "survival"}, {"plan_persistence": 0.9}):
        other = Survive.from_spaces(base.observation_space, base.action_space, base.config.replace(**change), seed=0)
        other.load_state_dict(*base.state_dict())
        _, other_plans = other.predict(states, deterministic=True)
        assert not np.array_equal(other_plans, plans), change

    def repeats(persistence):
        """How often the plans' actions repeat the step before, planned with this persistence."""
        agent = Survive.from_spaces(
            base.observation_space, base.action_space, base.config.replace(plan_persistence=persistence), seed=0
        )
        agent.load_state_dict(*base.state_dict())
        return (np.diff(agent.predict(states, deterministic=True)[1], axis=1) == 0).mean()

    assert repeats(0.9) > repeats(0.0)  # persistence makes plans repeat their actions more often


class Pendulum(LineWorld):
    """Unstable: the state runs away unless pushed back every step (x' = 2x -/+ 1); safe within |x| < 2."""

    def next_states_all(self, states):
        return np.stack([2 * states - 1.0, 2 * states + 1.0])

    def rollout(self, states, actions):
        x, visited = states.astype(np.float32), []
        for step in range(actions.shape[1]):
            x = 2 * x + np.where(actions[:, step : step + 1] == 1, 1.0, -1.0)
            visited.append(x)
        return np.stack(visited)

    def danger_logits(self, states):
        return 5.0 * (np.abs(states[:, 0]) - 2.0)  # graded: below 0 (D < 0.5) inside |x| < 2


def survived(scores):
    return scores < np.log(0.5)  # no state along the sequence reached D = 0.5


def test_greedy_continuations_follow_the_one_step_rule_after_each_first_action():
    states = np.array([[0.5]], dtype=np.float32)
    sequences = greedy_continuations(Pendulum(), states, 6)
    assert sequences.shape == (1, 2, 6)
    assert sequences[0, :, 0].tolist() == [0, 1]
    # after pushing left from 0.5 (to 0) or right (to 2: already lost), each step pushes back towards 0
    assert survived(sequence_scores(Pendulum(), states, sequences)[0]).tolist() == [True, False]


def test_greedy_rollouts_find_the_plan_that_random_sequences_miss():
    # balancing for 12 steps needs the right push at every step: 1 random sequence in 4,096 does it
    states = np.array([[0.4]], dtype=np.float32)
    plain = sequence_planner(horizon=12, sequences=16, warm_start=False)
    closed = sequence_planner(horizon=12, sequences=16, warm_start=False, greedy_rollouts=True)
    survives = lambda planner, s: survived(  # noqa: E731
        sequence_scores(Pendulum(), states, planner.plan(Pendulum(), states, np.random.default_rng(s))[1][:, None])
    )[0, 0]
    assert sum(survives(closed, s) for s in range(10)) == 10
    assert sum(survives(plain, s) for s in range(10)) <= 1


def test_a_planner_acts_on_the_first_step_of_its_plan_when_the_plan_turns():
    # from 0 in the corridor the one safe plan alternates, so a plan's first and second actions differ
    states = np.zeros((1, 1), dtype=np.float32)
    later = LeastDanger(discount=0.9)
    planners = {
        "cem": sequence_planner(horizon=4, sequences=32, iterations=3, elites=4, objective=later, warm_start=False),
        "shooting": sequence_planner(horizon=4, sequences=64, objective=later, warm_start=False),
    }
    for name, planner in planners.items():
        actions, plans = planner.plan(Corridor(), states, np.random.default_rng(0))
        assert plans[0, 0] != plans[0, 1], name
        assert actions.tolist() == [plans[0, 0]], name


def test_the_mean_score_is_the_mean_discounted_danger_along_the_sequence():
    states = np.array([[0.0]], dtype=np.float32)
    sequences = np.array([[[1, 1, 0], [0, 0, 0]]])  # visits x = 1, 2, 1 and x = -1, -2, -3
    scores = sequence_scores(LineWorld(), states, sequences, "mean", discount=0.5)
    sigmoid = lambda x: 1 / (1 + np.exp(-np.asarray(x, dtype=float)))  # noqa: E731  # danger logits max(x, 0)
    right = (sigmoid(1) + 0.5 * sigmoid(2) + 0.25 * sigmoid(1)) / 3
    left = (1 + 0.5 + 0.25) * sigmoid(0) / 3
    np.testing.assert_allclose(scores, [[right, left]], rtol=1e-6)


def test_a_draw_past_the_last_cumulative_probability_still_picks_the_last_action():
    class Late:
        """A generator whose draws all lie at the top of [0, 1): past a cumulative sum rounded below 1."""

        def random(self, shape):
            return np.full(shape, np.nextafter(1.0, 0.0))

    probs = np.tile([0.2, 0.2, 0.3, 0.3 - 1e-9], (1, 5, 1))  # what smoothed frequencies can sum to
    sequences = sample_sequences(Late(), probs, 5, 0.0)
    assert sequences[:, 4:].tolist() == [[[3] * 5]]  # the last action, not an index past it


def test_cem_joins_the_greedy_continuations_in_its_first_round():
    states = np.array([[0.4]], dtype=np.float32)
    cem = sequence_planner(horizon=12, sequences=16, iterations=1, elites=4, warm_start=False, greedy_rollouts=True)
    plans = [cem.plan(Pendulum(), states, np.random.default_rng(s))[1] for s in range(10)]
    assert all(survived(sequence_scores(Pendulum(), states, plan[:, None]))[0, 0] for plan in plans)


class RightIsSafe(LineWorld):
    """Safe only right of 0: from 0, the one safe first action is 1."""

    def danger_logits(self, states):
        return np.where(states[:, 0] > 0.5, -10.0, 10.0)


def test_cems_best_so_far_takes_a_random_samples_place_never_a_first_actions():
    # three sequences of one step: the two first actions and one random; the previous plan (left) is unsafe
    cem = sequence_planner(horizon=1, sequences=3, iterations=1, elites=1)
    states, previous = np.zeros((1, 1), np.float32), np.zeros((1, 1), np.int64)
    chosen = [int(cem.plan(RightIsSafe(), states, np.random.default_rng(s), previous)[0][0]) for s in range(20)]
    assert chosen == [1] * 20


def test_the_discrete_planners_defaults_are_the_configs():
    config, shooting = SurviveConfig(), sequence_planner(horizon=5, sequences=64)
    assert (shooting.objective.score, shooting.objective.discount, shooting.warm_start) == (
        config.plan_score,
        config.plan_discount,
        config.plan_warm_start,
    )


def test_the_continuous_planners_defaults_are_the_configs():
    config, planner = SurviveConfig(), sequence_planner(horizon=5, sequences=64, iterations=2, box=True)
    assert (planner.optimizer.elites, planner.optimizer.smoothing, planner.warm_start) == (
        config.plan_elites,
        config.plan_smoothing,
        config.plan_warm_start,
    )


def test_shooting_is_one_round_of_the_cross_entropy_method():
    states = np.array([[0.3], [2.0]], dtype=np.float32)
    for seed in range(3):
        shooting = sequence_planner(6, 16, persistence=0.5, warm_start=False, greedy_rollouts=True)
        one_round = sequence_planner(
            6, 16, iterations=1, elites=4, persistence=0.5, warm_start=False, greedy_rollouts=True
        )
        np.testing.assert_array_equal(
            shooting.plan(Pendulum(), states, np.random.default_rng(seed))[1],
            one_round.plan(Pendulum(), states, np.random.default_rng(seed))[1],
        )


def test_the_warm_plan_moves_on_one_step_and_takes_a_random_samples_place():
    previous = np.array([[1, 2, 3]])
    assert shifted(previous).tolist() == [[2, 3, 3]]
    boxes = np.array([[[0.5, -1.0], [1.0, 0.0]]], np.float32)
    assert shifted(boxes).tolist() == [[[1.0, 0.0], [1.0, 0.0]]]
    drawn = np.zeros((1, 3, 3), dtype=np.int64)  # two forced first actions, then one random sample
    joined = join(drawn.copy(), shifted(previous), forced=2)
    assert joined.shape == (1, 3, 3)
    assert joined[0, -1].tolist() == [2, 3, 3]
    assert not joined[0, :2].any()
    # no random sample, every row a forced first action: the plan joins as one more
    crowded = join(drawn.copy(), shifted(previous), forced=3)
    assert crowded.shape == (1, 4, 3)
    assert crowded[0, -1].tolist() == [2, 3, 3]
    assert not crowded[0, :3].any()


def test_foreseen_danger_reads_either_score_as_a_danger():
    states = np.array([[0.0]], dtype=np.float32)
    sequences = np.array([[[1, 1, 0]]])  # visits x = 1, 2, 1: danger logits 1, 2, 1
    worst = foreseen_danger(sequence_scores(LineWorld(), states, sequences, "max"), "max")
    np.testing.assert_allclose(worst, [[1 / (1 + np.exp(-2.0))]], rtol=1e-12)
    mean = sequence_scores(LineWorld(), states, sequences, "mean")
    assert foreseen_danger(mean, "mean") is mean
    arrivals = np.array([[2.0], [-1.0]], dtype=np.float32)
    np.testing.assert_allclose(
        foreseen_danger(lookahead_scores(LineWorld(), arrivals, 3), "max"), sigmoid(np.array([2.0, 0.0])), rtol=1e-6
    )
    logits = np.array([-800.0, -3.0, 0.0, 40.0])  # no overflow either way
    np.testing.assert_allclose(np.exp(log_danger(logits)), sigmoid(logits), rtol=1e-12, atol=1e-300)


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


BOX_PLANNERS = [
    GreedyPlanner(box=True),
    TreePlanner(depth=2, box=True),
    sequence_planner(horizon=3, sequences=16, box=True),
    sequence_planner(horizon=3, sequences=16, iterations=3, elites=4, greedy_rollouts=True, box=True),
]


@pytest.mark.parametrize("planner", BOX_PLANNERS, ids=["greedy", "tree", "shooting", "cem"])
def test_continuous_planners_push_away_from_danger(planner):
    states = np.array([[0.5], [2.0]], np.float32)
    actions, plans = planner.plan(Slide(), states, np.random.default_rng(0))
    assert actions.shape == (2, 1)
    assert plans.shape == (2, planner.plan_length, 1)
    assert plans.dtype == np.float32
    assert (actions < -0.9).all()  # the hardest push left
    np.testing.assert_array_equal(plans[:, 0], actions)


def test_continuous_warm_start_keeps_the_previous_plan():
    planner = sequence_planner(horizon=3, sequences=2, box=True)
    previous = np.full((1, 3, 1), -1.0, np.float32)  # the best possible plan; two random samples rarely match it
    actions, plans = planner.plan(Slide(), np.array([[0.0]], np.float32), np.random.default_rng(0), previous)
    np.testing.assert_array_equal(plans[0, :2], previous[0, 1:])


def test_grid_sampling_pushes_fully_or_not_at_all_and_uniform_sampling_anywhere():
    drawn = BoxSampler(grid=True).draw(np.random.default_rng(0), Slide(), None, (2, 64, 4))
    assert set(np.unique(drawn)) == {-1.0, 0.0, 1.0}
    uniform = BoxSampler().draw(np.random.default_rng(0), Slide(), None, (2, 64, 4))
    assert len(np.unique(uniform)) > 100


class Target(Slide):
    """Safe only where the state lands at 0.6: the best push from s is 0.6 - s."""

    def danger_logits(self, states):
        return 50.0 * np.abs(states[:, 0] - 0.6) - 5.0


TARGET_STATES = np.linspace(-0.3, 0.3, 20, dtype=np.float32)[:, None]


def _cem_rounds(seed, smoothing=0.5, iterations=6):
    """The samples of each round of a continuous CEM on Target: (rounds) of (batch, drawn, 1, 1)."""
    planner = sequence_planner(1, 12, iterations=iterations, elites=3, smoothing=smoothing, warm_start=False, box=True)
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
    assert len(rounds) == 6
    assert off[0] > 0.2, off  # uniform at first,
    assert off[-1] < 0.08, off  # then around the best
    assert all(later < earlier for earlier, later in zip(spreads[1:], spreads[2:])), spreads


@pytest.mark.parametrize("sequences", [3, 4])
def test_the_warm_plan_joins_every_candidate_never_takes_one_s_place(sequences):
    class OnlyBack(Slide):
        """Only the last candidate (a push of -1) is safe; the previous plan (pushes of +1) is not."""

        def danger_logits(self, states):
            return np.where(states[:, 0] < -0.5, -10.0, 10.0)

    previous = np.ones((1, 1, 1), np.float32)
    planner = sequence_planner(horizon=1, sequences=sequences, box=True)  # the three candidates, and one draw with 4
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
    assert 0.75 < repeated.mean() < 0.85
    assert np.array_equal(moved, ~repeated)


def test_continuous_cem_adds_the_greedy_continuations_to_its_first_round_only(monkeypatch):
    from survive.planning import LeastDanger

    scored = []
    score = LeastDanger.__call__

    def spy(self, models, states, sequences):
        scored.append(sequences.shape[1])
        return score(self, models, states, sequences)

    monkeypatch.setattr(LeastDanger, "__call__", spy)
    cem = sequence_planner(
        horizon=3, sequences=8, iterations=3, elites=2, warm_start=False, greedy_rollouts=True, box=True
    )
    cem.plan(Slide(), np.zeros((2, 1), np.float32), np.random.default_rng(0))
    assert scored == [3 + 8, 8, 8]  # the 3 greedy continuations, then the rounds' samples (the best among them)


def test_a_round_of_no_more_sequences_than_first_actions_keeps_them_all_beside_the_warm_plan():
    # one sequence for two first actions: the forced first action (0) is the round, and the warm plan
    # (right, right) joins it as one more rather than take its place; left is the safe one
    states = np.array([[0.0]], dtype=np.float32)
    for planner in (sequence_planner(horizon=2, sequences=1), sequence_planner(horizon=2, sequences=1, iterations=2)):
        for seed in range(5):
            actions, _ = planner.plan(LineWorld(), states, np.random.default_rng(seed), np.array([[1, 1]]))
            assert actions.tolist() == [0]


def test_the_planner_builders_default_to_the_configs_cem_settings():
    import inspect

    from survive.planning import CrossEntropy

    defaults = SurviveConfig()
    for built in (CrossEntropy.__init__, sequence_planner):
        assert inspect.signature(built).parameters["smoothing"].default == defaults.plan_smoothing, built
    assert inspect.signature(sequence_planner).parameters["elites"].default == defaults.plan_elites


def test_the_tree_finds_the_one_safe_plan_that_shooting_misses():
    # in the corridor the one plan that stays safe for 8 steps alternates right and left: the tree scores
    # all 256 and takes it every time; 128 random sequences rarely hold it
    states = np.zeros((1, 1), dtype=np.float32)
    tree = TreePlanner(depth=8)
    for seed in range(5):
        _, plans = tree.plan(Corridor(), states, np.random.default_rng(seed))
        assert plans[0].tolist() == [1, 0, 1, 0, 1, 0, 1, 0]
        assert sequence_scores(Corridor(), states, plans[None])[0, 0] < -5


def test_the_tree_scores_every_sequence_of_its_depth_once():
    tree = TreePlanner(depth=3)
    every = tree.sequences(2)
    assert every.shape == (8, 3)
    assert len({tuple(row) for row in every.tolist()}) == 8
    assert tree.sequences(3).shape == (27, 3)


def test_a_tree_too_large_is_refused_when_the_agent_is_made(tiny_config):
    with pytest.raises(ValueError, match=r"2\*\*13 = 8,192 sequences per decision"):
        Survive("CartPole-v1", config=tiny_config.replace(planner="tree", plan_tree_depth=13), seed=0)
    agent = Survive("CartPole-v1", config=tiny_config.replace(planner="tree", plan_tree_depth=4), seed=0)
    assert isinstance(agent.planner, TreePlanner)
    assert agent.planner.plan_length == 4
    action, plan = agent.predict(np.zeros(4, np.float32), deterministic=True)
    assert plan.shape == (1, 4)
    assert plan[0, 0] == action


class Slope(LineWorld):
    """Danger logit x: safe far to the left, sure failure far to the right."""

    def danger_logits(self, states):
        return states[:, 0].astype(np.float64)


@pytest.mark.parametrize("per_row", [False, True])
def test_a_plan_that_foresees_little_danger_is_kept_and_one_that_foresees_more_is_replanned(per_row):
    from survive.batch_random import RowGenerators

    planner = sequence_planner(horizon=4, sequences=16, replan_above=0.05)
    states = np.array([[-10.0], [0.0]], np.float32)
    previous = np.ones((2, 4), np.int64)  # all right: from -10 it ends at -6 (D 0.0025), from 0 at 4 (D 0.98)
    rng = RowGenerators([np.random.default_rng(s) for s in (0, 1)]) if per_row else np.random.default_rng(0)
    actions, plans = planner.plan(Slope(), states, rng, previous)
    assert plans[0].tolist() == [1, 1, 1, 1]  # kept, moved on by one step (its last action repeated)
    assert actions[0] == 1
    assert actions[1] == 0  # replanned: away from the danger
    assert plans[1].tolist() != [1, 1, 1, 1]
    # without the threshold the first row is planned too, and the search finds the safer left turn
    actions, _ = sequence_planner(horizon=4, sequences=16).plan(Slope(), states, np.random.default_rng(0), previous)
    assert actions.tolist() == [0, 0]


def test_replanning_follows_the_config(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config.replace(plan_replan_above=0.1), seed=0)
    assert agent.planner.replan_above == 0.1
    assert Survive("CartPole-v1", config=tiny_config, seed=0).planner.replan_above is None
