"""The results folder of a comparison: its manifest, one JSON per run, and ``results.csv`` built from them.

Layout of ``OUT``::

    compare.json       the settings every run shares (a rerun must ask for the same, or it is refused)
    runs/ALGO__seedS.json  one finished run: its task, status, error, points, training episodes, versions
    results.csv        one row per (algo, seed, evaluation point) of the runs that finished without error
    agents/ALGO__seedS     the final agents, for a comparison that asks to keep them (benchmarks/)

The run JSONs are the record; ``results.csv`` is appended as runs finish and rebuilt from the JSONs when
a comparison starts, so an interruption between the two writes never leaves them disagreeing.
"""

from __future__ import annotations

import csv
import json
import math
import os
import warnings
from pathlib import Path
from typing import Any

from survive._format import csv_cell
from survive.files import write_whole

MANIFEST, RUNS_DIR, RESULTS_CSV, AGENTS_DIR = "compare.json", "runs", "results.csv", "agents"
CSV_FIELDS = (
    "algo",
    "seed",
    "timesteps",
    "target_timesteps",
    "eval_return_mean",
    "eval_return_std",
    "train_episodes",
    "train_return_mean",
    "train_s",
    "wall_s",
    "eval_return_mean_stateless",  # empty unless the comparison asked for --eval-stateless
    "eval_return_std_stateless",
)
EVAL_PROTOCOL = 2
"""How evaluations are seeded: 2, episode i from ``reset(seed=seed + i)``; 1 (folders before it), only the
first reset seeded. Runs of the two cannot be mixed in one folder."""
SHARED_SETTINGS = (
    "env",
    "budget",
    "eval_every",
    "eval_episodes",
    "eval_stateless",
    "stop_at_return",
    "decide_at",
    "survive_config",
    "eval_protocol",
    "env_kwargs",
)
"""Settings that must agree between a results folder and a command that adds to it."""
SETTING_DEFAULTS: dict[str, Any] = {
    "eval_stateless": False,
    "stop_at_return": None,
    "decide_at": None,
    "eval_protocol": 1,
    "env_kwargs": {},
}
"""The value of a setting newer than a folder, so that folders written before it can still be resumed."""


def _with_new_fields(config: dict[str, Any] | None) -> dict[str, Any] | None:
    """A folder's Survive config with the SurviveConfig fields added since it was written, at their
    defaults (a new field defaults to the behaviour before it), so that adding a field does not orphan
    every results folder made before."""
    if config is None:
        return None
    from survive.config import SurviveConfig

    return {**SurviveConfig().to_dict(), **config}


class ResultsDir:
    """Read and write one comparison's results folder (see the module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @property
    def csv_path(self) -> Path:
        return self.path / RESULTS_CSV

    @property
    def agents_path(self) -> Path:
        """Where runs asked to keep their final agents save them (``RunTask.agent_dir``)."""
        return self.path / AGENTS_DIR

    def run_path(self, name: str) -> Path:
        return self.path / RUNS_DIR / f"{name}.json"

    def manifest(self) -> dict[str, Any] | None:
        file = self.path / MANIFEST
        return json.loads(file.read_text()) if file.is_file() else None

    def open(self, settings: dict[str, Any]) -> None:
        """Start or continue a comparison with ``settings``; a conflict with the folder's raises ValueError."""
        existing = self.manifest()
        if existing is not None:
            there = {key: existing.get(key, SETTING_DEFAULTS.get(key)) for key in SHARED_SETTINGS}
            asked = {key: settings.get(key, SETTING_DEFAULTS.get(key)) for key in SHARED_SETTINGS}
            there["survive_config"], asked["survive_config"] = (
                _with_new_fields(d["survive_config"]) for d in (there, asked)
            )
            conflicts = [
                f"{key}: {there[key]!r} there, {asked[key]!r} asked"
                for key in SHARED_SETTINGS
                if there[key] != asked[key]
            ]
            if there["eval_protocol"] != asked["eval_protocol"]:
                raise ValueError(
                    f"{self.path} holds a comparison made with the evaluation protocol before this version "
                    "(only the first reset seeded; evaluations every 250 steps up to 5,000, then every 2,500): "
                    "its runs cannot be continued with today's; use another --out"
                )
            if conflicts:
                raise ValueError(
                    f"{self.path} holds a comparison with other settings ({'; '.join(conflicts)}); "
                    "use another --out, or the same options to resume it"
                )
        (self.path / RUNS_DIR).mkdir(parents=True, exist_ok=True)
        manifest = dict(existing or settings)
        manifest["algos"] = list(dict.fromkeys([*manifest.get("algos", []), *settings.get("algos", [])]))
        manifest["seeds"] = sorted({*manifest.get("seeds", []), *settings.get("seeds", [])})
        manifest["commands"] = [*(existing or {}).get("commands", []), *settings.get("commands", [])]
        write_whole(self.path / MANIFEST, json.dumps(manifest, indent=2) + "\n")
        self.rebuild_csv()

    def runs(self) -> list[dict[str, Any]]:
        """Every recorded run, finished or failed, sorted by algorithm then seed. A run file that cannot be
        read (truncated, not JSON) counts as a failed run, named with a warning, so a rerun makes it again."""
        folder = self.path / RUNS_DIR
        runs = [_read_run(file) for file in folder.glob("*.json")] if folder.is_dir() else []
        return sorted(runs, key=lambda run: (run["algo"], run["seed"]))

    def finished(self) -> set[str]:
        """Names of the runs that finished without error (a rerun skips them; failed runs are retried)."""
        return {run["name"] for run in self.runs() if run["status"] == "ok"}

    def save(self, result: dict[str, Any]) -> None:
        """Record one run as soon as it is over: its JSON, then (if it finished) its rows of the CSV."""
        write_whole(self.run_path(result["name"]), json.dumps(_finite(result), indent=1) + "\n")
        if result["status"] == "ok":
            self._append_rows([result])

    def rebuild_csv(self) -> None:
        """Write ``results.csv`` afresh from the finished runs' JSONs."""
        tmp = self.csv_path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            csv.writer(f).writerow(CSV_FIELDS)
        tmp.replace(self.csv_path)
        self._append_rows([run for run in self.runs() if run["status"] == "ok"])

    def _append_rows(self, runs: list[dict[str, Any]]) -> None:
        with self.csv_path.open("a", newline="") as f:
            writer = csv.writer(f)
            for run in runs:
                for point in run["points"]:
                    row = {"algo": run["algo"], "seed": run["seed"], **point}
                    writer.writerow([csv_cell(row.get(key)) for key in CSV_FIELDS])
            f.flush()
            os.fsync(f.fileno())


def _read_run(file: Path) -> dict[str, Any]:
    """One run's record, or, where the file cannot be read as one, a failed run of the name it has."""
    try:
        run = json.loads(file.read_text(encoding="utf-8"))
        if isinstance(run, dict) and {"name", "algo", "seed", "status"} <= run.keys():
            return run
        problem = "not a run record"
    except (OSError, UnicodeDecodeError, ValueError) as error:
        problem = str(error)
    algo, _, seed = file.stem.rpartition("__seed")
    warnings.warn(
        f"{file}: unreadable run file ({problem}); counted as a failed run, made again by a rerun", stacklevel=3
    )
    return {
        "name": file.stem,
        "algo": algo or file.stem,
        "seed": int(seed) if seed.isdigit() else -1,
        "status": "error",
        "error": f"unreadable run file {file} ({problem})",
        "points": [],
        "train_episodes": [],
    }


def _finite(value: Any) -> Any:
    """NaN and infinities become None, so the JSON is standard."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value
