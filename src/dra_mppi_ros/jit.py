"""numba compilation shared by the compiled kernels (risk, dynamics, evaluation): one rule for the cache.

Each kernel module keeps its own pure-Python/numpy or torch fallback and decides when to use it; this module
only says how a kernel is compiled: with numba's on-disk cache (``cache=True``: a later process loads it
instead of compiling), or in memory where numba cannot place a cache (a read-only install raises
``RuntimeError`` / ``OSError``), and warmed up on tiny inputs so that the first real call pays no compilation.
"""

from __future__ import annotations

import logging
from typing import Any, Callable, Dict, Optional, TypeVar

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


def optional_kernel(state: Dict[str, Any], load: Callable[[], K], label: str, fallback: str,
                    log: logging.Logger) -> Optional[K]:
    """``load()`` once per process, kept in ``state["kernel"]``; None when numba is not importable or cannot
    compile here (the reason logged once at debug level, and the caller runs its ``fallback`` path)."""
    if "kernel" not in state:
        try:
            state["kernel"] = load()
        except Exception as error:  # ImportError, or any numba compilation failure
            log.debug("%s: numba kernel unavailable (%s: %s); using the %s path", label, type(error).__name__,
                      error, fallback)
            state["kernel"] = None
    return state["kernel"]
