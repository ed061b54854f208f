"""How many threads Survive's arithmetic may use: PyTorch's and NumPy's BLAS, limited while it works.

Survive's networks are tiny (a batch of a few hundred rows through 64 units): a second thread only adds
synchronization, and when anything else runs on the machine the libraries' default thread counts make
training and planning several times slower (benchmarks/README.md has the measurements). ``learn``
limits both, ``predict`` and ``danger`` limit the BLAS, and each puts the previous settings back
afterwards, so the rest of a program keeps its own.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from functools import cache
from typing import Any

import torch

DEFAULT_THREADS = 1
"""Threads Survive's arithmetic may use, unless an agent is given ``torch_threads``."""


@cache
def _blas() -> Any:
    """threadpoolctl's controller of the BLAS libraries loaded now (NumPy's OpenBLAS, and SciPy's, which
    numba loads when it first compiles), found once."""
    from threadpoolctl import ThreadpoolController

    # numba's first compilation imports SciPy's linear algebra, which loads SciPy's OpenBLAS: load it
    # before the search, or it would keep its own thread count
    with contextlib.suppress(ImportError):
        import scipy.linalg  # noqa: F401

    return ThreadpoolController()


@contextlib.contextmanager
def limit_blas(threads: int | None) -> Iterator[None]:
    """NumPy's BLAS on at most ``threads`` threads inside the block (None: unchanged). About 8 µs."""
    if threads is None:
        yield
        return
    with _blas().limit(limits=threads, user_api="blas"):
        yield


@contextlib.contextmanager
def limit_threads(threads: int | None) -> Iterator[None]:
    """PyTorch and NumPy's BLAS on at most ``threads`` threads inside the block (None: unchanged)."""
    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        with limit_blas(threads):
            yield
    finally:
        torch.set_num_threads(before)
