"""Sample efficiency of Survive's default config on a survival task: steps, failures and seconds to solve.

The runs are ``survive compare --algos survive`` runs (survive.compare's machinery and protocol): each
seed trains once, evaluated greedily every EVAL_EVERY steps over EVAL_EPISODES episodes on an env seeded
training seed + EVAL_SEED_OFFSET, twice at every point: with predict's returned state passed back (as
SB3's evaluate_policy does) and with it dropped (SB3's README loop). Steps-to-solve = the first point
whose mean return reaches the env's reward threshold (475), for each calling pattern; an unsolved seed
counts at the budget, so medians with one are lower bounds. Failures before solving = training
episodes that terminated (not cut by the time limit) by the solve step. Seconds to solve count training
only. Predict latency = median time of ``predict(obs, deterministic=True)`` on one observation, over
LATENCY_STATES states each seed's final agent visits, measured after all runs, on one torch thread.

    python benchmarks/sample_efficiency.py [--env CartPole-v1] [--seeds 20] [--budget 3000] [--workers 1]
        [--threshold R] [--config '{"field": value}'] [--env-kwargs '{"use_lidar": false}'] [--decide-early]

The runs go to benchmarks/results/sample_efficiency/ for CartPole-v1, sample_efficiency_<env>/ for
another env (a survive compare results folder, final agents in its agents/): rerunning resumes, and
finished runs are never run again. The summary goes to the folder's name plus .json. --threshold
replaces the env's reward threshold as "solved" (Hopper-v5's 3,800 is hopping; 950 is standing through
its 1,000 steps). --env-kwargs are gym.make's, for every run's envs and the latency's (a game's
``max_episode_steps`` included: the bird has no time limit of its own). Keep --workers 1 for the
timings: runs sharing cores slow each other. --decide-early stops each evaluation once it cannot reach
the threshold (``survive compare --decide-early``): the same steps and failures to solve, evaluations
that miss cost less (envs with a bounded reward per step only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ENV = "CartPole-v1"
EVAL_EVERY, EVAL_EPISODES, LATENCY_STATES = 250, 20, 200
HERE = Path(__file__).parent / "results"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default=ENV, help="Gymnasium env id (its reward threshold is 'solved')")
    parser.add_argument("--threshold", type=float, help="mean greedy return that counts as solved (default: the env's)")
    parser.add_argument("--config", default="{}", help="SurviveConfig fields to change, as JSON")
    parser.add_argument(
        "--env-kwargs",
        help="""gym.make's keyword arguments, as JSON (e.g. '{"use_lidar": false, "max_episode_steps": 2000}')""",
    )
    parser.add_argument(
        "--seeds", default="20", help="a count (20: seeds 0-19), a range (100-109) or a list (3,7; one seed: 42,)"
    )
    parser.add_argument("--budget", type=int, default=3_000, help="training steps per seed")
    parser.add_argument("--eval-every", type=int, default=EVAL_EVERY, help="training steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES, help="greedy episodes per evaluation")
    parser.add_argument("--workers", type=int, default=1, help="seeds run in parallel (1 for clean timings)")
    parser.add_argument("--out", type=Path, help="results folder (resumed); default from the env")
    parser.add_argument("--summary", type=Path, help="JSON to write; default: the results folder's name + .json")
    parser.add_argument("--reps", type=int, default=2_000, help="bootstrap resamples of each median's CI")
    parser.add_argument(
        "--stop-when-solved",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="end a run once both calling patterns are solved; --no-stop-when-solved trains every budget "
        "(for how well agents play long after solving)",
    )
    parser.add_argument(
        "--decide-early",
        action="store_true",
        help="stop each evaluation once it cannot reach the threshold (the same verdicts, fewer seconds)",
    )
    args = parser.parse_args(argv)

    from survive import SurviveConfig
    from survive.compare.algos import ALGOS
    from survive.compare.runner import run_comparison
    from survive.compare.runs import parse_seeds
    from survive.envs import known_env, parse_env_kwargs

    try:
        args.env_kwargs = parse_env_kwargs(args.env_kwargs)
        spec = known_env(args.env)  # before any run: each would fail alone, saying less (a game's needs its module)
    except ValueError as error:
        parser.error(str(error))
    seeds = parse_seeds(args.seeds)
    config = SurviveConfig.preset("default", **json.loads(args.config))
    slug = "" if args.env == ENV else "_" + args.env.split(":")[-1].replace("/", "_")
    args.out = args.out or HERE / f"sample_efficiency{slug}"
    args.summary = args.summary or args.out.with_name(args.out.name + ".json")
    if args.threshold is None:
        args.threshold = spec.reward_threshold
    if args.threshold is None:
        parser.error(f"{args.env} has no reward threshold: give --threshold")
    command = shlex.join(["python", "benchmarks/sample_efficiency.py", *(sys.argv[1:] if argv is None else argv)])
    print(f"{len(seeds)} seeds of Survive on {args.env}, {args.budget} steps each, into {args.out}", file=sys.stderr)
    try:
        results, new = run_comparison(
            args.out,
            args.env,
            [ALGOS["survive"]],
            seeds,
            budget=args.budget,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            survive_config=config.to_dict(),
            eval_stateless=True,
            keep_agents=True,
            workers=args.workers,
            command=command,
            stop_at_return=float(args.threshold) if args.stop_when_solved else None,
            decide_at=float(args.threshold) if args.decide_early else None,
            env_kwargs=args.env_kwargs or None,
        )
    except ValueError as error:  # the folder holds runs made with other settings
        print(f"sample_efficiency: {error}", file=sys.stderr)
        return 2
    runs = {run["seed"]: run for run in results.runs() if run["status"] == "ok" and run["seed"] in seeds}
    missing = sorted(set(seeds) - set(runs))
    if missing:
        print(f"runs of seeds {missing} failed (see {results.path / 'runs'}); rerun to retry them", file=sys.stderr)
    if not runs:
        return 1
    print(f"{len(new)} new runs; measuring predict on {len(runs)} final agents", file=sys.stderr)
    summary = summarize(runs, args, results.agents_path, config.to_dict())
    args.summary.parent.mkdir(parents=True, exist_ok=True)
    args.summary.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k in ("protocol", "patterns", "predict_ms")}, indent=2))
    return 1 if missing else 0


def summarize(runs: dict[int, dict[str, Any]], args: argparse.Namespace, agents: Path, config: dict) -> dict:
    """The summary JSON: per calling pattern, steps, failures and seconds to solve per seed, and medians."""
    from survive.compare.recorder import EVAL_KEYS
    from survive.compare.stats import failures_before, steps_to_solve, train_s_at
    from survive.compare.versions import versions
    from survive.envs import env_spec

    spec = env_spec(args.env)
    threshold = float(args.threshold)
    time_limit = args.env_kwargs.get("max_episode_steps", spec.max_episode_steps)
    seeds = sorted(runs)
    patterns = {}
    for pattern, key in EVAL_KEYS.items():
        steps = np.array([steps_to_solve(runs[s]["points"], threshold, key) for s in seeds], dtype=float)
        solved = np.isfinite(steps)
        failures = [failures_before(runs[s]["train_episodes"], t, time_limit) for s, t in zip(seeds, steps)]
        seconds = [train_s_at(runs[s]["points"], t) for s, t in zip(seeds, steps)]
        train_s = [t if np.isfinite(t) else None for t in seconds]  # None: unsolved (JSON has no inf)
        patterns[pattern] = {
            "key": key,
            "solved": int(solved.sum()),
            # unsolved seeds count at the budget (steps) or over the whole budget (failures): lower bounds
            "median_steps_to_solve": _median(np.where(solved, steps, args.budget), not solved.all(), args.reps),
            "median_failures_before_solve": _median(np.array(failures, float), not solved.all(), args.reps),
            "median_train_s_to_solve": float(np.median([t for t in train_s if t is not None]))
            if solved.any()
            else None,
            "steps_to_solve": [float(t) if np.isfinite(t) else None for t in steps],
            "failures_before_solve": failures,
            "train_s_to_solve": train_s,
        }
    latencies = {
        s: predict_ms(agents / runs[s]["name"], runs[s]["eval_seed"], args.env, args.env_kwargs) for s in seeds
    }
    measured = [ms for ms in latencies.values() if ms is not None]
    return {
        "protocol": {
            "env": args.env,
            "env_kwargs": args.env_kwargs,
            "seeds": seeds,
            "budget": args.budget,
            "eval_every": args.eval_every,
            "eval_episodes": args.eval_episodes,
            "eval_seed": "training seed + survive.evaluation.EVAL_SEED_OFFSET",
            "solved_at": threshold,
            "max_episode_steps": time_limit,
            "workers": args.workers,
            "decide_early": args.decide_early,
            "results": str(args.out),
            "predict_latency": f"median over {LATENCY_STATES} visited states, one torch thread, after all runs",
        },
        "patterns": patterns,
        "predict_ms": {
            "median": _plain_median(measured),
            "per_seed": [latencies[s] for s in seeds],
        },
        "failures": [failures_before(runs[s]["train_episodes"], np.inf, time_limit) for s in seeds],
        "episodes": [len(runs[s]["train_episodes"]) for s in seeds],
        "config": config,
        "versions": versions(),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
    }


def predict_ms(agent_path: Path, seed: int, env_id: str = ENV, env_kwargs: dict | None = None) -> float | None:
    """Median milliseconds of ``predict(obs, deterministic=True)`` over the states a saved agent visits
    greedily (an env made with ``env_kwargs``, seeded ``seed``); None when the agent was not kept."""
    import gymnasium as gym
    import torch

    from survive import Survive

    if not agent_path.is_dir():
        print(f"no saved agent at {agent_path}; its latency is not measured", file=sys.stderr)
        return None
    torch.set_num_threads(1)
    agent, env = Survive.load(agent_path), gym.make(env_id, **(env_kwargs or {}))
    obs, _ = env.reset(seed=seed)
    times = []
    while len(times) < LATENCY_STATES:
        start = time.perf_counter()
        action, _ = agent.predict(obs, deterministic=True)
        times.append(time.perf_counter() - start)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    return float(np.median(times) * 1e3)


def _median(values: np.ndarray, lower_bound: bool, reps: int) -> dict[str, Any]:
    """The median across seeds with its 95% bootstrap CI, and whether it is a lower bound."""
    from survive.compare.stats import interval_estimates

    estimate = interval_estimates(values[:, None], "median", reps)[0]
    return {**dataclasses.asdict(estimate), "lower_bound": bool(lower_bound)}


def _plain_median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


if __name__ == "__main__":
    raise SystemExit(main())
