"""From states to actions: the planner through the models' snapshot, then epsilon-greedy exploration.

One path serves training (exploring with the agent's training generator, warm-started by its own last
plan) and ``predict`` (exploring with predict's own generator, or deterministic). A deterministic
decision draws the planner's samples from a generator seeded by the agent's seed and the row's own
inputs (its observation and plan), so a batch gets the actions its rows would get one by one. With an
amortized policy (``amortized``), ``predict`` takes its action alone in the rows where it is confident
and plans the others; training always plans.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from survive.actions import Actions
from survive.batch_random import Random, RowGenerators
from survive.config import SurviveConfig
from survive.models.ensemble import judged
from survive.planning import TreePlanner, WorldModel, lookahead_scores, make_planner, shifted


class PlanningPolicy:
    """The agent's decisions: ``config``'s planner over ``actions``; ``decision_key`` seeds deterministic ones."""

    def __init__(self, config: SurviveConfig, actions: Actions, decision_key: int) -> None:
        self.config, self.actions, self.decision_key = config, actions, decision_key
        self.planner = make_planner(config, continuous=actions.continuous)
        if isinstance(self.planner, TreePlanner):  # too many sequences is refused when the agent is made
            self.planner.sequences(actions.n_candidates)

    def decide(
        self, models: WorldModel, states: np.ndarray, previous: np.ndarray | None, rng: Random, epsilon: float | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Plan, then (unless ``epsilon`` is None: deterministic) take a random action with probability ``epsilon``.

        states: (batch, obs_dim) float32; previous: a batch of plans or None -> internal actions
        (batch, *action_shape), plans (batch, plan_length, *action_shape). The plan is kept even when a
        random action is taken.
        """
        actions, plans = self.planner.plan(models, states, rng, previous)
        if epsilon is not None:
            assert isinstance(rng, np.random.Generator)  # exploring draws from one generator
            explore = rng.random(len(actions)) < epsilon
            random = self.actions.random(rng, len(actions))
            actions = np.where(explore.reshape(-1, *([1] * (actions.ndim - 1))), random, actions)
        return actions.astype(self.actions.dtype), plans

    def decide_each(
        self,
        models: WorldModel,
        states: np.ndarray,
        plans: list[np.ndarray | None],
        rng: np.random.Generator,
        epsilon: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`decide` for rows that each bring their own last plan, (1, plan_length, ...), or None
        (a row whose episode has just begun): states (batch, obs_dim) -> actions, plans (batch, ...).
        What learn decides by: an ensemble is judged by ``plan_ensemble_training``."""
        c = self.config
        models = judged(models, c.plan_ensemble if c.plan_ensemble_training is None else c.plan_ensemble_training)
        fresh = np.array([plan is None for plan in plans])
        if fresh.all():
            return self._planned(models, states, None, fresh, False, rng, epsilon)
        blank = np.zeros((1, self.planner.plan_length, *self.actions.shape), self.actions.dtype)
        previous = np.concatenate([blank if plan is None else plan for plan in plans])
        return self._planned(models, states, previous, fresh, False, rng, epsilon)

    def predict(
        self,
        models: WorldModel,
        states: np.ndarray,
        state: Any,
        episode_start: Any,
        deterministic: bool,
        rng: np.random.Generator,
        epsilon: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`survive.Survive.predict` on flattened states (batch, obs_dim): internal actions and plans.

        ``state`` is the plans of the previous call (checked) or None; rows where ``episode_start`` is
        True are planned from scratch, the others warm-started with their plan. Rows where the amortized
        policy is confident (:meth:`amortized`) take its action without a plan.
        """
        previous = None if state is None else self.check_plans(state, len(states))
        models = judged(models, self.config.plan_ensemble)
        restart = np.zeros(len(states), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        if restart.shape != (len(states),):
            raise ValueError(
                f"predict: episode_start must hold one bool per observation ({len(states)}), got {restart.shape}"
            )
        chosen, alone = self.amortized(models, states)
        if not alone.any():
            return self._planned(models, states, previous, restart, deterministic, rng, epsilon)
        actions, plans = self._unfilled(len(states))
        if (~alone).any():
            given = None if previous is None else previous[~alone]
            actions[~alone], plans[~alone] = self._planned(
                models, states[~alone], given, restart[~alone], deterministic, rng, epsilon
            )
        # the policy's action starts the plan handed back; the rest is the last plan moved on, or it again
        taken = chosen[alone]
        ahead = np.repeat(taken[:, None], self.planner.plan_length, axis=1)
        if previous is not None:
            ahead = np.where(restart[alone, None], ahead, shifted(previous[alone]))
            ahead[:, 0] = taken
        if not deterministic:
            explore = rng.random(len(taken)) < epsilon
            taken = np.where(explore, self.actions.random(rng, len(taken)), taken)
        actions[alone], plans[alone] = taken, ahead
        return actions, plans

    def _unfilled(self, batch: int) -> tuple[np.ndarray, np.ndarray]:
        """Actions (batch, *action_shape) and plans (batch, plan_length, *action_shape), to fill by rows."""
        shape = self.actions.shape
        return np.empty((batch, *shape), self.actions.dtype), np.empty(
            (batch, self.planner.plan_length, *shape), self.actions.dtype
        )

    def amortized(self, models: WorldModel, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The amortized policy's actions (batch,) int64 and where it acts alone (batch,) bool: where it
        gives its action more than ``plan_amortized_confidence`` probability (nowhere without a policy,
        or at 1.0)."""
        logits = models.policy_logits(states)
        if logits is None:
            return np.zeros(len(states), np.int64), np.zeros(len(states), bool)
        # the softmax's largest probability is exp(0) over the sum of exp(logit - the largest logit)
        surest = 1.0 / np.exp(logits - logits.max(axis=1, keepdims=True)).sum(axis=1)
        return logits.argmax(axis=1), surest > self.config.plan_amortized_confidence

    def _planned(
        self,
        models: WorldModel,
        states: np.ndarray,
        previous: np.ndarray | None,
        restart: np.ndarray,
        deterministic: bool,
        rng: np.random.Generator,
        epsilon: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The planner's actions and plans, rows where ``restart`` planned from scratch."""
        if previous is None or not restart.any():
            return self._rows(models, states, previous, deterministic, rng, epsilon)
        actions, plans = self._unfilled(len(states))
        for rows, given in ((restart, None), (~restart, previous)):
            if rows.any():
                actions[rows], plans[rows] = self._rows(
                    models, states[rows], None if given is None else given[rows], deterministic, rng, epsilon
                )
        return actions, plans

    def _rows(
        self,
        models: WorldModel,
        states: np.ndarray,
        previous: np.ndarray | None,
        deterministic: bool,
        rng: np.random.Generator,
        epsilon: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        if not deterministic:
            return self.decide(models, states, previous, rng, epsilon)
        plans: list[np.ndarray | None] = [None] * len(states) if previous is None else list(previous)
        seeded = RowGenerators(
            [
                np.random.default_rng(
                    [self.decision_key, zlib.crc32(row.tobytes()), zlib.crc32(b"" if plan is None else plan.tobytes())]
                )
                for row, plan in zip(states, plans)
            ]
        )
        return self.decide(models, states, previous, seeded, None)

    def check_plans(self, state: Any, batch: int) -> np.ndarray:
        """``predict``'s state as plans of this planner and action set, or a ValueError that says what it must be."""
        plans = np.asarray(state)
        expected = (batch, self.planner.plan_length, *self.actions.shape)
        if self.actions.continuous:
            valid = plans.shape == expected and np.issubdtype(plans.dtype, np.floating)
            valid = valid and bool(np.all(np.abs(plans) <= 1.0))  # NaN fails too
            allowed = "floats in [-1, 1]"
        else:
            valid = plans.shape == expected and np.issubdtype(plans.dtype, np.integer)
            valid = valid and plans.min(initial=0) >= 0 and plans.max(initial=0) < self.actions.n_candidates
            allowed = f"integers in [0, {self.actions.n_candidates})"
        if not valid:
            raise ValueError(
                f"predict: state must be the plans returned by the previous call: {allowed} "
                f"of shape {expected}, got {plans.dtype} of shape {plans.shape}"
            )
        return plans.astype(self.actions.dtype)

    def planned_dangers(self, models: WorldModel, states: np.ndarray) -> np.ndarray:
        """The danger foreseen after each candidate first action: (n, obs_dim) -> (n, n_candidates) float32.

        For each candidate action, the danger of its closed-loop rollout over the plan horizon (that
        action, then the one-step rule at every predicted state: the planner's greedy continuation),
        scored as the planner scores its plans (``plan_score``, ``plan_discount``, the survival value at
        the end); with the one-step planner, the one-step plan's. The planner also weighs random and
        warm-started sequences, so its action is usually, not always, the lowest.
        """
        objective, horizon = self.planner.objective, self.planner.plan_length
        models = judged(models, self.config.plan_ensemble)
        arrivals = models.next_states_all(states)  # (n_candidates, n, obs_dim)
        scores = lookahead_scores(models, arrivals.reshape(-1, arrivals.shape[-1]), horizon, objective)
        return objective.danger(scores).reshape(arrivals.shape[:2]).T.astype(np.float32)
