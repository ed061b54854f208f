"""Evaluations that stop once decided (issue 30): the same verdicts as full evaluations, and what they save.

Each seed of Survive's default config is run twice as ``survive compare`` runs (both calling patterns of
``predict`` evaluated at every point, each run ending once both are solved): once with every evaluation
played in full, once with ``decide_at`` (``survive compare --decide-early``), which stops an evaluation
once its mean can no longer reach the threshold. Survive's training does not depend on its evaluations,
so the two runs of a seed train alike: every point's verdict, steps to solve and failures before solving
must be equal, and the difference in seconds is what the evaluations that missed cost.

    python benchmarks/decided_evaluations.py [--env CartPole-v1] [--seeds 0-4] [--budget 3000]

The runs go to ``results/decided_evaluations/<env>/{full,decided}/`` (compare folders: rerunning resumes,
finished runs are not run again); the comparison to ``results/decided_evaluations_<env>.json``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).parent / "results"
WAYS = {"full": False, "decided": True}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1", help="an env whose reward per step is bounded")
    parser.add_argument("--seeds", default="0-4", help="seeds, e.g. 0-4 or 0,3,7")
    parser.add_argument("--budget", type=int, default=3_000, help="training steps per seed at most")
    args = parser.parse_args(argv)

    from survive import SurviveConfig
    from survive.compare.algos import ALGOS
    from survive.compare.report import threshold_for
    from survive.compare.runner import run_comparison
    from survive.compare.runs import parse_seeds

    seeds, threshold = parse_seeds(args.seeds), threshold_for(args.env, None)
    folder = HERE / "decided_evaluations" / args.env.replace("/", "_")
    command = shlex.join(["python", "benchmarks/decided_evaluations.py", *(sys.argv[1:] if argv is None else argv)])
    runs: dict[str, dict[int, dict[str, Any]]] = {}
    for way, decided in WAYS.items():
        print(f"{args.env}: {len(seeds)} seeds, evaluations {way}", file=sys.stderr)
        results, _ = run_comparison(
            folder / way,
            args.env,
            [ALGOS["survive"]],
            seeds,
            budget=args.budget,
            eval_every=None,
            eval_episodes=20,
            survive_config=SurviveConfig().to_dict(),
            eval_stateless=True,
            workers=1,
            progress=False,
            command=command,
            stop_at_return=threshold,
            decide_at=threshold if decided else None,
        )
        runs[way] = {r["seed"]: r for r in results.runs() if r["status"] == "ok" and r["seed"] in seeds}
    summary = compare(runs, threshold, args)
    out = HERE / f"decided_evaluations_{args.env.replace('/', '_')}.json"
    out.write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary["totals"], indent=1))
    return 0 if summary["totals"]["verdicts_differ"] == 0 else 1


def compare(runs: dict[str, dict[int, dict[str, Any]]], threshold: float, args: argparse.Namespace) -> dict[str, Any]:
    """Per seed: both ways' steps and failures to solve, every point's verdict, evaluation and wall seconds."""
    from survive.compare.recorder import DECIDED_KEYS, EVAL_KEYS
    from survive.compare.stats import failures_before, steps_to_solve
    from survive.compare.versions import versions
    from survive.envs import env_spec

    limit = env_spec(args.env).max_episode_steps
    seeds = sorted(set(runs["full"]) & set(runs["decided"]))
    per_seed, differ = [], 0
    for seed in seeds:
        row: dict[str, Any] = {"seed": seed}
        for way in WAYS:
            points = runs[way][seed]["points"]
            row[way] = {
                "steps_to_solve": {p: _finite(steps_to_solve(points, threshold, k)) for p, k in EVAL_KEYS.items()},
                "failures_before_solve": failures_before(
                    runs[way][seed]["train_episodes"], steps_to_solve(points, threshold), limit
                ),
                "verdicts": [[p[k] >= threshold for k in EVAL_KEYS.values()] for p in points],
                "points_decided_early": sum(bool(p.get(k)) for p in points for k in DECIDED_KEYS.values()),
                "points": 2 * len(points),
                "eval_s": points[-1]["wall_s"] - points[-1]["train_s"],
                "train_s": points[-1]["train_s"],
                "wall_s": runs[way][seed]["wall_s"],
            }
        same = all(row["full"][k] == row["decided"][k] for k in ("steps_to_solve", "failures_before_solve", "verdicts"))
        row["same_verdicts"] = same
        differ += not same
        per_seed.append(row)
    eval_full = [r["full"]["eval_s"] for r in per_seed]
    eval_decided = [r["decided"]["eval_s"] for r in per_seed]
    return {
        "env": args.env,
        "threshold": threshold,
        "seeds": seeds,
        "totals": {
            "verdicts_differ": differ,
            "eval_s_full": round(float(np.sum(eval_full)), 1),
            "eval_s_decided": round(float(np.sum(eval_decided)), 1),
            "eval_s_ratio_median": round(float(np.median(np.divide(eval_decided, eval_full))), 3),
            "wall_s_ratio_median": round(
                float(np.median([r["decided"]["wall_s"] / r["full"]["wall_s"] for r in per_seed])), 3
            ),
        },
        "per_seed": per_seed,
        "note": "the two ways ran one after the other on one core each (noisy); verdicts must be identical",
        "versions": versions(),
    }


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


if __name__ == "__main__":
    sys.exit(main())
