"""The versions a result depends on, recorded beside it (run JSONs, reports, benchmark JSONs)."""

from __future__ import annotations

import functools
import platform
import subprocess
from collections.abc import Sequence
from pathlib import Path

RUN_PACKAGES = ("survive", "torch", "numpy", "gymnasium", "stable-baselines3", "sb3-contrib")
"""What a run's numbers depend on."""

REPORT_PACKAGES = ("rliable", "matplotlib", "numpy", "scipy")
"""What a report's statistics and figures depend on."""


def versions(packages: Sequence[str] = RUN_PACKAGES, python: bool = True) -> dict[str, str]:
    """Versions of Python (with ``python``) and of those ``packages`` that are installed here, and, where
    survive runs from a git checkout, its commit (``survive commit``): between releases the version says
    nothing of which code made a result."""
    from importlib import metadata

    found = {"python": platform.python_version()} if python else {}
    for package in packages:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
        if package == "survive" and (commit := source_commit()) is not None:
            found["survive commit"] = commit
    return found


SURVIVE_FOLDER = Path(__file__).resolve().parents[1]
"""The folder of the survive package that is running."""


@functools.cache
def source_commit(package: Path = SURVIVE_FOLDER) -> str | None:
    """The commit of the git checkout whose top folder holds ``package`` (survive's own folder by default),
    with '+dirty' where its tracked files differ from it; None where survive is not run from one (an
    installed wheel, even one inside some other checkout's folder) or git is missing."""

    def git(*args: str) -> str:
        # no optional locks: a status refreshes the index under index.lock, which a commit running then needs
        command = ["git", "--no-optional-locks", "-C", str(package), *args]
        done = subprocess.run(command, capture_output=True, text=True, timeout=10)
        if done.returncode:
            raise OSError(done.stderr)
        return done.stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() != package.resolve().parent:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return git("rev-parse", "HEAD") + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None
