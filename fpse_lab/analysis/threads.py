"""BLAS threads for the small matrices of identification.

The matrices here are small (a few hundred rows): a threaded BLAS spends more time waking and
synchronising its threads than computing, and on a machine whose cores are busy with other
jobs its threads wait for each other (measured: a 267 x 267 ``eigh`` 3 ms alone, 166 ms with
both of two cores busy). ``small_blas()`` limits BLAS to one thread for the duration of a
``with`` block (threadpoolctl), and leaves the caller's setting as it was afterwards.
"""

from __future__ import annotations

import contextlib
from typing import Iterator


@contextlib.contextmanager
def small_blas(threads: int = 1) -> Iterator[None]:
    """Limit BLAS (OpenBLAS, MKL, BLIS) to ``threads`` threads inside the block."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency; without it, run as is
        yield
        return
    with threadpool_limits(limits=threads, user_api="blas"):
        yield
