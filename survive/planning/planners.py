"""The planners, built once from the config (:func:`make_planner`): :class:`GreedyPlanner`, the paper's
one-step rule, :class:`SequencePlanner`, action sequences searched by the cross-entropy method, and
:class:`TreePlanner`, every short sequence of a few actions."""

from __future__ import annotations

import itertools
from functools import partial
from typing import Any, Generic

import numpy as np

from survive.batch_random import Random, RowGenerators
from survive.config import SurviveConfig
from survive.planning.cem import CrossEntropy, shifted
from survive.planning.samplers import BoxFit, BoxSampler, CategoricalSampler, Fit, Sampler
from survive.planning.scores import LeastDanger, SafeReturn, pick_least
from survive.planning.world_model import WorldModel, box_candidates


class SequencePlanner(Generic[Fit]):
    """Planning over action sequences (mbrl-lib's ``TrajectoryOptimizer``): the best one the ``optimizer``
    finds by the ``objective`` (default :class:`LeastDanger`), its first action taken.

    With ``warm_start``, the previous plan moved on one step (:func:`shifted`) joins the first round, so
    a good plan found once is not lost to sampling (model-predictive control's warm start); with
    ``greedy_rollouts``, so do the closed-loop :func:`greedy_continuations`, one per candidate first
    action. With ``replan_above``, a row whose shifted plan foresees a danger (:meth:`LeastDanger.danger`
    of its score from the new state) of at most that keeps it and is not planned (event-triggered
    replanning). Plans are (batch, horizon) int64 or, for box actions, (batch, horizon, d) float32. Built by
    :func:`sequence_planner`.
    """

    def __init__(
        self,
        optimizer: CrossEntropy[Fit],
        horizon: int,
        objective: LeastDanger | None = None,
        warm_start: bool = True,
        greedy_rollouts: bool = False,
        replan_above: float | None = None,
    ) -> None:
        self.optimizer, self.plan_length, self.objective = optimizer, horizon, objective or LeastDanger()
        self.warm_start, self.greedy_rollouts, self.replan_above = warm_start, greedy_rollouts, replan_above

    def plan(
        self, models: WorldModel, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        if previous is None or self.replan_above is None:
            return self._search(models, states, rng, previous)
        kept = shifted(previous).astype(self.optimizer.sampler.dtype, copy=False)
        # the danger the plan foresees, as LeastDanger scores it (the reward objective ranks by return)
        foreseen = self.objective.danger(LeastDanger.__call__(self.objective, models, states, kept[:, None])[:, 0])
        keep = foreseen <= self.replan_above
        if keep.all():
            return kept[:, 0], kept
        if not keep.any():
            return self._search(models, states, rng, previous)
        actions, plans = kept[:, 0].copy(), kept.copy()
        rows = rng.rows(~keep) if isinstance(rng, RowGenerators) else rng  # one generator per row: theirs
        actions[~keep], plans[~keep] = self._search(models, states[~keep], rows, previous[~keep])
        return actions, plans

    def _search(
        self, models: WorldModel, states: np.ndarray, rng: Random, previous: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        warm = shifted(previous) if previous is not None and self.warm_start else None
        sampler, objective, horizon = self.optimizer.sampler, self.objective, self.plan_length
        first, filled = None, None
        if self.greedy_rollouts:
            # where the continuations join the last round only (random shooting), each stops once it loses
            stops = self.optimizer.iterations == 1 and objective.least_stops
            followed = sampler.greedy_until_losing(models, states, horizon, objective) if stops else None
            if followed is not None:
                first, filled = followed
            else:
                first = sampler.greedy(models, states, horizon, objective)
        score, least = partial(objective, models, states), partial(objective.least, models, states, filled=filled)
        best = self.optimizer.optimize(models, score, len(states), horizon, rng, first, warm, least)
        return best[:, 0], best.astype(sampler.dtype, copy=False)


def sequence_planner(
    horizon: int,
    sequences: int,
    iterations: int = 1,
    elites: int = 8,
    smoothing: float = 0.7,
    persistence: float = 0.0,
    box: bool = False,
    grid: bool = False,
    **planner: Any,
) -> SequencePlanner[Any]:
    """Planning over sequences of ``horizon`` steps: random shooting with one round of ``sequences``, the
    cross-entropy method with more (:class:`CrossEntropy`), over discrete actions (:class:`CategoricalSampler`)
    or, with ``box``, box actions in [-1, 1]^d (:class:`BoxSampler`, ``grid``: its first round on the
    grid {-1, 0, 1}^d). ``planner``: :class:`SequencePlanner`'s keywords."""
    sampler: Sampler[Any] = BoxSampler(persistence, grid) if box else CategoricalSampler(persistence)
    return SequencePlanner(CrossEntropy(sampler, sequences, iterations, elites, smoothing), horizon, **planner)


class GreedyPlanner:
    """The paper's rule: the candidate action whose predicted next state is least dangerous, each candidate
    scored as a one-step plan by ``objective`` (:meth:`LeastDanger.rank_next`: with a survival value, the
    plan score weighs the next state's danger and its value). Plans are (batch, 1) candidate indices or,
    with ``box``, (batch, 1, d) internal box actions."""

    plan_length = 1

    def __init__(self, objective: LeastDanger | None = None, box: bool = False) -> None:
        self.objective, self.box = objective or LeastDanger(), box

    def plan(
        self, models: WorldModel, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        picked = pick_least(self.objective.rank_next(models, states)[0].T, rng)
        actions = box_candidates(models)[picked] if self.box else picked
        return actions, actions[:, None]


TREE_SEQUENCES_AT_MOST = 4096
"""The most sequences a :class:`TreePlanner` scores per decision (n_candidates**depth): 2 actions to depth
12, 3 to depth 7, 27 to depth 2."""


class TreePlanner:
    """An exhaustive tree: every sequence of ``depth`` candidate actions scored by ``objective`` (the survival
    value, where learned, at each leaf), the first action of the best taken, ties broken at random. For
    few actions it sees every plan a random sampler might miss, at n**depth * depth model steps (CartPole
    to depth 3: 24, where 32 sampled 30-step sequences are 960). Plans are (batch, depth) candidate
    indices or, with ``box``, (batch, depth, d) internal box actions; no warm start (the shifted plan is
    one of the sequences already)."""

    def __init__(self, depth: int, objective: LeastDanger | None = None, box: bool = False) -> None:
        self.plan_length, self.objective, self.box = depth, objective or LeastDanger(), box
        self._sequences: dict[int, np.ndarray] = {}

    def sequences(self, n_candidates: int) -> np.ndarray:
        """(n_candidates**depth, depth) int64: every sequence of candidate indices, in lexicographic order."""
        if n_candidates not in self._sequences:
            if n_candidates**self.plan_length > TREE_SEQUENCES_AT_MOST:
                raise ValueError(
                    f"planner='tree' with plan_tree_depth={self.plan_length} would score "
                    f"{n_candidates}**{self.plan_length} = {n_candidates**self.plan_length:,} sequences per "
                    f"decision, more than {TREE_SEQUENCES_AT_MOST:,}: lower plan_tree_depth, or plan with 'shooting'"
                )
            every = itertools.product(range(n_candidates), repeat=self.plan_length)
            self._sequences[n_candidates] = np.array(list(every), np.int64).reshape(-1, self.plan_length)
        return self._sequences[n_candidates]

    def plan(
        self, models: WorldModel, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        every = self.sequences(models.n_candidates)
        if self.box:
            every = box_candidates(models)[every]  # (n**depth, depth, d)
        sequences = np.broadcast_to(every, (len(states), *every.shape))
        best = sequences[np.arange(len(states)), pick_least(self.objective(models, states, sequences), rng)]
        return best[:, 0], best


Planner = GreedyPlanner | SequencePlanner[np.ndarray] | SequencePlanner[BoxFit] | TreePlanner


def make_planner(config: SurviveConfig, continuous: bool = False) -> Planner:
    """The planner that ``config.planner`` names, with the config's sizes, for discrete actions or
    (``continuous``) the internal box actions of :mod:`survive.actions`."""
    c = config
    objective = (
        SafeReturn(c.danger_threshold, c.reward_discount, c.plan_score, c.plan_discount)
        if c.objective == "reward"
        else LeastDanger(c.plan_score, c.plan_discount)
    )
    if c.planner == "greedy":
        return GreedyPlanner(objective, box=continuous)
    if c.planner == "tree":
        return TreePlanner(c.plan_tree_depth, objective, box=continuous)
    return sequence_planner(
        c.plan_horizon,
        c.plan_sequences,
        iterations=c.plan_iterations if c.planner == "cem" else 1,
        elites=c.plan_elites,
        smoothing=c.plan_smoothing,
        persistence=c.plan_persistence,
        box=continuous,
        grid=continuous and c.plan_box_sampling == "grid",
        objective=objective,
        warm_start=c.plan_warm_start,
        greedy_rollouts=c.plan_greedy_rollouts,
        replan_above=c.plan_replan_above,
    )
