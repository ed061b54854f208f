"""The versions a result depends on, recorded beside it (run JSONs, reports, benchmark JSONs)."""

from __future__ import annotations

import platform
from collections.abc import Sequence

RUN_PACKAGES = ("survive", "torch", "numpy", "gymnasium", "stable-baselines3", "sb3-contrib")
"""What a run's numbers depend on."""

REPORT_PACKAGES = ("rliable", "matplotlib", "numpy", "scipy")
"""What a report's statistics and figures depend on."""


def versions(packages: Sequence[str] = RUN_PACKAGES, python: bool = True) -> dict[str, str]:
    """Versions of Python (with ``python``) and of those ``packages`` that are installed here."""
    from importlib import metadata

    found = {"python": platform.python_version()} if python else {}
    for package in packages:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    return found
