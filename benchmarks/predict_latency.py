"""The time of one ``predict`` of one observation, for saved agents side by side in one process.

Latency measured in separate runs moves with whatever else the machine is doing; here the agents take
turns, round after round, on one torch thread, so their ratio is measured under the same load. Each round
times ``predict(obs, deterministic=True)`` (state dropped) on the states each agent visits greedily from
the same seeds (``sample_efficiency.predict_ms``).

    python benchmarks/predict_latency.py --agents default=benchmarks/results/X/agents/survive__seed100
        0.1.0=benchmarks/results/Y/agents/survive__seed100 [--env CartPole-v1] [--rounds 5] [--name cartpole]

Writes benchmarks/results/predict_latency_<name>.json: per agent the milliseconds of every round and their
median, and per round the ratio of each agent's time to the first agent's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

from sample_efficiency import predict_ms  # noqa: E402


def parse_agents(words: list[str]) -> dict[str, Path]:
    """['label=folder', ...] -> {label: folder}; a word without '=' or a missing folder exits with a message."""
    agents = {}
    for word in words:
        label, sep, folder = word.partition("=")
        if not sep or not label:
            raise SystemExit(f"--agents takes label=folder words, got {word!r}")
        if not Path(folder).is_dir():
            raise SystemExit(f"--agents {word}: no agent folder at {folder}")
        agents[label] = Path(folder)
    return agents


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+", required=True, help="label=agent_folder, the first is the reference")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--rounds", type=int, default=5, help="turns each agent takes (200 states each)")
    parser.add_argument("--seed", type=int, default=0, help="the env seed of every round's states")
    parser.add_argument("--name", default="cartpole", help="results/predict_latency_<name>.json")
    args = parser.parse_args(argv)
    agents = parse_agents(args.agents)
    times: dict[str, list[float]] = {label: [] for label in agents}
    for round_ in range(args.rounds):
        for label, folder in agents.items():
            ms = predict_ms(folder, args.seed + round_, args.env)
            assert ms is not None  # parse_agents checked the folder
            times[label].append(round(ms, 4))
    first = next(iter(agents))
    result = {
        "env": args.env,
        "rounds": args.rounds,
        "agents": {label: str(folder) for label, folder in agents.items()},
        "ms": times,
        "median_ms": {label: float(np.median(ms)) for label, ms in times.items()},
        "ratio_to_first": {
            label: [round(a / b, 3) for a, b in zip(ms, times[first])] for label, ms in times.items() if label != first
        },
    }
    out = HERE / "results" / f"predict_latency_{args.name}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    for label, median in result["median_ms"].items():
        print(f"{label:>12}: {median:.3f} ms median over {args.rounds} rounds")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
