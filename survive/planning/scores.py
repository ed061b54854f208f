"""How a plan is scored: the one evaluator that every planner, the one-step rule, the shield and the
inspection outputs call (mbrl-lib's ``ModelEnv.evaluate_action_sequences``, TD-MPC2's ``_estimate_value``).

A plan's trajectory through the models is the danger logits of the states it visits, (horizon, ...), and
the state it ends in. :meth:`LeastDanger.scores` makes one number of it, lower is safer: where the models
have a survival value, the value of the end state joins as one step more (it stands for the failures
beyond the horizon), then the plan score (``plan_score``) weighs the steps with its discount. Dangers are
compared in log space (log D, discounted): the ordering is that of D, and it stays distinguishable where
the sigmoid saturates.

The paper's objective, :class:`LeastDanger`, ranks plans by that score; :class:`SafeReturn`
(``objective="reward"``) ranks the plans predicted to stay under a danger threshold by their predicted
return. Where the docstrings say "best", read "safest" under the survival objective.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from survive.batch_random import Random
from survive.models.logits import log_danger, log_survival, sigmoid
from survive.planning.world_model import Rewards, WorldModel, one_step

TIE_TOLERANCE = 1e-6
"""Scores this close to the best count as ties, broken at random (float noise is no preference)."""


class Filled(NamedTuple):
    """Leading sequences of a batch stopped while they were losing and filled after their own steps:
    ``real`` (batch, m) how many first steps of each are its own, ``repair`` (rows (batch,) bool) -> those
    rows' m sequences made whole, (rows, m, horizon[, d])."""

    real: np.ndarray
    repair: Callable[[np.ndarray], np.ndarray]


STOP_MARGIN = 1e-9
"""How much past the tie tolerance a sequence's score must be before :meth:`LeastDanger.least` stops it:
room for the compiled and NumPy logs of one logit to differ in their last bits."""


def pick_least(scores: np.ndarray, rng: Random) -> np.ndarray:
    """Row-wise argmin with ties broken uniformly at random: (batch, n) -> (batch,) int64."""
    ties = scores <= scores.min(axis=1, keepdims=True) + TIE_TOLERANCE
    noise = np.where(ties, rng.random(scores.shape), -1.0)
    return noise.argmax(axis=1)


def foreseen_danger(scores: np.ndarray, plan_score: str) -> np.ndarray:
    """Plan scores (:meth:`LeastDanger.scores`) as the danger they stand for, in [0, 1]: 'max' scores are
    the worst discounted log danger, so D is their exp; 'mean' scores are dangers; 'survival' scores are
    minus the log probability of surviving, so the danger is 1 - exp(-score)."""
    if plan_score == "max":
        return np.exp(scores)
    if plan_score == "survival":
        return -np.expm1(-scores)
    return scores


def danger_limit(threshold: float, plan_score: str) -> float:
    """A danger threshold in [0, 1] as the score it stands for (the inverse of :func:`foreseen_danger`)."""
    if plan_score == "max":
        return float(np.log(threshold))
    if plan_score == "survival":
        return float(-np.log1p(-threshold))
    return threshold


def _with_end_value(models: WorldModel, logits: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The danger logits along trajectories (steps, ...), and after them, where the models have a survival
    value, its logits at the states they end in (``ends``: (prod(...), obs_dim)) as one step more."""
    end = models.value_logits(ends)
    if end is None:
        return logits
    return np.concatenate([logits, end.reshape(1, *logits.shape[1:]).astype(logits.dtype)])


def _weighed(logits: np.ndarray, score: str, discount: float) -> np.ndarray:
    """The danger logits along trajectories, (steps, ...) -> their scores (...) (:meth:`LeastDanger.scores`)."""
    steps = np.arange(len(logits), dtype=np.float64).reshape(-1, *([1] * (logits.ndim - 1)))
    if score == "mean":
        return (discount**steps * sigmoid(logits)).mean(axis=0)
    if score == "survival":
        return (discount**steps * log_survival(logits.astype(np.float64))).sum(axis=0)
    if discount == 1.0:  # log D rises with the logit: the worst step is the largest logit's, one log a plan
        return log_danger(logits.max(axis=0).astype(np.float64))
    return (log_danger(logits.astype(np.float64)) + steps * np.log(discount)).max(axis=0)


class LeastDanger:
    """The paper's objective: a plan scores its predicted danger, lower is better.

    ``score`` ('max', 'mean' or 'survival', the config's ``plan_score``) and ``discount``
    (``plan_discount``) say how the dangers along a trajectory make one score (:meth:`scores`).
    """

    least_stops = True
    """Whether :meth:`least` may stop sequences that lose (it ranks by danger alone)."""

    def __init__(self, score: str = "max", discount: float = 1.0) -> None:
        self.score, self.discount = score, discount

    def scores(self, models: WorldModel, logits: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """How dangerous each trajectory is: the danger logits of the states it visits, (horizon, ...), and
        the states it ends in, (prod(...), obs_dim) -> (...), lower is safer.

        Where the models have a survival value, V of the end state is scored as one step more. 'max': the
        worst discounted danger, log(discount**t * D_t) maximized over t, so of two trajectories that both
        fail the later failure is preferred; 'mean': the mean discounted danger, which accepts a brief
        rise in danger for a lasting fall; 'survival': minus the log probability of surviving, sum over t
        of -discount**t * log(1 - D_t), each step's danger taken as the chance of failing there. 'max'
        saturates at log 1 = 0 once every trajectory is sure to fail somewhere; 'survival' does not
        (log(1 - D) keeps falling with the logit, and one in danger for 9 steps adds 9 terms where one
        in danger for 5 adds 5), so it still tells a near failure from a far one.
        """
        return _weighed(_with_end_value(models, logits, ends), self.score, self.discount)

    def rolled_out(
        self, models: WorldModel, states: np.ndarray, sequences: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each sequence rolled out from its state: states (batch, obs_dim), sequences (batch, n, horizon)
        int or (batch, n, horizon, d) float -> the states visited (horizon, batch * n, obs_dim), row
        b * n + k following sequence k from state b, and their danger logits (horizon, batch, n)."""
        batch, n_sequences, horizon = sequences.shape[:3]
        flat = sequences.reshape(batch * n_sequences, horizon, *sequences.shape[3:])
        starts = np.repeat(states, n_sequences, axis=0)
        fused = getattr(models, "rollout_danger", None)  # the per-action snapshot's one compiled pass
        both = None if fused is None else fused(starts, flat)
        if both is not None:
            return both[0], both[1].reshape(horizon, batch, n_sequences)
        visited = models.rollout(starts, flat)
        logits = models.danger_logits(visited.reshape(-1, states.shape[1])).reshape(horizon, batch, n_sequences)
        return visited, logits

    def __call__(self, models: WorldModel, states: np.ndarray, sequences: np.ndarray) -> np.ndarray:
        """Open-loop sequences scored from their states: (batch, obs_dim), (batch, n, horizon[, d]) -> (batch, n)."""
        visited, logits = self.rolled_out(models, states, sequences)
        return self.scores(models, logits, visited[-1])

    def least(
        self, models: WorldModel, states: np.ndarray, sequences: np.ndarray, lead: int = 0, filled: Filled | None = None
    ) -> np.ndarray:
        """:meth:`__call__` where only the least score of each row counts: the same scores for the best
        sequence and every sequence within :data:`TIE_TOLERANCE` of it, so :func:`pick_least` picks what
        it would pick from the full scores; the others may be lower bounds, each already worse than the
        best by more than the tolerance. The first ``lead`` sequences (the closed-loop continuations)
        and the last (the warm start), the likeliest best, are rolled out first.

        For the 'max' score, undiscounted, without a survival value, on models that compile it
        (:meth:`survive.models.snapshot.PerActionSnapshot.rollout_least_peak`), a sequence stops as soon
        as its worst danger so far makes it lose (on a trained CartPole-v1 agent about 7 of 8 model steps
        are saved); elsewhere every sequence is scored in full.

        ``filled``: the leading sequences are continuations stopped while they were losing and filled
        after their own steps (:func:`survive.planning.rule.greedy_continuations_until_losing`). Each must
        lose on its own steps alone; in a row where one does not, or where nothing stops, they are made
        whole (``filled.repair``, in place in ``sequences``, which the caller picks from) and the row is
        scored in full.
        """
        batch, n = sequences.shape[:2]
        fused = getattr(models, "rollout_least_peak", None)
        if fused is not None and self.score == "max" and self.discount == 1.0:
            lead = min(lead, n - 1)
            order = np.r_[np.arange(lead), n - 1, np.arange(lead, n - 1)] if n > 1 else np.zeros(1, np.int64)
            real = np.full((batch, n), sequences.shape[2], np.int64)
            if filled is not None:
                real[:, : filled.real.shape[1]] = filled.real
            flat = sequences.reshape(batch * n, *sequences.shape[2:])
            peaked = fused(states, flat, order, TIE_TOLERANCE + STOP_MARGIN, real.reshape(-1))
            if peaked is not None:
                scores = log_danger(peaked[0].astype(np.float64)).reshape(batch, n)
                unshown = ~peaked[2]
                if filled is not None and unshown.any():
                    sequences[unshown, : filled.real.shape[1]] = filled.repair(unshown)
                    scores[unshown] = self(models, states[unshown], sequences[unshown])
                return scores
        if filled is not None:
            sequences[:, : filled.real.shape[1]] = filled.repair(np.ones(batch, bool))
        return self(models, states, sequences)

    def rank_next(self, models: WorldModel, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every candidate action as a one-step plan, what the one-step rule chooses by: (batch, obs_dim) ->
        ranks (n_candidates, batch), lower is better, the next states (n_candidates, batch, obs_dim) and
        their danger logits (n_candidates, batch).

        With a survival value the ranks are the one-step plans' :meth:`scores`. Without one they are the
        logits themselves: on one step every score kind orders candidates as their logits do, and the
        rule, which ranks at every step of a continuation, then pays for nothing more.
        """
        next_states, logits = one_step(models, states)
        steps = _with_end_value(models, logits[None], next_states.reshape(-1, next_states.shape[-1]))
        if len(steps) == 1:  # no survival value
            return logits, next_states, logits
        return _weighed(steps, self.score, self.discount), next_states, logits

    def danger(self, scores: np.ndarray) -> np.ndarray:
        """Scores as the danger in [0, 1] they stand for (:func:`foreseen_danger`)."""
        return foreseen_danger(scores, self.score)


class SafeReturn(LeastDanger):
    """Survival and reward together: the most predicted return among the sequences that stay safe.

    A sequence is safe when its danger, scored as :class:`LeastDanger` scores it, is at most
    ``threshold`` (the worst discounted danger for 'max', the mean for 'mean', the probability of failing
    for 'survival'). Safe sequences score minus their predicted return, sum over t of
    ``reward_discount**t * r(s_t, a_t, s_t+1)`` through the models; every unsafe one scores worse than
    every safe one, by its danger, so where none is safe the least dangerous wins, as under the survival
    objective. The models need a ``reward`` (:class:`survive.models.snapshot.RewardSnapshot`).
    """

    def __init__(self, threshold: float, reward_discount: float, score: str = "max", discount: float = 1.0) -> None:
        super().__init__(score, discount)
        self.threshold, self.reward_discount = threshold, reward_discount

    def returns(self, models: WorldModel, states: np.ndarray, sequences: np.ndarray, visited: np.ndarray) -> np.ndarray:
        """The predicted discounted return of each sequence: -> (batch, n_sequences)."""
        reward = _reward_model(models)
        batch, n_sequences, horizon = sequences.shape[:3]
        flat = sequences.reshape(batch * n_sequences, horizon, *sequences.shape[3:]).swapaxes(0, 1)
        before = np.concatenate([np.repeat(states, n_sequences, axis=0)[None], visited[:-1]])
        inputs = reward.action_inputs(flat)  # (horizon, batch * n_sequences, input_dim)
        obs_dim, rows = states.shape[1], horizon * batch * n_sequences
        rewards = reward.rewards(
            before.reshape(rows, obs_dim), inputs.reshape(rows, -1), visited.reshape(rows, obs_dim)
        ).reshape(horizon, batch, n_sequences)
        weights = self.reward_discount ** np.arange(horizon, dtype=np.float64)
        return np.tensordot(weights, rewards.astype(np.float64), axes=1)

    least_stops = False

    def least(
        self, models: WorldModel, states: np.ndarray, sequences: np.ndarray, lead: int = 0, filled: Filled | None = None
    ) -> np.ndarray:
        """Every sequence scored in full (filled ones made whole first): which is safe depends on its whole
        danger, and the safe ones rank by return."""
        if filled is not None:
            sequences[:, : filled.real.shape[1]] = filled.repair(np.ones(len(states), bool))
        return self(models, states, sequences)

    def __call__(self, models: WorldModel, states: np.ndarray, sequences: np.ndarray) -> np.ndarray:
        _reward_model(models)  # before the rollouts it would waste
        visited, logits = self.rolled_out(models, states, sequences)
        danger = self.scores(models, logits, visited[-1])
        limit = danger_limit(self.threshold, self.score)
        value = -self.returns(models, states, sequences, visited)
        safe = (danger <= limit) & np.isfinite(value)  # a return the models cannot predict is no reason to go
        # every unsafe sequence ranks after every safe one of its row, by its danger
        worst_safe = np.where(safe, value, -np.inf).max(axis=1, keepdims=True)
        worst_safe = np.where(np.isfinite(worst_safe), worst_safe, 0.0)
        unsafe = worst_safe + 1.0 + (danger - danger.min(axis=1, keepdims=True))
        return np.where(safe, value, unsafe)


def _reward_model(models: WorldModel) -> Rewards:
    if models.reward is None:
        raise ValueError("the reward-aware objective needs models with a reward model (objective='reward')")
    return models.reward
