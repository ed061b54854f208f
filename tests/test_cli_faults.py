"""`survive train` under faults (issue 33, items 2, 5, 6, 7): kill -9 loses at most one checkpoint's steps and
the run resumes from it, one train at a time per folder, a resumed log has no steps twice, an env that
raises is reported as such with what was learned saved."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from survive import CheckpointCallback, Survive, SurviveConfig
from survive.cli import EXIT_ENV_ERROR, main
from survive.signals import Terminated, stop_within
from tests.helpers import TINY, TINY_FLAGS
from tests.test_cli_signals import TRAIN, command_env, wait_for


def _timesteps(log):
    with log.open(newline="") as f:
        return [int(row["timesteps"]) for row in csv.DictReader(f)]


@pytest.mark.skipif(sys.platform == "win32", reason="kill -9")
def test_kill_9_loses_at_most_one_checkpoint_a_second_train_is_refused_and_the_run_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    command = [
        sys.executable, "-m", "survive.cli", *TRAIN, "--steps", "100000", "--checkpoint-every", "100",
        "--out", str(out), *TINY_FLAGS,
    ]  # fmt: skip
    process = subprocess.Popen(command, env=command_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    summary = out / "summary.json"
    try:
        wait_for(
            lambda: summary.exists() and json.loads(summary.read_text()).get("checkpoint_timesteps", 0) >= 300,
            120,
            "three checkpoints",
        )
        # while it trains, a second train into the folder is refused, naming the first
        assert main([*TRAIN, "--resume", "--steps", "10", "--out", str(out)]) == 2
        assert f"being written by another process (PID {process.pid})" in capsys.readouterr().err
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        process.kill()
    state = json.loads(summary.read_text())
    assert state["status"] == "in progress"  # not "finished": the run was killed
    saved = Survive.load(out / "agent")
    assert saved.num_timesteps == state["checkpoint_timesteps"] >= 300
    with (out / "progress.csv").open() as f:
        rows = f.read().splitlines()
    # an episode the killed run logged after its checkpoint (where the kill came mid-stretch; made sure of here)
    header, last = rows[0].split(","), rows[-1].split(",")
    last[header.index("timesteps")] = str(saved.num_timesteps + 7)
    with (out / "progress.csv").open("a") as f:
        f.write(",".join(last) + "\n")
    assert main(["eval", str(out), "--episodes", "2"]) == 0  # the killed run's folder is a run
    assert main([*TRAIN, "--resume", "--steps", "60", "--out", str(out)]) == 0
    steps = _timesteps(out / "progress.csv")
    assert steps == sorted(steps)  # the episodes past the checkpoint were dropped, not logged twice
    assert saved.num_timesteps + 7 not in steps
    finished = json.loads(summary.read_text())
    assert finished["status"] == "finished"
    assert finished["timesteps"] == saved.num_timesteps + 60


class Raising(gym.Wrapper):
    """CartPole that raises ``error`` at its ``at``-th step (counted over every episode)."""

    def __init__(self, error: type[Exception] = RuntimeError, at: int = 150):
        super().__init__(gym.make("CartPole-v1"))
        self.error, self.at, self.steps = error, at, 0

    def step(self, action):
        self.steps += 1
        if self.steps == self.at:
            raise self.error("the simulator lost contact")
        return self.env.step(action)


@pytest.mark.parametrize("error", [RuntimeError, ValueError])
def test_an_env_that_raises_is_reported_as_the_envs_error_and_what_was_learned_is_saved(tmp_path, capsys, error):
    name = f"survive-test/Raising{error.__name__}-v0"
    if name not in gym.registry:
        gym.register(name, entry_point=lambda: Raising(error))
    out = tmp_path / "run"
    code = main([*TRAIN, "--env", name, "--steps", "1000", "--out", str(out), *TINY_FLAGS])
    err = capsys.readouterr().err
    assert code == EXIT_ENV_ERROR  # its own code: not 2, a bad option
    assert f"raised {error.__name__} at step 149: the simulator lost contact" in err
    assert "Traceback" in err  # where in the env it happened
    assert "--resume" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "error"
    assert Survive.load(out / "agent", env=gym.make("CartPole-v1")).num_timesteps == 149


def test_a_command_refused_before_it_wrote_anything_leaves_no_folder(tmp_path):
    out = tmp_path / "never"
    assert main([*TRAIN, "--out", str(out), "--danger-lr", "-1"]) == 2
    assert not out.exists()
    assert main([*TRAIN, "--out", str(out), "--checkpoint-every", "0"]) == 2
    assert not out.exists()


def test_checkpoints_are_saved_every_n_steps_and_change_nothing_learned(tmp_path):
    config = SurviveConfig(**TINY)
    plain = Survive("CartPole-v1", config, seed=4).learn(250)
    checkpoints = CheckpointCallback(100, tmp_path / "agent")
    checked = Survive("CartPole-v1", config, seed=4).learn(250, callback=checkpoints)
    assert checkpoints.saved_at == [100, 200]
    assert Survive.load(tmp_path / "agent").num_timesteps == 200
    for name, tensor in plain.models.transition.state_dict().items():
        np.testing.assert_array_equal(tensor.numpy(), checked.models.transition.state_dict()[name].numpy())
    assert (plain.episodes, plain.failures) == (checked.episodes, checked.failures)
    checked.learn(120, reset_num_timesteps=False, callback=checkpoints)  # goes on counting from 250
    assert checkpoints.saved_at == [100, 200, 300]
    with pytest.raises(ValueError, match="save_freq must be an integer >= 1"):
        CheckpointCallback(0, tmp_path)


class Killed(BaseException):
    """Stands for kill -9: nothing after it runs."""


def test_a_run_killed_before_its_first_checkpoint_resumes_from_step_0(tmp_path, monkeypatch):
    def killed(self, *args, **kwargs):
        raise Killed

    out = tmp_path / "run"
    with monkeypatch.context() as patched:
        patched.setattr(Survive, "learn", killed)
        with pytest.raises(Killed):
            main([*TRAIN, "--steps", "500", "--out", str(out), *TINY_FLAGS])
    assert json.loads((out / "summary.json").read_text())["status"] == "in progress"
    assert Survive.load(out / "agent").num_timesteps == 0
    assert main([*TRAIN, "--resume", "--steps", "30", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["timesteps"] == 30


def test_a_run_killed_before_it_saved_an_agent_starts_again_with_the_same_command(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text("{}")
    (out / "progress.csv").write_text("timesteps,episode\n")
    assert main([*TRAIN, "--steps", "30", "--out", str(out), *TINY_FLAGS]) == 0
    assert "saved no agent" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["timesteps"] == 30
    assert main([*TRAIN, "--steps", "30", "--out", str(out), *TINY_FLAGS]) == 2  # with an agent: refused, as ever


class WrappedSignal(Raising):
    """A SIGTERM that a library turned into an error of its own at the ``at``-th step: numba, loading a
    cached kernel on its first call, runs Python code in which the signal's handler raises, and returns a
    SystemError whose cause is that exception."""

    def step(self, action):
        self.steps += 1
        if self.steps == self.at:
            try:
                raise Terminated()
            except Terminated as stop:
                raise SystemError("CPUDispatcher(rollout_danger) returned a result with an exception set") from stop
        return self.env.step(action)


def test_a_signal_a_library_wrapped_in_its_own_error_stops_the_run_as_the_signal_does(tmp_path, capsys):
    name = "survive-test/WrappedSignal-v0"
    if name not in gym.registry:
        gym.register(name, entry_point=WrappedSignal)
    out = tmp_path / "run"
    code = main([*TRAIN, "--env", name, "--steps", "1000", "--out", str(out), *TINY_FLAGS])
    assert code == 143, capsys.readouterr().err  # terminated, not the env's error (3)
    assert json.loads((out / "summary.json").read_text())["status"] == "terminated"
    assert Survive.load(out / "agent", env=gym.make("CartPole-v1")).num_timesteps == 149


def test_stop_within_finds_the_signal_in_an_errors_causes_only():
    try:
        try:
            raise Terminated()
        except Terminated as stop:
            raise RuntimeError("wrapped") from stop
    except RuntimeError as error:
        assert isinstance(stop_within(error), Terminated)
    looped = ValueError("a cycle of contexts")
    looped.__context__ = ValueError("back")
    looped.__context__.__context__ = looped
    assert stop_within(looped) is None
    assert stop_within(RuntimeError("plain")) is None
