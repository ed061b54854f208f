"""``survive tune``: the search space declared beside the config's checks, the cost, clear errors before any
trial, two processes on one study, and a killed study that goes on where it stopped."""

import json
import math
import os
import signal
import subprocess
import sys

import pytest

from survive.cli import main
from survive.config import SurviveConfig, accepts, tuned_fields
from survive.tune.study import (
    RESUMED,
    TuneError,
    TuneSettings,
    objective,
    open_storage,
    open_study,
    requeue_killed,
    search_space,
    seed_cost,
    shown_storage,
    suggest,
)
from tests.test_cli_signals import command_env, wait_for

optuna = pytest.importorskip("optuna")

TINY = [
    "--set=plan_horizon=3",
    "--set=plan_sequences=4",
    "--set=transition_gradient_steps=5",
    "--set=danger_gradient_steps=5",
    "--set=transition_hidden=[8]",
    "--set=danger_hidden=[8]",
]
"""Fields that make a trial's runs take about a second each."""


def tune_args(storage, *more):
    return [
        "tune",
        "--env=CartPole-v1",
        f"--storage={storage}",
        "--steps=60",
        "--eval-every=30",
        "--eval-episodes=1",
        "--params=reverse_horizon,gamma",
        "--no-progress",
        *TINY,
        *more,
    ]


def test_every_search_range_lies_inside_what_its_field_accepts():
    for name, (accepted, tune) in tuned_fields().items():
        assert accepted == accepts(name)
        if accepted.kind in ("integer", "number"):
            assert tune.low < tune.high, name
            assert accepted.holds(tune.low if accepted.kind == "number" else int(tune.low)), name
            assert accepted.holds(tune.high if accepted.kind == "number" else int(tune.high)), name
        else:
            assert accepted.kind in ("choice", "bool"), name
        assert tune.needs in (None, "box") or accepts(tune.needs).kind == "bool", name


def test_the_default_space_leaves_box_fields_out_for_discrete_actions():
    assert "action_levels" in search_space(None, box=True)
    assert "action_levels" not in search_space(None, box=False)
    with pytest.raises(TuneError, match="only to box action spaces"):
        search_space(["action_levels"], box=False)
    with pytest.raises(TuneError, match="buffer_size cannot be tuned; the tuned fields are reverse_horizon"):
        search_space(["gamma", "buffer_size"], box=False)


def test_a_field_that_needs_another_is_drawn_only_where_that_one_is_true():
    space = search_space(["survival_value", "value_backup", "value_gradient_steps"], box=False)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    seen = set()
    for _ in range(20):
        trial = study.ask()
        drawn = suggest(trial, space, {})
        seen.add(drawn["survival_value"])
        assert ("value_backup" in drawn) == drawn["survival_value"]
        assert ("value_gradient_steps" in drawn) == drawn["survival_value"]
        SurviveConfig(**drawn)  # every draw is a valid config
        study.tell(trial, 0.0)
    assert seen == {False, True}
    on = {"survival_value": True}
    assert set(suggest(study.ask(), search_space(["value_backup"], box=False, fixed=on), on)) == {"value_backup"}
    # asked for without its prerequisite, it would never be drawn: refused
    with pytest.raises(TuneError, match=r"value_backup \(needs survival_value\) would never be drawn"):
        search_space(["value_backup"], box=False)
    with pytest.raises(TuneError, match="--params names no field"):
        search_space([], box=False)


def test_a_failure_weighs_as_many_steps_as_steps_per_failure_and_unsolved_counts_the_budget_twice():
    assert seed_cost(500.0, 3, 3000, 100.0) == pytest.approx(8.0)
    assert seed_cost(math.inf, 3, 3000, 100.0) == pytest.approx(63.0)
    # an unsolved seed costs more than a solved one with as many failures, however late it solved
    assert seed_cost(math.inf, 3, 3000, 100.0) > seed_cost(3000.0, 3, 3000, 100.0)


@pytest.mark.parametrize(
    ("more", "message"),
    [
        (["--storage=nosuchdialect://x/y"], "cannot be opened"),
        (["--params=gamma,buffer_size"], "buffer_size cannot be tuned"),
        (["--set=gamma=2"], "SurviveConfig.gamma=2 is invalid"),
        (["--set=reverse_horizon=5"], "both searched (--params) and fixed (--set)"),
        (["--steps=0"], "--steps must be >= 1"),
        (["--set=gama=0.9"], "unknown SurviveConfig field(s) ['gama']"),
        # a fixed field that no config takes with a value the search may draw: refused before any trial
        (["--params=planner", "--set=plan_replan_above=0.5"], "do not work with planner='greedy'"),
    ],
)
def test_a_bad_setting_is_refused_before_any_trial_runs(tmp_path, capsys, more, message):
    args = tune_args(tmp_path / "study.journal", "--trials=1")
    args = [a for a in args if not (a.startswith("--params") and any(m.startswith("--params") for m in more))]
    args += more
    assert main(args) == 2
    assert message in capsys.readouterr().err
    if more[0].startswith("--storage"):
        return
    assert not (tmp_path / "study.journal").exists() or not optuna.get_all_study_summaries(
        open_storage(str(tmp_path / "study.journal"))
    )


def test_a_study_made_with_other_settings_is_refused(tmp_path):
    storage = str(tmp_path / "study.journal")
    open_study(TuneSettings("CartPole-v1", 475.0, steps=100), storage, "s")
    open_study(TuneSettings("CartPole-v1", 475.0, steps=100), storage, "s")  # the same: reopened
    with pytest.raises(TuneError, match="made with other settings \\(steps: steps=100\\)"):
        open_study(TuneSettings("CartPole-v1", 475.0, steps=200), storage, "s")


def test_tune_prints_the_best_trial_as_a_zoo_entry_that_the_config_reads(tmp_path, capsys):
    zoo = tmp_path / "zoo.yml"
    assert main(tune_args(tmp_path / "study.journal", "--trials=2", "--seeds=0,", "--sampler-seed=0")) == 0
    printed = capsys.readouterr().out
    entry = printed[printed.index("# study 'survive-CartPole-v1'") :]
    zoo.write_text(entry)
    config = SurviveConfig.for_env("CartPole-v1", zoo)
    assert config.plan_sequences == 4
    assert config.transition_hidden == (8,)
    study = optuna.load_study(study_name="survive-CartPole-v1", storage=open_storage(str(tmp_path / "study.journal")))
    assert config.reverse_horizon == study.best_trial.params["reverse_horizon"]
    assert config.gamma == study.best_trial.params["gamma"]
    # the first trial is the library default, so the study shows what it has to beat
    assert study.trials[0].params == {"reverse_horizon": 10, "gamma": 0.95}
    assert study.trials[0].user_attrs["note"] == "the library default"
    assert study.trials[1].params != study.trials[0].params


def _trials(storage):
    study = optuna.load_study(study_name="survive-CartPole-v1", storage=open_storage(str(storage)))
    return study.get_trials(deepcopy=False)


def test_two_processes_on_one_study_count_every_trial_once(tmp_path):
    storage = tmp_path / "shared.journal"
    command = [sys.executable, "-m", "survive.cli", *tune_args(storage, "--trials=6", "--seeds=0,")]
    processes = [
        subprocess.Popen(command, env=command_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for _ in range(2)
    ]
    outputs = [process.communicate(timeout=300)[0] for process in processes]
    assert [process.returncode for process in processes] == [0, 0], outputs
    trials = _trials(storage)
    numbers = [trial.number for trial in trials]
    assert len(set(numbers)) == len(numbers)
    done = [trial for trial in trials if trial.state.is_finished()]
    assert all(trial.state.name in ("COMPLETE", "PRUNED") for trial in done)
    assert 6 <= len(done) <= 7  # a process may start one more while the other finishes the sixth
    # each trial was run by one process: the two logs name disjoint trials that together are all of them
    ran = [{int(line.split()[1]) for line in out.splitlines() if line.startswith("trial ")} for out in outputs]
    assert not ran[0] & ran[1]
    assert ran[0] | ran[1] == set(numbers)
    assert ran[0]
    assert ran[1]  # both processes worked on the study


_STALLS_ON_SEED_1 = """
import sys, time
import survive.tune.study as study
from survive.cli import main
run_seed = study.run_seed
study.run_seed = lambda settings, fields, seed: time.sleep(600) if seed == 1 else run_seed(settings, fields, seed)
sys.exit(main(sys.argv[1:]))
"""
"""`survive tune` whose every trial stalls on seed 1: a kill then always finds a trial half done."""


def test_a_killed_tune_goes_on_where_it_stopped(tmp_path):
    storage = tmp_path / "killed.journal"
    args = tune_args(storage, "--trials=2", "--seeds=0,1", "--steps=300", "--eval-every=150")
    # the first process never finishes seed 1, so the kill lands mid-trial however fast seed 1 would run
    # (a race that CI once lost: the whole trial completed between two polls)
    first = subprocess.Popen([sys.executable, "-c", _STALLS_ON_SEED_1, *args], env=command_env())
    wait_for(lambda: storage.exists() and '"seed_0"' in storage.read_text(), 240, "the first seed finished")
    os.kill(first.pid, signal.SIGKILL)
    first.wait(timeout=30)
    left = _trials(storage)
    assert [trial.state.name for trial in left] == ["RUNNING"]
    again = subprocess.run(
        [sys.executable, "-m", "survive.cli", *args], env=command_env(), capture_output=True, text=True, timeout=300
    )
    assert again.returncode == 0, again.stderr
    trials = _trials(storage)
    assert trials[0].state.name == "FAIL"  # the killed one, marked
    retry = trials[1]
    assert retry.params == trials[0].params  # asked again with the same fields
    assert retry.user_attrs["retry_of"] == 0
    assert retry.user_attrs[RESUMED]["0"] == trials[0].user_attrs["seed_0"]  # seed 0 kept, not run again
    assert retry.user_attrs["seed_0"]["trial"] == 0  # the record of the run the killed trial made
    assert retry.user_attrs["seed_1"]["trial"] == 1
    assert retry.state.name in ("COMPLETE", "PRUNED")
    assert sum(trial.state.name in ("COMPLETE", "PRUNED") for trial in trials) == 2
    json.dumps([t.user_attrs for t in trials])  # what the storage holds is plain data


def test_a_trial_that_ran_every_seed_completes_and_one_stopped_earlier_may_be_pruned(monkeypatch):
    import survive.tune.study as study_module

    monkeypatch.setattr(study_module, "run_seed", lambda settings, fields, seed: {"seed": seed, "cost": 1.0})

    class Trial:
        number, params, user_attrs, study = 0, {}, {}, None

        def __init__(self):
            self.reported = []

        def set_user_attr(self, key, value):
            self.user_attrs[key] = value

        def report(self, value, step):
            self.reported.append(step)

        def should_prune(self):
            return True  # the pruner would stop it at any seed it is asked at

    one = Trial()
    assert objective(one, TuneSettings("CartPole-v1", 475.0, seeds=(0,)), {}) == 1.0  # asked at no seed
    with pytest.raises(optuna.TrialPruned):
        objective(Trial(), TuneSettings("CartPole-v1", 475.0, seeds=(0, 1)), {})


def test_ctrl_c_while_a_seed_is_written_keeps_that_seed_for_the_trial_asked_again(monkeypatch):
    import survive.tune.study as study_module

    monkeypatch.setattr(study_module, "run_seed", lambda settings, fields, seed: {"seed": seed, "cost": 2.0})
    asked = []

    class Study:
        def enqueue_trial(self, params, user_attrs):
            asked.append(user_attrs)

    class Trial:  # the storage's write of a seed's record is cut by Ctrl-C (the journal may hold it)
        number, params, user_attrs, study = 0, {}, {}, Study()

        def set_user_attr(self, key, value):
            if key.startswith("seed_"):
                raise KeyboardInterrupt
            self.user_attrs[key] = value

    with pytest.raises(KeyboardInterrupt):
        objective(Trial(), TuneSettings("CartPole-v1", 475.0, seeds=(0, 1)), {})
    assert asked == [{RESUMED: {"0": {"seed": 0, "cost": 2.0, "trial": 0}}, "retry_of": 0}]


def test_two_processes_restarting_at_once_ask_a_killed_trial_again_once(tmp_path):
    storage = str(tmp_path / "race.journal")
    settings = TuneSettings("CartPole-v1", 475.0)
    study = open_study(settings, storage, "s")
    trial = study.ask({"gamma": optuna.distributions.FloatDistribution(0.8, 0.99)})
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    trial.set_user_attr("worker", f"{__import__('socket').gethostname()}:{int(dead.stdout)}")
    trial.set_user_attr("seed_0", {"cost": 3.0})
    other = optuna.load_study(study_name="s", storage=open_storage(storage))
    seen = other.get_trials(deepcopy=False)  # both list the trial as running before either marks it
    other.get_trials = lambda **kwargs: [t for t in seen if t.state in kwargs.get("states", (t.state,))]
    assert requeue_killed(study) == [trial.number]
    assert requeue_killed(other) == []  # the second finds it failed already, and does not raise
    waiting = [t for t in study.get_trials() if t.state.name == "WAITING"]
    assert len(waiting) == 1
    assert waiting[0].user_attrs[RESUMED] == {"0": {"cost": 3.0}}


def test_a_database_password_is_never_printed():
    assert shown_storage("postgresql://user:secret@host/db") == "postgresql://user:***@host/db"
    assert shown_storage("tune/x.journal") == "tune/x.journal"


def test_ctrl_c_in_a_trial_asks_it_again_with_its_finished_seeds(tmp_path):
    storage = tmp_path / "interrupted.journal"
    # four seeds: the interrupt lands while one of the last three runs (two let a quick seed 1 finish first)
    args = tune_args(storage, "--trials=2", "--seeds=0,1,2,3", "--steps=2000", "--eval-every=1000")
    # started with SIGINT ignored, as a shell's background job or a test runner's worker starts it: the
    # command must take Ctrl-C all the same (it ran the trial to its end: failed in CI under xdist)
    ignoring = lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)  # noqa: E731
    first = subprocess.Popen([sys.executable, "-m", "survive.cli", *args], env=command_env(), preexec_fn=ignoring)
    wait_for(lambda: storage.exists() and '"seed_0"' in storage.read_text(), 240, "the first seed finished")
    first.send_signal(signal.SIGINT)
    first.wait(timeout=60)
    trials = _trials(storage)
    assert trials[0].state.name == "FAIL"  # Optuna's mark for an interrupted trial
    assert trials[1].state.name == "WAITING"  # asked again before the process ended
    assert trials[1].user_attrs[RESUMED]["0"] == trials[0].user_attrs["seed_0"]
    assert trials[1].system_attrs["fixed_params"] == trials[0].params  # the fields it is asked again with


def test_a_database_url_holds_the_study(tmp_path):
    url = f"sqlite:///{tmp_path / 'tune.db'}"
    assert main(tune_args(url, "--trials=1", "--seeds=0,")) == 0
    study = optuna.load_study(study_name="survive-CartPole-v1", storage=open_storage(url))
    assert [trial.state.name for trial in study.trials] == ["COMPLETE"]
