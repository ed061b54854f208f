"""Getting matplotlib, and writing figures to files: the two steps every figure of survive shares."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

FORMATS = ("png", "svg", "pdf")
"""File formats a figure can be written in."""

SVG_SALT = "survive"
"""Seeds the ids matplotlib gives an SVG's paths (random otherwise), so that a figure drawn twice is the same file."""
UNDATED = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}
"""``savefig`` metadata by format: no date of writing (SVG's dc:date, PDF's CreationDate)."""


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (files only, never a window); a clear error without it."""
    try:
        import matplotlib
    except ImportError as error:
        raise ValueError("plotting needs matplotlib: pip install 'survive[plots]'") from error
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, out_dir: Path, stem: str, formats: Sequence[str] = ("png",), dpi: int = 130) -> list[Path]:
    """Write ``fig`` as ``out_dir/stem.<format>`` for each format (png, svg, pdf) and close it."""
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        if fmt not in FORMATS:
            raise ValueError(f"figure format must be png, svg or pdf, got {fmt!r}")
        path = out_dir / f"{stem}.{fmt}"
        write_figure(fig, path, dpi)
        paths.append(path)
    plt.close(fig)
    return paths


def write_figure(fig: Any, path: Path, dpi: int = 130) -> None:
    """``fig.savefig(path, dpi=dpi)``, into a file that depends on the figure alone (no date, no random
    ids: the figure drawn twice is the same file, byte for byte); the format is the path's suffix."""
    import matplotlib

    with matplotlib.rc_context({"svg.hashsalt": SVG_SALT}):
        fig.savefig(path, dpi=dpi, metadata=UNDATED.get(path.suffix.lstrip(".").lower(), {}))
