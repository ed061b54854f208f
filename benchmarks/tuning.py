"""Ablations of the default: steps-to-solve of named variants of SurviveConfig on CartPole-v1.

Each variant changes the default in one respect (or is the paper-literal preset). The exploration
that chose the defaults is recorded in results/tuning_exploration.json. Protocol as in
sample_efficiency.py: greedy evaluation of 20 episodes on an env seeded apart from training, every
250 training steps; solved = first evaluation whose mean return reaches 475.

    python benchmarks/tuning.py --seeds 5 --budget 5000 [--only default,paper]
Writes benchmarks/results/tuning.json (variants already there are kept unless rerun).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "tuning.json"

VARIANTS: dict[str, dict] = {
    "default": {},
    "paper": {"preset": "paper"},
    "no_backup": {"danger_bootstrap": False},
    "greedy": {"planner": "greedy"},
    "plans_128x15_uniform": {"plan_sequences": 128, "plan_horizon": 15, "plan_persistence": 0.0},
    "no_persistence": {"plan_persistence": 0.0},
    "no_warm_start": {"plan_warm_start": False},
    "gradient_steps_50": {"transition_gradient_steps": 50, "danger_gradient_steps": 50},
    "reverse_horizon_20": {"reverse_horizon": 20},
    "forget_danger": {"keep_danger_memory": False},
}


def run_one(args: tuple[str, dict, int, int]) -> dict:
    import gymnasium as gym
    import torch

    from survive import Survive, SurviveConfig
    from survive.evaluation import learning_curve

    torch.set_num_threads(1)
    name, variant, seed, budget = args
    variant = dict(variant)
    config = SurviveConfig.paper() if variant.pop("preset", None) == "paper" else SurviveConfig()
    agent = Survive("CartPole-v1", config=config.replace(**variant), seed=seed)
    points = learning_curve(
        agent, gym.make("CartPole-v1"), budget, 250, 20, eval_seed=10_000 + seed, stop_at_return=475
    )
    solved = points[-1]["eval_return_mean"] >= 475
    return {
        "variant": name,
        "seed": seed,
        "steps_to_solve": points[-1]["timesteps"] if solved else None,
        "train_s": points[-1]["train_s"],
        "failures": agent.failures,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--budget", type=int, default=5000)
    parser.add_argument("--only", default="", help="comma-separated variant names (default: all)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    names = args.only.split(",") if args.only else list(VARIANTS)
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"variants": {}}
    tasks = [(n, VARIANTS[n], s, args.budget) for n in names for s in range(args.seeds)]
    runs: dict[str, list[dict]] = {n: [] for n in names}
    with ProcessPoolExecutor(args.workers) as pool:
        for run in pool.map(run_one, tasks):
            runs[run["variant"]].append(run)
            print(run, file=sys.stderr, flush=True)
    for name in names:
        steps = [r["steps_to_solve"] for r in runs[name]]
        solved = [s for s in steps if s is not None]
        results["variants"][name] = {
            "changes": {k: list(v) if isinstance(v, tuple) else v for k, v in VARIANTS[name].items()},
            "seeds": args.seeds,
            "budget": args.budget,
            "solved": len(solved),
            # unsolved runs count at the budget, so the median never flatters
            "median_steps_to_solve": statistics.median([s if s is not None else args.budget for s in steps]),
            "steps_to_solve": steps,
            "median_train_s": statistics.median(r["train_s"] for r in runs[name]),
        }
        print(name, results["variants"][name], flush=True)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
