"""benchmarks/: thin wrappers over survive compare; their statistics checked on made-up runs."""

import argparse
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from survive.compare.results import ResultsDir
from survive.evaluation import EVAL_SEED_OFFSET

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"


def load(name):
    """A benchmark script as a module, importing its shared helpers (benchmarks/units.py) as running it does."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # as an imported module is (a dataclass reads its module's names)
    spec.loader.exec_module(module)
    return module


def fake_run(seed, solved_at, solved_stateless_at, episodes, budget=1000):
    """A finished run whose state-passed evaluation solves at ``solved_at`` (None: never), likewise stateless."""
    points = []
    for t in range(250, budget + 1, 250):
        mean = 500.0 if solved_at is not None and t >= solved_at else 100.0
        stateless = 500.0 if solved_stateless_at is not None and t >= solved_stateless_at else 50.0
        points.append(
            {"timesteps": t, "target_timesteps": t, "eval_return_mean": mean, "eval_return_mean_stateless": stateless,
             "train_s": t / 100, "wall_s": t / 50}
        )  # fmt: skip
    return {
        "name": f"survive__seed{seed}", "algo": "survive", "seed": seed, "status": "ok", "budget": budget,
        "eval_seed": seed + EVAL_SEED_OFFSET, "points": points, "train_episodes": episodes, "wall_s": 1.0,
    }  # fmt: skip


def write_variant(root, name, runs, budget=1000):
    results = ResultsDir(root / name)
    settings = {"env": "CartPole-v1", "budget": budget, "eval_every": "250", "eval_episodes": 20}
    results.open({**settings, "eval_stateless": True, "survive_config": {"name": name}, "algos": ["survive"]})
    for run in runs:
        results.save(run)


@pytest.mark.parametrize("name", ["tuning", "sample_efficiency", "staying_solved", "speed", "amortized", "vectorized"])
def test_help(name):
    result = subprocess.run([sys.executable, str(BENCHMARKS / f"{name}.py"), "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "--seeds" in result.stdout
    assert "--workers" in result.stdout


def test_tuning_pairs_variants_with_the_baseline_by_seed(tmp_path):
    tuning = load("tuning")
    write_variant(
        tmp_path, tuning.BASELINE, [fake_run(0, 500, 750, []), fake_run(1, None, None, []), fake_run(2, 250, 250, [])]
    )
    # seed 0 faster, seed 1 solved where the default was not, seed 2 slower; seed 3 has no default to pair with
    fast = [fake_run(0, 250, 250, []), fake_run(1, 750, None, []), fake_run(2, 500, 250, []), fake_run(3, 250, 250, [])]
    write_variant(tmp_path, "fast", fast)
    summary = tuning.summarize(tmp_path, {tuning.BASELINE: {}, "fast": {"plan_horizon": 5}}, reps=200)
    default, variant = summary["variants"][tuning.BASELINE], summary["variants"]["fast"]
    assert variant["definition"] == {"plan_horizon": 5}
    assert variant["config"] == {"name": "fast"}
    assert default["patterns"]["state_passed"]["steps_to_solve"] == [500, None, 250]
    assert default["patterns"]["state_passed"]["solved"] == 2
    # the unsolved seed counts at the budget, which makes the median a lower bound
    assert default["patterns"]["state_passed"]["median_steps_to_solve"]["value"] == 500
    assert default["patterns"]["state_passed"]["median_steps_to_solve"]["lower_bound"] is True
    assert variant["patterns"]["state_passed"]["median_steps_to_solve"]["lower_bound"] is False
    assert variant["patterns"]["stateless"]["steps_to_solve"] == [250, None, 250, 250]
    assert "vs_baseline" not in default
    paired = variant["vs_baseline"]["state_passed"]
    assert paired["seeds"] == [0, 1, 2]
    assert (paired["wins"], paired["ties"], paired["losses"]) == (2, 0, 1)
    # differences per seed: 250 - 500, 750 - 1000 (at the budget), 500 - 250
    assert paired["mean_difference"]["value"] == pytest.approx((-250 - 250 + 250) / 3)
    assert paired["median_difference"]["value"] == -250
    assert paired["mean_difference"]["low"] <= paired["mean_difference"]["value"] <= paired["mean_difference"]["high"]
    stateless = variant["vs_baseline"]["stateless"]
    assert (stateless["wins"], stateless["ties"], stateless["losses"]) == (1, 2, 0)  # both unsolved: a tie


def test_tuning_variants(tmp_path):
    tuning = load("tuning")
    paper = tuning.config_of({"preset": "paper", "gamma": 0.8})
    assert paper["planner"] == "greedy"
    assert paper["gamma"] == 0.8
    assert tuning.config_of({})["planner"] == "shooting"
    with pytest.raises(ValueError, match="gamma"):
        tuning.config_of({"gamma": 2.0})
    more = tmp_path / "more.json"
    more.write_text(json.dumps({"paper": {"planner": "shooting"}}))
    with pytest.raises(SystemExit, match="already a variant"):
        tuning._read_variants(more)
    more.write_text(json.dumps({"long_plans": {"plan_horizon": 50}}))
    assert tuning._read_variants(more) == {"long_plans": {"plan_horizon": 50}}


def test_sample_efficiency_counts_failures_before_each_patterns_solve(tmp_path):
    sample_efficiency = load("sample_efficiency")
    # (end step, return, length, terminated): a failure, a time-limit cut (not one), two more failures
    episodes = [[20, 20.0, 20, True], [520, 500.0, 500, False], [700, 180.0, 180, True], [800, 100.0, 100, True]]
    legacy = [episode[:3] for episode in episodes]  # no flags: shorter than CartPole's 500 steps is a failure
    runs = {0: fake_run(0, 750, 1000, episodes), 1: fake_run(1, None, 250, legacy)}
    args = argparse.Namespace(
        env="CartPole-v1",
        threshold=475.0,
        budget=1000,
        eval_every=250,
        eval_episodes=20,
        workers=1,
        decide_early=False,
        out=tmp_path,
        reps=200,
        env_kwargs={},
    )
    summary = sample_efficiency.summarize(runs, args, tmp_path / "agents", {})
    passed, stateless = summary["patterns"]["state_passed"], summary["patterns"]["stateless"]
    assert passed["steps_to_solve"] == [750, None]
    assert stateless["steps_to_solve"] == [1000, 250]
    assert passed["failures_before_solve"] == [2, 3]
    assert stateless["failures_before_solve"] == [3, 1]
    assert passed["train_s_to_solve"] == [7.5, None]
    assert passed["median_train_s_to_solve"] == 7.5
    assert passed["solved"] == 1
    assert passed["median_steps_to_solve"]["lower_bound"] is True
    assert stateless["solved"] == 2
    assert stateless["median_steps_to_solve"]["lower_bound"] is False
    assert summary["failures"] == [3, 3]
    assert summary["episodes"] == [4, 4]
    # a time limit given as an env kwarg is the one a flagless episode is judged by (180 steps: a cut)
    args.env_kwargs = {"max_episode_steps": 180}
    limited = sample_efficiency.summarize(runs, args, tmp_path / "agents", {})
    assert limited["protocol"]["max_episode_steps"] == 180
    assert limited["protocol"]["env_kwargs"] == {"max_episode_steps": 180}
    assert limited["failures"] == [3, 2]
    assert summary["predict_ms"] == {"median": None, "per_seed": [None, None]}  # no agents were kept


def test_tables_render_the_committed_results(capsys):
    tables = load("tables")
    assert tables.main(["planners"]) == 0
    printed = capsys.readouterr().out
    assert "| `shooting_64x30` |" in printed
    assert "predict ms" in printed
    assert tables.main(["suite"]) == 0
    assert "| CartPole-v1 (475) | default | 0-19 | 3,000 | 18/20 / 19/20 |" in capsys.readouterr().out
    assert tables.main(["choice"]) == 0
    printed = capsys.readouterr().out
    assert "| value, 50 steps (the candidate) | 474 (500, 500, 437, 500, 433); 6 failures |" in printed
    assert "| plan_score='survival' | 386 (146, 437, 500, 500, 347); 9 failures | – |" in printed
    assert tables.main(["comparisons"]) == 0
    printed = capsys.readouterr().out
    failures, steps = printed.split("`compare_cartpole`")[1].split("**Steps and time to solve**")[:2]
    assert "| survive | 10 | 10/10 | 4.0 [4.0, 7.5] |" in failures
    assert "| ppo | 10 | 10/10 | 136.5" in failures
    assert "| survive | 620 [270, 2,670] |" in steps
    assert "P(" not in steps
    assert "| dqn+shield | 10 | 10/10 | 7.5 [6.0, 10.0] |" in printed.split("`shield_cartpole`")[1]
    assert "| sac+shield | 2 | 0/2 |" in printed.split("`shield_hopper`")[1]
    assert tables.main(["shield"]) == 0
    printed = capsys.readouterr().out
    assert "| CartPole-v1, ppo | 1 | 3 | 20,000 | 188 / 27 | 349.1 | 478.7 | 500.0 | 1.7% |" in printed
    assert "| CartPole-v1 | 2 | 30 |" in printed  # the latency of a check
    assert tables.main(["warm_start"]) == 0
    printed = capsys.readouterr().out
    assert "| CartPole-v1 | round 9's variants | 400-419 | 14/20 / 15/20 | 6.5 / 6 | 1,500 / 1,000 |" in printed
    assert (
        "| CartPole-v1 | one rule: the plan in a random sample's place (taken) | 400-419 | 18/20 / 19/20 |" in printed
    )
    assert tables.main(["experiments"]) == 0
    printed = capsys.readouterr().out
    assert "Hopper-v5, seeds 100-109, 5,000 steps, `benchmarks/results/hopper_ensemble/check_100-109/`" in printed
    assert (
        "| value5_best_worst | `value_ensemble=5`, `plan_ensemble=worst`, `plan_ensemble_training=best` "
        "| 0-9 | 8/10 / 8/10 |" in printed
    )
    assert tables.main(["nonsense"]) == 2


def test_the_mutation_table_counts_what_was_run_and_scores_only_non_equivalent_mutants(tmp_path, monkeypatch, capsys):
    tables = load("tables")
    module = {"killed": 45, "survived": 15, "incompetent": 0, "pending": 20, "skipped": 920, "equivalent": 10}
    module.update(score=0.9, score_95ci=[0.786, 0.957], judged_equivalent=[{"change": "a -> b", "why": "c"}] * 3)
    held = {"killed": 27, "survived": 4, "incompetent": 0, "pending": 0, "skipped": 969, "equivalent": 1}
    held.update(score=0.9, score_95ci=[0.744, 0.965])
    whole = {"killed": 72, "survived": 0, "incompetent": 0, "pending": 0, "equivalent": 0, "score": 1.0}
    old = {**held, "killed": 1, "survived": 0, "equivalent": 0, "score": 1.0, "score_95ci": [0.2, 1.0]}
    modules = {"agent": {**module, "held_out": {"1": old, "2": held}}, "labels": whole}  # the latest draw shown
    (tmp_path / "mutation.json").write_text(json.dumps({"modules": modules}))
    monkeypatch.setattr(tables, "RESULTS", tmp_path)
    assert tables.main(["mutation"]) == 0
    printed = capsys.readouterr().out
    assert (
        "| agent | 60 of 1000, 20 pending | 45 | 5 | 10 (3) | 90.0% [79%, 96%] "
        "| 31 of 1000 | 27 | 3 | 90.0% [74%, 96%] (latest draw; draw 1: 100.0%) |" in printed
    )
    assert "| labels | 72 of 72 | 72 | 0 | 0 (0) | 100.0% | – (whole module) | | | |" in printed


def test_staying_solved_counts_the_seeds_whose_checkpoints_keep_99_of_100_episodes_solved():
    staying = load("staying_solved")

    def run(seed, state, stateless):
        points = [
            {"steps": steps, "failures": seed, "solved_episodes_state": a, "solved_episodes_stateless": b,
             "return_mean_state": 5.0 * a, "return_mean_stateless": 5.0 * b}
            for steps, a, b in zip((3000, 20000), state, stateless)
        ]  # fmt: skip
        return {"seed": seed, "points": points}

    runs = [run(1, (50, 99), (40, 100)), run(2, (100, 98), (100, 99)), run(3, (100, 100), (10, 70))]
    summary = staying.summary(runs, [3000, 20000], 100)
    assert summary["20000"]["seeds_at_99pct_state"] == 2
    assert summary["20000"]["seeds_at_99pct_stateless"] == 2
    assert summary["3000"]["seeds_at_99pct_state"] == 2
    assert summary["3000"]["min_solved_episodes_stateless"] == 10
    assert summary["20000"]["median_failures"] == 2.0
    assert summary["20000"]["median_return_state"] == 495.0


def test_staying_solved_counts_an_episode_solved_when_it_lasts_its_time_limit_whatever_it_returned():
    from tests.helpers import CORRIDOR, TINY

    staying = load("staying_solved")
    # the corridor never fails and is cut at 5 steps: every episode lasts its limit, returning 0-5
    (point,) = staying.run_seed(CORRIDOR, 0, [20], 3, dict(TINY))["points"]
    assert point["solved_episodes_state"] == 3
    assert point["solved_episodes_stateless"] == 3
    assert point["failures"] == 0
    assert point["return_mean_state"] <= 5  # a corridor's most: solved by lasting, not by a return threshold


def test_predict_latency_times_the_agents_in_turn_and_refuses_a_word_it_cannot_read(tmp_path, monkeypatch, capsys):
    from survive import Survive
    from tests.helpers import TINY

    latency = load("predict_latency")
    monkeypatch.setattr(latency, "HERE", tmp_path)
    (tmp_path / "results").mkdir()
    folders = [Survive("CartPole-v1", seed=s, **TINY).learn(50).save(tmp_path / f"agent{s}") for s in (0, 1)]
    fake = {folders[0]: 2.0, folders[1]: 3.0}
    monkeypatch.setattr(latency, "predict_ms", lambda folder, seed, env: fake[folder] + seed)
    assert latency.main(["--agents", f"a={folders[0]}", f"b={folders[1]}", "--rounds", "2", "--name", "t"]) == 0
    written = json.loads((tmp_path / "results" / "predict_latency_t.json").read_text())
    assert written["ms"] == {"a": [2.0, 3.0], "b": [3.0, 4.0]}
    assert written["ratio_to_first"] == {"b": [1.5, 1.333]}
    with pytest.raises(SystemExit, match="--agents takes label=folder words, got 'nowhere'"):
        latency.main(["--agents", "nowhere"])
    with pytest.raises(SystemExit, match="no agent folder at /nonexistent"):
        latency.main(["--agents", "a=/nonexistent"])


def test_speed_takes_each_runs_training_seconds_to_its_solving_evaluation_and_bounds_unsolved_medians():
    speed = load("speed")
    solved, unsolved = fake_run(1, 500, None, []), fake_run(2, None, None, [])
    expected = {"seed": 1, "steps_to_solve": 500, "train_s_to_solve": 5.0, "wall_s": 1.0}
    assert speed.run_summary(solved, 475.0) == expected
    rows = [{**speed.run_summary(r, 475.0), "budget": 1000, "train_s_at_budget": 10.0} for r in (solved, unsolved)]
    summary = speed.algo_summary(rows)
    assert summary["solved"] == 1
    assert summary["lower_bound"]
    assert summary["median_train_s_to_solve"] == 7.5
    assert summary["median_steps_to_solve"] == 750


def test_speed_profiles_deciding_training_and_the_env_inside_learn_apart_from_evaluating():
    from tests.helpers import TINY

    profile = load("speed").profile("CartPole-v1", TINY, 0, 80, 2)
    inside = profile["deciding_s"] + profile["training_s"] + profile["env_step_s"]
    assert all(profile[k] > 0 for k in ("deciding_s", "training_s", "env_step_s"))
    assert inside <= profile["learn_s"] + 0.01
    assert profile["other_s"] >= -0.01
    assert profile["gradient_steps"]["transition"] == 5 * profile["episodes"]
    assert profile["evaluation"]["episodes"] == 2
    assert profile["predict_ms"] > 0


def test_vectorized_counts_an_unsolved_run_at_the_budget_and_at_its_runs_end():
    vectorized = load("vectorized")

    def row(solved_at, failures, steps=1000):
        points = [{"steps": s, "failures": failures, "train_s": s / 100, "return_mean": 10.0} for s in (500, steps)]
        solved = None if solved_at is None else {**points[0], "steps": solved_at, "failures": 2}
        return {"points": points, "solved_at": solved, "steps": steps, "deciding_s": 1.0, "training_s": 2.0}

    summary = vectorized.summary([row(500, 9), row(None, 7), row(None, 11)], budget=3000)
    assert summary["solved"] == 1
    assert summary["lower_bound"]
    assert summary["median_steps_to_solve"] == 3000
    assert summary["median_failures_before_solve"] == 7
    assert summary["median_train_s_to_solve"] == 10.0
    assert summary["deciding_ms_per_step"] == 1.0


def test_the_speed_and_amortized_tables_render_their_committed_results(capsys):
    tables = load("tables")
    assert tables.main(["speed"]) == 0
    printed = capsys.readouterr().out
    assert "| survive | 5/5 | 11.1 s | 425 s |" in printed
    assert "Survive / a2c, training seconds to solve: 5.2×" in printed
    assert tables.main(["amortized"]) == 0
    printed = capsys.readouterr().out
    assert "| 0.75 | passed | 453 | 2/10 | 40% | 4.8 |" in printed
    assert "| 1.00 | passed | 484 | 6/10 | never" in printed
    assert tables.main(["code_speed"]) == 0
    assert "| Hopper-v5 | state passed | 97.17 | 24.62 | 0.25× | identical |" in capsys.readouterr().out


def test_ab_speed_times_only_code_that_gives_the_same_rollouts(tmp_path, monkeypatch, capsys):
    ab = load("ab_speed")
    monkeypatch.setattr(ab, "RESULTS", tmp_path)
    same = Path(__file__).parents[1] / "survive" / "models" / "snapshot.py"
    assert ab.main(["--old-snapshot", str(same), "--rounds", "1"]) == 0
    written = json.loads((tmp_path / "ab_speed.json").read_text())
    assert written["adam_weights_equal"]
    assert set(written["ratios_new_to_old"]) == {"plan_1_row", "plan_20_rows", "adam_step"}
    drifting = tmp_path / "drifting_snapshot.py"  # the module's NumPy rollouts, off by a little
    text = same.read_text().replace("self._t_compiled = compiled.one_hidden(layers)", "self._t_compiled = None")
    drifting.write_text(text.replace("step_to += last_bias[step]", "step_to += last_bias[step] * 1.001"))
    assert drifting.read_text().count("self._t_compiled = None") == 1
    with pytest.raises(SystemExit, match="rollouts differ: not the same results"):
        ab.main(["--old-snapshot", str(drifting), "--rounds", "1"])


def test_the_vectorized_table_renders_its_committed_result(capsys):
    assert load("tables").main(["vectorized"]) == 0
    assert "| 4 | 10/10 | 630 | 5 | 6.4 | 2.37 | 8.51 |" in capsys.readouterr().out


def _experiment_file(tmp_path, **changes):
    data = {
        "env": "CartPole-v1", "seeds": "0,", "budget": 60, "eval_every": 30, "eval_episodes": 2,
        "threshold": 475, "out": "exp", "base": {"plan_sequences": 8},
        "variants": {"plain": {}, "short": {"plan_horizon": 5}},
    }  # fmt: skip
    data.update(changes)
    path = tmp_path / "experiment.yml"
    path.write_text("# a test experiment\n" + json.dumps(data))  # JSON is YAML
    return path


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"variants": {"plain": {}, "bad": {"plan_horizon": 0}}},
            "variant 'bad': SurviveConfig.plan_horizon=0 is invalid",
        ),
        ({"variants": {"odd": {"plan_horizn": 5}}}, "variant 'odd': unknown SurviveConfig field(s) ['plan_horizn']"),
        ({"seed": 3}, "unknown seed; an experiment has env, seeds, budget, out, variants"),
        ({"budget": 0}, "budget must be a positive integer"),
        ({"variants": {"a/b": {}}}, "variant name 'a/b'"),
        ({"env_kwargs": [1]}, "env_kwargs must map gym.make's keywords to values"),
    ],
)
def test_an_experiment_file_is_checked_before_anything_runs(tmp_path, capsys, changes, message):
    experiment = load("experiment")
    assert experiment.main([str(_experiment_file(tmp_path, **changes))]) == 2
    assert message in capsys.readouterr().err
    assert not (experiment.RESULTS / "exp").exists()


def test_an_experiment_runs_each_variant_resumably_and_tables_them(tmp_path, capsys, monkeypatch):
    experiment = load("experiment")
    monkeypatch.setattr(experiment, "RESULTS", tmp_path / "results")
    path = _experiment_file(tmp_path, env_kwargs={"max_episode_steps": 20})
    assert experiment.main([str(path), "--parallel", "2"]) == 0
    out = tmp_path / "results" / "exp"
    assert (out / "experiment.yml").read_text() == path.read_text()  # the results say what made them
    for variant, horizon in (("plain", 30), ("short", 5)):
        summary = json.loads((out / f"{variant}.json").read_text())
        assert summary["config"]["plan_sequences"] == 8
        assert summary["config"]["plan_horizon"] == horizon
        assert summary["protocol"]["seeds"] == [0]
        assert summary["protocol"]["budget"] == 60
        # the file's env_kwargs made every env: no episode, trained or evaluated, outlived the limit given
        assert summary["protocol"]["max_episode_steps"] == 20
        (run,) = [json.loads(file.read_text()) for file in (out / variant / "runs").glob("*.json")]
        assert max(length for _, _, length, *_ in run["train_episodes"]) <= 20
        assert max(point["eval_return_mean"] for point in run["points"]) <= 20
    capsys.readouterr()
    assert experiment.main([str(path), "--plan"]) == 0
    assert "plain: 1/1 seeds done" in capsys.readouterr().err  # a second start runs nothing again
    assert experiment.main([str(path), "--table", "--only", "short"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| short")]
    assert len(rows) == 1
    assert "`plan_horizon=5`" in rows[0]
    assert "| 0 |" in rows[0]
    assert experiment.main([str(path), "--only", "long"]) == 2
    assert "no variant long" in capsys.readouterr().err
