"""An env made with keyword arguments (``gym.make(id, **kwargs)``: Flappy Bird's ``use_lidar=False``) is
the env the agent learns in, is saved with it, and is made again wherever the agent is loaded, evaluated or
resumed. CartPole-v1's ``sutton_barto_reward=True`` (0 a step, -1 at the fall) stands in: it changes the
returns, so a run that dropped it shows."""

import json

import gymnasium as gym
import pytest

from survive import Survive, SurviveConfig
from survive.cli import main
from tests.helpers import TINY, TINY_FLAGS

KWARGS = {"sutton_barto_reward": True}


@pytest.mark.parametrize("given", ["as env_kwargs", "in the env"])
def test_the_kwargs_are_saved_with_the_agent_and_its_env_is_made_again_with_them(given, tmp_path):
    if given == "as env_kwargs":
        agent = Survive("CartPole-v1", SurviveConfig(**TINY), seed=0, env_kwargs=KWARGS)
    else:
        agent = Survive(gym.make("CartPole-v1", **KWARGS), SurviveConfig(**TINY), seed=0)
    assert agent.env_kwargs == KWARGS
    assert agent.env.spec.kwargs["sutton_barto_reward"] is True
    agent.save(tmp_path / "agent")
    assert json.loads((tmp_path / "agent" / "agent.json").read_text())["env_kwargs"] == KWARGS
    loaded = Survive.load(tmp_path / "agent")
    assert loaded.env_kwargs == KWARGS
    assert loaded.env.spec.kwargs["sutton_barto_reward"] is True


def test_an_agent_made_with_the_registered_kwargs_saves_none(tmp_path):
    agent = Survive(gym.make("CartPole-v1"), SurviveConfig(**TINY), seed=0)
    assert agent.env_kwargs == {}


def test_an_agent_saved_before_env_kwargs_were_saved_loads_with_none(tmp_path):
    Survive("CartPole-v1", SurviveConfig(**TINY), seed=0).save(tmp_path / "agent")
    meta = json.loads((tmp_path / "agent" / "agent.json").read_text())
    del meta["env_kwargs"]
    (tmp_path / "agent" / "agent.json").write_text(json.dumps(meta))
    assert Survive.load(tmp_path / "agent").env_kwargs == {}


def test_kwargs_are_for_an_env_id_and_must_fit_its_constructor():
    with pytest.raises(ValueError, match="env_kwargs are for an env made from its id"):
        Survive(gym.make("CartPole-v1"), env_kwargs=KWARGS)
    with pytest.raises(ValueError, match=r"cannot make env 'CartPole-v1' with the kwargs \{'nope': 1\}"):
        Survive("CartPole-v1", env_kwargs={"nope": 1})


def test_the_cli_trains_evaluates_and_resumes_in_the_env_of_the_kwargs(tmp_path, capsys):
    out = tmp_path / "run"
    flags = ["--env", "CartPole-v1", "--steps", "200", "--eval-episodes", "2", "--no-progress", *TINY_FLAGS]
    assert main(["train", *flags, "--env-kwargs", json.dumps(KWARGS), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["eval_return_mean"] <= 0  # every step pays 0, the fall -1: its returns are no CartPole-v1's
    capsys.readouterr()
    assert main(["eval", str(out), "--episodes", "2"]) == 0
    assert "return -1.0" in capsys.readouterr().out
    assert main(["eval", str(out), "--episodes", "2", "--env-kwargs", "{}"]) == 0  # the registered env
    assert "return -1.0" not in capsys.readouterr().out
    assert main(["train", "--resume", "--out", str(out), "--steps", "200", "--env-kwargs", "{}"]) != 0
    assert "trained with the env kwargs {'sutton_barto_reward': True}" in capsys.readouterr().err
    assert main(["train", *flags, "--env-kwargs", "[1]", "--out", str(tmp_path / "bad")]) != 0
    assert "--env-kwargs must be a JSON object" in capsys.readouterr().err


def test_a_comparison_makes_every_algorithms_envs_with_the_kwargs_and_a_rerun_keeps_them(tmp_path, capsys):
    out = tmp_path / "compare"
    flags = ["compare", "--env", "CartPole-v1", "--algos", "survive,a2c", "--seeds", "1", "--budget", "100"]
    flags += ["--eval-every", "100", "--eval-episodes", "1", "--no-report", "--no-progress", "--workers", "1"]
    flags += ["--out", str(out)]
    assert main([*flags, "--env-kwargs", json.dumps(KWARGS)]) == 0
    assert json.loads((out / "compare.json").read_text())["env_kwargs"] == KWARGS
    for algo in ("survive", "a2c"):
        run = json.loads((out / "runs" / f"{algo}__seed0.json").read_text())
        assert run["hyperparams"]["env_kwargs"] == KWARGS
        assert {point["eval_return_mean"] for point in run["points"]} <= {-1.0, 0.0}  # the env of the kwargs
    capsys.readouterr()
    assert main(flags) != 0  # the same folder without them: other settings
    assert "env_kwargs" in capsys.readouterr().err
