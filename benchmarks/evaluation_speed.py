"""Batched against one-episode-at-a-time evaluation: the same returns, and how much faster.

Protocol: train Survive (default config) for ``--steps`` steps on each seed; then play ``--episodes``
greedy episodes on envs seeded seed + EVAL_SEED_OFFSET + i, once one episode after another in one env
and once all at once (one env per episode, one ``predict`` call per step for the batch), both calling
patterns (predict's state passed back, and dropped). Every pair is timed in the same process, one
after the other, so the ratio holds even on a loaded machine; the returns must be identical.

    python benchmarks/evaluation_speed.py [--seeds 0,1,2] [--steps 1500] [--episodes 20] [--name NAME]

Writes benchmarks/results/evaluation_speed.json (--name: evaluation_speed_<name>.json), built from one file
per seed in the folder of that name, each written as its seed finishes: a rerun of the same command goes
on with the seeds not yet run, and refuses a folder run with other settings (use another --name).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from units import finished_units, save_unit

from survive.files import write_whole

RESULTS = Path(__file__).parent / "results"


def measure(seed: int, steps: int, episodes: int) -> dict:
    import gymnasium as gym
    import numpy as np

    from survive import Survive
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate, make_eval_envs

    agent = Survive("CartPole-v1", seed=seed).learn(steps)
    result: dict = {"seed": seed}
    for name, pass_state in (("state_passed", True), ("stateless", False)):
        timed = {}
        forms = {"one_by_one": gym.make("CartPole-v1"), "batched": make_eval_envs("CartPole-v1", episodes)}
        for form, envs in forms.items():
            start = time.perf_counter()
            returns = evaluate(agent, envs, episodes, seed + EVAL_SEED_OFFSET, pass_state=pass_state)
            timed[form] = (time.perf_counter() - start, returns)
        (slow, slow_returns), (fast, fast_returns) = timed["one_by_one"], timed["batched"]
        result[name] = {
            "one_by_one_s": round(slow, 3),
            "batched_s": round(fast, 3),
            "speedup": round(slow / fast, 2),
            "return_mean": float(fast_returns.mean()),
            "identical_returns": bool(np.array_equal(slow_returns, fast_returns)),
        }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="0,1,2", help="training seeds, comma-separated")
    parser.add_argument("--steps", type=int, default=1500, help="training steps of each agent")
    parser.add_argument("--episodes", type=int, default=20, help="greedy episodes per evaluation")
    parser.add_argument("--name", help="results/evaluation_speed_<name>.json (default: evaluation_speed.json)")
    args = parser.parse_args()
    protocol = {"env": "CartPole-v1", "train_steps": args.steps, "episodes": args.episodes, "planner": "default"}
    out = RESULTS / (f"evaluation_speed_{args.name}.json" if args.name else "evaluation_speed.json")
    seeds = [int(s) for s in args.seeds.split(",")]
    done = finished_units(out.with_suffix(""), protocol)
    for seed in seeds:
        if f"seed{seed}" not in done:
            row = measure(seed, args.steps, args.episodes)
            done[f"seed{seed}"] = save_unit(out.with_suffix(""), f"seed{seed}", protocol, row)
            print(row, file=sys.stderr, flush=True)
    runs = [done[f"seed{seed}"] for seed in seeds]
    summary = {
        pattern: {
            "median_speedup": statistics.median(run[pattern]["speedup"] for run in runs),
            "all_identical": all(run[pattern]["identical_returns"] for run in runs),
        }
        for pattern in ("state_passed", "stateless")
    }
    write_whole(out, json.dumps({"protocol": protocol, "summary": summary, "runs": runs}, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
