"""Fingerprints of seed-0 runs: what a refactor that changes no result must leave bit-identical.

Trains Survive with seed 0 on CartPole-v1 and InvertedPendulum-v5 (default config, the other planners, the
reward objective), a shield fed by random episodes, and hashes every saved tensor by name, the counters,
and the actions ``predict`` gives on fixed observations (deterministic with and without the state passed
back, and stochastic). Run it before and after a change and compare:

    python tools/fingerprint.py --out /tmp/before.json
    # ... change the code ...
    python tools/fingerprint.py --out /tmp/after.json --compare /tmp/before.json

tools/fingerprint.json is the committed baseline of this project's machine (round 10, issue 29; planned_dangers and the
shield's reports rewritten in round 11 for numpy 2.4.6, whose floating point differs in their last bits, and in
round 13 for the compiled planning loops, which sum in another order, and again for the compiled rule that
shares f(s, a)'s state part: every weight, action and counter stayed equal; round 15 for the gradient
steps in compiled loops by default, a change of results: every weight and the pendulum's counters differ;
round 17 for epsilon_failing: the saved meta gains its two config fields and recent_failed, every weight,
action and counter stayed equal).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from survive import Survive, SurviveConfig
from survive.shield import DangerShield

RUNS: dict[str, tuple[str, int, dict[str, Any]]] = {
    "cartpole_default": ("CartPole-v1", 1500, {}),
    "cartpole_cem": ("CartPole-v1", 600, {"planner": "cem"}),
    "cartpole_greedy": ("CartPole-v1", 600, {"planner": "greedy"}),
    "cartpole_reward": ("CartPole-v1", 600, {"objective": "reward"}),
    "cartpole_bootstrap": ("CartPole-v1", 400, {"danger_bootstrap": True, "gradient_steps_per_env_step": 1.0}),
    "pendulum_default": ("InvertedPendulum-v5", 500, {}),
    "pendulum_shooting_uniform": ("InvertedPendulum-v5", 300, {"planner": "shooting", "plan_box_sampling": "uniform"}),
    "pendulum_cem": ("InvertedPendulum-v5", 300, {"planner": "cem"}),
    "pendulum_greedy": ("InvertedPendulum-v5", 300, {"planner": "greedy"}),
    "pendulum_reward": ("InvertedPendulum-v5", 300, {"objective": "reward"}),
}


def digest(array: Any) -> str:
    array = np.ascontiguousarray(np.asarray(array))
    return hashlib.sha256(str(array.dtype).encode() + str(array.shape).encode() + array.tobytes()).hexdigest()[:16]


def agent_print(agent: Survive, observations: np.ndarray) -> dict[str, Any]:
    tensors, meta = agent.state_dict()
    out: dict[str, Any] = {
        group: {key: digest(value.numpy()) for key, value in sorted(tensors[group].items())} for group in tensors
    }
    out["meta"] = digest(np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8))
    plain, _ = agent.predict(observations, deterministic=True)
    first, plans = agent.predict(observations, deterministic=True)
    warm, _ = agent.predict(observations, state=plans, deterministic=True)
    stochastic, _ = agent.predict(observations, deterministic=False)
    out["actions"] = {
        "deterministic": digest(plain),
        "warm": digest(warm),
        "plans": digest(plans),
        "stochastic": digest(stochastic),
    }
    out["danger"] = digest(agent.danger(observations))
    out["planned_dangers"] = digest(agent.planned_dangers(observations))
    return out


def observations_of(env_id: str, n: int = 40) -> np.ndarray:
    env = gym.make(env_id)
    env.action_space.seed(11)
    obs, _ = env.reset(seed=7)
    rows = []
    while len(rows) < n:
        rows.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    return np.asarray(rows, dtype=np.float32)


def shield_print() -> dict[str, Any]:
    env = gym.make("CartPole-v1")
    env.action_space.seed(3)
    shield = DangerShield(env.observation_space, env.action_space, seed=0)
    reports = []
    obs, _ = env.reset(seed=5)
    shield.begin(0, obs)
    for _ in range(600):
        sent, report = shield.intervene(obs, env.action_space.sample())
        reports.append((int(sent), report["replaced"], round(report["danger"], 12)))
        obs, reward, terminated, truncated, info = env.step(sent)
        shield.record(0, sent, obs, float(reward), terminated, truncated, info)
        if terminated or truncated:
            obs, _ = env.reset()
            shield.begin(0, obs)
    return {
        "reports": digest(np.frombuffer(json.dumps(reports).encode(), dtype=np.uint8)),
        "interventions": shield.interventions,
        "failures": shield.failures,
        "weights": agent_print(shield.survive, observations_of("CartPole-v1"))["weights"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="where to write the fingerprints (JSON)")
    parser.add_argument("--compare", type=Path, help="an earlier output: report every entry that differs")
    parser.add_argument("--only", help="comma-separated run names (default: all)")
    args = parser.parse_args()
    names = args.only.split(",") if args.only else [*RUNS, "shield"]
    prints: dict[str, Any] = {}
    for name in names:
        if name == "shield":
            prints[name] = shield_print()
        else:
            env_id, steps, overrides = RUNS[name]
            agent = Survive(env_id, SurviveConfig(**overrides), seed=0).learn(steps)
            prints[name] = {
                "episodes": agent.episodes,
                "failures": agent.failures,
                **agent_print(agent, observations_of(env_id)),
            }
        print(name, "done", flush=True)
    args.out.write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    if args.compare:
        before = json.loads(args.compare.read_text())
        differ = [
            f"{name}: {key}"
            for name in prints
            for key in _flat(prints[name])
            if _flat(before.get(name, {})).get(key) != _flat(prints[name])[key]
        ]
        print("identical" if not differ else "DIFFERENT:\n  " + "\n  ".join(differ))
        sys.exit(1 if differ else 0)


def _flat(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


if __name__ == "__main__":
    main()
