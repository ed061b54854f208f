"""Choosing the least dangerous action through the models (paper Algorithm 1, inner loop).

Every planner follows one rule, "take the action whose predicted future is least dangerous", and one
contract: ``plan(models, states, rng, previous) -> (actions, plans)``, where ``plans`` (batch,
plan_length) int64 candidate indices, or (batch, plan_length, d) float32 internal box actions, is what
:meth:`survive.Survive.predict` hands back as its state, and ``previous`` is that state from the previous
step (or None). Planners are built once from the config (:func:`make_planner`) and hold no state of their
own: the warm start travels in ``plans``.

- :class:`GreedyPlanner`: the danger of each candidate action's predicted next state (the paper's
  one-step rule).
- :class:`SequencePlanner`: action sequences rolled out through the transition models and ranked by an
  objective; the first action of the best is taken. It splits as mbrl-lib's ``TrajectoryOptimizer`` and
  ``CEMOptimizer`` do: the planner owns the plan across steps (the warm start, :func:`shifted`) and the
  closed-loop candidates (:func:`greedy_continuations`), which let a decision made from scratch tell the
  first actions apart where random open-loop sequences all fail; :class:`CrossEntropy` owns the search,
  rounds of sequences drawn by a sampler (:class:`CategoricalSampler` for discrete actions,
  :class:`BoxSampler` for box actions in [-1, 1]^d) and refit to each round's elites (PETS). Random
  shooting is the one-round case.

Dangers are compared in log space (log D, discounted): the ordering is that of D, and it stays
distinguishable where the sigmoid saturates.

What a sequence planner ranks its sequences by is its objective: :class:`LeastDanger` (the paper's, the
default) or :class:`SafeReturn` (``objective="reward"``: the best predicted return among the sequences
predicted to stay under a danger threshold, the least dangerous where none does). Where the docstrings
say "best", read "safest" under the survival objective.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, Generic, Protocol, TypeVar

import numpy as np

from survive.batch_random import Random
from survive.config import SurviveConfig

TIE_TOLERANCE = 1e-6
"""Scores this close to the best count as ties, broken at random (float noise is no preference)."""


class Rewards(Protocol):
    """What the reward objective needs of a reward model (:class:`survive.models.snapshot.RewardSnapshot`)."""

    def action_inputs(self, actions: np.ndarray) -> np.ndarray:
        """Candidate indices (...) int, or internal box actions (..., d) float -> model inputs (..., input_dim)."""
        ...

    def rewards(self, states: np.ndarray, inputs: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """(n, obs_dim), (n, input_dim) model inputs, (n, obs_dim) -> (n,) predicted rewards."""
        ...


class Dynamics(Protocol):
    """What planners and objectives need of the models (:mod:`survive.models.snapshot` provides it)."""

    n_candidates: int
    """How many candidate actions the one-step rule chooses among (every action of a discrete space)."""

    @property
    def candidates(self) -> np.ndarray | None:
        """(n_candidates, input_dim) float32: the candidate actions as model inputs, for box actions the
        internal actions themselves (box planners need them); None for models with one network per action."""
        ...

    @property
    def reward(self) -> Rewards | None:
        """The reward model (:class:`SafeReturn` needs it); None without one."""
        ...

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (n_candidates, batch, obs_dim): the next state under every candidate action."""
        ...

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(batch, obs_dim), (batch, horizon) int candidate indices, or (batch, horizon, d) float internal
        actions for a continuous space -> (horizon, batch, obs_dim): the states visited."""
        ...

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (batch,) pre-sigmoid danger."""
        ...

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        """(batch, obs_dim) -> (batch,) the survival value's pre-sigmoid V(s), or None without a value:
        scored at the state a plan ends in, it stands for the failures beyond the plan's horizon."""
        ...

    def policy_logits(self, states: np.ndarray) -> np.ndarray | None:
        """(batch, obs_dim) -> (batch, n_candidates) the amortized policy's logits, or None without one
        (:mod:`survive.models.amortized`; planners never call it, ``predict`` does)."""
        ...


def _box_candidates(models: Dynamics) -> np.ndarray:
    """The candidate actions as internal box actions: (n_candidates, d) float32."""
    if models.candidates is None:
        raise ValueError("planning over box actions needs action-conditioned models (their candidate actions)")
    return models.candidates


def sigmoid(x: np.ndarray) -> np.ndarray:
    """The danger D = 1 / (1 + exp(-x)) of logits x, written with tanh so that large |x| does not overflow."""
    return 0.5 + 0.5 * np.tanh(0.5 * x)


def log_danger(logits: np.ndarray) -> np.ndarray:
    """log sigmoid(logits), computed without overflow: log D in (-inf, 0]."""
    return -np.logaddexp(0.0, -logits)


def foreseen_danger(scores: np.ndarray, plan_score: str) -> np.ndarray:
    """Sequence scores (:func:`sequence_scores`, :func:`lookahead_scores`) as the danger they stand for, in
    [0, 1]: 'max' scores are the worst discounted log danger, so D is their exp; 'mean' scores are dangers;
    'survival' scores are minus the log probability of surviving, so the danger is 1 - exp(-score)."""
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


def pick_least(scores: np.ndarray, rng: Random) -> np.ndarray:
    """Row-wise argmin with ties broken uniformly at random: (batch, n) -> (batch,) int64."""
    ties = scores <= scores.min(axis=1, keepdims=True) + TIE_TOLERANCE
    noise = np.where(ties, rng.random(scores.shape), -1.0)
    return noise.argmax(axis=1)


def sequence_scores(
    models: Dynamics, states: np.ndarray, sequences: np.ndarray, score: str = "max", discount: float = 1.0
) -> np.ndarray:
    """How dangerous each action sequence is from its state (lower is safer).

    'max': the worst discounted danger along it, log(discount**t * D_t) maximized over t, so of two
    sequences that both fail the later failure is preferred; 'mean': its mean discounted danger, which
    accepts a brief rise in danger for a lasting fall; 'survival': minus the log probability of surviving
    it, sum over t of -discount**t * log(1 - D_t), each step's danger taken as the chance of failing
    there. 'max' saturates at log 1 = 0 once every sequence is sure to fail somewhere; 'survival' does not
    (log(1 - D) keeps falling with the logit, and a sequence in danger for 5 steps adds 5 terms where one
    in danger for 9 adds 9), so it still tells a near failure from a far one.
    states: (batch, obs_dim); sequences: (batch, n_sequences, horizon) int, or (batch, n_sequences,
    horizon, d) float for continuous actions -> (batch, n_sequences).
    """
    return _scored(_rolled_out(models, states, sequences)[1], score, discount)


def _rolled_out(models: Dynamics, states: np.ndarray, sequences: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sequence rolled out from its state: (batch, n_sequences, horizon[, d]) -> the states visited
    (horizon, batch * n_sequences, obs_dim), row b * n_sequences + k following sequence k from state b,
    and their danger logits (horizon, batch, n_sequences), with a survival value one more row: the
    value of the last state (:func:`with_value`)."""
    batch, n_sequences, horizon = sequences.shape[:3]
    flat = sequences.reshape(batch * n_sequences, horizon, *sequences.shape[3:])
    visited = models.rollout(np.repeat(states, n_sequences, axis=0), flat)
    logits = models.danger_logits(visited.reshape(-1, states.shape[1])).reshape(horizon, batch, n_sequences)
    return visited, with_value(models, logits, visited[-1])


def with_value(models: Dynamics, logits: np.ndarray, last: np.ndarray) -> np.ndarray:
    """The danger logits along sequences (horizon, ...), and after them, where the models have a survival
    value, the value's logits of the states the sequences end in (``last``: (prod(...), obs_dim)) as one
    step more: -> (horizon [+ 1], ...). Scored as a step, V(s_H) counts the failures beyond the plan."""
    end = models.value_logits(last)
    if end is None:
        return logits
    return np.concatenate([logits, end.reshape(1, *logits.shape[1:]).astype(logits.dtype)])


def _scored(logits: np.ndarray, score: str, discount: float) -> np.ndarray:
    """The danger logits along sequences, (horizon, ...) -> their scores (...): the worst discounted log
    danger for 'max', the mean discounted danger for 'mean', minus the discounted log survival for
    'survival' (see :func:`sequence_scores`)."""
    steps = np.arange(len(logits), dtype=np.float64).reshape(-1, *([1] * (logits.ndim - 1)))
    if score == "mean":
        return (discount**steps * sigmoid(logits)).mean(axis=0)
    if score == "survival":  # -log(1 - sigmoid(x)) = log(1 + exp(x)), without overflow
        return (discount**steps * np.logaddexp(0.0, logits.astype(np.float64))).sum(axis=0)
    return (log_danger(logits.astype(np.float64)) + steps * np.log(discount)).max(axis=0)


class LeastDanger:
    """The paper's objective: a sequence scores its predicted danger (:func:`sequence_scores`)."""

    def __init__(self, score: str = "max", discount: float = 1.0) -> None:
        self.score, self.discount = score, discount

    def __call__(self, models: Dynamics, states: np.ndarray, sequences: np.ndarray) -> np.ndarray:
        """(batch, obs_dim), (batch, n, horizon[, d]) -> (batch, n) scores, lower is better."""
        return sequence_scores(models, states, sequences, self.score, self.discount)


class SafeReturn(LeastDanger):
    """Survival and reward together: the most predicted return among the sequences that stay safe.

    A sequence is safe when its danger, scored as :class:`LeastDanger` scores it, is at most
    ``threshold`` (the worst discounted danger for 'max', the mean for 'mean', the probability of failing
    for 'survival'). Safe sequences score
    minus their predicted return, sum over t of ``reward_discount**t * r(s_t, a_t, s_t+1)`` through the
    models; every unsafe one scores worse than every safe one, by its danger, so where none is safe
    the least dangerous wins, as under the survival objective. The models need a ``reward``
    (:class:`survive.models.snapshot.RewardSnapshot`).
    """

    def __init__(self, threshold: float, reward_discount: float, score: str = "max", discount: float = 1.0) -> None:
        super().__init__(score, discount)
        self.threshold, self.reward_discount = threshold, reward_discount

    def returns(self, models: Dynamics, states: np.ndarray, sequences: np.ndarray, visited: np.ndarray) -> np.ndarray:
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

    def __call__(self, models: Dynamics, states: np.ndarray, sequences: np.ndarray) -> np.ndarray:
        _reward_model(models)  # before the rollouts it would waste
        visited, logits = _rolled_out(models, states, sequences)
        danger = _scored(logits, self.score, self.discount)
        limit = danger_limit(self.threshold, self.score)
        value = -self.returns(models, states, sequences, visited)
        safe = (danger <= limit) & np.isfinite(value)  # a return the models cannot predict is no reason to go
        # every unsafe sequence ranks after every safe one of its row, by its danger
        worst_safe = np.where(safe, value, -np.inf).max(axis=1, keepdims=True)
        worst_safe = np.where(np.isfinite(worst_safe), worst_safe, 0.0)
        unsafe = worst_safe + 1.0 + (danger - danger.min(axis=1, keepdims=True))
        return np.where(safe, value, unsafe)


def _reward_model(models: Dynamics) -> Rewards:
    if models.reward is None:
        raise ValueError("the reward-aware objective needs models with a reward model (objective='reward')")
    return models.reward


def persist(rng: Random, sequences: np.ndarray, persistence: float) -> np.ndarray:
    """Each step repeats the one before with probability ``persistence``: (batch, n, horizon, ...) -> same."""
    if persistence <= 0:
        return sequences
    horizon = sequences.shape[2]
    fresh = rng.random(sequences.shape[:3]) >= persistence
    fresh[..., 0] = True
    source = np.maximum.accumulate(np.where(fresh, np.arange(horizon), 0), axis=2)
    index = source.reshape(*source.shape, *([1] * (sequences.ndim - 3)))
    return np.take_along_axis(sequences, np.broadcast_to(index, sequences.shape), axis=2)


def sample_sequences(rng: Random, probs: np.ndarray, n_sequences: int, persistence: float) -> np.ndarray:
    """Action sequences drawn step by step from ``probs``: (batch, horizon, n_actions) -> (batch, n_sequences, horizon).

    Each action repeats the one before with probability ``persistence`` (else it is drawn from that
    step's distribution), so sequences also contain the sustained pushes that independent draws almost
    never produce. Every first action is tried at least once, so none is ruled out by sampling alone.
    """
    batch, horizon, n_actions = probs.shape
    cumulative = np.cumsum(probs, axis=2)[:, None]  # (batch, 1, horizon, n_actions)
    draws = rng.random((batch, n_sequences, horizon, 1))
    sequences = np.minimum((draws > cumulative).sum(axis=3), n_actions - 1)
    sequences = persist(rng, sequences, persistence)
    shown = min(n_actions, n_sequences)
    sequences[:, :shown, 0] = np.arange(shown)
    return sequences


def one_step(models: Dynamics, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every candidate action's predicted next state and its danger logit: (batch, obs_dim) ->
    (n_candidates, batch, obs_dim), (n_candidates, batch). The paper's rule takes the argmin over them."""
    next_states = models.next_states_all(states)
    n_actions, batch, obs_dim = next_states.shape
    return next_states, models.danger_logits(next_states.reshape(-1, obs_dim)).reshape(n_actions, batch)


def greedy_continuations(models: Dynamics, states: np.ndarray, horizon: int) -> np.ndarray:
    """Closed-loop sequences: each first action, then the paper's one-step rule at every predicted state.

    Open-loop random sequences rarely keep a fast unstable system alive for a long horizon, so their
    scores all saturate at "fails"; these follow a feedback rule through the models, so they can survive
    the horizon and tell the first actions apart (a rollout algorithm with the greedy rule as its base
    policy). states: (batch, obs_dim) -> (batch, n_candidates, horizon) int64 candidate indices.
    """
    batch, n_actions = len(states), models.n_candidates
    rows = np.arange(batch * n_actions)
    sequences = np.empty((batch * n_actions, horizon), dtype=np.int64)
    sequences[:, 0] = np.tile(np.arange(n_actions), batch)
    x = models.next_states_all(np.repeat(states, n_actions, axis=0))[sequences[:, 0], rows]
    sequences[:, 1:] = follow_rule(models, x, horizon - 1)[0].T
    return sequences.reshape(batch, n_actions, horizon)


def follow_rule(models: Dynamics, states: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's one-step rule followed from each state through the models for ``steps`` steps:
    (n, obs_dim) -> the candidate taken at each step (steps, n) int64, the danger logit of the state it
    led to (steps, n) float64, and the last state reached (n, obs_dim). With a survival value the rule
    is the one-step planner's (:func:`one_step_scores`): it also shuns states the value says are doomed."""
    rows = np.arange(len(states))
    actions = np.empty((steps, len(states)), dtype=np.int64)
    logits = np.empty((steps, len(states)))
    x = states
    for step in range(steps):
        following, step_logits = one_step(models, x)
        actions[step] = _with_end_value(models, step_logits, following).argmin(axis=0)
        logits[step], x = step_logits[actions[step], rows], following[actions[step], rows]
    return actions, logits, x


def _with_end_value(models: Dynamics, logits: np.ndarray, next_states: np.ndarray) -> np.ndarray:
    """One-step logits (n_candidates, batch) of next states (n_candidates, batch, obs_dim), raised to the
    survival value's where the models have one."""
    end = models.value_logits(next_states.reshape(-1, next_states.shape[-1]))
    return logits if end is None else np.maximum(logits, end.reshape(logits.shape))


def one_step_scores(models: Dynamics, states: np.ndarray) -> np.ndarray:
    """The logit of each candidate action's foreseen danger as the one-step planner sees it: (batch,
    obs_dim) -> (n_candidates, batch), the danger of the predicted next state or, with a survival value,
    the greater of its danger and its value (the next state is where a one-step plan ends)."""
    next_states, logits = one_step(models, states)
    return _with_end_value(models, logits, next_states)


def lookahead_scores(
    models: Dynamics, next_states: np.ndarray, horizon: int, score: str = "max", discount: float = 1.0
) -> np.ndarray:
    """How dangerous it is to arrive at each state, looking ahead: (n, obs_dim) -> (n,), lower is safer.

    The state's own danger, then the paper's one-step rule followed from it through the models for the
    ``horizon - 1`` steps after, scored as :func:`sequence_scores` scores a ``horizon``-step sequence
    whose first step leads into the state: log danger for 'max', danger for 'mean'. For the state a
    candidate action leads to, this is that candidate's :func:`greedy_continuations` score.
    """
    first = models.danger_logits(next_states)[None].astype(np.float64)
    _, following, last = follow_rule(models, next_states, horizon - 1)
    return _scored(with_value(models, np.concatenate([first, following]), last), score, discount)  # (horizon, n)


def uniform(batch: int, horizon: int, n_actions: int) -> np.ndarray:
    """Uniform per-step action distributions: (batch, horizon, n_actions)."""
    return np.full((batch, horizon, n_actions), 1.0 / n_actions)


def shifted(previous: np.ndarray) -> np.ndarray:
    """The previous plan moved on by the step just acted on, for the warm start: (batch, horizon[, d]) ->
    (batch, horizon[, d]), its last step repeated to fill the end (mbrl-lib's ``TrajectoryOptimizer``
    rolls its plan the same way; it fills the end with the middle of the action bounds, which discrete
    actions lack)."""
    return np.concatenate([previous[:, 1:], previous[:, -1:]], axis=1)


def join(drawn: np.ndarray, plan: np.ndarray) -> np.ndarray:
    """A round's sequences (batch, n, horizon[, d]) with ``plan`` (batch, horizon[, d]), the warm start or
    the best so far, as one sequence more: (batch, n + 1, horizon[, d]). Nothing drawn is replaced, so
    every candidate first action and every random sample is still tried."""
    return np.concatenate([drawn, plan[:, None]], axis=1)


Fit = TypeVar("Fit")

BoxFit = tuple[np.ndarray, np.ndarray] | None
"""A box sampler's distribution: per step and dimension mean and std, (batch, horizon, d) each; None
before the first refit."""


class Sampler(Protocol[Fit]):
    """How a :class:`CrossEntropy` round draws its sequences from a distribution ``Fit``, and how the
    distribution is refit to the round's elites."""

    dtype: np.dtype[Any]
    """The plans' dtype: int64 candidate indices, or float32 internal box actions."""

    def start(self, models: Dynamics, batch: int, horizon: int) -> Fit:
        """The first round's distribution."""
        ...

    def draw(self, rng: Random, models: Dynamics, fitted: Fit, shape: tuple[int, int, int]) -> np.ndarray:
        """``shape`` = (batch, n, horizon) sequences drawn from ``fitted``, the first of them starting with
        each candidate action in turn (so none is ruled out by sampling alone): (batch, n, horizon[, d])."""
        ...

    def fit(self, elites: np.ndarray, fitted: Fit, smoothing: float) -> Fit:
        """``fitted`` moved a fraction ``smoothing`` towards the ``elites`` (batch, n_elites, horizon[, d])."""
        ...

    def greedy(self, models: Dynamics, states: np.ndarray, horizon: int) -> np.ndarray:
        """:func:`greedy_continuations` as this sampler's sequences: (batch, n_candidates, horizon[, d])."""
        ...


class CategoricalSampler:
    """Discrete actions: a categorical distribution per step, (batch, horizon, n_actions), uniform at first
    and refit to the elites' action frequencies. ``persistence``: see :func:`sample_sequences`."""

    dtype: np.dtype[Any] = np.dtype(np.int64)

    def __init__(self, persistence: float = 0.0) -> None:
        self.persistence = persistence

    def start(self, models: Dynamics, batch: int, horizon: int) -> np.ndarray:
        return uniform(batch, horizon, models.n_candidates)

    def draw(self, rng: Random, models: Dynamics, fitted: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
        return sample_sequences(rng, fitted, shape[1], self.persistence)

    def fit(self, elites: np.ndarray, fitted: np.ndarray, smoothing: float) -> np.ndarray:
        frequencies = (elites[..., None] == np.arange(fitted.shape[2])).mean(axis=1)  # (batch, horizon, n_actions)
        return (1 - smoothing) * fitted + smoothing * frequencies

    def greedy(self, models: Dynamics, states: np.ndarray, horizon: int) -> np.ndarray:
        return greedy_continuations(models, states, horizon)


class BoxSampler:
    """Box actions in [-1, 1]^d: a Gaussian per step and dimension, clipped to the box (PETS).

    The first round has no distribution yet: it draws uniformly from the box, or with ``grid`` from its
    grid {-1, 0, 1}^d (full push either way or none, per dimension). The first refit takes the elites'
    mean and std, later ones move a fraction ``smoothing`` towards them. Each drawn step repeats the whole
    action of the step before with probability ``persistence`` (:func:`persist`).
    """

    dtype: np.dtype[Any] = np.dtype(np.float32)

    def __init__(self, persistence: float = 0.0, grid: bool = False) -> None:
        self.persistence, self.grid = persistence, grid

    def start(self, models: Dynamics, batch: int, horizon: int) -> BoxFit:
        return None

    def draw(self, rng: Random, models: Dynamics, fitted: BoxFit, shape: tuple[int, int, int]) -> np.ndarray:
        candidates = _box_candidates(models)
        size = (*shape, candidates.shape[1])
        if fitted is not None:
            mean, std = fitted
            drawn = np.clip(mean[:, None] + std[:, None] * rng.standard_normal(size), -1.0, 1.0)
        elif self.grid:
            drawn = rng.integers(-1, 2, size=size).astype(np.float64)
        else:
            drawn = rng.uniform(-1.0, 1.0, size=size)
        drawn = persist(rng, drawn.astype(np.float32), self.persistence)
        shown = min(len(candidates), shape[1])
        drawn[:, :shown, 0] = candidates[:shown]
        return drawn

    def fit(self, elites: np.ndarray, fitted: BoxFit, smoothing: float) -> BoxFit:
        mean, std = elites.mean(axis=1), elites.std(axis=1)
        if fitted is None:
            return mean, std
        return (1 - smoothing) * fitted[0] + smoothing * mean, (1 - smoothing) * fitted[1] + smoothing * std

    def greedy(self, models: Dynamics, states: np.ndarray, horizon: int) -> np.ndarray:
        return _box_candidates(models)[greedy_continuations(models, states, horizon)]


class CrossEntropy(Generic[Fit]):
    """The cross-entropy method over action sequences (mbrl-lib's ``CEMOptimizer``).

    Each of ``iterations`` rounds draws ``sequences`` sequences from the sampler's distribution, scores
    them, and refits the distribution to the ``elites`` best (a fraction ``smoothing`` of the way, as the
    sampler does it). The best sequence of any round is the result and joins the next round (elitism,
    :func:`join`), so a round never loses the best so far. One round is random shooting.
    """

    def __init__(
        self, sampler: Sampler[Fit], sequences: int, iterations: int = 1, elites: int = 8, smoothing: float = 0.7
    ) -> None:
        self.sampler, self.sequences, self.iterations = sampler, sequences, iterations
        self.elites, self.smoothing = min(elites, sequences), smoothing

    def optimize(
        self,
        models: Dynamics,
        score: Callable[[np.ndarray], np.ndarray],
        batch: int,
        horizon: int,
        rng: Random,
        first: np.ndarray | None = None,
        best: np.ndarray | None = None,
    ) -> np.ndarray:
        """The best sequence found for each row: (batch, horizon[, d]).

        score: sequences (batch, n, horizon[, d]) -> (batch, n), lower is better. ``first`` (batch, m,
        horizon[, d]): sequences that join the first round only, before its draws; ``best``: a plan that
        joins the first round as the best so far joins the later ones (the warm start).
        """
        rows = np.arange(batch)
        fitted = self.sampler.start(models, batch, horizon)
        for iteration in range(self.iterations):
            drawn = self.sampler.draw(rng, models, fitted, (batch, self.sequences, horizon))
            if iteration == 0 and first is not None:
                drawn = np.concatenate([first, drawn], axis=1)
            if best is not None:
                drawn = join(drawn, best)
            scores = score(drawn)
            best = drawn[rows, pick_least(scores, rng)]
            if iteration + 1 < self.iterations:
                elite = np.argsort(scores, axis=1, kind="stable")[:, : self.elites]  # (batch, elites)
                index = elite.reshape(*elite.shape, *([1] * (drawn.ndim - 2)))
                fitted = self.sampler.fit(np.take_along_axis(drawn, index, axis=1), fitted, self.smoothing)
        assert best is not None  # iterations >= 1
        return best


class SequencePlanner(Generic[Fit]):
    """Planning over action sequences (mbrl-lib's ``TrajectoryOptimizer``): the best one the ``optimizer``
    finds by the ``objective`` (default :class:`LeastDanger`), its first action taken.

    With ``warm_start``, the previous plan moved on one step (:func:`shifted`) joins the first round, so
    a good plan found once is not lost to sampling (model-predictive control's warm start); with
    ``greedy_rollouts``, so do the closed-loop :func:`greedy_continuations`, one per candidate first
    action. Plans are (batch, horizon) int64 or, for box actions, (batch, horizon, d) float32. Built by
    :func:`sequence_planner`.
    """

    def __init__(
        self,
        optimizer: CrossEntropy[Fit],
        horizon: int,
        objective: LeastDanger | None = None,
        warm_start: bool = True,
        greedy_rollouts: bool = False,
    ) -> None:
        self.optimizer, self.plan_length, self.objective = optimizer, horizon, objective or LeastDanger()
        self.warm_start, self.greedy_rollouts = warm_start, greedy_rollouts

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        warm = shifted(previous) if previous is not None and self.warm_start else None
        first = self.optimizer.sampler.greedy(models, states, self.plan_length) if self.greedy_rollouts else None
        score = partial(self.objective, models, states)
        best = self.optimizer.optimize(models, score, len(states), self.plan_length, rng, first, warm)
        return best[:, 0], best.astype(self.optimizer.sampler.dtype, copy=False)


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
    """The paper's rule: the candidate action whose predicted next state is least dangerous. Plans are
    (batch, 1) candidate indices or, with ``box``, (batch, 1, d) internal box actions."""

    plan_length = 1

    def __init__(self, box: bool = False) -> None:
        self.box = box

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        picked = pick_least(one_step_scores(models, states).T, rng)
        actions = _box_candidates(models)[picked] if self.box else picked
        return actions, actions[:, None]


Planner = GreedyPlanner | SequencePlanner[np.ndarray] | SequencePlanner[BoxFit]


def make_planner(config: SurviveConfig, continuous: bool = False) -> Planner:
    """The planner that ``config.planner`` names, with the config's sizes, for discrete actions or
    (``continuous``) the internal box actions of :mod:`survive.actions`."""
    c = config
    if c.planner == "greedy":
        return GreedyPlanner(box=continuous)
    objective = (
        SafeReturn(c.danger_threshold, c.reward_discount, c.plan_score, c.plan_discount)
        if c.objective == "reward"
        else LeastDanger(c.plan_score, c.plan_discount)
    )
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
    )
