"""Worlds with the truth in place of what Survive learns, for its planner (:class:`survive.planning.WorldModel`).

- :class:`SimulatorWorld`: the env's own physics as the transition model (:mod:`survive.diagnostics.bodies`);
- :class:`RuleDanger`: the env's termination rule as the danger map, as a step (logit +/- ``RULE_LOGIT``,
  the rules mbrl-lib hands its planners) or ``graded`` (linear in the rule's margins, the same +/-
  ``RULE_LOGIT`` at the rest pose and at the bound, so a plan that stays up is told from one that nearly
  falls);
- :class:`Combined`: one judge's danger map with another's value;
- :class:`Judged`: one world's transitions with another's danger and value (the simulator with the learned
  danger map, the learned models with the rule);
- :class:`Counted`: any world, counting the model steps the planner rolls out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from survive.actions import Actions
from survive.diagnostics.bodies import Body
from survive.planning import WorldModel

RULE_LOGIT = 10.0
"""The rule's danger logit: +10 (D = 0.99995) where it fires, -10 where it does not."""


class RuleDanger:
    """The env's rule as a danger map: (n, obs_dim) -> (n,) logits; and a survival value where one is
    given (anything with ``value_logits``, e.g. a :class:`~survive.diagnostics.fitted_value.FittedValue`)."""

    def __init__(self, body: Body, graded: bool = False, value: Any = None) -> None:
        self.body, self.graded, self.value = body, graded, value

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, np.float64)
        if self.graded:
            # 1 - 2m: -1 at rest (m = 1), +1 at the bound (m = 0), more past it; non-finite states fail
            nearest = self.body.margins(states).min(axis=1)
            logits = RULE_LOGIT * (1.0 - 2.0 * np.minimum(nearest, 1.0))
            return np.where(np.isfinite(logits), logits, RULE_LOGIT).astype(np.float32)
        return np.where(self.body.terminated(states), RULE_LOGIT, -RULE_LOGIT).astype(np.float32)

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        return None if self.value is None else self.value.value_logits(states)


class Combined:
    """One judge's danger map with another's survival value (the agent's danger map, a fitted value)."""

    def __init__(self, danger: Any, value: Any) -> None:
        self.danger, self.value = danger, value

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        return self.danger.danger_logits(states)

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        return self.value.value_logits(states)


class SimulatorWorld:
    """The env's physics as the planner's model, over the agent's candidate ``actions``: each row's
    simulator is set from its observation and stepped; ``danger`` (a :class:`RuleDanger`, or anything with
    ``danger_logits`` and ``value_logits``) judges the states. States come back float32, as the agent sees them."""

    reward = None

    def __init__(self, body: Body, actions: Actions, danger: Any) -> None:
        self.body, self.actions, self.danger = body, actions, danger
        self.n_candidates = actions.n_candidates

    @property
    def candidates(self) -> np.ndarray | None:
        return self.actions.candidate_inputs() if self.actions.continuous else None

    def _env_actions(self, actions: np.ndarray) -> np.ndarray:
        """Candidate indices (...) or internal box actions (..., d) -> the env's actions (..., *action_shape)."""
        internal = actions if self.actions.continuous else self.actions.candidates[actions]
        flat = internal.reshape(-1, *self.actions.shape)
        return self.actions.to_env(flat).reshape(*actions.shape[: actions.ndim - len(self.actions.shape)], -1)

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        picks: np.ndarray = self.actions.candidates if self.actions.continuous else np.arange(self.n_candidates)
        moves = self._env_actions(picks)  # (n_candidates, action_dim)
        out = np.empty((self.n_candidates, len(states), states.shape[1]), np.float32)
        for row, state in enumerate(states):
            for c, move in enumerate(moves):
                out[c, row] = self.body.step(state, move)
        return out

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self.body.rollout(states, self._env_actions(actions)).astype(np.float32)

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        return self.danger.danger_logits(states)

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        return self.danger.value_logits(states)

    def policy_logits(self, states: np.ndarray) -> np.ndarray | None:
        return None


class Judged:
    """``dynamics``' transitions (and candidates, reward, policy) with ``judge``'s danger and value."""

    def __init__(self, dynamics: WorldModel, judge: Any) -> None:
        self.dynamics, self.judge = dynamics, judge
        self.n_candidates = dynamics.n_candidates

    @property
    def candidates(self) -> np.ndarray | None:
        return self.dynamics.candidates

    @property
    def reward(self) -> Any:
        return self.dynamics.reward

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        return self.dynamics.next_states_all(states)

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self.dynamics.rollout(states, actions)

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        return self.judge.danger_logits(states)

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        return self.judge.value_logits(states)

    def policy_logits(self, states: np.ndarray) -> np.ndarray | None:
        return self.dynamics.policy_logits(states)


class Counted(Judged):
    """``world`` as it is, counting ``model_steps``: the states its transitions predicted (one per
    candidate per row for ``next_states_all``, one per row per step for ``rollout``)."""

    def __init__(self, world: WorldModel) -> None:
        super().__init__(world, world)
        self.model_steps = 0

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        self.model_steps += self.n_candidates * len(states)
        return super().next_states_all(states)

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        self.model_steps += int(np.prod(actions.shape[:2]))
        return super().rollout(states, actions)
