"""The contract every agent keeps whatever its actions and planner, SB3's API: ``learn`` returns the agent,
``predict`` gives actions of the env's space for one observation or a batch, with the state passed back
or dropped, ``save``/``load`` give back the same agent, which learns on, and one seed gives one agent.

Parametrized over action kind x planner, as SB3's tests run over their model list, on the tests' own
unstable 1-D system (``helpers.Balance``) with a Discrete(3) or a Box push.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive
from survive.models import ConditionedTransitionModel, PerActionTransitionModel
from tests.helpers import BALANCE, BALANCE_DISCRETE

ACTION_KINDS = ["discrete", "box"]
PLANNERS = ["greedy", "shooting", "cem"]
ENVS = {"discrete": BALANCE_DISCRETE, "box": BALANCE}
STEPS = 150
"""Enough for a few failures on Balance, so that every memory and model is in use."""

OBSERVATIONS = np.linspace(-0.9, 0.9, 7, dtype=np.float32)[:, None]

pytestmark = [pytest.mark.parametrize("kind", ACTION_KINDS), pytest.mark.parametrize("planner", PLANNERS)]


def make(kind, planner, tiny_config, seed=0):
    return Survive(ENVS[kind], config=tiny_config.replace(planner=planner), seed=seed)


@pytest.fixture
def agent(kind, planner, tiny_config):
    return make(kind, planner, tiny_config).learn(STEPS)


def in_space(agent, actions):
    """Whether every action of a batch is one the env's action space holds."""
    return all(agent.action_space.contains(action) for action in actions)


def test_learn_returns_the_agent_after_its_steps_and_its_failures(kind, planner, tiny_config):
    agent = make(kind, planner, tiny_config)
    assert agent.learn(STEPS) is agent  # every action it took was in the space: Balance asserts it
    assert agent.num_timesteps == STEPS
    assert agent.episodes >= 1
    assert agent.failures >= 1
    # 'auto' picks a network per action for a Discrete space, one conditioned on the action for a Box
    expected = PerActionTransitionModel if kind == "discrete" else ConditionedTransitionModel
    assert isinstance(agent.models.transition, expected)
    assert in_space(agent, agent.actions.to_env(agent.replay.view("actions")))


@pytest.mark.parametrize("deterministic", [True, False], ids=["deterministic", "stochastic"])
def test_predict_gives_one_observation_an_action_of_the_space_and_its_plan(agent, planner, deterministic):
    action, plans = agent.predict(OBSERVATIONS[0], deterministic=deterministic)
    assert agent.action_space.contains(action)
    assert np.asarray(action).dtype == agent.action_space.dtype
    length = 1 if planner == "greedy" else agent.config.plan_horizon
    assert agent.planner.plan_length == length
    assert plans.shape == (1, length, *agent.actions.shape)
    if deterministic:  # the action is the first step of the plan, in the env's units
        np.testing.assert_array_equal(agent.actions.to_env(plans[:, 0])[0], action)


@pytest.mark.parametrize("deterministic", [True, False], ids=["deterministic", "stochastic"])
def test_predict_gives_a_batch_actions_of_the_space_with_the_state_passed_back_or_dropped(agent, deterministic):
    n = len(OBSERVATIONS)
    _, plans = agent.predict(OBSERVATIONS, deterministic=deterministic)
    restart = np.arange(n) % 2 == 0
    for state, episode_start in ((None, None), (plans, None), (plans, restart), (None, restart)):
        actions, new_plans = agent.predict(
            OBSERVATIONS, state=state, episode_start=episode_start, deterministic=deterministic
        )
        assert actions.shape == (n, *agent.action_space.shape)
        assert in_space(agent, actions)
        assert new_plans.shape == (n, agent.planner.plan_length, *agent.actions.shape)
        if deterministic:  # a batch gets the actions its rows get one by one; a restarted row drops its plan
            starts = np.zeros(n, bool) if episode_start is None else episode_start
            alone = [
                agent.predict(o, state=None if state is None or start else plan[None], deterministic=True)
                for o, plan, start in zip(OBSERVATIONS, plans, starts)
            ]
            np.testing.assert_array_equal(actions, np.stack([action for action, _ in alone]))
            np.testing.assert_array_equal(new_plans, np.concatenate([plan for _, plan in alone]))
    longer = np.concatenate([plans, plans[:, -1:]], axis=1)
    for wrong in (plans[:-1], np.concatenate([plans, plans[:1]]), longer):  # rows too few or many, plans too long
        with pytest.raises(ValueError, match="plans returned by the previous call"):
            agent.predict(OBSERVATIONS, state=wrong)


def test_save_and_load_give_back_the_same_agent_which_learns_on_as_it_would_have(agent, kind, tmp_path):
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    assert loaded.config == agent.config
    assert loaded.num_timesteps == agent.num_timesteps
    assert loaded.action_space == agent.action_space
    assert loaded.observation_space == agent.observation_space
    (tensors, meta), (loaded_tensors, loaded_meta) = agent.state_dict(), loaded.state_dict()
    for group in ("weights", "memory"):  # the models, the optimizers' moments, the memories
        assert tensors[group].keys() == loaded_tensors[group].keys()
        for name, tensor in tensors[group].items():
            assert torch.equal(tensor, loaded_tensors[group][name]), name
    assert meta == loaded_meta  # counters, NumPy generators, optimizer step counts
    np.testing.assert_array_equal(loaded.replay.view("actions"), agent.replay.view("actions"))
    actions, plans = agent.predict(OBSERVATIONS, deterministic=True)
    np.testing.assert_array_equal(loaded.predict(OBSERVATIONS, deterministic=True)[0], actions)
    np.testing.assert_array_equal(
        loaded.predict(OBSERVATIONS, state=plans, deterministic=True)[0],
        agent.predict(OBSERVATIONS, state=plans, deterministic=True)[0],
    )
    # and both go on identically in a new env of the same kind
    for each in (agent, loaded):
        each.set_env(gym.make(ENVS[kind]))
        each.learn(50, reset_num_timesteps=False)
    assert loaded.num_timesteps == STEPS + 50
    for name, tensor in agent.state_dict()[0]["weights"].items():
        assert torch.equal(tensor, loaded.state_dict()[0]["weights"][name]), name


def test_the_same_seed_gives_the_same_agent_and_another_seed_another(kind, planner, tiny_config):
    a, b, c = (make(kind, planner, tiny_config, seed).learn(STEPS) for seed in (5, 5, 6))
    assert [r["length"] for r in a.logger.records] == [r["length"] for r in b.logger.records]
    weights, other_weights = a.state_dict()[0]["weights"], b.state_dict()[0]["weights"]
    for name, tensor in weights.items():
        assert torch.equal(tensor, other_weights[name]), name
    np.testing.assert_array_equal(a.danger(OBSERVATIONS), b.danger(OBSERVATIONS))
    for deterministic in (True, False):
        np.testing.assert_array_equal(
            a.predict(OBSERVATIONS, deterministic=deterministic)[0],
            b.predict(OBSERVATIONS, deterministic=deterministic)[0],
        )
    assert any(not torch.equal(tensor, c.state_dict()[0]["weights"][name]) for name, tensor in weights.items())
