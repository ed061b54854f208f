"""Telling the planner's limits from the learners' (mbrl-lib keeps such tools in ``mbrl/diagnostics``).

Survive learns two things, where each action leads and how dangerous a state is, and plans through
them. Here either can be replaced by the truth: the env's own simulator as the transition model, the
env's own termination rule (or a graded version of it) as the danger map; everything else (the
planner, its config, ``predict``) stays the agent's. A body the planner cannot keep up with perfect
models is the planner's limit; one it keeps up with the truth but not with what it learned is the
learners'.

- :mod:`~survive.diagnostics.bodies`: the suite's bodies set from observations and stepped, and their rules;
- :mod:`~survive.diagnostics.worlds`: the simulator and the rule as a :class:`survive.planning.WorldModel`;
- :mod:`~survive.diagnostics.fitted_value`: a survival value fitted on the simulator (value iteration);
- :mod:`~survive.diagnostics.perfect_models`: greedy episodes of an agent's planner in such worlds;
- :mod:`~survive.diagnostics.rollout_error`: how far the learned models drift over open-loop rollouts.
"""

from survive.diagnostics.bodies import BODIES, Body, body_of
from survive.diagnostics.fitted_value import FitSettings, FittedValue, fit_survival_value
from survive.diagnostics.perfect_models import DANGERS, MODELS, Episode, play, world_for
from survive.diagnostics.rollout_error import RolloutErrors, rollout_errors
from survive.diagnostics.worlds import Counted, Judged, RuleDanger, SimulatorWorld

__all__ = [
    "BODIES",
    "DANGERS",
    "MODELS",
    "Body",
    "Counted",
    "Episode",
    "FitSettings",
    "FittedValue",
    "Judged",
    "RolloutErrors",
    "RuleDanger",
    "SimulatorWorld",
    "body_of",
    "fit_survival_value",
    "play",
    "rollout_errors",
    "world_for",
]
