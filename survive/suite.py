"""CartPole off its exact settings: variants registered with Gymnasium, to check defaults were not tuned to one env.

Importing this module registers them; ``gymnasium.make("survive.suite:survive/CartPoleLongPole-v1")``
imports it first, so the ids work in fresh worker processes too. Physics that CartPole-v1 fixes are
changed on the env; its failure rule (|x| > 2.4, |angle| > 12 degrees) is kept, so solved still means
surviving the time limit, and each variant's reward threshold is 95% of its limit, as CartPole-v1's.

| id | what differs from CartPole-v1 |
|---|---|
| ``survive/CartPoleLongPole-v1`` | a pole twice as long (half-length 1 m) and twice as heavy (0.2 kg) |
| ``survive/CartPoleHeavyCart-v1`` | a cart of 3 kg instead of 1 (the same 10 N push moves it a third as much) |
| ``survive/CartPoleCoarse-v1`` | a control step of 0.04 s instead of 0.02 (each action lasts twice as long) |
| ``survive/CartPole1000-v1`` | a time limit of 1,000 steps instead of 500 (threshold 950) |
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

PHYSICS = ("gravity", "masscart", "masspole", "length", "force_mag", "tau")


def cartpole(render_mode: str | None = None, **physics: Any) -> CartPoleEnv:
    """A CartPoleEnv with some of its physical constants (``PHYSICS``) changed."""
    unknown = sorted(set(physics) - set(PHYSICS))
    if unknown:
        raise ValueError(f"unknown CartPole constants {unknown}; known: {', '.join(PHYSICS)}")
    env = CartPoleEnv(render_mode=render_mode)
    for name, value in physics.items():
        setattr(env, name, float(value))
    env.total_mass = env.masspole + env.masscart  # derived constants, recomputed as CartPoleEnv does
    env.polemass_length = env.masspole * env.length
    return env


VARIANTS: dict[str, dict[str, Any]] = {
    "survive/CartPoleLongPole-v1": dict(kwargs=dict(length=1.0, masspole=0.2)),
    "survive/CartPoleHeavyCart-v1": dict(kwargs=dict(masscart=3.0)),
    "survive/CartPoleCoarse-v1": dict(kwargs=dict(tau=0.04)),
    "survive/CartPole1000-v1": dict(max_episode_steps=1000, reward_threshold=950.0),
}

for _id, _spec in VARIANTS.items():
    if _id not in gym.registry:
        gym.register(
            _id,
            entry_point="survive.suite:cartpole",
            max_episode_steps=_spec.get("max_episode_steps", 500),
            reward_threshold=_spec.get("reward_threshold", 475.0),
            kwargs=_spec.get("kwargs", {}),
        )
