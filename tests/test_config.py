import dataclasses

import pytest

from survive import SurviveConfig
from survive.config import field_docs


def test_defaults_are_valid_and_frozen():
    config = SurviveConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.gamma = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    "field, value, allowed",
    [
        ("reverse_horizon", 0, ">= 1"),
        ("gamma", 1.0, "(0.0, 1.0)"),
        ("gamma", float("nan"), "(0.0, 1.0)"),
        ("planner", "beam", "'greedy', 'shooting'"),
        ("epsilon_start", 1.5, "[0.0, 1.0]"),
        ("transition_hidden", (64, 0), "tuple of positive integers"),
        ("danger_hidden", [64], "tuple of positive integers"),
        ("plan_sequences", 2.5, "integer >= 1"),
        ("normalize", "yes", "True or False"),
        ("danger_lr", 0.0, "(0.0, 1.0]"),
        ("danger_batch_size", 1, ">= 2"),
        ("planner", "beam", "'greedy', 'shooting', 'cem'"),
        ("plan_iterations", 0, "integer >= 1"),
        ("plan_elites", 0, "integer >= 1"),
        ("plan_smoothing", 0.0, "(0.0, 1.0]"),
        ("plan_discount", 1.5, "(0.0, 1.0]"),
        ("plan_greedy_rollouts", 1, "True or False"),
    ],
)
def test_invalid_values_name_field_value_and_range(field, value, allowed):
    with pytest.raises(ValueError) as error:
        SurviveConfig(**{field: value})
    message = str(error.value)
    assert field in message and repr(value) in message and allowed in message


def test_shooting_needs_a_hidden_transition_layer():
    with pytest.raises(ValueError, match="transition_hidden=.*at least one hidden layer"):
        SurviveConfig(transition_hidden=())
    with pytest.raises(ValueError, match="planner='cem'"):
        SurviveConfig(planner="cem", transition_hidden=())


def test_presets():
    assert SurviveConfig.preset("default") == SurviveConfig()
    paper = SurviveConfig.preset("paper", gamma=0.8)
    assert paper.planner == "greedy" and not paper.plan_greedy_rollouts and paper.gamma == 0.8
    with pytest.raises(ValueError, match="unknown preset 'fancy'.*'default', 'paper'"):
        SurviveConfig.preset("fancy")
    assert SurviveConfig(planner="greedy", transition_hidden=()).transition_hidden == ()


def test_paper_preset_is_one_step_and_forgetful():
    paper = SurviveConfig.paper()
    assert paper.planner == "greedy" and not paper.keep_danger_memory and not paper.normalize
    assert SurviveConfig.paper(gamma=0.5).gamma == 0.5
    # the literal reading, field by field; everything the paper does not give keeps the default
    literal = dict(planner="greedy", plan_greedy_rollouts=False, keep_danger_memory=False, normalize=False,
                   danger_bootstrap=False, gamma=0.9, reverse_horizon=10)  # fmt: skip
    default = SurviveConfig().to_dict()
    assert paper.to_dict() == {**default, **literal}
    assert SurviveConfig.preset("paper") == paper and SurviveConfig.preset("default") == SurviveConfig()


def test_dict_round_trip_and_unknown_keys():
    config = SurviveConfig(transition_hidden=(32, 16))
    assert SurviveConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown SurviveConfig field"):
        SurviveConfig.from_dict({"reverse_horizn": 3})


def test_every_field_has_a_docstring():
    docs = field_docs(SurviveConfig)
    assert set(docs) == {f.name for f in dataclasses.fields(SurviveConfig)}
    assert all(len(d) > 10 for d in docs.values())
