"""What the danger shield adds to each decision: the time of ``DangerShield.check`` on one observation.

For each env, a shield learns from --steps steps of random play through it (so its models are trained
and it does intervene), then checks --checks proposals at states that play visited, one call at a
time, on one torch thread; the median and 90th percentile are reported, with the share of checks
that replaced the action. The issue's target is <= 1 ms per decision.

    python benchmarks/shield_latency.py [--envs CartPole-v1,InvertedPendulum-v5,Hopper-v5] [--steps 2000]

Writes benchmarks/results/shield_latency.json. Timings on a shared machine are noisy: the file says
what else ran (the load average) beside each env's numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results"


def measure(env_id: str, steps: int, checks: int, seed: int = 0) -> dict:
    import gymnasium as gym

    from survive.shield import SurviveShield

    env = SurviveShield(gym.make(env_id), seed=seed)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    visited = []
    for _ in range(steps):
        visited.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    rng = np.random.default_rng(seed)
    picks = rng.choice(len(visited), size=checks)
    times, replaced = [], 0
    for i in picks:
        proposal = env.action_space.sample()
        start = time.perf_counter()
        _, report = env.screen(visited[i], proposal)
        times.append(time.perf_counter() - start)
        replaced += int(report["replaced"])
    ms = np.array(times) * 1e3
    return {
        "env": env_id,
        "candidates": env.shield.survive.actions.n_candidates,
        "horizon": env.shield.horizon,
        "training_steps": steps,
        "training_failures": env.failures,
        "checks": checks,
        "median_ms": round(float(np.median(ms)), 3),
        "p90_ms": round(float(np.percentile(ms, 90)), 3),
        "replaced_share": round(replaced / checks, 3),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", default="CartPole-v1,InvertedPendulum-v5,Hopper-v5")
    parser.add_argument("--steps", type=int, default=2_000, help="random steps the shield learns from first")
    parser.add_argument("--checks", type=int, default=500, help="timed checks per env")
    args = parser.parse_args(argv)

    import torch

    from survive.compare.versions import versions

    torch.set_num_threads(1)
    rows = [measure(env_id, args.steps, args.checks) for env_id in args.envs.split(",")]
    for row in rows:
        print(
            f"{row['env']:>22}: {row['median_ms']:.2f} ms median, {row['p90_ms']:.2f} ms p90 per check "
            f"({row['candidates']} candidates, {row['horizon']} steps ahead; {row['replaced_share']:.0%} replaced)"
        )
    out = RESULTS / "shield_latency.json"
    out.write_text(json.dumps({"rows": rows, "versions": versions()}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
