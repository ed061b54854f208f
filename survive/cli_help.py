"""What the ``survive`` commands share (``survive.cli``, ``survive.compare.cli``): how ``--help`` prints, and the
zoo's options and the config they start from."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from survive.config import SurviveConfig


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults in the help, except where an option's help says its default in words already
    (``--env``'s "default: CartPole-v1; with --resume, the saved agent's"), which gets no second one."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.help and "(default:" in action.help:
            return action.help
        return super()._get_help_string(action)


def field_values(pairs: list[str], option: str) -> dict[str, Any]:
    """``FIELD=VALUE`` pairs (an option's, e.g. ``--set``) -> {field: value}, each VALUE read as JSON where it
    parses (numbers, true/false, [64, 64] as a tuple) and as a string otherwise; the fields are not checked."""
    values: dict[str, Any] = {}
    for pair in pairs:
        name, equals, text = pair.partition("=")
        if not equals or not name:
            raise ValueError(f"{option} {pair!r}: expected FIELD=VALUE, e.g. {option} plan_horizon=20")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        values[name] = tuple(value) if isinstance(value, list) else value
    return values


def add_zoo_options(parser: argparse.ArgumentParser, starts: str, then: str) -> None:
    """``--hyperparams PATH`` and ``--no-hyperparams``, which of the zoo's entries a command starts from
    (``survive train``, ``survive compare``); ``starts``: who starts from it, ``then``: what changes it after."""
    zoo = parser.add_mutually_exclusive_group()
    zoo.add_argument(
        "--hyperparams",
        type=Path,
        default=None,
        metavar="PATH",
        help=f"the hyperparameter zoo whose entry for ENV {starts} starts from (default: the one survive ships, "
        f"survive/hyperparams/survive.yml; the default preset only); {then}",
    )
    zoo.add_argument("--no-hyperparams", action="store_true", help=f"{starts} on the library default, not the zoo")


def zoo_config(
    env_id: str, preset: str, hyperparams: Path | None, no_hyperparams: bool, command: str
) -> tuple[SurviveConfig, dict[str, Any]]:
    """The config a command starts from and where it came from (what an agent saves as ``config_source``):
    ``preset``, or over the default preset ``env_id``'s zoo entry (unless ``no_hyperparams``), the fields
    taken said on stderr. A bad entry is a ValueError naming the file and the entry."""
    from survive.zoo import ZOO_FILE, zoo_entry, zoo_source

    if preset != "default":
        if hyperparams is not None:
            raise ValueError(f"--hyperparams applies to the default preset, not the preset {preset!r}")
        return SurviveConfig.preset(preset), {"kind": f"preset {preset}"}
    if no_hyperparams:
        return SurviveConfig(), {"kind": "library default"}
    config = SurviveConfig.for_env(env_id, hyperparams)
    entry = zoo_entry(env_id, hyperparams)
    if entry:
        taken = ", ".join(f"{key}={value!r}" for key, value in entry.items())
        print(f"survive {command}: {env_id}'s entry in {hyperparams or ZOO_FILE}: {taken}", file=sys.stderr)
        return config, zoo_source(env_id, hyperparams, entry)
    if hyperparams is not None:
        print(f"survive {command}: {hyperparams} has no entry for {env_id}: the library default", file=sys.stderr)
    return config, {"kind": "library default"}
