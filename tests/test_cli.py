import dataclasses
import json
import re
import subprocess
import sys

import pytest

from survive.cli import build_parser, main
from tests.helpers import TINY_FLAGS


def test_train_then_eval(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        ["train", "--steps", "200", "--seed", "1", "--out", str(out), "--eval-episodes", "2", "--no-progress"]
        + TINY_FLAGS
        + ["--reverse-horizon", "7", "--no-normalize"]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "episodes" in printed
    assert "failures" in printed
    assert "greedy evaluation over 2 episodes" in printed
    assert "state passed back" in printed
    assert "state dropped" in printed
    assert {p.name for p in out.iterdir()} >= {"agent", "config.json", "progress.csv", "summary.json"}
    config = json.loads((out / "config.json").read_text())
    assert config["reverse_horizon"] == 7
    assert config["normalize"] is False
    assert config["plan_sequences"] == 16
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timesteps"] == 200
    assert summary["eval_episodes"] == 2
    assert summary["eval_seed"] == 10_001
    assert {"eval_return_mean", "eval_return_mean_stateless"} <= set(summary)

    for target in (out, out / "agent"):
        assert main(["eval", str(target), "--episodes", "2"]) == 0
        printed = capsys.readouterr().out
        assert "greedy episodes (2, state passed back, env seeds 10001-10002)" in printed
        # the same return as train's own evaluation: same agent, same env seed
        assert f"return {summary['eval_return_mean']:.1f}" in printed
    assert main(["eval", str(out), "--episodes", "2", "--no-pass-state"]) == 0
    printed = capsys.readouterr().out
    assert "stateless" in printed
    assert f"return {summary['eval_return_mean_stateless']:.1f}" in printed


def test_paper_preset_from_cli(tmp_path):
    out = tmp_path / "paper"
    assert (
        main(
            ["train", "--preset", "paper", "--steps", "60", "--out", str(out), "--eval-episodes", "1", "--no-progress"]
        )
        == 0
    )
    assert json.loads((out / "config.json").read_text())["planner"] == "greedy"


def test_errors_are_clear(tmp_path, capsys):
    assert main(["eval", str(tmp_path)]) == 2
    assert "neither a run folder" in capsys.readouterr().err
    assert main(["train", "--steps", "10", "--out", str(tmp_path / "x"), "--gamma", "2"]) == 2
    assert "SurviveConfig.gamma=2.0 is invalid" in capsys.readouterr().err
    assert main(["train", "--env", "Blackjack-v1", "--steps", "10", "--out", str(tmp_path / "y")]) == 2
    assert "FlattenObservation" in capsys.readouterr().err


def test_help_documents_every_option_with_default(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = capsys.readouterr().out
    for flag in ("--reverse-horizon", "--gamma", "--planner", "--epsilon-decay-steps", "--steps", "--seed"):
        assert flag in text
    flat = " ".join(text.split())
    assert "H_r: how many states" in flat
    assert "(an integer >= 1; default: 10)" in flat
    assert "(default: 0.95) (default: None)" not in flat
    assert "; default: 0.95)" in flat
    assert "--objective {survival,reward}" in flat


def test_entry_point_runs_for_real(tmp_path):
    out = tmp_path / "run"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "survive.cli",
            "train",
            "--steps",
            "80",
            "--out",
            str(out),
            "--eval-episodes",
            "1",
            "--no-progress",
            *TINY_FLAGS,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert (out / "agent" / "agent.json").is_file()
    help_text = subprocess.run([sys.executable, "-m", "survive.cli", "--help"], capture_output=True, text=True)
    assert "train" in help_text.stdout
    assert "eval" in help_text.stdout


def test_help_does_not_import_torch():
    # survive --help took 3 s when the package imported PyTorch eagerly
    code = "import sys; from survive.cli import build_parser; build_parser(); print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "False", result.stderr


@pytest.mark.parametrize("command", ["train", "eval", "dangermap", "plot", "compare", "report"])
def test_every_option_says_its_default_once(command, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    text = capsys.readouterr().out
    options = re.split(r"\n  (?=-)", text)  # one piece per option: its flags and help, up to the next option's
    twice = [piece.split()[0] for piece in options if piece.count("(default:") > 1]
    assert not twice, twice
    flat = " ".join(text.split())
    if command == "train":
        assert "(default: CartPole-v1; with --resume, the saved agent's)" in flat
        assert "(default: 0)" in flat


def test_every_config_field_is_parsed_from_its_flag():
    """Each field's flag takes a value the field accepts and gives the field that value (an optional
    choice, such as plan_ensemble_training, once failed to parse at all)."""
    from survive.config import SurviveConfig, accepts

    parser = build_parser()
    samples = {"integer": "3", "number": "0.5", "widths": ["8", "8"]}
    for field in dataclasses.fields(SurviveConfig):
        accepted = accepts(field.name)
        flag = "--" + field.name.replace("_", "-")
        if accepted is None:  # failure, failure_event: strings checked by what they name
            continue
        if accepted.kind == "bool":
            args = parser.parse_args(["train", f"--no-{flag[2:]}"])
            assert getattr(args, f"config_{field.name}") is False, field.name
            continue
        value = accepted.choices[-1] if accepted.kind == "choice" else samples[accepted.kind]
        args = parser.parse_args(["train", flag, *([value] if isinstance(value, str) else value)])
        parsed = getattr(args, f"config_{field.name}")
        expected = {"integer": 3, "number": 0.5, "widths": [8, 8]}.get(accepted.kind, value)
        assert parsed == expected, field.name
