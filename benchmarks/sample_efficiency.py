"""Sample efficiency of Survive's default config on CartPole-v1 (issue: the core library's targets).

Protocol: train one seed at a time; after every 250 training steps, evaluate greedily over 20 episodes
on an env seeded apart from training (seed + 10000). Steps-to-solve = the first evaluation point whose
mean return reaches the env's reward threshold (475). Wall-clock to solve counts training only.
Predict latency = median time of ``predict(obs, deterministic=True)`` on one observation, measured on
each seed's final agent over visited states.

    python benchmarks/sample_efficiency.py [--seeds 10] [--budget 5000] [--workers 1]

Writes benchmarks/results/sample_efficiency.json. Use --workers 1 for wall-clock numbers: two runs
sharing two cores slow each other.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "sample_efficiency.json"
EVAL_EVERY, EVAL_EPISODES, EVAL_SEED_OFFSET = 250, 20, 10_000


def run_seed(args: tuple[int, int]) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch

    from survive import Survive
    from survive.evaluation import learning_curve

    torch.set_num_threads(1)
    seed, budget = args
    agent = Survive("CartPole-v1", seed=seed)
    eval_env = gym.make("CartPole-v1")
    threshold = eval_env.spec.reward_threshold
    curve = learning_curve(agent, eval_env, budget, EVAL_EVERY, EVAL_EPISODES, seed + EVAL_SEED_OFFSET, threshold)
    solved = curve[-1]["eval_return_mean"] >= threshold

    states = agent.replay.view("states")[-200:]
    latencies = []
    for obs in states:
        start = time.perf_counter()
        agent.predict(obs, deterministic=True)
        latencies.append(time.perf_counter() - start)
    return {
        "seed": seed,
        "solved": solved,
        "steps_to_solve": curve[-1]["timesteps"] if solved else None,
        "train_s_to_solve": curve[-1]["train_s"] if solved else None,
        "failures": agent.failures,
        "episodes": agent.episodes,
        "predict_ms_median": float(np.median(latencies) * 1e3),
        "curve": curve,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1")
    parser.add_argument("--budget", type=int, default=5000, help="training steps per seed at most")
    parser.add_argument("--workers", type=int, default=1, help="seeds run in parallel (1 for clean timings)")
    args = parser.parse_args()

    import gymnasium
    import torch

    import survive
    from survive import SurviveConfig

    with ProcessPoolExecutor(args.workers) as pool:
        runs = []
        for run in pool.map(run_seed, [(s, args.budget) for s in range(args.seeds)]):
            runs.append(run)
            print(
                f"seed {run['seed']}: steps to solve {run['steps_to_solve']}, train s {run['train_s_to_solve']}, "
                f"predict {run['predict_ms_median']:.3f} ms",
                file=sys.stderr,
                flush=True,
            )
    solved = [r for r in runs if r["solved"]]
    # an unsolved seed counts at the budget, so the median never flatters
    steps = [r["steps_to_solve"] if r["solved"] else args.budget for r in runs]
    summary = {
        "protocol": {
            "env": "CartPole-v1",
            "seeds": list(range(args.seeds)),
            "budget": args.budget,
            "eval_every": EVAL_EVERY,
            "eval_episodes": EVAL_EPISODES,
            "eval_seed": f"seed + {EVAL_SEED_OFFSET}",
            "solved_at": 475.0,
            "workers": args.workers,
        },
        "solved": len(solved),
        "median_steps_to_solve": statistics.median(steps),
        "steps_to_solve": [r["steps_to_solve"] for r in runs],
        "median_train_s_to_solve": statistics.median(r["train_s_to_solve"] for r in solved) if solved else None,
        "median_predict_ms": statistics.median(r["predict_ms_median"] for r in runs),
        "config": SurviveConfig().to_dict(),
        "versions": {
            "survive": survive.__version__,
            "torch": torch.__version__,
            "gymnasium": gymnasium.__version__,
            "python": platform.python_version(),
        },
        "machine": f"{platform.machine()}, {__import__('os').cpu_count()} CPUs",
        "runs": runs,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k not in ("runs", "config")}, indent=2))


if __name__ == "__main__":
    main()
