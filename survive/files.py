"""Files written whole: a reader, a kill or a full disk never leaves half of one (the run folders' JSON and
logs, a comparison's run files, a fitted value, the benchmarks' results). An agent's save, several files
whole together, is :mod:`survive.serialization`'s."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


def write_whole(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file of this process beside it, moved into place
    (``os.replace``: atomic on one file system). On any error the temporary file is removed and ``path``
    is as it was."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        if isinstance(data, bytes):
            temporary.write_bytes(data)
        else:
            temporary.write_text(data)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            temporary.unlink()
        raise
