"""survive compare / survive report: the harness, run for real through the CLI at a tiny scale."""

import csv
import json

import numpy as np
import pytest

from survive.cli import main
from survive.compare import algos as algos_module
from survive.compare.algos import ALGOS, AlgoSpec, parse_algos
from survive.compare.plan import parse_seeds, plan_tasks
from survive.compare.stats import UNSOLVED, curve_matrix, probability_fewer_steps, steps_to_solve
from survive.evaluation import eval_schedule
from tests.conftest import TINY


@pytest.fixture
def tiny_survive(tmp_path):
    path = tmp_path / "tiny_survive.json"
    path.write_text(json.dumps(TINY))
    return path


def compare_args(out, survive_config, algos="survive,ppo", seeds="2", *extra):
    return [
        "compare",
        "--algos",
        algos,
        "--seeds",
        seeds,
        "--budget",
        "300",
        "--eval-every",
        "100",
        "--eval-episodes",
        "2",
        "--out",
        str(out),
        "--survive-config",
        str(survive_config),
        "--workers",
        "1",
        "--reps",
        "100",
        "--no-progress",
        *extra,
    ]


def rows(out):
    """results.csv's rows, in a fixed order (appended as runs finish, rebuilt sorted on resume)."""
    with (out / "results.csv").open() as f:
        return sorted(csv.DictReader(f), key=lambda r: (r["algo"], int(r["seed"]), int(r["timesteps"])))


def test_eval_schedule():
    assert eval_schedule(300, 100) == [100, 200, 300]
    assert eval_schedule(350, 100) == [100, 200, 300, 350]
    default = eval_schedule(100_000)
    assert default[:2] == [250, 500] and 5_000 in default and 7_500 in default and default[-1] == 100_000
    assert eval_schedule(120_000)[-2:] == [110_000, 120_000]
    with pytest.raises(ValueError):
        eval_schedule(0)


def test_parse_seeds_and_algos():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("3,7,11") == [3, 7, 11]
    for bad in ("0", "x", "-1,2"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
    assert [s.name for s in parse_algos("trpo, survive")] == ["trpo", "survive"]
    with pytest.raises(ValueError, match="choose from"):
        parse_algos("survive,sac")


def test_zoo_hyperparameters_reach_the_baselines():
    ppo, env = ALGOS["ppo"].build("CartPole-v1", 0, ALGOS["ppo"].hyperparams("CartPole-v1"))
    assert env.num_envs == 8 and ppo.n_steps == 32 and ppo.n_epochs == 20 and ppo.gamma == 0.98
    assert ppo.learning_rate(1.0) == pytest.approx(1e-3) and ppo.learning_rate(0.5) == pytest.approx(5e-4)
    dqn, _ = ALGOS["dqn"].build("CartPole-v1", 0, ALGOS["dqn"].hyperparams("CartPole-v1"))
    assert dqn.train_freq.frequency == 256 and dqn.gradient_steps == 128 and dqn.learning_starts == 1000
    assert ALGOS["a2c"].default_budget("CartPole-v1") == 500_000
    trpo, env = ALGOS["trpo"].build("CartPole-v1", 0, ALGOS["trpo"].hyperparams("CartPole-v1"))
    assert env.num_envs == 2 and trpo.n_critic_updates == 20
    assert ALGOS["ppo"].hyperparams("Acrobot-v1")["source"] == "stable-baselines3 defaults"  # not in the zoo table
    assert ALGOS["ppo"].default_budget("Acrobot-v1") is None


def test_steps_to_solve_and_probability():
    points = [{"timesteps": t, "eval_return_mean": r} for t, r in ((100, 10.0), (204, 480.0), (300, 500.0))]
    assert steps_to_solve(points, 475) == 204
    assert steps_to_solve(points, 501) == UNSOLVED
    fast, slow = np.array([100.0, 200.0]), np.array([1000.0, UNSOLVED])
    assert probability_fewer_steps(fast, slow, reps=50).value == 1.0
    # unsolved runs tie with each other and lose to solved ones, whatever the budgets were
    both_unsolved = probability_fewer_steps(np.array([UNSOLVED, UNSOLVED]), np.array([UNSOLVED, 500.0]), reps=50)
    assert both_unsolved.value == pytest.approx(0.25)


def test_curve_matrix_aligns_on_the_schedule():
    runs = [
        {
            "points": [
                {"target_timesteps": 100, "eval_return_mean": 1.0},
                {"target_timesteps": 200, "eval_return_mean": 2.0},
            ]
        },
        {"points": [{"target_timesteps": 100, "eval_return_mean": 3.0}]},
    ]
    grid, values = curve_matrix(runs)
    assert grid.tolist() == [100] and values.tolist() == [[1.0], [3.0]]


@pytest.mark.compare
def test_compare_writes_results_report_and_resumes(tmp_path, tiny_survive, capsys):
    out = tmp_path / "compare"
    assert main(compare_args(out, tiny_survive)) == 0
    table = rows(out)
    runs = {(r["algo"], r["seed"]) for r in table}
    assert runs == {("survive", "0"), ("survive", "1"), ("ppo", "0"), ("ppo", "1")}
    assert len(table) == 4 * 3  # every run, every evaluation point
    for column in ("algo", "seed", "timesteps", "eval_return_mean", "eval_return_std", "train_episodes", "wall_s"):
        assert all(r[column] != "" for r in table), column
    assert all(int(r["timesteps"]) >= int(r["target_timesteps"]) for r in table)
    for name in ("survive__seed0", "survive__seed1", "ppo__seed0", "ppo__seed1"):
        run = json.loads((out / "runs" / f"{name}.json").read_text())
        assert run["status"] == "ok" and run["versions"]["stable-baselines3"] and run["hyperparams"]
        assert run["num_timesteps"] >= 300 and run["train_episodes"]
    for figure in ("learning_curves.png", "learning_curves.svg", "sample_efficiency.png", "report.md"):
        assert (out / figure).stat().st_size > 0, figure
    report = (out / "report.md").read_text()
    assert "| survive | 2 |" in report and "| ppo | 2 |" in report and "P(Survive fewer steps)" in report
    assert "survive compare --env CartPole-v1 --algos survive,ppo" in report

    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    capsys.readouterr()
    assert main(compare_args(out, tiny_survive, "survive,ppo", "2", "--no-report")) == 0
    assert "4 of 4 runs already finished" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == stamps
    assert rows(out) == table

    # another env for the same folder: a clear error, nothing mixed in
    args = compare_args(out, tiny_survive)
    args[args.index("--budget") : args.index("--budget")] = ["--env", "Acrobot-v1"]
    assert main(args) == 2
    assert "other settings" in capsys.readouterr().err and rows(out) == table
    assert main(["report", str(out), "--reps", "50", "--x-scale", "linear"]) == 0


def _broken(env_id, seed, hyperparams):
    raise RuntimeError("this run breaks on purpose")


@pytest.mark.compare
def test_a_run_that_raises_is_recorded_and_the_others_finish(tmp_path, tiny_survive, monkeypatch, capsys):
    monkeypatch.setitem(algos_module.ALGOS, "broken", AlgoSpec("broken", "tests", _broken))
    monkeypatch.setitem(algos_module.ZOO_HYPERPARAMS, "broken", {})
    out = tmp_path / "compare"
    assert main(compare_args(out, tiny_survive, "broken,ppo", "1")) == 1
    failed = json.loads((out / "runs" / "broken__seed0.json").read_text())
    assert failed["status"] == "error" and "breaks on purpose" in failed["error"] and "Traceback" in failed["traceback"]
    assert {r["algo"] for r in rows(out)} == {"ppo"}
    assert "broken__seed0" in (out / "report.md").read_text()
    assert "failed" in capsys.readouterr().err


@pytest.mark.compare
def test_local_processes(tmp_path, tiny_survive):
    out = tmp_path / "compare"
    args = compare_args(out, tiny_survive, "ppo,a2c", "1", "--no-report")
    args[args.index("--workers") + 1] = "2"
    assert main(args) == 0
    assert {r["algo"] for r in rows(out)} == {"ppo", "a2c"}


@pytest.mark.compare
def test_ray_backend_on_a_local_instance(tmp_path, tiny_survive):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'survive[ray]')")
    out = tmp_path / "compare"
    args = compare_args(out, tiny_survive, "survive,ppo", "1", "--backend", "ray", "--no-report")
    args[args.index("--workers") + 1] = "2"
    assert main(args) == 0
    assert {(r["algo"], r["seed"]) for r in rows(out)} == {("survive", "0"), ("ppo", "0")}


def test_budget_caps_each_algorithms_own_budget():
    specs = parse_algos("survive,ppo,dqn,a2c,trpo")
    tasks = plan_tasks("CartPole-v1", specs, [0], 100_000, None, 20, 10_000, {})
    budgets = {t.algo: t.budget for t in tasks}
    # the zoo's DQN budget (50k) and Survive's (20k) are below the cap; A2C's 500k is cut to it
    assert budgets == {"survive": 20_000, "ppo": 100_000, "dqn": 50_000, "a2c": 100_000, "trpo": 100_000}
    acrobot = plan_tasks("Acrobot-v1", parse_algos("ppo"), [0], 3_000, None, 20, 10_000, {})
    assert acrobot[0].budget == 3_000
