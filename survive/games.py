"""The games the paper names, made by their id wherever the packages of the ``games`` extra are installed.

Importing this module registers, with Gymnasium, the envs of each installed game package that does not
register them on its own under Gymnasium 1.x, and imports those that do; a package that is not
installed is skipped (:func:`installed` says which are). ``gymnasium.make("survive.games:FlappyBird-v0")``
imports it first, so the ids work in fresh worker processes too, as ``survive.suite``'s do.

- MinAtar's Breakout (the paper's Pong, in small), ``MinAtar/Breakout-v1``: the default failure (the
  ball passing the paddle terminates the episode);
- Flappy Bird, ``FlappyBird-v0`` (``use_lidar=False`` for 12 features instead of 180 lidar rays): the
  default (a crash terminates it, reward -1);
- highway-env, ``highway-fast-v0``: ``failure="info:crashed"`` (a collision; the env itself cuts an
  episode at 30 steps);
- Pong from RAM, ``ALE/Pong-v5`` with ``obs_type="ram"``: ``failure="terminated_with_penalty"`` and
  ``failure_event="negative_reward"`` (each point conceded; a game lost ends with one);
- ALE's Breakout, ``ALE/Breakout-v5``: ``failure_event="life_lost"`` (``info["lives"]``).

MinAtar's Gymnasium envs give no ``info["lives"]``; its Freeway ends on a timer, not a failure, and
ALE's Pong ends when either side reaches 21, won or lost: Survive warns about both
(:mod:`survive.failure`).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

import gymnasium as gym

PACKAGES = {
    "minatar": "minatar",
    "flappy-bird-gymnasium": "flappy_bird_gymnasium",
    "highway-env": "highway_env",
    "ale-py": "ale_py",
}
"""The ``games`` extra's packages (PyPI name -> module)."""


ID_PREFIXES = {
    "MinAtar/": "minatar",
    "FlappyBird": "flappy-bird-gymnasium",
    "highway": "highway-env",
    "merge-": "highway-env",
    "roundabout-": "highway-env",
    "intersection-": "highway-env",
    "parking-": "highway-env",
    "racetrack-": "highway-env",
    "ALE/": "ale-py",
}
"""How the game packages' env ids begin (id prefix -> PyPI name), so that an id is known for a game's even
where its package is not installed."""


def package_of(env_id: str) -> str | None:
    """The ``games`` extra's package that registers ``env_id`` (``"FlappyBird-v0"`` -> flappy-bird-gymnasium),
    or None for an id that is none of theirs."""
    return next((package for prefix, package in ID_PREFIXES.items() if env_id.startswith(prefix)), None)


def _import(module: str) -> Any | None:
    try:
        return importlib.import_module(module)
    except ImportError:
        return None


def installed() -> dict[str, bool]:
    """Which of the game packages are installed here (PyPI name -> bool)."""
    return {name: importlib.util.find_spec(module) is not None for name, module in PACKAGES.items()}


def register() -> None:
    """Make every installed game package's envs known to Gymnasium (idempotent)."""
    if _import("minatar") is not None and "MinAtar/Breakout-v1" not in gym.registry:
        # minatar registers through a gymnasium.envs entry point, which Gymnasium 1.x no longer loads
        importlib.import_module("minatar.gym").register_envs()
    for module in ("flappy_bird_gymnasium", "highway_env"):
        _import(module)  # importing them registers their envs
    ale = _import("ale_py")
    if ale is not None:
        gym.register_envs(ale)


register()
