"""survive compare / survive report: the harness, run for real through the CLI at a tiny scale."""

import csv
import json
import os
import signal
import sys

import gymnasium as gym
import numpy as np
import pytest

from survive.cli import main
from survive.compare import algos as algos_module
from survive.compare.algos import ALGOS, AlgoSpec, parse_algos
from survive.compare.recorder import CurveRecorder
from survive.compare.results import EVAL_PROTOCOL, ResultsDir
from survive.compare.runs import parse_seeds, runs_to_make
from survive.compare.schedule import eval_schedule
from survive.compare.stats import (
    UNSOLVED,
    curve_matrix,
    failures_before,
    interval_estimates,
    paired_difference,
    probability_fewer,
    stable_steps_to_solve,
    steps_to_solve,
    train_s_at,
)
from survive.compare.task import RunTask, run_task
from survive.config import SurviveConfig
from survive.evaluation import EVAL_SEED_OFFSET, make_eval_envs
from tests.helpers import CORRIDOR, TINY, StateReader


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
    default = np.array(eval_schedule(100_000))
    assert default[:4].tolist() == [250, 270, 290, 310]
    assert default[-1] == 100_000
    gaps = np.diff(default) / default[:-1]
    assert gaps.max() <= 0.10
    assert gaps[:-1].min() >= 0.06
    assert 55 <= len(default) <= 75  # and not thousands of evaluations
    assert eval_schedule(200) == [200]
    with pytest.raises(ValueError):
        eval_schedule(0)


def test_parse_seeds_and_algos():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("3,7,11") == [3, 7, 11]
    assert parse_seeds("0,3") == [0, 3]
    assert parse_seeds("1") == [0]
    assert parse_seeds("5,5,2") == [5, 2]
    assert parse_seeds("42,") == [42]  # one seed, as the help says
    assert parse_seeds("100-103") == [100, 101, 102, 103]
    assert parse_seeds("7-7") == [7]
    for bad in ("0", "x", "-1,2", ",", "2,x", "5-3", "1-2-3", "-3"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
    assert [s.name for s in parse_algos("trpo, survive")] == ["trpo", "survive"]
    with pytest.raises(ValueError, match="choose from"):
        parse_algos("survive,ddpg")


def test_zoo_hyperparameters_reach_the_baselines():
    ppo, env = ALGOS["ppo"].build("CartPole-v1", 0, ALGOS["ppo"].hyperparams("CartPole-v1"))
    assert env.num_envs == 8
    assert ppo.n_steps == 32
    assert ppo.n_epochs == 20
    assert ppo.gamma == 0.98
    assert ppo.learning_rate(1.0) == pytest.approx(1e-3)
    assert ppo.learning_rate(0.5) == pytest.approx(5e-4)
    dqn, _ = ALGOS["dqn"].build("CartPole-v1", 0, ALGOS["dqn"].hyperparams("CartPole-v1"))
    assert dqn.train_freq.frequency == 256
    assert dqn.gradient_steps == 128
    assert dqn.learning_starts == 1000
    assert ALGOS["a2c"].default_budget("CartPole-v1") == 500_000
    trpo, env = ALGOS["trpo"].build("CartPole-v1", 0, ALGOS["trpo"].hyperparams("CartPole-v1"))
    assert env.num_envs == 2
    assert trpo.n_critic_updates == 20
    assert ALGOS["ppo"].hyperparams("Acrobot-v1")["source"] == "stable-baselines3 defaults"  # not in the zoo table
    assert ALGOS["ppo"].default_budget("Acrobot-v1") is None


def test_steps_to_solve_and_probability():
    points = [{"timesteps": t, "eval_return_mean": r} for t, r in ((100, 10.0), (204, 480.0), (300, 500.0))]
    assert steps_to_solve(points, 475) == 204
    assert steps_to_solve(points, 501) == UNSOLVED
    fast, slow = np.array([100.0, 200.0]), np.array([1000.0, UNSOLVED])
    assert probability_fewer(fast, slow, reps=50).value == 1.0
    # unsolved runs tie with each other and lose to solved ones, whatever the budgets were
    both_unsolved = probability_fewer(np.array([UNSOLVED, UNSOLVED]), np.array([UNSOLVED, 500.0]), reps=50)
    assert both_unsolved.value == pytest.approx(0.25)


def test_intervals_are_the_same_whatever_numpys_global_generator_holds():
    # rliable draws from np.random's global state: the report must not (same folder, same report)
    values = np.random.default_rng(1).normal(size=(10, 1)) * 1000
    np.random.seed(1)  # noqa: NPY002 (the global generator is the point)
    first = interval_estimates(values, "median", reps=200)
    np.random.seed(2)  # noqa: NPY002 (the global generator is the point)
    second = interval_estimates(values, "median", reps=200)
    assert first == second
    np.random.seed(3)  # noqa: NPY002 (the global generator is the point)
    expected_next = np.random.random()  # noqa: NPY002
    np.random.seed(3)  # noqa: NPY002 (the global generator is the point)
    probability_fewer(np.array([1.0, 2.0]), np.array([2.0, 3.0]), reps=50)
    assert np.random.random() == expected_next  # noqa: NPY002, and the caller's global generator is left as it was


def test_steps_to_solve_reads_the_key_it_is_given():
    points = [
        {"timesteps": 100, "eval_return_mean": 480.0, "eval_return_mean_stateless": 200.0},
        {"timesteps": 200, "eval_return_mean": 300.0},  # no stateless evaluation here: not solved by it
        {"timesteps": 300, "eval_return_mean": 500.0, "eval_return_mean_stateless": 490.0},
    ]
    assert steps_to_solve(points, 475) == 100
    assert steps_to_solve(points, 475, key="eval_return_mean") == 100
    assert steps_to_solve(points, 475, key="eval_return_mean_stateless") == 300
    assert steps_to_solve(points, 495, key="eval_return_mean_stateless") == UNSOLVED
    assert steps_to_solve(points, 0, key="train_return_mean") == UNSOLVED


def test_training_seconds_to_solve_are_the_solving_points_and_inf_for_an_unsolved_run():
    points = [
        {"timesteps": 100, "eval_return_mean": 300.0, "train_s": 1.5},
        {"timesteps": 200, "eval_return_mean": 480.0, "train_s": 3.25},
    ]
    assert train_s_at(points, steps_to_solve(points, 475)) == 3.25
    assert train_s_at(points, steps_to_solve(points, 500)) == UNSOLVED  # inf, as its steps-to-solve


def test_stable_solve_needs_a_second_new_evaluation_at_the_threshold():
    def point(t, value, reused=False):
        return {"timesteps": t, "eval_return_mean": value, "eval_reused": reused}

    # 480 at 100 is not confirmed (300 next); 490 at 300 is "confirmed" at 400 only by a reused evaluation
    points = [point(100, 480), point(200, 300), point(300, 490), point(400, 490, True), point(500, 100)]
    assert stable_steps_to_solve(points, 475) == UNSOLVED
    assert steps_to_solve(points, 475) == 100
    points.append(point(600, 500))
    points.append(point(700, 499))
    assert stable_steps_to_solve(points, 475) == 600
    assert stable_steps_to_solve(points[:-1], 475) == UNSOLVED  # a last reaching point has nothing after it


def test_the_fingerprint_follows_an_sb3_policy_update():
    from stable_baselines3 import PPO

    from survive.compare.recorder import policy_fingerprint

    model = PPO("MlpPolicy", "CartPole-v1", n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    before = policy_fingerprint(model)
    assert before == policy_fingerprint(model)  # reading it changes nothing
    model.learn(64)
    assert policy_fingerprint(model) != before
    assert policy_fingerprint(object()) is None


def test_failures_before_count_terminated_episodes_up_to_a_step():
    episodes = [(20, 20.0, 20, True), (520, 500.0, 500, False), (530, 10.0, 10, True), (900, 370.0, 370, True)]
    assert failures_before(episodes, 530) == 2
    assert failures_before(episodes, 529) == 1
    assert failures_before(episodes, UNSOLVED) == 3
    assert failures_before(episodes, 10) == 0
    # an entry without the flag (recorded before it): shorter than the time limit is a failure
    legacy = [episode[:3] for episode in episodes]
    assert failures_before(legacy, UNSOLVED, max_episode_steps=500) == 3
    assert failures_before(legacy, UNSOLVED, max_episode_steps=None) == 4


def test_paired_difference_keeps_seeds_paired():
    x, y = np.array([100.0, 900.0, 500.0, 300.0]), np.array([200.0, 1000.0, 600.0, 400.0])
    # every seed is 100 steps faster: unpaired, the spread across seeds would swamp it; paired it is exact
    assert paired_difference(x, y, reps=200) == pytest.approx(paired_difference(x, y, reps=200))
    estimate = paired_difference(x, y, reps=200)
    assert (estimate.value, estimate.low, estimate.high) == pytest.approx((-100.0, -100.0, -100.0))
    mixed = paired_difference(np.array([0.0, 10.0, 0.0, 10.0]), np.zeros(4), "median", reps=500)
    assert mixed.value == 5.0
    assert mixed.low == 0.0
    assert mixed.high == 10.0
    with pytest.raises(ValueError, match="finite"):
        paired_difference(np.array([UNSOLVED]), np.array([1.0]))
    with pytest.raises(ValueError, match="one length"):
        paired_difference(np.zeros(2), np.zeros(3))


def test_recorder_notes_episodes_records_due_points_and_stops_at_the_budget():
    agent = StateReader()
    recorder = CurveRecorder(gym.make(CORRIDOR), [2, 4], n_eval_episodes=2, eval_seed=0)
    # survive's locals: Gymnasium's flags kept apart
    assert recorder.on_step(agent, 1, {"infos": [{}], "terminated": np.array([False])})
    assert recorder.on_step(agent, 2, {"infos": [{"episode": {"r": 2.0, "l": 2}}], "terminated": np.array([True])})
    # SB3's VecEnv locals: one info per env, a truncation noted in the info
    sb3_infos = [{"episode": {"r": 3.0, "l": 3}, "TimeLimit.truncated": True}, {}, {"episode": {"r": 1.0, "l": 1}}]
    assert recorder.on_step(agent, 3, {"infos": sb3_infos, "dones": np.array([True, False, True])})
    assert not recorder.on_step(agent, 5, {"infos": [{}]})  # a vectorized learner passes 4: recorded once, at 5
    assert recorder.done
    assert recorder.episodes == [(2, 2.0, 2, True), (3, 3.0, 3, False), (3, 1.0, 1, True)]
    assert [(p["timesteps"], p["target_timesteps"], p["train_episodes"]) for p in recorder.points] == [
        (2, 2, 1),
        (5, 4, 3),
    ]
    assert [p["train_return_mean"] for p in recorder.points] == [2.0, 2.0]
    assert all(p["eval_return_mean"] == 4.0 and p["eval_return_std"] == 0.0 for p in recorder.points)
    assert all("eval_return_mean_stateless" not in p for p in recorder.points)


def test_recorder_evaluates_again_only_when_what_predict_reads_has_changed(monkeypatch, tiny_config):
    from survive import Survive
    from survive.compare import recorder as recorder_module

    calls = []
    real = recorder_module.evaluate_until_decided
    monkeypatch.setattr(recorder_module, "evaluate_until_decided", lambda *a, **k: calls.append(1) or real(*a, **k))
    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(30)
    recorder = CurveRecorder(make_eval_envs("CartPole-v1", 2), [1, 2, 3, 4], n_eval_episodes=2, eval_seed=0)
    recorder.record(agent, 1)
    agent.learn(3, reset_num_timesteps=False)  # a few steps, no episode ends: the models are unchanged
    recorder.record(agent, 2)
    assert len(calls) == 1
    assert recorder.points[1]["eval_reused"]
    assert not recorder.points[0]["eval_reused"]
    assert recorder.points[1]["eval_return_mean"] == recorder.points[0]["eval_return_mean"]
    agent.learn(60, reset_num_timesteps=False)  # episodes end, the models are trained
    recorder.record(agent, 3)
    assert len(calls) == 2
    assert not recorder.points[2]["eval_reused"]
    # an agent whose state is unknown (no torch policy) is evaluated at every point
    other = CurveRecorder(gym.make(CORRIDOR), [1, 2], n_eval_episodes=2, eval_seed=0)
    other.record(StateReader(), 1)
    other.record(StateReader(), 2)
    assert len(calls) == 4


def test_recorder_can_also_evaluate_with_the_state_dropped():
    recorder = CurveRecorder(gym.make(CORRIDOR), [1], n_eval_episodes=2, eval_seed=0, stateless=True)
    assert not recorder.on_step(StateReader(), 1, {"infos": [{}]})
    (point,) = recorder.points
    assert point["eval_return_mean"] == 4.0
    assert point["eval_return_std"] == 0.0
    assert point["eval_return_mean_stateless"] == 0.0
    assert point["eval_return_std_stateless"] == 0.0


def test_recorder_stops_once_every_recorded_pattern_is_solved():
    # the state-passed return (4) reaches 4 from the first point; stopping also waits for the stateless one (0)
    solved = CurveRecorder(gym.make(CORRIDOR), [1, 2, 3], n_eval_episodes=1, eval_seed=0, stop_at_return=4.0)
    assert not solved.on_step(StateReader(), 1, {"infos": [{}]})
    assert solved.done
    assert solved.stopped_early
    assert len(solved.points) == 1
    both = CurveRecorder(gym.make(CORRIDOR), [1, 2], n_eval_episodes=1, eval_seed=0, stateless=True, stop_at_return=4)
    assert both.on_step(StateReader(), 1, {"infos": [{}]})  # stateless 0 < 4: go on
    assert not both.on_step(StateReader(), 2, {"infos": [{}]})
    assert not both.stopped_early
    assert len(both.points) == 2


def _build_corridor(env_id, seed, hyperparams):
    return StateReader(), gym.wrappers.RecordEpisodeStatistics(gym.make(env_id))


def _train_corridor(agent, env, recorder, budget, horizon):
    obs, _ = env.reset(seed=0)
    going = True
    while going:
        action, _ = agent.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        agent.num_timesteps += 1
        if terminated or truncated:
            obs, _ = env.reset()
        going = recorder.on_step(agent, agent.num_timesteps, {"infos": [info], "terminated": np.array([terminated])})


def test_a_new_algorithm_is_one_entry(monkeypatch):
    spec = AlgoSpec("corridor", "tests", _build_corridor, _train_corridor, untuned={"n_timesteps": 12})
    monkeypatch.setitem(algos_module.ALGOS, "corridor", spec)
    (task,) = runs_to_make(CORRIDOR, [spec], [3], None, 5, 2, EVAL_SEED_OFFSET, eval_stateless=True)
    assert task.budget == 12
    assert task.schedule == (5, 10, 12)
    assert task.eval_seed == 3 + EVAL_SEED_OFFSET
    result = run_task(task)
    assert result["status"] == "ok", result.get("traceback")
    assert result["num_timesteps"] == 12
    assert [p["timesteps"] for p in result["points"]] == [5, 10, 12]
    assert all(p["eval_return_mean"] == 4.0 and p["eval_return_mean_stateless"] == 0.0 for p in result["points"])
    # the agent's own training episodes, from RecordEpisodeStatistics' info: time-limit cuts, not failures
    assert result["train_episodes"] == [(5, 0.0, 5, False), (10, 0.0, 5, False)]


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
    assert grid.tolist() == [100]
    assert values.tolist() == [[1.0], [3.0]]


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
        assert run["status"] == "ok"
        assert run["versions"]["stable-baselines3"]
        assert run["hyperparams"]
        assert run["num_timesteps"] >= 300
        assert run["train_episodes"]
    figures = ("learning_curves.png", "learning_curves.svg", "failures.png", "failures_vs_return.png")
    for figure in (*figures, "sample_efficiency.png", "report.md"):
        assert (out / figure).stat().st_size > 0, figure
    report = (out / "report.md").read_text()
    assert "| survive | 2 |" in report
    assert "| ppo | 2 |" in report
    assert "P(fewer steps to solve)" in report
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
    assert "other settings" in capsys.readouterr().err
    assert rows(out) == table
    assert main(["report", str(out), "--reps", "50", "--x-scale", "linear"]) == 0


@pytest.mark.compare
def test_eval_stateless_is_recorded_and_is_a_setting_of_the_folder(tmp_path, tiny_survive, capsys):
    out = tmp_path / "compare"
    assert main(compare_args(out, tiny_survive, "survive", "1", "--eval-stateless", "--no-report")) == 0
    manifest = json.loads((out / "compare.json").read_text())
    assert manifest["eval_stateless"] is True
    assert "--eval-stateless" in manifest["commands"][0]
    run = json.loads((out / "runs" / "survive__seed0.json").read_text())
    assert run["eval_stateless"] is True
    assert len(run["points"]) == 3
    for point in run["points"]:
        assert 0 < point["eval_return_mean_stateless"] <= 500
        assert point["eval_return_std_stateless"] >= 0
    table = rows(out)
    assert len(table) == 3
    assert all(r["eval_return_mean_stateless"] != "" for r in table)
    # resuming without it would mix two protocols in one folder: refused, nothing changed
    capsys.readouterr()
    assert main(compare_args(out, tiny_survive, "survive", "1", "--no-report")) == 2
    assert "eval_stateless: True there, False asked" in capsys.readouterr().err
    assert rows(out) == table


def test_a_folder_from_before_eval_stateless_resumes_without_it(tmp_path):
    results = ResultsDir(tmp_path)
    settings = {"env": "CartPole-v1", "budget": 300, "eval_every": "100", "eval_episodes": 2, "survive_config": {}}
    (tmp_path / "compare.json").write_text(json.dumps({**settings, "algos": ["ppo"], "seeds": [0]}))
    results.open({**settings, "eval_stateless": False, "algos": ["ppo"], "seeds": [1]})
    assert results.manifest()["seeds"] == [0, 1]
    with pytest.raises(ValueError, match="eval_stateless: False there, True asked"):
        results.open({**settings, "eval_stateless": True})
    # but runs evaluated under today's seeding (episode i from seed + i) are never mixed into it
    with pytest.raises(ValueError, match="evaluation protocol before this version"):
        results.open({**settings, "eval_stateless": False, "eval_protocol": EVAL_PROTOCOL})
    results.open({**settings, "eval_stateless": False, "eval_protocol": 1})  # a folder without the key is protocol 1


def test_the_committed_comparison_is_still_readable(tmp_path):
    import shutil
    from pathlib import Path

    committed = Path(__file__).parents[1] / "benchmarks" / "results" / "compare_cartpole"
    if not committed.is_dir():
        pytest.skip("benchmarks/results/compare_cartpole is not in this checkout")
    out = tmp_path / "compare_cartpole"
    shutil.copytree(committed, out, ignore=shutil.ignore_patterns("*.png", "*.svg", "report.md"))
    assert main(["report", str(out), "--reps", "20"]) == 0
    report = (out / "report.md").read_text()
    for algo in ("survive", "ppo", "dqn", "a2c", "trpo"):
        assert f"| {algo} | 10 |" in report, algo
    # and today's code may add to it: it was made under today's evaluation protocol
    manifest = json.loads((out / "compare.json").read_text())
    ResultsDir(out).open({**manifest, "eval_protocol": EVAL_PROTOCOL, "commands": []})
    assert "survive compare --env CartPole-v1" in report


def _broken(env_id, seed, hyperparams):
    raise RuntimeError("this run breaks on purpose")


def _never_trained(agent, env, recorder, budget, horizon):
    raise AssertionError("a run whose build failed is never trained")


@pytest.mark.compare
def test_a_run_that_raises_is_recorded_and_the_others_finish(tmp_path, tiny_survive, monkeypatch, capsys):
    monkeypatch.setitem(algos_module.ALGOS, "broken", AlgoSpec("broken", "tests", _broken, _never_trained))
    out = tmp_path / "compare"
    assert main(compare_args(out, tiny_survive, "broken,ppo", "1")) == 1
    failed = json.loads((out / "runs" / "broken__seed0.json").read_text())
    assert failed["status"] == "error"
    assert "breaks on purpose" in failed["error"]
    assert "Traceback" in failed["traceback"]
    assert {r["algo"] for r in rows(out)} == {"ppo"}
    assert "broken__seed0" in (out / "report.md").read_text()
    assert "failed" in capsys.readouterr().err


@pytest.mark.compare
def test_survive_runs_through_its_callbacks_and_keeps_its_agent(tmp_path):
    from survive import Survive

    hyperparams = ALGOS["survive"].hyperparams("CartPole-v1", {"config": TINY})
    task = RunTask("survive", 0, "CartPole-v1", 200, (100, 200), 1, EVAL_SEED_OFFSET, hyperparams, True, str(tmp_path))
    result = run_task(task)
    assert result["status"] == "ok", result.get("traceback")
    assert [p["timesteps"] for p in result["points"]] == [100, 200]
    assert result["num_timesteps"] == 200
    assert all("eval_return_mean_stateless" in p for p in result["points"])
    agent = Survive.load(tmp_path / "survive__seed0")
    episodes = result["train_episodes"]
    # every episode the agent finished is there, with its end step, its length and whether it failed
    assert agent.num_timesteps == 200
    assert len(episodes) == agent.episodes > 0
    assert sum(terminated for *_, terminated in episodes) == agent.failures > 0
    assert [length for _, _, length, _ in episodes] == list(np.diff([0] + [t for t, *_ in episodes]))
    assert all(reward == length for _, reward, length, _ in episodes)  # CartPole: 1 per step


@pytest.mark.compare
def test_local_processes(tmp_path, tiny_survive):
    out = tmp_path / "compare"
    args = compare_args(out, tiny_survive, "ppo,a2c", "1", "--no-report")
    args[args.index("--workers") + 1] = "2"
    assert main(args) == 0
    assert {r["algo"] for r in rows(out)} == {"ppo", "a2c"}


def test_budget_caps_each_algorithms_own_budget():
    specs = parse_algos("survive,ppo,dqn,a2c,trpo")
    tasks = runs_to_make("CartPole-v1", specs, [0], 100_000, None, 20, EVAL_SEED_OFFSET, {"survive": {"config": TINY}})
    budgets = {t.algo: t.budget for t in tasks}
    # the zoo's DQN budget (50k) and Survive's (20k) are below the cap; A2C's 500k is cut to it
    assert budgets == {"survive": 20_000, "ppo": 100_000, "dqn": 50_000, "a2c": 100_000, "trpo": 100_000}
    acrobot = runs_to_make("Acrobot-v1", parse_algos("ppo"), [0], 3_000, None, 20, EVAL_SEED_OFFSET)
    assert acrobot[0].budget == 3_000
    # overrides reach their algorithm only, and the evaluation env is seeded apart from training
    by_algo = {t.algo: t for t in tasks}
    assert by_algo["survive"].hyperparams == {"config": TINY, "n_timesteps": 20_000}
    assert "config" not in by_algo["ppo"].hyperparams
    assert by_algo["ppo"].hyperparams["n_steps"] == 32
    assert all(t.eval_seed == EVAL_SEED_OFFSET and not t.eval_stateless for t in tasks)


def test_algorithms_that_cannot_act_in_the_env_are_refused_before_anything_runs(tmp_path, tiny_survive, capsys):
    from survive.compare.algos import DEFAULT_ALGOS, action_kind

    out = tmp_path / "compare"
    assert action_kind("Pendulum-v1") == "box"
    assert action_kind("CartPole-v1") == "discrete"
    assert "sac" in DEFAULT_ALGOS["box"]
    assert "dqn" not in DEFAULT_ALGOS["box"]
    assert main(compare_args(out, tiny_survive, "survive,dqn", "1", "--env", "Pendulum-v1")) == 2
    assert (
        "dqn cannot act in Pendulum-v1's box action space; "
        "choose from survive, survive+reward, ppo, a2c, trpo, sac, td3" in (capsys.readouterr().err)
    )
    assert not out.exists()


def test_stop_when_solved_ends_each_run_at_the_threshold(tmp_path, tiny_survive, capsys):
    import gymnasium as gym

    if "tests/SolvedCorridor-v0" not in gym.registry:  # any return solves it
        gym.register(
            "tests/SolvedCorridor-v0",
            entry_point=gym.spec(CORRIDOR).entry_point,
            max_episode_steps=5,
            reward_threshold=0.0,
        )
    out = tmp_path / "compare"
    assert main(compare_args(out, tiny_survive, "survive,ppo", "1", "--env", CORRIDOR, "--stop-when-solved")) == 2
    assert "--stop-when-solved: tests/Corridor-v0 has no reward_threshold; pass --threshold" in capsys.readouterr().err
    args = compare_args(out, tiny_survive, "survive,ppo", "1", "--env", "tests/SolvedCorridor-v0", "--stop-when-solved")
    assert main(args) == 0
    runs = [json.loads(f.read_text()) for f in sorted((out / "runs").glob("*.json"))]
    assert [r["algo"] for r in runs] == ["ppo", "survive"]
    assert all(r["stopped_early"] and len(r["points"]) == 1 for r in runs)  # solved at the first evaluation
    manifest = json.loads((out / "compare.json").read_text())
    assert manifest["stop_at_return"] == 0.0
    assert "--stop-when-solved" in manifest["commands"][-1]
    assert "Every run stopped at its first evaluation reaching 0" in (out / "report.md").read_text()


def test_stop_when_solved_stops_at_the_given_threshold_and_the_report_judges_by_it(tmp_path, tiny_survive):
    # an env without a reward threshold (Hopper's own is hopping; standing is what a survival run stops at)
    out = tmp_path / "compare"
    args = compare_args(out, tiny_survive, "survive", "1", "--env", CORRIDOR, "--stop-when-solved", "--threshold=-1e9")
    assert main(args) == 0
    (run,) = [json.loads(f.read_text()) for f in (out / "runs").glob("*.json")]
    assert run["stopped_early"]
    assert len(run["points"]) == 1
    manifest = json.loads((out / "compare.json").read_text())
    assert manifest["stop_at_return"] == -1e9
    assert "--threshold=-1000000000.0" in manifest["commands"][-1]
    assert main(["report", str(out), "--reps", "50"]) == 0  # no --threshold: the one the runs stopped at
    text = (out / "report.md").read_text()
    assert "mean greedy return over 2 episodes reaches -1e+09" in text
    assert "| survive | 1 | 1/1 |" in text


def _made_up_run(algo, seed, returns, failure_steps, budget=750):
    points = [
        {"timesteps": t, "target_timesteps": t, "eval_return_mean": r, "eval_return_std": 0.0, "train_s": t / 100,
         "wall_s": t / 50}
        for t, r in zip((250, 500, 750), returns)
    ]  # fmt: skip
    episodes = [[t, 10.0, 10, True] for t in failure_steps] + [[budget, 500.0, 500, False]]
    return {"name": f"{algo}__seed{seed}", "algo": algo, "seed": seed, "status": "ok", "error": None,
            "budget": budget, "num_timesteps": budget, "points": points, "train_episodes": episodes,
            "wall_s": 10.0, "versions": {"survive": "test"}}  # fmt: skip


def test_the_report_counts_failures_and_solves_of_a_folder_whose_answers_are_known(tmp_path):
    from survive.compare.report import make_report

    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 750, "eval_every": "250", "eval_episodes": 20,
                  "survive_config": {}, "algos": ["survive", "ppo"], "commands": ["made up"]})  # fmt: skip
    for run in (
        _made_up_run("survive", 0, (100, 480, 490), (20, 100, 300, 600)),  # solves at 500 after 3 failures; 4 in all
        _made_up_run("survive", 1, (480, 100, 490), (50,)),  # solves at 250 after 1; never twice in a row
        _made_up_run("survive", 2, (100, 100, 100), (10, 20)),  # never solves: 2 failures, a lower bound
        *(_made_up_run("ppo", seed, (100, 100, 480), range(5, 505, 5)) for seed in range(3)),  # 100 failures each
    ):
        results.save(run)
    report = make_report(tmp_path, reps=200)
    text = report.read_text()
    assert "| survive | 3 | 2/3 | ≥ 2.0 [" in text  # failures before solving [3, 1, ≥2]: median ≥ 2
    assert "| ppo | 3 | 3/3 | 100.0 [100.0, 100.0] | 100.0 [100.0, 100.0] | 100.0 [100.0, 100.0] |" in text
    assert "| survive | ≥ 500 [" in text
    assert "| 1/3, ≥ 750 |" in text
    assert "| ppo | 750 [750, 750] |" in text
    assert "| 0/3, ≥ 750 |" in text
    # failures before solving: survive beats ppo on its two solved seeds, loses on the unsolved one: 6/9
    assert "| ppo | 0.67 [" in text
    # failures per 1,000 steps: survive's [4, 1, 2] in 750 steps, ppo's 100; seconds of training to solve
    assert "| 2.67 |" in text
    assert "| 133.33 |" in text
    assert "| ≥ 5.0 s |" in text
    assert "| 7.5 s |" in text
    assert text.index("## Failures while learning") < text.index("## Steps and time to solve")
    first = text
    make_report(tmp_path, reps=200)
    assert report.read_text() == first  # the same folder, the same report, byte for byte


def test_the_report_sets_each_shielded_baseline_against_the_same_baseline_alone(tmp_path):
    from survive.compare.report import make_report

    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 750, "eval_every": "250", "eval_episodes": 20,
                  "survive_config": {}, "algos": ["ppo", "ppo+shield", "dqn+shield"],
                  "commands": ["made up"]})  # fmt: skip
    for seed in range(3):
        results.save(_made_up_run("ppo", seed, (100, 100, 480), range(5, 505, 5)))  # 100 failures, solves at 750
        results.save(_made_up_run("ppo+shield", seed, (480, 490, 490), (10,)))  # solves at 250 after one failure
        results.save(_made_up_run("dqn+shield", seed, (480, 490, 490), (20,)))  # no plain dqn: no row
    text = make_report(tmp_path, reps=200).read_text()
    section = text.split("## What the shield changes")[1].split("##")[0]
    assert "| ppo+shield | 100.0 / 1.0 = 100.0× | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |" in section
    assert "dqn+shield" not in section
    assert "Probability that Survive" not in text
    results.save(_made_up_run("ppo", 0, (100, 100, 100), range(5, 505, 5)))  # one plain run never solves
    assert "| ppo+shield | 100.0 / 1.0 = ≥ 100.0× |" in make_report(tmp_path, reps=200).read_text()
    for seed in range(3):  # no shielded run fails: no finite ratio
        results.save(_made_up_run("ppo+shield", seed, (480, 490, 490), ()))
    assert "| ppo+shield | 100.0 / 0.0 = ∞ |" in make_report(tmp_path, reps=200).read_text()


def test_a_capped_baseline_run_is_the_start_of_the_zoos_run_not_a_compressed_copy(monkeypatch):
    import dataclasses

    seen = {}
    spec = ALGOS["a2c"]

    def spy(agent, env, recorder, budget, horizon):
        spec.train(agent, env, recorder, budget, horizon)
        seen.update(budget=budget, horizon=horizon, remaining=agent._current_progress_remaining)

    monkeypatch.setitem(ALGOS, "a2c", dataclasses.replace(spec, train=spy))
    (task,) = runs_to_make("CartPole-v1", [ALGOS["a2c"]], [3], 200, 100, 1, EVAL_SEED_OFFSET)
    assert task.eval_seed == 3 + EVAL_SEED_OFFSET  # evaluation is seeded apart from training
    result = run_task(task)
    assert result["status"] == "ok", result["error"]
    assert seen["budget"] == 200
    assert seen["horizon"] == 500_000
    # SB3's schedules have moved 200 steps into a 500,000-step run, not to the end of a 200-step one
    assert seen["remaining"] > 0.99


def test_finished_runs_are_skipped_and_failed_ones_retried(tmp_path):
    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 300, "eval_every": "100", "eval_episodes": 2, "survive_config": {}})
    results.save({"name": "ppo__seed0", "algo": "ppo", "seed": 0, "status": "ok", "points": []})
    results.save({"name": "ppo__seed1", "algo": "ppo", "seed": 1, "status": "error", "error": "x", "points": []})
    assert results.finished() == {"ppo__seed0"}


@pytest.mark.parametrize(
    ("setting", "value"), [("budget", 400), ("survive_config", {"gamma": 0.5}), ("eval_episodes", 3)]
)
def test_a_folder_refuses_a_command_with_other_settings(tmp_path, setting, value):
    settings = {"env": "CartPole-v1", "budget": 300, "eval_every": "100", "eval_episodes": 2, "survive_config": {}}
    ResultsDir(tmp_path).open(settings)
    with pytest.raises(ValueError, match=f"{setting}: "):
        ResultsDir(tmp_path).open({**settings, setting: value})


def test_a_folder_made_before_a_config_field_existed_resumes_with_that_field_at_its_default(tmp_path):
    config = SurviveConfig().to_dict()
    older = {k: v for k, v in config.items() if k not in ("objective", "danger_threshold")}  # fields added later
    settings = {"env": "CartPole-v1", "budget": 300, "eval_every": "100", "eval_episodes": 2}
    ResultsDir(tmp_path).open({**settings, "survive_config": older})
    ResultsDir(tmp_path).open({**settings, "survive_config": config})  # today's full config: the same settings
    with pytest.raises(ValueError, match="survive_config: "):  # but not another value of a new field
        ResultsDir(tmp_path).open({**settings, "survive_config": {**config, "danger_threshold": 0.2}})


@pytest.mark.compare
def test_the_survive_preset_reaches_the_runs(tmp_path):
    out = tmp_path / "paper"
    args = ["compare", "--algos", "survive", "--seeds", "1", "--budget", "30", "--eval-every", "30"]
    args += ["--eval-episodes", "1", "--survive-preset", "paper", "--no-report", "--workers", "1", "--no-progress"]
    assert main([*args, "--out", str(out)]) == 0
    assert json.loads((out / "compare.json").read_text())["survive_config"]["planner"] == "greedy"
    run = json.loads((out / "runs" / "survive__seed0.json").read_text())
    assert run["hyperparams"]["config"] == SurviveConfig.paper().to_dict()


def test_statistics_at_their_boundaries():
    # reaching the threshold exactly counts as solved, for both measures
    points = [{"timesteps": 100, "eval_return_mean": 475.0}, {"timesteps": 200, "eval_return_mean": 475.0}]
    assert steps_to_solve(points, 475) == 100
    assert stable_steps_to_solve(points, 475) == 100
    # IQM and median per column of a (runs, points) matrix
    values = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0], [100.0, 1000.0]])
    iqm = interval_estimates(values, "iqm", reps=50)
    median = interval_estimates(values, "median", reps=50)
    from scipy.stats import trim_mean

    assert [e.value for e in iqm] == pytest.approx(trim_mean(values, 0.25, axis=0).tolist())
    assert [e.value for e in median] == [3.0, 30.0]
    # the probability's interval has a low end below its high end, and the default resamples are 2,000
    mixed = probability_fewer(np.array([1.0, 5.0, 3.0, 8.0]), np.array([4.0, 2.0, 6.0, 7.0]), reps=200)
    assert mixed.low < mixed.value < mixed.high
    x, y = np.array([1.0, 5.0, 3.0]), np.array([4.0, 2.0, 6.0])
    assert probability_fewer(x, y) == probability_fewer(x, y, reps=2_000)
    with pytest.raises(ValueError, match="one length"):
        paired_difference(np.zeros(3), np.zeros(2))


def test_each_algorithm_trains_for_its_zoo_budget_when_nothing_caps_it():
    tasks = runs_to_make("CartPole-v1", parse_algos("survive,ppo,dqn,a2c,trpo"), [0], None, None, 20, EVAL_SEED_OFFSET)
    budgets = {t.algo: t.budget for t in tasks}
    assert budgets == {"survive": 20_000, "ppo": 100_000, "dqn": 50_000, "a2c": 500_000, "trpo": 100_000}


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--budget", "0"], "--budget must be >= 1"),
        (["--eval-episodes", "0"], "--eval-episodes must be >= 1"),
    ],
)
def test_compare_refuses_counts_below_one_before_writing(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    assert main(["compare", "--algos", "survive", "--seeds", "1", "--no-progress", "--out", str(out), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_compare_refuses_an_invalid_survive_config_before_writing(tmp_path, capsys):
    config = tmp_path / "bad.json"
    config.write_text('{"gamma": 2}')
    out = tmp_path / "out"
    args = ["compare", "--algos", "survive", "--seeds", "1", "--survive-config", str(config), "--out", str(out)]
    assert main(args) == 2
    assert "SurviveConfig.gamma=2" in capsys.readouterr().err
    assert not out.exists()


def test_statistics_defaults_and_shapes_are_pinned():
    from survive.compare.stats import Estimate, cumulative_failures

    # continuous values, so that any other resample count, seed or percentile moves the interval
    rng = np.random.default_rng(7)
    x, y, values = rng.normal(size=30), rng.normal(size=30), rng.normal(size=(30, 1))
    assert interval_estimates(values) == interval_estimates(values, "iqm", reps=2_000, seed=0)
    assert interval_estimates(values) != interval_estimates(values, "iqm", reps=2_001, seed=0)
    assert interval_estimates(values) != interval_estimates(values, "iqm", reps=2_000, seed=1)
    fewer = probability_fewer(x, y)
    assert fewer == probability_fewer(x, y, reps=2_000, seed=0)
    assert fewer != probability_fewer(x, y, reps=2_001)
    assert fewer != probability_fewer(x, y, seed=1)
    assert paired_difference(x, y) == paired_difference(x, y, "mean", reps=2_000, seed=0)
    assert paired_difference(x, y) != paired_difference(x, y, "mean", reps=2_001, seed=0)
    assert paired_difference(x, y) != paired_difference(x, y, "mean", reps=2_000, seed=1)
    # the paired interval is the 2.5th and 97.5th percentile of resampled means
    diff = x - y
    resampled = diff[np.random.default_rng(0).integers(30, size=(2_000, 30))].mean(axis=1)
    low, high = np.percentile(resampled, [2.5, 97.5])
    estimate = paired_difference(x, y)
    assert (estimate.low, estimate.high) == pytest.approx((low, high))
    with pytest.raises(ValueError, match="two \\(runs,\\) arrays"):
        paired_difference(np.float64(1.0), np.float64(2.0))  # one number each is not a set of runs
    with pytest.raises(ValueError, match="two \\(runs,\\) arrays"):
        paired_difference(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(AttributeError):
        estimate.value = 0.0  # estimates are frozen
    assert isinstance(estimate, Estimate)
    # failures are counted at their episodes' end steps (not their returns), legacy entries by length
    episodes = [[10, 99.0, 10, True], [30, 7.0, 20, False], [50, 3.0, 20, True]]
    np.testing.assert_array_equal(cumulative_failures(episodes, np.array([5, 10, 49, 50])), [0, 1, 1, 2])
    legacy = [[10, 99.0, 10], [30, 7.0, 500], [50, 600.0, 20], [60, 700.0, 30]]  # (end, return, length)
    assert failures_before(legacy, 100, max_episode_steps=500) == 3  # the one 500 steps long was cut


def _build_cartpole(env_id, seed, hyperparams):
    agent = StateReader()
    agent.seed = seed
    return agent, gym.wrappers.RecordEpisodeStatistics(gym.make(env_id))


def _stopped_on_seed_1(signum):
    """A trainer that plays like the corridor's, but on seed 1 stops the whole comparison with ``signum``."""

    def train(agent, env, recorder, budget, horizon):
        if agent.seed == 1 and _stopped_on_seed_1.armed:
            os.kill(os.getpid(), signum)  # as Ctrl-C (SIGINT) or timeout / Slurm / docker stop (SIGTERM) would
        _train_corridor(agent, env, recorder, budget, horizon)

    return train


STOPS = [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]


@pytest.mark.parametrize("signum, code, word", STOPS)
def test_a_stopped_comparison_keeps_each_run_saved_as_it_finished_and_resumes(
    tmp_path, monkeypatch, capsys, request, signum, code, word
):
    spec = AlgoSpec("fake", "tests", _build_cartpole, _stopped_on_seed_1(signum), untuned={"n_timesteps": 20})
    monkeypatch.setitem(algos_module.ALGOS, "fake", spec)
    monkeypatch.setattr(_stopped_on_seed_1, "armed", True, raising=False)
    handler_before = signal.getsignal(signal.SIGTERM)
    # as a library or the test runner may have left it: the CLI must still stop on Ctrl-C, and put it back
    previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, previous_int))
    out = tmp_path / "compare"
    command = ["compare", "--algos", "fake", "--seeds", "0,1", "--eval-every", "10", "--eval-episodes", "1"]
    command += ["--workers", "1", "--no-progress", "--no-report", "--out", str(out)]
    assert main(command) == code
    assert signal.getsignal(signal.SIGTERM) is handler_before  # the CLI puts the test process's handlers back
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    err = capsys.readouterr().err
    assert f"{word}: 1 finished runs are saved" in err
    assert "rerun the same command to resume" in err
    first = out / "runs" / "fake__seed0.json"
    assert json.loads(first.read_text())["status"] == "ok"  # saved when it finished, before the stop
    assert not (out / "runs" / "fake__seed1.json").exists()
    stamp = first.stat().st_mtime_ns
    _stopped_on_seed_1.armed = False
    assert main(command) == 0
    assert "1 of 2 runs already finished" in capsys.readouterr().err
    assert first.stat().st_mtime_ns == stamp
    assert {r["seed"] for r in rows(out)} == {"0", "1"}


def test_compare_runs_on_every_cpu_unless_told_and_passes_the_backend_on(tmp_path, monkeypatch):
    from survive.compare import runner

    seen = {}

    def spy(out, env_id, algos, seeds, **kwargs):
        seen.update(kwargs)
        return ResultsDir(out), []

    monkeypatch.setattr(runner, "run_comparison", spy)
    monkeypatch.setattr(os, "cpu_count", lambda: 7)  # the default is read when the parser is built
    base = ["compare", "--algos", "ppo", "--seeds", "1", "--no-progress", "--no-report", "--out", str(tmp_path / "c")]
    assert main(base) == 0
    assert seen["workers"] == 7
    assert seen["backend"] == "local"
    assert seen["ray_address"] is None
    assert main([*base, "--workers", "3", "--backend", "ray", "--ray-address", "ray://head:10001"]) == 0
    assert seen["workers"] == 3
    assert seen["backend"] == "ray"
    assert seen["ray_address"] == "ray://head:10001"


class Ref:
    """A Ray object reference: hashable, holding the finished task's result."""

    def __init__(self, result):
        self.result = result


class FakeRay:
    """The part of Ray that the runner uses, run in this process: what it was asked to start is kept."""

    def __init__(self):
        self.inits, self.shut_down, self.cancelled = [], False, []

    def is_initialized(self):
        return False

    def init(self, **kwargs):
        self.inits.append(kwargs)

    def remote(self, **resources):
        assert resources == {"num_cpus": 1, "max_retries": 0}  # one CPU per run, a failed run is not rerun
        return lambda func: type("Remote", (), {"remote": staticmethod(lambda task: Ref(func(task)))})

    def wait(self, refs, num_returns):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return ref.result

    def get_runtime_context(self):  # every run is on this one node
        return type("Context", (), {"get_node_id": staticmethod(lambda: "node-0")})()

    def cancel(self, ref, force):
        self.cancelled.append(ref)

    def shutdown(self):
        self.shut_down = True


@pytest.mark.parametrize(
    "address, started", [(None, {"num_cpus": 3}), ("ray://head:10001", {"address": "ray://head:10001"})]
)
def test_the_ray_backend_joins_the_given_cluster_or_starts_one_of_workers_cpus(tmp_path, monkeypatch, address, started):
    from survive.compare.runner import run_all

    fake = FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    spec = AlgoSpec("corridor", "tests", _build_corridor, _train_corridor, untuned={"n_timesteps": 6})
    monkeypatch.setitem(algos_module.ALGOS, "corridor", spec)
    tasks = runs_to_make(CORRIDOR, [spec], [0, 1], None, 3, 1, EVAL_SEED_OFFSET)
    results = ResultsDir(tmp_path)
    results.open({"env": CORRIDOR, "algos": ["corridor"], "seeds": [0, 1]})
    done = run_all(tasks, results, workers=3, backend="ray", ray_address=address, progress=False)
    assert sorted(r["name"] for r in done) == ["corridor__seed0", "corridor__seed1"]
    assert all(r["status"] == "ok" for r in done)
    assert results.finished() == {"corridor__seed0", "corridor__seed1"}
    (kwargs,) = fake.inits
    assert {k: v for k, v in kwargs.items() if k in ("num_cpus", "address")} == started
    assert fake.shut_down
    assert not fake.cancelled


def test_a_plan_refuses_counts_below_one_and_seeds_each_evaluation_apart_from_its_training():
    ppo = parse_algos("ppo")
    for budget, episodes, option in ((0, 1, "--budget"), (1, 0, "--eval-episodes"), (-5, 1, "--budget")):
        with pytest.raises(ValueError, match=f"^{option} must be >= 1, got {min(budget, episodes)}$"):
            runs_to_make("CartPole-v1", ppo, [0], budget, None, episodes, EVAL_SEED_OFFSET)
    (task,) = runs_to_make("CartPole-v1", ppo, [0], 1, None, 1, EVAL_SEED_OFFSET)
    assert task.budget == 1
    assert task.eval_episodes == 1
    tasks = runs_to_make("CartPole-v1", ppo, [3, 16, 10_000], 300, 100, 2, EVAL_SEED_OFFSET)
    assert [t.eval_seed for t in tasks] == [3 + EVAL_SEED_OFFSET, 16 + EVAL_SEED_OFFSET, 10_000 + EVAL_SEED_OFFSET]
    assert [t.schedule for t in tasks] == [(100, 200, 300)] * 3
    assert [t.seed for t in tasks] == [3, 16, 10_000]


def test_an_old_run_without_terminated_flags_counts_only_episodes_cut_short_as_failures():
    # lengths and the limit as they come from a results file: equal numbers, not the same int objects
    episodes = json.loads("[[500, 500.0, 500], [620, 120.0, 120], [1120, 500.0, 500], [1130, 10.0, 10, false]]")
    limit = int("500")
    assert failures_before(episodes, float("inf"), limit) == 1  # the 120-step one; the flagged one did not fail
    assert failures_before(episodes, float("inf")) == 3  # no time limit: every unflagged end is a failure
    assert failures_before(episodes, 619, limit) == 0


def _run(algo, seed, status="ok", points=((100, 50.0),)):
    return {"name": f"{algo}__seed{seed}", "algo": algo, "seed": seed, "status": status, "error": None,
            "points": [{"timesteps": t, "target_timesteps": t, "eval_return_mean": r} for t, r in points]}  # fmt: skip


def test_a_results_folder_merges_what_each_command_adds_and_keeps_its_json_standard(tmp_path):
    results = ResultsDir(tmp_path)
    settings = {"env": "CartPole-v1", "budget": 300, "eval_every": "100", "eval_episodes": 2, "survive_config": {}}
    results.open({**settings, "algos": ["ppo", "survive"], "seeds": [17, 1], "commands": ["first"]})
    results.open({**settings, "algos": ["dqn", "ppo"], "seeds": [2, 1], "commands": ["second"]})
    manifest = results.manifest()
    assert manifest["algos"] == ["ppo", "survive", "dqn"]
    assert manifest["seeds"] == [1, 2, 17]
    assert manifest["commands"] == ["first", "second"]
    results.save(_run("ppo", 1, points=((100, float("nan")), (200, float("inf")))))
    results.save({**_run("dqn", 0, status="error"), "error": "boom"})
    results.save(_run("ppo", 0))
    assert results.agents_path == tmp_path / "agents"
    assert results.run_path("a__seed1") == tmp_path / "runs/a__seed1.json"
    text = (tmp_path / "runs" / "ppo__seed1.json").read_text()
    assert text.startswith('{\n "name": "ppo__seed1",\n')  # one key per line: committed results diff readably
    parsed = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in a results JSON"))
    assert [p["eval_return_mean"] for p in parsed["points"]] == [None, None]
    assert [(r["algo"], r["seed"]) for r in results.runs()] == [("dqn", 0), ("ppo", 0), ("ppo", 1)]
    assert results.finished() == {"ppo__seed0", "ppo__seed1"}  # the failed run is retried, not skipped
    table = rows(tmp_path)
    assert [(r["seed"], r["timesteps"]) for r in table] == [("0", "100"), ("1", "100"), ("1", "200")]
    assert all(r["algo"] == "ppo" for r in table)
    assert table[1]["eval_return_mean"] == ""


def test_the_csv_is_rebuilt_from_the_run_files_when_a_comparison_opens(tmp_path):
    results = ResultsDir(tmp_path)
    settings = {"env": "CartPole-v1", "budget": 300, "eval_every": "100", "eval_episodes": 2, "survive_config": {}}
    results.open({**settings, "algos": ["ppo"], "seeds": [0, 1]})
    results.save(_run("ppo", 0))
    results.save(_run("ppo", 1))
    results.save(_run("dqn", 0, status="error"))  # a failed run's points stay out of the table
    results.csv_path.write_text(results.csv_path.read_text() + "ppo,1,100,100,50.0\n")  # a row written twice
    (tmp_path / "runs" / "ppo__seed0.json").unlink()  # a run file gone: its rows go too
    results.open({**settings, "algos": ["ppo"], "seeds": [0, 1]})
    assert [(r["seed"], r["timesteps"]) for r in rows(tmp_path)] == [("1", "100")]


@pytest.mark.parametrize(
    "every, words",
    [
        ("10% apart", "Evaluations lie at most 10% of the step count apart, from 250 steps on"),
        ("auto", "Evaluations every 250 steps up to 5,000 and every 2,500 after"),
        ("250", "Evaluations every 250 steps."),
        ("10", "Evaluations every 10 steps."),  # a prefix of "10% apart", which sorts after it
    ],
)
def test_the_report_names_the_evaluation_schedule_its_folder_used(tmp_path, every, words):
    from survive.compare.report import make_report

    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 750, "eval_every": every, "eval_episodes": 20,
                  "survive_config": {}, "algos": ["ppo"], "eval_protocol": EVAL_PROTOCOL})  # fmt: skip
    run = _made_up_run("ppo", 0, (100, 100, 480), range(5, 505, 5))
    del run["num_timesteps"]  # a run recorded before it: its steps are its last point's
    results.save(run)
    text = make_report(tmp_path, reps=50).read_text()
    assert words in text
    assert "| 133.33 |" in text  # 100 failures in 750 steps, not in the first point's 250
    others = ("at most 10%", "every 2,500 after", "every 250 steps.", "every 10 steps.")
    assert sum(other in text for other in others) == 1


def test_the_report_follows_the_comparisons_order_and_shows_failed_and_missing_runs(tmp_path):
    from survive.compare.report import make_report

    results = ResultsDir(tmp_path)
    settings = {"env": "CartPole-v1", "budget": 750, "eval_every": "250", "eval_episodes": 20, "survive_config": {}}
    results.open({**settings, "algos": ["dqn", "survive", "ppo"], "eval_protocol": EVAL_PROTOCOL})
    for run in (
        _made_up_run("survive", 0, (100, 480, 490), (20, 100, 300, 600)),  # 3 failures before solving, 4 in all
        _made_up_run("survive", 1, (480, 100, 490), (50,)),  # 1 before solving, 1 in all
        _made_up_run("survive", 2, (100, 100, 100), (10, 20, 30, 40, 50, 60)),  # unsolved: 6 in all, a lower bound
        _made_up_run("ppo", 0, (100, 100, 480), range(5, 505, 5)),
        {**_made_up_run("ppo", 1, (100, 100, 100), ()), "status": "error", "error": "RuntimeError: made up"},
    ):
        results.save(run)
    text = make_report(tmp_path, reps=50).read_text()
    assert text.index("| survive | 3 |") < text.index("| ppo | 1 (+1 failed) |")  # --algos order, not sorted
    assert "| dqn |" not in text  # asked for, but no run: no row
    # failures before solving [3, 1, >= 6]: median 3, IQM (no trim with 3 runs) 10/3, both lower bounds
    assert "| survive | 3 | 2/3 | ≥ 3.0 [" in text
    assert "] | ≥ 3.3 [" in text
    assert "- `ppo__seed1`: RuntimeError: made up" in text
    assert "## Probability that Survive does better" in text
    assert "| 360.0 [" in text  # final return: the IQM (mean of 3) of the last points, 490, 490 and 100

    alone = tmp_path / "alone"
    results = ResultsDir(alone)
    results.open({**settings, "algos": ["survive"], "eval_protocol": EVAL_PROTOCOL})
    results.save(_made_up_run("survive", 0, (100, 480, 490), (20,)))
    assert "Probability that Survive" not in make_report(alone, reps=50).read_text()  # no baseline to compare


def test_the_comparisons_reward_aware_survive_is_its_survive_config_with_the_reward_objective(tmp_path, tiny_config):
    from survive.compare.runner import run_comparison

    config = tiny_config.to_dict()
    algos = parse_algos("survive,survive+reward")
    _, runs = run_comparison(tmp_path, "CartPole-v1", algos, [0], 300, 150, 2, config, progress=False)
    settings = {run["algo"]: run["hyperparams"]["config"] for run in runs}
    assert settings == {"survive": config, "survive+reward": {**config, "objective": "reward"}}
    assert all(run["status"] == "ok" and run["num_timesteps"] >= 300 for run in runs)
    rewarded = next(run for run in runs if run["algo"] == "survive+reward")
    agent = ALGOS["survive+reward"].build("CartPole-v1", 0, rewarded["hyperparams"])[0]
    assert agent.config.objective == "reward"
    assert agent.models.reward is not None


def test_the_reward_aware_survive_refuses_a_config_that_cannot_plan_a_return_before_any_run(tmp_path, capsys):
    out = tmp_path / "paper"
    args = ["compare", "--algos", "survive,survive+reward", "--seeds", "1", "--budget", "30", "--eval-every", "30"]
    args += ["--survive-preset", "paper", "--no-report", "--workers", "1", "--no-progress", "--out", str(out)]
    assert main(args) == 2
    assert "survive+reward needs a Survive config that plans a return" in capsys.readouterr().err
    assert not (out / "runs").exists()


def test_an_env_id_with_its_module_is_compared_as_gymnasium_makes_it(tmp_path, tiny_survive, capsys):
    # "module:id" imports the module that registers the env first, as gymnasium.make does
    out, env = tmp_path / "compare", "survive.suite:survive/CartPoleLongPole-v1"
    assert main(compare_args(out, tiny_survive, "survive", "1", "--env", env, "--stop-when-solved")) == 0
    assert json.loads((out / "compare.json").read_text())["stop_at_return"] == 475.0  # the suite's threshold
    assert (out / "report.md").read_text().startswith(f"# {env}: survive")
    other = compare_args(tmp_path / "other", tiny_survive, "survive", "1", "--env", "nosuchmodule:CartPole-v1")
    assert main(other) == 2
    assert "cannot make env 'nosuchmodule:CartPole-v1': No module named 'nosuchmodule'" in capsys.readouterr().err


def test_decide_early_marks_the_points_it_stopped_and_the_report_says_so(tmp_path, tiny_survive, capsys):
    out = tmp_path / "compare"
    assert (
        main(
            compare_args(out, tiny_survive, "survive", "1", "--env", "Pendulum-v1", "--decide-early", "--threshold=-1")
        )
        == 2
    )
    assert "--decide-early: the most one step of Pendulum-v1 can earn is not known" in capsys.readouterr().err
    assert not out.exists()  # refused before anything ran
    assert main(compare_args(out, tiny_survive, "survive", "1", "--env", "CartPole-v1", "--decide-early")) == 0
    (run,) = [json.loads(f.read_text()) for f in (out / "runs").glob("*.json")]
    # 300 steps of a tiny agent do not balance the pole for 475 of 500 steps: every evaluation is decided early
    assert run["points"]
    assert all(p["eval_decided_early"] and p["eval_return_mean"] < 475 for p in run["points"])
    manifest = json.loads((out / "compare.json").read_text())
    assert manifest["decide_at"] == 475.0
    assert "--decide-early" in manifest["commands"][-1]
    text = (out / "report.md").read_text()
    assert f"(`--decide-early`): {len(run['points'])} of {len(run['points'])} hold the best mean" in text
    (row,) = [line for line in text.splitlines() if line.startswith("| survive |") and "(budget" in line]
    assert " | ≤ " in row  # its final return is such a bound
    # a bound below 475 may still be above a lower threshold: such a report would count misses as solved
    capsys.readouterr()
    assert main(["report", str(out), "--reps", "50", "--threshold=400"]) == 2
    assert "cannot be judged against a lower threshold 400" in capsys.readouterr().err


@pytest.mark.parametrize("use_zoo", [True, False])
def test_compare_starts_survive_from_the_zoo_entry_and_the_report_says_so(tmp_path, tiny_survive, use_zoo):
    survive_config = tiny_survive
    zoo = tmp_path / "zoo.yml"
    zoo.write_text("CartPole-v1:\n  reverse_horizon: 7\n")
    out = tmp_path / "out"
    chosen = [f"--hyperparams={zoo}"] if use_zoo else ["--no-hyperparams"]
    args = compare_args(out, survive_config, "survive", "1", "--budget", "100", *chosen)
    assert main(args) == 0
    manifest = json.loads((out / "compare.json").read_text())
    report = (out / "report.md").read_text()
    changed = sorted(json.loads(survive_config.read_text()))
    if use_zoo:
        assert manifest["survive_config"]["reverse_horizon"] == 7
        assert manifest["survive_config_source"]["fields"] == {"reverse_horizon": 7}
        assert f"Survive's config: the zoo's entry for CartPole-v1 (`{zoo}`): `reverse_horizon=7`" in report
    else:
        assert manifest["survive_config"]["reverse_horizon"] == SurviveConfig().reverse_horizon
        assert "Survive's config: the library default, then `--survive-config`'s" in report
    assert manifest["survive_config_source"]["options"] == changed


def test_the_report_says_what_share_of_their_actions_the_shield_replaced(tmp_path):
    from survive.compare.report import make_report

    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 750, "eval_every": "250", "eval_episodes": 20,
                  "survive_config": {}, "algos": ["ppo", "ppo+shield"], "commands": ["made up"]})  # fmt: skip
    for seed in range(3):
        results.save(_made_up_run("ppo", seed, (100, 100, 480), range(5, 505, 5)))
        results.save(_made_up_run("ppo+shield", seed, (480, 490, 490), (10,)))
    assert "Actions the shield replaced" not in make_report(tmp_path, reps=200).read_text()  # older runs: none
    for seed, replaced in enumerate((75, 600, 300)):
        run = _made_up_run("ppo+shield", seed, (480, 490, 490), (10,))
        results.save({**run, "shield": {"steps": 750, "interventions": replaced}})
    text = make_report(tmp_path, reps=200).read_text()
    assert "| ppo+shield | 3 | 40.0% (10.0-80.0%) | 300 |" in text
    assert "| ppo | 3 |" not in text.split("Actions the shield replaced")[1].split("##")[0]


def test_a_shielded_run_records_the_actions_its_shield_replaced():
    (task,) = runs_to_make("CartPole-v1", [ALGOS["a2c+shield"]], [0], 200, 100, 1, EVAL_SEED_OFFSET)
    result = run_task(task)
    assert result["status"] == "ok", result["error"]
    assert result["shield"]["steps"] >= 200
    assert 0 <= result["shield"]["interventions"] <= result["shield"]["steps"]
