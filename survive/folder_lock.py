"""One writer per folder: an exclusive lock held while a run trains into a folder or an agent is saved there.

Two ``survive train --resume`` on one run folder, or two processes saving one agent, would each overwrite
the other's work (and the log would hold both runs' rows). :class:`FolderLock` takes an advisory lock on
``<folder>/.lock`` (``fcntl.flock``: released by the kernel when the process ends, kill -9 included, so a
dead writer never leaves a folder locked) and writes its PID there, so a second writer is refused with an
error that names the holder; the file is removed when the lock is released. Readers take no lock: a
save is whole or absent (:mod:`survive.serialization`).
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

try:
    import fcntl
except ImportError:  # Windows: no advisory locks here; one writer per folder is then the user's to keep
    fcntl = None  # type: ignore[assignment]

LOCK_FILE = ".lock"


class FolderBusyError(RuntimeError):
    """Another process is writing into the folder."""


class FolderLock:
    """``with FolderLock(folder):`` this process alone writes into ``folder`` (created if needed); a second
    process (or a second lock in this one) gets a :class:`FolderBusyError` naming the holder's PID."""

    def __init__(self, folder: Path, what: str = "writing") -> None:
        self.folder, self.what = Path(folder), what
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / LOCK_FILE
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            if fcntl is None:
                break
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise FolderBusyError(
                    f"{self.folder} is being written by another process (PID {holder}); wait for it to end, "
                    f"or use another folder (this process was {self.what})"
                ) from None
            try:  # the holder before may have removed the file while this one waited for its lock: open again
                if os.fstat(fd).st_ino == os.stat(path).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        if self._fd is not None:
            # removed while still held, so that a folder written whole has no lock file left in it (a kill
            # leaves one, holding no lock: the next writer takes it and removes it)
            (self.folder / LOCK_FILE).unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None
