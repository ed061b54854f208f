"""How far saved agents' learned models drift from the env over open-loop rollouts (issues 34 and 36).

For each agent folder, one greedy episode per start seed in the real env, then from every visited state
the agent's models rolled through the episode's own next actions (:mod:`survive.diagnostics.rollout_error`).
Writes, per agent, the median absolute error per feature after each step ahead and the median largest
error in units of the training data's spread (1 = off by a typical difference between seen states).

    python benchmarks/rollout_error.py --env survive.games:FlappyBird-v0 \\
        --env-kwargs '{"use_lidar": false, "max_episode_steps": 2000}' --seeds 300-302 --horizon 30 \\
        --name bird_default benchmarks/results/bird_ceiling/tuning_0-2/default/agents/survive__seed*
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results"
SHOWN_STEPS = (1, 5, 10, 20, 30)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("agents", nargs="+", type=Path, help="saved agent folders")
    parser.add_argument("--env", required=True, help="the env the agents play (a game's as survive.games:<id>)")
    parser.add_argument("--env-kwargs", help="gym.make's keyword arguments, as JSON")
    parser.add_argument("--seeds", default="300-302", help="start seeds of the greedy episodes (a range or a list)")
    parser.add_argument("--horizon", type=int, default=30, help="steps ahead to roll out (the default plan's 30)")
    parser.add_argument("--name", required=True, help="writes results/rollout_error_<name>.json")
    args = parser.parse_args(argv)

    import torch

    from survive import Survive
    from survive.compare.runs import parse_seeds
    from survive.diagnostics.rollout_error import rollout_errors
    from survive.envs import known_env, parse_env_kwargs

    try:
        kwargs = parse_env_kwargs(args.env_kwargs)
        known_env(args.env)
        seeds = parse_seeds(args.seeds)
    except ValueError as error:
        parser.error(str(error))
    missing = [str(path) for path in args.agents if not (path / "agent.json").is_file()]
    if missing:
        parser.error(f"not agent folders (no agent.json): {', '.join(missing)}")
    torch.set_num_threads(1)
    agents = {}
    for path in args.agents:
        errors = rollout_errors(Survive.load(path), args.env, seeds, args.horizon, kwargs)
        agents[str(path)] = errors.to_dict()
        shown = {f"{k} steps": round(float(errors.relative[k - 1]), 3) for k in SHOWN_STEPS if k <= args.horizon}
        print(f"{path}: largest error in the data's spread {shown}", file=sys.stderr)
    relative = np.array([agent["relative"] for agent in agents.values()], dtype=float)
    out = RESULTS / f"rollout_error_{args.name}.json"
    command = ["python", "benchmarks/rollout_error.py", *(sys.argv[1:] if argv is None else argv)]
    out.write_text(
        json.dumps(
            {
                "command": shlex.join(command),
                "env": args.env,
                "env_kwargs": kwargs,
                "seeds": seeds,
                "horizon": args.horizon,
                "median_relative_over_agents": np.median(relative, axis=0).tolist(),
                "agents": agents,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
