"""The suite's bodies as their simulators know them: the physical state an observation holds, one step of
the env's own physics from it, and the env's termination rule as margins.

A :class:`Body` wraps the env's unwrapped instance, so the step is the env's own (``do_simulation`` and
``_get_obs`` for MuJoCo, ``step`` for CartPole) with the env's own constants, kwargs included. Margins
make the rule graded without changing it: one column per condition the rule checks, 1 at the env's rest
pose, 0 at the bound where the rule fires, negative past it; the episode terminates where any is negative.

Which observations hold the state (the simulator can only be set from what the agent sees):

- CartPole-v1 and :mod:`survive.suite`'s: (x, x', theta, theta'), the state itself;
- InvertedPendulum-v5: qpos and qvel, the state itself;
- InvertedDoublePendulum-v5: x, the sines and cosines of the two angles (decoded by atan2), qvel clipped to
  +/-10 and a constraint force: exact while no velocity sits at the clip;
- Hopper-v5: qpos but x (set to 0: nothing depends on it) and qvel clipped to +/-10: exact while no
  velocity sits at the clip (none of 767 random states does);
- Walker2d-v5, the same form as Hopper's, is refused: 86% of random states have a velocity at the clip,
  so its observation does not hold the state.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

VELOCITY_CLIP = 10.0
"""Gymnasium's MuJoCo locomotion and double-pendulum observations clip qvel to +/- this."""


class Body:
    """One env's physics and rule, set from and read back as observations (float64 arrays)."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.obs_dim = int(np.prod(env.observation_space.shape))
        self.inexact = 0
        """How many observations were decoded with a velocity at the clip (the state set is then not the env's)."""

    def step(self, observation: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The observation after ``action`` (the env's units) from the state ``observation`` (obs_dim,) holds."""
        self.set(observation)
        return self.advance(action)

    def rollout(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(batch, obs_dim), (batch, horizon, *action_shape) env actions -> (horizon, batch, obs_dim): each
        row set once from its observation and stepped through its actions."""
        batch, horizon = actions.shape[:2]
        visited = np.empty((horizon, batch, self.obs_dim))
        for row in range(batch):
            self.set(observations[row])
            for t in range(horizon):
                visited[t, row] = self.advance(actions[row, t])
        return visited

    def set(self, observation: np.ndarray) -> None:
        """Put the simulator in the state ``observation`` holds."""
        raise NotImplementedError

    def advance(self, action: np.ndarray) -> np.ndarray:
        """One env step from the simulator's current state: -> the observation after it."""
        raise NotImplementedError

    def margins(self, observations: np.ndarray) -> np.ndarray:
        """(n, obs_dim) -> (n, conditions): 1 at rest, 0 where the rule fires, negative past it."""
        raise NotImplementedError

    def terminated(self, observations: np.ndarray) -> np.ndarray:
        """The env's rule: (n, obs_dim) -> (n,) bool (a non-finite observation terminates, as in the envs)."""
        margins = self.margins(observations)
        return (margins < 0).any(axis=1) | ~np.isfinite(observations).all(axis=1)


class CartPoleBody(Body):
    """CartPoleEnv and its :mod:`survive.suite` variants: the state is the observation."""

    def set(self, observation: np.ndarray) -> None:
        self.env.state = np.asarray(observation, np.float64).copy()

    def advance(self, action: np.ndarray) -> np.ndarray:
        self.env.steps_beyond_terminated = None  # stepping on past a failure is what a model is asked to do
        observation = self.env.step(int(np.asarray(action).reshape(-1)[0]))[0]
        return np.asarray(observation, np.float64)

    def margins(self, observations: np.ndarray) -> np.ndarray:
        x, theta = observations[:, 0], observations[:, 2]
        limit_x, limit_theta = self.env.x_threshold, self.env.theta_threshold_radians
        return np.stack([(limit_x - np.abs(x)) / limit_x, (limit_theta - np.abs(theta)) / limit_theta], axis=1)


class MujocoBody(Body):
    """A MuJoCo env: set qpos and qvel, then the env's ``do_simulation`` and ``_get_obs``."""

    velocities: slice | None = None
    """Where the observation's clipped velocities lie (None: not clipped)."""

    def qpos_qvel(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def set(self, observation: np.ndarray) -> None:
        observation = np.asarray(observation, np.float64)
        if self.velocities is not None and np.any(np.abs(observation[self.velocities]) >= VELOCITY_CLIP):
            self.inexact += 1
        qpos, qvel = self.qpos_qvel(observation)
        data = self.env.data
        data.qpos[:], data.qvel[:] = qpos, qvel
        if self.env.model.na:
            data.act[:] = 0.0

    def advance(self, action: np.ndarray) -> np.ndarray:
        self.env.do_simulation(np.asarray(action, np.float64).reshape(-1), self.env.frame_skip)
        return np.asarray(self.env._get_obs(), np.float64)


class InvertedPendulumBody(MujocoBody):
    def qpos_qvel(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return observation[:2], observation[2:4]

    def margins(self, observations: np.ndarray) -> np.ndarray:
        return ((0.2 - np.abs(observations[:, 1])) / 0.2)[:, None]  # the env's |angle| <= 0.2


TIP_LINKS = 0.6
"""InvertedDoublePendulum-v5's two links: the tip stands at 0.6 cos(a1) + 0.6 cos(a1 + a2) above the cart
(checked against MuJoCo's ``site_xpos`` in the tests)."""


class InvertedDoublePendulumBody(MujocoBody):
    velocities = slice(5, 8)
    FAILS_AT = 1.0  # the env terminates once the tip is at or below this height
    UPRIGHT = 2 * TIP_LINKS

    def qpos_qvel(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        angles = np.arctan2(observation[1:3], observation[3:5])
        return np.concatenate([observation[:1], angles]), observation[5:8]

    def tip_height(self, observations: np.ndarray) -> np.ndarray:
        """(n, obs_dim) -> (n,): the second link's tip above the cart, from the angles' sines and cosines."""
        sin1, sin2, cos1, cos2 = (observations[:, i] for i in (1, 2, 3, 4))
        return TIP_LINKS * cos1 + TIP_LINKS * (cos1 * cos2 - sin1 * sin2)

    def margins(self, observations: np.ndarray) -> np.ndarray:
        # the rule fires at y <= 1: a height of exactly 1 is past it, so the margin is shifted by a hair
        y = self.tip_height(observations)
        return ((y - self.FAILS_AT) / (self.UPRIGHT - self.FAILS_AT) - 1e-12)[:, None]


class HopperBody(MujocoBody):
    velocities = slice(5, 11)

    def qpos_qvel(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([[0.0], observation[:5]]), observation[5:11]

    def margins(self, observations: np.ndarray) -> np.ndarray:
        env = self.env
        (z_low, z_high), (a_low, a_high) = env._healthy_z_range, env._healthy_angle_range
        s_low, s_high = env._healthy_state_range
        z, angle, rest = observations[:, 0], observations[:, 1], observations[:, 1:]
        rest_z, rest_angle = env.init_qpos[1], env.init_qpos[2]
        columns = [
            _between(z, z_low, z_high, rest_z),
            _between(angle, a_low, a_high, rest_angle),
            _between(rest, s_low, s_high, 0.0).min(axis=1),
        ]
        return np.stack(columns, axis=1)


def _between(values: np.ndarray, low: float, high: float, rest: float) -> np.ndarray:
    """How far inside (low, high) each value is, as a fraction of the rest value's distance to that bound."""
    below = (values - low) / (rest - low) if np.isfinite(low) else np.full_like(values, np.inf)
    above = (high - values) / (high - rest) if np.isfinite(high) else np.full_like(values, np.inf)
    return np.minimum(below, above)


BODIES: dict[str, type[Body]] = {
    "CartPoleEnv": CartPoleBody,
    "InvertedPendulumEnv": InvertedPendulumBody,
    "InvertedDoublePendulumEnv": InvertedDoublePendulumBody,
    "HopperEnv": HopperBody,
}
"""The bodies whose observation holds the state, by the class name of the env's unwrapped instance."""

UNDECODABLE = {
    "Walker2dEnv": "its observation clips joint velocities to +/-10, and 86% of random states sit at the clip, "
    "so the simulator cannot be set to the state the agent saw",
}


def body_of(env_id: str, **kwargs: Any) -> Body:
    """The :class:`Body` of ``gym.make(env_id, **kwargs)``, or a ValueError that says which envs it can be."""
    env = gym.make(env_id, **kwargs).unwrapped
    name = type(env).__name__
    if name in UNDECODABLE:
        raise ValueError(f"{env_id} cannot be simulated from its observations: {UNDECODABLE[name]}")
    if name not in BODIES:
        raise ValueError(
            f"{env_id} ({name}) has no simulator here; the envs whose observations hold their state are "
            "CartPole-v1 (and survive.suite's variants), InvertedPendulum-v5, InvertedDoublePendulum-v5 and Hopper-v5"
        )
    if getattr(env, "_exclude_current_positions_from_observation", True) is False:
        raise ValueError(f"{env_id}: only the default observation (x excluded) is decoded")
    return BODIES[name](env)
