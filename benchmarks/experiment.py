"""An experiment as data: a YAML file names the env, the seeds, the budget and the variants; this runs them
with ``sample_efficiency.py``'s protocol and prints one table of them (issue 31).

    python benchmarks/experiment.py benchmarks/experiments/hopper_ensembles.yml [--only a,b] [--parallel 2]
    python benchmarks/experiment.py FILE --plan      # what would run, what is done, about how long is left
    python benchmarks/experiment.py FILE --table     # the variants' results, one row each

The file (``yaml.safe_load``: data, nothing in it runs)::

    # one comment line or more: why the experiment was run (kept with the results)
    env: Hopper-v5
    seeds: 0-9                 # a range, a list (3,7) or one seed (42,)
    budget: 5000               # training steps per seed
    eval_every: 1000           # optional, default 250
    eval_episodes: 20          # optional
    threshold: 950             # optional, default the env's reward threshold
    decide_early: false        # optional
    env_kwargs: {use_lidar: false, max_episode_steps: 2000}   # optional: gym.make's keywords
    out: hopper_ensembles      # under benchmarks/results/; each variant in <out>/<variant>/
    base: {planner: greedy}    # fields every variant starts from (optional; the library default under it)
    variants:
      lead: {}
      value5: {value_ensemble: 5}

Every variant's config is checked before anything runs: a field SurviveConfig lacks, or a value it refuses,
is an error naming the variant. Each variant is a ``sample_efficiency.py`` results folder: it resumes per
seed, so an experiment that does not fit one sitting goes on where it stopped, and the file is copied into
``<out>/experiment.yml`` beside the folders, so the results say what made them. The summary of each
variant is ``<out>/<variant>.json`` (sample_efficiency's schema, the one ``tables.py suite`` reads too).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).parent
RESULTS = HERE / "results"
REQUIRED = ("env", "seeds", "budget", "out", "variants")
OPTIONAL = ("eval_every", "eval_episodes", "threshold", "decide_early", "base", "env_kwargs")


@dataclass(frozen=True)
class Experiment:
    """A parsed experiment file: the protocol, and each variant's SurviveConfig fields (base and its own)."""

    path: Path
    env: str
    seeds: str
    budget: int
    out: Path
    variants: dict[str, dict[str, Any]]
    options: dict[str, Any]
    base: dict[str, Any]
    """The fields every variant starts from (each variant's own dict holds them too)."""

    def folder(self, variant: str) -> Path:
        return self.out / variant

    def argv(self, variant: str) -> list[str]:
        """``sample_efficiency.py``'s arguments for one variant."""
        args = ["--env", self.env, "--seeds", self.seeds, "--budget", str(self.budget)]
        for key in ("eval_every", "eval_episodes", "threshold"):
            if key in self.options:
                args += [f"--{key.replace('_', '-')}", str(self.options[key])]
        if self.options.get("decide_early"):
            args.append("--decide-early")
        if self.options.get("env_kwargs"):
            args += ["--env-kwargs", json.dumps(self.options["env_kwargs"])]
        return [*args, "--config", json.dumps(self.variants[variant]), "--out", str(self.folder(variant))]


def load(path: Path) -> Experiment:
    """Read and check an experiment file; a ValueError says what is wrong and what is accepted."""
    import yaml

    from survive import SurviveConfig
    from survive.compare.runs import parse_seeds

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: not YAML: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping with keys {', '.join(REQUIRED)}")
    missing = [key for key in REQUIRED if key not in data]
    unknown = sorted(set(data) - set(REQUIRED) - set(OPTIONAL))
    if missing or unknown:
        raise ValueError(
            f"{path}: {'missing ' + ', '.join(missing) if missing else ''}"
            f"{'; ' if missing and unknown else ''}{'unknown ' + ', '.join(unknown) if unknown else ''}; "
            f"an experiment has {', '.join(REQUIRED)} and may have {', '.join(OPTIONAL)}"
        )
    seeds = str(data["seeds"])
    try:
        parse_seeds(seeds)
    except ValueError as error:
        raise ValueError(f"{path}: seeds: {error}") from None
    variants = data["variants"]
    if not isinstance(variants, dict) or not variants:
        raise ValueError(f"{path}: variants must map names to SurviveConfig fields, e.g. 'lead: {{}}'")
    base = data.get("base") or {}
    configs = {}
    for name, fields in variants.items():
        if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"{path}: variant name {name!r}: letters, digits, '_' and '-' only (it names a folder)")
        merged = {**base, **(fields or {})}
        try:
            SurviveConfig.from_dict(merged)
        except (ValueError, TypeError) as error:
            raise ValueError(f"{path}, variant {name!r}: {error}") from None
        configs[name] = merged
    budget = data["budget"]
    if not isinstance(budget, int) or budget < 1:
        raise ValueError(f"{path}: budget must be a positive integer of training steps, got {budget!r}")
    if not isinstance(data.get("env_kwargs", {}), dict):
        raise ValueError(f"{path}: env_kwargs must map gym.make's keywords to values, e.g. {{use_lidar: false}}")
    options = {key: data[key] for key in OPTIONAL if key in data and key != "base"}
    return Experiment(path, str(data["env"]), seeds, budget, RESULTS / str(data["out"]), configs, options, base)


def finished(experiment: Experiment, variant: str) -> list[dict[str, Any]]:
    """The variant's finished runs of the experiment's seeds (its folder's runs/*.json)."""
    from survive.compare.runs import parse_seeds

    seeds = set(parse_seeds(experiment.seeds))
    runs = []
    for file in sorted((experiment.folder(variant) / "runs").glob("*.json")):
        run = json.loads(file.read_text())
        if run.get("status") == "ok" and run.get("seed") in seeds:
            runs.append(run)
    return runs


def plan(experiment: Experiment, variants: list[str]) -> str:
    """What is done and what is left, with an estimate from the finished runs' wall-clock."""
    from survive.compare.runs import parse_seeds

    n = len(parse_seeds(experiment.seeds))
    lines, walls, left = [], [], 0
    for variant in variants:
        runs = finished(experiment, variant)
        walls += [run["wall_s"] for run in runs]
        left += n - len(runs)
        lines.append(f"{variant}: {len(runs)}/{n} seeds done -> {_shown(experiment.folder(variant))}")
    if left and walls:
        lines.append(f"{left} runs left, about {left * float(np.median(walls)) / 60:.0f} min one after another "
                     f"(the median finished run took {float(np.median(walls)):.0f} s)")  # fmt: skip
    elif left:
        lines.append(f"{left} runs left (no run has finished yet to estimate their time from)")
    return "\n".join(lines)


def _shown(path: Path) -> str:
    """A path as the repository's root sees it, where it lies inside it."""
    try:
        return str(path.relative_to(HERE.parent))
    except ValueError:
        return str(path)


def table(experiment: Experiment, variants: list[str]) -> str:
    """One row per variant from its summary JSON (``<out>/<variant>.json``); a variant not summarized yet
    is said so."""
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    from tables import _seed_range, _steps

    lines = [
        f"{experiment.env}, seeds {experiment.seeds}, {experiment.budget:,} steps, `{_shown(experiment.out)}/`",
        "",
        "| variant | fields beyond the file's base | seeds | solved, passed / stateless | median steps to solve, "
        "passed | median failures before solving, stateless |",
        "|---|---|---|---|---|---|",
    ]
    for variant in variants:
        summary = experiment.out / f"{variant}.json"
        if not summary.exists():
            lines.append(f"| {variant} | | not summarized yet ({len(finished(experiment, variant))} seeds run) | | | |")
            continue
        data = json.loads(summary.read_text())
        seeds, passed, stateless = (
            data["protocol"]["seeds"],
            data["patterns"]["state_passed"],
            data["patterns"]["stateless"],
        )
        own = {k: v for k, v in experiment.variants[variant].items() if experiment.base.get(k, object()) != v}
        n = len(seeds)
        lines.append(
            f"| {variant} | {', '.join(f'`{k}={v}`' for k, v in own.items()) or '(base)'} | {_seed_range(seeds)} "
            f"| {passed['solved']}/{n} / {stateless['solved']}/{n} | {_steps(passed)} "
            f"| {_steps(stateless, 'median_failures_before_solve', 1)} |"
        )
    return "\n".join(lines)


def run(experiment: Experiment, variants: list[str], parallel: int) -> int:
    """Run the variants' seeds (``parallel`` variants at a time, each a process of its own); returns the
    worst exit status."""
    experiment.out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(experiment.path, experiment.out / "experiment.yml")
    script = str(HERE / "sample_efficiency.py")
    waiting = list(variants)
    running: list[tuple[str, subprocess.Popen]] = []
    worst = 0
    while waiting or running:
        while waiting and len(running) < parallel:
            variant = waiting.pop(0)
            print(
                f"{variant}: python benchmarks/sample_efficiency.py {' '.join(experiment.argv(variant))}",
                file=sys.stderr,
            )
            running.append((variant, subprocess.Popen([sys.executable, script, *experiment.argv(variant)])))
        time.sleep(1.0)
        for entry in list(running):
            code = entry[1].poll()
            if code is not None:
                running.remove(entry)
                worst = max(worst, code)
                print(f"{entry[0]}: finished ({'ok' if code == 0 else f'exit {code}'})", file=sys.stderr)
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", type=Path, help="the experiment's YAML file (benchmarks/experiments/*.yml)")
    parser.add_argument("--only", help="run or show these variants alone (comma-separated names)")
    parser.add_argument("--parallel", type=int, default=1, help="variants run at once, each one process (2 cores: 2)")
    parser.add_argument("--plan", action="store_true", help="say what is done and what is left; run nothing")
    parser.add_argument("--table", action="store_true", help="print the variants' results; run nothing")
    args = parser.parse_args(argv)
    try:
        experiment = load(args.file)
    except (OSError, ValueError) as error:
        print(f"experiment: {error}", file=sys.stderr)
        return 2
    variants = list(experiment.variants)
    if args.only:
        chosen = [name.strip() for name in args.only.split(",") if name.strip()]
        unknown = [name for name in chosen if name not in experiment.variants]
        if unknown:
            print(
                f"experiment: no variant {', '.join(unknown)} in {args.file}; it has {', '.join(variants)}",
                file=sys.stderr,
            )
            return 2
        variants = chosen
    if args.parallel < 1:
        print(f"experiment: --parallel must be at least 1, got {args.parallel}", file=sys.stderr)
        return 2
    if args.table:
        print(table(experiment, variants))
        return 0
    print(plan(experiment, variants), file=sys.stderr)
    if args.plan:
        return 0
    code = run(experiment, variants, args.parallel)
    print(table(experiment, variants))
    return code


if __name__ == "__main__":
    raise SystemExit(main())
