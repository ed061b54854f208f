"""What installing survive reads: pyproject.toml's project table and extras, as the docs describe them."""

import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pyproject():
    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_setuptools_reads_the_project_table_without_a_warning():
    pytest.importorskip("setuptools")
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "project.license as a TOML table is deprecated" among them
        apply_configuration(Distribution(), ROOT / "pyproject.toml")
    assert pyproject()["project"]["license"] == "MIT"


def test_the_box2d_envs_the_docs_name_have_an_extra_that_installs_them():
    extras = pyproject()["project"]["optional-dependencies"]
    assert any(requirement.startswith("gymnasium[box2d]") for requirement in extras["box2d"])
    for page in ("README.md", "docs/library.md"):
        text = (ROOT / page).read_text()
        assert "LunarLander" in text, page
        assert "the `box2d` extra" in text, page
        made = [line for line in text.splitlines() if '("LunarLander' in line]  # where an example makes one
        assert all("`box2d` extra" in line for line in made), made
