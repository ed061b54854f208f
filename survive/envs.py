"""Making and checking environments: Box observations of any shape and dtype, Discrete or bounded Box actions.

Observations are flattened and cast to float32 on the way in (highway-env's (5, 5) kinematics, a
MinAtar grid of bools), so the models always see (obs_dim,) vectors; the agent keeps the space's
shape for plots.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
from typing import Any

import gymnasium as gym
import numpy as np


class ObservationError(ValueError):
    """An observation Survive cannot take: a wrong shape or dtype, or a NaN or infinity."""


def env_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registered spec of an env id, also of ``"module:id"`` (the module imported first, as
    ``gymnasium.make`` does: ``"survive.suite:survive/CartPoleLongPole-v1"``). A bad id, or a module that
    cannot be imported, raises ``gymnasium.error.Error``."""
    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as error:  # one error for every way the id is wrong
            raise gym.error.Error(str(error)) from error
    return gym.spec(name)


def cannot_make(env_id: str, error: Exception) -> str:
    """Why ``env_id`` could not be made: Gymnasium's ``error`` and, for an id Gymnasium does not know, how to
    make it: the ``module:id`` form for the paper's games (``survive.games:FlappyBird-v0``, with the
    ``games`` extra where its package is missing), for the CartPole variants (``survive.suite:...``), and
    for one's own package's envs."""
    message = f"cannot make env {env_id!r}: {error}"
    if ":" in env_id or not isinstance(error, gym.error.UnregisteredEnv):
        return message
    from survive.games import PACKAGES, package_of

    package = package_of(env_id)
    if package is not None:
        install = (
            "" if importlib.util.find_spec(PACKAGES[package]) else f"pip install 'survive[games]' (or {package}), then "
        )
        return f"{message} It is one of the paper's games: {install}make it as 'survive.games:{env_id}'"
    if env_id.startswith("survive/"):
        return f"{message} survive's CartPole variants are made as 'survive.suite:{env_id}'"
    return (
        f"{message} An env registered by a package of your own is made as '<module>:<id>' (the module is "
        "imported first, as gymnasium.make does)"
    )


def known_env(env_id: str) -> gym.envs.registration.EnvSpec:
    """:func:`env_spec`, where an unknown id raises a ValueError that says how to make it (:func:`cannot_make`):
    what the commands check before they run anything."""
    try:
        return env_spec(env_id)
    except gym.error.Error as error:
        raise ValueError(cannot_make(env_id, error)) from error


OWN_PACKAGE = "survive"
"""The one package whose modules an env id read from a file may name (``survive.suite``, ``survive.games``):
importing them runs only this library's code."""


def file_env_id(env_id: str) -> str | None:
    """An env id read from a file (a saved agent, a results folder), as it may be made without importing a
    module on the file's word, or None where it cannot be.

    Gymnasium's ``"module:id"`` form imports ``module`` before making the env, so a file naming
    ``"payload:X-v0"`` would run ``payload.py`` from the path. A plain id, or one whose module is survive's
    own, is returned as it is; another module's id only as its bare id, and only once that id is
    registered (the caller imported the module itself); else None: the caller names the env.
    """
    module, _, name = env_id.rpartition(":")
    if not module or module == OWN_PACKAGE or module.startswith(OWN_PACKAGE + "."):
        return env_id
    return name if name in gym.registry else None


def untrusted_module_message(env_id: str) -> str:
    """Why :func:`file_env_id` made no id of ``env_id``, and what to do instead."""
    module = env_id.rpartition(":")[0]
    return (
        f"the env id {env_id!r} names the module {module!r}, which survive does not import on a file's word "
        "(importing it would run its code); import it yourself first, or name the env"
    )


def make_env(env: str | gym.Env, render_mode: str | None = None, kwargs: dict[str, Any] | None = None) -> gym.Env:
    """An env instance from an id (``"CartPole-v1"``; ``kwargs`` for ``gym.make``, e.g. Flappy Bird's
    ``{"use_lidar": False}``) or the env itself, checked by :func:`check_spaces`."""
    if kwargs and not isinstance(env, str):
        raise ValueError("env_kwargs are for an env made from its id; an env instance was made with its own")
    if isinstance(env, str):
        env_id = env
        # render_mode only when one is wanted: an env whose constructor takes none is made as gym.make(id) makes it
        wanted: dict[str, Any] = {**(kwargs or {}), **({} if render_mode is None else {"render_mode": render_mode})}
        try:
            env = gym.make(env_id, **wanted)
        except gym.error.DependencyNotInstalled as error:
            raise ValueError(f"cannot make env {env_id!r}: {error}{_extra_hint(str(error))}") from error
        except (gym.error.Error, ModuleNotFoundError) as error:  # a "module:id" whose module is not installed
            raise ValueError(cannot_make(env_id, error)) from error
        except TypeError as error:
            if kwargs and not (render_mode is not None and "render_mode" in str(error)):
                raise ValueError(f"cannot make env {env_id!r} with the kwargs {kwargs}: {error}") from error
            if render_mode is None or "render_mode" not in str(error):
                raise
            raise ValueError(
                f"cannot make env {env_id!r} with render_mode={render_mode!r}: its constructor takes no render_mode, "
                "so it cannot render frames"
            ) from error
    elif not isinstance(env, gym.Env):
        hint = (
            " (a vectorized env: Survive learns from Stable-Baselines3's VecEnv, e.g. make_vec_env(id, n_envs=4), "
            "not Gymnasium's vector envs)"
            if hasattr(env, "num_envs")
            else ""
        )
        raise ValueError(f"expected an env id or a gymnasium.Env, got {type(env).__name__}{hint}")
    check_spaces(env.observation_space, env.action_space)
    return env


def is_vec_env(env: Any) -> bool:
    """Whether ``env`` is a Stable-Baselines3 VecEnv (DummyVecEnv, SubprocVecEnv, their wrappers), known by
    its API rather than its class, since SB3 is an optional extra: ``num_envs`` copies stepped together,
    auto-reset, each finished episode's last observation in ``info["terminal_observation"]``."""
    return all(hasattr(env, name) for name in ("num_envs", "step_async", "step_wait", "reset", "seed", "get_attr"))


def make_learning_env(env: Any, kwargs: dict[str, Any] | None = None) -> Any:
    """What :class:`survive.Survive` learns in: :func:`make_env`'s env (an id made with ``kwargs``), or an
    SB3 VecEnv as it is (its spaces checked by :func:`check_spaces`; given kwargs, refused by make_env)."""
    if is_vec_env(env) and not kwargs:
        check_spaces(env.observation_space, env.action_space)
        return env
    return make_env(env, kwargs=kwargs)


def env_kwargs_of(env: Any) -> dict[str, Any]:
    """The keyword arguments an env (or a VecEnv's first copy) was made with beyond its registration's,
    ``gym.make(id, **kwargs)``'s, read from its spec; {} for an env without a spec, and render_mode left out."""
    if is_vec_env(env):
        try:
            spec = env.get_attr("spec", [0])[0]
        except Exception:  # noqa: BLE001 - a VecEnv wrapper that cannot reach its copies' attributes
            return {}
    else:
        spec = getattr(env, "spec", None)
    if spec is None:
        return {}
    registered = gym.registry[spec.id].kwargs if spec.id in gym.registry else {}
    missing = object()
    return {
        key: value
        for key, value in spec.kwargs.items()
        if key != "render_mode" and registered.get(key, missing) != value
    }


def parse_env_kwargs(text: str | None, option: str = "--env-kwargs") -> dict[str, Any]:
    """A command line's env kwargs, a JSON object (``'{"use_lidar": false}'``); {} for None."""
    if text is None:
        return {}
    example = """'{"use_lidar": false}'"""
    try:
        kwargs = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{option} must be a JSON object, e.g. {example}: {error} in {text!r}") from None
    if not isinstance(kwargs, dict):
        raise ValueError(f"{option} must be a JSON object of keyword arguments, e.g. {example}, got {text!r}")
    return kwargs


def env_id_of(env: Any) -> str | None:
    """The registered id of an env or of a VecEnv's first copy; None when it has none."""
    if is_vec_env(env):
        try:
            spec = env.get_attr("spec", [0])[0]
        except Exception:  # noqa: BLE001 - a VecEnv wrapper that cannot reach its copies' attributes
            return None
        return getattr(spec, "id", None)
    return getattr(getattr(env, "spec", None), "id", None)


EXTRAS = {"box2d": "box2d", "mujoco": "mujoco"}
"""Survive's extras that install an env family's dependency, by a word of Gymnasium's missing-dependency message."""


def _extra_hint(message: str) -> str:
    for word, extra in EXTRAS.items():
        if word in message.lower():
            return f" (or install survive's {extra} extra: pip install 'survive[{extra}]')"
    return ""


def check_spaces(observation_space: gym.Space, action_space: gym.Space) -> None:
    """Raise a ValueError that says what is supported unless observations are a Box and actions are
    Discrete or a bounded Box."""
    from survive.actions import action_set

    action_set(action_space)
    if not isinstance(observation_space, gym.spaces.Box) or not observation_space.shape:
        raise ValueError(
            "Survive needs a Box observation space (of any shape and dtype: it is flattened), got "
            f"{observation_space}. Flatten other spaces first, e.g. gymnasium.wrappers.FlattenObservation(env)."
        )


def check_same_spaces(env: Any, observation_space: gym.Space, action_space: gym.Space) -> None:
    """A ValueError that names both unless ``env``'s spaces are these (observations compared by shape)."""
    if env.observation_space.shape != observation_space.shape or env.action_space != action_space:
        raise ValueError(
            f"the env's spaces {env.observation_space}, {env.action_space} do not match the agent's "
            f"{observation_space}, {action_space}"
        )


def flatten_observations(observations: np.ndarray, obs_shape: tuple[int, ...], where: str) -> tuple[np.ndarray, bool]:
    """Observations as a float32 (batch, obs_dim) copy (an env may reuse its observation buffer), and
    whether one observation (of shape ``obs_shape``, or flattened to (obs_dim,)) rather than a batch
    (n, *obs_shape) or (n, obs_dim) was given.

    Any numeric or bool dtype is cast; a wrong shape or a NaN/inf raises an :class:`ObservationError`.
    """
    array = np.asarray(observations)
    shape, flat = tuple(obs_shape), (int(np.prod(obs_shape)),)
    single = array.shape in (shape, flat)  # flattened states are accepted too (the plots make them)
    if not single and array.shape[1:] not in (shape, flat):
        raise ObservationError(
            f"{where}: expected an observation of shape {shape} or a batch (n, {', '.join(map(str, shape))}), "
            f"got shape {array.shape}"
        )
    real = np.issubdtype(array.dtype, np.number) and not np.issubdtype(array.dtype, np.complexfloating)
    if not (real or array.dtype == np.bool_):  # complex numbers would lose their imaginary part
        raise ObservationError(f"{where}: expected real numbers or bools, got an array of dtype {array.dtype}")
    if not single and len(array) == 0:
        raise ObservationError(f"{where}: got an empty batch of shape {array.shape}; give at least one observation")
    batch = np.array(array, dtype=np.float32).reshape(1 if single else len(array), -1)
    if not np.isfinite(batch).all():
        bad = np.argwhere(~np.isfinite(batch))[0]
        raise ObservationError(
            f"{where}: observation contains {batch[tuple(bad)]} at (flattened) index {tuple(int(i) for i in bad)}; "
            "Survive only learns from finite observations"
        )
    return batch, single
