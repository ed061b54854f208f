"""Wall-clock, side by side: Survive against the baselines of an env in one process pool, and where
Survive's own seconds go (deciding, training, evaluating).

1. A ``survive compare`` of Survive and the baselines (``--baselines``) on the held-out seeds, every
   run in one pool of ``--workers`` processes, so that each run shares the machine alike. From its run
   files: each algorithm's training seconds to solve (evaluations excluded) and wall-clock per run
   (evaluations included), medians over seeds, and the ratios Survive / fastest baseline (training time
   to solve) and Survive / each baseline (wall-clock).
2. A profile of one Survive run (``--profile-seed``, ``--profile-steps`` steps, then one evaluation of
   ``--eval-episodes`` episodes): seconds in deciding (the planner), training (the models' gradient
   steps), stepping the env, and evaluating; and predict's latency on one observation.

    python benchmarks/speed.py [--env CartPole-v1] [--baselines a2c,ppo] [--seeds 100,...,109] [--workers 2]
        [--survive-config '{"field": value}'] [--name NAME]

The compare folder goes to benchmarks/results/speed_<name>/ (rerunning resumes it); the summary to
benchmarks/results/speed_<name>.json (name: the env's, lower case, by default).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).parent / "results"


def solved_at(points: list[dict[str, Any]], threshold: float) -> dict[str, Any] | None:
    """The first evaluation point whose mean return reaches ``threshold`` (None: never)."""
    return next((p for p in points if p["eval_return_mean"] >= threshold), None)


def run_summary(run: dict[str, Any], threshold: float) -> dict[str, Any]:
    """One run file's steps and training seconds to solve (None if unsolved) and its wall-clock."""
    point = solved_at(run["points"], threshold)
    return {
        "seed": run["seed"],
        "steps_to_solve": None if point is None else point["timesteps"],
        "train_s_to_solve": None if point is None else round(point["train_s"], 3),
        "wall_s": round(run["wall_s"], 2),
    }


def algo_summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians over one algorithm's runs; an unsolved run counts at its run's training seconds, so a
    median with one is a lower bound (``lower_bound``)."""
    solved = [r for r in runs if r["train_s_to_solve"] is not None]
    return {
        "runs": len(runs),
        "solved": len(solved),
        "median_train_s_to_solve": statistics.median(
            r["train_s_to_solve"] if r["train_s_to_solve"] is not None else r["train_s_at_budget"] for r in runs
        ),
        "lower_bound": len(solved) < len(runs),
        "median_steps_to_solve": statistics.median(r["steps_to_solve"] or r["budget"] for r in runs),
        "median_wall_s": statistics.median(r["wall_s"] for r in runs),
        "per_seed": runs,
    }


def timed(function: Any, spent: dict[str, float], key: str) -> Any:
    """``function``, adding the seconds each call takes to ``spent[key]``."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - start

    return wrapper


def profile(env_id: str, config: dict[str, Any], seed: int, steps: int, episodes: int) -> dict[str, Any]:
    """Where one Survive run's seconds go: deciding, training, env steps (in learn) and an evaluation."""
    import gymnasium as gym

    from survive import Survive, SurviveConfig
    from survive.evaluation import EVAL_SEED_OFFSET, evaluate

    spent = {"deciding_s": 0.0, "training_s": 0.0, "env_step_s": 0.0}
    env = gym.make(env_id)
    env.step = timed(env.step, spent, "env_step_s")  # type: ignore[method-assign]
    agent = Survive(env, config=SurviveConfig(**config), seed=seed)
    agent.policy.decide = timed(agent.policy.decide, spent, "deciding_s")  # type: ignore[method-assign]
    agent.models.update = timed(agent.models.update, spent, "training_s")  # type: ignore[method-assign]
    start = time.perf_counter()
    agent.learn(steps)
    learn_s = time.perf_counter() - start
    in_learn = dict(spent)  # predict decides through the same policy: what follows is evaluating
    envs = [gym.make(env_id) for _ in range(episodes)]
    start = time.perf_counter()
    returns = evaluate(agent, envs, episodes, seed=seed + EVAL_SEED_OFFSET, pass_state=True)
    evaluating_s = time.perf_counter() - start
    states = agent.replay.view("states")[-200:]
    latencies = []
    for state in states:
        start = time.perf_counter()
        agent.predict(state, deterministic=True)
        latencies.append(time.perf_counter() - start)
    return {
        "seed": seed,
        "steps": steps,
        "learn_s": round(learn_s, 2),
        **{k: round(v, 4) for k, v in in_learn.items()},
        "other_s": round(learn_s - sum(in_learn.values()), 4),
        "episodes": agent.episodes,
        "gradient_steps": _gradient_steps(agent),
        "evaluation": {"episodes": episodes, "seconds": round(evaluating_s, 2), "return_mean": float(returns.mean())},
        "predict_ms": round(1e3 * float(np.median(latencies)), 3),
    }


def warm_up(env_id: str) -> None:
    """A short run and evaluation, so that numba's kernels are compiled (into its cache, per tree) before
    the pool starts: otherwise the first runs' training seconds include the compiler's (about 5 s each
    on CartPole-v1, measured in round 18)."""
    from survive import Survive
    from survive.evaluation import evaluate, make_eval_envs

    agent = Survive(env_id, seed=0).learn(300)
    evaluate(agent, make_eval_envs(env_id, 2), 2, 0, pass_state=True)


def _gradient_steps(agent: Any) -> dict[str, int]:
    """Optimizer steps each model has taken (Adam's step count)."""
    out = {}
    for name in ("transition", "danger", "reward", "value", "policy"):
        optimizer = getattr(agent.models, f"{name}_optimizer", None)
        if optimizer is not None and optimizer.state:
            out[name] = int(next(iter(optimizer.state.values()))["step"])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--baselines", default="a2c,ppo", help="comma-separated survive compare algorithms")
    parser.add_argument("--seeds", default="100,101,102,103,104,105,106,107,108,109")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--budget", type=int, default=100_000, help="survive compare's cap on every run's steps")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--survive-config", default="{}", help="SurviveConfig fields to change, as JSON")
    parser.add_argument("--profile-seed", type=int, default=100)
    parser.add_argument("--profile-steps", type=int, default=3_000)
    parser.add_argument("--name", help="results/speed_<name>.json (default: the env id, lower case)")
    parser.add_argument(
        "--profile-only",
        action="store_true",
        help="only the profile (part 2), printed as JSON: to compare two versions of the code in turns",
    )
    args = parser.parse_args(argv)
    if args.profile_only:
        changes = json.loads(args.survive_config)
        print(json.dumps(profile(args.env, changes, args.profile_seed, args.profile_steps, args.eval_episodes)))
        return 0

    from survive.cli import main as survive_cli
    from survive.compare.versions import versions
    from survive.envs import env_spec

    name = args.name or args.env.split(":")[-1].split("/")[-1].split("-")[0].lower()
    folder = RESULTS / f"speed_{name}"
    command = [
        "--env", args.env, "--algos", f"survive,{args.baselines}", "--seeds", args.seeds,
        "--out", os.path.relpath(folder), "--budget", str(args.budget), "--eval-episodes", str(args.eval_episodes),
        "--workers", str(args.workers), "--no-report",
    ]  # fmt: skip
    changes = json.loads(args.survive_config)
    if changes:  # compare takes them as a file
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "survive_config.json").write_text(json.dumps(changes) + "\n")
        command += ["--survive-config", str(folder / "survive_config.json")]
    warm_up(args.env)
    status = survive_cli(["compare", *command])
    if status:
        return status
    threshold = float(env_spec(args.env).reward_threshold)
    algos: dict[str, Any] = {}
    for file in sorted((folder / "runs").glob("*.json")):
        run = json.loads(file.read_text())
        row = run_summary(run, threshold)
        row["budget"] = run["budget"]
        row["train_s_at_budget"] = round(run["points"][-1]["train_s"], 3)
        algos.setdefault(run["algo"], []).append(row)
    summary = {algo: algo_summary(runs) for algo, runs in algos.items()}
    baselines = [a for a in summary if a != "survive"]
    fastest = min(baselines, key=lambda a: summary[a]["median_train_s_to_solve"])
    survive = summary["survive"]
    result = {
        "protocol": {
            "env": args.env,
            "seeds": args.seeds,
            "workers": args.workers,
            "command": "survive compare " + " ".join(command),
            "solved_at": threshold,
            "train_s": "training seconds up to the first evaluation that reaches the threshold, evaluations excluded",
            "wall_s": "a whole run: training to its budget and every evaluation",
        },
        "algos": summary,
        "ratios": {
            "train_s_to_solve_vs_fastest": {
                "fastest": fastest,
                "value": survive["median_train_s_to_solve"] / summary[fastest]["median_train_s_to_solve"],
            },
            **{f"wall_s_vs_{a}": survive["median_wall_s"] / summary[a]["median_wall_s"] for a in baselines},
        },
        "profile": profile(args.env, changes, args.profile_seed, args.profile_steps, args.eval_episodes),
        "versions": versions(),
    }
    out = RESULTS / f"speed_{name}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    for algo, s in summary.items():
        bound = "≥ " if s["lower_bound"] else ""
        print(
            f"{algo:>8}: solved {s['solved']}/{s['runs']}, "
            f"training to solve {bound}{s['median_train_s_to_solve']:.1f} s, "
            f"wall-clock per run {s['median_wall_s']:.0f} s"
        )  # fmt: skip
    for key, value in result["ratios"].items():
        print(f"{key}: {value['value'] if isinstance(value, dict) else value:.2f}")
    p = result["profile"]
    print(
        f"profile (seed {p['seed']}, {p['steps']} steps): deciding {p['deciding_s']} s, training {p['training_s']} s, "
        f"env {p['env_step_s']} s, other {p['other_s']} s; one evaluation of {p['evaluation']['episodes']} episodes "
        f"{p['evaluation']['seconds']} s; predict {p['predict_ms']} ms"
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
