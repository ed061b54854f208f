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

A save is whole or absent. ``agent.json`` is the manifest: it is written last and lists each data file's
size and SHA-256. Each new file is written under a name of its own, then put in place while the file it
replaces is kept as ``<name>.previous`` until the new ``agent.json`` is in place; a load takes, for each
file, the copy the manifest names (the file, or its ``.previous``), so a save cut short by a kill or a full
disk leaves the previous save loadable, and a file changed by anything else (a flipped byte, another
save's file) is refused with :class:`AgentFileError` instead of loading as a mix. One process saves into
a folder at a time (:class:`survive.folder_lock.FolderLock`). Saves from before the manifest (no
``files`` in agent.json) load as they did, unchecked.

Loading builds the agent from the config, then loads each state dict strictly.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import secrets
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from survive.config import SurviveConfig
from survive.envs import file_env_id, make_env, untrusted_module_message
from survive.folder_lock import FolderLock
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


PREVIOUS = ".previous"
"""The suffix of a data file kept while a save replaces it (the manifest in place may still name it)."""


READ_ATTEMPTS = 8
"""How often a load reads a folder whose files do not match its manifest before calling them damaged."""


class SaveError(OSError):
    """A save could not be written (a full disk, a folder without write permission); the previous save is intact."""


def save_agent(agent: Any, folder: Path) -> Path:
    """Write ``agent`` (its :meth:`~survive.Survive.state_dict`) into ``folder``, created if needed: whole
    or not at all (see the module's docstring), one process at a time."""
    from safetensors.torch import save

    tensors, state = agent.state_dict()
    # the bytes save_file would write, written as any file is, so that their mode follows the umask
    # (save_file's are 0600 whatever the umask)
    data = {file: save({k: v.contiguous() for k, v in tensors[group].items()}) for group, file in FILES.items()}
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "survive_version": installed_version(),
        "torch_version": torch.__version__,
        "gymnasium_version": gym.__version__,
        "env_id": agent.env_id,
        "env_kwargs": _jsonable_kwargs(agent.env_kwargs),
        "observation_space": _box_to_json(agent.observation_space),
        "action_space": _space_to_json(agent.action_space),
        "config": agent.config.to_dict(),
        "config_source": agent.config_source,
        **state,
        "files": {file: {"bytes": len(raw), "sha256": hashlib.sha256(raw).hexdigest()} for file, raw in data.items()},
    }
    data[AGENT_JSON] = (json.dumps(meta, indent=2) + "\n").encode()
    with FolderLock(folder, "saving an agent"):
        _write_whole(folder, data)
    return folder


def _write_whole(folder: Path, data: dict[str, bytes]) -> None:
    """Put ``data`` (file name -> bytes, agent.json last) in ``folder`` as one save: every file is written
    under a name of its own first, so a failure there leaves the folder as it was. Called under the lock."""
    for stale in folder.glob(".*.tmp"):  # left by a save that was killed: no other writer holds the lock
        stale.unlink(missing_ok=True)
    tag = f"{os.getpid()}-{secrets.token_hex(4)}"
    written: list[Path] = []
    for name, raw in data.items():
        temporary = folder / f".{name}.{tag}.tmp"
        try:
            written.append(temporary)
            with open(temporary, "wb") as out:
                out.write(raw)
                out.flush()
                os.fsync(out.fileno())
        except OSError as error:
            for path in written:
                path.unlink(missing_ok=True)
            raise SaveError(error.errno, _save_failure(folder, name, data, error)) from error
    named = {file: path for file, (path, _) in _named_copies(folder).items()}  # what the manifest in place loads
    _clear_previous(folder, named)
    for name in data:  # each data file replaces its old copy, kept as .previous; agent.json last
        target, previous = folder / name, folder / (name + PREVIOUS)
        if name != AGENT_JSON and target.exists():
            if named.get(name) == previous:  # an orphan of a save cut short: the manifest's copy stays
                target.unlink()
            else:
                os.replace(target, previous)
        os.replace(folder / f".{name}.{tag}.tmp", target)
    _clear_previous(folder, {})  # the new manifest names the new files: no .previous is needed any more


def _clear_previous(folder: Path, named: dict[str, Path]) -> None:
    """Remove the ``.previous`` copies that are not among ``named`` (the copies the manifest in place loads)."""
    for file in FILES.values():
        previous = folder / (file + PREVIOUS)
        if previous.exists() and named.get(file) != previous:
            previous.unlink()


def _named_copies(folder: Path, listed: Any = None) -> dict[str, tuple[Path, bytes]]:
    """For each data file, the copy that ``listed`` (default: the manifest in ``folder``'s list of files)
    names, where one matches its size and hash: its path and bytes."""
    if listed is None:
        try:
            listed = json.loads((folder / AGENT_JSON).read_text(encoding="utf-8"))["files"]
        except (OSError, ValueError, KeyError, TypeError):
            return {}
    if not isinstance(listed, dict):
        return {}
    found = {}
    for file in FILES.values():
        for copy in (folder / file, folder / (file + PREVIOUS)):
            try:
                raw = copy.read_bytes()
            except OSError:  # absent, or moved by a save meanwhile
                continue
            if isinstance(listed.get(file), dict) and _matches(raw, listed[file]):
                found[file] = (copy, raw)
                break
    return found


def _matches(raw: bytes, listed: dict[str, Any]) -> bool:
    return len(raw) == listed.get("bytes") and hashlib.sha256(raw).hexdigest() == listed.get("sha256")


def _save_failure(folder: Path, name: str, data: dict[str, bytes], error: OSError) -> str:
    """What a failed save says: which file, how much the save needs and, for a full disk, how much is free."""
    needed = sum(len(raw) for raw in data.values())
    line = f"could not save the agent to {folder}: writing {name} failed ({error.strerror or error})"
    if error.errno == errno.ENOSPC:
        free = shutil.disk_usage(folder).free
        line += f"; the save needs {needed:,} bytes and {free:,} are free"
    return line + "; nothing was changed there, the previous save (if any) is intact"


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
        "recent_failed": list(agent.recent_failed),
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
    agent.recent_failed.clear()  # agents saved before epsilon_failing have none: the window starts empty
    agent.recent_failed.extend(bool(failed) for failed in meta.get("recent_failed", []))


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
    env_kwargs = meta.get("env_kwargs") or {}  # an agent saved before env kwargs were saved: none
    if not isinstance(env_kwargs, dict):
        raise AgentFileError(f"{folder / AGENT_JSON}: env_kwargs must be a JSON object, got {env_kwargs!r:.60}")
    meta, data = _verified_data(folder, meta)
    _check_widths(config, folder / WEIGHTS, data[WEIGHTS])  # before any network is built
    if env is None and open_env and env_id:
        env = _saved_env(env_id, env_kwargs, folder / AGENT_JSON)
    try:
        agent = cls.from_spaces(*spaces, config=config, seed=meta["seed"], env_id=env_id)
    except ValueError as error:  # a memory that cannot fit this machine, spaces the agent cannot take
        raise AgentFileError(f"{folder / AGENT_JSON}: {error}") from error
    source = meta.get("config_source")
    if source is not None and not isinstance(source, dict):
        raise AgentFileError(f"{folder / AGENT_JSON}: config_source must be a JSON object or null, got {source!r:.60}")
    agent.config_source, agent.env_kwargs = source, env_kwargs
    if env is not None:
        try:
            agent.set_env(env)
        except ValueError as error:
            raise AgentFileError(f"{folder}: the agent does not fit the given env: {error}") from error
    tensors = {group: _read_tensors(folder / file, data[file]) for group, file in FILES.items()}
    try:
        agent.load_state_dict(tensors, meta)
    except RuntimeError as error:
        raise AgentFileError(f"{folder / WEIGHTS}: weights do not fit the saved config: {error}") from error
    except (KeyError, ValueError, TypeError) as error:
        raise AgentFileError(f"{folder}: damaged or inconsistent memory or metadata: {error!r}") from error
    return agent


def _jsonable_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs as agent.json holds them; those JSON cannot hold are left out, with a warning (the
    loaded agent's env is then made without them)."""
    kept = {}
    for key, value in kwargs.items():
        try:
            json.dumps(value)
        except (TypeError, ValueError):
            warnings.warn(
                f"the env kwarg {key}={value!r:.60} is not JSON, so it is not saved with the agent", stacklevel=4
            )
            continue
        kept[key] = value
    return kept


def _saved_env(env_id: str, kwargs: dict[str, Any], file: Path) -> gym.Env | None:
    """A new env of the id (and kwargs) a file names, or None (the agent can still predict): made only where
    that needs no module imported on the file's word (:func:`survive.envs.file_env_id`), with a warning
    where it would."""
    made_as = file_env_id(env_id)
    if made_as is None:
        warnings.warn(
            f"{file}: {untrusted_module_message(env_id)}: Survive.load(path, env=...). Loaded without an env.",
            stacklevel=4,
        )
        return None
    try:
        return make_env(made_as, kwargs=kwargs)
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
    recent = meta.get("recent_failed", [])
    if not isinstance(recent, list) or not all(isinstance(failed, bool) for failed in recent):
        raise AgentFileError(f"{file}: recent_failed must be a list of true/false, got {recent!r:.60}")
    listed = meta.get("files")
    if listed is not None and not (
        isinstance(listed, dict) and all(isinstance(listed.get(name), dict) for name in FILES.values())
    ):
        raise AgentFileError(f"{file}: files must list {WEIGHTS} and {MEMORY}, each with its bytes and sha256")
    return meta


def _check_widths(config: SurviveConfig, weights: Path, raw: bytes | None) -> None:
    """An AgentFileError where a network width of ``config`` cannot be in the weights file (``raw``, None
    where missing): a layer of width w has w biases at least, so no width can pass the numbers the file
    holds (read from its header only)."""
    try:
        length = int.from_bytes(raw[:8], "little") if raw is not None else 0
        header = json.loads(raw[8 : 8 + length]) if raw is not None else {}
        held = sum(math.prod(entry["shape"]) for key, entry in header.items() if key != "__metadata__")
    except (ValueError, TypeError, KeyError, AttributeError):
        return  # a damaged file: said by the read that follows
    if raw is None:
        return  # said by the read that follows, with the other files
    for name in ("transition_hidden", "danger_hidden", "reward_hidden", "value_hidden", "amortized_hidden"):
        widths = getattr(config, name)
        if widths and max(widths) > held:
            raise AgentFileError(
                f"{weights.parent / AGENT_JSON}: config {name}={widths} cannot match {weights.name}, which holds "
                f"{held:,} numbers in all; the file was edited or is of another agent"
            )


def _verified_data(folder: Path, meta: dict[str, Any]) -> tuple[dict[str, Any], dict[str, bytes | None]]:
    """The manifest and each data file's bytes (None where missing), each the copy the manifest names.

    A save that lands while this reads changes the manifest under it, so a mismatch is read again (up to
    ``READ_ATTEMPTS`` times, a little later each time) before it counts as damage. Saves from before the
    manifest are read as they are."""
    for attempt in range(READ_ATTEMPTS):
        listed = meta.get("files")
        if listed is None:
            return meta, {
                file: (folder / file).read_bytes() if (folder / file).is_file() else None for file in FILES.values()
            }
        copies = _named_copies(folder, listed)
        if len(copies) == len(FILES):
            return meta, {file: copies[file][1] for file in FILES.values()}
        if attempt < READ_ATTEMPTS - 1:
            time.sleep(0.01 * (attempt + 1))
            meta = _read_meta(folder / AGENT_JSON)
    unmatched = [file for file in FILES.values() if file not in copies]
    present = [file for file in unmatched if (folder / file).is_file()]
    if len(present) < len(unmatched):
        missing = sorted(set(unmatched) - set(present))
        raise AgentFileError(
            f"{folder / missing[0]}: missing; a saved agent folder holds {AGENT_JSON}, {WEIGHTS} and {MEMORY}"
        )
    raise AgentFileError(
        f"{folder}: {', '.join(present)} {'does' if len(present) == 1 else 'do'} not match the size and SHA-256 that "
        f"{AGENT_JSON} lists: damaged, edited, or left by another save; the folder cannot be loaded as one save"
    )


def _read_tensors(file: Path, raw: bytes | None) -> dict[str, torch.Tensor]:
    from safetensors import SafetensorError
    from safetensors.torch import load

    if raw is None:
        raise AgentFileError(f"{file}: missing; a saved agent folder holds {AGENT_JSON}, {WEIGHTS} and {MEMORY}")
    try:
        return load(raw)  # parses a JSON header and raw bytes: nothing in the file is executed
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
