"""The hyperparameter zoo: per env id, the SurviveConfig fields that measurably beat the default there
(rl-baselines3-zoo's ``hyperparams/<algo>.yml`` layout), read by ``survive train`` and ``survive compare``.

The file ships inside the package (``survive/hyperparams/survive.yml``), so an installed survive reads the
same zoo as a checkout. Each entry holds only the fields that differ from the library default, with a
comment saying how it was chosen (study, seeds) and its held-out result; an env without an entry, or with
an empty one, runs the default. In Python, ``Survive("ID")`` stays on the default and
``SurviveConfig.for_env("ID")`` returns the entry. Read with ``yaml.safe_load``: a file is data, nothing
in it is executed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

ZOO_FILE = Path(__file__).parent / "hyperparams" / "survive.yml"
"""The zoo that ships with survive."""


class ZooError(ValueError):
    """A zoo file that cannot be read, or an entry that is not a mapping of field names to values."""


def read_zoo(path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """Every entry of the zoo at ``path`` (default :data:`ZOO_FILE`): env id -> {field: value}.

    Raises :class:`ZooError` naming the file for a missing file, bad YAML, or an entry that is not a
    mapping; the fields' names and values are checked by :meth:`survive.SurviveConfig.for_env`.
    """
    import yaml

    path = Path(ZOO_FILE if path is None else path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ZooError(f"cannot read the hyperparameter file {path}: {error.strerror or error}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ZooError(f"{path} is not valid YAML: {error}") from None
    if data is None:
        return {}
    if not isinstance(data, dict) or not all(isinstance(key, str) for key in data):
        raise ZooError(f"{path} must map env ids to entries, e.g. 'CartPole-v1: {{plan_horizon: 20}}'")
    entries: dict[str, dict[str, Any]] = {}
    for env_id, entry in data.items():
        entry = {} if entry is None else entry
        if not isinstance(entry, dict) or not all(isinstance(key, str) for key in entry):
            raise ZooError(f"{path}: the entry for {env_id!r} must map SurviveConfig field names to values")
        entries[env_id] = dict(entry)
    return entries


def zoo_entry(env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The fields the zoo at ``path`` sets for ``env_id``: {} where it has no entry (the default).

    An id of Gymnasium's ``module:id`` form finds the entry of its id (``survive.suite:survive/X-v1`` that
    of ``survive/X-v1``) where the file has none for the whole string.
    """
    entries = read_zoo(path)
    if env_id in entries:
        return entries[env_id]
    return entries.get(env_id.rpartition(":")[2], {})


def zoo_source(env_id: str, path: str | Path | None, fields: dict[str, Any]) -> dict[str, Any]:
    """Where a config came from, as a saved agent records it: the zoo file, the env id and the fields it set."""
    shipped = path is None or Path(path).resolve() == ZOO_FILE.resolve()
    return {
        "kind": "zoo",
        "file": "survive/hyperparams/survive.yml" if shipped else str(path),
        "env_id": env_id,
        "fields": dict(fields),
    }
