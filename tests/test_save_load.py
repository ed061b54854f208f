import json
import os
import pickle
import re
import stat
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.serialization import AGENT_JSON, MEMORY, WEIGHTS, AgentFileError
from tests.helpers import TINY


def test_round_trip_predicts_the_same_and_keeps_learning(trained_agent, tmp_path, states):
    folder = trained_agent.save(tmp_path / "agent")
    assert {p.name for p in folder.iterdir()} == {AGENT_JSON, WEIGHTS, MEMORY}
    loaded = Survive.load(folder)
    assert loaded.config == trained_agent.config
    assert loaded.num_timesteps == trained_agent.num_timesteps
    # CartPole's box is unbounded in its velocities: -inf and inf come back as they were
    assert loaded.observation_space == trained_agent.observation_space
    assert np.isneginf(loaded.observation_space.low[1])
    assert np.isposinf(loaded.observation_space.high[1])
    for key, value in trained_agent.models.transition.state_dict().items():
        assert torch.equal(value, loaded.models.transition.state_dict()[key]), key
    np.testing.assert_array_equal(loaded.danger(states), trained_agent.danger(states))
    np.testing.assert_array_equal(loaded.predict_next_states(states), trained_agent.predict_next_states(states))
    assert len(loaded.replay) == len(trained_agent.replay)
    loaded.learn(50, reset_num_timesteps=False)
    assert loaded.num_timesteps == trained_agent.num_timesteps + 50


def test_learning_after_load_is_reproducible(tiny_config, tmp_path, states):
    # generators, optimizer moments and memories are saved: two loads continue identically
    first = Survive("CartPole-v1", config=tiny_config, seed=1).learn(150)
    first.save(tmp_path / "a")
    runs = [Survive.load(tmp_path / "a").learn(120, reset_num_timesteps=False) for _ in range(2)]
    assert runs[0].num_timesteps == runs[1].num_timesteps == 270
    assert runs[0].episodes > first.episodes
    np.testing.assert_array_equal(runs[0].danger(states), runs[1].danger(states))
    assert not np.array_equal(runs[0].danger(states), first.danger(states))  # it did learn


def test_load_accepts_agent_json_path(trained_agent, tmp_path):
    trained_agent.save(tmp_path / "agent")
    assert Survive.load(tmp_path / "agent" / AGENT_JSON).num_timesteps == trained_agent.num_timesteps


class Boom:
    def __reduce__(self):
        return (open, ("/tmp/survive-pickle-was-executed", "w"))


def _without_manifest(folder):
    """The folder as a save from before agent.json listed its files' hashes (read unchecked)."""
    meta = json.loads((folder / AGENT_JSON).read_text())
    del meta["files"]
    (folder / AGENT_JSON).write_text(json.dumps(meta))


@pytest.mark.parametrize("name", [WEIGHTS, MEMORY])
@pytest.mark.parametrize("manifest", [True, False])
def test_pickle_payload_is_refused_and_not_run(trained_agent, tmp_path, name, manifest):
    folder = trained_agent.save(tmp_path / "agent")
    marker = "/tmp/survive-pickle-was-executed"
    import os

    if os.path.exists(marker):
        os.remove(marker)
    (folder / name).write_bytes(pickle.dumps(Boom()))
    if not manifest:
        _without_manifest(folder)
    refused = f"{name} does not match the size and SHA-256" if manifest else f"{name}: not a valid safetensors file"
    with pytest.raises(AgentFileError, match=refused):
        Survive.load(folder)
    assert not os.path.exists(marker)


def test_pickle_instead_of_json_is_refused(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    (folder / AGENT_JSON).write_bytes(pickle.dumps({"format": "survive-agent"}))
    with pytest.raises(AgentFileError, match="agent.json: not valid JSON"):
        Survive.load(folder)


def test_truncated_weights(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    data = (folder / WEIGHTS).read_bytes()
    (folder / WEIGHTS).write_bytes(data[: len(data) // 2])
    with pytest.raises(AgentFileError, match=WEIGHTS):
        Survive.load(folder)


def test_missing_files_and_folders(trained_agent, tmp_path):
    with pytest.raises(AgentFileError, match="no saved agent here"):
        Survive.load(tmp_path / "nothing")
    folder = trained_agent.save(tmp_path / "agent")
    (folder / MEMORY).unlink()
    with pytest.raises(AgentFileError, match=f"{MEMORY}: missing"):
        Survive.load(folder)


def test_wrong_format_version(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    meta["format_version"] = 99
    (folder / AGENT_JSON).write_text(json.dumps(meta))
    with pytest.raises(AgentFileError, match="format version 99 is not supported"):
        Survive.load(folder)


def test_weights_of_another_shape(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    meta["config"]["danger_hidden"] = [7]
    (folder / AGENT_JSON).write_text(json.dumps(meta))
    with pytest.raises(AgentFileError, match="weights do not fit the saved config"):
        Survive.load(folder)


def test_env_with_other_spaces_is_refused(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    with pytest.raises(AgentFileError, match="does not fit the given env"):
        Survive.load(folder, env="Acrobot-v1")


def test_integer_and_bool_observation_spaces_round_trip_exactly(tmp_path):
    import gymnasium as gym

    from survive import Survive

    for space in (gym.spaces.Box(-np.inf, np.inf, (3,), np.int64), gym.spaces.Box(0, 1, (2, 3), np.bool_)):
        agent = Survive.from_spaces(space, gym.spaces.Discrete(3, start=-1), seed=0)
        agent.save(tmp_path / "agent")
        loaded = Survive.load(tmp_path / "agent")
        assert loaded.observation_space == space
        assert loaded.action_space == gym.spaces.Discrete(3, start=-1)


@pytest.mark.parametrize("meta", ["[1, 2]", '"agent"', '{"format": "sb3-zip", "format_version": 3}'])
def test_json_that_is_not_a_survive_agent_is_refused_by_name(trained_agent, tmp_path, meta):
    folder = trained_agent.save(tmp_path / "agent")
    (folder / AGENT_JSON).write_text(meta)
    with pytest.raises(AgentFileError, match='not a survive agent \\(expected "format"'):
        Survive.load(folder)


def test_a_box_action_agent_saves_into_a_new_nested_folder_and_loads_its_spaces(tmp_path):
    agent = Survive("Pendulum-v1", config=SurviveConfig(**TINY), seed=0).learn(30)
    folder = agent.save(tmp_path / "not" / "yet" / "there")
    meta = json.loads((folder / AGENT_JSON).read_text())
    assert meta["format_version"] == 3
    assert meta["action_space"]["type"] == "Box"
    assert (folder / AGENT_JSON).read_text().startswith('{\n  "format": ')  # indented: readable, diffable
    loaded = Survive.load(folder)
    assert loaded.action_space == agent.action_space
    assert loaded.observation_space == agent.observation_space


def test_unknown_space_types_and_bad_configs_are_refused_naming_the_file(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    for change in ({"action_space": {"type": "MultiBinary", "n": 3}}, {"config": {"gamma": 7.0}}):
        (folder / AGENT_JSON).write_text(json.dumps({**meta, **change}))
        with pytest.raises(AgentFileError, match=rf"{folder / AGENT_JSON}: invalid config or spaces"):
            Survive.load(folder)


def test_a_discrete_space_saved_before_it_had_a_start_loads_with_start_0(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    del meta["action_space"]["start"]  # as version 2 wrote it
    (folder / AGENT_JSON).write_text(json.dumps(meta))
    assert Survive.load(folder).action_space == gym.spaces.Discrete(2)


def test_damaged_metadata_and_unknown_types_are_refused_with_what_was_wrong(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    for change, message in (
        ({"num_timesteps": [120]}, r"num_timesteps must be an integer >= 0, got \[120\]"),
        ({"numpy_rng": "lost"}, "numpy_rng must be a JSON object, got str 'lost'"),
        ({"numpy_rng": {"bit_generator": "lost"}}, "damaged or inconsistent memory or metadata"),
        ({"action_space": {"type": "MultiBinary", "n": 3}}, "unknown space type 'MultiBinary'"),
        ({"action_space": {"type": "Tuple"}}, "unknown space type 'Tuple'"),
    ):
        (folder / AGENT_JSON).write_text(json.dumps({**meta, **change}))
        with pytest.raises(AgentFileError, match=message):
            Survive.load(folder)


def test_an_agent_of_an_env_not_registered_here_still_loads_and_predicts(trained_agent, tmp_path, states):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    (folder / AGENT_JSON).write_text(json.dumps({**meta, "env_id": "SomeoneElses-v3"}))
    loaded = Survive.load(folder)
    assert loaded.env is None
    assert loaded.env_id == "SomeoneElses-v3"
    np.testing.assert_array_equal(
        loaded.predict(states, deterministic=True)[0], trained_agent.predict(states, deterministic=True)[0]
    )


@pytest.mark.parametrize("umask", [0o022, 0o007])
def test_a_saved_agents_files_are_made_as_any_file_is_under_the_umask(tiny_config, tmp_path, umask):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0)
    previous = os.umask(umask)
    try:
        folder = agent.save(tmp_path / "agent")
    finally:
        os.umask(previous)
    modes = {path.name: stat.S_IMODE(path.stat().st_mode) for path in folder.iterdir()}
    assert modes == dict.fromkeys(["agent.json", "weights.safetensors", "memory.safetensors"], 0o666 & ~umask)


PAYLOAD = """
import pathlib
pathlib.Path({marker!r}).write_text("imported")
import gymnasium
gymnasium.register("Payload-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv", max_episode_steps=500)
"""


@pytest.fixture
def payload(tmp_path, monkeypatch):
    """A module on the path that leaves a marker file when imported, and the marker's path."""
    marker = tmp_path / "payload-was-imported"
    (tmp_path / "survive_test_payload.py").write_text(PAYLOAD.format(marker=str(marker)))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield marker
    sys.modules.pop("survive_test_payload", None)
    gym.registry.pop("Payload-v0", None)


def _naming_env(agent, folder, env_id):
    agent.save(folder)
    meta = json.loads((folder / AGENT_JSON).read_text())
    (folder / AGENT_JSON).write_text(json.dumps({**meta, "env_id": env_id}))
    return folder


def test_loading_never_imports_a_module_that_the_file_names(trained_agent, tmp_path, payload, states):
    folder = _naming_env(trained_agent, tmp_path / "agent", "survive_test_payload:Payload-v0")
    with pytest.warns(UserWarning, match="names the module 'survive_test_payload', which survive does not import"):
        loaded = Survive.load(folder)
    assert not payload.exists()
    assert "survive_test_payload" not in sys.modules
    assert loaded.env is None
    assert loaded.env_id == "survive_test_payload:Payload-v0"
    np.testing.assert_array_equal(
        loaded.predict(states, deterministic=True)[0], trained_agent.predict(states, deterministic=True)[0]
    )
    with pytest.raises(ValueError, match="no env to learn in"):
        loaded.learn(10)


def test_a_module_the_caller_imported_gives_its_registered_env(trained_agent, tmp_path, payload):
    folder = _naming_env(trained_agent, tmp_path / "agent", "survive_test_payload:Payload-v0")
    __import__("survive_test_payload")  # the caller's own choice
    loaded = Survive.load(folder)
    assert loaded.env is not None
    assert loaded.env.spec.id == "Payload-v0"


def test_an_env_of_survives_own_modules_is_made(trained_agent, tmp_path):
    folder = _naming_env(trained_agent, tmp_path / "agent", "survive.suite:survive/CartPoleLongPole-v1")
    loaded = Survive.load(folder)
    assert loaded.env is not None
    assert loaded.env.spec.id == "survive/CartPoleLongPole-v1"


def test_a_missing_module_of_survives_own_loads_without_an_env(trained_agent, tmp_path):
    folder = _naming_env(trained_agent, tmp_path / "agent", "survive.no_such_module:X-v0")
    assert Survive.load(folder).env is None


def test_an_env_id_that_is_not_a_string_is_an_agent_file_error(trained_agent, tmp_path):
    folder = _naming_env(trained_agent, tmp_path / "agent", ["CartPole-v1"])
    with pytest.raises(AgentFileError, match="env_id must be a string or null"):
        Survive.load(folder)


def test_survive_eval_imports_no_module_the_file_names_and_says_to_pass_env(trained_agent, tmp_path, payload, capsys):
    from survive.cli import main

    folder = _naming_env(trained_agent, tmp_path / "agent", "survive_test_payload:Payload-v0")
    assert main(["eval", str(folder), "--episodes", "1"]) == 2
    assert "pass --env ID" in capsys.readouterr().err
    assert not payload.exists()
    assert main(["eval", str(folder), "--episodes", "1", "--env", "survive_test_payload:Payload-v0"]) == 0
    assert payload.exists()  # named on the command line: the user's choice
    assert "survive_test_payload:Payload-v0: greedy episodes (1," in capsys.readouterr().out


def test_survive_report_imports_no_module_the_manifest_names(tmp_path, payload):
    from survive.compare.report import threshold_for

    with pytest.raises(ValueError, match="does not import on a file's word.*or pass --threshold"):
        threshold_for("survive_test_payload:Payload-v0", None)
    assert not payload.exists()
    assert threshold_for("survive_test_payload:Payload-v0", 475.0) == 475.0


def test_a_video_of_a_loaded_agent_imports_no_module_the_file_names(trained_agent, tmp_path, payload):
    from survive.plots.video import record_video

    folder = _naming_env(trained_agent, tmp_path / "agent", "survive_test_payload:Payload-v0")
    with pytest.warns(UserWarning):
        loaded = Survive.load(folder)
    with pytest.raises(ValueError, match="does not import on a file's word.*render_mode='rgb_array'"):
        record_video(loaded, tmp_path / "episodes.gif", episodes=1)
    assert not payload.exists()


@pytest.mark.parametrize(
    "change, message",
    [
        ({"seed": "abc"}, "seed must be an integer >= 0, got 'abc'"),
        ({"num_timesteps": -3}, "num_timesteps must be an integer >= 0"),
        ({"episodes": True}, "episodes must be an integer >= 0"),
        ({"config": []}, "config must be a JSON object, got list"),
        ({"numpy_rng": "state"}, "numpy_rng must be a JSON object"),
    ],
)
def test_fields_of_the_wrong_kind_are_an_agent_file_error_that_names_them(trained_agent, tmp_path, change, message):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    (folder / AGENT_JSON).write_text(json.dumps({**meta, **change}))
    with pytest.raises(AgentFileError, match=re.escape(message)):
        Survive.load(folder)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"buffer_size": 10**12}, "buffer_size=1,000,000,000,000 rows of 40 bytes need 37,252.9 GiB, more than"),
        ({"danger_memory_size": 10**12}, "danger_memory_size=1,000,000,000,000 rows"),
        ({"transition_hidden": [10**8]}, "transition_hidden=(100000000,) cannot match weights.safetensors"),
        ({"danger_hidden": [64, 10**7]}, "danger_hidden=(64, 10000000) cannot match"),
    ],
)
def test_sizes_the_file_cannot_hold_are_refused_before_anything_is_allocated(
    trained_agent, tmp_path, monkeypatch, change, message
):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    (folder / AGENT_JSON).write_text(json.dumps({**meta, "config": {**meta["config"], **change}}))
    allocated = []
    real_zeros = np.zeros
    monkeypatch.setattr(np, "zeros", lambda shape, *a, **k: allocated.append(shape) or real_zeros(shape, *a, **k))
    with pytest.raises(AgentFileError, match=re.escape(message)):
        Survive.load(folder)
    assert not [shape for shape in allocated if np.prod(shape) > 10**7], allocated


def test_an_empty_batch_and_complex_observations_are_refused_by_name(trained_agent):
    from survive.envs import ObservationError

    with pytest.raises(ObservationError, match=r"predict: got an empty batch of shape \(0, 4\)"):
        trained_agent.predict(np.zeros((0, 4), np.float32))
    with pytest.raises(ObservationError, match="expected real numbers or bools, got an array of dtype complex128"):
        trained_agent.predict(np.zeros(4) + 1j)


def test_exploration_that_returns_while_training_fails_is_kept_across_a_save(tiny_config, tmp_path):
    # CartPole's first episodes all fail: past the schedule's decay, epsilon stays at epsilon_failing
    config = tiny_config.replace(
        epsilon_start=0.1, epsilon_decay_steps=20, epsilon_failing=0.3, epsilon_failing_episodes=2
    )
    agent = Survive("CartPole-v1", config=config, seed=0).learn(150)
    assert agent.epsilon == pytest.approx(0.3 * sum(agent.recent_failed) / len(agent.recent_failed))
    assert agent.epsilon > 0.1
    assert len(agent.recent_failed) == config.epsilon_failing_episodes
    loaded = Survive.load(agent.save(tmp_path / "agent"))
    assert list(loaded.recent_failed) == list(agent.recent_failed)
    assert loaded.epsilon == agent.epsilon
    # the random actions it takes change what it learns: the same seed without it trains other weights
    plain = Survive("CartPole-v1", config=config.replace(epsilon_failing=0.0), seed=0).learn(150)
    assert plain.epsilon == 0.0
    weights = [a.models.transition.state_dict()["networks.weights.0"] for a in (plain, agent)]
    assert plain.episodes != agent.episodes or not torch.equal(*weights)


def test_a_saved_window_of_failures_that_is_not_true_or_false_is_refused(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    meta["recent_failed"] = [True, "yes"]
    meta.pop("files", None)
    (folder / AGENT_JSON).write_text(json.dumps(meta))
    with pytest.raises(AgentFileError, match="recent_failed must be a list of true/false"):
        Survive.load(folder)
