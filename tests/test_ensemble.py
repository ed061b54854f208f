"""An ensemble of transition models (``transition_ensemble``): members that learn apart and disagree where the
data is thin, one member alone as a model of its own, and the world that judges their predictions
(``plan_ensemble``, ``plan_ensemble_training``)."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.actions import BoxActions
from survive.models.danger import DangerModel
from survive.models.ensemble import EnsembleSnapshot
from survive.models.snapshot import snapshot
from survive.models.transition import ConditionedTransitionModel, PerActionTransitionModel


def _transition(conditioned, ensemble, seed=0):
    generator = torch.Generator().manual_seed(seed)
    if conditioned:
        actions = BoxActions(gym.spaces.Box(-1, 1, (2,), np.float32), levels=3)
        return ConditionedTransitionModel(3, actions, (16,), generator, ensemble)
    return PerActionTransitionModel(3, 2, (16,), generator, ensemble)


@pytest.mark.parametrize("conditioned", [False, True])
def test_a_member_alone_predicts_what_it_predicts_in_the_ensemble(conditioned):
    model = _transition(conditioned, ensemble=3)
    states = torch.randn(5, 3)
    with torch.no_grad():
        members = model.predict_members(states)  # (3, n_candidates, 5, 3)
        assert members.shape == (3, model.n_candidates, 5, 3)
        for i in range(3):
            torch.testing.assert_close(model.member(i).predict_all(states), members[i])
        torch.testing.assert_close(model.predict_all(states), members.mean(dim=0))
    assert not torch.allclose(members[0], members[1])  # initialized apart
    with pytest.raises(IndexError):
        model.member(3)


def test_each_member_learns_from_its_own_rows():
    model = _transition(False, ensemble=2)
    states, actions = torch.randn(4, 3), torch.tensor([0, 1, 0, 0])
    rows, members, _ = model.training_rows(states, actions, states + 1)
    # rows alternate between the members; each row goes through its taken action's network of that member
    assert members.tolist() == [0 * 2 + 0, 1 * 2 + 1, 0 * 2 + 0, 1 * 2 + 0]
    model.loss(states, actions, states + 1).backward()
    grads = model.networks.weights[0].grad.abs().sum(dim=(1, 2))
    assert (grads[[0, 2, 3]] > 0).all()
    assert grads[1] == 0


def test_members_agree_where_they_learned_and_disagree_far_from_it():
    torch.manual_seed(0)
    model = _transition(False, ensemble=5)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    states = torch.rand(400, 3) * 0.2  # the data covers a small cube
    actions = torch.randint(0, 2, (400,))
    next_states = states + 0.05 * (actions[:, None] * 2 - 1)
    model.fit_normalizers(states, next_states)
    for _ in range(300):
        optimizer.zero_grad()
        model.loss(states, actions, next_states).backward()
        optimizer.step()
    with torch.no_grad():
        near = model.predict_members(states[:50]).std(dim=0).mean()
        far = model.predict_members(torch.full((50, 3), 3.0)).std(dim=0).mean()
    assert far > 10 * near


class _Line:
    """A toy member whose every step moves the first coordinate by ``push``; danger rises with it."""

    n_candidates, candidates, reward = 2, None, None

    def __init__(self, push):
        self.push = push

    def next_states_all(self, states):
        return np.stack([states + self.push, states + self.push])

    def rollout(self, states, actions):
        return np.stack([states + self.push * (t + 1) for t in range(actions.shape[1])]).astype(np.float32)

    def danger_logits(self, states):
        return states[:, 0].astype(np.float32)

    def value_logits(self, states):
        return None

    def policy_logits(self, states):
        return None


@pytest.mark.parametrize("judge, first", [("worst", 2.0), ("best", -1.0), ("mean", 0.5)])
def test_the_judge_chooses_the_members_prediction_at_every_step(judge, first):
    world = EnsembleSnapshot([_Line(-1.0), _Line(2.0)], judge)
    states = np.zeros((3, 2), np.float32)
    np.testing.assert_allclose(world.next_states_all(states)[:, :, 0], first)
    # every step starts from where the judged step led: the same member each step on a line
    np.testing.assert_allclose(world.rollout(states, np.zeros((3, 4), np.int64))[:, 0, 0], first * np.arange(1, 5))
    assert world.with_judge("mean").judge == "mean"
    assert world.with_judge(judge) is world
    with pytest.raises(ValueError, match="unknown ensemble judge 'min'"):
        EnsembleSnapshot([_Line(0.0)], "min")


def test_a_member_that_runs_away_is_the_worst_and_never_the_best():
    world = EnsembleSnapshot([_Line(1.0), _Line(np.nan)], "worst")
    states = np.zeros((1, 2), np.float32)
    assert np.isnan(world.next_states_all(states)).all()
    np.testing.assert_allclose(world.with_judge("best").next_states_all(states), 1.0)


def test_the_snapshot_of_an_ensemble_is_its_members_snapshots():
    model = _transition(False, ensemble=3)
    danger = DangerModel(3, (16,), 0.1, torch.Generator().manual_seed(1))
    world = snapshot(model, danger, clip=False, judge="mean")
    assert isinstance(world, EnsembleSnapshot)
    assert len(world.members) == 3
    states = np.random.default_rng(0).normal(size=(4, 3)).astype(np.float32)
    with torch.no_grad():
        expected = model.predict_all(torch.from_numpy(states)).numpy()
    np.testing.assert_allclose(world.next_states_all(states), expected, atol=1e-5)
    assert not isinstance(snapshot(_transition(False, ensemble=1), danger), EnsembleSnapshot)


def test_learn_and_predict_judge_by_their_own_fields(monkeypatch):
    config = SurviveConfig(transition_ensemble=2, plan_ensemble="worst", plan_ensemble_training="best")
    agent = Survive("CartPole-v1", config, seed=0)
    judges = []
    original = EnsembleSnapshot.with_judge
    monkeypatch.setattr(
        EnsembleSnapshot, "with_judge", lambda self, judge: judges.append(judge) or original(self, judge)
    )
    agent.learn(30)
    assert set(judges) == {"best"}
    judges.clear()
    agent.predict(np.zeros(4, np.float32), deterministic=True)
    assert judges == ["worst"]
    agent.set_planning(plan_ensemble="mean")
    judges.clear()
    agent.predict(np.zeros(4, np.float32))
    assert judges == ["mean"]


def test_an_ensemble_agent_saves_and_loads_to_the_same_decisions(tmp_path):
    agent = Survive("CartPole-v1", SurviveConfig(transition_ensemble=3), seed=0).learn(300)
    agent.save(tmp_path / "agent")
    loaded = Survive.load(tmp_path / "agent")
    assert loaded.models.transition.ensemble == 3
    observations = np.random.default_rng(0).normal(0, 0.05, (20, 4)).astype(np.float32)
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], agent.predict(observations, deterministic=True)[0]
    )
    np.testing.assert_array_equal(agent.models.next_states(observations), loaded.models.next_states(observations))


def test_value_members_back_up_their_own_targets_and_disagree_far_from_the_data():
    config = SurviveConfig(survival_value=True, value_ensemble=4)
    agent = Survive("CartPole-v1", config, seed=0).learn(600)
    value = agent.models.value
    assert value.members == 4
    states = torch.from_numpy(np.random.default_rng(0).normal(0, 0.05, (50, 4)).astype(np.float32))
    far = torch.full((50, 4), 30.0)
    with torch.no_grad():
        near_spread = value.member_logits(states).std(dim=0).mean()
        far_spread = value.member_logits(far).std(dim=0).mean()
    assert far_spread > 3 * near_spread


def test_the_snapshot_judges_the_value_members():
    config = SurviveConfig(survival_value=True, value_ensemble=3)
    agent = Survive("CartPole-v1", config, seed=0).learn(150)
    states = np.random.default_rng(1).normal(0, 1.0, (20, 4)).astype(np.float32)
    with torch.no_grad():
        members = agent.models.value.member_logits(torch.from_numpy(states)).numpy()
    world = agent.models.snapshot()  # plan_ensemble's judge, 'worst' by default
    np.testing.assert_allclose(world.value_logits(states), members.max(axis=0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(world.with_judge("best").value_logits(states), members.min(axis=0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(
        world.with_judge("mean").value_logits(states), members.mean(axis=0), rtol=1e-4, atol=1e-4
    )
    # with one value network there is nothing to judge
    plain = Survive("CartPole-v1", SurviveConfig(survival_value=True), seed=0).learn(30).models.snapshot()
    assert plain.with_judge("best") is plain
    # a transition ensemble's members judge their value members by the ensemble's judge
    both = Survive("CartPole-v1", config.replace(transition_ensemble=2), seed=0).learn(40).models.snapshot()
    assert {m.value_judge for m in both.with_judge("best").members} == {"best"}
