"""This code's planning and gradient steps against an earlier version's, timed in turns in one process
(so that both see the same load), on one trained CartPole-v1 agent, one thread.

- Planning: the default planner's ``plan`` on one state (warm-started, as in training) and on 20 (an
  evaluation's batch), through this ``survive.models.snapshot`` and through an earlier one loaded from
  ``--old-snapshot`` (a file: ``git show <commit>:survive/models/snapshot.py > old_snapshot.py``). The
  two must give the same rollouts, to float32 rounding (compiled loops sum in another order than BLAS),
  and the same plans; this script checks both before timing.
- Gradient steps: the transition model's Adam step in PyTorch's default per-parameter form (the one the
  models use) and in its multi-tensor ('foreach') form, from the same weights on the same minibatches:
  the same weights bit for bit, so it would be free to switch; it is measured here to see whether it
  would pay.

    git show f5264d3:survive/models/snapshot.py > /tmp/old_snapshot.py
    python benchmarks/ab_speed.py --old-snapshot /tmp/old_snapshot.py [--rounds 7]

Writes benchmarks/results/ab_speed.json: per round and side the milliseconds, and their medians.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).parent / "results"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old-snapshot", type=Path, required=True, help="an earlier survive/models/snapshot.py")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import torch

    from survive import Survive
    from survive.compare.versions import versions
    from survive.models import snapshot as new
    from survive.threads import limit_threads

    spec = importlib.util.spec_from_file_location("old_snapshot", args.old_snapshot)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {args.old_snapshot} as a module")
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    agent = Survive("CartPole-v1", seed=args.seed).learn(1_000)
    m = agent.models
    sides = {"old": old.snapshot(m.transition, m.danger, clip=True), "new": new.snapshot(m.transition, m.danger)}
    one, twenty = agent.replay.view("states")[:1].copy(), agent.replay.view("states")[:20].copy()
    sequences = np.random.default_rng(0).integers(0, 2, (20, 30))
    if not np.allclose(sides["old"].rollout(twenty, sequences), sides["new"].rollout(twenty, sequences), 1e-5, 1e-5):
        raise SystemExit("the two snapshots' rollouts differ: not the same results, nothing to time")
    plans = [agent.planner.plan(models, twenty, np.random.default_rng(0))[0] for models in sides.values()]
    if not np.array_equal(*plans):
        raise SystemExit("the two snapshots plan other actions: not the same results, nothing to time")
    rng = np.random.default_rng(0)
    ms: dict[str, list[float]] = {f"{side}_{rows}": [] for side in sides for rows in ("1_row", "20_rows")}
    ms.update({"adam_default": [], "adam_foreach": []})
    optimizers = {}
    for name, foreach in (("adam_default", None), ("adam_foreach", True)):
        model = copy.deepcopy(m.transition)
        optimizers[name] = (model, torch.optim.Adam(model.parameters(), lr=1e-3, foreach=foreach))
    batches = [agent.replay.sample(128, torch.Generator().manual_seed(i)) for i in range(100)]
    with limit_threads(1):
        for _ in range(args.rounds):
            for side, models in sides.items():
                start, previous = time.perf_counter(), None
                for _ in range(200):
                    _, previous = agent.planner.plan(models, one, rng, previous)
                ms[f"{side}_1_row"].append(1e3 * (time.perf_counter() - start) / 200)
                start = time.perf_counter()
                for _ in range(20):
                    agent.planner.plan(models, twenty, rng)
                ms[f"{side}_20_rows"].append(1e3 * (time.perf_counter() - start) / 20)
            for name, (model, optimizer) in optimizers.items():
                start = time.perf_counter()
                for batch in batches:
                    loss = model.loss(*batch)
                    optimizer.zero_grad()
                    loss.backward()
                    optimizer.step()
                ms[name].append(1e3 * (time.perf_counter() - start) / len(batches))
    (a, _), (b, _) = optimizers.values()
    same = all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters()))
    medians = {k: float(np.median(v)) for k, v in ms.items()}
    result: dict[str, Any] = {
        "protocol": {
            "agent": f"CartPole-v1, seed {args.seed}, 1,000 steps, the default config",
            "rounds": args.rounds,
            "planning": "planner.plan: 200 one-row calls warm-started, 20 calls on 20 rows, per round and side",
            "adam": "100 transition-model steps on the same minibatches per round and form",
            "old_snapshot": str(args.old_snapshot),
        },
        "adam_weights_equal": same,
        "median_ms": medians,
        "ratios_new_to_old": {
            "plan_1_row": medians["new_1_row"] / medians["old_1_row"],
            "plan_20_rows": medians["new_20_rows"] / medians["old_20_rows"],
            "adam_step": medians["adam_foreach"] / medians["adam_default"],
        },
        "ms": ms,
        "versions": versions(),
    }
    (RESULTS / "ab_speed.json").write_text(json.dumps(result, indent=2) + "\n")
    for key, value in result["ratios_new_to_old"].items():
        print(f"{key}: new / old = {value:.2f}")
    print(f"Adam's weights equal both ways: {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
