"""survive report writes the same files, byte for byte, from the same results folder."""

import pytest

from survive.cli import main
from survive.compare.results import ResultsDir


def made_up_run(algo, seed, returns, budget=750):
    """A finished run of ``algo``: evaluations at 250, 500 and 750 steps, a failure every 50 steps."""
    points = [
        {"timesteps": t, "target_timesteps": t, "eval_return_mean": r, "eval_return_std": 1.0, "train_s": t / 100,
         "wall_s": t / 50}
        for t, r in zip((250, 500, 750), returns)
    ]  # fmt: skip
    episodes = [[t, 10.0, 10, True] for t in range(50, budget, 50)] + [[budget, 500.0, 500, False]]
    return {"name": f"{algo}__seed{seed}", "algo": algo, "seed": seed, "status": "ok", "error": None,
            "budget": budget, "num_timesteps": budget, "points": points, "train_episodes": episodes,
            "wall_s": 10.0, "versions": {"survive": "test"}}  # fmt: skip


def test_survive_report_twice_writes_every_file_the_same_byte_for_byte(tmp_path):
    pytest.importorskip("matplotlib")
    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 750, "eval_every": "250", "eval_episodes": 20,
                  "survive_config": {}, "algos": ["survive", "ppo"], "commands": ["made up"]})  # fmt: skip
    for seed in range(3):
        results.save(made_up_run("survive", seed, (100 + seed, 480, 500)))
        results.save(made_up_run("ppo", seed, (20, 90 + seed, 300)))
    inputs = {path.name for path in tmp_path.rglob("*") if path.is_file()}

    def written():
        return {p.name: p.read_bytes() for p in sorted(tmp_path.rglob("*")) if p.is_file() and p.name not in inputs}

    assert main(["report", str(tmp_path), "--reps", "50"]) == 0
    first = written()
    assert {"report.md", "learning_curves.png", "learning_curves.svg", "sample_efficiency.png"} <= set(first)
    assert main(["report", str(tmp_path), "--reps", "50"]) == 0
    again = written()
    assert [name for name in first if again[name] != first[name]] == []
