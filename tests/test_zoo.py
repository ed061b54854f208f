"""The hyperparameter zoo: the file that ships, SurviveConfig.for_env, and survive train's use of it."""

import json

import pytest

import survive.zoo
from survive import Survive, SurviveConfig
from survive.cli import main
from survive.zoo import ZOO_FILE, ZooError, read_zoo, zoo_entry

TINY = ["--steps=30", "--eval-episodes=1", "--no-progress", "--plan-sequences=4", "--plan-horizon=3"]
ISSUE_ENVS = (
    "CartPole-v1",
    "survive/CartPoleLongPole-v1",
    "InvertedPendulum-v5",
    "InvertedDoublePendulum-v5",
    "Hopper-v5",
    "Walker2d-v5",
)


def test_the_shipped_zoo_says_something_for_every_suite_env_and_each_entry_is_a_valid_config():
    entries = read_zoo()
    assert set(ISSUE_ENVS) <= set(entries)
    for env_id in entries:
        SurviveConfig.for_env(env_id)  # raises on an unknown field or a bad value
    text = ZOO_FILE.read_text()
    for env_id in ISSUE_ENVS:  # each entry has its comment line: how it was chosen
        before = text[: text.index(f"\n{env_id}:")]
        assert before.rstrip().splitlines()[-1].startswith("# "), env_id


@pytest.fixture
def zoo(tmp_path, monkeypatch):
    """A zoo with a CartPole-v1 entry in the shipped zoo's place."""
    path = tmp_path / "survive.yml"
    path.write_text("# chosen by hand, for the tests\nCartPole-v1:\n  gamma: 0.9\n  plan_horizon: 5\nAcrobot-v1: {}\n")
    monkeypatch.setattr(survive.zoo, "ZOO_FILE", path)
    return path


def test_for_env_returns_the_entry_the_default_where_there_is_none_and_overrides_on_top(zoo):
    assert SurviveConfig.for_env("CartPole-v1") == SurviveConfig(gamma=0.9, plan_horizon=5)
    assert SurviveConfig.for_env("CartPole-v1", plan_horizon=7) == SurviveConfig(gamma=0.9, plan_horizon=7)
    assert SurviveConfig.for_env("Acrobot-v1") == SurviveConfig()
    assert SurviveConfig.for_env("MountainCar-v0") == SurviveConfig()
    # Survive itself stays on the library default
    assert Survive("CartPole-v1", seed=0).config == SurviveConfig()


def test_a_module_id_finds_the_entry_of_its_id(tmp_path):
    path = tmp_path / "zoo.yml"
    path.write_text("survive/CartPoleLongPole-v1:\n  gamma: 0.8\n")
    assert zoo_entry("survive.suite:survive/CartPoleLongPole-v1", path) == {"gamma": 0.8}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("CartPole-v1: [1, 2]\n", "must map SurviveConfig field names to values"),
        ("- CartPole-v1\n", "must map env ids to entries"),
        ("CartPole-v1: {gamma: 0.9\n", "is not valid YAML"),
        ("CartPole-v1: !!python/object/apply:os.system ['echo ran']\n", "is not valid YAML"),  # data, never code
    ],
)
def test_a_zoo_that_is_not_data_of_the_right_shape_is_refused_by_name(tmp_path, text, message):
    path = tmp_path / "zoo.yml"
    path.write_text(text)
    with pytest.raises(ZooError, match=message):
        read_zoo(path)


def test_an_entry_with_an_unknown_field_or_a_bad_value_names_the_file_and_the_entry(tmp_path):
    path = tmp_path / "zoo.yml"
    path.write_text("CartPole-v1:\n  gama: 0.9\nAcrobot-v1:\n  gamma: 3\n")
    with pytest.raises(ValueError, match=r"zoo.yml, entry 'CartPole-v1': unknown SurviveConfig field\(s\) \['gama'\]"):
        SurviveConfig.for_env("CartPole-v1", path)
    with pytest.raises(ValueError, match=r"entry 'Acrobot-v1': SurviveConfig.gamma=3 is invalid"):
        SurviveConfig.for_env("Acrobot-v1", path)


def _saved(out):
    return json.loads((out / "agent" / "agent.json").read_text())


def test_train_takes_the_zoo_entry_says_which_fields_and_the_agent_records_where_they_came_from(zoo, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", f"--out={out}", *TINY]) == 0
    assert "CartPole-v1's entry in" in capsys.readouterr().err
    saved = _saved(out)
    assert saved["config"]["gamma"] == 0.9
    assert saved["config"]["plan_horizon"] == 3  # an option given overrides the entry
    source = saved["config_source"]
    assert source["kind"] == "zoo"
    assert source["fields"] == {"gamma": 0.9, "plan_horizon": 5}
    assert source["options"] == ["plan_horizon", "plan_sequences"]
    assert json.loads((out / "summary.json").read_text())["config_source"] == source
    assert Survive.load(out / "agent").config_source == source


def test_no_hyperparams_uses_the_library_default(zoo, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", f"--out={out}", "--no-hyperparams", *TINY]) == 0
    assert "entry" not in capsys.readouterr().err
    saved = _saved(out)
    assert saved["config"]["gamma"] == SurviveConfig().gamma
    assert saved["config_source"]["kind"] == "library default"


@pytest.mark.filterwarnings("ignore:Acrobot-v1. termination is reaching the goal")
def test_hyperparams_reads_another_file_and_an_env_it_lacks_runs_the_default(tmp_path, capsys):
    other = tmp_path / "other.yml"
    other.write_text("CartPole-v1:\n  reverse_horizon: 7\n")
    assert main(["train", f"--out={tmp_path / 'a'}", f"--hyperparams={other}", *TINY]) == 0
    assert _saved(tmp_path / "a")["config"]["reverse_horizon"] == 7
    assert _saved(tmp_path / "a")["config_source"]["file"] == str(other)
    assert main(["train", "--env=Acrobot-v1", f"--out={tmp_path / 'b'}", f"--hyperparams={other}", *TINY]) == 0
    assert "has no entry for Acrobot-v1: the library default" in capsys.readouterr().err
    assert _saved(tmp_path / "b")["config"] == SurviveConfig().replace(plan_sequences=4, plan_horizon=3).to_dict()


def test_hyperparams_are_refused_with_the_paper_preset_and_on_resume(tmp_path, capsys):
    other = tmp_path / "other.yml"
    other.write_text("CartPole-v1: {}\n")
    assert main(["train", f"--out={tmp_path / 'p'}", "--preset=paper", f"--hyperparams={other}", *TINY]) == 2
    assert "--hyperparams applies to the default preset" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
    assert main(["train", f"--out={tmp_path / 'r'}", *TINY]) == 0
    assert main(["train", f"--out={tmp_path / 'r'}", "--resume", "--no-hyperparams", "--steps=40"]) == 2
    assert "drop --no-hyperparams" in capsys.readouterr().err
