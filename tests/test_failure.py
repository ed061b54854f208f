"""What counts as a failure: named predicates, info keys, saved with the agent, and the warning for envs
whose terminations include successes."""

import numpy as np
import pytest

from survive import Survive, SurviveConfig
from survive.failure import EpisodeEnd, failure_predicate, failure_warning, register_failure
from tests.helpers import GridWorld


def end(reward=0.0, terminated=True, truncated=False, info=None):
    return EpisodeEnd(np.zeros(1), reward, terminated, truncated, info or {})


def test_named_predicates():
    assert failure_predicate("terminated")(end())
    assert not failure_predicate("terminated")(end(terminated=False))
    assert failure_predicate("terminated_with_penalty")(end(reward=-100.0))
    assert not failure_predicate("terminated_with_penalty")(end(reward=100.0))  # a landing
    assert not failure_predicate("never")(end())
    crashed = failure_predicate("info:crashed")
    assert crashed(end(info={"crashed": True}, terminated=False, truncated=True))
    assert not crashed(end())


def test_unknown_failure_names_are_refused_with_the_accepted_ones():
    with pytest.raises(
        ValueError, match=r"SurviveConfig.failure='crash' is invalid: expected one of 'terminated'.*'info:<key>'"
    ):
        SurviveConfig(failure="crash")
    with pytest.raises(ValueError, match="info:<key>"):
        SurviveConfig(failure="info:")


def test_a_registered_predicate_can_be_used_and_names_cannot_be_taken_twice(monkeypatch):
    from survive.failure import FAILURES

    monkeypatch.setattr("survive.failure.FAILURES", dict(FAILURES))  # registering changes a module global
    register_failure("test_low_reward", lambda e: e.reward < -5)
    assert SurviveConfig(failure="test_low_reward").failure == "test_low_reward"
    with pytest.raises(ValueError, match="taken"):
        register_failure("terminated", lambda e: True)


@pytest.mark.parametrize(
    "failure, land, expected",
    [
        ("terminated", False, 1),
        ("terminated", True, 1),  # every termination
        ("terminated_with_penalty", False, 1),
        ("terminated_with_penalty", True, 0),  # only the crash
        ("info:crashed", False, 1),
        ("info:crashed", True, 0),
        ("never", False, 0),
    ],
)
def test_the_agent_counts_and_labels_failures_by_its_predicate(failure, land, expected, tiny_config):
    # every GridWorld episode ends within 3 steps; with H_r = 1 a failure's last two states are dangerous
    config = tiny_config.replace(failure=failure, reverse_horizon=1, gamma=0.5)
    agent = Survive(GridWorld(land=land), config=config, seed=0)
    agent.learn(40)
    assert agent.failures == expected * agent.episodes
    dangerous, safe = len(agent.danger_memory.dangerous), len(agent.danger_memory.safe)
    assert (dangerous > 0) == bool(expected)
    assert safe > 0  # a landing's states are all known to be safe, a crash's first state too
    if not expected:  # nothing failed: every state of every episode is known and safe
        assert safe == sum(record["length"] + 1 for record in agent.logger.records)


def test_the_failure_rule_is_saved_with_the_agent(tmp_path, tiny_config):
    agent = Survive(GridWorld(land=True), config=tiny_config.replace(failure="terminated_with_penalty"), seed=0)
    agent.save(tmp_path / "agent")
    loaded = Survive.load(tmp_path / "agent", env=GridWorld(land=True))
    assert loaded.config.failure == "terminated_with_penalty"
    assert not loaded.experience.is_failure(end(reward=1.0))


def test_envs_that_terminate_on_success_warn(tiny_config):
    assert "wrong objective" in failure_warning("Acrobot-v1", "terminated")
    assert "terminated_with_penalty" in failure_warning("LunarLander-v3", "terminated")
    assert failure_warning("LunarLander-v3", "terminated_with_penalty") is None
    assert failure_warning("CartPole-v1", "terminated") is None
    with pytest.warns(UserWarning, match="MountainCar-v0: termination is reaching the goal"):
        Survive("MountainCar-v0", config=tiny_config, seed=0).learn(1)
