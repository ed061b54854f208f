"""The danger map D on a grid of states: where to look, which slice, and batched evaluation."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

UNBOUNDED = 1e6
"""Observation-space bounds beyond this are treated as infinite (Gymnasium often uses float32's max)."""

BATCH_SIZE = 65_536
"""States per ``agent.danger`` call: large enough to be fast, small enough to bound memory."""


@dataclasses.dataclass(frozen=True)
class DangerGrid:
    """D over a 2-D slice of state space.

    Fields:
        dims: (i, j), the state dimensions along x and y.
        xs: (nx,) values of dimension i; ys: (ny,) values of dimension j (observation units).
        base: (obs_dim,) float32, the state every grid point starts from; dims i and j are replaced.
        values: (ny, nx) float32, ``agent.danger`` at ``states``: values[row, col] is D at (xs[col], ys[row]).
    """

    dims: tuple[int, int]
    xs: np.ndarray
    ys: np.ndarray
    base: np.ndarray
    values: np.ndarray

    @property
    def states(self) -> np.ndarray:
        """(ny * nx, obs_dim) float32, the grid's states in the row-major order of ``values``."""
        return grid_states(self.base, self.dims, self.xs, self.ys)


def grid_states(base: np.ndarray, dims: tuple[int, int], xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    states = np.repeat(np.asarray(base, dtype=np.float32)[None], len(xs) * len(ys), axis=0)
    gx, gy = np.meshgrid(xs, ys)  # (ny, nx) each
    states[:, dims[0]], states[:, dims[1]] = gx.ravel(), gy.ravel()
    return states


def danger_in_batches(agent: Any, states: np.ndarray, batch_size: int = BATCH_SIZE) -> np.ndarray:
    """``agent.danger`` over (n, obs_dim) states, ``batch_size`` at a time -> (n,) float32."""
    out = np.empty(len(states), dtype=np.float32)
    for start in range(0, len(states), batch_size):
        out[start : start + batch_size] = agent.danger(states[start : start + batch_size])
    return out


def danger_grid(agent: Any, dims: tuple[int, int], base: np.ndarray, bounds: np.ndarray, resolution: int) -> DangerGrid:
    """D on a ``resolution`` x ``resolution`` grid over dims (i, j), the other dimensions at ``base``.

    bounds: (obs_dim, 2) low and high per dimension.
    """
    (x_low, x_high), (y_low, y_high) = bounds[dims[0]], bounds[dims[1]]
    xs = np.linspace(float(x_low), float(x_high), resolution).astype(np.float32)
    ys = np.linspace(float(y_low), float(y_high), resolution).astype(np.float32)
    base = np.asarray(base, dtype=np.float32)
    values = danger_in_batches(agent, grid_states(base, dims, xs, ys)).reshape(len(ys), len(xs))
    return DangerGrid(dims=dims, xs=xs, ys=ys, base=base.copy(), values=values)


def visited_states(agent: Any) -> tuple[np.ndarray, np.ndarray]:
    """The states the danger model was trained on and their labels: (n, obs_dim), (n,).

    Dangerous states come first, then safe ones (label 0).
    """
    return agent.danger_memory.labelled()


def grid_bounds(agent: Any, padding: float = 0.1) -> np.ndarray:
    """(obs_dim, 2) low and high per dimension for the grids.

    The observation space's bounds where they are finite; elsewhere the range of the visited states,
    widened by ``padding`` of that range on each side so the map shows where it extrapolates; [-1, 1]
    when nothing was visited.
    """
    space = agent.observation_space
    # flattened, as the models see a multi-dimensional observation
    low = np.asarray(space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(space.high, dtype=np.float64).reshape(-1)
    bounds = np.stack([low, high], axis=1)
    states, _ = visited_states(agent)
    for i in range(len(bounds)):
        if np.all(np.abs(bounds[i]) < UNBOUNDED):
            continue
        if len(states):
            lo, hi = float(states[:, i].min()), float(states[:, i].max())
            span = hi - lo if hi > lo else max(abs(lo), 1.0)
            lo, hi = lo - padding * span, hi + padding * span
        else:
            lo, hi = -1.0, 1.0
        bounds[i] = (lo if low[i] <= -UNBOUNDED else low[i], hi if high[i] >= UNBOUNDED else high[i])
    return bounds


def slice_state(agent: Any, where: str | Sequence[float] | None) -> np.ndarray:
    """The state the dimensions not on a grid are held at, (obs_dim,) float32.

    where: None or "zero" for the origin, "mean" for the mean of the visited states, or one value per
    dimension (observation units).
    """
    obs_dim = agent.obs_dim
    if where is None or (isinstance(where, str) and where == "zero"):
        return np.zeros(obs_dim, dtype=np.float32)
    if isinstance(where, str):
        if where != "mean":
            raise ValueError(f"slice must be 'zero', 'mean' or {obs_dim} numbers, got {where!r}")
        states, _ = visited_states(agent)
        if not len(states):
            raise ValueError("slice 'mean' needs visited states, but this agent's danger memory is empty")
        return states.mean(axis=0).astype(np.float32)
    values = np.asarray(where, dtype=np.float64)
    if values.shape != (obs_dim,) or not np.isfinite(values).all():
        raise ValueError(
            f"slice must be 'zero', 'mean' or {obs_dim} finite numbers (one per state dimension), got {list(where)}"
        )
    return values.astype(np.float32)


def check_dims(
    dims: Sequence[int], obs_dim: int, what: str, minimum: int = 1, exactly: int | None = None
) -> tuple[int, ...]:
    """Distinct dimensions in [0, obs_dim), ``exactly`` of them or at least ``minimum``, else a ValueError
    that says what is accepted."""
    dims = tuple(dims)
    if exactly is not None and len(dims) != exactly:
        raise ValueError(f"{what} must be exactly {exactly} state dimensions, got {len(dims)}: {list(dims)}")
    if len(dims) < minimum:
        raise ValueError(f"{what} needs at least {minimum} state dimensions, got {list(dims)}")
    bad = [d for d in dims if not 0 <= int(d) < obs_dim]
    if bad:
        raise ValueError(
            f"{what} {list(dims)}: dimension {bad[0]} is out of range; this env has dimensions 0..{obs_dim - 1}"
        )
    dims = tuple(int(d) for d in dims)
    twice = next((d for i, d in enumerate(dims) if d in dims[:i]), None)
    if twice is not None:
        raise ValueError(f"{what} {list(dims)} names dimension {twice} twice; give each dimension once")
    return dims


MAX_VALUES = 12
"""Panels per varied dimension at most, so a figure stays readable."""


def check_values(values: Sequence[float]) -> tuple[float, ...]:
    """1 to MAX_VALUES finite numbers, else a ValueError that says what is accepted."""
    try:
        numbers = tuple(float(v) for v in values)
    except (TypeError, ValueError) as error:
        raise ValueError(f"values must be numbers, got {list(values)!r}") from error
    if not 1 <= len(numbers) <= MAX_VALUES:
        raise ValueError(f"values must be 1 to {MAX_VALUES} numbers (one panel each), got {len(numbers)}")
    if not all(np.isfinite(numbers)):
        raise ValueError(f"values must be finite numbers, got {list(numbers)}")
    return numbers


def check_resolution(resolution: int) -> int:
    if not isinstance(resolution, int | np.integer) or not 2 <= resolution <= 2000:
        raise ValueError(f"resolution must be an integer from 2 to 2000 (grid points per axis), got {resolution!r}")
    return int(resolution)
