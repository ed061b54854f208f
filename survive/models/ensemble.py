"""An ensemble of transition models as one world for the planner: at every predicted step, the members'
predictions judged by the danger map.

Each member is a snapshot of one ensemble member (:meth:`survive.models.transition.PerActionTransitionModel.member`)
sharing the danger map, the value (a value ensemble's members judged by the same judge), the policy and
the reward model. Planners see one
:class:`survive.planning.WorldModel`: where a plan steps, every member predicts the next state, and the
judge says which one the plan follows:

- ``'worst'``: the prediction the danger map judges most dangerous (with a survival value, the larger of
  the danger and the value logit, the one-step 'max' score): where the members agree this is their
  prediction, where the data has not covered a step they disagree and any member's foreseen danger
  counts. A plan is then scored under the worst model at each step (a robust, pessimistic world).
- ``'mean'``: the members' mean (PETS's and MBPO's expected next state).
- ``'best'``: the least dangerous one, optimism where they disagree.

The members step one after another in NumPy, so the compiled rollouts and the compiled one-step rule of
a single snapshot are not used: on CartPole-v1's default planner a decision with 5 members took 14.6 ms
against one model's 0.8 ms (benchmarks/README.md, round 16). Compiling the judged step is the way to
bring it down.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

JUDGES = ("worst", "mean", "best")


class EnsembleSnapshot:
    """The members' snapshots (each a :class:`survive.planning.WorldModel` of one transition model, all
    with the same danger map) as one world, each step's prediction chosen by ``judge``. (The models stand
    below the planners, so the members are typed by what they do, not by the planners' protocol.)"""

    def __init__(self, members: Sequence[Any], judge: str = "worst") -> None:
        if judge not in JUDGES:
            raise ValueError(f"unknown ensemble judge {judge!r}: expected one of {', '.join(map(repr, JUDGES))}")
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members, self.judge = tuple(members), judge
        first = self.members[0]
        self.n_candidates = first.n_candidates
        self.candidates, self.reward = first.candidates, first.reward
        # the networks over states are the same in every member: the first's serve them all
        self.danger_logits, self.value_logits, self.policy_logits = (
            first.danger_logits,
            first.value_logits,
            first.policy_logits,
        )

    def with_judge(self, judge: str) -> EnsembleSnapshot:
        """The same members under another judge (``plan_ensemble``, ``plan_ensemble_training``), which
        also judges a value ensemble's members (where they have one)."""
        if judge == self.judge:
            return self
        return EnsembleSnapshot([judged(member, judge) for member in self.members], judge)

    def danger(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (batch,) danger in [0, 1]."""
        return self.members[0].danger(states)

    def _judged(self, predictions: np.ndarray) -> np.ndarray:
        """The members' predictions of the same steps (members, n, obs_dim) -> the one each step follows
        (n, obs_dim)."""
        if self.judge == "mean":
            return predictions.mean(axis=0, dtype=np.float32)
        members, n, obs_dim = predictions.shape
        flat = predictions.reshape(-1, obs_dim)
        scores = self.danger_logits(flat).astype(np.float64)
        value = self.value_logits(flat)
        if value is not None:
            scores = np.maximum(scores, value)
        scores = scores.reshape(members, n)
        # a NaN score (a runaway member) counts as the most dangerous: 'worst' follows it, 'best' avoids it
        scores = np.where(np.isnan(scores), np.inf, scores)
        chosen = scores.argmax(axis=0) if self.judge == "worst" else scores.argmin(axis=0)
        return predictions[chosen, np.arange(n)]

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (n_candidates, batch, obs_dim): under every candidate, the judged prediction."""
        predictions = np.stack([m.next_states_all(states) for m in self.members])  # (members, k, batch, obs_dim)
        members, k, batch, obs_dim = predictions.shape
        return self._judged(predictions.reshape(members, k * batch, obs_dim)).reshape(k, batch, obs_dim)

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(batch, obs_dim), (batch, horizon) int or (batch, horizon, d) float -> (horizon, batch, obs_dim):
        at every step each member predicts from the state the plan has reached, and the judge chooses."""
        horizon = actions.shape[1]
        visited = np.empty((horizon, len(states), states.shape[1]), dtype=np.float32)
        x = np.ascontiguousarray(states, dtype=np.float32)
        for step in range(horizon):
            this = np.ascontiguousarray(actions[:, step : step + 1])
            x = visited[step] = self._judged(np.stack([m.rollout(x, this)[0] for m in self.members]))
        return visited


def judged(models: Any, judge: str) -> Any:
    """``models`` (a snapshot, or any world) with its ensembles judged by ``judge``: a transition ensemble's
    steps, a value ensemble's members; a world without ensembles (or ``with_judge``) as it is."""
    with_judge = getattr(models, "with_judge", None)
    return models if with_judge is None else with_judge(judge)
