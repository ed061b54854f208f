"""What a result records of the code that made it (survive.compare.versions)."""

import shutil
import subprocess
from pathlib import Path

import pytest

import survive
from survive.compare.versions import source_commit, versions

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def _git(folder, *args):
    return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True, check=True).stdout.strip()


def _checkout(tmp_path):
    """A git checkout holding a ``survive`` folder at its top, with one commit."""
    package = tmp_path / "repo" / "survive"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("x = 1\n")
    _git(package.parent, "init", "-q")
    _git(package.parent, "-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    _git(package.parent, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    return package


@needs_git
def test_a_checkouts_commit_is_recorded_and_marked_dirty_once_its_tracked_files_change(tmp_path):
    package = _checkout(tmp_path)
    head = _git(package.parent, "rev-parse", "HEAD")
    assert source_commit.__wrapped__(package) == head
    (package / "__init__.py").write_text("x = 2\n")
    assert source_commit.__wrapped__(package) == head + "+dirty"
    (package / "new.py").write_text("")  # an untracked file is not a change of the code that ran
    _git(package.parent, "checkout", "-q", "--", ".")
    assert source_commit.__wrapped__(package) == head


@needs_git
def test_a_package_inside_another_checkout_that_is_not_its_top_records_no_commit(tmp_path):
    package = _checkout(tmp_path)
    installed = package.parent / ".venv" / "site-packages" / "survive"  # a wheel in a venv inside the checkout
    installed.mkdir(parents=True)
    assert source_commit.__wrapped__(installed) is None
    assert source_commit.__wrapped__(tmp_path) is None  # no checkout at all


def test_versions_name_the_commit_only_where_there_is_one(monkeypatch):
    import survive.compare.versions as module

    monkeypatch.setattr(module, "source_commit", lambda: "abc+dirty")
    assert versions()["survive commit"] == "abc+dirty"
    monkeypatch.setattr(module, "source_commit", lambda: None)
    assert "survive commit" not in versions()
    assert "survive commit" not in versions(("numpy",))  # asked for other packages only


@needs_git
def test_this_checkouts_own_commit_is_its_head():
    top = Path(survive.__file__).resolve().parents[1]
    if not (top / ".git").exists():
        pytest.skip("survive is not run from a git checkout here")
    assert source_commit().split("+")[0] == _git(top, "rev-parse", "HEAD")
