"""numba compilation shared by the compiled kernels (risk, dynamics, evaluation): one rule for the cache.

Each kernel module keeps its own pure-Python/numpy or torch fallback and decides when to use it; this module
only says how a kernel is compiled: with numba's on-disk cache (``cache=True``: a later process loads it
instead of compiling), or in memory where numba cannot place a cache (a read-only install raises
``RuntimeError`` / ``OSError``), and warmed up on tiny inputs so that the first real call pays no compilation.
"""

from __future__ import annotations

from typing import Callable, TypeVar

K = TypeVar("K")


def compile_cached(jit: Callable[[bool], K], warm_up: Callable[[K], None]) -> K:
    """``jit(True)`` (cached on disk) warmed up by ``warm_up``; ``jit(False)`` (in memory) where no cache can be
    written. Other numba errors propagate: the caller falls back to its uncompiled path."""
    try:
        kernel = jit(True)
        warm_up(kernel)
    except (RuntimeError, OSError):
        kernel = jit(False)
        warm_up(kernel)
    return kernel
