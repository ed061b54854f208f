"""Choosing the least dangerous action through the models (paper Algorithm 1, inner loop).

Every planner follows one rule, "take the action whose predicted future is least dangerous", and one
contract: ``plan(models, states, rng, previous) -> (actions, plans)``, where ``plans`` (batch,
plan_length) int64 is what :meth:`survive.Survive.predict` hands back as its state, and ``previous`` is
that state from the previous step (or None). Planners are built once from the config
(:func:`make_planner`) and hold no state of their own: the warm start travels in ``plans``.

- :class:`GreedyPlanner`: the danger of each action's predicted next state (the paper's one-step rule).
- :class:`ShootingPlanner`: random action sequences rolled out through the transition models, each
  scored by the (discounted) worst danger along it; the first action of the safest sequence is taken.
- :class:`CEMPlanner`: the cross-entropy method over per-step categorical action distributions, refined
  over a few iterations towards the safest sequences (PETS, mbrl-lib's ``TrajectoryOptimizer``).

Both sampling planners can add closed-loop candidates (:func:`greedy_continuations`), which let a decision
made from scratch (predict without its state) tell the first actions apart where random open-loop
sequences all fail.

Dangers are compared in log space (log D, discounted): the ordering is that of D, and it stays
distinguishable where the sigmoid saturates.

What a sampling planner ranks its sequences by is its objective: :class:`LeastDanger` (the paper's, the
default) or :class:`SafeReturn` (``objective="reward"``: the best predicted return among the sequences
predicted to stay under a danger threshold, the least dangerous where none does). Where the planners'
docstrings say "safest", read "best by the objective": the same under the survival objective.
"""

from __future__ import annotations

from typing import Any, Protocol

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
    [0, 1]: 'max' scores are the worst discounted log danger, so D is their exp; 'mean' scores are dangers."""
    return np.exp(scores) if plan_score == "max" else scores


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
    accepts a brief rise in danger for a lasting fall.
    states: (batch, obs_dim); sequences: (batch, n_sequences, horizon) int, or (batch, n_sequences,
    horizon, d) float for continuous actions -> (batch, n_sequences).
    """
    return _scored(_rolled_out(models, states, sequences)[1], score, discount)


def _rolled_out(models: Dynamics, states: np.ndarray, sequences: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sequence rolled out from its state: (batch, n_sequences, horizon[, d]) -> the states visited
    (horizon, batch * n_sequences, obs_dim), row b * n_sequences + k following sequence k from state b,
    and their danger logits (horizon, batch, n_sequences)."""
    batch, n_sequences, horizon = sequences.shape[:3]
    flat = sequences.reshape(batch * n_sequences, horizon, *sequences.shape[3:])
    visited = models.rollout(np.repeat(states, n_sequences, axis=0), flat)
    logits = models.danger_logits(visited.reshape(-1, states.shape[1])).reshape(horizon, batch, n_sequences)
    return visited, logits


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
    ``threshold`` (the worst discounted danger for 'max', the mean for 'mean'). Safe sequences score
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
        limit = np.log(self.threshold) if self.score == "max" else self.threshold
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


def _scored(logits: np.ndarray, score: str, discount: float) -> np.ndarray:
    """The danger logits along sequences, (horizon, ...) -> their scores (...): the worst discounted log
    danger for 'max', the mean discounted danger for 'mean' (see :func:`sequence_scores`)."""
    steps = np.arange(len(logits), dtype=np.float64).reshape(-1, *([1] * (logits.ndim - 1)))
    if score == "mean":
        return (discount**steps * sigmoid(logits)).mean(axis=0)
    return (log_danger(logits.astype(np.float64)) + steps * np.log(discount)).max(axis=0)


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


def follow_rule(models: Dynamics, states: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The paper's one-step rule followed from each state through the models for ``steps`` steps:
    (n, obs_dim) -> the candidate taken at each step (steps, n) int64, and the danger logit of the
    state it led to (steps, n) float64."""
    rows = np.arange(len(states))
    actions = np.empty((steps, len(states)), dtype=np.int64)
    logits = np.empty((steps, len(states)))
    x = states
    for step in range(steps):
        following, step_logits = one_step(models, x)
        actions[step] = step_logits.argmin(axis=0)
        logits[step], x = step_logits[actions[step], rows], following[actions[step], rows]
    return actions, logits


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
    logits = np.concatenate([first, follow_rule(models, next_states, horizon - 1)[1]])  # (horizon, n)
    return _scored(logits, score, discount)


def uniform(batch: int, horizon: int, n_actions: int) -> np.ndarray:
    """Uniform per-step action distributions: (batch, horizon, n_actions)."""
    return np.full((batch, horizon, n_actions), 1.0 / n_actions)


class GreedyPlanner:
    """The paper's rule: the action whose predicted next state is least dangerous. Plans are (batch, 1)."""

    plan_length = 1

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        actions = pick_least(one_step(models, states)[1].T, rng)
        return actions, actions[:, None]


class ShootingPlanner:
    """Random shooting: ``sequences`` random sequences of ``horizon`` steps, the safest one's first action.

    With ``warm_start``, the previous plan shifted by one step competes with the fresh samples
    (model-predictive control's warm start), so a good plan found once is not lost to sampling. With
    ``greedy_rollouts``, the closed-loop :func:`greedy_continuations` compete too.
    """

    def __init__(
        self,
        horizon: int,
        sequences: int,
        persistence: float = 0.0,
        score: str = "max",
        discount: float = 1.0,
        warm_start: bool = True,
        greedy_rollouts: bool = False,
        objective: LeastDanger | None = None,
    ) -> None:
        self.plan_length, self.sequences, self.persistence = horizon, sequences, persistence
        self.score, self.discount, self.warm_start = score, discount, warm_start
        self.greedy_rollouts = greedy_rollouts
        self.objective = objective or LeastDanger(score, discount)

    def candidates(
        self, models: Dynamics, states: np.ndarray, probs: np.ndarray, rng: Random, greedy: bool
    ) -> np.ndarray:
        """Sequences sampled from ``probs``, after the greedy continuations if ``greedy``: (batch, n, horizon)."""
        sampled = sample_sequences(rng, probs, self.sequences, self.persistence)
        if not greedy:
            return sampled
        return np.concatenate([greedy_continuations(models, states, self.plan_length), sampled], axis=1)

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        batch, n_actions = len(states), models.n_candidates
        probs = uniform(batch, self.plan_length, n_actions)
        candidates = self.candidates(models, states, probs, rng, self.greedy_rollouts)
        if previous is not None and self.warm_start and self.sequences > n_actions:
            candidates[:, -1, :-1] = previous[:, 1:]
        scores = self.objective(models, states, candidates)
        plans = candidates[np.arange(batch), pick_least(scores, rng)]
        return plans[:, 0], plans


class CEMPlanner(ShootingPlanner):
    """The cross-entropy method for discrete actions.

    Each of ``iterations`` rounds samples ``sequences`` sequences from per-step categorical
    distributions, keeps the ``elites`` safest, and moves the distributions a fraction ``smoothing``
    towards the elites' action frequencies; the safest sequence seen in any round is the plan (it is
    also carried into the next round, so a round never loses the best so far). The first round samples
    uniformly, or around the shifted previous plan when one is given (``warm_start``). Other keywords
    are :class:`ShootingPlanner`'s.
    """

    def __init__(
        self, horizon: int, sequences: int, iterations: int, elites: int, smoothing: float = 0.7, **shooting: Any
    ) -> None:
        super().__init__(horizon, sequences, **shooting)
        self.iterations, self.elites, self.smoothing = iterations, min(elites, sequences), smoothing

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        batch, n_actions, horizon = len(states), models.n_candidates, self.plan_length
        rows = np.arange(batch)
        probs = uniform(batch, horizon, n_actions)
        best = None
        if previous is not None and self.warm_start:
            best = np.concatenate([previous[:, 1:], previous[:, -1:]], axis=1)
        for iteration in range(self.iterations):
            candidates = self.candidates(models, states, probs, rng, self.greedy_rollouts and iteration == 0)
            if best is not None:
                candidates[:, -1] = best  # elitism: the best so far competes in every round
            scores = self.objective(models, states, candidates)
            best = candidates[rows, pick_least(scores, rng)]
            elite = np.argsort(scores, axis=1, kind="stable")[:, : self.elites]  # (batch, elites)
            chosen = np.take_along_axis(candidates, elite[..., None], axis=1)  # (batch, elites, horizon)
            frequencies = (chosen[..., None] == np.arange(n_actions)).mean(axis=1)  # (batch, horizon, n_actions)
            probs = (1 - self.smoothing) * probs + self.smoothing * frequencies
        assert best is not None
        return best[:, 0], best


class ContinuousPlanner:
    """Planning over continuous action sequences in [-1, 1]^d (the agent's internal box actions).

    ``iterations`` = 1 is random shooting: ``sequences`` sequences drawn uniformly from the box, or with
    ``grid`` from its grid {-1, 0, 1}^d (full push either way or none, per dimension). More
    iterations are the cross-entropy method over a Gaussian per step and dimension, clipped to the box
    (PETS): each round keeps the ``elites`` safest and moves the mean and standard deviation a fraction
    ``smoothing`` towards theirs; the safest sequence of any round is the plan, and competes in the next.
    As for discrete actions, the shifted previous plan (``warm_start``) and the closed-loop
    :func:`greedy_continuations` over the candidate actions (``greedy_rollouts``) join the first round,
    and every candidate action is tried as a first action. Plans are (batch, horizon, d) float32.
    """

    def __init__(
        self,
        horizon: int,
        sequences: int,
        iterations: int = 1,
        elites: int = 8,
        smoothing: float = 0.7,
        persistence: float = 0.0,
        score: str = "max",
        discount: float = 1.0,
        warm_start: bool = True,
        greedy_rollouts: bool = False,
        grid: bool = False,
        objective: LeastDanger | None = None,
    ) -> None:
        self.plan_length, self.sequences, self.iterations, self.grid = horizon, sequences, iterations, grid
        self.elites, self.smoothing, self.persistence = min(elites, sequences), smoothing, persistence
        self.score, self.discount, self.warm_start, self.greedy_rollouts = score, discount, warm_start, greedy_rollouts
        self.objective = objective or LeastDanger(score, discount)

    def _sample(
        self,
        rng: Random,
        candidates: np.ndarray,
        batch: int,
        mean: np.ndarray | None,
        std: np.ndarray | None,
    ) -> np.ndarray:
        """(batch, horizon, d) mean and std, or None for uniform -> (batch, sequences, horizon, d)."""
        shape = (batch, self.sequences, self.plan_length, candidates.shape[1])
        if (mean is None or std is None) and self.grid:
            drawn = rng.integers(-1, 2, size=shape).astype(np.float64)
        elif mean is None or std is None:
            drawn = rng.uniform(-1.0, 1.0, size=shape)
        else:
            drawn = np.clip(mean[:, None] + std[:, None] * rng.standard_normal(shape), -1.0, 1.0)
        drawn = persist(rng, drawn.astype(np.float32), self.persistence)
        shown = min(len(candidates), self.sequences)
        drawn[:, :shown, 0] = candidates[:shown]
        return drawn

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        candidates = _box_candidates(models)
        batch = len(states)
        rows = np.arange(batch)
        mean = std = best = None
        if previous is not None and self.warm_start:
            best = np.concatenate([previous[:, 1:], previous[:, -1:]], axis=1)
        for iteration in range(self.iterations):
            sampled = self._sample(rng, candidates, batch, mean, std)
            if iteration == 0 and self.greedy_rollouts:
                greedy = candidates[greedy_continuations(models, states, self.plan_length)]
                sampled = np.concatenate([greedy, sampled], axis=1)
            if best is not None:  # elitism: the best so far competes in every round
                if self.sequences > len(candidates):  # in place of a random sample, not a candidate's
                    sampled[:, -1] = best
                else:
                    sampled = np.concatenate([sampled, best[:, None]], axis=1)
            scores = self.objective(models, states, sampled)
            best = sampled[rows, pick_least(scores, rng)]
            elite = np.argsort(scores, axis=1, kind="stable")[:, : self.elites]
            chosen = np.take_along_axis(sampled, elite[:, :, None, None], axis=1)  # (batch, elites, horizon, d)
            fitted_mean, fitted_std = chosen.mean(axis=1), chosen.std(axis=1)
            if mean is None or std is None:
                mean, std = fitted_mean, fitted_std
            else:
                mean = (1 - self.smoothing) * mean + self.smoothing * fitted_mean
                std = (1 - self.smoothing) * std + self.smoothing * fitted_std
        assert best is not None
        return best[:, 0], best.astype(np.float32)


class ContinuousGreedyPlanner:
    """The paper's one-step rule over the candidate actions of a box; plans are (batch, 1, d)."""

    plan_length = 1

    def plan(
        self, models: Dynamics, states: np.ndarray, rng: Random, previous: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        actions = _box_candidates(models)[pick_least(one_step(models, states)[1].T, rng)]
        return actions, actions[:, None]


Planner = GreedyPlanner | ShootingPlanner | CEMPlanner | ContinuousPlanner | ContinuousGreedyPlanner


def make_planner(config: SurviveConfig, continuous: bool = False) -> Planner:
    """The planner that ``config.planner`` names, with the config's sizes, for discrete actions or
    (``continuous``) the internal box actions of :mod:`survive.actions`."""
    c = config
    shooting: dict[str, Any] = dict(
        persistence=c.plan_persistence,
        score=c.plan_score,
        discount=c.plan_discount,
        warm_start=c.plan_warm_start,
        greedy_rollouts=c.plan_greedy_rollouts,
    )
    if c.objective == "reward":
        shooting["objective"] = SafeReturn(c.danger_threshold, c.reward_discount, c.plan_score, c.plan_discount)
    if continuous:
        if c.planner == "greedy":
            return ContinuousGreedyPlanner()
        rounds: dict[str, Any] = dict(iterations=c.plan_iterations, elites=c.plan_elites, smoothing=c.plan_smoothing)
        grid = c.plan_box_sampling == "grid"
        return ContinuousPlanner(
            c.plan_horizon, c.plan_sequences, **(rounds if c.planner == "cem" else {}), **shooting, grid=grid
        )
    if c.planner == "greedy":
        return GreedyPlanner()
    if c.planner == "shooting":
        return ShootingPlanner(c.plan_horizon, c.plan_sequences, **shooting)
    return CEMPlanner(c.plan_horizon, c.plan_sequences, c.plan_iterations, c.plan_elites, c.plan_smoothing, **shooting)
