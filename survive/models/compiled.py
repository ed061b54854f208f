"""The planner's step-by-step loops compiled with numba: a rollout through the per-action networks, and the
one-step rule followed through them, each one call instead of a few NumPy calls per step.

A plan's rollout goes step after step through the models on a batch of a few dozen rows, so NumPy's cost
per call (microseconds), not its arithmetic, set a decision's time (benchmarks/README.md, round 13). Here
each row runs through its own action's network in plain loops. The kernels take networks of one hidden
layer (the default of every network; :func:`one_hidden` says None for others, which keep the NumPy path),
so the loops are written out for that shape rather than dispatched layer by layer, which cost 1.5-4x.

Sums run in float32. The hidden layer adds its inputs' contributions in their order; the output layer,
whose outputs are few (a state's dimensions, one logit), sums each over the hidden units with
reassociation allowed (fastmath's ``reassoc`` only, never an assumption that values are finite: a runaway
rollout's infinities must stay what they are), so that the compiler vectorizes it (3x). Results differ
from NumPy's matmuls in the last bits (tests compare them). ``cache=True`` keeps the machine code on disk,
so only a machine's first process compiles (a few seconds).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

REASSOCIATE = {"reassoc"}
"""The one of fastmath's liberties the kernels take: sums may be regrouped (so that they vectorize)."""

NO_VALUE, MAX, MEAN, SURVIVAL = 0, 1, 2, 3
"""How :func:`per_action_follow_rule` ranks a candidate: by its danger logit alone (no survival value),
or, with a value, by the plan score ('max', 'mean', 'survival') of the one-step plan [D(s'), V(s')]."""

SCORE_KINDS = {"max": MAX, "mean": MEAN, "survival": SURVIVAL}


class OneHidden(NamedTuple):
    """A network of one hidden layer (ReLU) as the kernels take it, one member per action for per-action
    networks, one for a network over states: w1 (members, in, hidden), b1 (members, hidden), w2t (members,
    out, hidden), the output layer transposed so that each output is one contiguous sum, b2 (members, out);
    all float32, C-contiguous."""

    w1: np.ndarray
    b1: np.ndarray
    w2t: np.ndarray
    b2: np.ndarray


def one_hidden(pairs: list[tuple[np.ndarray, np.ndarray]]) -> OneHidden | None:
    """A network's [(weight (members, in, out), bias (members, 1, out))] as a :class:`OneHidden`; None when
    it has no hidden layer or more than one."""
    if len(pairs) != 2:
        return None
    (w1, b1), (w2, b2) = pairs

    def f32(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float32)

    return OneHidden(f32(w1), f32(b1[:, 0]), f32(np.swapaxes(w2, 1, 2)), f32(b2[:, 0]))


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _hidden(source, row, w1, member, b1, hidden):
    """A hidden layer's input sums on one input, source[row] (in,): hidden (h,) = b1[member] + x w1[member],
    in place. Arrays are indexed, never sliced: a view costs numba a reference count, which cost the
    loops more than their arithmetic (2.3x)."""
    n_in, n_hidden = w1.shape[1], w1.shape[2]
    for j in range(n_hidden):
        hidden[j] = b1[member, j]
    for i in range(n_in):
        xi = source[row, i]
        for j in range(n_hidden):
            hidden[j] += xi * w1[member, i, j]


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _relu(hidden):
    for j in range(hidden.shape[0]):
        if hidden[j] < 0.0:
            hidden[j] = 0.0


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _output(hidden, w2t, b2, member, k):
    """Output k of ``member`` on the hidden layer ``hidden`` (h,): a float32."""
    total = np.float32(0.0)
    for j in range(hidden.shape[0]):
        total += hidden[j] * w2t[member, k, j]
    return total + b2[member, k]


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _push(inputs, row, w_input, hidden):
    """A box action's part of the hidden sums: hidden (h,) += inputs[row] (d,) w_input (d, h), in place."""
    for i in range(w_input.shape[0]):
        ui = inputs[row, i]
        for j in range(w_input.shape[1]):
            hidden[j] += ui * w_input[i, j]


@njit(cache=True, fastmath=REASSOCIATE)
def rollout(states, members, inputs, w_input, w1, b1, w2t, b2, low, high):
    """Each row's sequence of steps through the networks: states (batch, obs_dim) float32; at step t row r
    goes through member members[r, t] (batch, horizon) int64, its hidden sums plus inputs[r * horizon + t]
    w_input (box actions into f(s, a), whose one member is then always 0; with candidate actions, inputs
    (1, 0) and w_input (0, h) add nothing) -> (horizon, batch, obs_dim) float32, the states after each step."""
    batch, horizon = members.shape
    obs_dim = states.shape[1]
    visited = np.empty((horizon, batch, obs_dim), dtype=np.float32)
    hidden = np.empty(w1.shape[2], dtype=np.float32)
    x = np.empty((1, obs_dim), dtype=np.float32)
    for row in range(batch):
        for k in range(obs_dim):
            x[0, k] = states[row, k]
        for t in range(horizon):
            m = members[row, t]
            _hidden(x, 0, w1, m, b1, hidden)
            _push(inputs, row * horizon + t, w_input, hidden)
            _relu(hidden)
            for k in range(obs_dim):  # x's next state, clipped, in place (its hidden layer is computed)
                x[0, k] = visited[t, row, k] = min(max(x[0, k] + _output(hidden, w2t, b2, m, k), low[k]), high[k])
    return visited


@njit(cache=True, fastmath=REASSOCIATE)
def rollout_danger(states, members, inputs, w_input, w1, b1, w2t, b2, d_w1, d_b1, d_w2t, d_b2, low, high):
    """:func:`rollout` with the danger map (d_*, one member) read at every state visited, in the same
    pass: -> the states (horizon, batch, obs_dim) float32 and their danger logits (horizon, batch)
    float32."""
    batch, horizon = members.shape
    obs_dim = states.shape[1]
    visited = np.empty((horizon, batch, obs_dim), dtype=np.float32)
    logits = np.empty((horizon, batch), dtype=np.float32)
    hidden, d_hidden = np.empty(w1.shape[2], dtype=np.float32), np.empty(d_w1.shape[2], dtype=np.float32)
    x = np.empty((1, obs_dim), dtype=np.float32)
    for row in range(batch):
        for k in range(obs_dim):
            x[0, k] = states[row, k]
        for t in range(horizon):
            m = members[row, t]
            _hidden(x, 0, w1, m, b1, hidden)
            _push(inputs, row * horizon + t, w_input, hidden)
            _relu(hidden)
            for k in range(obs_dim):  # x's next state, clipped, in place (its hidden layer is computed)
                x[0, k] = visited[t, row, k] = min(max(x[0, k] + _output(hidden, w2t, b2, m, k), low[k]), high[k])
            _hidden(x, 0, d_w1, 0, d_b1, d_hidden)
            _relu(d_hidden)
            logits[t, row] = _output(d_hidden, d_w2t, d_b2, 0, 0)
    return visited, logits


@njit(cache=True, fastmath=REASSOCIATE)
def rollout_least_peak(
    states, members, inputs, w_input, w1, b1, w2t, b2, d_w1, d_b1, d_w2t, d_b2, low, high, n, order, margin, real
):
    """The largest danger logit along each sequence, stopping a sequence once it is sure to lose: what a
    plan's 'max' score (undiscounted, without a survival value) needs when only the best plan of each
    row counts (random shooting, and the last round of the cross-entropy method).

    states (batch, obs_dim) float32; row b's n sequences are rows b * n .. b * n + n - 1 of members
    (batch * n, horizon) (and of inputs, as :func:`rollout_danger` takes them), rolled out in ``order``
    (n,) int64, the likeliest best first. Once a row has a finished sequence whose score, log D of its
    largest logit, is s, any other of its sequences stops at the first step where log D of its largest
    logit so far passes s + ``margin``: its score can only rise further, so it is no tie of the best and
    cannot be picked (``margin``: the planner's tie tolerance and a little). Each step is
    :func:`rollout_danger`'s arithmetic, so a finished sequence's largest logit is the one it gives.

    ``real`` (batch * n,) int64: how many first steps of each sequence are its own; the rest is filler
    (a closed-loop continuation stopped by :func:`follow_rule` once it was losing), and the sequence
    must be shown to lose on its own steps alone: it stopped within them, or log D of their largest
    logit passes the row's least finished score by ``margin``. -> the largest logits (batch * n,)
    float32, exact where ``finished`` (batch * n,) bool, else the largest so far when stopped (a lower
    bound), and whether each row showed all its filled sequences losing (batch,) bool. A NaN logit
    propagates as NumPy's max propagates it, in the sequences it reaches; one stopped before it would
    hide it, so the snapshots call this only where predicted states are clipped (no NaN from finite
    weights).
    """
    rows, horizon = members.shape
    obs_dim = states.shape[1]
    peaks = np.empty(rows, dtype=np.float32)
    finished = np.zeros(rows, dtype=np.bool_)
    shown = np.ones(states.shape[0], dtype=np.bool_)
    own_peaks = np.empty(n, dtype=np.float32)  # a filled sequence's largest logit on its own steps,
    recorded = np.zeros(n, dtype=np.bool_)  # where it went on past them
    hidden, d_hidden = np.empty(w1.shape[2], dtype=np.float32), np.empty(d_w1.shape[2], dtype=np.float32)
    x = np.empty((1, obs_dim), dtype=np.float32)
    for b in range(states.shape[0]):
        best = np.inf  # the least score of a finished sequence of this row
        unshown = 0  # filled sequences not yet shown to lose
        for s in range(n):
            row = b * n + order[s]
            for k in range(obs_dim):
                x[0, k] = states[b, k]
            peak = -np.inf
            stopped = False
            for t in range(horizon):
                if t == real[row]:  # its own steps are over: shown to lose after the row
                    own_peaks[order[s]], recorded[order[s]] = peak, True
                    unshown += 1
                m = members[row, t]
                _hidden(x, 0, w1, m, b1, hidden)
                _push(inputs, row * horizon + t, w_input, hidden)
                _relu(hidden)
                for k in range(obs_dim):
                    x[0, k] = min(max(x[0, k] + _output(hidden, w2t, b2, m, k), low[k]), high[k])
                _hidden(x, 0, d_w1, 0, d_b1, d_hidden)
                _relu(d_hidden)
                logit = _output(d_hidden, d_w2t, d_b2, 0, 0)
                if not math.isnan(peak) and (logit > peak or math.isnan(logit)):  # NaN stays, as in np.max
                    peak = logit
                    if _log_danger(float(peak)) > best + margin:
                        stopped = True
                        break
            peaks[row] = peak
            if not stopped:
                finished[row] = True
                score = _log_danger(float(peak))
                if score < best:
                    best = score
        if unshown:  # each filled sequence that went past its own steps loses on them alone, or the row is unshown
            for s in range(n):
                if recorded[s] and not _log_danger(float(own_peaks[s])) > best + margin:
                    shown[b] = False
                recorded[s] = False
    return peaks, finished, shown


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _log_danger(logit):
    """log sigmoid(logit) in float64, without overflow (survive.models.logits.log_danger)."""
    return -max(0.0, -logit) - math.log1p(math.exp(-abs(logit)))


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _log_survival(logit):
    """log(1 + exp(logit)) in float64, without overflow (survive.models.logits.log_survival)."""
    return max(0.0, logit) + math.log1p(math.exp(-abs(logit)))


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _sigmoid32(logit):
    """sigmoid in float32, written with tanh (survive.models.logits.sigmoid)."""
    half = np.float32(0.5)
    return half + half * np.float32(math.tanh(half * logit))


@njit(cache=True, fastmath=REASSOCIATE, inline="always")
def _rank(danger_logit, value_logit, score, discount):
    """A candidate's rank under the one-step rule, lower first: its danger logit without a value, else the
    plan score of the one-step plan [D(s'), V(s')] (survive.planning.scores' ``_weighed``), in float64."""
    d, v = float(danger_logit), float(value_logit)
    if score == MAX:
        return max(_log_danger(d), _log_danger(v) + math.log(discount))
    if score == MEAN:  # the sigmoids in float32, as NumPy takes them: saturated dangers tie at 1.0 alike
        return 0.5 * (float(_sigmoid32(danger_logit)) + discount * float(_sigmoid32(value_logit)))
    if score == SURVIVAL:
        return _log_survival(d) + discount * _log_survival(v)
    return d


@njit(cache=True, fastmath=REASSOCIATE)
def follow_rule(states, steps, w1, b1, w2t, b2, d_w1, d_b1, d_w2t, d_b2, v_w1, v_b1, v_w2t, v_b2, score, discount,
                low, high, shared, first_logits, k, margin):  # fmt: skip
    """The one-step rule followed ``steps`` steps from each state through the networks of the candidate
    actions (w1..b2, one member each), at every step the candidate of least :func:`_rank` (the first of
    equals), as :func:`survive.planning.rule.follow_rule` does it. d_*: the danger map; v_*: the survival
    value, read only when ``score`` is not NO_VALUE (both one member). ``shared``: every member has w1[0]
    (f(s, a), each candidate in its bias), so the state's part of the hidden sums is computed once a
    step, not once a candidate. states (n, obs_dim) float32 -> the candidates taken (steps, n) int64, the
    danger logits of the states they led to (steps, n) float64, the last states (n, obs_dim) float32, and
    the steps really taken (n,) int64.

    With k > 0 (and NO_VALUE), the rows are the closed-loop continuations of plans' k first actions,
    row b * k + a from where action a leads (first_logits (n,): its danger logit), and a continuation
    stops once it is sure to lose to another of its plan's, as :func:`rollout_least_peak` stops a
    sequence: a plan's continuations are followed in the order of their first logit (the rule's own
    preference), and one stops at the first step where log D of its largest logit so far (its first
    included) passes the least such score of a finished one by ``margin``. After a stop it repeats its
    last candidate (filler: its logits and last state are not the rule's). With k = 0 every row is
    followed in full."""
    n, obs_dim = states.shape
    taken = np.empty((steps, n), dtype=np.int64)
    logits = np.empty((steps, n), dtype=np.float64)
    last = np.empty((n, obs_dim), dtype=np.float32)
    real = np.full(n, steps, dtype=np.int64)
    hidden = np.empty(w1.shape[2], dtype=np.float32)
    d_hidden, v_hidden = np.empty(d_w1.shape[2], dtype=np.float32), np.empty(v_w1.shape[2], dtype=np.float32)
    x, candidate = np.empty((1, obs_dim), dtype=np.float32), np.empty((1, obs_dim), dtype=np.float32)
    best_state = np.empty((1, obs_dim), dtype=np.float32)
    state_part, no_bias = np.empty(w1.shape[2], dtype=np.float32), np.zeros((1, w1.shape[2]), dtype=np.float32)
    size = k if k > 0 else n
    for group in range(n // size if size > 0 else 0):
        least = np.inf  # the least score of a finished continuation of this plan
        order = np.argsort(first_logits[group * k : group * k + k]) if k > 0 else np.arange(n)
        for a_first in order:
            row = group * size + a_first
            for i in range(obs_dim):
                x[0, i] = states[row, i]
            peak = first_logits[row] if k > 0 else np.float32(0.0)
            for t in range(steps):
                best_rank, best_logit, best = np.inf, 0.0, 0
                if shared:
                    _hidden(x, 0, w1, 0, no_bias, state_part)
                for a in range(w1.shape[0]):
                    if shared:
                        for j in range(hidden.shape[0]):
                            hidden[j] = state_part[j] + b1[a, j]
                    else:
                        _hidden(x, 0, w1, a, b1, hidden)
                    _relu(hidden)
                    for i in range(obs_dim):
                        candidate[0, i] = min(max(x[0, i] + _output(hidden, w2t, b2, a, i), low[i]), high[i])
                    _hidden(candidate, 0, d_w1, 0, d_b1, d_hidden)
                    _relu(d_hidden)
                    logit, value = _output(d_hidden, d_w2t, d_b2, 0, 0), np.float32(0.0)
                    if score != NO_VALUE:
                        _hidden(candidate, 0, v_w1, 0, v_b1, v_hidden)
                        _relu(v_hidden)
                        value = _output(v_hidden, v_w2t, v_b2, 0, 0)
                    rank = _rank(logit, value, score, discount)
                    # the first of equals, and the first NaN once there is one, as np.argmin takes them
                    if a == 0 or rank < best_rank or (math.isnan(rank) and not math.isnan(best_rank)):
                        best_rank, best_logit, best = rank, logit, a
                        for i in range(obs_dim):
                            best_state[0, i] = candidate[0, i]
                taken[t, row], logits[t, row] = best, best_logit
                for i in range(obs_dim):
                    x[0, i] = best_state[0, i]
                if k > 0:
                    if not math.isnan(peak) and (best_logit > peak or math.isnan(best_logit)):  # as np.max
                        peak = np.float32(best_logit)
                    if _log_danger(float(peak)) > least + margin:
                        real[row] = t + 1
                        for rest in range(t + 1, steps):
                            taken[rest, row], logits[rest, row] = best, best_logit
                        break
            for i in range(obs_dim):
                last[row, i] = x[0, i]
            if k > 0 and real[row] == steps:
                least = min(least, _log_danger(float(peak)))
    return taken, logits, last, real
