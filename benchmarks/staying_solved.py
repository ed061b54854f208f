"""Does an agent stay solved? Train for a long budget and play 100 greedy episodes at checkpoints.

The issue's target for CartPole-v1: after 20,000 training steps, at least 99 of 100 greedy episodes reach
500 on every one of 10 held-out seeds, with ``predict``'s state passed back and without it. Each seed
trains one agent (a config given as JSON fields over the default) and, at every checkpoint, plays
``--episodes`` greedy episodes both ways on envs seeded training seed + 10,000 + i (the protocol of
``survive.evaluation``); the training failures so far are recorded beside them.

    python benchmarks/staying_solved.py [--env CartPole-v1] [--seeds 100-109] [--checkpoints 3000,10000,20000]
        [--episodes 100] [--workers 2] [--config '{"field": value}'] [--name default]

Writes benchmarks/results/staying_solved_<env>_<name>.json (per seed and checkpoint: episodes that
lasted their time limit without failing, mean return, failures so far, training seconds), whole as each
seed finishes, and prints a summary. A seed that has already run is read back, so an interrupted run
resumes; a file of another protocol is refused (use another --name).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from survive.files import write_whole

RESULTS = Path(__file__).parent / "results"


def run_seed(env_id: str, seed: int, checkpoints: list[int], episodes: int, config: dict[str, Any]) -> dict:
    """Train one agent to each checkpoint in turn and evaluate it there, both calling patterns."""
    from survive import Survive, SurviveConfig
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate_episodes

    agent = Survive(env_id, SurviveConfig(**config), seed=seed)
    points, trained_s, done = [], 0.0, 0
    for checkpoint in checkpoints:
        start = time.perf_counter()
        agent.learn(checkpoint - done, reset_num_timesteps=done == 0)
        trained_s += time.perf_counter() - start
        done = checkpoint
        point: dict[str, Any] = {"steps": checkpoint, "failures": agent.failures, "train_s": round(trained_s, 2)}
        for name, pass_state in (("state", True), ("stateless", False)):
            played = evaluate_episodes(agent, env_id, episodes, seed + EVAL_SEED_OFFSET, pass_state=pass_state)
            # solved: the episode lasted its whole time limit (it did not fail): CartPole-v1's 500, a
            # pendulum's or Hopper's 1,000 steps; one rule for every env, where a return threshold was not
            point[f"solved_episodes_{name}"] = int((~played.failed).sum())
            point[f"return_mean_{name}"] = round(float(played.returns.mean()), 2)
        points.append(point)
    return {"seed": seed, "points": points}


def summary(runs: list[dict], checkpoints: list[int], episodes: int) -> dict[str, Any]:
    """Per checkpoint and calling pattern: the seeds with >= 99% of episodes solved, and the median return."""
    import numpy as np

    out: dict[str, Any] = {}
    for i, checkpoint in enumerate(checkpoints):
        row: dict[str, Any] = {}
        for name in ("state", "stateless"):
            solved = [run["points"][i][f"solved_episodes_{name}"] for run in runs]
            row[f"seeds_at_99pct_{name}"] = int(sum(s >= 0.99 * episodes for s in solved))
            row[f"median_solved_episodes_{name}"] = float(np.median(solved))
            row[f"min_solved_episodes_{name}"] = int(min(solved))
            row[f"median_return_{name}"] = float(np.median([run["points"][i][f"return_mean_{name}"] for run in runs]))
        row["median_failures"] = float(np.median([run["points"][i]["failures"] for run in runs]))
        out[str(checkpoint)] = row
    return out


def _previous(out_file: Path, protocol: dict[str, Any]) -> list[dict]:
    """The runs ``out_file`` holds already. One that does not parse (cut by a kill before it was written
    whole) holds none; one of another protocol stops the run, as its seeds and these would not add up."""
    if not out_file.exists():
        return []
    try:
        previous = json.loads(out_file.read_text())
        stored, runs = previous["protocol"], list(previous["runs"])
    except (ValueError, KeyError, TypeError):
        print(f"{out_file} does not parse (cut off by a kill?): every seed runs again", flush=True)
        return []
    if stored != json.loads(json.dumps(protocol)):
        raise SystemExit(f"{out_file} was run with another protocol ({stored}, not {protocol}): use another --name")
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--seeds", default="100-109", help="'100-109' or a comma-separated list")
    parser.add_argument("--checkpoints", default="3000,10000,20000", help="training steps at which to evaluate")
    parser.add_argument("--episodes", type=int, default=100, help="greedy episodes per checkpoint and pattern")
    parser.add_argument("--workers", type=int, default=2, help="seeds trained side by side (one process each)")
    parser.add_argument("--config", default="{}", help="JSON SurviveConfig fields over the default")
    parser.add_argument("--name", default="default", help="names the results file")
    args = parser.parse_args()
    from survive.compare.runs import parse_seeds

    seeds, checkpoints = parse_seeds(args.seeds), sorted(int(c) for c in args.checkpoints.split(","))
    config = json.loads(args.config)
    out_file = RESULTS / f"staying_solved_{args.env.replace('/', '_')}_{args.name}.json"
    protocol = {"env": args.env, "checkpoints": checkpoints, "episodes": args.episodes, "config": config}
    runs = [run for run in _previous(out_file, protocol) if run["seed"] in seeds]
    todo = [seed for seed in seeds if seed not in {run["seed"] for run in runs}]

    def write() -> None:
        runs.sort(key=lambda run: run["seed"])
        result = {"protocol": protocol, "summary": summary(runs, checkpoints, args.episodes) if runs else {}}
        write_whole(out_file, json.dumps({**result, "runs": runs}, indent=1) + "\n")

    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(run_seed, args.env, s, checkpoints, args.episodes, config) for s in todo]
        for future in as_completed(futures):  # each seed written as it finishes, not in the order sent
            runs.append(future.result())
            print(json.dumps(runs[-1]), flush=True)
            write()
    write()
    print(json.dumps(json.loads(out_file.read_text())["summary"], indent=1))


if __name__ == "__main__":
    main()
