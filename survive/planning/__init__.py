"""Choosing the least dangerous action through the models (paper Algorithm 1, inner loop).

Every planner follows one rule, "take the action whose predicted future is least dangerous", and one
contract: ``plan(models, states, rng, previous) -> (actions, plans)``, where ``plans`` (batch,
plan_length) int64 candidate indices, or (batch, plan_length, d) float32 internal box actions, is what
:meth:`survive.Survive.predict` hands back as its state, and ``previous`` is that state from the previous
step (or None). Planners are built once from the config (:func:`make_planner`) and hold no state of their
own: the warm start travels in ``plans``.

The package is split by topic, each module standing on those before it (mbrl-lib's ``mbrl/planning``):

- :mod:`~survive.planning.world_model`: the :class:`WorldModel` protocol, what planners need of the models;
- :mod:`~survive.planning.scores`: how a plan is scored, in one place (:class:`LeastDanger`, the paper's
  objective, and :class:`SafeReturn`, survival and reward together);
- :mod:`~survive.planning.rule`: the paper's one-step rule followed through the models (closed-loop
  continuations, the shield's look-ahead);
- :mod:`~survive.planning.samplers` and :mod:`~survive.planning.cem`: the cross-entropy method's
  distributions and its loop, with the warm start;
- :mod:`~survive.planning.planners`: :class:`GreedyPlanner` (the paper's one-step rule) and
  :class:`SequencePlanner` (sequences rolled out and ranked by the objective, mbrl-lib's
  ``TrajectoryOptimizer``; random shooting is CEM's one-round case).
"""

from survive.planning.cem import CrossEntropy, join, shifted
from survive.planning.planners import (
    GreedyPlanner,
    Planner,
    SequencePlanner,
    TreePlanner,
    make_planner,
    sequence_planner,
)
from survive.planning.rule import follow_rule, greedy_continuations, lookahead_scores
from survive.planning.samplers import (
    BoxFit,
    BoxSampler,
    CategoricalSampler,
    Sampler,
    persist,
    sample_sequences,
    uniform,
)
from survive.planning.scores import (
    TIE_TOLERANCE,
    LeastDanger,
    SafeReturn,
    danger_limit,
    foreseen_danger,
    pick_least,
)
from survive.planning.world_model import Rewards, WorldModel, box_candidates, one_step

__all__ = [
    "TIE_TOLERANCE",
    "BoxFit",
    "BoxSampler",
    "CategoricalSampler",
    "CrossEntropy",
    "GreedyPlanner",
    "LeastDanger",
    "Planner",
    "Rewards",
    "SafeReturn",
    "Sampler",
    "SequencePlanner",
    "TreePlanner",
    "WorldModel",
    "box_candidates",
    "danger_limit",
    "follow_rule",
    "foreseen_danger",
    "greedy_continuations",
    "join",
    "lookahead_scores",
    "make_planner",
    "one_step",
    "persist",
    "pick_least",
    "sample_sequences",
    "sequence_planner",
    "shifted",
    "uniform",
]
