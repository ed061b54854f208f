"""The installed version of survive, read from the package's metadata (pyproject.toml is where it is written)."""

from __future__ import annotations

from importlib import metadata


def installed_version() -> str:
    """survive's version as installed; "0+unknown" when imported from a source tree that was never installed."""
    try:
        return metadata.version("survive")
    except metadata.PackageNotFoundError:
        return "0+unknown"
