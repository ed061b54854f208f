"""Nothing a user owns is damaged or lost: run folders, errors mid-training, interruptions, bad options."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from survive import Survive
from survive.cli import main
from tests.helpers import GLITCH, TINY_FLAGS, Glitch, progress_rows

TRAIN = ["train", "--steps", "120", "--eval-episodes", "2", "--no-progress", *TINY_FLAGS]


def contents(folder):
    """Every file under ``folder`` with its bytes: what a command must leave as it was."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_failed_train_into_an_existing_run_leaves_it_as_it_was(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TRAIN, "--out", str(out)]) == 0
    before = contents(out)
    # another env and config into a folder that holds a run: refused, and nothing in it changes
    assert main(["train", "--env", "Pendulum-v1", "--gamma", "0.5", "--steps", "10", "--out", str(out)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    # and with --overwrite, a bad option is found before anything is removed
    assert main([*TRAIN, "--out", str(out), "--overwrite", "--gamma", "2"]) == 2
    assert "SurviveConfig.gamma=2.0 is invalid" in capsys.readouterr().err
    assert main([*TRAIN, "--out", str(out), "--overwrite", "--env", "Blackjack-v1"]) == 2
    assert contents(out) == before


def test_a_used_run_folder_is_refused_unless_resumed_or_overwritten(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TRAIN, "--out", str(out)]) == 0
    first = progress_rows(out)
    assert main([*TRAIN, "--out", str(out)]) == 2
    assert "--resume to continue its agent, --overwrite to replace it" in capsys.readouterr().err

    (out / "notes.txt").write_text("mine")
    assert main([*TRAIN, "--out", str(out), "--overwrite", "--seed", "3"]) == 0
    replaced = progress_rows(out)
    assert int(replaced[0]["timesteps"]) < int(first[-1]["timesteps"])  # a new run's log, not appended to
    assert json.loads((out / "summary.json").read_text())["seed"] == 3
    assert (out / "notes.txt").read_text() == "mine"  # files survive train did not write are kept

    assert main(["train", "--steps", "80", "--eval-episodes", "2", "--no-progress", "--out", str(out), "--resume"]) == 0
    resumed = progress_rows(out)
    steps = [int(row["timesteps"]) for row in resumed]
    assert resumed[: len(replaced)] == replaced
    assert steps == sorted(steps)
    assert len(resumed) > len(replaced)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timesteps"] == 120 + 80
    assert summary["status"] == "finished"
    assert summary["seed"] == 3
    assert Survive.load(out / "agent").num_timesteps == 200


def test_resume_refuses_what_it_cannot_honour(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TRAIN, "--out", str(tmp_path / "empty"), "--resume"]) != 0
    assert "holds no saved agent" in capsys.readouterr().err
    assert main([*TRAIN, "--out", str(out)]) == 0
    assert main(["train", "--steps", "10", "--out", str(out), "--resume", "--gamma", "0.5"]) == 2
    assert "drop --gamma" in capsys.readouterr().err
    assert main(["train", "--steps", "10", "--out", str(out), "--resume", "--seed", "4"]) == 2
    assert "drop --seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: the two exclude each other
        main(["train", "--out", str(out), "--resume", "--overwrite"])


def test_the_default_run_folder_is_named_after_the_env(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([*TRAIN, "--env", "CartPole-v1", "--steps", "30"]) == 0
    assert (tmp_path / "runs" / "CartPole-v1" / "agent" / "agent.json").is_file()


def test_an_observation_turning_nan_keeps_what_was_learned_and_names_the_step(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env", GLITCH, "--steps", "400", "--out", str(out), "--no-progress", *TINY_FLAGS]) == 1
    err = capsys.readouterr().err
    assert "training stopped at step 149" in err
    assert "contains nan" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "error"
    assert "training step 150" in summary["error"]
    assert summary["timesteps"] == 149
    agent = Survive.load(out / "agent", env="CartPole-v1")
    assert agent.num_timesteps == 149
    assert len(agent.replay) == 149


def test_a_nan_reset_leaves_no_stale_episode_to_continue_from(tiny_config):
    env = Glitch(nan_reset=2)
    agent = Survive(env, config=tiny_config, seed=0)
    with pytest.raises(ValueError, match="env.reset"):
        agent.learn(500)  # the first episode ends, the second reset is NaN
    stored = len(agent.replay)
    end_state = agent.replay.view("next_states")[stored - 1].copy()
    agent.learn(5, reset_num_timesteps=False)
    assert env.resets == 3  # continuing reset the env again...
    first_new = agent.replay.view("states")[stored]
    assert not np.array_equal(first_new, end_state)  # ...rather than stepping on from the failed episode's end


def test_ctrl_c_during_train_saves_says_so_and_exits_non_zero(tmp_path, monkeypatch):
    original = Survive.learn

    def interrupted(self, total_timesteps, callback=None, **kwargs):
        def stop(step_locals, step_globals):
            if self.num_timesteps >= 50:
                raise KeyboardInterrupt

        return original(self, total_timesteps, callback=stop, **kwargs)

    monkeypatch.setattr(Survive, "learn", interrupted)
    out = tmp_path / "run"
    assert main([*TRAIN, "--out", str(out)]) == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["timesteps"] == 50
    assert "eval_return_mean" in summary  # it was still evaluated
    assert Survive.load(out / "agent").num_timesteps == 50


def test_eval_options_get_clear_errors(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TRAIN, "--out", str(out)]) == 0
    assert main(["eval", str(out), "--seed", "-5"]) == 2
    assert "--seed must be >= 0" in capsys.readouterr().err
    assert main([*TRAIN, "--out", str(tmp_path / "other"), "--seed", "-1"]) == 2


@pytest.mark.compare
def test_compare_checks_every_option_before_the_first_run(tmp_path, capsys):
    base = ["compare", "--algos", "survive", "--seeds", "1", "--budget", "50", "--eval-episodes", "1", "--no-progress"]
    config = tmp_path / "list.json"
    config.write_text("[1, 2]")
    for extra, message in (
        (["--workers", "0"], "--workers must be >= 1"),
        (["--reps", "0"], "--reps must be >= 1"),
        (["--env", "tests/Corridor-v0"], "has no reward_threshold"),
        (["--survive-config", str(config)], "must hold a JSON object of SurviveConfig fields"),
        (["--survive-config", str(tmp_path / "missing.json")], "no file"),
    ):
        out = tmp_path / extra[0].strip("-")
        assert main([*base, "--out", str(out), *extra]) == 2, extra
        assert message in capsys.readouterr().err, extra
        assert not out.exists(), extra  # nothing written, nothing run


def _children(pid):
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        found.append(int(entry))
            except (FileNotFoundError, ProcessLookupError, IndexError, ValueError):
                pass
    return found


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.compare
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_to_compare_stops_its_workers_and_keeps_finished_runs(tmp_path):
    out = tmp_path / "compare"
    command = [sys.executable, "-m", "survive.cli", "compare", "--algos", "survive", "--seeds", "4", "--budget"]
    command += ["100000", "--eval-episodes", "1", "--workers", "2", "--no-progress", "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    workers = []
    while time.monotonic() < deadline and len(workers) < 2:  # both spawn workers started
        time.sleep(0.5)
        workers = [pid for pid in _children(process.pid) if b"spawn_main" in open(f"/proc/{pid}/cmdline", "rb").read()]
    assert len(workers) == 2, "the workers never started"
    time.sleep(3)  # let them import and begin their runs
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert "terminated" in err
    assert "rerun the same command to resume" in err
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in workers), "workers left running after SIGTERM"
    assert (out / "compare.json").is_file()  # the folder can be resumed


def test_train_runs_on_the_threads_it_is_given(tmp_path, monkeypatch):
    import torch

    seen = []
    original = Survive.learn

    def spy(self, *args, **kwargs):
        seen.append(self.torch_threads)
        kwargs["callback"] = lambda step_locals, _: seen.append(torch.get_num_threads()) and None
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Survive, "learn", spy)
    assert main([*TRAIN, "--out", str(tmp_path / "a"), "--steps", "5", "--threads", "2"]) == 0
    assert seen[0] == 2
    assert set(seen[1:]) == {2}
    seen.clear()
    assert main([*TRAIN, "--out", str(tmp_path / "b"), "--steps", "5", "--threads", "0"]) == 0
    assert seen[0] is None
    assert main([*TRAIN, "--out", str(tmp_path / "c"), "--threads", "-1"]) == 2


def test_every_kind_of_config_option_reaches_the_saved_config(tmp_path):
    out = tmp_path / "run"
    flags = ["--transition-hidden", "32", "16", "--failure", "info:crashed", "--reverse-horizon-share", "0.5"]
    flags += ["--plan-box-sampling", "uniform", "--no-plan-warm-start", "--plan-discount", "0.95"]
    assert main([*TRAIN, "--steps", "5", "--out", str(out), *flags]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["transition_hidden"] == [32, 16]
    assert config["failure"] == "info:crashed"
    assert config["reverse_horizon_share"] == 0.5
    assert config["plan_box_sampling"] == "uniform"
    assert config["plan_warm_start"] is False
    assert config["plan_discount"] == 0.95
    assert Survive.load(out / "agent").config.transition_hidden == (32, 16)


def test_evaluations_step_every_episode_through_one_predict_call(monkeypatch, tiny_config):
    from survive import EvalCallback

    batches = []
    original = Survive.predict

    def spy(self, observation, *args, **kwargs):
        batches.append(np.shape(observation))
        return original(self, observation, *args, **kwargs)

    evaluations = EvalCallback("CartPole-v1", eval_freq=20, n_eval_episodes=4, seed=0)
    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    monkeypatch.setattr(Survive, "predict", spy)
    agent.learn(20, callback=evaluations)
    assert batches[0] == (4, 4)  # four episodes, one call, at the first step of the evaluation
    assert all(len(shape) == 2 and shape[0] <= 4 for shape in batches)
