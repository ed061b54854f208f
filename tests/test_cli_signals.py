"""Stopping survive's commands: SIGTERM (timeout, Slurm, docker stop) and Ctrl-C, once or twice, at any step."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from survive import Survive
from survive.cli import main
from tests.helpers import TINY_FLAGS

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ["train", "--eval-episodes", "2", "--no-progress"]


def command_env():
    """The environment of a survive command run as its own process, importing this survive."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}


def wait_for(condition, seconds, what):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} within {seconds} s")
        time.sleep(0.2)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGTERM")
def test_sigterm_to_train_saves_the_agent_at_once_and_the_run_resumes(tmp_path):
    out = tmp_path / "run"
    command = [sys.executable, "-m", "survive.cli", *TRAIN, "--steps", "100000", "--out", str(out), *TINY_FLAGS]
    process = subprocess.Popen(command, env=command_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = out / "progress.csv"
        wait_for(lambda: log.is_file() and len(log.read_text().splitlines()) > 2, 120, "training never got going")
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 143, err
    assert "terminated at step" in err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "terminated"
    assert "eval_return_mean" not in summary
    steps = Survive.load(out / "agent").num_timesteps
    assert steps == summary["timesteps"] > 0
    assert main(["train", "--steps", "20", "--eval-episodes", "1", "--no-progress", "--out", str(out), "--resume"]) == 0
    assert json.loads((out / "summary.json").read_text())["timesteps"] == steps + 20


def _interrupted_at_step_50(monkeypatch):
    original = Survive.learn

    def learn(self, total_timesteps, callback=None, **kwargs):
        def stop(step_locals, step_globals):
            if self.num_timesteps >= 50:
                os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, as a terminal sends it

        return original(self, total_timesteps, callback=stop, **kwargs)

    monkeypatch.setattr(Survive, "learn", learn)


def test_a_second_ctrl_c_while_the_agent_is_saved_waits_for_the_save_then_ends_train_at_once(
    tmp_path, monkeypatch, capsys
):
    _interrupted_at_step_50(monkeypatch)
    original_save = Survive.save

    def save(self, path):
        if self.num_timesteps:  # not step 0's checkpoint: the save after the first Ctrl-C
            os.kill(os.getpid(), signal.SIGINT)  # impatient: Ctrl-C again, as the agent is being written
        return original_save(self, path)

    monkeypatch.setattr(Survive, "save", save)
    out = tmp_path / "run"
    try:
        code = main([*TRAIN, "--steps", "5000", "--out", str(out), *TINY_FLAGS])
    except KeyboardInterrupt:
        pytest.fail("the second Ctrl-C escaped train while the agent was being saved")
    assert code == 130
    assert Survive.load(out / "agent").num_timesteps == 50  # written whole
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert "eval_return_mean" not in summary


def test_after_one_ctrl_c_train_evaluates_and_says_a_second_one_skips_it(tmp_path, monkeypatch, capsys):
    _interrupted_at_step_50(monkeypatch)
    out = tmp_path / "run"
    assert main([*TRAIN, "--steps", "5000", "--out", str(out), *TINY_FLAGS]) == 130
    assert "evaluating it over 2 episodes (Ctrl-C again to skip)" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert "eval_return_mean" in summary


def test_ctrl_c_during_the_final_evaluation_ends_train_with_the_agent_saved(tmp_path, monkeypatch, capsys):
    import survive.evaluation

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(survive.evaluation, "evaluate", interrupted)
    out = tmp_path / "run"
    assert main([*TRAIN, "--steps", "30", "--out", str(out), *TINY_FLAGS]) == 130
    assert "evaluation stopped; the agent is saved" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert Survive.load(out / "agent").num_timesteps == 30


@pytest.mark.compare
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and spawn workers as on Linux")
def test_ctrl_c_in_a_terminal_stops_compare_and_its_workers_cleanly(tmp_path):
    out = tmp_path / "compare"
    command = [sys.executable, "-m", "survive.cli", "compare", "--algos", "ppo,survive", "--seeds", "2"]
    command += ["--budget", "300", "--eval-every", "100", "--eval-episodes", "1", "--workers", "2", "--no-progress"]
    command += ["--out", str(out)]
    process = subprocess.Popen(  # a session of its own: Ctrl-C goes to every process of the command, as in a terminal
        command, env=command_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        # both workers have run (and evaluated) a PPO run once a result is saved; Survive's runs are in flight
        wait_for(lambda: any((out / "runs").glob("*.json")), 180, "no run finished")
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # whatever of the command's session is left
        except ProcessLookupError:
            pass
    assert process.returncode == 130, err
    assert "interrupted" in err
    assert "rerun the same command to resume" in err
    assert "leaked semaphore" not in err, err
    assert "Traceback" not in err, err


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="signal masks")
def test_a_ctrl_c_while_a_worker_starts_is_delivered_once_it_has_started():
    # the comparison ignores Ctrl-C while it starts a worker (so the worker inherits it ignored); one that
    # lands then must still stop the comparison, not be lost (it was: the comparison ran on to the end)
    from survive.compare.runner import _sigint_ignored_by_children

    with pytest.raises(KeyboardInterrupt):
        with _sigint_ignored_by_children():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # ignored here: nothing is raised inside
        time.sleep(0.05)
