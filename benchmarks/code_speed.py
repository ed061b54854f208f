"""This code's evaluations against an earlier commit's, timed in turns on one machine: the same agents, the
same evaluation seeds, each side in a fresh process of its own code, so that a change to any module
(planning, models, evaluation) is timed whole and both sides see the same load.

For each agent, each round runs both sides one after the other (old, new; the order alternates between
rounds), and each side plays two batched evaluations of ``--episodes`` greedy episodes, predict's state
passed back and dropped, after a short warm-up that compiles (numba's cache is per tree). The returns of
the two sides must be identical: a speed change must not change what the agent does.

    python benchmarks/code_speed.py --old c3080d6 [--new HEAD] [--rounds 3] [--episodes 20] [--name NAME]

Each commit is checked out as a git worktree under /tmp, so the working tree can change while it runs.
Agents: the committed demo agent (results/cartpole_seed0/agent, CartPole-v1) and a Hopper-v5 agent of
the default config trained here (seed 301, 1,000 steps, by the code running this script). Writes
benchmarks/results/code_speed.json (--name: code_speed_<name>.json): seconds per round, side and
pattern, their medians and the ratios new / old.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

PLAY = """
import json, sys, time
from survive import Survive
from survive.evaluation import evaluate, make_eval_envs
agent = Survive.load(sys.argv[1])
env_id, episodes = sys.argv[2], int(sys.argv[3])
evaluate(agent, make_eval_envs(env_id, 2), 2, 0, pass_state=True)  # compiles where the cache is cold
out = {}
for pattern, pass_state in (("state_passed", True), ("state_dropped", False)):
    envs = make_eval_envs(env_id, episodes)
    start = time.perf_counter()
    returns = evaluate(agent, envs, episodes, 1000, pass_state=pass_state)
    out[pattern] = {"seconds": time.perf_counter() - start, "returns": [float(r) for r in returns]}
print(json.dumps(out))
"""


def worktree(commit: str) -> tuple[Path, str]:
    """A commit checked out under /tmp (made once), and its full hash."""
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", commit], check=True, capture_output=True, text=True
    ).stdout.strip()
    path = Path(tempfile.gettempdir()) / f"survive_{commit[:10]}"
    if not path.exists():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), commit], check=True)
    return path, commit


def play(tree: Path, agent: Path, env_id: str, episodes: int) -> dict:
    """One side's two evaluations, in a process that imports survive from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", PLAY, str(agent), env_id, str(episodes)],
        env=env, cwd=tree, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def hopper_agent(folder: Path) -> Path:
    """A Hopper-v5 agent of the default config, seed 301, 1,000 steps (made once)."""
    path = folder / "hopper_default_seed301_1000"
    if not (path / "agent.json").exists():
        from survive import Survive

        Survive("Hopper-v5", seed=301).learn(1000).save(path)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", required=True, help="the earlier commit to time against")
    parser.add_argument("--new", default="HEAD", help="the commit to time (default: HEAD)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--name", help="results/code_speed_<name>.json (default: results/code_speed.json)")
    args = parser.parse_args(argv)
    from survive.compare.versions import versions

    (old, old_commit), (new, new_commit) = worktree(args.old), worktree(args.new)
    agents = {
        "CartPole-v1": RESULTS / "cartpole_seed0" / "agent",
        "Hopper-v5": hopper_agent(Path(tempfile.gettempdir())),
    }
    sides = {"old": old, "new": new}
    result: dict = {
        "protocol": {
            "old": old_commit,
            "new": new_commit,
            "rounds": args.rounds,
            "episodes": args.episodes,
            "agents": {
                "CartPole-v1": "results/cartpole_seed0/agent (the demo's committed agent)",
                "Hopper-v5": "the default config, seed 301, 1,000 steps, trained by the code running this script",
            },
            "evaluation": "batched, seeds 1000.., greedy; state passed back, then dropped; after a 2-episode warm-up",
        },
        "seconds": {},
        "identical_returns": {},
        "versions": versions(),
    }
    for env_id, agent in agents.items():
        seconds: dict = {side: {"state_passed": [], "state_dropped": []} for side in sides}
        identical = True
        for round_ in range(args.rounds):
            order = list(sides) if round_ % 2 == 0 else list(sides)[::-1]
            played = {side: play(sides[side], agent, env_id, args.episodes) for side in order}
            for side in sides:
                for pattern, out in played[side].items():
                    seconds[side][pattern].append(round(out["seconds"], 3))
            identical &= all(played["old"][p]["returns"] == played["new"][p]["returns"] for p in played["old"])
            print(env_id, "round", round_, {s: {p: v[-1] for p, v in seconds[s].items()} for s in sides}, flush=True)
        result["seconds"][env_id] = seconds
        result["identical_returns"][env_id] = identical
        result.setdefault("median_seconds", {})[env_id] = {
            side: {p: statistics.median(v) for p, v in seconds[side].items()} for side in sides
        }
        result.setdefault("ratios_new_to_old", {})[env_id] = {
            p: statistics.median(seconds["new"][p]) / statistics.median(seconds["old"][p]) for p in seconds["new"]
        }
    out = RESULTS / (f"code_speed_{args.name}.json" if args.name else "code_speed.json")
    out.write_text(json.dumps(result, indent=2) + "\n")
    for env_id, ratios in result["ratios_new_to_old"].items():
        same = "identical returns" if result["identical_returns"][env_id] else "RETURNS DIFFER"
        print(env_id, {p: f"{r:.2f}x" for p, r in ratios.items()}, same)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
