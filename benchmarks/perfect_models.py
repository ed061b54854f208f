"""The planner measured with perfect models (issue 36): the simulator as its transition model and the env's
own rule as its danger map, beside what the agent learned, to tell the planner's limits from the learners'.

For each start seed: an agent with the config (the default, with ``--set field=value`` over it) is made
with that seed, trained ``--train-steps`` steps where a learned part is asked for, and plays one
deterministic episode through :func:`survive.diagnostics.play` for every ``--model`` x ``--danger`` pair
asked (``true``/``learned`` x ``rule``/``graded``/``learned``), ``predict``'s state passed back.

    python benchmarks/perfect_models.py --env InvertedDoublePendulum-v5 --seeds 300-309 \\
        --model true --danger rule,graded --name default [--set planner=cem --set plan_iterations=3] \\
        [--max-steps 200] [--train-steps 20000]
    python benchmarks/perfect_models.py --env InvertedDoublePendulum-v5 --seeds 300-309 --reference search:21
    python benchmarks/perfect_models.py --env InvertedDoublePendulum-v5 --seeds 300-309 --danger graded \
        --value fitted --set planner=greedy --set action_levels=21 --name greedy_levels21
    python benchmarks/perfect_models.py --table [--env InvertedDoublePendulum-v5]

Each episode is written as it ends to ``results/perfect_models/<env>/<name>/<model>_<danger>/seed_<n>.json``
(the episode, the config's overrides, the command and the commit), and a seed already there is skipped,
so a run interrupted resumes. ``--table`` prints every setting found: per pair, the episodes' steps alive
(a balanced double pendulum lives its 1,000 steps, returning about 9,350), the episodes that lived to
their limit, and the model steps per decision. ``--reference`` plays a controller that knows the model
(LQR, or a one-step search graded by LQR's cost-to-go) instead of the agent: whether the body can be kept
up at the env's control rate, and what a planner needs to do it. ``--value fitted`` puts a survival value
fitted on the simulator by value iteration (:mod:`survive.diagnostics.fitted_value`) beside the rule, so
that the planner scores every state a plan ends in; it is fitted once per env and candidate set, saved as
``results/perfect_models/<env>/fitted_value_<n>candidates.safetensors`` with its record (``.json``), and
read back by later runs (pairs ``<model>_<danger>+fitted-value``); a fit interrupted goes on from its
last checkpoint (``...partial.safetensors``, every 10 rounds) when the command is run again.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from survive.compare.versions import source_commit
from survive.files import write_whole

RESULTS = Path(__file__).parent / "results" / "perfect_models"


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """``field=value`` strings as SurviveConfig fields (:func:`survive.cli_help.field_values`: JSON where a value
    parses, a string otherwise), an unknown field refused by name."""
    from survive import SurviveConfig
    from survive.cli_help import field_values

    try:
        out = field_values(pairs, "--set")
    except ValueError as error:
        raise SystemExit(str(error)) from None
    unknown = sorted(set(out) - set(SurviveConfig.__dataclass_fields__))
    if unknown:
        raise SystemExit(f"--set takes field=value with a SurviveConfig field, got {', '.join(unknown)}")
    return out


def run(args: argparse.Namespace) -> None:
    from survive import Survive, SurviveConfig
    from survive.compare.runs import parse_seeds
    from survive.diagnostics import body_of, play, world_for

    overrides = parse_overrides(args.set)
    config = SurviveConfig(**overrides)
    pairs = [(m, d) for m in args.model.split(",") for d in args.danger.split(",")]
    folder = RESULTS / args.env.replace("/", "_") / args.name
    fit = parse_fit(args.fit)
    value: Any = None
    suffix = {"none": "", "fitted": "+fitted-value", "learned": "+learned-value"}[args.value]
    if args.value == "fitted":
        value = fitted_value(args.env, config, fit)
    elif args.value == "learned":
        value = "learned"  # the agent's own, trained as a learned danger map is
    for seed in parse_seeds(args.seeds):
        todo = [(m, d) for m, d in pairs if not (folder / f"{m}_{d}{suffix}" / f"seed_{seed}.json").exists()]
        if not todo:
            continue
        agent, trained_s = Survive(args.env, config, seed=seed), 0.0
        if any("learned" in pair for pair in todo) or args.value == "learned":
            agent, trained_s = trained_agent(agent, folder / "agents" / f"seed_{seed}_{args.train_steps}steps", args)
        body = body_of(args.env)
        for model, danger in todo:
            world = world_for(agent, body, model, danger, value)
            episode = play(agent, args.env, world, [seed], args.max_steps)[0]
            record = {
                **episode.as_dict(),
                "env": args.env,
                "model": model,
                "danger": danger,
                "value": value_used(args.value, danger, agent),
                "overrides": overrides,
                "max_steps": args.max_steps,
                "train_steps": args.train_steps if "learned" in (model, danger, args.value) else 0,
                "train_seconds": round(trained_s, 1),
                "training_failures": agent.failures if "learned" in (model, danger, args.value) else 0,
                "command": " ".join(sys.argv),
                "commit": source_commit() or "unknown",
            }
            out = folder / f"{model}_{danger}{suffix}" / f"seed_{seed}.json"
            out.parent.mkdir(parents=True, exist_ok=True)
            write_whole(out, json.dumps(record, indent=1) + "\n")
            print(
                f"{args.name} {model}/{danger} seed {seed}: {episode.steps} steps, "
                f"return {episode.episode_return:.0f}, "
                f"{episode.model_steps_per_decision:.0f} model steps per decision, {episode.seconds:.0f} s",
                flush=True,
            )


def value_used(asked: str, danger: str, agent: Any) -> str:
    """The survival value an episode was judged with: the one asked for, or, where none was and the danger
    map is the agent's, the agent's own when it has one (``world_for`` takes it with its danger map)."""
    if asked == "none" and danger == "learned" and agent.models.value is not None:
        return "learned"
    return asked


def trained_agent(agent: Any, saved: Path, args: argparse.Namespace) -> tuple[Any, float]:
    """``agent`` trained ``--train-steps``, checkpointed into ``saved`` every 1,000 steps and kept there, so
    that the other rows of its seed, and a run killed while training, go on from it; -> (agent, seconds)."""
    from survive import Survive
    from survive.callbacks import CheckpointCallback

    seconds = saved.parent / f"{saved.name}.json"
    done = json.loads(seconds.read_text()) if seconds.is_file() else {"train_seconds": 0.0}
    if (saved / "agent.json").is_file():
        agent = Survive.load(saved, env=args.env)
        if agent.num_timesteps >= args.train_steps:  # its last checkpoint may be the end
            return agent, float(done["train_seconds"])
    begun = time.perf_counter()
    # the seconds so far, beside each checkpoint: a run killed and resumed counts both parts

    def note_seconds(_: Any) -> None:
        write_whole(seconds, json.dumps({"train_seconds": done["train_seconds"] + time.perf_counter() - begun}) + "\n")

    checkpoints = CheckpointCallback(1000, saved, on_save=note_seconds)
    agent.learn(args.train_steps - agent.num_timesteps, callback=checkpoints, reset_num_timesteps=False)
    trained = done["train_seconds"] + time.perf_counter() - begun
    agent.save(saved)
    write_whole(seconds, json.dumps({"train_seconds": round(trained, 1)}) + "\n")
    return agent, trained


def parse_fit(pairs: list[str]) -> dict[str, Any]:
    """``--fit field=value`` strings as :class:`survive.diagnostics.FitSettings` fields (values read as JSON)."""
    from survive.diagnostics import FitSettings

    known = set(FitSettings.__dataclass_fields__)
    out: dict[str, Any] = {}
    for pair in pairs:
        field, sep, text = pair.partition("=")
        if not sep or field not in known:
            raise SystemExit(
                f"--fit takes field=value with a FitSettings field ({', '.join(sorted(known))}), got {pair!r}"
            )
        out[field] = json.loads(text)
    return out


def fitted_value(env_id: str, config: Any, fit: dict[str, Any]) -> Any:
    """The survival value fitted on ``env_id``'s simulator over the candidates of an agent with ``config``
    (``fit``: FitSettings fields changed from their defaults, named in the file's name): read from its
    file where an earlier run saved it, else fitted (minutes to an hour) and saved."""
    from survive import Survive
    from survive.diagnostics import FitSettings, FittedValue, body_of, fit_survival_value

    actions = Survive(env_id, config, seed=0).actions
    named = "".join(f"_{k}{v}" for k, v in sorted(fit.items()))
    path = RESULTS / env_id.replace("/", "_") / f"fitted_value_{actions.n_candidates}candidates{named}.safetensors"
    if path.exists():
        return FittedValue.load(path)
    print(f"fitting a survival value on the simulator of {env_id} ({actions.n_candidates} candidates)", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.stem + ".partial.safetensors")  # a killed fit goes on from here
    settings = FitSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in fit.items()})
    value, record = fit_survival_value(env_id, body_of(env_id), actions, settings, progress=True, checkpoint=partial)
    value.save(path)
    partial.unlink()
    record = {**record, "commit": source_commit() or "unknown"}
    write_whole(path.with_suffix(".json"), json.dumps(record, indent=1) + "\n")
    return value


def linearized(body: Any) -> tuple[Any, Any]:
    """A (n, n) and B (n, nu) of one env step of a MuJoCo body around its rest state (init_qpos, no
    velocity) and no push, by central differences of the simulator; states are (qpos - rest, qvel)."""
    import numpy as np

    env = body.env
    rest, nq, nu = env.init_qpos.copy(), env.model.nq, env.model.nu

    def step(state: Any, push: Any) -> Any:
        env.data.qpos[:], env.data.qvel[:] = rest + state[:nq], state[nq:]
        env.do_simulation(push, env.frame_skip)
        return np.r_[env.data.qpos - rest, env.data.qvel]

    n, eps = nq + env.model.nv, 1e-5
    a = np.stack([(step(eps * e, np.zeros(nu)) - step(-eps * e, np.zeros(nu))) / (2 * eps) for e in np.eye(n)], 1)
    b = np.stack([(step(np.zeros(n), eps * e) - step(np.zeros(n), -eps * e)) / (2 * eps) for e in np.eye(nu)], 1)
    return a, b


def lqr(a: Any, b: Any, nq: int) -> tuple[Any, Any]:
    """The discrete LQR gain K (nu, n) and cost-to-go P (n, n) for Q = diag(10 per position, 0.1 per
    velocity), R = I, by iterating the Riccati equation."""
    import numpy as np

    q = np.diag([10.0] * nq + [0.1] * (len(a) - nq))
    r, p = np.eye(b.shape[1]), q.copy()
    for _ in range(5000):
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p = q + a.T @ p @ (a - b @ k)
    return k, p


def reference(args: argparse.Namespace) -> None:
    """A controller that knows the model, to say whether the body can be kept up at the env's control rate:
    ``lqr`` (linear feedback from the simulator's linearization at rest), or ``search:N`` (the action, of N
    evenly spaced in [-1, 1], whose next state has the least LQR cost-to-go: a one-step planner with a
    value that grades every state; N=3 is the agent's candidates {-1, 0, 1}), or ``graded-search:N`` (the
    same search scored by the graded rule's danger of the next state)."""
    import gymnasium as gym
    import numpy as np

    from survive.compare.runs import parse_seeds
    from survive.diagnostics import RuleDanger, body_of

    body = body_of(args.env)
    if not hasattr(body, "qpos_qvel") or body.env.model.nu != 1:
        raise SystemExit(
            "--reference is for the MuJoCo bodies of one actuator (InvertedPendulum-v5, InvertedDoublePendulum-v5)"
        )
    rest, nq = body.env.init_qpos, body.env.model.nq
    a, b = linearized(body)
    k, p = lqr(a, b, nq)
    searched = args.reference != "lqr"
    levels = np.linspace(-1.0, 1.0, int(args.reference.split(":")[1])) if searched else None
    graded = RuleDanger(body, graded=True) if args.reference.startswith("graded-search:") else None

    def state(observation: Any) -> Any:
        qpos, qvel = body.qpos_qvel(np.asarray(observation, np.float64))
        return np.r_[qpos - rest, qvel]

    name = f"reference_{args.reference.replace(':', '')}"
    folder = RESULTS / args.env.replace("/", "_") / name / ("true_graded" if graded is not None else "true_lqr-value")
    env = gym.make(args.env)
    for seed in parse_seeds(args.seeds):
        if (folder / f"seed_{seed}.json").exists():  # a rerun goes on with the seeds not yet played
            continue
        observation, _ = env.reset(seed=seed)
        total, steps, ended, began = 0.0, 0, False, time.perf_counter()
        while not ended:
            if levels is None:
                push = np.clip(-(k @ state(observation)), -1.0, 1.0)
            else:
                after = body.rollout(
                    np.repeat(np.asarray(observation, np.float64)[None], len(levels), 0), levels[:, None, None]
                )[0]
                if graded is not None:  # the graded rule's danger of the next state instead of LQR's value
                    costs = graded.danger_logits(after).tolist()
                else:
                    costs = [state(o) @ p @ state(o) + u * u for o, u in zip(after, levels)]
                push = levels[int(np.argmin(costs))][None]
            observation, reward, terminated, truncated, _ = env.step(push)
            total, steps, ended = total + float(reward), steps + 1, bool(terminated or truncated)
        record = {
            "seed": seed,
            "episode_return": total,
            "steps": steps,
            "terminated": bool(terminated),
            "model_steps_per_decision": 0 if levels is None else len(levels),
            "seconds": round(time.perf_counter() - began, 2),
            "inexact": 0,
            "env": args.env,
            "model": "true",
            "danger": "graded" if graded is not None else "lqr-value",
            "reference": args.reference,
            "command": " ".join(sys.argv),
            "commit": source_commit() or "unknown",
        }
        folder.mkdir(parents=True, exist_ok=True)
        write_whole(folder / f"seed_{seed}.json", json.dumps(record, indent=1) + "\n")
        print(f"{name} seed {seed}: {steps} steps, return {total:.0f}", flush=True)


def table(env: str | None) -> str:
    """A markdown table of every setting in the results folder (of ``env`` only, where given)."""
    import numpy as np

    rows = [
        "| env | setting | model / danger | seeds | steps alive, each | lived to the limit "
        "| model steps per decision |",
        "|---|---|---|---|---|---|---|",
    ]
    for env_folder in sorted(p for p in RESULTS.glob("*") if p.is_dir()):
        if env is not None and env_folder.name != env.replace("/", "_"):
            continue
        for setting in sorted(p for p in env_folder.glob("*") if p.is_dir()):
            for pair in sorted(p for p in setting.glob("*") if p.is_dir() and p.name != "agents"):
                runs = sorted((json.loads(f.read_text()) for f in pair.glob("seed_*.json")), key=lambda r: r["seed"])
                if not runs:
                    continue
                steps = [r["steps"] for r in runs]
                alive = sum(not r["terminated"] for r in runs)
                per_decision = np.median([r["model_steps_per_decision"] for r in runs])
                rows.append(
                    f"| {env_folder.name} | {setting.name} | {pair.name.replace('_', ' / ')} | "
                    f"{runs[0]['seed']}-{runs[-1]['seed']} | {' / '.join(f'{s:,}' for s in steps)} | "
                    f"{alive}/{len(runs)} | {per_decision:,.0f} |"
                )
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", default=None, help="env id (required unless --table)")
    parser.add_argument("--seeds", default="300-302", help="start seeds, e.g. 300-309 or 300,305 (default: 300-302)")
    parser.add_argument("--model", default="true", help="comma-separated, of true, learned (default: true)")
    parser.add_argument("--danger", default="rule", help="comma-separated, of rule, graded, learned (default: rule)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="a config field over the default; repeat"
    )
    parser.add_argument(
        "--value",
        choices=("none", "fitted", "learned"),
        default="none",
        help="a survival value beside the danger map: 'fitted' on the simulator by value iteration, 'learned' the "
        "agent's own (survival_value=True) (default: none; with --danger learned, the agent's own where it has one)",
    )
    parser.add_argument(
        "--fit",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="with --value fitted: a FitSettings field over its default, e.g. episode_steps=1000; repeat",
    )
    parser.add_argument("--name", default="default", help="the setting's name, its folder (default: default)")
    parser.add_argument("--max-steps", type=int, default=None, help="cap each episode (default: the env's time limit)")
    parser.add_argument(
        "--train-steps", type=int, default=5000, help="training before a learned part is used (default: 5000)"
    )
    parser.add_argument("--table", action="store_true", help="print the table of what has run, and run nothing")
    parser.add_argument(
        "--reference",
        default=None,
        metavar="lqr|search:N|graded-search:N",
        help="run a controller that knows the model instead of the agent (see reference())",
    )
    args = parser.parse_args()
    if args.table:
        print(table(args.env))
        return
    if args.env is None:
        parser.error("--env is required to run")
    if args.reference is not None:
        kind, _, levels = args.reference.partition(":")
        if args.reference != "lqr" and not (
            kind in ("search", "graded-search") and levels.isdigit() and int(levels) >= 2
        ):
            parser.error(
                f"--reference takes lqr, search:N or graded-search:N (N an integer >= 2), got {args.reference!r}"
            )
        reference(args)
        return
    run(args)


if __name__ == "__main__":
    main()
