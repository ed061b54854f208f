"""Saving and loading agents as data: safetensors for tensors, JSON for everything else. No pickle.

An agent folder holds:
- ``agent.json``: format name and version, package versions, env id, spaces, config, counters and
  the NumPy generator's state;
- ``weights.safetensors``: the models' state dicts (normalizer statistics included);
- ``memory.safetensors``: replay buffer, danger memory, optimizer moments and the torch generator,
  so that learning continues from the same memories, optimizer state and generators (and two loads of
  one save continue identically). An episode in progress is not saved: learning after a load starts a
  new one, and a wrapped memory is stored oldest-first, so minibatches differ from an unsaved run's.

Loading builds the agent from the config, then loads each state dict strictly.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

FORMAT = "survive-agent"
FORMAT_VERSION = 1
AGENT_JSON, WEIGHTS, MEMORY = "agent.json", "weights.safetensors", "memory.safetensors"


class AgentFileError(ValueError):
    """A saved agent's file is missing, damaged, of another format or of an unsupported version."""


def save_agent(agent: Any, folder: Path) -> Path:
    """Write ``agent`` into ``folder`` (created if needed); returns the folder."""
    from safetensors.torch import save_file

    import survive

    folder.mkdir(parents=True, exist_ok=True)
    weights = _prefixed({"transition": agent.transition.state_dict(), "danger": agent.danger_model.state_dict()})
    memory = _prefixed(
        {
            "replay": agent.replay.state_dict(),
            "danger_head": agent.danger_memory.head.state_dict(),
            "danger_tail": agent.danger_memory.tail.state_dict(),
            "transition_optimizer": _optimizer_tensors(agent.transition_optimizer),
            "danger_optimizer": _optimizer_tensors(agent.danger_optimizer),
        }
    )
    memory["torch_rng"] = agent.torch_rng.get_state()
    save_file({k: v.contiguous() for k, v in weights.items()}, str(folder / WEIGHTS))
    save_file({k: v.contiguous() for k, v in memory.items()}, str(folder / MEMORY))
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "survive_version": survive.__version__,
        "torch_version": torch.__version__,
        "gymnasium_version": gym.__version__,
        "env_id": agent.env_id,
        "observation_space": _box_to_json(agent.observation_space),
        "action_space": {"type": "Discrete", "n": int(agent.action_space.n)},
        "config": agent.config.to_dict(),
        "seed": agent.seed,
        "num_timesteps": agent.num_timesteps,
        "episodes": agent.episodes,
        "failures": agent.failures,
        "numpy_rng": agent.rng.bit_generator.state,
        "optimizer_steps": {
            "transition": _optimizer_step(agent.transition_optimizer),
            "danger": _optimizer_step(agent.danger_optimizer),
        },
    }
    (folder / AGENT_JSON).write_text(json.dumps(meta, indent=2) + "\n")
    return folder


def load_agent(cls: type, path: Path, env: str | gym.Env | None) -> Any:
    """Read an agent folder written by :func:`save_agent` (``path`` may also be its agent.json)."""
    from survive.config import SurviveConfig
    from survive.envs import make_env

    folder = path.parent if path.name == AGENT_JSON else path
    if not folder.is_dir():
        raise AgentFileError(f"{folder}: no saved agent here (expected a folder with {AGENT_JSON})")
    meta = _read_meta(folder / AGENT_JSON)
    try:
        config = SurviveConfig.from_dict(meta["config"])
    except (ValueError, TypeError, KeyError) as error:
        raise AgentFileError(f"{folder / AGENT_JSON}: invalid config: {error}") from error
    if env is None and meta.get("env_id"):
        try:
            env = make_env(meta["env_id"])
        except ValueError:  # an env that is not registered here: the agent can still predict
            env = None
    agent = cls(env, config=config, seed=meta.get("seed"))
    if agent.env is None:
        agent.observation_space = _box_from_json(meta["observation_space"])
        agent.action_space = gym.spaces.Discrete(meta["action_space"]["n"])
        agent.env_id = meta.get("env_id")
        agent._build()
    elif agent.observation_space.shape != tuple(meta["observation_space"]["shape"]) or int(agent.action_space.n) != int(
        meta["action_space"]["n"]
    ):
        raise AgentFileError(
            f"{folder}: the agent was saved for observations {meta['observation_space']['shape']} and "
            f"{meta['action_space']['n']} actions, but the given env has {agent.observation_space.shape} "
            f"and {agent.action_space.n}"
        )
    weights = _read_tensors(folder / WEIGHTS)
    memory = _read_tensors(folder / MEMORY)
    try:
        agent.transition.load_state_dict(_unprefixed(weights, "transition"), strict=True)
        agent.danger_model.load_state_dict(_unprefixed(weights, "danger"), strict=True)
    except RuntimeError as error:
        raise AgentFileError(f"{folder / WEIGHTS}: weights do not fit the saved config: {error}") from error
    try:
        agent.replay.load_state_dict(_unprefixed(memory, "replay"))
        agent.danger_memory.head.load_state_dict(_unprefixed(memory, "danger_head"))
        agent.danger_memory.tail.load_state_dict(_unprefixed(memory, "danger_tail"))
        steps = meta.get("optimizer_steps", {})
        _load_optimizer(
            agent.transition_optimizer, _unprefixed(memory, "transition_optimizer"), steps.get("transition")
        )
        _load_optimizer(agent.danger_optimizer, _unprefixed(memory, "danger_optimizer"), steps.get("danger"))
        agent.torch_rng.set_state(memory["torch_rng"])
        agent.rng.bit_generator.state = meta["numpy_rng"]
    except (KeyError, RuntimeError, ValueError, TypeError) as error:
        raise AgentFileError(f"{folder / MEMORY}: damaged or inconsistent memory: {error!r}") from error
    agent.num_timesteps = int(meta["num_timesteps"])
    agent.episodes, agent.failures = int(meta["episodes"]), int(meta["failures"])
    return agent


def _read_meta(file: Path) -> dict[str, Any]:
    if not file.is_file():
        raise AgentFileError(f"{file}: missing; a saved agent folder holds {AGENT_JSON}, {WEIGHTS} and {MEMORY}")
    try:
        meta = json.loads(file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise AgentFileError(f"{file}: not valid JSON ({error}); the file is damaged or not a survive agent") from error
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise AgentFileError(f'{file}: not a survive agent (expected "format": "{FORMAT}")')
    if meta.get("format_version") != FORMAT_VERSION:
        raise AgentFileError(
            f"{file}: format version {meta.get('format_version')!r} is not supported; this survive reads "
            f"version {FORMAT_VERSION}"
        )
    required = ("config", "observation_space", "action_space", "num_timesteps", "episodes", "failures", "numpy_rng")
    missing = [k for k in required if k not in meta]
    if missing:
        raise AgentFileError(f"{file}: missing fields {missing}")
    return meta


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


def _prefixed(groups: dict[str, dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    return {f"{group}.{key}": tensor for group, tensors in groups.items() for key, tensor in tensors.items()}


def _unprefixed(tensors: dict[str, torch.Tensor], group: str) -> dict[str, torch.Tensor]:
    start = group + "."
    return {k[len(start) :]: v for k, v in tensors.items() if k.startswith(start)}


def _optimizer_tensors(optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """Adam's moment estimates by parameter index: {"3.exp_avg": tensor, ...}."""
    return {
        f"{index}.{name}": value
        for index, state in optimizer.state_dict()["state"].items()
        for name, value in state.items()
        if name != "step"
    }


def _optimizer_step(optimizer: torch.optim.Optimizer) -> dict[str, float]:
    return {str(i): float(s["step"]) for i, s in optimizer.state_dict()["state"].items() if "step" in s}


def _load_optimizer(optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], steps: Any) -> None:
    if not tensors:
        return
    state_dict = optimizer.state_dict()
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    for position, entry in state.items():
        entry["step"] = torch.tensor(float((steps or {})[str(position)]))
    state_dict["state"] = state
    optimizer.load_state_dict(state_dict)


def _box_to_json(space: gym.spaces.Box) -> dict[str, Any]:
    # JSON has no infinity: unbounded sides are stored as null
    def bound(values: np.ndarray) -> list[float | None]:
        return [float(v) if math.isfinite(v) else None for v in values.reshape(-1)]

    return {"type": "Box", "shape": list(space.shape), "low": bound(space.low), "high": bound(space.high)}


def _box_from_json(data: dict[str, Any]) -> gym.spaces.Box:
    low = np.array([-np.inf if v is None else v for v in data["low"]], dtype=np.float32)
    high = np.array([np.inf if v is None else v for v in data["high"]], dtype=np.float32)
    return gym.spaces.Box(low.reshape(data["shape"]), high.reshape(data["shape"]), dtype=np.float32)
