"""The amortized policy (``amortized``): it learns the planner's choices, acts alone only where it is
confident, changes nothing in training, and is saved with the agent."""

import numpy as np
import pytest
import torch

from survive import Survive
from survive.policy import PlanningPolicy
from tests.test_planning import LineWorld


def test_training_is_the_same_with_the_amortized_policy_or_without_it(tiny_config):
    plain = Survive("CartPole-v1", tiny_config, seed=0).learn(300)
    amortized = Survive("CartPole-v1", tiny_config.replace(amortized=True), seed=0).learn(300)
    assert (plain.episodes, plain.failures) == (amortized.episodes, amortized.failures)
    for name in ("transition", "danger"):
        mine, theirs = getattr(plain.models, name).state_dict(), getattr(amortized.models, name).state_dict()
        assert all(torch.equal(mine[k], theirs[k]) for k in mine), name
    np.testing.assert_array_equal(plain.replay.view("actions"), amortized.replay.view("actions"))
    assert amortized.models.losses["policy_loss"] is not None
    assert "policy_loss" not in plain.models.losses


def test_the_policy_learns_the_planners_choices(tiny_config):
    config = tiny_config.replace(amortized=True, epsilon_start=0.0, epsilon_end=0.0, amortized_memory_size=50)
    agent = Survive("CartPole-v1", config, seed=1).learn(120)
    # without exploration the actions taken are the planner's; only the newest 50 are kept
    kept = agent.choices.state_dict()  # oldest first
    np.testing.assert_array_equal(kept["choices"].numpy(), agent.replay.view("actions")[-50:])
    np.testing.assert_array_equal(kept["states"].numpy(), agent.replay.view("states")[-50:])
    before = agent.models.losses["policy_loss"]
    agent.set_planning(plan_amortized_confidence=0.5)  # two actions: it always acts alone
    states = agent.choices.view("states")
    actions, _ = agent.predict(states, deterministic=True)
    logits = agent.models.policy.logits(torch.from_numpy(states)).detach().numpy()
    np.testing.assert_array_equal(actions, logits.argmax(axis=1))
    assert before < np.log(2)  # it has learned something: better than a coin


class Sure(LineWorld):
    """LineWorld whose policy goes left (action 0) with probability 0.99 where x < 0, else 0.6 right."""

    def policy_logits(self, states):
        sure = states[:, 0] < 0.0
        return np.where(sure[:, None], [np.log(0.99), np.log(0.01)], [np.log(0.4), np.log(0.6)])


def test_predict_acts_alone_only_where_the_policy_is_confident(tiny_config):
    config = tiny_config.replace(amortized=True, plan_amortized_confidence=0.9, planner="greedy")
    policy = PlanningPolicy(config, Survive.from_spaces(*_spaces(), config).actions, decision_key=0)
    # LineWorld's planner goes left everywhere (danger grows to the right), so left of 0 the policy's
    # left agrees and is taken alone; at x > 0 the policy (0.6 right) is unsure: the planner goes left
    states = np.array([[-3.0], [2.0], [-1.0]], np.float32)
    chosen, alone = policy.amortized(Sure(), states)
    assert alone.tolist() == [True, False, True]
    assert chosen.tolist() == [0, 1, 0]
    actions, plans = policy.predict(Sure(), states, None, None, True, np.random.default_rng(0), 0.0)
    assert actions.tolist() == [0, 0, 0]
    assert plans.shape == (3, 1)

    class Contrary(Sure):  # a confident policy that goes right, against the planner
        def policy_logits(self, states):
            return np.tile([np.log(0.01), np.log(0.99)], (len(states), 1))

    actions, _ = policy.predict(Contrary(), states, None, None, True, np.random.default_rng(0), 0.0)
    assert actions.tolist() == [1, 1, 1]  # alone: the planner was not asked
    unsure = PlanningPolicy(config.replace(plan_amortized_confidence=1.0), policy.actions, decision_key=0)
    actions, _ = unsure.predict(Contrary(), states, None, None, True, np.random.default_rng(0), 0.0)
    assert actions.tolist() == [0, 0, 0]  # never sure enough: the planner decides


def test_a_plan_handed_back_starts_with_the_policys_action_and_keeps_the_last_plans_rest(tiny_config):
    config = tiny_config.replace(amortized=True, plan_amortized_confidence=0.9, plan_horizon=3)
    policy = PlanningPolicy(config, Survive.from_spaces(*_spaces(), config).actions, decision_key=0)
    states = np.array([[-3.0], [-2.0]], np.float32)
    previous = np.array([[1, 1, 0], [1, 0, 1]])
    _, plans = policy.predict(Sure(), states, previous, np.array([False, True]), True, np.random.default_rng(0), 0.0)
    # row 0 goes on: its last plan moved on (1, 0, then 0 repeated) with the policy's action first;
    # row 1 starts an episode: the policy's action throughout
    assert plans.tolist() == [[0, 0, 0], [0, 0, 0]]
    previous = np.array([[1, 1, 1], [1, 1, 1]])
    _, plans = policy.predict(Sure(), states, previous, np.array([False, True]), True, np.random.default_rng(0), 0.0)
    assert plans.tolist() == [[0, 1, 1], [0, 0, 0]]


def test_rows_the_policy_is_unsure_of_are_planned_from_their_own_last_plans(tiny_config):
    config = tiny_config.replace(amortized=True, plan_amortized_confidence=0.9, plan_horizon=3)
    policy = PlanningPolicy(config, Survive.from_spaces(*_spaces(), config).actions, decision_key=0)
    states = np.array([[-3.0], [2.0], [-1.0], [3.0]], np.float32)  # alone, planned, alone, planned
    previous = np.array([[1, 1, 0], [1, 0, 1], [0, 1, 1], [0, 0, 1]])
    goes_on = np.zeros(4, bool)
    actions, plans = policy.predict(Sure(), states, previous, goes_on, True, np.random.default_rng(0), 0.0)
    unsure = [1, 3]
    planned, planned_plans = policy.predict(
        Sure(), states[unsure], previous[unsure], goes_on[unsure], True, np.random.default_rng(0), 0.0
    )
    np.testing.assert_array_equal(actions[unsure], planned)
    np.testing.assert_array_equal(plans[unsure], planned_plans)
    assert actions[[0, 2]].tolist() == [0, 0]  # the policy's, alone


def test_the_amortized_policy_is_saved_and_loaded(tmp_path, tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(amortized=True), seed=0).learn(150)
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    for key, tensor in agent.models.policy.state_dict().items():
        assert torch.equal(tensor, loaded.models.policy.state_dict()[key]), key
    np.testing.assert_array_equal(agent.choices.view("choices"), loaded.choices.view("choices"))
    assert torch.equal(agent.random.policy.get_state(), loaded.random.policy.get_state())
    states = agent.replay.view("states")[:20]
    mine, theirs = (a.predict(states, deterministic=True)[0] for a in (agent, loaded))
    np.testing.assert_array_equal(mine, theirs)
    steps = {a: a.models.policy_optimizer.state_dict()["state"][0]["step"].item() for a in (agent, loaded)}
    for a in (agent, loaded):  # the loaded agent's policy goes on learning from where it was
        a.learn(300, reset_num_timesteps=False)
    assert loaded.num_timesteps == agent.num_timesteps == 450  # (the loaded one started a new episode)
    assert all(a.models.policy_optimizer.state_dict()["state"][0]["step"].item() > steps[a] for a in (agent, loaded))
    plain = Survive.from_spaces(agent.observation_space, agent.action_space, tiny_config)
    with pytest.raises(ValueError, match="policy model but the config lacks amortized=True"):
        plain.load_state_dict(*agent.state_dict())


def test_an_untrained_policy_never_acts_alone(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(amortized=True, plan_amortized_confidence=1e-9), seed=0)
    assert agent.models.snapshot().policy_logits(np.zeros((1, 4), np.float32)) is None
    agent.learn(40)  # an episode ends: the policy has trained, and acts (at this confidence, everywhere)
    assert agent.models.snapshot().policy_logits(np.zeros((1, 4), np.float32)) is not None


def test_box_actions_are_refused_with_a_clear_error(tiny_config):
    import gymnasium as gym

    box = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    with pytest.raises(ValueError, match="amortized=True needs a Discrete action space"):
        Survive.from_spaces(box, box, tiny_config.replace(amortized=True))


def _spaces():
    import gymnasium as gym

    return gym.spaces.Box(-10.0, 10.0, (1,), np.float32), gym.spaces.Discrete(2)
