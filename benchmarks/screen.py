"""A quick screen of config variants: train each on a few seeds for a fixed budget, evaluate once.

Each variant is SurviveConfig fields changed from the default (and optionally the env's Box actions
discretized into ``bins`` per dimension by ``gymnasium.wrappers.DiscretizeAction``); it trains for
--steps steps on each seed, then plays --episodes greedy episodes with predict's state dropped (SB3's
README loop) on an env seeded training seed + 10,000.

Without --variant, the screen of how to act in a Box action space (``BOX_ACTIONS``):

- ``grid``: native Box actions, random actions and first-round sequences on {-1, 0, 1}^d (the default);
- ``uniform``: native Box actions, random actions and sequences anywhere in the box;
- ``bins3_conditioned``: ``DiscretizeAction(env, 3)`` and one action-conditioned network (one-hot);
- ``bins3_per_action``: ``DiscretizeAction(env, 3)`` and the paper's one network per action.

    python benchmarks/screen.py [--env InvertedPendulum-v5] [--seeds 10] [--steps 2000] [--workers 2]
        [--variant NAME='{"field": value}' ...] [--name box_actions]

Writes benchmarks/results/screen_<name>.json: per variant and seed the mean return, training failures
and training seconds. A screen, not the benchmark of record (that is sample_efficiency.py): one
evaluation after a fixed budget says which variant plays better after so many steps, not when each solved.

The summary is built from one file per run in results/screen_<name>/, each written as its run finishes:
a rerun of the same command goes on with the runs not yet done, and refuses a folder run with other
settings or another definition of a variant (use another --name).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from units import finished_units, save_unit

from survive.files import write_whole

BOX_ACTIONS: dict[str, dict[str, Any]] = {
    "grid": {"config": {}, "bins": None},
    "uniform": {"config": {"plan_box_sampling": "uniform"}, "bins": None},
    "bins3_conditioned": {"config": {"transition_model": "conditioned"}, "bins": 3},
    "bins3_per_action": {"config": {"transition_model": "per_action"}, "bins": 3},
}
RESULTS = Path(__file__).parent / "results"


def run(variant: str, spec: dict[str, Any], env_id: str, seed: int, steps: int, episodes: int) -> dict[str, Any]:
    """Train one variant ({"config": fields, "bins": None or int}) on one seed and evaluate it stateless."""
    import gymnasium as gym
    from gymnasium.wrappers import DiscretizeAction

    from survive import Survive, SurviveConfig
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate

    def make() -> gym.Env:
        env = gym.make(env_id)
        return DiscretizeAction(env, bins=spec["bins"]) if spec["bins"] else env

    agent = Survive(make(), config=SurviveConfig(**spec["config"]), seed=seed)
    start = time.perf_counter()
    agent.learn(steps)
    train_s = time.perf_counter() - start
    envs = [make() for _ in range(episodes)]  # all episodes at once: one predict call per step
    returns = evaluate(agent, envs, episodes, seed=seed + EVAL_SEED_OFFSET, pass_state=False)
    return {
        "variant": variant,
        "seed": seed,
        "return_mean": float(returns.mean()),
        "failures": agent.failures,
        "episodes": agent.episodes,
        "train_s": round(train_s, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="InvertedPendulum-v5")
    parser.add_argument("--seeds", default="10", help="a count (10: seeds 0-9), a list (3,7) or a range (100-109)")
    parser.add_argument("--steps", type=int, default=2_000, help="training steps per run")
    parser.add_argument("--episodes", type=int, default=10, help="greedy stateless episodes after training")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=JSON",
        help='a variant: SurviveConfig fields as JSON, plus "bins" to discretize Box actions (repeatable)',
    )
    parser.add_argument("--name", default="box_actions", help="the screen's name: results/screen_<name>.json")
    args = parser.parse_args(argv)
    variants = BOX_ACTIONS if not args.variant else dict(_variant(text) for text in args.variant)

    from survive.compare.runs import parse_seeds
    from survive.compare.versions import versions

    seeds = parse_seeds(args.seeds)
    protocol = {
        "env": args.env,
        "seeds": seeds,
        "steps": args.steps,
        "episodes": args.episodes,
        "evaluation": "greedy, predict's state dropped, env seeded training seed + 10,000",
    }
    out = RESULTS / f"screen_{args.name}.json"
    settings = {k: v for k, v in protocol.items() if k != "seeds"}  # what every run's file must share
    listed = json.loads(json.dumps(variants))  # as a file gives them back
    done = finished_units(
        out.with_suffix(""),
        settings,
        ("variant",),
        lambda row, own: listed.get(row["variant"], own["variant"]) == own["variant"],
    )
    jobs = {
        f"{name}__seed{seed}": (name, spec, args.env, seed, args.steps, args.episodes)
        for name, spec in variants.items()
        for seed in seeds
    }
    with ProcessPoolExecutor(args.workers) as pool:  # Survive picks its own thread count (survive.threads)
        futures = {pool.submit(run, *job): unit for unit, job in jobs.items() if unit not in done}
        for future in as_completed(futures):
            unit = futures[future]
            its = {**settings, "variant": variants[jobs[unit][0]]}  # the variant's definition beside the rest
            done[unit] = save_unit(out.with_suffix(""), unit, its, future.result())
    rows = [done[unit] for unit in jobs]
    summary: dict[str, Any] = {"protocol": protocol, "variants": {}, "versions": versions()}
    for variant, spec in variants.items():
        mine = [r for r in rows if r["variant"] == variant]
        returns = np.array([r["return_mean"] for r in mine])
        summary["variants"][variant] = {
            **spec,
            "mean_return": float(returns.mean()),
            "seeds_at_950": int((returns >= 950).sum()),
            "median_failures": float(np.median([r["failures"] for r in mine])),
            "median_train_s": float(np.median([r["train_s"] for r in mine])),
            "runs": mine,
        }
    write_whole(out, json.dumps(summary, indent=2) + "\n")
    for variant, v in summary["variants"].items():
        print(f"{variant:>18}: mean return {v['mean_return']:.0f}, {v['seeds_at_950']}/{len(seeds)} at >= 950, "
              f"median failures {v['median_failures']:.0f}, median train {v['median_train_s']:.1f} s")  # fmt: skip
    return 0


def _variant(text: str) -> tuple[str, dict[str, Any]]:
    """'greedy={"planner": "greedy"}' -> ("greedy", {"config": {...}, "bins": None})."""
    name, _, fields = text.partition("=")
    config = json.loads(fields or "{}")
    return name, {"config": {k: v for k, v in config.items() if k != "bins"}, "bins": config.get("bins")}


if __name__ == "__main__":
    raise SystemExit(main())
