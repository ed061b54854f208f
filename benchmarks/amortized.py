"""The amortized planner (``amortized=True``): how often its policy acts alone, how often it disagrees
with the planner, and what acting alone does to the return and to the seconds an evaluation takes.

Each seed trains one agent with ``amortized=True`` (its training is the default's, step for step: the
policy learns on the side), then plays --episodes greedy episodes at each confidence, with predict's
state passed back and dropped, on envs seeded training seed + 10,000. Confidence 1.0 is the planner
alone (a policy is never that sure). Disagreement: on the states the planner visited (confidence 1.0,
state dropped), the share where the policy is confident and its action is not the planner's.

    python benchmarks/amortized.py [--env CartPole-v1] [--seeds 100-109] [--steps 3000] [--episodes 10]
        [--confidences 1.0,0.95,0.9,0.75] [--workers 2] [--name NAME]

Writes benchmarks/results/amortized_<env>.json (--name: amortized_<name>.json), built from one file per
seed in results/amortized_<env>/, each written as its seed finishes: a rerun of the same command goes on
with the seeds not yet run, and refuses a folder run with other settings (use another --name).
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

RESULTS = Path(__file__).parent / "results"


def run(env_id: str, seed: int, steps: int, episodes: int, confidences: list[float]) -> dict[str, Any]:
    """Train one amortized agent, then evaluate it at each confidence both ways."""
    import gymnasium as gym

    from survive import Survive
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate

    agent = Survive(env_id, seed=seed, amortized=True)
    start = time.perf_counter()
    agent.learn(steps)
    row: dict[str, Any] = {"seed": seed, "train_s": round(time.perf_counter() - start, 2), "failures": agent.failures}
    counts = {"rows": 0, "alone": 0}

    def counting(decide: Any) -> Any:
        def counted(models: Any, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            chosen, alone = decide(models, states)
            counts["rows"] += len(states)
            counts["alone"] += int(alone.sum())
            return chosen, alone

        return counted

    row["modes"] = []
    for confidence in confidences:
        agent.set_planning(plan_amortized_confidence=confidence)  # a new policy object, at this confidence
        agent.policy.amortized = counting(agent.policy.amortized)  # type: ignore[method-assign]
        for pass_state in (True, False):
            counts.update(rows=0, alone=0)
            envs = [gym.make(env_id) for _ in range(episodes)]
            start = time.perf_counter()
            returns = evaluate(agent, envs, episodes, seed=seed + EVAL_SEED_OFFSET, pass_state=pass_state)
            row["modes"].append(
                {
                    "confidence": confidence,
                    "pass_state": pass_state,
                    "return_mean": float(returns.mean()),
                    "alone_share": counts["alone"] / max(1, counts["rows"]),
                    "eval_s": round(time.perf_counter() - start, 2),
                }
            )
    row["disagreement"] = _disagreement(agent, env_id, seed + EVAL_SEED_OFFSET)
    return row


def _disagreement(agent: Any, env_id: str, seed: int) -> dict[str, float]:
    """On one planner-played episode's states: where the policy is confident at each confidence, the
    share of its actions the planner does not take."""
    import gymnasium as gym

    agent.set_planning(plan_amortized_confidence=1.0)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    visited, planned = [], []
    done = False
    while not done:
        action, _ = agent.predict(obs, deterministic=True)
        visited.append(np.asarray(obs, np.float32).reshape(-1))
        planned.append(int(action))
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    states, planned_actions = np.stack(visited), np.array(planned)
    logits = agent.models.snapshot().policy_logits(states)
    chosen = logits.argmax(axis=1)
    probabilities = np.exp(logits - logits.max(axis=1, keepdims=True))
    top = (probabilities / probabilities.sum(axis=1, keepdims=True)).max(axis=1)
    out = {"states": float(len(states)), "agree_overall": float((chosen == planned_actions).mean())}
    for confidence in (0.95, 0.9, 0.75):
        sure = top >= confidence
        out[f"confident_share_{confidence}"] = float(sure.mean())
        out[f"disagree_where_confident_{confidence}"] = (
            float((chosen[sure] != planned_actions[sure]).mean()) if sure.any() else 0.0
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--seeds", default="100-109", help="a count, a list (100,101) or a range (100-109)")
    parser.add_argument("--steps", type=int, default=3_000)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--confidences", default="1.0,0.95,0.9,0.75")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--name", help="results/amortized_<name>.json (default: the env id)")
    args = parser.parse_args(argv)
    from survive.compare.runs import parse_seeds
    from survive.compare.versions import versions

    seeds = parse_seeds(args.seeds)
    confidences = [float(c) for c in args.confidences.split(",")]
    protocol = {
        "env": args.env,
        "seeds": seeds,
        "steps": args.steps,
        "episodes": args.episodes,
        "evaluation": "greedy, env seeded training seed + 10,000; confidence 1.0 is the planner alone",
    }
    name = args.name or args.env.replace("/", "_").replace(":", "_")
    out = RESULTS / f"amortized_{name}.json"
    # what a seed's file must share to be summed with the others: all but the seed list
    settings = {**{k: v for k, v in protocol.items() if k != "seeds"}, "confidences": confidences}
    done = finished_units(out.with_suffix(""), settings)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {
            pool.submit(run, args.env, seed, args.steps, args.episodes, confidences): f"seed{seed}"
            for seed in seeds
            if f"seed{seed}" not in done
        }
        for future in as_completed(futures):
            done[futures[future]] = save_unit(out.with_suffix(""), futures[future], settings, future.result())
    rows = [done[f"seed{seed}"] for seed in seeds]
    summary: dict[str, Any] = {"protocol": protocol, "modes": [], "runs": rows, "versions": versions()}
    for confidence in confidences:
        for pass_state in (True, False):
            key = (confidence, pass_state)
            mine = [m for r in rows for m in r["modes"] if (m["confidence"], m["pass_state"]) == key]
            summary["modes"].append(
                {
                    "confidence": confidence,
                    "pass_state": pass_state,
                    "median_return": float(np.median([m["return_mean"] for m in mine])),
                    "seeds_at_475": int(sum(m["return_mean"] >= 475 for m in mine)),
                    "median_alone_share": float(np.median([m["alone_share"] for m in mine])),
                    "median_eval_s": float(np.median([m["eval_s"] for m in mine])),
                }
            )
    write_whole(out, json.dumps(summary, indent=2) + "\n")
    for m in summary["modes"]:
        print(
            f"confidence {m['confidence']:.2f} {'state passed' if m['pass_state'] else 'state dropped':>13}: "
            f"median return {m['median_return']:.0f}, {m['seeds_at_475']}/{len(seeds)} at >= 475, "
            f"acts alone {m['median_alone_share']:.0%}, evaluation {m['median_eval_s']:.1f} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
