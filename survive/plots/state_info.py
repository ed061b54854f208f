"""What the state dimensions of known envs are called, for axis labels. Display metadata only.

The agent never reads this table: Survive learns from raw observations of any env. The plots use it to
name axes, to pick the paper's default panels and to find the env's termination boundaries.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any


@dataclasses.dataclass(frozen=True)
class Dimension:
    """One state dimension as a plot shows it.

    Fields:
        name: what the value is, e.g. "pole angle".
        unit: the unit shown on the axis, e.g. "deg" (empty when unitless or unknown).
        scale: observation value * scale = shown value (180/pi shows radians in degrees).
        bound_attr: attribute of ``env.unwrapped`` holding the termination threshold of this dimension
            (|value| > threshold ends the episode), or None when the env has no such bound.
    """

    name: str
    unit: str = ""
    scale: float = 1.0
    bound_attr: str | None = None

    @property
    def label(self) -> str:
        return f"{self.name} ({self.unit})" if self.unit else self.name


@dataclasses.dataclass(frozen=True)
class StateInfo:
    """Names of an env's state dimensions and actions, and the paper's default panels for it.

    Fields:
        dims: one Dimension per observation dimension.
        actions: a short name per discrete action.
        surface_axes: the two dimensions of the 3-D figure's surfaces (position x angle for CartPole).
    """

    dims: tuple[Dimension, ...]
    actions: tuple[str, ...] = ()
    surface_axes: tuple[int, int] = (0, 1)

    def action_name(self, action: int) -> str:
        return self.actions[action] if action < len(self.actions) else f"action {action}"


DEGREES = 180.0 / math.pi

KNOWN_ENVS: dict[str, StateInfo] = {
    "CartPole-v1": StateInfo(
        dims=(
            Dimension("cart position", "m", bound_attr="x_threshold"),
            Dimension("cart velocity", "m/s"),
            Dimension("pole angle", "deg", DEGREES, bound_attr="theta_threshold_radians"),
            Dimension("pole angular velocity", "rad/s"),
        ),
        actions=("push left", "push right"),
        surface_axes=(0, 2),
    ),
    "Acrobot-v1": StateInfo(
        dims=(
            Dimension("cos θ1"),
            Dimension("sin θ1"),
            Dimension("cos θ2"),
            Dimension("sin θ2"),
            Dimension("θ1 angular velocity", "rad/s"),
            Dimension("θ2 angular velocity", "rad/s"),
        ),
        actions=("torque -1", "torque 0", "torque +1"),
        surface_axes=(4, 5),
    ),
    "MountainCar-v0": StateInfo(
        dims=(Dimension("car position"), Dimension("car velocity")),
        actions=("push left", "no push", "push right"),
    ),
}
KNOWN_ENVS["CartPole-v0"] = KNOWN_ENVS["CartPole-v1"]


def state_info(env_id: str | None, obs_dim: int) -> StateInfo:
    """The table's entry for ``env_id``, or ``s0 .. s{obs_dim-1}`` when the env is unknown."""
    known = KNOWN_ENVS.get(env_id or "")
    if known is not None and len(known.dims) == obs_dim:
        return known
    return StateInfo(dims=tuple(Dimension(f"s{i}") for i in range(obs_dim)))


def termination_bounds(info: StateInfo, env: Any) -> dict[int, float]:
    """dimension -> threshold t such that |state[dim]| > t terminates, read from the env itself.

    Only dimensions whose table entry names an attribute that ``env.unwrapped`` really has are returned,
    so the boundaries drawn are always the env's own (12 degrees for Gymnasium's CartPole-v1).
    """
    if env is None:
        return {}
    unwrapped = getattr(env, "unwrapped", env)
    bounds = {}
    for i, dim in enumerate(info.dims):
        value = getattr(unwrapped, dim.bound_attr, None) if dim.bound_attr else None
        if isinstance(value, int | float) and math.isfinite(value):
            bounds[i] = float(value)
    return bounds
