"""tools/: the test tooling's own logic (mutation testing's bookkeeping), checked without running it."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def load(name):
    spec = importlib.util.spec_from_file_location(f"tool_{name}", ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_mutation_map_names_modules_and_tests_that_exist_and_its_judged_equivalents_are_found():
    mutation = load("mutation")
    for module, tests in mutation.MODULES.items():
        assert (ROOT / "survive" / Path(*module.split("."))).with_suffix(".py").is_file(), module
        assert tests, module
        assert all((ROOT / test).is_file() for test in tests), module
    assert {"shield", "models.world", "policy"} <= set(mutation.MODULES)  # the modules of this round have scores
    assert mutation.EQUIVALENT.is_file()
    assert mutation.RESULTS.is_file()
    assert set(json.loads(mutation.EQUIVALENT.read_text())) <= set(mutation.MODULES)
    assert mutation._judged_equivalent("agent")  # read from the committed file


def _diff(before, after):
    return f"--- a/m.py\n+++ b/m.py\n@@ -1 +1 @@\n-{before}\n+{after}\n"


@pytest.mark.parametrize(
    "before, after, equivalent",
    [
        ("    log_dir: str | Path | None = None,", "    log_dir: str * Path | None = None,", True),
        ("    log_dir: str | Path | None = None,", "    log_dir: str | Path - None = None,", True),
        ("def _seed(seed: int, n: int) -> int | None:", "def _seed(seed: int, n: int) -> int ^ None:", True),
        ("    self, states: np.ndarray, rng: Random | None", "    self, states: np.ndarray, rng: Random - None", True),
        ("    def save(self, path: str | Path) -> Path:", "    def save(self, path: str << Path) -> Path:", True),
        ("    value: float | None = None", "    value: float & None = None", True),
        ("    self.x: dict[str, float | None] = {}", "    self.x: dict[str, float % None] = {}", True),
        ("    x = a | b", "    x = a & b", False),  # code, not an annotation
        ("    flags: int = A | B,", "    flags: int = A & B,", False),  # a default value is evaluated
        ("    return mask | other", "    return mask ^ other", False),
        ("    env: gym.Env | None = None,", "    env: gym.Env | None = 1,", False),  # not the "|"
    ],
)  # fmt: skip
def test_mutation_scores_count_only_annotation_changes_as_equivalent(before, after, equivalent):
    mutation = load("mutation")
    assert mutation.annotation_only(_diff(before, after)) is equivalent


def test_mutation_score_has_a_wilson_interval_and_hand_judged_equivalents_need_a_reason(tmp_path, monkeypatch):
    mutation = load("mutation")
    assert mutation._score(0, 0) == (None, None, None)
    score, low, high = mutation._score(90, 100)
    assert score == 0.9
    assert low == pytest.approx(0.826, abs=1e-3)
    assert high == pytest.approx(0.945, abs=1e-3)
    assert mutation._score(10, 10)[1:] == (pytest.approx(0.722, abs=1e-3), 1.0)
    judged = tmp_path / "equivalent.json"
    judged.write_text(json.dumps({"agent": [{"before": "a <= 1", "after": "a == 1", "why": "a >= 1 always"}]}))
    monkeypatch.setattr(mutation, "EQUIVALENT", judged)
    assert mutation._judged_equivalent("agent") == {("a <= 1", "a == 1"): "a >= 1 always"}
    assert mutation._judged_equivalent("planning") == {}
    assert mutation.changed_lines(_diff("  a <= 1", "  a == 1")) == ("a <= 1", "a == 1")
