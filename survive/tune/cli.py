"""The ``survive tune`` subcommand (registered by :mod:`survive.cli`)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

OPTUNA_MISSING = "survive tune needs Optuna: pip install 'survive[tune]' (or pip install optuna)"
FAILURES_IN_A_ROW = 5
"""A process stops after this many failed trials in a row (a run that fails whatever is drawn)."""


def add_tune_command(commands: Any) -> None:
    """Add ``tune`` to the ``survive`` command's subparsers."""
    from survive.cli_help import HelpFormatter
    from survive.tune.study import DEFAULT_SEEDS, STEPS_PER_FAILURE

    tune = commands.add_parser(
        "tune",
        help="search SurviveConfig for one env with Optuna (TPE, pruned after each seed)",
        description="Search the SurviveConfig fields declared tunable (their ranges beside their checks in "
        "survive.config) for the config that fails least and solves soonest on ENV. Each trial trains Survive on "
        "every tuning seed for --steps steps; its cost is the mean over seeds of F + S / STEPS_PER_FAILURE (F: "
        "training failures before solving, S: steps to solve, twice the budget where unsolved; lower is better). "
        "The study lives in --storage: rerunning the same command goes on with it (a trial a killed run left is "
        "asked again), and several processes, on one machine or many, may share one study. Prints the best "
        "trial's fields as a zoo entry (survive/hyperparams/survive.yml) at the end.",
        formatter_class=HelpFormatter,
    )
    tune.add_argument("--env", default="CartPole-v1", help="Gymnasium env id")
    tune.add_argument(
        "--trials", type=int, default=50, help="the study's trials in all (finished or pruned), over every process"
    )
    tune.add_argument("--timeout", type=float, default=None, help="stop this process after so many seconds")
    tune.add_argument(
        "--seeds",
        default=f"{DEFAULT_SEEDS[0]}-{DEFAULT_SEEDS[-1]}",
        help="the tuning seeds every trial runs: a range (0-9), a list (0,3,7; one seed: 0,) or a count (10: 0-9)",
    )
    tune.add_argument("--steps", type=int, default=3000, help="each seed's training budget in environment steps")
    tune.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="the mean greedy return that counts as solved (default: the env's reward threshold)",
    )
    tune.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (default: 10%% apart)")
    tune.add_argument("--eval-episodes", type=int, default=20, help="greedy episodes per evaluation")
    tune.add_argument(
        "--steps-per-failure",
        type=float,
        default=STEPS_PER_FAILURE,
        help="how many steps to solve weigh as much as one failure in the cost",
    )
    tune.add_argument(
        "--params",
        default=None,
        help="comma-separated fields to search (default: every tunable field that applies to the env)",
    )
    tune.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a SurviveConfig field fixed for every trial (VALUE as JSON, else a string); repeat",
    )
    tune.add_argument(
        "--storage",
        default=None,
        help="where the study lives: a journal file's path (default: tune/<ENV>.journal; no server needed) or a "
        "database URL Optuna takes (sqlite:///tune.db, postgresql://user:password@host/db) to share one study "
        "between machines",
    )
    tune.add_argument("--study", default=None, help="the study's name in the storage (default: survive-<ENV>)")
    tune.add_argument(
        "--sampler-seed",
        type=int,
        default=None,
        help="seed of the TPE sampler (default: random; processes sharing a study need seeds of their own, or "
        "they draw the same trials)",
    )
    tune.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
    tune.set_defaults(run=run_tune)


def run_tune(args: argparse.Namespace) -> int:
    """Check every setting before any trial runs, then run trials until the study holds --trials."""
    try:
        import optuna
    except ImportError:
        raise ValueError(OPTUNA_MISSING) from None

    from survive.cli_help import field_values
    from survive.compare.algos import action_kind
    from survive.compare.report import threshold_for
    from survive.compare.runs import parse_seeds
    from survive.config import SurviveConfig
    from survive.envs import known_env
    from survive.tune.study import (
        TuneSettings,
        check_fixed_fits,
        default_params,
        default_storage,
        finished_trials,
        open_study,
        search_space,
        shown_storage,
        zoo_snippet,
    )

    for name, value in (("--trials", args.trials), ("--steps", args.steps), ("--eval-episodes", args.eval_episodes)):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    if args.steps_per_failure <= 0:
        raise ValueError(f"--steps-per-failure must be > 0, got {args.steps_per_failure}")
    known_env(args.env)  # an unknown env id fails here, with Gymnasium's suggestion and survive's
    fixed = field_values(args.set, "--set")
    SurviveConfig.from_dict(fixed)  # a bad fixed field fails before any trial, an unknown one by name
    params = None if args.params is None else tuple(sorted({p.strip() for p in args.params.split(",") if p.strip()}))
    space = search_space(params, action_kind(args.env) == "box", fixed)
    both = sorted(set(space) & set(fixed))
    if both:
        raise ValueError(f"{', '.join(both)}: both searched (--params) and fixed (--set); choose one")
    check_fixed_fits(space, fixed)
    settings = TuneSettings(
        env_id=args.env,
        threshold=threshold_for(args.env, args.threshold),
        seeds=tuple(parse_seeds(args.seeds)),
        steps=args.steps,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        steps_per_failure=args.steps_per_failure,
        fixed=fixed,
        params=params,
    )
    storage = args.storage or default_storage(args.env)
    name = args.study or f"survive-{args.env}"
    study = open_study(settings, storage, name, args.sampler_seed, first=default_params(space, fixed))
    already = len(finished_trials(study))
    print(f"survive tune: study {name!r} in {shown_storage(storage)}: {already} of {args.trials} trials done; "
          f"searching {', '.join(space)}", flush=True)  # fmt: skip
    _optimize(study, settings, space, args, optuna)  # each run sets PyTorch's threads to 1 itself
    done = finished_trials(study)
    complete = [t for t in done if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        hint = "rerun the same command to go on" if len(done) < args.trials else "raise --trials to go on"
        print(f"survive tune: no trial has finished all its seeds; {hint}", file=sys.stderr)
        return 1
    print(f"survive tune: {len(done)} trials ({len(complete)} finished, {len(done) - len(complete)} pruned); "
          f"the best as a zoo entry:")  # fmt: skip
    print(zoo_snippet(study, settings, storage))
    return 0


def _optimize(study: Any, settings: Any, space: dict[str, Any], args: argparse.Namespace, optuna: Any) -> None:
    from tqdm import tqdm

    from survive.signals import ctrl_c_raises
    from survive.tune.study import TrialError, finished_trials, objective

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    already = len(finished_trials(study))
    if already >= args.trials:
        return
    bar = tqdm(total=args.trials, initial=already, unit="trial", disable=not args.progress, dynamic_ncols=True)

    failed_in_a_row = [0]

    def show(study: Any, trial: Any) -> None:
        failed_in_a_row[0] = failed_in_a_row[0] + 1 if trial.state == optuna.trial.TrialState.FAIL else 0
        if failed_in_a_row[0] >= FAILURES_IN_A_ROW:
            bar.write(f"survive tune: {FAILURES_IN_A_ROW} trials in a row failed (their errors above); stopping")
            study.stop()
        bar.n = min(args.trials, len(finished_trials(study)))  # other processes' trials count too
        try:
            best = study.best_trial
            bar.set_postfix_str(f"best cost {best.value:.2f} (trial {best.number})")
        except ValueError:  # no trial finished yet
            pass
        bar.refresh()
        state = trial.state.name.lower()
        value = "" if trial.value is None else f", cost {trial.value:.2f}"
        error = f" ({trial.user_attrs['error']})" if "error" in trial.user_attrs else ""
        bar.write(f"trial {trial.number} {state}{value}: {json.dumps(trial.params)}{error}")

    # Ctrl-C stops the trial even where the parent ignored SIGINT: it is then asked again, not run to its end
    try:
        with ctrl_c_raises():
            study.optimize(
                lambda trial: objective(trial, settings, space),
                n_trials=None,  # MaxTrialsCallback stops at --trials finished or pruned, failed ones not counted
                timeout=args.timeout,
                callbacks=[optuna.study.MaxTrialsCallback(args.trials, states=states), show],
                catch=(TrialError,),  # a trial that cannot run fails, not the study
            )
    finally:
        bar.close()
