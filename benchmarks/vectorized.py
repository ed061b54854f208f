"""Learning from n copies of an env at once (``Survive(make_vec_env(env, n_envs=n))``): what it does to
steps, failures and seconds to solve, against one env.

Each (n, seed) run trains Survive's default config on ``make_vec_env(env, n_envs=n)`` (copy i seeded
seed + i) and, every --eval-every steps of all copies together, plays --episodes greedy episodes with
predict's state passed back on envs seeded seed + 10,000, until the mean return reaches the env's
reward threshold or the budget is spent. Recorded: steps (all copies' together) and failures before
solving, training seconds before solving (evaluations excluded), and the seconds spent deciding and
training over the run. n = 1 is the default agent on one env, step for step.

    python benchmarks/vectorized.py [--env CartPole-v1] [--n-envs 1,4,8] [--seeds 100-109] [--budget 3000]
        [--workers 2]

Writes benchmarks/results/vectorized_<env>.json (--name: vectorized_<name>.json), built from one file per
run in results/vectorized_<env>/, each written as its run finishes: a rerun of the same command goes on
with the runs not yet done, and refuses a folder run with other settings (use another --name).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from units import finished_units, save_unit

from survive.files import write_whole

RESULTS = Path(__file__).parent / "results"


def run(env_id: str, n_envs: int, seed: int, budget: int, eval_every: int, episodes: int) -> dict[str, Any]:
    """One agent on n copies, evaluated every ``eval_every`` steps until solved or ``budget``."""
    from speed import timed  # benchmarks/, where this script runs from
    from stable_baselines3.common.env_util import make_vec_env

    from survive import Survive
    from survive.envs import env_spec
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate

    threshold = float(env_spec(env_id).reward_threshold)
    agent = Survive(make_vec_env(env_id, n_envs=n_envs), seed=seed)
    spent = {"deciding_s": 0.0, "training_s": 0.0}
    agent.policy.decide_each = timed(agent.policy.decide_each, spent, "deciding_s")  # type: ignore[method-assign]
    agent.models.update = timed(agent.models.update, spent, "training_s")  # type: ignore[method-assign]
    row: dict[str, Any] = {"n_envs": n_envs, "seed": seed, "points": [], "solved_at": None}
    train_s = 0.0
    while agent.num_timesteps < budget:
        start = time.perf_counter()
        agent.learn(eval_every, reset_num_timesteps=False)
        train_s += time.perf_counter() - start
        returns = evaluate(agent, env_id, episodes, seed=seed + EVAL_SEED_OFFSET)
        point = {"steps": agent.num_timesteps, "failures": agent.failures, "train_s": round(train_s, 3),
                 "return_mean": float(returns.mean())}  # fmt: skip
        row["points"].append(point)
        if point["return_mean"] >= threshold:
            row["solved_at"] = point
            break
    row.update({k: round(v, 3) for k, v in spent.items()})
    row["steps"] = agent.num_timesteps
    return row


def summary(rows: list[dict[str, Any]], budget: int) -> dict[str, Any]:
    """Medians over one n's seeds; an unsolved run counts at the budget (steps) and at its run's end
    (failures, seconds), so a median with one is a lower bound."""
    solved = [r["solved_at"] for r in rows]
    last = [r["points"][-1] for r in rows]
    return {
        "runs": len(rows),
        "solved": sum(s is not None for s in solved),
        "median_steps_to_solve": statistics.median(s["steps"] if s else budget for s in solved),
        "median_failures_before_solve": statistics.median((s or end)["failures"] for s, end in zip(solved, last)),
        "median_train_s_to_solve": statistics.median((s or end)["train_s"] for s, end in zip(solved, last)),
        "lower_bound": any(s is None for s in solved),
        "deciding_ms_per_step": statistics.median(1e3 * r["deciding_s"] / r["steps"] for r in rows),
        "training_ms_per_step": statistics.median(1e3 * r["training_s"] / r["steps"] for r in rows),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--n-envs", default="1,4,8", help="comma-separated copy counts")
    parser.add_argument("--seeds", default="100-109", help="a range (100-109) or a list (100,101)")
    parser.add_argument("--budget", type=int, default=3_000, help="steps of all copies together")
    parser.add_argument("--eval-every", type=int, default=250)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--name", help="results/vectorized_<name>.json (default: the env id)")
    args = parser.parse_args(argv)
    from survive.compare.runs import parse_seeds
    from survive.compare.versions import versions

    counts = [int(n) for n in args.n_envs.split(",")]
    seeds = parse_seeds(args.seeds)
    protocol = {
        "env": args.env,
        "seeds": seeds,
        "budget": args.budget,
        "eval_every": args.eval_every,
        "episodes": args.episodes,
        "evaluation": "greedy, predict's state passed back, envs seeded training seed + 10,000",
        "workers": args.workers,
    }
    name = args.name or args.env.replace("/", "_").replace(":", "_")
    out = RESULTS / f"vectorized_{name}.json"
    # what every run's file must share: all but the seed list (workers too: they share the machine's cores)
    settings = {k: v for k, v in protocol.items() if k != "seeds"}
    done = finished_units(out.with_suffix(""), settings)
    jobs = {
        f"n{n}_seed{seed}": (args.env, n, seed, args.budget, args.eval_every, args.episodes)
        for n in counts
        for seed in seeds
    }
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {pool.submit(run, *job): unit for unit, job in jobs.items() if unit not in done}
        for future in as_completed(futures):
            done[futures[future]] = save_unit(out.with_suffix(""), futures[future], settings, future.result())
    rows = [done[unit] for unit in jobs]
    result = {
        "protocol": protocol,
        "n_envs": {str(n): summary([r for r in rows if r["n_envs"] == n], args.budget) for n in counts},
        "runs": rows,
        "versions": versions(),
    }
    write_whole(out, json.dumps(result, indent=2) + "\n")
    for n, s in result["n_envs"].items():
        bound = "≥ " if s["lower_bound"] else ""
        print(
            f"n_envs {n}: solved {s['solved']}/{s['runs']}, steps {bound}{s['median_steps_to_solve']:.0f}, "
            f"failures {bound}{s['median_failures_before_solve']:.0f}, training {bound}"
            f"{s['median_train_s_to_solve']:.1f} s; per step: deciding {s['deciding_ms_per_step']:.2f} ms, "
            f"training {s['training_ms_per_step']:.2f} ms"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
