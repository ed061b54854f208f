"""The ``survive compare`` and ``survive report`` subcommands (registered by :mod:`survive.cli`)."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

# SIGTERM is handled as Ctrl-C is: runs in flight stop, finished ones are kept
from survive.signals import Terminated, ctrl_c_raises, stopped_by


def add_compare_commands(commands: Any) -> None:
    """Add ``compare`` and ``report`` to the ``survive`` command's subparsers."""
    from survive.cli_help import HelpFormatter, add_zoo_options
    from survive.compare.algos import ALGOS
    from survive.config import PRESETS

    compare = commands.add_parser(
        "compare",
        help="compare Survive with PPO, DQN, A2C and TRPO over many seeds (the paper's section 5)",
        description="Train every algorithm on every seed, each run evaluated greedily on the same schedule on an "
        "env seeded apart from training, and write OUT/results.csv, a JSON per run and the report. Baselines are "
        "Stable-Baselines3's (TRPO: sb3-contrib's) with the rl-baselines3-zoo hyperparameters for the env. "
        "Rerunning the same command resumes: finished runs are kept and skipped, failed ones retried.",
        formatter_class=HelpFormatter,
    )
    compare.add_argument("--env", default="CartPole-v1", help="Gymnasium env id")
    compare.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="""keyword arguments for gym.make, a JSON object, e.g. '{"use_lidar": false}', for every """
        "algorithm's envs (recorded with each run as its env_kwargs setting; default: none)",
    )
    compare.add_argument(
        "--algos",
        default="auto",
        help=f"comma-separated, of {','.join(ALGOS)}; 'auto': survive,ppo,dqn,a2c,trpo for discrete actions, "
        "survive,ppo,sac,td3 for box actions",
    )
    compare.add_argument(
        "--seeds",
        default="10",
        help="a count (10: seeds 0-9), a list (3,7,11; a single seed as a list: 42,) or a range (100-109)",
    )
    compare.add_argument("--out", type=Path, default=Path("runs/compare"), help="results folder (created or resumed)")
    compare.add_argument(
        "--budget",
        type=int,
        default=None,
        help="cap on every run's environment steps: each algorithm trains for the smaller of BUDGET and its own "
        "budget (the zoo's n_timesteps; Survive 20,000 on CartPole-v1), or BUDGET where it has none; a capped "
        "baseline run is the first BUDGET steps of the zoo's run (same schedules)",
    )
    compare.add_argument(
        "--eval-every",
        default="auto",
        help="steps between evaluations, or 'auto': points at most 10%% of the step count apart from 250 on "
        "(250, 270, 290, ... 9,000, 9,900, ...), the same resolution for every algorithm",
    )
    compare.add_argument("--eval-episodes", type=int, default=20, help="greedy episodes per evaluation")
    compare.add_argument(
        "--eval-stateless",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="also evaluate every point with predict's returned state dropped (SB3's README loop), recorded as "
        "eval_return_mean_stateless; the usual evaluation passes it back (as SB3's evaluate_policy does)",
    )
    compare.add_argument(
        "--stop-when-solved",
        action="store_true",
        help="end each run at the first evaluation that reaches --threshold (default: the env's reward threshold; with "
        "--eval-stateless, once both calling patterns have): steps-to-solve and failures before it at a "
        "fraction of the compute, but nothing about how runs go on after solving",
    )
    compare.add_argument(
        "--decide-early",
        action="store_true",
        help="stop each evaluation once its mean can no longer reach --threshold (the best mean still possible, "
        "from the returns so far and the most each unfinished episode can still earn, falls below it): every "
        "solved verdict, steps-to-solve and failure count is the full evaluation's, the evaluations that miss "
        "cost less, and their curve points are that bound (marked in the results). For envs whose reward per "
        "step is bounded (CartPole, InvertedPendulum, InvertedDoublePendulum)",
    )
    compare.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="runs in parallel (local processes or Ray CPUs)"
    )
    compare.add_argument("--backend", choices=("local", "ray"), default="local", help="where the runs go")
    compare.add_argument(
        "--ray-address", default=None, help="address of an existing Ray cluster (default: start a local Ray)"
    )
    compare.add_argument("--survive-preset", choices=PRESETS, default="default", help="Survive's config to start from")
    compare.add_argument(
        "--survive-config", type=Path, default=None, help="JSON file of SurviveConfig fields to change on the preset"
    )
    add_zoo_options(compare, "Survive", "--survive-config changes it further")
    compare.add_argument(
        "--keep-agents",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="save every run's final agent in OUT/agents/ (its own save format), e.g. to measure it afterwards",
    )
    compare.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
    compare.add_argument(
        "--report", action=argparse.BooleanOptionalAction, default=True, help="write the report at the end"
    )
    _add_report_options(compare)
    compare.set_defaults(run=_compare)

    report = commands.add_parser(
        "report",
        help="write the figures and the table of a comparison",
        description="From a results folder written by survive compare, write learning_curves.png/.svg, "
        "sample_efficiency.png and report.md into the same folder.",
        formatter_class=HelpFormatter,
    )
    report.add_argument("results", metavar="DIR", type=Path, help="results folder of survive compare")
    _add_report_options(report)
    report.set_defaults(run=_report)


def _add_report_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--x-scale", choices=("log", "linear"), default="log", help="x axis of the learning curves")
    parser.add_argument("--reps", type=int, default=2_000, help="bootstrap resamples of every confidence interval")
    parser.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="return that counts as solved (default: the one the runs stopped at with --stop-when-solved, else "
        "the env's reward threshold)",
    )


def _compare(args: argparse.Namespace) -> int:
    from survive.compare.algos import DEFAULT_ALGOS, action_kind, check_supported, parse_algos
    from survive.compare.report import threshold_for
    from survive.compare.results import ResultsDir
    from survive.compare.runner import run_comparison
    from survive.compare.runs import parse_seeds
    from survive.envs import parse_env_kwargs

    _check_env(args.env)
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    kind = action_kind(args.env, env_kwargs)
    if args.algos == "auto":
        args.algos = DEFAULT_ALGOS[kind]
    algos, seeds = parse_algos(args.algos), parse_seeds(args.seeds)
    check_supported(algos, kind, args.env)
    eval_every = None if args.eval_every == "auto" else _positive_int(args.eval_every, "--eval-every")
    config, source = _survive_config(args)
    _check_before_running(args)
    start = time.perf_counter()
    previous_handler = signal.signal(signal.SIGTERM, _terminate)
    try:
        with ctrl_c_raises():
            results, new = run_comparison(
                args.out,
                args.env,
                algos,
                seeds,
                budget=args.budget,
                eval_every=eval_every,
                eval_episodes=args.eval_episodes,
                survive_config=config.to_dict(),
                eval_stateless=args.eval_stateless,
                keep_agents=args.keep_agents,
                workers=args.workers,
                backend=args.backend,
                ray_address=args.ray_address,
                progress=args.progress,
                command=_command(args),
                stop_at_return=threshold_for(args.env, args.threshold) if args.stop_when_solved else None,
                decide_at=threshold_for(args.env, args.threshold) if args.decide_early else None,
                survive_config_source=source,
                env_kwargs=env_kwargs,
            )
    except KeyboardInterrupt as stop:  # Ctrl-C, or SIGTERM (timeout, Slurm, docker stop): the workers are stopped
        results = ResultsDir(args.out)
        word, code = stopped_by(stop)
        print(
            f"\n{word}: {len(results.finished())} finished runs are saved in {results.path}; "
            "rerun the same command to resume",
            file=sys.stderr,
        )
        return code
    finally:
        signal.signal(signal.SIGTERM, previous_handler)
    failed = [r for r in new if r["status"] != "ok"]
    print(
        f"{len(new)} runs in {time.perf_counter() - start:.0f} s ({len(failed)} failed); "
        f"{len(results.finished())} finished runs in {results.csv_path}"
    )
    if args.report and results.finished():
        _write_report(results.path, args)
    return 1 if failed else 0


def _terminate(signum: int, frame: Any) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut short stopping the workers
    raise Terminated()


def _survive_config(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """Survive's config and where it came from: the zoo's entry (or the preset), then --survive-config."""
    from survive.cli_help import zoo_config
    from survive.config import SurviveConfig

    config, source = zoo_config(args.env, args.survive_preset, args.hyperparams, args.no_hyperparams, "compare")
    if args.survive_config is not None:
        changes = _config_changes(args.survive_config)
        config = SurviveConfig.from_dict({**config.to_dict(), **changes})
        source = {**source, "options": sorted(changes)}
    return config, source


def _config_changes(path: Path) -> dict[str, Any]:
    """The SurviveConfig fields a --survive-config file changes: a JSON object, or a clear error."""
    try:
        changes = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"--survive-config: no file {path}") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"--survive-config: {path} is not JSON ({error})") from None
    if not isinstance(changes, dict):
        raise ValueError(
            f"--survive-config: {path} must hold a JSON object of SurviveConfig fields, e.g. "
            f'{{"reverse_horizon": 5}}, got a {type(changes).__name__}'
        )
    return changes


def _check_before_running(args: argparse.Namespace) -> None:
    """Every option that could fail later, checked before the first run (and before the folder is written)."""
    from survive.compare.report import threshold_for

    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    if args.budget is not None and args.budget < 1:
        raise ValueError(f"--budget must be >= 1, got {args.budget}")
    if args.report and args.reps < 1:
        raise ValueError(f"--reps must be >= 1, got {args.reps}")
    if args.stop_when_solved:
        try:
            threshold_for(args.env, args.threshold)
        except ValueError as error:
            raise ValueError(f"--stop-when-solved: {error}") from None
    if args.report:
        try:
            threshold_for(args.env, args.threshold)
        except ValueError as error:
            raise ValueError(f"{error} (or --no-report)") from None
    if args.decide_early:
        from survive.evaluation import step_reward_of

        threshold = threshold_for(args.env, args.threshold)  # its own error, if the env has none
        try:
            step_reward_of(args.env, threshold)
        except ValueError as error:
            raise ValueError(
                f"--decide-early: the most one step of {args.env} can earn is not known, so an evaluation cannot "
                "tell early that it will miss the threshold; drop --decide-early to evaluate in full"
            ) from error


def _report(args: argparse.Namespace) -> int:
    _write_report(args.results, args)
    return 0


def _write_report(path: Path, args: argparse.Namespace) -> None:
    from survive.compare.report import make_report

    if args.reps < 1:
        raise ValueError(f"--reps must be >= 1, got {args.reps}")
    report = make_report(path, args.x_scale, args.reps, args.threshold)
    figures = "learning_curves.png/.svg, failures.png, failures_vs_return.png and sample_efficiency.png"
    print(f"wrote {report}, {figures} in {report.parent}")


def _positive_int(text: str, option: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"{option} must be 'auto' or an integer >= 1, got {text!r}")
    return value


def _check_env(env_id: str) -> None:
    from survive.envs import known_env

    known_env(env_id)


def _command(args: argparse.Namespace) -> str:
    """The command with every option that shapes the results spelled out, to rerun it exactly."""
    words = ["survive", "compare", "--env", args.env, "--algos", args.algos, "--seeds", args.seeds]
    if args.env_kwargs is not None:
        words += ["--env-kwargs", args.env_kwargs]
    words += ["--out", str(args.out), "--eval-every", str(args.eval_every), "--eval-episodes", str(args.eval_episodes)]
    if args.budget is not None:
        words += ["--budget", str(args.budget)]
    if args.eval_stateless:
        words += ["--eval-stateless"]
    if args.stop_when_solved:
        words += ["--stop-when-solved"]
        if args.threshold is not None:  # it is where the runs stop
            words += [f"--threshold={args.threshold}"]  # one word: a negative value would read as an option
    if args.decide_early:
        words += ["--decide-early"]
        if args.threshold is not None and not args.stop_when_solved:
            words += [f"--threshold={args.threshold}"]
    if args.keep_agents:
        words += ["--keep-agents"]
    words += ["--survive-preset", args.survive_preset]
    if args.survive_config is not None:
        words += ["--survive-config", str(args.survive_config)]
    if args.hyperparams is not None:
        words += ["--hyperparams", str(args.hyperparams)]
    if args.no_hyperparams:
        words += ["--no-hyperparams"]
    words += ["--workers", str(args.workers), "--backend", args.backend]
    if args.ray_address:
        words += ["--ray-address", args.ray_address]
    return shlex.join(words)
