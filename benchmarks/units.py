"""A benchmark's units of work (a seed, a variant's seed), each written whole to a file of its own as it
finishes, so that a run killed and rerun with the same command goes on with the units not yet done."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from survive.files import write_whole


def finished_units(
    folder: Path,
    settings: dict[str, Any],
    own: tuple[str, ...] = (),
    fits: Callable[[dict[str, Any], dict[str, Any]], bool] | None = None,
) -> dict[str, dict[str, Any]]:
    """The rows of the units already in ``folder`` (one ``<unit>.json`` each), by unit.

    A file that does not parse (cut by a kill before files were written whole) is missing, so its unit
    runs again; one made with other ``settings`` stops the run (SystemExit), as a summary of both would be
    of neither. ``own``: settings each unit holds of its own (a screen's variant definition), left out of
    that comparison and checked by ``fits(row, those settings)`` instead.
    """
    settings = json.loads(json.dumps(settings))  # as a file gives them back: lists, not tuples
    rows = {}
    for file in sorted(folder.glob("*.json")):
        try:
            unit = json.loads(file.read_text())
            stored, row = dict(unit["settings"]), unit["row"]
            extra = {key: stored.pop(key) for key in own}
            good = fits is None or fits(row, extra)
        except (ValueError, KeyError, TypeError, AttributeError):
            print(f"{file} does not parse (cut off by a kill?): its unit runs again", flush=True)
            continue
        if stored != settings or not good:
            raise SystemExit(
                f"{file} was run with other settings ({stored} {extra or ''}): rerun with those, or use another "
                "--name for these"
            )
        rows[file.stem] = row
    return rows


def save_unit(folder: Path, unit: str, settings: dict[str, Any], row: dict[str, Any]) -> dict[str, Any]:
    """Write one finished unit's row whole, with the settings it was run with; return the row."""
    folder.mkdir(parents=True, exist_ok=True)
    write_whole(folder / f"{unit}.json", json.dumps({"settings": settings, "row": row}, indent=1) + "\n")
    return row
