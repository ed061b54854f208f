import dataclasses
import re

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
        ("plan_amortized_confidence", 1.5, "(0.0, 1.0]"),
        ("amortized", "yes", "True or False"),
        ("amortized_hidden", (0,), "tuple of positive integers"),
        ("amortized_memory_size", 0, "integer >= 1"),
    ],
)
def test_invalid_values_name_field_value_and_range(field, value, allowed):
    with pytest.raises(ValueError) as error:
        SurviveConfig(**{field: value})
    message = str(error.value)
    assert field in message
    assert repr(value) in message
    assert allowed in message


def test_shooting_needs_a_hidden_transition_layer():
    with pytest.raises(ValueError, match="transition_hidden=.*at least one hidden layer"):
        SurviveConfig(transition_hidden=())
    with pytest.raises(ValueError, match="planner='cem'"):
        SurviveConfig(planner="cem", transition_hidden=())


def test_presets():
    assert SurviveConfig.preset("default") == SurviveConfig()
    paper = SurviveConfig.preset("paper", gamma=0.8)
    assert paper.planner == "greedy"
    assert not paper.plan_greedy_rollouts
    assert paper.gamma == 0.8
    with pytest.raises(ValueError, match="unknown preset 'fancy'.*'default', 'paper'"):
        SurviveConfig.preset("fancy")
    assert SurviveConfig(planner="greedy", transition_hidden=()).transition_hidden == ()


def test_paper_preset_is_one_step_and_forgetful():
    paper = SurviveConfig.paper()
    assert paper.planner == "greedy"
    assert not paper.keep_danger_memory
    assert not paper.normalize
    assert SurviveConfig.paper(gamma=0.5).gamma == 0.5
    # the literal reading, field by field; everything the paper does not give keeps the default
    literal = dict(planner="greedy", plan_greedy_rollouts=False, keep_danger_memory=False, normalize=False,
                   danger_bootstrap=False, gamma=0.9, reverse_horizon=10, survival_value=False)  # fmt: skip
    default = SurviveConfig().to_dict()
    assert paper.to_dict() == {**default, **literal}
    assert SurviveConfig.preset("paper") == paper
    assert SurviveConfig.preset("default") == SurviveConfig()


def test_dict_round_trip_and_unknown_keys():
    config = SurviveConfig(transition_hidden=(32, 16))
    assert SurviveConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown SurviveConfig field"):
        SurviveConfig.from_dict({"reverse_horizn": 3})


def test_every_field_has_a_docstring():
    docs = field_docs(SurviveConfig)
    assert set(docs) == {f.name for f in dataclasses.fields(SurviveConfig)}
    assert all(len(d) > 10 for d in docs.values())


GREEDY = {"planner": "greedy"}  # the one planner that accepts a transition model without hidden layers
BOUNDS = {
    # field: (values at the edge of what is accepted, values just past it), with any other settings needed
    "reverse_horizon": ([1], [0, 1.5, True]),
    "gamma": ([1e-9, 1 - 1e-9], [0.0, 1.0, float("nan"), "0.9"]),
    "reverse_horizon_share": ([None, 1.0, 1e-9], [0.0, 1.5]),
    "planner": (["greedy", "shooting", "cem", "tree"], ["beam"]),
    "plan_tree_depth": ([1], [0]),
    "action_levels": ([3, 21], [1, 2, 4]),
    "plan_horizon": ([1], [0]),
    "plan_sequences": ([1], [0, 2.5]),
    "plan_iterations": ([1], [0]),
    "plan_elites": ([1], [0]),
    "plan_smoothing": ([1.0, 1e-9], [0.0, 1.5]),
    "plan_box_sampling": (["grid", "uniform"], ["sobol"]),
    "plan_score": (["max", "mean", "survival"], ["min"]),
    "plan_discount": ([1.0, 1e-9], [0.0, 1.5]),
    "plan_persistence": ([0.0, 1 - 1e-9], [1.0, -0.1]),
    "plan_greedy_rollouts": ([True, False], [1]),
    "plan_warm_start": ([True, False], [0]),
    "plan_replan_above": ([None, 1.0, 1e-9], [0.0, 1.5]),
    "plan_amortized_confidence": ([1.0, 1e-9], [0.0, 1.5]),
    "plan_ensemble": (["worst", "mean", "best"], ["min", None]),
    "plan_ensemble_training": ([None, "worst", "mean", "best"], ["optimistic", 1]),
    "objective": (["survival", "reward"], ["return"]),
    "danger_threshold": ([1.0, 1e-9], [0.0, 1.5]),
    "reward_discount": ([1.0, 1e-9], [0.0, 1.5]),
    "reward_hidden": ([(), (1,)], [(0,), [64]]),
    "reward_lr": ([1.0, 1e-9], [0.0, 1.5]),
    "epsilon_start": ([0.0, 1.0], [-0.1, 1.5]),
    "epsilon_end": ([0.0, 1.0], [-0.1, 1.5]),
    "epsilon_decay_steps": ([0], [-1, 10.0]),
    "epsilon_failing": ([0.0, 1.0], [-0.1, 1.5]),
    "epsilon_failing_episodes": ([1, 50], [0, 2.0]),
    "transition_model": (["auto", "per_action", "conditioned"], ["shared"]),
    "transition_hidden": ([(1,), (8, 8)], [(64, 0), [64], (2.0,)]),
    "transition_ensemble": ([1, 7], [0, 2.0, True]),
    "danger_hidden": ([(), (1,)], [(0,), [64]]),
    "transition_lr": ([1.0, 1e-9], [0.0, 1.5]),
    "danger_lr": ([1.0, 1e-9], [0.0, 1.5]),
    "transition_batch_size": ([1], [0]),
    "danger_batch_size": ([2], [1]),
    "transition_gradient_steps": ([0], [-1]),
    "danger_gradient_steps": ([0], [-1]),
    "gradient_steps_per_env_step": ([None, 1e-9, 64], [0.0, float("inf"), -1]),
    "buffer_size": ([1], [0]),
    "danger_memory_size": ([11], [10]),  # at least reverse_horizon (10) + 1
    "keep_danger_memory": ([True, False], [1]),
    "danger_bootstrap": ([True, False], [0]),
    "normalize": ([True, False], ["yes"]),
    "compiled_training": ([True, False], [1]),
    "danger_prior": ([1e-9, 1 - 1e-9], [0.0, 1.0]),
    "survival_value": ([True, False], [1]),
    "value_hidden": ([(), (1,)], [(0,), [64]]),
    "value_lr": ([1.0, 1e-9], [0.0, 1.5]),
    "value_ensemble": ([1, 5], [0, 1.5]),
    "value_gamma": ([None, 1e-9, 1 - 1e-9], [0.0, 1.0]),
    "value_gradient_steps": ([0], [-1]),
    "value_backup": (["taken", "candidates"], ["best", None]),
    "value_failure_share": ([0.0, 1 - 1e-9], [1.0, -0.1]),
    "amortized": ([True, False], [1]),
    "amortized_hidden": ([(), (1,)], [(0,), [64]]),
    "amortized_lr": ([1.0, 1e-9], [0.0, 1.5]),
    "amortized_gradient_steps": ([0], [-1]),
    "amortized_memory_size": ([1], [0]),
    "failure": (["terminated", "info:crashed"], ["crashed", "info:", 3]),
    "failure_event": ([None, "life_lost", "negative_reward", "info:crashed"], ["lives", "info:", 3]),
}


def test_every_field_has_its_bounds_tested():
    assert set(BOUNDS) == {field.name for field in dataclasses.fields(SurviveConfig)}


@pytest.mark.parametrize("field", sorted(BOUNDS))
def test_every_field_accepts_its_edges_and_names_what_is_past_them(field):
    accepted, refused = BOUNDS[field]
    for value in accepted:
        assert getattr(SurviveConfig(**{field: value}), field) == value
    for value in refused:
        with pytest.raises(ValueError) as error:
            SurviveConfig(**{field: value})
        message = str(error.value)
        assert f"SurviveConfig.{field}={value!r} is invalid: expected " in message, message


def test_a_transition_model_without_hidden_layers_is_only_for_the_greedy_planner():
    assert SurviveConfig(**GREEDY, transition_hidden=()).transition_hidden == ()
    for planner in ("shooting", "cem"):
        with pytest.raises(ValueError, match=f"planner='{planner}'"):
            SurviveConfig(planner=planner, transition_hidden=())


def test_the_help_states_each_range_from_the_same_place_as_the_check():
    from survive.cli import build_parser
    from survive.config import accepts

    train = build_parser()._subparsers._group_actions[0].choices["train"]  # type: ignore[union-attr]
    helps = {action.dest.removeprefix("config_"): action.help for action in train._actions}
    for field in dataclasses.fields(SurviveConfig):
        accepted = accepts(field.name)
        if accepted is None:  # failure names: checked by what they name
            continue
        assert f"({accepted.describe()}; default: " in helps[field.name], field.name
        with pytest.raises(ValueError, match=f"expected {re.escape(accepted.describe())}"):
            SurviveConfig(**{field.name: "not a value"})


def test_epsilon_falls_linearly_over_its_decay_steps_and_stays():
    config = SurviveConfig(epsilon_start=0.5, epsilon_end=0.1, epsilon_decay_steps=1_000)
    assert config.epsilon_at(0) == 0.5
    assert config.epsilon_at(250) == pytest.approx(0.4)
    assert config.epsilon_at(1_000) == pytest.approx(0.1)
    assert config.epsilon_at(5_000) == pytest.approx(0.1)
    assert SurviveConfig(epsilon_start=0.5, epsilon_end=0.1, epsilon_decay_steps=0).epsilon_at(0) == pytest.approx(0.1)


def test_epsilon_returns_with_the_share_of_recent_ends_that_failed_and_never_below_the_schedule():
    config = SurviveConfig(epsilon_start=0.1, epsilon_end=0.0, epsilon_decay_steps=1_000, epsilon_failing=0.4)
    assert config.epsilon_at(5_000) == 0.0  # no end seen yet: the schedule alone
    assert config.epsilon_at(5_000, [True, False, True, True]) == pytest.approx(0.3)
    assert config.epsilon_at(5_000, [False] * 4) == 0.0
    assert config.epsilon_at(0, [True, False, False, False]) == pytest.approx(0.1)  # the schedule is higher
    assert SurviveConfig().epsilon_at(5_000, [True] * 10) == 0.0  # off by default


DEFAULTS = {
    "reverse_horizon": 10,
    "gamma": 0.95,
    "reverse_horizon_share": None,
    "planner": "shooting",
    "plan_tree_depth": 3,
    "plan_replan_above": None,
    "action_levels": 3,
    "plan_horizon": 30,
    "plan_sequences": 32,
    "plan_iterations": 3,
    "plan_elites": 8,
    "plan_smoothing": 0.7,
    "plan_box_sampling": "grid",
    "plan_score": "max",
    "plan_discount": 1.0,
    "plan_persistence": 0.7,
    "plan_greedy_rollouts": True,
    "plan_warm_start": True,
    "plan_amortized_confidence": 0.9,
    "plan_ensemble": "worst",
    "plan_ensemble_training": None,
    "objective": "survival",
    "danger_threshold": 0.5,
    "reward_discount": 0.99,
    "reward_hidden": [64],
    "reward_lr": 0.001,
    "epsilon_start": 0.1,
    "epsilon_end": 0.0,
    "epsilon_decay_steps": 1000,
    "epsilon_failing": 0.0,
    "epsilon_failing_episodes": 10,
    "transition_model": "auto",
    "transition_hidden": [64],
    "transition_ensemble": 1,
    "danger_hidden": [64],
    "transition_lr": 0.001,
    "danger_lr": 0.001,
    "transition_batch_size": 128,
    "danger_batch_size": 128,
    "transition_gradient_steps": 200,
    "danger_gradient_steps": 200,
    "gradient_steps_per_env_step": None,
    "buffer_size": 100000,
    "danger_memory_size": 20000,
    "keep_danger_memory": True,
    "danger_bootstrap": True,
    "normalize": True,
    "compiled_training": True,
    "danger_prior": 0.02,
    "survival_value": False,
    "value_hidden": [64],
    "value_lr": 0.001,
    "value_ensemble": 1,
    "value_gamma": None,
    "value_gradient_steps": 50,
    "value_backup": "taken",
    "value_failure_share": 0.25,
    "amortized": False,
    "amortized_hidden": [64],
    "amortized_lr": 0.001,
    "amortized_gradient_steps": 50,
    "amortized_memory_size": 5000,
    "failure": "terminated",
    "failure_event": None,
}
"""The measured defaults, pinned: changing one changes every run that keeps it (README, benchmarks), so it is
done on purpose, with the notebook's measurement and a CHANGELOG line."""


def test_the_defaults_are_the_measured_ones():
    assert SurviveConfig().to_dict() == DEFAULTS


def test_the_danger_memory_must_hold_a_failures_whole_head():
    with pytest.raises(ValueError, match=r"danger_memory_size=5 is invalid: expected an integer >= 11"):
        SurviveConfig(danger_memory_size=5)
    with pytest.raises(ValueError, match=r"danger_memory_size=5 is invalid: expected an integer >= 6"):
        SurviveConfig(danger_memory_size=5, reverse_horizon=5)
    assert SurviveConfig(danger_memory_size=6, reverse_horizon=5).danger_memory_size == 6
