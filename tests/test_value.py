"""The survival value (``survival_value=True``): V(s) learned by temporal differences sees failures that the
reverse-horizon labels and the plans do not reach."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.actions import action_set
from survive.buffers import DangerMemory, Memories, ReplayBuffer
from survive.models.batches import ENDED_SAFELY, FAILED, GOES_ON
from survive.models.world import SurvivalModels
from tests.test_planning import LineWorld

GAMMA = 0.9


def chain_models(**fields) -> tuple[SurvivalModels, ReplayBuffer]:
    """Models over a 1-D state and a replay buffer of a chain 0 -> 1 -> 2 that fails at 2, and a state 5
    that loops safely until truncated."""
    config = SurviveConfig(
        gamma=GAMMA, survival_value=True, transition_gradient_steps=0, danger_gradient_steps=0, **fields
    )
    actions = action_set(gym.spaces.Discrete(2))
    models = SurvivalModels(1, actions, config, torch.Generator().manual_seed(0))
    replay = ReplayBuffer(1000, 1, outcomes=True)
    for _ in range(20):
        for state, next_state in ((0.0, 1.0), (1.0, 2.0)):
            replay.add(np.array([state], np.float32), 0, np.array([next_state], np.float32))
        replay.mark_end(FAILED)
        for _ in range(3):
            replay.add(np.array([5.0], np.float32), 1, np.array([5.0], np.float32))
        replay.mark_end(GOES_ON)  # truncated: the value bootstraps on
    return models, replay


def test_the_value_is_the_discounted_probability_of_failing_beyond_one_step():
    models, replay = chain_models(value_gradient_steps=150, danger_batch_size=64)
    memory = DangerMemory(100, 1)  # empty: only the value trains
    for _ in range(6):  # each training refreshes the bootstrap's copy: one more step of the chain each time
        losses = models.update(Memories(replay, memory), 3)
    assert losses["value_loss"] is not None
    assert losses["danger_loss"] is None
    with torch.no_grad():
        value = models.value(torch.tensor([[0.0], [1.0], [5.0]])).numpy()
    # one step before the failure: gamma; two steps: gamma ** 2, which the 1-step labels never reach
    np.testing.assert_allclose(value[:2], [GAMMA**2, GAMMA], atol=0.06)
    assert value[2] < 0.1  # a state that never fails


def test_the_values_own_discount_sets_how_far_it_sees():
    models, replay = chain_models(value_gradient_steps=150, danger_batch_size=64, value_gamma=0.5)
    for _ in range(6):
        models.update(Memories(replay, DangerMemory(100, 1)), 3)
    with torch.no_grad():
        value = models.value(torch.tensor([[0.0], [1.0]])).numpy()
    np.testing.assert_allclose(value, [0.25, 0.5], atol=0.06)  # value_gamma, not the labels' gamma (0.9)


def test_a_batch_draws_its_failure_share_from_the_transitions_into_a_failure():
    _, replay = chain_models()
    batch = replay.sample_outcomes(40, 0.25, torch.Generator().manual_seed(1))
    assert (batch.outcomes[:10] == FAILED).all()  # round(0.25 * 40) rows, drawn from the failures
    assert batch.states.shape == (40, 1)
    assert batch.next_states.shape == (40, 1)
    none_failed = ReplayBuffer(10, 1, outcomes=True)
    none_failed.add(np.zeros(1, np.float32), 0, np.zeros(1, np.float32))
    assert (none_failed.sample_outcomes(8, 0.5, torch.Generator()).outcomes == GOES_ON).all()


def test_an_episode_end_marks_its_last_transition_with_what_followed(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(survival_value=True), seed=0).learn(120)
    outcomes = agent.replay.view("outcomes")
    assert (outcomes == FAILED).sum() == agent.failures > 0
    assert set(np.unique(outcomes)) <= {GOES_ON, FAILED}  # CartPole never ends safely
    states = np.zeros((3, 4), np.float32)
    agent.observe_episode(np.concatenate([states, states[:1]]), np.array([0, 1, 0]), 1.0, True, False)
    assert agent.replay.view("outcomes")[-1] == FAILED  # before wrapping, the newest row is the last


def test_a_termination_that_is_no_failure_ends_safely(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(survival_value=True, failure="never"), seed=0)
    agent.observe_episode(np.zeros((3, 4), np.float32), np.array([0, 1]), 1.0, True, False)
    assert agent.replay.view("outcomes").tolist() == [GOES_ON, ENDED_SAFELY]


def test_the_survival_value_is_saved_and_loaded(tmp_path, tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(survival_value=True), seed=0).learn(150)
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    for key, tensor in agent.models.value.state_dict().items():
        assert torch.equal(tensor, loaded.models.value.state_dict()[key]), key
    assert loaded.models.value_optimizer.state_dict()["state"]
    np.testing.assert_array_equal(agent.replay.view("outcomes"), loaded.replay.view("outcomes"))
    plain = Survive.from_spaces(agent.observation_space, agent.action_space, tiny_config.replace(survival_value=False))
    tensors, meta = agent.state_dict()
    with pytest.raises(ValueError, match="value model but the config lacks survival_value=True"):
        plain.load_state_dict(tensors, meta)


def test_the_value_is_off_by_default_and_in_the_paper_preset():
    assert not SurviveConfig().survival_value
    assert not SurviveConfig.paper().survival_value


def test_without_the_value_nothing_of_it_is_built_or_kept(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(survival_value=False), seed=0)
    assert agent.models.value is None
    assert not agent.replay.has_outcomes
    assert "value_loss" not in agent.models.losses


class Cliff(LineWorld):
    """A stand-in for the models: action 0 moves left, 1 right; nothing within reach looks dangerous, but the
    survival value knows that left of 0 every future fails."""

    candidates, reward = None, None

    def __init__(self, value: bool = True):
        self.value = value

    def danger_logits(self, states):
        return np.full(len(states), -10.0)

    def value_logits(self, states):
        return np.where(states[:, 0] < 0.0, 10.0, -10.0) if self.value else None


@pytest.mark.parametrize("name", ["greedy", "shooting", "cem"])
def test_every_planner_steers_by_the_value_where_the_plan_ends(name):
    from survive.planning import GreedyPlanner, sequence_planner

    planner = {
        "greedy": GreedyPlanner(),
        "shooting": sequence_planner(horizon=3, sequences=16),
        "cem": sequence_planner(horizon=3, sequences=16, iterations=2, elites=4),
    }[name]
    states = np.full((1, 1), 0.5, np.float32)

    def ends(models, seed):
        plan = planner.plan(models, states, np.random.default_rng(seed))[1][0]
        return float(states[0, 0] + np.where(plan == 1, 1.0, -1.0).sum())

    assert all(ends(Cliff(), seed) >= 0.0 for seed in range(20))
    assert any(ends(Cliff(value=False), seed) < 0.0 for seed in range(20))  # without it, all plans tie


class Trade(LineWorld):
    """Right leads to x = 1, of danger 0.5 but a safe future (V ~ 0); left to x = -1, of danger and value
    0.27 each: the worst of the two prefers left, their mean right."""

    def next_states_all(self, states):
        return np.stack([np.full_like(states, -1.0), np.full_like(states, 1.0)])

    def danger_logits(self, states):
        return np.where(states[:, 0] > 0, 0.0, -1.0)

    def value_logits(self, states):
        return np.where(states[:, 0] > 0, -10.0, -1.0)


@pytest.mark.parametrize("plan_score, chosen", [("max", 0), ("mean", 1), ("survival", 0)])
def test_the_greedy_planner_scores_its_one_step_plans_by_the_plan_score(plan_score, chosen):
    from survive.planning import make_planner

    planner = make_planner(SurviveConfig(planner="greedy", plan_score=plan_score, survival_value=True))
    for seed in range(5):
        actions, _ = planner.plan(Trade(), np.zeros((3, 1), np.float32), np.random.default_rng(seed))
        assert actions.tolist() == [chosen] * 3, seed


def test_the_shield_looks_ahead_to_the_value_beyond_its_horizon():
    from survive.planning import foreseen_danger, lookahead_scores

    arrivals = np.array([[-2.5], [1.5]], np.float32)  # from -2.5 no rule gets back right of 0 in two steps
    for horizon in (1, 3):
        danger = foreseen_danger(lookahead_scores(Cliff(), arrivals, horizon), "max")
        assert danger[0] > 0.99, horizon
        assert danger[1] < 0.01, horizon
        assert (foreseen_danger(lookahead_scores(Cliff(value=False), arrivals, horizon), "max") < 0.01).all()


def test_an_agent_with_the_value_plans_with_it(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(survival_value=True), seed=0).learn(150)
    models = agent.models.snapshot()
    states = agent.replay.view("states")[:8]
    with torch.no_grad():
        expected = agent.models.value.logits(torch.from_numpy(states)).numpy()
    np.testing.assert_allclose(models.value_logits(states), expected, rtol=1e-4, atol=1e-4)
    plain = tiny_config.replace(survival_value=False)
    assert Survive("CartPole-v1", plain, seed=0).models.snapshot().value_logits(states) is None


def test_the_values_target_after_a_safe_end_is_zero_and_after_a_failure_gamma():
    import torch.nn.functional as F

    from survive.models.batches import OutcomeBatch

    models, _ = chain_models()
    states = torch.tensor([[0.0], [1.0], [5.0]])
    batch = OutcomeBatch(states, states + 1.0, torch.tensor([ENDED_SAFELY, FAILED, GOES_ON]))
    target_model = models.value  # the bootstrap's copy: V(s') for a transition that goes on
    with torch.no_grad():
        ahead = target_model(batch.next_states)
        expected = F.binary_cross_entropy_with_logits(
            models.value.logits(states), GAMMA * torch.stack([torch.tensor(0.0), torch.tensor(1.0), ahead[2]])
        )
        assert models.value_loss(target_model, batch).item() == pytest.approx(expected.item())


class _Stub(torch.nn.Module):
    """A fixed function in a model's place."""

    def __init__(self, function) -> None:
        super().__init__()
        self.function = function

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return self.function(states)


class _ValueStub(_Stub):
    """A fixed value in the target copy's place: ``function`` gives its logits, of one member."""

    def member_logits(self, states: torch.Tensor) -> torch.Tensor:
        return self.function(states)[None]

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.function(states))


@pytest.mark.parametrize(("backup", "low", "high"), [("taken", 0.7, 1.0), ("candidates", 0.0, 0.2)])
def test_the_candidates_backup_values_the_best_action_not_the_one_taken(backup, low, high):
    # every remembered step from 0 took action 0 into a failure at 1; action 1 would have gone to 3, safe
    models, _ = chain_models(value_backup=backup, value_gradient_steps=150, danger_batch_size=64, normalize=False)
    models.transition.predict_all = lambda states: torch.stack([states + 1.0, torch.full_like(states, 3.0)])
    models.danger = _Stub(lambda states: (states[:, 0] - 1.0).abs().lt(0.5).float())  # fails at 1 only
    replay = ReplayBuffer(100, 1, outcomes=True)
    for _ in range(10):
        replay.add(np.array([0.0], np.float32), 0, np.array([1.0], np.float32))
        replay.mark_end(FAILED)
    for _ in range(4):
        models.update(Memories(replay, DangerMemory(100, 1)), 1)
    with torch.no_grad():
        value = models.value(torch.tensor([[0.0]])).item()
    assert low <= value <= high


def test_the_candidates_backup_takes_each_states_own_best_candidate_for_box_actions():
    import torch.nn.functional as F

    from survive.models.batches import OutcomeBatch

    config = SurviveConfig(gamma=GAMMA, survival_value=True, value_backup="candidates", action_levels=5)
    actions = action_set(gym.spaces.Box(-1.0, 1.0, (2,)), grid=True, levels=5)
    models = SurvivalModels(3, actions, config, torch.Generator().manual_seed(0))
    models.danger = _Stub(lambda x: torch.sigmoid(x[:, 0]))
    target = _ValueStub(lambda x: x[:, 1] - x[:, 2])
    states = torch.tensor([[0.0, 1.0, 2.0], [3.0, -1.0, 0.5], [-2.0, 0.0, 0.0]])
    batch = OutcomeBatch(states, states, torch.zeros(3, dtype=torch.long))
    with torch.no_grad():
        ahead = []
        for state in states:  # one state at a time: each its own candidates, their best
            nexts = models.transition.predict_all(state[None])[:, 0]  # (25 candidates, 3)
            ahead.append((models.danger(nexts) + (1 - models.danger(nexts)) * target(nexts)).min())
        expected = F.binary_cross_entropy_with_logits(models.value.logits(states), GAMMA * torch.stack(ahead))
        assert models.transition.predict_all(states).shape == (25, 3, 3)
        assert models.value_loss(target, batch).item() == pytest.approx(expected.item(), rel=1e-5)
