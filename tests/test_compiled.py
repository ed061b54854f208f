"""The compiled loops (survive.models.compiled) against the NumPy path they replace: the same rollouts to
float32 rounding, the same danger logits, the same one-step rule, the same plans; networks of another depth
keep the NumPy path."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive.actions import BoxActions
from survive.batch_random import RowGenerators
from survive.config import SurviveConfig
from survive.models import ConditionedTransitionModel, DangerModel, PerActionTransitionModel
from survive.models.snapshot import ConditionedSnapshot, PerActionSnapshot
from survive.planning import make_planner, rule
from survive.planning.rule import follow_rule, greedy_continuations, greedy_continuations_until_losing
from survive.planning.samplers import BoxSampler, CategoricalSampler
from survive.planning.scores import TIE_TOLERANCE, Filled, LeastDanger, pick_least


def _snapshot(
    hidden=(16,), value=False, n_actions=3, obs_dim=4, conditioned=False, box_dim=1, shift=0.0, scale=1.0, seed=0
):
    """Random models: per-action networks over ``n_actions`` actions, or (``conditioned``) one network
    f(s, a) over a box of ``box_dim`` dimensions, seen as ``n_actions`` push levels per dimension;
    ``shift`` added to the danger's and the value's output (large: saturated); the transition's weights
    times ``scale`` (large: unstable)."""
    generator = torch.Generator().manual_seed(seed)
    if conditioned:
        box = BoxActions(gym.spaces.Box(-1, 1, (box_dim,), np.float32), levels=n_actions)
        transition = ConditionedTransitionModel(obs_dim, box, hidden, generator)
    else:
        transition = PerActionTransitionModel(obs_dim, n_actions, hidden, generator)
    danger = DangerModel(obs_dim, hidden, 0.1, generator)
    states = torch.randn(200, obs_dim, generator=generator) * 2
    transition.fit_normalizers(states, states * 0.2 + 0.1)
    danger.normalizer.fit(states)
    with torch.no_grad():  # a danger map with a slope, so that candidates differ
        danger.network.weights[-1].normal_(generator=generator)
        danger.network.biases[-1] += shift
        for weights in transition.parameters():
            weights.mul_(scale)
    snap = (ConditionedSnapshot if conditioned else PerActionSnapshot)(transition, danger)
    if value:
        survival = DangerModel(obs_dim, hidden, 0.1, generator)
        survival.normalizer.fit(states)
        with torch.no_grad():
            survival.network.weights[-1].normal_(generator=generator)
            survival.network.biases[-1] += shift
        snap.set_value(survival)
    return snap


def _numpy_path(snap):
    """The same snapshot with its compiled networks dropped: every call takes the NumPy path."""
    plain = copy.copy(snap)
    plain._t_compiled = plain._d_compiled = plain._v_compiled = plain._box_compiled = None
    return plain


def _states(n=30, obs_dim=4, seed=1):
    return np.random.default_rng(seed).normal(0, 1.5, (n, obs_dim)).astype(np.float32)


@pytest.mark.parametrize("conditioned", [False, True])
def test_a_compiled_rollout_is_the_numpy_rollout_to_float32_rounding(conditioned):
    snap = _snapshot(conditioned=conditioned)
    assert snap._t_compiled is not None  # the default depth compiles
    actions = np.random.default_rng(2).integers(0, 3, (30, 25))
    fast, slow = snap.rollout(_states(), actions), _numpy_path(snap).rollout(_states(), actions)
    assert fast.shape == slow.shape == (25, 30, 4)
    assert fast.dtype == np.float32
    np.testing.assert_allclose(fast, slow, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("conditioned", [False, True])
def test_the_fused_rollout_reads_the_danger_map_at_every_state_it_visits(conditioned):
    snap = _snapshot(conditioned=conditioned)
    actions = np.random.default_rng(3).integers(0, 3, (30, 12))
    visited, logits = snap.rollout_danger(_states(), actions)
    assert logits.shape == (12, 30)
    np.testing.assert_allclose(visited, _numpy_path(snap).rollout(_states(), actions), rtol=1e-5, atol=1e-5)
    expected = _numpy_path(snap).danger_logits(visited.reshape(-1, 4)).reshape(12, 30)
    np.testing.assert_allclose(logits, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("value", [False, True])
@pytest.mark.parametrize("score", ["max", "mean", "survival"])
@pytest.mark.parametrize("discount", [1.0, 0.9])
@pytest.mark.parametrize("conditioned", [False, True])
def test_the_compiled_rule_takes_the_candidates_the_numpy_rule_takes(value, score, discount, conditioned):
    snap = _snapshot(value=value, conditioned=conditioned)
    objective = LeastDanger(score, discount)
    fast = follow_rule(snap, _states(60), 15, objective)
    slow = follow_rule(_numpy_path(snap), _states(60), 15, objective)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(fast[2], slow[2], rtol=1e-5, atol=1e-5)
    assert len(np.unique(fast[0])) > 1  # the rule chose: a test of ranking, not of one constant action


def test_the_value_changes_what_the_compiled_rule_takes():
    # the compiled rule must read the value where there is one (the test above would pass if both ignored it)
    with_value, without = _snapshot(value=True), _snapshot(value=False)
    objective = LeastDanger("max", 1.0)
    assert not np.array_equal(follow_rule(with_value, _states(60), 15, objective)[0],
                              follow_rule(without, _states(60), 15, objective)[0])  # fmt: skip


@pytest.mark.parametrize("conditioned", [False, True])
def test_networks_of_another_depth_keep_the_numpy_path(conditioned):
    snap = _snapshot(hidden=(16, 8), conditioned=conditioned)
    assert snap.rollout_danger(_states(), np.zeros((30, 5), np.int64)) is None
    assert snap.follow_rule(_states(), 5, "max", 1.0) is None
    # and the rule still runs, step by step
    assert follow_rule(snap, _states(), 5)[0].shape == (5, 30)


@pytest.mark.parametrize("box_dim", [1, 2])
def test_box_actions_go_through_the_compiled_loops_too(box_dim):
    # a plan over the box itself (float actions, not candidate indices): each step's push added to the sums
    snap = _snapshot(conditioned=True, box_dim=box_dim)
    pushes = np.random.default_rng(4).uniform(-1, 1, (30, 5, box_dim)).astype(np.float32)
    visited, logits = snap.rollout_danger(_states(), pushes)
    slow = _numpy_path(snap).rollout(_states(), pushes)
    np.testing.assert_allclose(visited, slow, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(snap.rollout(_states(), pushes), slow, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(logits, snap.danger_logits(slow.reshape(-1, 4)).reshape(5, 30), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("planner", ["shooting", "greedy", "cem", "tree"])
@pytest.mark.parametrize("value", [False, True])
@pytest.mark.parametrize("kind", ["per_action", "conditioned", "box"])
def test_planners_make_the_same_plans_through_the_compiled_loops(planner, value, kind):
    # box: the planner samples pushes from the box itself, not the candidates
    snap = _snapshot(n_actions=2 if kind == "per_action" else 3, value=value, conditioned=kind != "per_action")
    plans = [
        make_planner(SurviveConfig(planner=planner), continuous=kind == "box").plan(
            models, _states(20), np.random.default_rng(0)
        )[1]
        for models in (snap, _numpy_path(snap))
    ]
    # the first actions, what is executed, are the same; further on a near-tie between scores that differ in
    # the last bits (or a CEM draw on the edge of a refitted probability) may fall the other way
    np.testing.assert_array_equal(plans[0][:, 0], plans[1][:, 0])
    assert (plans[0] == plans[1]).mean() >= 0.98


def test_the_compiled_rule_takes_the_first_of_equal_candidates():
    # two actions with one network: every rank ties, and the rule takes candidate 0, as argmin does
    generator = torch.Generator().manual_seed(0)
    transition = PerActionTransitionModel(4, 2, (16,), generator)
    with torch.no_grad():
        for weights in (*transition.networks.weights, *transition.networks.biases):
            weights[1] = weights[0]
    snap = PerActionSnapshot(transition, DangerModel(4, (16,), 0.1, generator))
    assert (follow_rule(snap, _states(), 6)[0] == 0).all()


@pytest.mark.parametrize("score", ["max", "mean", "survival"])
@pytest.mark.parametrize("conditioned", [False, True])
def test_saturated_dangers_tie_alike_on_both_paths(score, conditioned):
    # logits past ~17: float32 sigmoids are all exactly 1, so NumPy's 'mean' ranks tie; the compiled rank must too
    snap = _snapshot(value=True, conditioned=conditioned, shift=25.0)
    objective = LeastDanger(score, 0.9)
    fast, slow = (
        follow_rule(snap, _states(60), 10, objective),
        follow_rule(_numpy_path(snap), _states(60), 10, objective),
    )
    np.testing.assert_array_equal(fast[0], slow[0])


def test_a_nan_rank_is_taken_as_np_argmin_takes_it():
    snap = _snapshot(n_actions=3)
    snap._t_compiled.b2[1] = np.nan  # candidate 1 leads to a NaN state (a runaway model without clipping)
    snap_plain = _numpy_path(snap)
    snap_plain._t_last_b = snap_plain._t_last_b.copy()
    snap_plain._t_last_b[1] = np.nan
    snap_plain._t_rest = [(w, b.copy()) for w, b in snap_plain._t_rest]
    snap_plain._t_rest[-1][1][1] = np.nan
    with np.errstate(invalid="ignore"):
        fast, slow = follow_rule(snap, _states(), 5), follow_rule(snap_plain, _states(), 5)
    np.testing.assert_array_equal(fast[0], slow[0])
    assert (fast[0][0] == 1).all()  # the first NaN, as argmin


def test_the_compiled_loops_refuse_what_they_cannot_index():
    snap = _snapshot(n_actions=3)
    with pytest.raises(IndexError, match=r"\[0, 3\)"):
        snap.rollout(_states(), np.full((30, 4), 3))
    boxed = _snapshot(conditioned=True, box_dim=2)
    with pytest.raises(ValueError, match=r"\(batch, horizon, 2\)"):
        boxed.rollout(_states(), np.zeros((30, 4, 3), np.float32))


def _sequences(kind, batch=20, n=40, horizon=15, seed=5):
    rng = np.random.default_rng(seed)
    if kind == "box":
        return rng.uniform(-1, 1, (batch, n, horizon, 1)).astype(np.float32)
    return rng.integers(0, 2 if kind == "per_action" else 3, (batch, n, horizon))


@pytest.mark.parametrize("kind", ["per_action", "conditioned", "box"])
def test_least_scores_keep_the_best_and_its_ties_and_only_bound_the_rest(kind):
    snap = _snapshot(n_actions=2 if kind == "per_action" else 3, conditioned=kind != "per_action")
    states, sequences, objective = _states(20), _sequences(kind), LeastDanger()
    full, least = objective(snap, states, sequences), objective.least(snap, states, sequences, lead=3)
    best = full.min(axis=1, keepdims=True)
    ties = full <= best + TIE_TOLERANCE
    np.testing.assert_array_equal(least[ties], full[ties])  # the same bits where the pick is made
    assert (least[~ties] > np.broadcast_to(best, full.shape)[~ties] + TIE_TOLERANCE).all()
    assert (least <= full).all()  # a stopped sequence's score is its worst danger so far
    assert (least < full).mean() > 0.3  # and most stop early: the saving is real
    for seed in range(5):
        np.testing.assert_array_equal(
            pick_least(least, np.random.default_rng(seed)), pick_least(full, np.random.default_rng(seed))
        )


@pytest.mark.parametrize(
    "objective",
    [LeastDanger("mean"), LeastDanger("survival"), LeastDanger("max", 0.9)],
    ids=["mean", "survival", "0.9"],
)
def test_least_scores_every_sequence_in_full_where_a_score_is_not_the_undiscounted_worst(objective):
    snap, states, sequences = _snapshot(n_actions=2), _states(20), _sequences("per_action")
    np.testing.assert_array_equal(objective.least(snap, states, sequences), objective(snap, states, sequences))


def test_least_scores_every_sequence_in_full_with_a_survival_value():
    # the value of a stopped sequence's end state is never computed, so with a value nothing stops
    snap, states, sequences, objective = (
        _snapshot(n_actions=2, value=True),
        _states(20),
        _sequences("per_action"),
        LeastDanger(),
    )
    assert (
        snap.rollout_least_peak(states, sequences.reshape(-1, 15), np.arange(40), TIE_TOLERANCE, np.full(800, 15))
        is None
    )
    assert snap.follow_rule_until_losing(states, 5, np.zeros(20), 2, TIE_TOLERANCE) is None
    np.testing.assert_array_equal(objective.least(snap, states, sequences), objective(snap, states, sequences))


@pytest.mark.parametrize("planner", ["shooting", "cem"])
@pytest.mark.parametrize("kind", ["per_action", "conditioned", "box"])
@pytest.mark.parametrize("per_row", [False, True])
def test_planners_stopping_losing_sequences_make_the_plans_they_made_scoring_all(planner, kind, per_row, monkeypatch):
    snap = _snapshot(n_actions=2 if kind == "per_action" else 3, conditioned=kind != "per_action")
    states, config = _states(20), SurviveConfig(planner=planner)

    def plans():
        rng = (
            RowGenerators([np.random.default_rng([7, row]) for row in range(20)])
            if per_row
            else np.random.default_rng(7)
        )
        planner_ = make_planner(config, continuous=kind == "box")
        first = planner_.plan(snap, states, rng)[1]
        return first, planner_.plan(snap, states, rng, first)[1]  # and warm-started from it

    stopping = plans()
    monkeypatch.setattr(
        LeastDanger,
        "least",
        lambda self, models, states, sequences, lead=0, filled=None: self(models, states, sequences),
    )
    monkeypatch.setattr(CategoricalSampler, "greedy_until_losing", lambda *args: None)
    monkeypatch.setattr(BoxSampler, "greedy_until_losing", lambda *args: None)
    for made, expected in zip(stopping, plans()):
        np.testing.assert_array_equal(made, expected)


@pytest.mark.parametrize("kind", ["per_action", "conditioned", "box"])
def test_continuations_stop_once_losing_and_a_stop_not_shown_right_is_made_whole(kind, monkeypatch):
    snap = _snapshot(n_actions=3, conditioned=kind != "per_action")  # (two random actions' continuations tie)
    states, config = _states(20), SurviveConfig()

    def plan():
        return make_planner(config, continuous=kind == "box").plan(snap, states, np.random.default_rng(7))[1]

    followed = greedy_continuations_until_losing(snap, states, config.plan_horizon, LeastDanger())
    assert (followed[1].real < config.plan_horizon).any()  # some continuations stop early
    repaired = []
    original = Filled.__new__

    def counted(cls, real, repair):
        return original(cls, real, lambda rows: repaired.append(rows.sum()) or repair(rows))

    monkeypatch.setattr(Filled, "__new__", counted)
    expected = plan()
    assert sum(repaired) == 0  # and the rollout shows them losing: none is made whole again
    # stopping every continuation after a step or two, losing or not: the rollout must see it and repair
    monkeypatch.setattr(rule, "CONTINUATION_MARGIN", -np.inf)
    np.testing.assert_array_equal(plan(), expected)
    assert sum(repaired) > 0


def test_a_row_made_whole_alone_gets_the_continuations_the_whole_batch_gives(monkeypatch):
    # an unstable 17-dimensional model: a row's first steps predicted in a smaller batch differ in their last
    # bits from the whole batch's, and the rule then diverges; made whole, a row must start from the batch's
    snap = _snapshot(hidden=(64,), n_actions=4, obs_dim=17, scale=6.0, seed=2)
    states = np.random.default_rng(2).normal(0, 2, (40, 17)).astype(np.float32)
    planner, rng = make_planner(SurviveConfig(plan_sequences=8)), np.random.default_rng
    alone = greedy_continuations(snap, states[5:6], 30)[0]
    assert (alone != greedy_continuations(snap, states, 30)[5]).any()  # the case this test is about
    rolled = PerActionSnapshot.rollout_least_peak

    def row_5_unshown(self, *args):
        peaks, finished, shown = rolled(self, *args)
        shown = shown.copy()
        shown[5] = False
        return peaks, finished, shown

    monkeypatch.setattr(PerActionSnapshot, "rollout_least_peak", row_5_unshown)
    stopping = planner.plan(snap, states, rng(2))[1]
    monkeypatch.setattr(
        LeastDanger,
        "least",
        lambda self, models, states, sequences, lead=0, filled=None: self(models, states, sequences),
    )
    monkeypatch.setattr(CategoricalSampler, "greedy_until_losing", lambda *args: None)
    np.testing.assert_array_equal(stopping, planner.plan(snap, states, rng(2))[1])


def test_continuations_that_are_not_whole_plans_are_refused():
    snap = _snapshot(n_actions=3)
    with pytest.raises(ValueError, match="not whole plans of k=3"):
        snap.follow_rule_until_losing(_states(10), 5, np.zeros(10), 3, 0.0)
    with pytest.raises(ValueError, match="9 states and 6 first logits"):
        snap.follow_rule_until_losing(_states(9), 5, np.zeros(6), 3, 0.0)


def test_nothing_stops_where_predicted_states_are_not_clipped():
    # unclipped, a runaway model can make NaN logits, which a stopped sequence would hide from the pick
    generator = torch.Generator().manual_seed(0)
    transition, danger = PerActionTransitionModel(4, 3, (16,), generator), DangerModel(4, (16,), 0.1, generator)
    snap = PerActionSnapshot(transition, danger, clip=False)
    assert snap.rollout_least_peak(_states(), np.zeros((30, 5), np.int64), np.arange(1), 0.0, np.full(30, 5)) is None
    assert snap.follow_rule_until_losing(_states(), 5, np.zeros(30), 3, 0.0) is None
    assert greedy_continuations_until_losing(snap, _states(10), 5) is None
