"""What the paper's games cost Survive here: seconds a training step, and how they split between deciding
(the planner) and training (the models' gradient steps), with PyTorch's gradient steps and with the
compiled ones (``compiled_training``), on the default config.

Each unit (a game and a training path) trains one agent for ``--steps`` environment steps from seed 0 and
is written whole as it finishes, so a rerun goes on with the units not yet done (``units.py``). Games whose
package is not installed are skipped and said so (the ``games`` extra).

    python benchmarks/games_cost.py [--steps 500] [--games breakout,flappy,highway]

Writes benchmarks/results/games_cost.json (and each unit to benchmarks/results/games_cost/).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import time
from pathlib import Path
from typing import Any

from speed import timed
from units import finished_units, save_unit

RESULTS = Path(__file__).parent / "results"

GAMES: dict[str, dict[str, Any]] = {
    "breakout": {"id": "survive.games:MinAtar/Breakout-v1", "package": "minatar", "kwargs": {}, "config": {}},
    # 12 features instead of 180 lidar rays, and a time limit (the package sets none)
    "flappy": {
        "id": "survive.games:FlappyBird-v0",
        "package": "flappy_bird_gymnasium",
        "kwargs": {"use_lidar": False},
        "time_limit": 2000,
        "config": {},
    },
    "highway": {
        "id": "survive.games:highway-fast-v0",
        "package": "highway_env",
        "kwargs": {},
        "config": {"failure": "info:crashed"},
    },
}
"""Each game as the issue's notes say it is played (issue 34)."""


def measure(game: dict[str, Any], steps: int, compiled: bool) -> dict[str, Any]:
    """One agent trained ``steps`` steps: seconds in all, deciding and training, episodes, gradient steps."""
    import gymnasium as gym

    from survive import Survive, SurviveConfig

    env = gym.make(game["id"], **game["kwargs"])
    if "time_limit" in game:
        env = gym.wrappers.TimeLimit(env, game["time_limit"])
    spent = {"deciding_s": 0.0, "training_s": 0.0}
    agent = Survive(env, config=SurviveConfig(**game["config"], compiled_training=compiled), seed=0)
    agent.policy.decide = timed(agent.policy.decide, spent, "deciding_s")  # type: ignore[method-assign]
    agent.models.update = timed(agent.models.update, spent, "training_s")  # type: ignore[method-assign]
    start = time.perf_counter()
    agent.learn(steps)
    learn_s = time.perf_counter() - start
    gradient_steps = int(next(iter(agent.models.transition_optimizer.state.values()))["step"])
    return {
        "learn_s": round(learn_s, 2),
        "steps_per_s": round(steps / learn_s, 2),
        **{key: round(value, 2) for key, value in spent.items()},
        "episodes": agent.episodes,
        "failures": agent.failures,
        "gradient_steps_per_model": gradient_steps,
        "ms_per_gradient_step_pair": round(1e3 * spent["training_s"] / max(1, gradient_steps), 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=500, help="training steps of each unit")
    parser.add_argument("--games", default=",".join(GAMES), help=f"comma-separated, of {','.join(GAMES)}")
    args = parser.parse_args(argv)
    games = [name.strip() for name in args.games.split(",") if name.strip()]
    unknown = [name for name in games if name not in GAMES]
    if unknown:
        parser.error(f"unknown games {unknown}; choose from {', '.join(GAMES)}")
    folder = RESULTS / "games_cost"
    settings = {"steps": args.steps, "seed": 0}
    done = finished_units(folder, settings)
    units = [(name, compiled) for name in games for compiled in (False, True)]
    left = [unit for unit in units if f"{unit[0]}_{'compiled' if unit[1] else 'pytorch'}" not in done]
    print(f"{len(units) - len(left)} of {len(units)} units done; {len(left)} to run", flush=True)
    for name, compiled in left:
        game = GAMES[name]
        if importlib.util.find_spec(game["package"]) is None:
            print(f"{name}: {game['package']} is not installed (the games extra): skipped", flush=True)
            continue
        unit = f"{name}_{'compiled' if compiled else 'pytorch'}"
        done[unit] = save_unit(folder, unit, settings, {"game": game["id"], **measure(game, args.steps, compiled)})
        print(unit, json.dumps(done[unit]), flush=True)
    summary = {"protocol": {**settings, "command": "python benchmarks/games_cost.py", "games": GAMES}, "units": done}
    (RESULTS / "games_cost.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
