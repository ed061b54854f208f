"""The paper's danger-map figures for any env: contours of D for every pair of state dimensions (figure 6)
and surfaces of D over two dimensions for several values of the others (figure 7)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from survive.plots.figure import pyplot
from survive.plots.grid import (
    DangerGrid,
    check_dims,
    check_resolution,
    check_values,
    danger_grid,
    grid_bounds,
    slice_state,
    visited_states,
)
from survive.plots.state_info import StateInfo, state_info, termination_bounds

CMAP = "viridis"  # lighter = more dangerous, as in the paper
LEVELS = np.linspace(0.0, 1.0, 21)
BOUNDARY_STYLE: dict[str, Any] = {"color": "#d62728", "linestyle": "--", "linewidth": 1.4}
MAX_VISITED = 3000
"""Visited states drawn at most (an even subsample), so overlays stay legible and fast."""


def danger_pairs(
    agent: Any,
    resolution: int = 200,
    slice: str | Sequence[float] | None = None,
    dims: Sequence[int] | None = None,
    bounds: np.ndarray | None = None,
    visited: bool = False,
) -> tuple[Any, list[DangerGrid]]:
    """Figure 6: a contour plot of D for every pair of state dimensions, on one shared colour scale.

    Args:
        agent: a trained Survive (anything with ``danger``, ``observation_space``, ``env_id``, ``danger_memory``).
        resolution: grid points per axis of each panel.
        slice: where the other dimensions are held: None/"zero", "mean" (of the visited states) or one value
            per dimension (observation units).
        dims: the dimensions whose pairs are drawn (default all).
        bounds: (obs_dim, 2) low and high per dimension (default :func:`survive.plots.grid.grid_bounds`).
        visited: overlay the states the danger model was trained on, coloured by their danger label.

    Returns:
        the matplotlib figure and one DangerGrid per panel, in panel order.
    """
    plt = pyplot()
    obs_dim = agent.obs_dim
    resolution = check_resolution(resolution)
    dims = check_dims(range(obs_dim) if dims is None else dims, obs_dim, "dims", minimum=2)
    info, base, bounds, thresholds = _where(agent, slice, bounds)
    pairs = list(itertools.combinations(dims, 2))
    ncols = min(len(pairs), max(2, math.ceil(math.sqrt(1.5 * len(pairs)))))
    nrows = math.ceil(len(pairs) / ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(4.2 * ncols + 1.2, 3.6 * nrows + 0.9), squeeze=False, layout="constrained"
    )
    grids = []
    for ax, pair in zip(axes.flat, pairs):
        grid = danger_grid(agent, pair, base, bounds, resolution)
        grids.append(grid)
        sx, sy = info.dims[pair[0]].scale, info.dims[pair[1]].scale
        contours = ax.contourf(grid.xs * sx, grid.ys * sy, grid.values, levels=LEVELS, cmap=CMAP, vmin=0, vmax=1)
        ax.contour(
            grid.xs * sx, grid.ys * sy, grid.values, levels=[0.25, 0.5, 0.75], colors="white", linewidths=0.6, alpha=0.7
        )
        if visited:
            _scatter_visited(ax, agent, pair, (sx, sy))
        _draw_boundaries(ax, pair, thresholds, info)
        ax.set_xlabel(info.dims[pair[0]].label)
        ax.set_ylabel(info.dims[pair[1]].label)
        ax.set_xlim(grid.xs[0] * sx, grid.xs[-1] * sx)
        ax.set_ylim(grid.ys[0] * sy, grid.ys[-1] * sy)
    for ax in axes.flat[len(pairs) :]:
        ax.set_axis_off()
    fig.colorbar(contours, ax=axes, label="danger D (lighter = more dangerous)", ticks=np.linspace(0, 1, 6))
    fig.suptitle(
        f"Danger map of {agent.env_id or 'the env'}: D over each pair of state dimensions\n"
        f"others held at {_describe_slice(slice, base, info)}",
        fontsize=12,
    )
    _legend(fig, bool(thresholds and any(d in thresholds for d in dims)), visited)
    return fig, grids


def danger_surfaces(
    agent: Any,
    axes: Sequence[int] | None = None,
    values: Sequence[float] = (0, 1, 2, 3, 4),
    vary: Sequence[int] | None = None,
    resolution: int = 60,
    slice: str | Sequence[float] | None = None,
    bounds: np.ndarray | None = None,
    visited: bool = False,
) -> tuple[Any, list[DangerGrid]]:
    """Figure 7: surfaces of D over two dimensions, one panel per value of each other dimension.

    Args:
        agent: a trained Survive.
        axes: the two dimensions of every surface (default: cart position x pole angle for CartPole,
            else dimensions 0 and 1).
        values: the values (observation units) each varied dimension takes, one panel column each.
        vary: the other dimensions that get a row of panels (default all the others). While one is set to
            a value, the rest stay at ``slice``.
        resolution, slice, bounds, visited: as for :func:`danger_pairs`.

    Returns:
        the figure and one DangerGrid per panel, row by row.
    """
    plt = pyplot()
    obs_dim = agent.obs_dim
    resolution = check_resolution(resolution)
    axes, values, vary = surface_panels(agent, axes, values, vary)
    info, base, bounds, thresholds = _where(agent, slice, bounds)
    rows: list[tuple[int | None, float]] = [(d, v) for d in vary for v in values] or [
        (None, 0.0)
    ]  # a 2-D env: one surface
    nrows, ncols = max(1, len(vary)), len(values) if vary else 1
    fig = plt.figure(figsize=(3.3 * ncols + 1.0, 3.3 * nrows + 0.8), layout="constrained")
    sx, sy = info.dims[axes[0]].scale, info.dims[axes[1]].scale
    grids = []
    for k, (dim, value) in enumerate(rows):
        state = base.copy()
        if dim is not None:
            state[dim] = value
        grid = danger_grid(agent, axes, state, bounds, resolution)
        grids.append(grid)
        ax = fig.add_subplot(nrows, ncols, k + 1, projection="3d")
        gx, gy = np.meshgrid(grid.xs * sx, grid.ys * sy)
        count = min(resolution, 80)  # matplotlib draws at most this many facets per axis
        surface = ax.plot_surface(
            gx, gy, grid.values, cmap=CMAP, vmin=0, vmax=1, rcount=count, ccount=count, linewidth=0, antialiased=False
        )
        for d, threshold in thresholds.items():
            _draw_floor_boundary(ax, d, threshold, axes, info, grid)
        if visited:
            _scatter_visited_3d(ax, agent, axes, (sx, sy))
        ax.set_zlim(0, 1)
        ax.set_xlabel(info.dims[axes[0]].label, fontsize=7, labelpad=-2)
        ax.set_ylabel(info.dims[axes[1]].label, fontsize=7, labelpad=-2)
        ax.set_zlabel("D", fontsize=7, labelpad=-4)
        ax.tick_params(labelsize=6, pad=-2)
        ax.view_init(elev=28, azim=-60)
        if dim is not None:
            shown = info.dims[dim]
            # --values are observation units; where the axis shows them scaled (radians as degrees), say both
            given = f"{value:g}" if shown.scale == 1 else f"{value:g} (obs. units) = {value * shown.scale:.3g}"
            ax.set_title(f"{shown.name} = {given} {shown.unit}".rstrip(), fontsize=9)
    fig.colorbar(surface, ax=fig.axes, label="danger D", shrink=0.6, ticks=np.linspace(0, 1, 6))
    held = [d for d in range(obs_dim) if d not in axes]
    fig.suptitle(
        f"Danger map of {agent.env_id or 'the env'}: D over {info.dims[axes[0]].name} x {info.dims[axes[1]].name}"
        + (
            "\neach panel sets one dimension to the value in its title; the others are held at "
            + _describe_slice(slice, base, info, held)
            if held
            else ""
        ),
        fontsize=11,
    )
    _legend(fig, any(d in axes for d in thresholds), visited)
    return fig, grids


def surface_panels(
    agent: Any, axes: Sequence[int] | None, values: Sequence[float], vary: Sequence[int] | None
) -> tuple[tuple[int, int], tuple[float, ...], tuple[int, ...]]:
    """The checked surface axes, values and varied dimensions of :func:`danger_surfaces`, defaults filled in.

    Raises a ValueError that names what is wrong and what is accepted.
    """
    obs_dim = agent.obs_dim
    first, second = check_dims(
        state_info(agent.env_id, obs_dim).surface_axes if axes is None else axes, obs_dim, "axes", exactly=2
    )
    axes = (first, second)
    others = [d for d in range(obs_dim) if d not in axes]
    vary = check_dims(others if vary is None else vary, obs_dim, "vary") if others else ()
    if set(vary) & set(axes):
        raise ValueError(f"vary {list(vary)} must not contain the surface axes {list(axes)}; they are the grid")
    return axes, check_values(values), vary


def _where(
    agent: Any, slice: str | Sequence[float] | None, bounds: np.ndarray | None
) -> tuple[StateInfo, np.ndarray, np.ndarray, dict[int, float]]:
    """What both figures draw on: the env's dimensions, the (obs_dim,) state the undrawn dimensions are held at,
    the (obs_dim, 2) grid bounds (checked when given) and the termination thresholds read from the env."""
    info = state_info(agent.env_id, agent.obs_dim)
    base = slice_state(agent, slice)
    bounds = grid_bounds(agent) if bounds is None else _check_bounds(bounds, agent.obs_dim)
    return info, base, bounds, termination_bounds(info, getattr(agent, "env", None))


def _check_bounds(bounds: np.ndarray, obs_dim: int) -> np.ndarray:
    bounds = np.asarray(bounds, dtype=np.float64)
    if bounds.shape != (obs_dim, 2) or not np.isfinite(bounds).all() or np.any(bounds[:, 0] >= bounds[:, 1]):
        raise ValueError(
            f"bounds must be ({obs_dim}, 2) finite (low, high) pairs with low < high, got {bounds.tolist()}"
        )
    return bounds


def _describe_slice(where: Any, base: np.ndarray, info: StateInfo, dims: Sequence[int] | None = None) -> str:
    dims = range(len(base)) if dims is None else dims
    if where is None or (isinstance(where, str) and where == "zero"):
        return "0"
    prefix = "the mean of the visited states: " if isinstance(where, str) else ""
    parts = [
        f"{info.dims[d].name} {base[d] * info.dims[d].scale:.3g}{' ' + info.dims[d].unit if info.dims[d].unit else ''}"
        for d in dims
    ]
    return prefix + ", ".join(parts)


def _draw_boundaries(ax: Any, pair: tuple[int, int], thresholds: dict[int, float], info: StateInfo) -> None:
    for axis, d in zip(("x", "y"), pair):
        if d not in thresholds:
            continue
        for sign in (-1, 1):
            value = sign * thresholds[d] * info.dims[d].scale
            (ax.axvline if axis == "x" else ax.axhline)(value, **BOUNDARY_STYLE)


def _draw_floor_boundary(
    ax: Any, d: int, threshold: float, axes: tuple[int, int], info: StateInfo, grid: DangerGrid
) -> None:
    """The termination boundary |s_d| = threshold as lines on the surface plot's floor (D = 0)."""
    if d not in axes:
        return
    sx, sy = info.dims[axes[0]].scale, info.dims[axes[1]].scale
    for sign in (-1, 1):
        if d == axes[0]:
            x = sign * threshold * sx
            ax.plot([x, x], [grid.ys[0] * sy, grid.ys[-1] * sy], [0, 0], zorder=5, **BOUNDARY_STYLE)
        else:
            y = sign * threshold * sy
            ax.plot([grid.xs[0] * sx, grid.xs[-1] * sx], [y, y], [0, 0], zorder=5, **BOUNDARY_STYLE)


def _subsampled_visits(agent: Any) -> tuple[np.ndarray, np.ndarray]:
    states, labels = visited_states(agent)
    if len(states) > MAX_VISITED:
        keep = np.linspace(0, len(states) - 1, MAX_VISITED).astype(int)
        states, labels = states[keep], labels[keep]
    return states, labels


def _scatter_visited(ax: Any, agent: Any, pair: tuple[int, int], scale: tuple[float, float]) -> None:
    states, labels = _subsampled_visits(agent)
    ax.scatter(
        states[:, pair[0]] * scale[0],
        states[:, pair[1]] * scale[1],
        c=labels,
        cmap=CMAP,
        vmin=0,
        vmax=1,
        s=9,
        edgecolors="black",
        linewidths=0.3,
        zorder=4,
    )


def _scatter_visited_3d(ax: Any, agent: Any, axes: tuple[int, int], scale: tuple[float, float]) -> None:
    states, labels = _subsampled_visits(agent)
    ax.scatter(
        states[:, axes[0]] * scale[0],
        states[:, axes[1]] * scale[1],
        labels,
        c=labels,
        cmap=CMAP,
        vmin=0,
        vmax=1,
        s=4,
        edgecolors="black",
        linewidths=0.2,
        depthshade=False,
    )


def _legend(fig: Any, boundaries: bool, visited: bool) -> None:
    from matplotlib.lines import Line2D

    handles = []
    if boundaries:
        handles.append(Line2D([], [], label="termination boundary (from the env)", **BOUNDARY_STYLE))
    if visited:
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                linestyle="",
                markerfacecolor="#cccccc",
                markeredgecolor="black",
                label="visited in training (projected), fill = its danger label",
            )
        )
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
