"""How the cross-entropy method draws action sequences: a distribution per step, sampled and refit to
the elites (:class:`CategoricalSampler` for discrete actions, :class:`BoxSampler` for box actions in
[-1, 1]^d, PETS's), and the closed-loop sequences each joins to a first round (:meth:`Sampler.greedy`)."""

from __future__ import annotations

from typing import Any, Protocol, TypeVar

import numpy as np
from numba import njit

from survive.batch_random import Random
from survive.planning.rule import greedy_continuations, greedy_continuations_until_losing
from survive.planning.scores import Filled, LeastDanger
from survive.planning.world_model import WorldModel, box_candidates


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
    draws = rng.random((batch, n_sequences, horizon, 1))[..., 0]
    # persist's draws, in its order; drawn with the sequences' in one compiled loop (NumPy's calls on these
    # small arrays cost more than their arithmetic)
    fresh = rng.random((batch, n_sequences, horizon)) >= persistence if persistence > 0 else np.ones((1, 1, 1), bool)
    sequences: np.ndarray = _drawn(np.cumsum(probs, axis=2), draws, fresh, persistence > 0)
    shown = min(n_actions, n_sequences)
    sequences[:, :shown, 0] = np.arange(shown)
    return sequences


@njit(cache=True)
def _drawn(cumulative, draws, fresh, persisting):
    """Each step's action, the first whose cumulative probability (batch, horizon, n_actions) reaches its
    draw (batch, n, horizon) (the last where rounding leaves none), or where ``persisting`` and the step
    is not ``fresh`` (batch, n, horizon), the step before's: what :func:`persist` makes of the drawn
    sequences. -> (batch, n, horizon) int64."""
    batch, n, horizon = draws.shape
    n_actions = cumulative.shape[2]
    sequences = np.empty((batch, n, horizon), dtype=np.int64)
    for b in range(batch):
        for k in range(n):
            for t in range(horizon):
                if persisting and t > 0 and not fresh[b, k, t]:
                    sequences[b, k, t] = sequences[b, k, t - 1]
                    continue
                below = 0
                for a in range(n_actions):
                    if draws[b, k, t] > cumulative[b, t, a]:
                        below += 1
                sequences[b, k, t] = min(below, n_actions - 1)
    return sequences


def uniform(batch: int, horizon: int, n_actions: int) -> np.ndarray:
    """Uniform per-step action distributions: (batch, horizon, n_actions)."""
    return np.full((batch, horizon, n_actions), 1.0 / n_actions)


Fit = TypeVar("Fit")

BoxFit = tuple[np.ndarray, np.ndarray] | None
"""A box sampler's distribution: per step and dimension mean and std, (batch, horizon, d) each; None
before the first refit."""


class Sampler(Protocol[Fit]):
    """How a :class:`CrossEntropy` round draws its sequences from a distribution ``Fit``, and how the
    distribution is refit to the round's elites."""

    dtype: np.dtype[Any]
    """The plans' dtype: int64 candidate indices, or float32 internal box actions."""

    def start(self, models: WorldModel, batch: int, horizon: int) -> Fit:
        """The first round's distribution."""
        ...

    def draw(self, rng: Random, models: WorldModel, fitted: Fit, shape: tuple[int, int, int]) -> np.ndarray:
        """``shape`` = (batch, n, horizon) sequences drawn from ``fitted``, the first of them starting with
        each candidate action in turn (so none is ruled out by sampling alone): (batch, n, horizon[, d])."""
        ...

    def fit(self, elites: np.ndarray, fitted: Fit, smoothing: float) -> Fit:
        """``fitted`` moved a fraction ``smoothing`` towards the ``elites`` (batch, n_elites, horizon[, d])."""
        ...

    def greedy(self, models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger) -> np.ndarray:
        """:func:`greedy_continuations` (its rule ranking as ``objective`` scores) as this sampler's
        sequences: (batch, n_candidates, horizon[, d])."""
        ...

    def greedy_until_losing(
        self, models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger
    ) -> tuple[np.ndarray, Filled] | None:
        """:func:`greedy_continuations_until_losing` as this sampler's sequences, with how many steps of
        each are the rule's and how to make rows whole (:class:`Filled`); None where it does not apply."""
        ...


class CategoricalSampler:
    """Discrete actions: a categorical distribution per step, (batch, horizon, n_actions), uniform at first
    and refit to the elites' action frequencies. ``persistence``: see :func:`sample_sequences`."""

    dtype: np.dtype[Any] = np.dtype(np.int64)

    def __init__(self, persistence: float = 0.0) -> None:
        self.persistence = persistence

    def start(self, models: WorldModel, batch: int, horizon: int) -> np.ndarray:
        return uniform(batch, horizon, models.n_candidates)

    def draw(self, rng: Random, models: WorldModel, fitted: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
        return sample_sequences(rng, fitted, shape[1], self.persistence)

    def fit(self, elites: np.ndarray, fitted: np.ndarray, smoothing: float) -> np.ndarray:
        frequencies = (elites[..., None] == np.arange(fitted.shape[2])).mean(axis=1)  # (batch, horizon, n_actions)
        return (1 - smoothing) * fitted + smoothing * frequencies

    def greedy(self, models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger) -> np.ndarray:
        return greedy_continuations(models, states, horizon, objective)

    def greedy_until_losing(
        self, models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger
    ) -> tuple[np.ndarray, Filled] | None:
        return greedy_continuations_until_losing(models, states, horizon, objective)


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

    def start(self, models: WorldModel, batch: int, horizon: int) -> BoxFit:
        return None

    def draw(self, rng: Random, models: WorldModel, fitted: BoxFit, shape: tuple[int, int, int]) -> np.ndarray:
        candidates = box_candidates(models)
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

    def greedy(self, models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger) -> np.ndarray:
        return box_candidates(models)[greedy_continuations(models, states, horizon, objective)]

    def greedy_until_losing(
        self, models: WorldModel, states: np.ndarray, horizon: int, objective: LeastDanger
    ) -> tuple[np.ndarray, Filled] | None:
        followed = greedy_continuations_until_losing(models, states, horizon, objective)
        if followed is None:
            return None
        (sequences, filled), candidates = followed, box_candidates(models)
        return candidates[sequences], Filled(filled.real, lambda rows: candidates[filled.repair(rows)])
