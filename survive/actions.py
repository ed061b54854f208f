"""How the agent sees an env's actions: a discrete set, or a bounded box scaled to [-1, 1].

The agent stores, models and plans actions in one *internal* form: an int64 index for a ``Discrete``
space, a float32 vector in [-1, 1]^d for a ``Box`` space (scaled to the box's bounds only when it is
sent to the env), so networks and planners never see an env's units. ``to_env`` and ``from_env``
convert batches of actions between the two.

Both kinds also give a small set of *candidate* actions, the set the paper's one-step rule chooses from
(and the danger backup minimizes over): every action of a discrete space; for a box of up to
``GRID_CANDIDATES_UP_TO`` dimensions the whole grid of ``levels`` pushes per dimension, by default
{-1, 0, 1}^d (the 3-bin discretization: 3, 9 or 27 actions), and past that no push and each nonzero
level along each axis alone, by default 2d + 1 actions (Walker2d's 6-D grid would be 729).
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import torch
from torch.nn import functional as F

GRID_CANDIDATES_UP_TO = 3
"""Largest box dimension whose candidate actions are the whole grid {-1, 0, 1}^d (3^3 = 27)."""

CANDIDATES_AT_MOST = 1024
"""The most candidate actions a box may have: every decision scores each (Hopper's 3-D box: 9 levels)."""


class DiscreteActions:
    """Actions 0..n-1 of a ``Discrete(n)`` space (with its ``start`` added when sent to the env)."""

    continuous = False

    def __init__(self, space: gym.spaces.Discrete) -> None:
        self.space = space
        self.n = int(space.n)
        self.start = int(space.start)
        self.shape: tuple[int, ...] = ()
        self.dtype = np.int64
        self.input_dim = self.n  # one-hot, for an action-conditioned model
        self.candidates = np.arange(self.n)

    @property
    def n_candidates(self) -> int:
        return self.n

    def encode(self, actions: torch.Tensor) -> torch.Tensor:
        """Model input: (batch,) int64 -> (batch, n) one-hot float32."""
        return F.one_hot(actions, self.n).to(torch.float32)

    def candidate_inputs(self) -> np.ndarray:
        """The candidates as model inputs: (n, n) float32."""
        return np.eye(self.n, dtype=np.float32)

    def random(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Uniform random actions: (size,) int64."""
        return rng.integers(self.n, size=size)

    def to_env(self, actions: np.ndarray) -> np.ndarray:
        """Internal actions (batch,) -> the env's actions (batch,) int64, as ``env.step`` and ``predict`` take them."""
        return actions + self.start

    def from_env(self, actions: np.ndarray) -> np.ndarray:
        """The env's actions (batch,) (or (batch, 1), as SB3's vectorized envs hold them) -> internal (batch,) int64."""
        actions = np.asarray(actions).reshape(len(actions))
        internal = actions.astype(np.int64) - self.start
        if not np.array_equal(internal + self.start, actions) or internal.min() < 0 or internal.max() >= self.n:
            raise ValueError(f"actions must be integers in {self.space}, got {actions.tolist()}")
        return internal


class BoxActions:
    """Actions of a bounded ``Box(low, high, (d,))`` space, held internally in [-1, 1]^d.

    ``grid``: random actions (:meth:`random`) take each dimension from the levels instead of anywhere in [-1, 1].
    ``levels``: the pushes per dimension the candidates take, evenly spaced in [-1, 1] (odd: 0 is one).
    """

    continuous = True

    def __init__(self, space: gym.spaces.Box, grid: bool = False, levels: int = 3) -> None:
        if levels < 3 or levels % 2 == 0:
            raise ValueError(f"levels must be an odd integer >= 3 (so that no push is one), got {levels}")
        self.space, self.grid = space, grid
        self.levels = np.linspace(-1.0, 1.0, levels).astype(np.float32)
        self.levels[levels // 2] = 0.0  # exactly
        self.low = space.low.astype(np.float64).reshape(-1)
        self.high = space.high.astype(np.float64).reshape(-1)
        self.dim = len(self.low)
        self.shape = (self.dim,)
        self.dtype = np.float32
        self.input_dim = self.dim
        count = levels**self.dim if self.dim <= GRID_CANDIDATES_UP_TO else 1 + self.dim * (levels - 1)
        if count > CANDIDATES_AT_MOST:
            raise ValueError(
                f"action_levels={levels} gives a {self.dim}-D box {count:,} candidate actions, more than "
                f"{CANDIDATES_AT_MOST:,} (each is scored at every decision): use fewer levels"
            )
        if self.dim <= GRID_CANDIDATES_UP_TO:  # no push first, then the rest of the grid
            # by how hard they push in all, then + before -: for a 1-D box [0, +1, -1], as in higher ones
            points = sorted(
                itertools.product(self.levels.tolist(), repeat=self.dim),
                key=lambda a: (np.abs(a).sum(), tuple(-v for v in a)),
            )
            self.candidates = np.array(points, np.float32)
        else:  # no push, then each axis alone at each nonzero level, the full pushes first
            pushes = sorted((v for v in self.levels.tolist() if v), key=lambda v: (-abs(v), -v))
            axes = [np.eye(self.dim, dtype=np.float32) * v for v in pushes]
            self.candidates = np.concatenate([np.zeros((1, self.dim), np.float32), *axes])

    @property
    def n_candidates(self) -> int:
        return len(self.candidates)

    def encode(self, actions: torch.Tensor) -> torch.Tensor:
        """Model input: (batch, d) in [-1, 1], unchanged."""
        return actions

    def candidate_inputs(self) -> np.ndarray:
        """The candidates as model inputs: (2d + 1, d) float32."""
        return self.candidates

    def candidate_labels(self) -> list[str]:
        """Short names of the candidates, for plots: "0" for no push, else e.g. "+a0 -a2" (full pushes)
        or "+0.3a0" (a level between)."""

        def push(v: float) -> str:
            return ("+" if v > 0 else "-") + ("" if abs(v) == 1.0 else f"{abs(v):.2g}")

        return [" ".join(f"{push(v)}a{i}" for i, v in enumerate(c) if v) or "0" for c in self.candidates.tolist()]

    def random(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Uniform random actions in the box (or on its grid): (size, d) float32 in [-1, 1]."""
        if self.grid:  # with 3 levels the same draws as {-1, 0, 1} drawn directly: integers(-1, 2) is -1 + integers(3)
            return self.levels[rng.integers(len(self.levels), size=(size, self.dim))]
        return rng.uniform(-1.0, 1.0, size=(size, self.dim)).astype(np.float32)

    def to_env(self, actions: np.ndarray) -> np.ndarray:
        """Internal actions (batch, d) in [-1, 1] -> the env's units (batch, *space.shape)."""
        scaled = self.low + (np.clip(actions, -1.0, 1.0) + 1.0) * 0.5 * (self.high - self.low)
        if np.issubdtype(self.space.dtype, np.integer):  # the nearest integer, not the floor
            scaled = np.rint(scaled)
        return scaled.astype(self.space.dtype).reshape(len(actions), *self.space.shape)

    def from_env(self, actions: np.ndarray) -> np.ndarray:
        """The env's actions (batch, *space.shape) -> internal (batch, d) float32 in [-1, 1]; a push
        past a bound counts as the bound (MuJoCo clips controls to their range too)."""
        actions = np.asarray(actions, dtype=np.float64).reshape(len(actions), self.dim)
        if not np.isfinite(actions).all():
            raise ValueError(f"actions must be finite, got {actions.tolist()}")
        internal = 2.0 * (actions - self.low) / np.where(self.high > self.low, self.high - self.low, 1.0) - 1.0
        return np.clip(internal, -1.0, 1.0).astype(np.float32)


Actions = DiscreteActions | BoxActions


def action_set(space: gym.Space, grid: bool = False, levels: int = 3) -> Actions:
    """The agent's view of ``space`` (``grid``, ``levels``: see :class:`BoxActions`); anything but Discrete
    or a bounded Box raises a ValueError."""
    if isinstance(space, gym.spaces.Discrete):
        return DiscreteActions(space)
    if isinstance(space, gym.spaces.Box):
        if not (np.isfinite(space.low).all() and np.isfinite(space.high).all()):
            raise ValueError(
                f"Survive needs a bounded Box action space (it plans within the bounds), got {space}; "
                "clip it first, e.g. gymnasium.wrappers.ClipAction or RescaleAction(env, -1, 1)"
            )
        return BoxActions(space, grid, levels)
    raise ValueError(
        f"Survive needs a Discrete or a bounded Box action space, got {space}. Gymnasium has no wrapper that "
        "turns other action spaces into one of these: write a gymnasium.ActionWrapper whose action_space is a "
        "Discrete (e.g. every combination of a MultiDiscrete's or MultiBinary's choices, numbered) or a bounded "
        "Box, and whose action() maps it to the env's action"
    )
