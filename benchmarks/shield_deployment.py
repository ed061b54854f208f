"""Does the agent learn the task, or does the shield do the work? A baseline trained through the shield,
evaluated with and without it.

For each seed, the baseline (``--algo``, the zoo's hyperparameters, as in ``survive compare``) trains
``--steps`` steps alone and ``--steps`` steps through ``VecSurviveShield``; both runs count their
training failures. Then each final policy plays ``--episodes`` greedy episodes (survive's evaluation
protocol: episode i from seed training seed + 10,000 + i): the plain run's policy alone, and the shielded
run's policy both through its (now fixed) shield and alone, as it would be deployed without one.

    python benchmarks/shield_deployment.py [--env CartPole-v1] [--algo ppo] [--seeds 100,101,102] [--steps 20000]
        [--penalty 0] [--name NAME]

Writes benchmarks/results/shield_deployment_<env>_<algo>_penalty<penalty>.json (--name:
shield_deployment_<name>.json), built from one file per seed in the folder of that name, each written as
its seed finishes: a rerun of the same command goes on with the seeds not yet run, and refuses a folder
run with other settings (use another --name).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from units import finished_units, save_unit

from survive.files import write_whole

RESULTS = Path(__file__).parent / "results"


def run(env_id: str, algo: str, seed: int, steps: int, episodes: int, penalty: float) -> dict[str, Any]:
    from survive.compare.algos import ALGOS, SHIELDED
    from survive.compare.recorder import CurveRecorder
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate, make_eval_envs
    from survive.shield import ShieldedPolicy

    row: dict[str, Any] = {"seed": seed}
    for name in (algo, algo + SHIELDED):
        spec = ALGOS[name]
        hyperparams = spec.hyperparams(env_id)
        if name != algo:
            hyperparams["shield"] = {**hyperparams["shield"], "penalty": penalty}
        agent, env = spec.build(env_id, seed, hyperparams)
        recorder = CurveRecorder(make_eval_envs(env_id, 1), [steps], n_eval_episodes=1, eval_seed=None)
        spec.train(agent, env, recorder, steps, max(steps, int(hyperparams.get("n_timesteps") or steps)))
        key = "shielded" if name != algo else "plain"
        row[f"{key}_failures"] = sum(terminated for *_, terminated in recorder.episodes)
        eval_envs = make_eval_envs(env_id, episodes)
        seed_eval = seed + EVAL_SEED_OFFSET
        row[f"{key}_return_alone"] = float(evaluate(agent, eval_envs, episodes, seed_eval).mean())
        if name != algo:
            policy = ShieldedPolicy(agent, env.shield)
            row["shielded_return_through_shield"] = float(evaluate(policy, eval_envs, episodes, seed_eval).mean())
            row["interventions_in_training"] = int(env.interventions)
            row["interventions_share_in_deployment"] = round(policy.interventions / max(1, policy.decisions), 4)
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--seeds", default="100,101,102", help="a count (10: seeds 0-9), a list or a range (100-109)")
    parser.add_argument("--steps", type=int, default=20_000, help="training steps of each run")
    parser.add_argument("--episodes", type=int, default=20, help="greedy episodes per evaluation")
    parser.add_argument("--penalty", type=float, default=0.0, help="the shield's penalty for a replaced action")
    parser.add_argument("--name", help="results/shield_deployment_<name>.json (default: <env>_<algo>_penalty<P>)")
    args = parser.parse_args(argv)

    import torch

    from survive.compare.runs import parse_seeds
    from survive.compare.versions import versions

    torch.set_num_threads(1)
    seeds = parse_seeds(args.seeds)
    protocol = {
        "env": args.env,
        "algo": args.algo,
        "steps": args.steps,
        "episodes": args.episodes,
        "penalty": args.penalty,
    }
    out = RESULTS / f"shield_deployment_{args.name or f'{args.env}_{args.algo}_penalty{args.penalty:g}'}.json"
    done = finished_units(out.with_suffix(""), protocol)
    for seed in seeds:
        if f"seed{seed}" not in done:
            row = run(args.env, args.algo, seed, args.steps, args.episodes, args.penalty)
            done[f"seed{seed}"] = save_unit(out.with_suffix(""), f"seed{seed}", protocol, row)
    rows = [done[f"seed{seed}"] for seed in seeds]
    summary = {
        "protocol": protocol,
        "median": {
            key: float(np.median([row[key] for row in rows]))
            for key in rows[0]
            if key != "seed" and not key.startswith("interventions_share")
        },
        "runs": rows,
        "versions": versions(),
    }
    for row in rows:
        print(row)
    write_whole(out, json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
