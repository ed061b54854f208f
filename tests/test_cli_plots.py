import subprocess
import sys

import pytest

from survive.cli import main
from tests.helpers import TINY_FLAGS

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    argv = ["train", "--steps", "200", "--seed", "2", "--out", str(out), "--eval-episodes", "1", "--no-progress"]
    assert main(argv + TINY_FLAGS) == 0
    return out


def assert_non_blank_png(path):
    import matplotlib.image

    pixels = matplotlib.image.imread(path)
    assert pixels.shape[0] > 100, f"{path} is too small"
    assert pixels.shape[1] > 100, f"{path} is too small"
    assert pixels.std() > 0.01, f"{path} is blank"


def test_dangermap_writes_both_figures(run, tmp_path, capsys):
    out = tmp_path / "figures"
    argv = ["dangermap", str(run), "--out", str(out), "--resolution", "20", "--surface-resolution", "10"]
    assert main(argv + ["--visited", "--slice", "mean", "--format", "png", "svg"]) == 0
    assert "drew the danger map of CartPole-v1" in capsys.readouterr().out
    assert {p.name for p in out.iterdir()} == {
        "danger_pairs.png",
        "danger_pairs.svg",
        "danger_surfaces.png",
        "danger_surfaces.svg",
    }
    assert_non_blank_png(out / "danger_pairs.png")
    assert_non_blank_png(out / "danger_surfaces.png")


def test_dangermap_defaults_to_the_run_folder_and_takes_an_agent_folder(run):
    argv = ["dangermap", str(run / "agent"), "--resolution", "8", "--surface-resolution", "6", "--values", "0", "2"]
    assert main(argv + ["--axes", "1", "3", "--vary", "0", "--figures", "surfaces"]) == 0
    assert_non_blank_png(run / "agent" / "figures" / "danger_surfaces.png")
    assert not (run / "agent" / "figures" / "danger_pairs.png").exists()


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--axes", "0", "9"], "axes [0, 9]: dimension 9 is out of range; this env has dimensions 0..3"),
        (["--axes", "2", "2"], "axes [2, 2] names dimension 2 twice"),
        (["--axes", "0"], "axes must be exactly 2 state dimensions, got 1"),
        (["--values", "inf"], "values must be finite numbers"),
        (["--values", *["1"] * 13], "values must be 1 to 12 numbers"),
        (["--vary", "0"], "must not contain the surface axes [0, 2]"),
        (["--slice", "1", "2"], "slice must be 'zero', 'mean' or 4 finite numbers"),
        (["--slice", "middle"], "--slice must be zero, mean or one number per state dimension"),
        (["--resolution", "1"], "resolution must be an integer from 2 to 2000"),
        (["--dims", "0", "5"], "dims [0, 5]: dimension 5 is out of range"),
    ],
)
def test_dangermap_bad_options_are_clear_errors(run, tmp_path, capsys, flags, message):
    assert main(["dangermap", str(run), "--out", str(tmp_path), "--resolution", "4", *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("survive dangermap: error: ")
    assert message in err


def test_dangermap_and_plot_through_the_entry_point(run, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "survive.cli", "dangermap", str(run), "--out", str(tmp_path), "--resolution", "12",
         "--figures", "pairs", "--format", "pdf"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "danger_pairs.pdf").stat().st_size > 1000
    result = subprocess.run(
        [sys.executable, "-m", "survive.cli", "dangermap", str(run), "--axes", "7", "1"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert "survive dangermap: error: axes [7, 1]" in result.stderr


def test_plot_draws_the_training_curves(run, tmp_path, capsys):
    assert main(["plot", str(run)]) == 0
    assert_non_blank_png(run / "training_curves.png")
    assert main(["plot", str(run), str(run), "--out", str(tmp_path / "both.svg"), "--window", "2"]) == 0
    assert (tmp_path / "both.svg").stat().st_size > 1000
    capsys.readouterr()
    assert main(["plot", str(run), "--out", str(tmp_path / "curves.jpg")]) == 2
    assert "--out must end in .png, .svg or .pdf" in capsys.readouterr().err
    assert main(["plot", str(tmp_path)]) == 2
    assert "no training log here" in capsys.readouterr().err


def test_eval_records_a_video(run, tmp_path, capsys):
    pytest.importorskip("pygame")
    video = tmp_path / "episodes.gif"
    assert main(["eval", str(run), "--episodes", "1", "--video", str(video), "--fps", "20"]) == 0
    printed = capsys.readouterr().out
    assert "greedy episodes (1, state passed back" in printed
    assert f"wrote the episodes to {video}" in printed
    from PIL import Image

    with Image.open(video) as gif:
        assert gif.n_frames > 1
        assert gif.info["duration"] == 50
    assert main(["eval", str(run), "--episodes", "1", "--video", str(tmp_path / "episodes.avi")]) == 2
    assert "video must be a .gif or .mp4 file" in capsys.readouterr().err
