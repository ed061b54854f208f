"""Planners side by side on the same trained models: return from scratch (stateless) and with the plan
passed back, against the latency of one decision.

Protocol: train one agent per seed with TRAINED_WITH for ``--steps`` steps; then, for each planner
variant (config fields changed on that agent's config, the models untouched), play ``--episodes``
greedy episodes on an env seeded seed + EVAL_SEED_OFFSET, once with ``predict``'s state passed back
(SB3's ``evaluate_policy``) and once with the plain ``action, _ = model.predict(obs)`` loop; latency is
the median time of ``predict(obs, deterministic=True)`` on one observation over 200 visited states.

    python benchmarks/planners.py [--seeds 0,1,2] [--steps 1500] [--episodes 10] [--only NAME,...] [--name NAME]

Writes benchmarks/results/planners.json (--name: planners_<name>.json) whole after each variant. A variant
already there is kept and not run again, so a rerun of the same command goes on with the variants not yet
run (and trains the agents only if one is left); a file of another protocol, or with another definition of
a variant asked for, is refused (use another --name).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from survive.files import write_whole

RESULTS = Path(__file__).parent / "results"

TRAINED_WITH = {"planner": "shooting", "plan_sequences": 64, "plan_horizon": 30, "plan_greedy_rollouts": False}
"""The agents are trained with the previous round's default planner: 64 random 30-step sequences, warm-started."""

VARIANTS: dict[str, dict] = {
    "greedy": {"planner": "greedy"},
    "shooting_64x30": {},
    "shooting_256x30": {"plan_sequences": 256},
    "shooting_64x30_d0.9": {"plan_discount": 0.9},
    "shooting_64x30_d0.95": {"plan_discount": 0.95},
    "shooting_64x20": {"plan_horizon": 20},
    "shooting_32x15": {"plan_sequences": 32, "plan_horizon": 15},
    "shooting_64x15": {"plan_horizon": 15},
    "shooting_128x15": {"plan_sequences": 128, "plan_horizon": 15},
    "shooting_64x10": {"plan_horizon": 10},
    "shooting_128x10": {"plan_sequences": 128, "plan_horizon": 10},
    "cem_32x15x3": {"planner": "cem", "plan_sequences": 32, "plan_horizon": 15, "plan_iterations": 3, "plan_elites": 4},
    "cem_64x15x2": {"planner": "cem", "plan_sequences": 64, "plan_horizon": 15, "plan_iterations": 2, "plan_elites": 8},
    "shooting_64x30_g": {"plan_greedy_rollouts": True},
    "shooting_32x30_g": {"plan_sequences": 32, "plan_greedy_rollouts": True},
    "shooting_64x20_g": {"plan_horizon": 20, "plan_greedy_rollouts": True},
}
"""name -> fields changed on TRAINED_WITH for playing (the models untouched); _g: with greedy rollouts."""


def train(seed: int, steps: int):
    from survive import Survive

    return Survive("CartPole-v1", seed=seed, **TRAINED_WITH).learn(steps)


def measure(agent, changes: dict, seed: int, episodes: int) -> dict:
    import numpy as np

    from survive.evaluation import EVAL_SEED_OFFSET, evaluate, make_eval_envs

    agent.set_planning(**changes)
    result: dict = {}
    for name, pass_state in (("state", True), ("stateless", False)):
        envs = make_eval_envs("CartPole-v1", episodes)  # all episodes at once: one predict call per step
        returns = evaluate(agent, envs, episodes, seed + EVAL_SEED_OFFSET, pass_state=pass_state)
        result[f"return_mean_{name}"] = float(returns.mean())
        result[f"solved_episodes_{name}"] = int((returns >= 500).sum())
    latencies = []
    for obs in agent.replay.view("states")[-200:]:
        start = time.perf_counter()
        agent.predict(obs, deterministic=True)
        latencies.append(time.perf_counter() - start)
    result["predict_ms"] = float(np.median(latencies) * 1e3)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="0,1,2", help="training seeds, comma-separated")
    parser.add_argument("--steps", type=int, default=1500, help="training steps of each agent (default config)")
    parser.add_argument("--episodes", type=int, default=10, help="greedy episodes per variant and calling pattern")
    parser.add_argument("--only", default="", help="comma-separated variant names (default: all)")
    parser.add_argument("--variants-file", type=Path, default=None, help="JSON {name: {field: value}} to add")
    parser.add_argument("--name", help="results/planners_<name>.json (default: planners.json)")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    variants = dict(VARIANTS)
    if args.variants_file is not None:
        variants.update(json.loads(args.variants_file.read_text()))
    names = args.only.split(",") if args.only else list(variants)
    seeds = [int(s) for s in args.seeds.split(",")]
    protocol = {
        "env": "CartPole-v1",
        "train_steps": args.steps,
        "episodes": args.episodes,
        "seeds": seeds,
        "trained_with": TRAINED_WITH,
    }
    out = RESULTS / (f"planners_{args.name}.json" if args.name else "planners.json")
    results = _previous(out, protocol, {name: variants[name] for name in names})
    todo = [name for name in names if name not in results["variants"]]
    if not todo:
        print(f"{out} has every variant asked for already", file=sys.stderr)
    agents = {seed: train(seed, args.steps) for seed in seeds} if todo else {}
    base = {seed: agent.config for seed, agent in agents.items()}
    for name in todo:
        runs = []
        for seed, agent in agents.items():
            agent.config = base[seed]
            runs.append({"seed": seed, **measure(agent, variants[name], seed, args.episodes)})
            print(name, runs[-1], file=sys.stderr, flush=True)
        results["variants"][name] = {
            "changes": variants[name],
            "runs": runs,
            **{
                key: statistics.median(r[key] for r in runs)
                for key in ("return_mean_state", "return_mean_stateless", "predict_ms")
            },
        }
        write_whole(out, json.dumps(results, indent=2) + "\n")


def _previous(out: Path, protocol: dict, variants: dict[str, dict]) -> dict:
    """What ``out`` holds already, to go on from, or a new file's start. One that does not parse (cut by a kill
    before it was written whole) starts over; one of another protocol (its note aside), or holding one of
    ``variants`` defined otherwise (as played: over TRAINED_WITH), stops the run rather than mix the two."""
    if not out.exists():
        return {"variants": {}, "protocol": protocol}
    try:
        results = json.loads(out.read_text())
        stored = {k: v for k, v in results["protocol"].items() if k != "note"}
        kept = {name: variant["changes"] for name, variant in results["variants"].items()}
    except (ValueError, KeyError, TypeError, AttributeError):
        print(f"{out} does not parse (cut off by a kill?): every variant runs again", flush=True)
        return {"variants": {}, "protocol": protocol}
    if stored != json.loads(json.dumps(protocol)):
        raise SystemExit(f"{out} was run with another protocol ({stored}, not {protocol}): use another --name")
    for name, changes in json.loads(json.dumps(variants)).items():
        if name in kept and {**TRAINED_WITH, **kept[name]} != {**TRAINED_WITH, **changes}:
            raise SystemExit(f"{out} has {name} as {kept[name]}, not {changes}: use another --name")
    return results


if __name__ == "__main__":
    main()
