"""Stopping a command on Ctrl-C or SIGTERM, and the few steps no signal may cut short.

SIGTERM is what ``timeout``, Slurm and ``docker stop`` send; inside :func:`stop_on_signals` it raises
:class:`Terminated`, a ``KeyboardInterrupt``, so that one ``except KeyboardInterrupt`` stops a command
on either signal and says which. Inside :func:`deferred_signals` (writing a saved agent) both wait until
the block is done, then are raised as if they had come then.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""The shell's exit codes for a process stopped by each signal (128 + its number)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C's KeyboardInterrupt is."""


def stopped_by(stop: KeyboardInterrupt) -> tuple[str, int]:
    """What stopped a command, in a word, and its exit code: ("terminated", 143) or ("interrupted", 130)."""
    if isinstance(stop, Terminated):
        return "terminated", EXIT_CODES[signal.SIGTERM]
    return "interrupted", EXIT_CODES[signal.SIGINT]


def stop_within(error: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM that ``error`` was raised from, if any: a library that runs Python code inside
    its own machinery can turn the signal's exception into an error of its own (numba loading a cached
    kernel on its first call raises a SystemError whose cause is ours), and a stop must stay a stop."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated()


@contextmanager
def ctrl_c_raises() -> Iterator[None]:
    """Inside, Ctrl-C raises KeyboardInterrupt even where the process inherited SIGINT ignored (a shell's
    background job, a test runner's worker) or a library replaced its handler; the handler before is put
    back after."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread may set handlers
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Inside, SIGTERM raises :class:`Terminated` and Ctrl-C a KeyboardInterrupt (:func:`ctrl_c_raises`),
    even where a library loaded before (or a test runner) replaced their handlers; the handlers before are
    put back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous_term = signal.signal(signal.SIGTERM, _terminate)
    try:
        with ctrl_c_raises():
            yield
    finally:
        signal.signal(signal.SIGTERM, previous_term)


@contextmanager
def deferred_signals() -> Iterator[None]:
    """Inside, Ctrl-C and SIGTERM wait: the block (writing a file that must be whole) runs to its end, then
    the first of them to have come is raised again, to the handlers there were before."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {signum: signal.signal(signum, lambda signum, frame: caught.append(signum)) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if caught:
            signal.raise_signal(caught[0])
