"""The paper's one-step rule followed through the models: closed-loop trajectories, and how dangerous it is
to arrive at a state when the rule is what comes after.

Open-loop random sequences rarely keep a fast unstable system alive for a long horizon, so their scores
all saturate at "fails"; these follow a feedback rule through the models, so they can survive the horizon
and tell the first actions apart (a rollout algorithm with the greedy rule as its base policy). At every
step the rule takes the candidate that :meth:`LeastDanger.rank_next` ranks first, and the trajectories are
scored by :meth:`LeastDanger.scores`, as every plan is.
"""

from __future__ import annotations

import numpy as np

from survive.planning.scores import Filled, LeastDanger
from survive.planning.world_model import WorldModel

DEFAULT_OBJECTIVE = LeastDanger()
"""The paper's: the worst danger along a trajectory, undiscounted."""


def follow_rule(
    models: WorldModel, states: np.ndarray, steps: int, objective: LeastDanger = DEFAULT_OBJECTIVE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one-step rule followed from each state through the models for ``steps`` steps: (n, obs_dim) ->
    the candidate taken at each step (steps, n) int64, the danger logit of the state it led to (steps, n)
    float64, and the last state reached (n, obs_dim). With a survival value the rule also shuns states
    the value says are doomed (it ranks one-step plans as ``objective`` scores them). Models that compile
    the rule (the per-action snapshot's ``follow_rule``) follow it in one call."""
    compiled = getattr(models, "follow_rule", None)
    followed = None if compiled is None else compiled(states, steps, objective.score, objective.discount)
    if followed is not None:
        return followed
    rows = np.arange(len(states))
    actions = np.empty((steps, len(states)), dtype=np.int64)
    logits = np.empty((steps, len(states)))
    x = states
    for step in range(steps):
        ranks, following, step_logits = objective.rank_next(models, x)
        actions[step] = ranks.argmin(axis=0)
        logits[step], x = step_logits[actions[step], rows], following[actions[step], rows]
    return actions, logits, x


def greedy_continuations(
    models: WorldModel,
    states: np.ndarray,
    horizon: int,
    objective: LeastDanger = DEFAULT_OBJECTIVE,
    arrivals: np.ndarray | None = None,
) -> np.ndarray:
    """Closed-loop sequences: each first action, then the one-step rule at every predicted state.

    states: (batch, obs_dim) -> (batch, n_candidates, horizon) int64 candidate indices. ``arrivals``
    (batch * n_candidates, obs_dim): where each first action leads, row b * n_candidates + a, where
    already predicted (as part of a larger batch: its bits, not a smaller batch's).
    """
    sequences, x = _first_steps(models, states, horizon, arrivals)
    sequences[:, 1:] = follow_rule(models, x, horizon - 1, objective)[0].T
    return sequences.reshape(len(states), models.n_candidates, horizon)


CONTINUATION_MARGIN = 1e-3
"""How much worse (in log D) than a finished continuation another must be before
:func:`greedy_continuations_until_losing` stops it: far past the float rounding between the compiled
rule and the rollout that scores the plans, so that the rollout nearly always shows the stop was right."""


def _first_steps(
    models: WorldModel, states: np.ndarray, horizon: int, arrivals: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every candidate first action of each row and where it leads: states (batch, obs_dim) -> sequences
    (batch * k, horizon) int64 with only their first column set, row b * k + a for action a, and the
    states the first actions lead to (batch * k, obs_dim) (``arrivals`` where already predicted)."""
    batch, n_actions = len(states), models.n_candidates
    sequences = np.empty((batch * n_actions, horizon), dtype=np.int64)
    sequences[:, 0] = np.tile(np.arange(n_actions), batch)
    if arrivals is None:
        following = models.next_states_all(np.repeat(states, n_actions, axis=0))
        arrivals = following[sequences[:, 0], np.arange(batch * n_actions)]
    return sequences, arrivals


def greedy_continuations_until_losing(
    models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger = DEFAULT_OBJECTIVE
) -> tuple[np.ndarray, Filled] | None:
    """:func:`greedy_continuations` where only the best plan will count, each continuation stopped once its
    worst danger so far (its first step's included) is worse than a finished one's by
    :data:`CONTINUATION_MARGIN`, then filled with its last action: states (batch, obs_dim) -> sequences
    (batch, n_candidates, horizon) int64 and their :class:`Filled`: the steps of each that are the
    rule's (batch, n_candidates) int64 (``horizon`` where it finished), and its ``repair(rows)``, the
    rows' continuations followed in full, (rows, n_candidates, horizon), from this batch's predicted
    first steps, so that they are the ones :func:`greedy_continuations` gives on the whole batch bit for
    bit.
    :meth:`LeastDanger.least` shows each filled one losing on its own steps, or makes its row whole.
    None where it does not apply: a score other than the undiscounted 'max', a survival value, or
    models that do not compile the rule (or do not clip the states they predict, where a runaway
    model's NaN could hide behind a stop).
    """
    until_losing = getattr(models, "follow_rule_until_losing", None)
    if until_losing is None or objective.score != "max" or objective.discount != 1.0:
        return None
    batch, n_actions = len(states), models.n_candidates
    sequences, x = _first_steps(models, states, horizon)
    followed = until_losing(x, horizon - 1, models.danger_logits(x), n_actions, CONTINUATION_MARGIN)
    if followed is None:
        return None
    sequences[:, 1:] = followed[0].T
    by_row = x.reshape(batch, n_actions, -1)

    def whole(chosen: np.ndarray) -> np.ndarray:
        arrivals = by_row[chosen].reshape(-1, x.shape[-1])
        return greedy_continuations(models, states[chosen], horizon, objective, arrivals)

    real = (followed[1] + 1).reshape(batch, n_actions)
    return sequences.reshape(batch, n_actions, horizon), Filled(real, whole)


def lookahead_scores(
    models: WorldModel, next_states: np.ndarray, horizon: int, objective: LeastDanger = DEFAULT_OBJECTIVE
) -> np.ndarray:
    """How dangerous it is to arrive at each state, looking ahead: (n, obs_dim) -> (n,), lower is safer.

    The state's own danger, then the one-step rule followed from it through the models for the
    ``horizon - 1`` steps after, scored by ``objective`` as a ``horizon``-step plan whose first step
    leads into the state. For the state a candidate action leads to, this is that candidate's
    :func:`greedy_continuations` score.
    """
    first = models.danger_logits(next_states)[None].astype(np.float64)
    _, following, last = follow_rule(models, next_states, horizon - 1, objective)
    return objective.scores(models, np.concatenate([first, following]), last)
