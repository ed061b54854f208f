"""Ablations of the default: steps-to-solve of named variants of SurviveConfig on CartPole-v1, paired by seed.

A variant is a preset and the fields it changes (VARIANTS below, plus any --variants-file). Each is a
``survive compare --algos survive`` run of its own (survive.compare's machinery and protocol) on the
same seeds: greedy evaluation of EVAL_EPISODES episodes every EVAL_EVERY training steps, on an env seeded
training seed + EVAL_SEED_OFFSET, with predict's state passed back and with it dropped; solved = the
first evaluation whose mean return reaches 475. The exploration that chose the defaults is recorded in
results/round1/tuning_exploration.json.

For each variant: steps-to-solve per seed for both calling patterns, solved counts, medians with 95%
bootstrap CIs (unsolved seeds counted at the budget, so medians with one are lower bounds), and against
BASELINE (the previous default), over the seeds both have: wins / ties / losses (fewer steps wins) and
the mean and median of the per-seed difference (variant - baseline, negative = faster) with 95% paired-bootstrap CIs.

    python benchmarks/tuning.py [--seeds 20] [--budget 3000] [--only shooting_64x30,paper] [--variants-file more.json]

--variants-file: a JSON object {"name": {"preset": "default" or "paper", "<SurviveConfig field>": value, ...}}.
Runs go to benchmarks/results/tuning/<variant>/ (survive compare results folders): rerunning resumes and
never runs a finished run again; a variant whose definition changed is refused (use another name). The
summary of every variant found there goes to benchmarks/results/tuning.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np

ENV = "CartPole-v1"
"""The env variants are tuned on; --env checks them elsewhere (e.g. survive.suite's CartPole variants)."""
EVAL_EVERY, EVAL_EPISODES = 250, 20
HERE = Path(__file__).parent / "results"
BASELINE = "shooting_64x30"
"""The variant every other is paired against (the previous round's default)."""

SHOOTING = {"planner": "shooting", "plan_horizon": 30, "plan_persistence": 0.7, "plan_discount": 1.0}
VARIANTS: dict[str, dict[str, Any]] = {
    # whatever SurviveConfig() is now: for --env checks of the chosen default (a results folder made with
    # another default is refused, so a changed default cannot mix with old runs)
    "default": {},
    # the default of the previous round: 64 random 30-step sequences, warm-started
    "shooting_64x30": {**SHOOTING, "plan_sequences": 64, "plan_greedy_rollouts": False},
    "paper": {"preset": "paper", "plan_sequences": 64},  # an unused shooting size, pinned to what was run
    # with the closed-loop greedy continuations among the candidates
    "shooting_64x30_greedy": {**SHOOTING, "plan_sequences": 64, "plan_greedy_rollouts": True},
    "shooting_32x30_greedy": {**SHOOTING, "plan_sequences": 32, "plan_greedy_rollouts": True},
    # the default with a quarter of the gradient steps per episode: a pilot on three seeds kept its agents
    # solved after 3,000 steps where the default's were not (benchmarks/README.md, "After solving")
    "shooting_32x30_greedy_gs50": {
        **SHOOTING,
        "plan_sequences": 32,
        "plan_greedy_rollouts": True,
        "transition_gradient_steps": 50,
        "danger_gradient_steps": 50,
    },
    "shooting_128x15": {**SHOOTING, "plan_sequences": 128, "plan_horizon": 15, "plan_greedy_rollouts": False},
}
"""name -> {"preset": a SurviveConfig preset (default "default"), then the fields it changes}."""


def config_of(variant: dict[str, Any]) -> dict[str, Any]:
    """A variant's full SurviveConfig as a dict (validated: a bad field or value raises a ValueError)."""
    from survive import SurviveConfig

    changes = dict(variant)
    base = SurviveConfig.preset(changes.pop("preset", "default"))
    return SurviveConfig.from_dict({**base.to_dict(), **changes}).to_dict()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--seeds", default="20", help="a count (20: seeds 0-19), a range (100-109) or a list (3,7; one seed: 42,)"
    )
    parser.add_argument("--budget", type=int, default=3_000, help="training steps per run at most")
    parser.add_argument(
        "--stop-when-solved",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="end a run once both calling patterns are solved (its later points are not needed for steps-to-solve)",
    )
    parser.add_argument("--only", default="", help="comma-separated variant names (default: all)")
    parser.add_argument("--variants-file", type=Path, default=None, help="JSON of more variants (see above)")
    parser.add_argument("--workers", type=int, default=2, help="runs in parallel")
    parser.add_argument("--env", default=ENV, help="Gymnasium env id, e.g. survive.suite:survive/CartPoleLongPole-v1")
    parser.add_argument(
        "--out", type=Path, default=None, help="folder of the variants' results (default: results/tuning[/<env>])"
    )
    parser.add_argument(
        "--summary", type=Path, default=None, help="JSON to write (default: results/tuning[_<env>].json)"
    )
    parser.add_argument("--reps", type=int, default=2_000, help="bootstrap resamples of every CI")
    args = parser.parse_args(argv)
    slug = "" if args.env == ENV else args.env.split(":")[-1].replace("/", "_")
    args.out = args.out or (HERE / "tuning" / slug if slug else HERE / "tuning")
    args.summary = args.summary or HERE / (f"tuning_{slug}.json" if slug else "tuning.json")

    import gymnasium as gym

    from survive.compare.algos import ALGOS
    from survive.compare.runner import run_comparison
    from survive.compare.runs import parse_seeds

    variants = {**VARIANTS, **_read_variants(args.variants_file)}
    names = [n.strip() for n in args.only.split(",") if n.strip()] or list(variants)
    unknown = [n for n in names if n not in variants]
    if unknown:
        parser.error(f"unknown variants {unknown}; known: {', '.join(variants)}")
    seeds = parse_seeds(args.seeds)
    configs = {name: config_of(variants[name]) for name in names}  # every definition checked before any run
    command = shlex.join(["python", "benchmarks/tuning.py", *(sys.argv[1:] if argv is None else argv)])
    failed = 0
    for k, name in enumerate(names):
        print(f"[{k + 1}/{len(names)}] {name}: {variants[name] or 'the default'}", file=sys.stderr, flush=True)
        try:
            _, new = run_comparison(
                args.out / name,
                args.env,
                [ALGOS["survive"]],
                seeds,
                budget=args.budget,
                eval_every=EVAL_EVERY,
                eval_episodes=EVAL_EPISODES,
                survive_config=configs[name],
                eval_stateless=True,
                workers=args.workers,
                command=command,
                stop_at_return=float(gym.make(args.env).spec.reward_threshold) if args.stop_when_solved else None,
            )
        except ValueError as error:  # the folder holds this name with another definition or budget
            print(f"variant {name}: {error}", file=sys.stderr)
            return 2
        failed += sum(run["status"] != "ok" for run in new)
    summary = summarize(args.out, variants, args.reps, args.env)
    args.summary.parent.mkdir(parents=True, exist_ok=True)
    args.summary.write_text(json.dumps(summary, indent=2) + "\n")
    for name, result in summary["variants"].items():
        line = ", ".join(f"{p} {s['solved']}/{len(result['seeds'])} solved" for p, s in result["patterns"].items())
        print(f"{name}: {line}", file=sys.stderr)
    print(f"wrote {args.summary}" + (f"; {failed} runs failed, rerun to retry them" if failed else ""))
    return 1 if failed else 0


def summarize(root: Path, variants: dict[str, dict[str, Any]], reps: int, env: str = ENV) -> dict[str, Any]:
    """Every variant with results under ``root``: steps-to-solve per seed and pattern, and vs the default."""
    import gymnasium as gym

    from survive.compare.recorder import EVAL_KEYS
    from survive.compare.results import ResultsDir
    from survive.compare.stats import failures_before, interval_estimates, paired_difference, steps_to_solve
    from survive.compare.versions import versions

    threshold = float(gym.make(env).spec.reward_threshold)  # make: a "module:id" imports the module first
    found: dict[str, Any] = {}
    steps: dict[str, dict[str, dict[int, float]]] = {}  # variant -> pattern -> seed -> steps at budget
    for folder in sorted(p for p in root.iterdir() if (p / "compare.json").is_file()) if root.is_dir() else []:
        results = ResultsDir(folder)
        manifest = results.manifest() or {}
        runs = [run for run in results.runs() if run["status"] == "ok"]
        if not runs:
            continue
        budget, seeds = int(manifest["budget"]), [run["seed"] for run in runs]
        entry: dict[str, Any] = {
            "definition": variants.get(folder.name),
            "config": manifest["survive_config"],
            "budget": budget,
            "seeds": seeds,
            "median_wall_s": float(np.median([run["wall_s"] for run in runs])),
            "patterns": {},
        }
        steps[folder.name] = {}
        # the two calling patterns on the same agents and start states, over every evaluation point
        means = {key: np.mean([p[key] for run in runs for p in run["points"]]) for key in EVAL_KEYS.values()}
        entry["stateless_to_passed_return"] = float(means[EVAL_KEYS["stateless"]] / means[EVAL_KEYS["state_passed"]])
        for pattern, key in EVAL_KEYS.items():
            raw = np.array([steps_to_solve(run["points"], threshold, key) for run in runs], dtype=float)
            at_budget = np.where(np.isfinite(raw), raw, budget)
            median = interval_estimates(at_budget[:, None], "median", reps)[0]
            failures = [failures_before(run["train_episodes"], s) for run, s in zip(runs, raw)]
            entry["patterns"][pattern] = {
                "solved": int(np.isfinite(raw).sum()),
                # training failures up to the solving point (unsolved: the whole run's)
                "failures_before_solving": failures,
                "median_failures_before_solving": float(np.median(failures)),
                "steps_to_solve": [float(s) if np.isfinite(s) else None for s in raw],
                "median_steps_to_solve": {**dataclasses.asdict(median), "lower_bound": bool((~np.isfinite(raw)).any())},
            }
            steps[folder.name][pattern] = dict(zip(seeds, at_budget.tolist()))
        found[folder.name] = entry
    for name, entry in found.items():
        if name == BASELINE or BASELINE not in found:
            continue
        entry["vs_baseline"] = {}
        for pattern in EVAL_KEYS:
            mine, theirs = steps[name][pattern], steps[BASELINE][pattern]
            shared = sorted(set(mine) & set(theirs))
            if not shared or found[name]["budget"] != found[BASELINE]["budget"]:
                continue  # no seeds in common, or budgets that make "unsolved" mean different things
            x, y = np.array([mine[s] for s in shared]), np.array([theirs[s] for s in shared])
            entry["vs_baseline"][pattern] = {
                "seeds": shared,
                "wins": int((x < y).sum()),
                "ties": int((x == y).sum()),
                "losses": int((x > y).sum()),
                "mean_difference": dataclasses.asdict(paired_difference(x, y, "mean", reps)),
                "median_difference": dataclasses.asdict(paired_difference(x, y, "median", reps)),
            }
    return {
        "protocol": {
            "env": env,
            "eval_every": EVAL_EVERY,
            "eval_episodes": EVAL_EPISODES,
            "eval_seed": "training seed + survive.evaluation.EVAL_SEED_OFFSET",
            "solved_at": threshold,
            "unsolved": "counted at the budget in medians (then lower bounds) and paired differences",
            "difference": "variant - default steps-to-solve per seed; negative = the variant is faster",
            "results": str(root),
        },
        "variants": found,
        "versions": versions(),
    }


def _read_variants(path: Path | None) -> dict[str, dict[str, Any]]:
    if path is None:
        return {}
    variants = json.loads(path.read_text())
    if not isinstance(variants, dict) or not all(isinstance(v, dict) for v in variants.values()):
        raise SystemExit(f"{path}: expected a JSON object of name -> {{preset, field: value}}")
    for name, variant in variants.items():
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            raise SystemExit(f"{path}: variant name {name!r} must be letters, digits, '_', '.' or '-' (a folder name)")
        if name in VARIANTS and VARIANTS[name] != variant:
            raise SystemExit(f"{path}: {name!r} is already a variant of tuning.py with other changes; rename it")
    return variants


if __name__ == "__main__":
    raise SystemExit(main())
