"""The ``survive`` command line: ``survive train``, ``survive eval``, ``survive dangermap`` and ``survive plot``.

Every SurviveConfig field is an option of ``survive train``, with its docstring as help and its
default shown, so ``--help`` documents itself from the config.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
import typing
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from survive.cli_help import HelpFormatter, add_zoo_options, zoo_config
from survive.config import PRESETS, SurviveConfig, accepts, field_docs
from survive.evaluation import EVAL_SEED_OFFSET
from survive.files import write_whole
from survive.folder_lock import FolderBusyError, FolderLock


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError, FolderBusyError) as error:
        print(f"survive {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:  # Ctrl-C (or SIGTERM where a command takes it) before anything was saved
        from survive.signals import stopped_by

        word, code = stopped_by(stop)
        print(f"survive {args.command}: {word}", file=sys.stderr)
        return code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="survive",
        description="Survive: model-based reinforcement learning that learns where failure lies and avoids it.",
        formatter_class=HelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for add_command in (_add_train_command, _add_eval_command, _add_dangermap_command, _add_plot_command):
        add_command(commands)
    from survive.compare.cli import add_compare_commands  # compare and report: the paper's section 5

    add_compare_commands(commands)
    from survive.tune.cli import add_tune_command  # optuna is imported only when tune runs

    add_tune_command(commands)
    return parser


def _add_train_command(commands: Any) -> None:
    """``survive train``: train an agent: the run folder's agent, config, log and summary."""
    train = commands.add_parser(
        "train",
        help="train an agent and save it with its config and log",
        description="Train Survive, save the agent into OUT/agent, its config and training log beside it, "
        "then evaluate it greedily and print a summary.",
        formatter_class=HelpFormatter,
    )
    train.add_argument(
        "--env",
        default=None,
        help="Gymnasium env id (Box observations of any shape, Discrete or bounded Box actions) "
        "(default: CartPole-v1; with --resume, the saved agent's)",
    )
    train.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="""keyword arguments for gym.make, a JSON object, e.g. '{"use_lidar": false}'; saved with the agent, so """
        "eval and --resume make the same env (default: none)",
    )
    train.add_argument("--steps", type=int, default=5_000, help="environment steps of training")
    train.add_argument(
        "--seed", type=int, default=None, help="seed of the models, exploration and the env (default: 0)"
    )
    train.add_argument(
        "--out", type=Path, default=None, help="run folder to write (default: runs/ENV, e.g. runs/CartPole-v1)"
    )
    existing = train.add_mutually_exclusive_group()
    existing.add_argument(
        "--resume",
        action="store_true",
        help="continue the agent saved in OUT for --steps more steps (its config, its step count and log)",
    )
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run in OUT (its agent, config, summary, log, figures); other files are kept",
    )
    train.add_argument(
        "--checkpoint-every",
        type=int,
        default=DEFAULT_CHECKPOINT_EVERY,
        help="save the agent into OUT/agent every this many steps (and at step 0), so that a killed run loses "
        "at most these and --resume goes on from the last",
    )
    train.add_argument("--eval-episodes", type=int, default=20, help="greedy episodes of the final evaluation")
    train.add_argument("--preset", choices=PRESETS, default="default", help="config to start from")
    add_zoo_options(train, "train", "options given here override it")
    train.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
    train.add_argument(
        "--threads",
        type=int,
        default=1,
        help="threads PyTorch and NumPy's BLAS may use while the agent works (the networks are tiny: more "
        "threads made training 8x slower on a busy 2-core machine); 0 leaves the libraries' own settings",
    )
    config_group = train.add_argument_group("agent config (SurviveConfig; unset options keep the preset's value)")
    _add_config_options(config_group)
    train.set_defaults(run=_train)


def _add_eval_command(commands: Any) -> None:
    """``survive eval``: evaluate a saved agent greedily."""
    evaluate = commands.add_parser(
        "eval",
        help="evaluate a saved run greedily",
        description="Evaluate a saved agent greedily on a freshly seeded env and print its returns.",
        formatter_class=HelpFormatter,
    )
    evaluate.add_argument(
        "run_path", metavar="RUN", type=Path, help="a run folder (from survive train) or an agent folder"
    )
    evaluate.add_argument("--episodes", type=int, default=100, help="greedy episodes to run")
    evaluate.add_argument(
        "--env",
        default=None,
        help="the env to evaluate in (default: the saved one's id; an id of the module:id form whose module is not "
        "survive's is made only when named here, since survive imports no module on a file's word)",
    )
    evaluate.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="keyword arguments for gym.make, a JSON object (default: those the agent was trained with)",
    )
    evaluate.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"seed of the evaluation env (default: the run's seed + {EVAL_SEED_OFFSET})",
    )
    evaluate.add_argument(
        "--pass-state",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="pass predict's returned state (the plan) back with the next observation, as SB3's evaluate_policy "
        "does; --no-pass-state plays the plain `action, _ = model.predict(obs)` loop",
    )
    evaluate.add_argument(
        "--video",
        type=Path,
        default=None,
        help="also record the episodes to this .gif or .mp4: the env's rendering and the predicted danger of each "
        "action (needs survive[video])",
    )
    evaluate.add_argument("--fps", type=int, default=None, help="video frames per second (default: the env's)")
    evaluate.set_defaults(run=_eval)


def _add_dangermap_command(commands: Any) -> None:
    """``survive dangermap``: draw the learned danger map."""
    dangermap = commands.add_parser(
        "dangermap",
        help="draw the learned danger map (the paper's figures 6 and 7)",
        description="Draw D, the learned danger map, as contours over every pair of state dimensions "
        "(DIR/danger_pairs) and as surfaces over two dimensions for several values of the others "
        "(DIR/danger_surfaces). Values are in observation units (radians for angles).",
        formatter_class=HelpFormatter,
    )
    dangermap.add_argument(
        "run_path", metavar="RUN", type=Path, help="a run folder (from survive train) or an agent folder"
    )
    dangermap.add_argument("--out", type=Path, default=None, help="folder for the figures (default: RUN/figures)")
    dangermap.add_argument(
        "--format", nargs="+", choices=("png", "svg", "pdf"), default=["png"], help="file formats to write"
    )
    dangermap.add_argument("--resolution", type=int, default=200, help="grid points per axis of each contour panel")
    dangermap.add_argument("--surface-resolution", type=int, default=60, help="grid points per axis of each surface")
    dangermap.add_argument(
        "--slice",
        nargs="+",
        default=["zero"],
        metavar="VALUE",
        help="where dimensions off a panel's axes are held: zero, mean (of the visited states) or one number per "
        "state dimension",
    )
    dangermap.add_argument(
        "--dims", type=int, nargs="+", default=None, help="dimensions whose pairs are contoured (default: all)"
    )
    dangermap.add_argument(
        "--axes",
        type=int,
        nargs="+",
        default=None,
        help="the two dimensions of the surfaces (default: cart position and pole angle for CartPole, else 0 1)",
    )
    dangermap.add_argument(
        "--values",
        type=float,
        nargs="+",
        default=[0.0, 1.0, 2.0, 3.0, 4.0],
        help="values each other dimension takes, one surface panel each, in observation units (radians for "
        "angles: the panel titles show both, the axes degrees)",
    )
    dangermap.add_argument(
        "--vary",
        type=int,
        nargs="+",
        default=None,
        help="the other dimensions that get a row of surfaces (default: all)",
    )
    dangermap.add_argument(
        "--visited",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="overlay the states the danger model was trained on, coloured by their danger label",
    )
    dangermap.add_argument(
        "--figures",
        nargs="+",
        choices=("pairs", "surfaces"),
        default=["pairs", "surfaces"],
        help="which figures to draw",
    )
    dangermap.set_defaults(run=_dangermap)


def _add_plot_command(commands: Any) -> None:
    """``survive plot``: draw a run's training curves."""
    plot = commands.add_parser(
        "plot",
        help="draw a run's training curves to an image",
        description="Draw the training curves of progress.csv (episode length, failures, losses, epsilon, time) "
        "without TensorBoard; several runs are overlaid.",
        formatter_class=HelpFormatter,
    )
    plot.add_argument("run_paths", metavar="RUN", type=Path, nargs="+", help="run folders written by survive train")
    plot.add_argument(
        "--out", type=Path, default=None, help="image to write, .png/.svg/.pdf (default: RUN/training_curves.png)"
    )
    plot.add_argument(
        "--window",
        type=int,
        default=None,
        help="episodes in the centred moving average of noisy curves (default: a fifth of the run's episodes, "
        "at most 20)",
    )
    plot.set_defaults(run=_plot)


def _add_config_options(group: argparse._ArgumentGroup) -> None:
    docs, defaults = field_docs(SurviveConfig), SurviveConfig()
    hints = typing.get_type_hints(SurviveConfig)
    for field in dataclasses.fields(SurviveConfig):
        flag, hint = "--" + field.name.replace("_", "-"), hints[field.name]
        default = getattr(defaults, field.name)
        # unset options are absent from the namespace (SUPPRESS), so the help shows the config's default, not None
        accepted = accepts(field.name)
        help_text = f"{docs.get(field.name, '')} ({accepted.describe() + '; ' if accepted else ''}default: {default})"
        kwargs: dict[str, Any] = {"default": argparse.SUPPRESS, "help": help_text}
        if hint is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(hint) is tuple:
            kwargs.update(type=int, nargs="+", metavar="WIDTH")
        elif typing.get_origin(hint) is typing.Literal:
            kwargs["choices"] = typing.get_args(hint)
        else:  # "float | None": the flag takes the float; "Literal[...] | None": one of the choices
            taken = next((t for t in typing.get_args(hint) if t is not type(None)), hint)
            if typing.get_origin(taken) is typing.Literal:
                kwargs["choices"] = typing.get_args(taken)
            else:
                kwargs["type"] = taken
                kwargs["metavar"] = {int: "N", float: "X", str: "NAME"}.get(taken, "VALUE")
        group.add_argument(flag, dest=f"config_{field.name}", **kwargs)


def _config_from_args(args: argparse.Namespace, env_id: str) -> tuple[SurviveConfig, dict[str, Any]]:
    """The config of a new run and where it came from: the preset, ``env_id``'s zoo entry over the default
    preset (unless --no-hyperparams), then the options given; each step said on stderr."""
    base, source = zoo_config(env_id, args.preset, args.hyperparams, args.no_hyperparams, "train")
    changes = {}
    for field in dataclasses.fields(SurviveConfig):
        value = getattr(args, f"config_{field.name}", None)
        if value is not None:
            changes[field.name] = tuple(value) if isinstance(value, list) else value
    if changes:
        source = {**source, "options": sorted(changes)}
    return base.replace(**changes), source


RUN_FILES = ("agent", "config.json", "summary.json", "progress.csv", "training_curves.png", "figures")
"""What ``survive train`` writes into a run folder (and ``--overwrite`` replaces), besides TensorBoard events."""
DEFAULT_ENV = "CartPole-v1"
DEFAULT_CHECKPOINT_EVERY = 1000
EXIT_TRAINING_ERROR = 1
"""``train``'s exit code when the env's observation turned NaN (the agent learned so far is saved)."""
EXIT_ENV_ERROR = 3
"""``train``'s exit code when the env (or anything else inside learn) raised (the agent learned so far is saved)."""


def _train(args: argparse.Namespace) -> int:
    if args.steps < 1 or args.eval_episodes < 1:
        raise ValueError(f"--steps and --eval-episodes must be >= 1, got {args.steps} and {args.eval_episodes}")
    if args.checkpoint_every < 1:
        raise ValueError(f"--checkpoint-every must be >= 1 (steps), got {args.checkpoint_every}")
    if args.resume and args.seed is not None:
        raise ValueError("--resume continues the saved agent with its own seed; drop --seed")
    args.seed = 0 if args.seed is None else args.seed
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.threads < 0:
        raise ValueError(f"--threads must be >= 1, or 0 for the libraries' own settings, got {args.threads}")
    out = _run_folder(args)
    created = not out.exists()
    try:
        with FolderLock(out, "training"):  # one train at a time per run folder
            return _train_into(out, args)
    finally:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a command refused before it wrote anything leaves no folder behind


def _train_into(out: Path, args: argparse.Namespace) -> int:
    """``survive train`` in the run folder ``out``, which this process has locked."""
    import traceback

    from survive.envs import ObservationError
    from survive.signals import Terminated, deferred_signals, stop_on_signals, stop_within, stopped_by

    # everything is checked and the agent built before the run folder is touched: a bad option leaves it as it was
    agent, replaced = _resumed_agent(args, out) if args.resume else _new_agent(args, out)
    env_id = agent.env_id or args.env
    agent.torch_threads = args.threads or None
    # Ctrl-C and SIGTERM (timeout, Slurm, docker stop) stop training alike, and the agent is saved; the first
    # Ctrl-C still evaluates it, a second one or SIGTERM ends the command as soon as the agent is written
    stops: list[KeyboardInterrupt] = []
    start, status, error, code = time.perf_counter(), "finished", None, 0
    begun = {"env": env_id, "seed": agent.seed, "config_source": agent.config_source, "status": "in progress",
             "started_at_step": agent.num_timesteps}  # fmt: skip

    def checkpointed(saved: Any) -> None:  # a run killed now resumes from this step; its summary says so
        _write_json(out / "summary.json", {**begun, "checkpoint_timesteps": saved.num_timesteps})

    with stop_on_signals():
        try:
            with deferred_signals():  # the folder is prepared whole, or not at all
                _prepare_run_folder(agent, out, replaced, args.resume)
                agent.save(out / "agent")  # step 0's checkpoint: --resume works from the first moment
                checkpointed(agent)
            checkpoints = _checkpoints(args.checkpoint_every, out / "agent", checkpointed)
            agent.learn(
                args.steps, callback=checkpoints, progress_bar=args.progress, reset_num_timesteps=not args.resume
            )
        except KeyboardInterrupt as stop:
            stops.append(stop)
            print(f"{stopped_by(stop)[0]} at step {agent.num_timesteps}; saving what was learned", file=sys.stderr)
        except ObservationError as failure:  # the env returned NaN: keep everything learned up to that step
            status, error, code = "error", str(failure), EXIT_TRAINING_ERROR
        except Exception as failure:  # noqa: BLE001 - the env (or a wrapper, a callback) raised: keep what was learned
            wrapped = stop_within(failure)  # a signal that a library wrapped in an error of its own is still a stop
            if wrapped is not None:
                stops.append(wrapped)
                print(
                    f"{stopped_by(wrapped)[0]} at step {agent.num_timesteps}; saving what was learned", file=sys.stderr
                )
            else:
                traceback.print_exc()
                status, code = "error", EXIT_ENV_ERROR
                error = f"the env or training raised {type(failure).__name__} at step {agent.num_timesteps}: {failure}"
        train_s = time.perf_counter() - start
        _written_whole(lambda: agent.save(out / "agent"), stops)  # a second Ctrl-C waits for it
        summary: dict[str, Any] = {
            "env": env_id,
            "seed": agent.seed,
            "config_source": agent.config_source,
            "status": status,
            "error": error,
            "timesteps": agent.num_timesteps,
            "episodes": agent.episodes,
            "failures": agent.failures,
            "train_s": round(train_s, 2),
        }
        evaluated = None
        if status != "error" and len(stops) < 2 and not any(isinstance(stop, Terminated) for stop in stops):
            if stops:
                print(
                    f"the agent is saved; evaluating it over {args.eval_episodes} episodes (Ctrl-C again to skip)",
                    file=sys.stderr,
                )
            try:
                evaluated = _final_evaluation(agent, env_id, args)
            except KeyboardInterrupt as stop:
                stops.append(stop)
                print("evaluation stopped; the agent is saved", file=sys.stderr)
        if evaluated is not None:
            summary.update(evaluated[2])
        if stops:
            summary["status"] = "terminated" if any(isinstance(stop, Terminated) for stop in stops) else "interrupted"
        _written_whole(lambda: _write_json(out / "summary.json", summary), stops)
    counts = f"{agent.episodes} episodes, {agent.failures} failures"
    print(f"trained to step {agent.num_timesteps} in {train_s:.1f} s: {counts}")
    if evaluated is not None:
        returns, stateless, _ = evaluated
        eval_seed = summary["eval_seed"]
        print(
            f"greedy evaluation over {args.eval_episodes} episodes "
            f"(env seeds {eval_seed}-{eval_seed + args.eval_episodes - 1}):\n"
            f"  predict's state passed back (evaluate_policy): {_returns_line(returns)}\n"
            f"  plain predict(obs) loop, state dropped:        {_returns_line(stateless)}"
        )
    print(f"saved the agent to {out / 'agent'}, its log to {out / 'progress.csv'}")
    if status == "error":
        print(
            f"survive train: error: training stopped at step {agent.num_timesteps}: {error}; what was learned is "
            f"saved (survive train --resume --out {out} goes on from there)",
            file=sys.stderr,
        )
        return code
    if stops:  # SIGTERM's code if one came, else Ctrl-C's
        return max(stopped_by(stop)[1] for stop in stops)
    return 0


def _checkpoints(every: int, folder: Path, on_save: Any) -> Any:
    """The CLI's checkpoints: a :class:`survive.callbacks.CheckpointCallback` whose saves no Ctrl-C or SIGTERM
    cuts short (one that comes meanwhile stops training once the save is whole)."""
    from survive.callbacks import CheckpointCallback
    from survive.signals import deferred_signals

    class Shielded(CheckpointCallback):
        def _on_step(self) -> bool:
            with deferred_signals():
                return super()._on_step()

    return Shielded(every, folder, on_save)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """``data`` as ``path``, replaced whole (a reader or a kill never sees half of it)."""
    write_whole(path, json.dumps(data, indent=2) + "\n")


def _written_whole(write: Any, stops: list[KeyboardInterrupt]) -> None:
    """``write()``, which no Ctrl-C or SIGTERM cuts short: one that comes meanwhile is added to ``stops``."""
    from survive.signals import deferred_signals

    try:
        with deferred_signals():
            write()
    except KeyboardInterrupt as stop:
        stops.append(stop)


def _final_evaluation(agent: Any, env_id: str, args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any]]:
    """The greedy evaluation ``train`` ends with, both ways: (returns, stateless returns, summary fields)."""
    from survive.evaluation import evaluate, make_eval_envs

    eval_seed = agent.seed + EVAL_SEED_OFFSET
    envs = make_eval_envs(env_id, args.eval_episodes, agent.env_kwargs)  # all at once, one predict call a step
    returns = evaluate(agent, envs, args.eval_episodes, seed=eval_seed, progress=args.progress)
    stateless = evaluate(agent, envs, args.eval_episodes, eval_seed, pass_state=False, progress=args.progress)
    fields = {
        "eval_episodes": args.eval_episodes,
        "eval_seed": eval_seed,
        "eval_return_mean": float(returns.mean()),
        "eval_return_std": float(returns.std()),
        "eval_return_mean_stateless": float(stateless.mean()),
        "eval_return_std_stateless": float(stateless.std()),
    }
    return returns, stateless, fields


def _run_folder(args: argparse.Namespace) -> Path:
    """The run folder: ``--out``, or runs/ENV for a new run (a resumed one must name its folder)."""
    if args.resume:
        if args.out is None:
            raise ValueError("--resume needs --out: the run folder whose agent to continue")
        return Path(args.out)
    env_id = args.env or DEFAULT_ENV
    return Path(args.out) if args.out is not None else Path("runs") / env_id.replace("/", "_").replace(":", "_")


def _new_agent(args: argparse.Namespace, out: Path) -> tuple[Any, list[str]]:
    """The agent of a new run, and what of an earlier run in ``out`` ``--overwrite`` replaces; nothing is
    written yet."""
    from survive import Survive
    from survive.envs import parse_env_kwargs

    env_id = args.env or DEFAULT_ENV
    written = [name for name in RUN_FILES if (out / name).exists()] + [
        p.name for p in out.glob("events.out.tfevents.*")
    ]
    if written and not args.overwrite and not (out / "agent").exists():
        # a run killed before its first checkpoint: nothing was learned, so nothing is lost by starting again
        print(
            f"{out} holds a run that saved no agent ({', '.join(sorted(written))}): starting it again", file=sys.stderr
        )
    elif written and not args.overwrite:
        raise ValueError(
            f"{out} already holds a run ({', '.join(sorted(written))}): pass --resume to continue its agent, "
            "--overwrite to replace it, or another --out"
        )
    config, source = _config_from_args(args, env_id)
    agent = Survive(env_id, config=config, seed=args.seed, env_kwargs=parse_env_kwargs(args.env_kwargs))
    agent.config_source = source
    return agent, written


def _prepare_run_folder(agent: Any, out: Path, replaced: list[str], resumed: bool) -> None:
    """Remove what ``replaced`` names from the run folder ``out``, and start the run's log and config there
    (a resumed run's log goes on, its config stays)."""
    for name in replaced:
        path = out / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    if resumed:
        _log_up_to(out / "progress.csv", agent.num_timesteps)
    agent.set_log_dir(out)  # a resumed run's progress.csv goes on, its step counts continuing
    if not resumed:
        (out / "config.json").write_text(json.dumps(agent.config.to_dict(), indent=2) + "\n")


def _log_up_to(log: Path, timesteps: int) -> None:
    """Drop the rows of ``log`` (progress.csv) past ``timesteps``: the episodes a killed run logged after its
    last checkpoint, which the resumed run plays again."""
    import csv
    import io

    if not log.is_file():
        return
    with log.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows or "timesteps" not in rows[0]:
        return
    column = rows[0].index("timesteps")
    kept = [rows[0]] + [
        row for row in rows[1:] if len(row) > column and row[column].isdigit() and int(row[column]) <= timesteps
    ]
    if len(kept) < len(rows):
        text = io.StringIO(newline="")
        csv.writer(text).writerows(kept)
        write_whole(log, text.getvalue())


def _resumed_agent(args: argparse.Namespace, out: Path) -> tuple[Any, list[str]]:
    from survive import Survive
    from survive.envs import parse_env_kwargs
    from survive.serialization import AGENT_JSON

    if not (out / "agent" / AGENT_JSON).is_file():
        raise FileNotFoundError(f"--resume: {out} holds no saved agent (agent/{AGENT_JSON}); train into it first")
    given = [
        f"--{f.name.replace('_', '-')}"
        for f in dataclasses.fields(SurviveConfig)
        if getattr(args, f"config_{f.name}", None) is not None
    ]
    given += ["--hyperparams"] * (args.hyperparams is not None) + ["--no-hyperparams"] * args.no_hyperparams
    if given or args.preset != "default":
        raise ValueError(
            f"--resume continues the saved agent with its own config; drop {', '.join(given) or '--preset'} "
            "(or train a new run with --overwrite)"
        )
    agent = Survive.load(out / "agent", env=args.env)
    if args.env is not None and agent.env_id not in (None, args.env):
        raise ValueError(f"--resume: the agent in {out} was trained on {agent.env_id}, not {args.env}")
    if args.env_kwargs is not None and parse_env_kwargs(args.env_kwargs) != agent.env_kwargs:
        raise ValueError(
            f"--resume: the agent in {out} was trained with the env kwargs {agent.env_kwargs}, "
            f"not {args.env_kwargs}; drop --env-kwargs to go on with its own"
        )
    return agent, []


def _returns_line(returns: Any) -> str:
    return f"return {returns.mean():.1f} +/- {returns.std():.1f} (min {returns.min():.0f}, max {returns.max():.0f})"


def resolve_agent_path(path: Path) -> Path:
    """A run folder (holding agent/) or an agent folder -> the agent folder."""
    from survive.serialization import AGENT_JSON

    if (path / "agent" / AGENT_JSON).is_file():
        return path / "agent"
    if (path / AGENT_JSON).is_file() or path.name == AGENT_JSON:
        return path
    raise FileNotFoundError(f"{path}: neither a run folder (with agent/{AGENT_JSON}) nor an agent folder")


def _eval(args: argparse.Namespace) -> int:
    from survive import Survive
    from survive.envs import file_env_id, make_env, parse_env_kwargs, untrusted_module_message
    from survive.evaluation import evaluate_episodes, make_eval_envs

    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed must be >= 0 (episode i is played from seed + i), got {args.seed}")
    given = None if args.env_kwargs is None else parse_env_kwargs(args.env_kwargs)
    with warnings.catch_warnings():  # an env that cannot be made is said below, with what to do
        warnings.simplefilter("ignore")
        path = resolve_agent_path(args.run_path)
        # with the agent's own env kwargs replaced, its env is made here, with these
        agent = Survive.load(path, open_env=False) if given is not None else Survive.load(path, env=args.env)
        env_id = args.env or (agent.env_id and file_env_id(agent.env_id))
        if given is not None:
            if env_id:
                agent.set_env(make_env(env_id, kwargs=given))
            agent.env_kwargs = given
    if agent.env is None or not env_id:
        why = untrusted_module_message(agent.env_id) if agent.env_id and not env_id else "it cannot be made here"
        raise ValueError(
            f"the saved env {agent.env_id!r} is not opened ({why}), so the agent cannot be evaluated: pass --env ID"
        )
    seed = args.seed if args.seed is not None else agent.seed + EVAL_SEED_OFFSET
    if args.video is not None:
        from survive.plots import record_video

        video_env = make_env(env_id, render_mode="rgb_array", kwargs=agent.env_kwargs)
        returns = record_video(
            agent, args.video, args.episodes, seed=seed, fps=args.fps, env=video_env, pass_state=args.pass_state
        )
        failed = ""  # the video's episodes are judged by their frames, not counted here
    else:
        envs = make_eval_envs(env_id, args.episodes, agent.env_kwargs)
        played = evaluate_episodes(agent, envs, args.episodes, seed=seed, pass_state=args.pass_state, progress=True)
        returns = played.returns
        # the games report a crash rate, the field's count of failures (failure='info:crashed' for highway)
        failed = f"; failed {int(played.failed.sum())} of {args.episodes} (failure={agent.config.failure!r})"
    pattern = "state passed back" if args.pass_state else "stateless predict(obs)"
    seeds = f"env seeds {seed}-{seed + args.episodes - 1}" if args.episodes > 1 else f"env seed {seed}"
    print(f"{env_id}: greedy episodes ({args.episodes}, {pattern}, {seeds}): {_returns_line(returns)}{failed}")
    if args.video is not None:
        print(f"wrote the episodes to {args.video}")
    return 0


def _dangermap(args: argparse.Namespace) -> int:
    from survive import Survive
    from survive.plots import danger_pairs, danger_surfaces, save_figure
    from survive.plots.dangermap import surface_panels
    from survive.plots.grid import check_resolution, slice_state

    agent = Survive.load(resolve_agent_path(args.run_path))
    out: Path = args.out if args.out is not None else args.run_path / "figures"
    where = _parse_slice(args.slice)
    # check every option before drawing anything
    check_resolution(args.resolution)
    check_resolution(args.surface_resolution)
    slice_state(agent, where)
    if "surfaces" in args.figures:
        surface_panels(agent, args.axes, args.values, args.vary)
    written, start = [], time.perf_counter()
    if "pairs" in args.figures:
        fig, _ = danger_pairs(agent, args.resolution, slice=where, dims=args.dims, visited=args.visited)
        written += save_figure(fig, out, "danger_pairs", args.format)
    if "surfaces" in args.figures:
        fig, _ = danger_surfaces(
            agent, args.axes, args.values, args.vary, args.surface_resolution, slice=where, visited=args.visited
        )
        written += save_figure(fig, out, "danger_surfaces", args.format)
    print(f"drew the danger map of {agent.env_id} in {time.perf_counter() - start:.1f} s:")
    for path in written:
        print(f"  {path}")
    return 0


def _parse_slice(words: list[str]) -> str | list[float]:
    if len(words) == 1 and words[0] in ("zero", "mean"):
        return words[0]
    try:
        return [float(w) for w in words]
    except ValueError:
        raise ValueError(
            f"--slice must be zero, mean or one number per state dimension, got {' '.join(words)}"
        ) from None


def _plot(args: argparse.Namespace) -> int:
    from survive.plots import plot_training_curves, save_figure

    out: Path = args.out if args.out is not None else args.run_paths[0] / "training_curves.png"
    fmt = out.suffix.lstrip(".").lower()
    if fmt not in ("png", "svg", "pdf"):
        raise ValueError(f"--out must end in .png, .svg or .pdf, got {out.name!r}")
    fig = plot_training_curves(args.run_paths, window=args.window)
    (path,) = save_figure(fig, out.parent, out.stem, [fmt])
    print(f"wrote the training curves to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
