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
def _blas() -> list[Any]:
    """threadpoolctl's controllers of the BLAS libraries loaded now (NumPy's OpenBLAS, and SciPy's, which
    numba loads when it first compiles), found once."""
    from threadpoolctl import ThreadpoolController

    # numba's first compilation imports SciPy's linear algebra, which loads SciPy's OpenBLAS: load it
    # before the search, or it would keep its own thread count
    with contextlib.suppress(ImportError):
        import scipy.linalg  # noqa: F401

    return list(ThreadpoolController().select(user_api="blas").lib_controllers)


@contextlib.contextmanager
def limit_blas(threads: int | None) -> Iterator[None]:
    """NumPy's BLAS on at most ``threads`` threads inside the block (None: unchanged). Each library's
    count is read and set directly (about 6 µs; threadpoolctl's ``limit`` took 23 µs, a tenth of a
    decision once planning was compiled)."""
    if threads is None:
        yield
        return
    lowered = []  # (library, its count before), put back even if a later one fails to be set
    try:
        for library in _blas():
            count = library.num_threads
            if count > threads:
                library.set_num_threads(threads)
                lowered.append((library, count))
        yield
    finally:
        for library, count in lowered:
            library.set_num_threads(count)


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
