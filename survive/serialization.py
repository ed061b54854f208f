"""Saving and loading agents as data: safetensors for tensors, JSON for everything else. No pickle.

An agent folder holds:
- ``agent.json``: format name and version, package versions, env id, spaces, config, counters and
  the NumPy generators' states;
- ``weights.safetensors``: the models' state dicts (normalizer statistics included);
- ``memory.safetensors``: replay buffer, danger memory, optimizer moments and the torch generator (with
  ``amortized``, also the planner's decisions and the policy's generator),
  so that learning continues from the same memories, optimizer state and generators (and two loads of
  one save continue identically). An episode in progress is not saved: learning after a load starts a
  new one, and a wrapped memory is stored oldest-first, so minibatches differ from an unsaved run's.

Loading builds the agent from the config, then loads each state dict strictly.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from survive.config import SurviveConfig
from survive.envs import file_env_id, make_env, untrusted_module_message
from survive.state_dicts import prefixed, unprefixed
from survive.version import installed_version

FORMAT = "survive-agent"
FORMAT_VERSION = 3  # 2: danger memory groups named dangerous/safe, predict generator saved; 3: Box actions, dtypes
READABLE_VERSIONS = (2, 3)  # version 2 differs only in what it cannot hold (Discrete actions, float32 observations)
AGENT_JSON, WEIGHTS, MEMORY = "agent.json", "weights.safetensors", "memory.safetensors"
FILES = {"weights": WEIGHTS, "memory": MEMORY}
"""The agent's tensor groups (:meth:`survive.Survive.state_dict`) and the file each is written to."""


class AgentFileError(ValueError):
    """A saved agent's file is missing, damaged, of another format or of an unsupported version."""


def save_agent(agent: Any, folder: Path) -> Path:
    """Write ``agent`` (its :meth:`~survive.Survive.state_dict`) into ``folder``, created if needed."""
    from safetensors.torch import save

    folder.mkdir(parents=True, exist_ok=True)
    tensors, state = agent.state_dict()
    for group, file in FILES.items():
        # the bytes save_file would write, written as any file is, so that its mode follows the umask
        # (save_file's are 0600 whatever the umask)
        _write(folder / file, save({k: v.contiguous() for k, v in tensors[group].items()}))
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "survive_version": installed_version(),
        "torch_version": torch.__version__,
        "gymnasium_version": gym.__version__,
        "env_id": agent.env_id,
        "observation_space": _box_to_json(agent.observation_space),
        "action_space": _space_to_json(agent.action_space),
        "config": agent.config.to_dict(),
        **state,
    }
    _write(folder / AGENT_JSON, (json.dumps(meta, indent=2) + "\n").encode())
    return folder


def _write(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all (an interrupted save leaves the previous file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def agent_state(agent: Any) -> tuple[dict[str, dict[str, torch.Tensor]], dict[str, Any]]:
    """:meth:`survive.Survive.state_dict`: the tensors by group (:data:`FILES`) and JSON-ready metadata."""
    weights, moments, steps = agent.models.state_dict()
    memory = {
        **prefixed("replay", agent.replay.state_dict()),
        **prefixed("danger_dangerous", agent.danger_memory.dangerous.state_dict()),
        **prefixed("danger_safe", agent.danger_memory.safe.state_dict()),
        **moments,
        "torch_rng": agent.random.torch.get_state(),
    }
    if agent.choices is not None:
        memory.update(prefixed("choices", agent.choices.state_dict()))
        memory["policy_rng"] = agent.random.policy.get_state()
    meta: dict[str, Any] = {
        "seed": agent.seed,
        "num_timesteps": agent.num_timesteps,
        "episodes": agent.episodes,
        "failures": agent.failures,
        "numpy_rng": agent.random.training.bit_generator.state,
        "predict_rng": agent.random.predict.bit_generator.state,
        "optimizer_steps": steps,
    }
    return {"weights": weights, "memory": memory}, meta


def load_agent_state(agent: Any, tensors: dict[str, dict[str, torch.Tensor]], meta: dict[str, Any]) -> None:
    """:meth:`survive.Survive.load_state_dict`: the inverse of :func:`agent_state`, strict."""
    memory = tensors["memory"]
    agent.models.load_state_dict(tensors["weights"], memory, meta["optimizer_steps"])
    agent.replay.load_state_dict(unprefixed(memory, "replay"))
    agent.danger_memory.dangerous.load_state_dict(unprefixed(memory, "danger_dangerous"))
    agent.danger_memory.safe.load_state_dict(unprefixed(memory, "danger_safe"))
    agent.random.torch.set_state(memory["torch_rng"])
    if agent.choices is not None:
        agent.choices.load_state_dict(unprefixed(memory, "choices"))
        agent.random.policy.set_state(memory["policy_rng"])
    agent.random.training.bit_generator.state = meta["numpy_rng"]
    agent.random.predict.bit_generator.state = meta["predict_rng"]
    agent.num_timesteps, agent.episodes, agent.failures = (
        int(meta[k]) for k in ("num_timesteps", "episodes", "failures")
    )


def load_agent(cls: Any, path: Path, env: Any, open_env: bool = True) -> Any:
    """Read an agent folder written by :func:`save_agent` (``path`` may also be its agent.json) to learn in
    ``env`` (an id, a gymnasium.Env or an SB3 VecEnv); without it, one of the saved id is made unless
    ``open_env`` is False."""
    folder = path.parent if path.name == AGENT_JSON else path
    if not folder.is_dir():
        raise AgentFileError(f"{folder}: no saved agent here (expected a folder with {AGENT_JSON})")
    meta = _read_meta(folder / AGENT_JSON)
    try:
        config = SurviveConfig.from_dict(meta["config"])
        spaces = _box_from_json(meta["observation_space"]), _space_from_json(meta["action_space"])
    except (ValueError, TypeError, KeyError) as error:
        raise AgentFileError(f"{folder / AGENT_JSON}: invalid config or spaces: {error!r}") from error
    env_id = meta.get("env_id")
    if env_id is not None and not isinstance(env_id, str):
        raise AgentFileError(f"{folder / AGENT_JSON}: env_id must be a string or null, got {env_id!r}")
    _check_widths(config, folder / WEIGHTS)  # before any network is built
    if env is None and open_env and env_id:
        env = _saved_env(env_id, folder / AGENT_JSON)
    try:
        agent = cls.from_spaces(*spaces, config=config, seed=meta["seed"], env_id=env_id)
    except ValueError as error:  # a memory that cannot fit this machine, spaces the agent cannot take
        raise AgentFileError(f"{folder / AGENT_JSON}: {error}") from error
    if env is not None:
        try:
            agent.set_env(env)
        except ValueError as error:
            raise AgentFileError(f"{folder}: the agent does not fit the given env: {error}") from error
    tensors = {group: _read_tensors(folder / file) for group, file in FILES.items()}
    try:
        agent.load_state_dict(tensors, meta)
    except RuntimeError as error:
        raise AgentFileError(f"{folder / WEIGHTS}: weights do not fit the saved config: {error}") from error
    except (KeyError, ValueError, TypeError) as error:
        raise AgentFileError(f"{folder}: damaged or inconsistent memory or metadata: {error!r}") from error
    return agent


def _saved_env(env_id: str, file: Path) -> gym.Env | None:
    """A new env of the id a file names, or None (the agent can still predict): made only where that needs no
    module imported on the file's word (:func:`survive.envs.file_env_id`), with a warning where it would."""
    made_as = file_env_id(env_id)
    if made_as is None:
        warnings.warn(
            f"{file}: {untrusted_module_message(env_id)}: Survive.load(path, env=...). Loaded without an env.",
            stacklevel=4,
        )
        return None
    try:
        return make_env(made_as)
    except ValueError:  # an env that is not registered or installed here
        return None


def _read_meta(file: Path) -> dict[str, Any]:
    if not file.is_file():
        raise AgentFileError(f"{file}: missing; a saved agent folder holds {AGENT_JSON}, {WEIGHTS} and {MEMORY}")
    try:
        meta = json.loads(file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise AgentFileError(f"{file}: not valid JSON ({error}); the file is damaged or not a survive agent") from error
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise AgentFileError(f'{file}: not a survive agent (expected "format": "{FORMAT}")')
    if meta.get("format_version") not in READABLE_VERSIONS:
        raise AgentFileError(
            f"{file}: format version {meta.get('format_version')!r} is not supported; this survive reads "
            f"versions {', '.join(map(str, READABLE_VERSIONS))}"
        )
    required = (
        "config",
        "observation_space",
        "action_space",
        "seed",
        "num_timesteps",
        "episodes",
        "failures",
        "numpy_rng",
        "predict_rng",
        "optimizer_steps",
    )
    missing = [k for k in required if k not in meta]
    if missing:
        raise AgentFileError(f"{file}: missing fields {missing}")
    for key in ("seed", "num_timesteps", "episodes", "failures"):
        if not isinstance(meta[key], int) or isinstance(meta[key], bool) or meta[key] < 0:
            raise AgentFileError(f"{file}: {key} must be an integer >= 0, got {meta[key]!r}")
    for key in ("config", "observation_space", "action_space", "numpy_rng", "predict_rng", "optimizer_steps"):
        if not isinstance(meta[key], dict):
            raise AgentFileError(
                f"{file}: {key} must be a JSON object, got {type(meta[key]).__name__} {meta[key]!r:.60}"
            )
    return meta


def _check_widths(config: SurviveConfig, weights: Path) -> None:
    """An AgentFileError where a network width of ``config`` cannot be in ``weights``: a layer of width w has
    w biases at least, so no width can pass the numbers the file holds (read from its header only)."""
    from safetensors import SafetensorError, safe_open

    if not weights.is_file():
        return  # said by the read that follows, with the other files
    try:
        with safe_open(str(weights), framework="pt") as tensors:
            held = sum(math.prod(tensors.get_slice(key).get_shape()) for key in tensors.keys())  # noqa: SIM118
    except (SafetensorError, OSError, ValueError):
        return  # a damaged file: said by the read that follows
    for name in ("transition_hidden", "danger_hidden", "reward_hidden", "value_hidden", "amortized_hidden"):
        widths = getattr(config, name)
        if widths and max(widths) > held:
            raise AgentFileError(
                f"{weights.parent / AGENT_JSON}: config {name}={widths} cannot match {weights.name}, which holds "
                f"{held:,} numbers in all; the file was edited or is of another agent"
            )


def _read_tensors(file: Path) -> dict[str, torch.Tensor]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    if not file.is_file():
        raise AgentFileError(f"{file}: missing; a saved agent folder holds {AGENT_JSON}, {WEIGHTS} and {MEMORY}")
    try:
        return load_file(str(file))  # parses a JSON header and raw bytes: nothing in the file is executed
    except (SafetensorError, OSError, ValueError) as error:
        raise AgentFileError(
            f"{file}: not a valid safetensors file ({error}); it is truncated, damaged or of another format "
            "(survive never reads pickle)"
        ) from error


def _space_to_json(space: gym.Space) -> dict[str, Any]:
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    return _box_to_json(space)  # type: ignore[arg-type]  # the agent accepts only Discrete or Box


def _space_from_json(data: dict[str, Any]) -> gym.Space:
    if data["type"] == "Discrete":
        return gym.spaces.Discrete(int(data["n"]), start=int(data.get("start", 0)))
    if data["type"] == "Box":
        return _box_from_json(data)
    raise ValueError(f"unknown space type {data['type']!r}")


def _box_to_json(space: gym.spaces.Box) -> dict[str, Any]:
    integer = np.issubdtype(space.dtype, np.integer)

    # integer bounds as exact JSON integers; float ones with unbounded sides as null (JSON has no infinity)
    def bound(values: np.ndarray) -> list[Any]:
        if integer:
            return [int(v) for v in values.reshape(-1)]
        return [float(v) if math.isfinite(v) else None for v in values.reshape(-1).astype(np.float64)]

    return {
        "type": "Box",
        "shape": list(space.shape),
        "dtype": np.dtype(space.dtype).name,
        "low": bound(space.low),
        "high": bound(space.high),
    }


def _box_from_json(data: dict[str, Any]) -> gym.spaces.Box:
    dtype = np.dtype(data.get("dtype", "float32"))  # version 2 saved float32 boxes only
    shape = data["shape"]
    if np.issubdtype(dtype, np.integer) or dtype == np.bool_:
        low, high = (np.array(data[side], dtype=dtype).reshape(shape) for side in ("low", "high"))
    else:
        low, high = (
            np.array([sign * np.inf if v is None else v for v in data[side]], dtype=np.float64).reshape(shape)
            for side, sign in (("low", -1), ("high", 1))
        )
    return gym.spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)
