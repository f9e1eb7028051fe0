"""Compiled (numba) CPU rollout of :meth:`.unicycle.UnicycleModel.rollout_components` for initial states inside
the velocity bounds: one loop over the K samples and T steps instead of ~60 torch operations (each a few µs on
[K, T] tensors: ~0.5 ms per rollout at K = 400, ~0.35 ms for the single plan rollout).

Same model and order of operations as the torch path — accelerations clipped, ``(v, omega)`` clamped to their
bounds after each increment (exact when the start is inside them, see ``rollout_components``), heading by the
trapezoid rule, position by the mid-point heading — in float64, stored in the controls' dtype; it agrees with
the torch path to float32 rounding (``test_dynamics``). :func:`compiled_rollout` returns None when numba is
not importable or cannot compile here (the torch path runs).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Optional

import numpy as np

from dra_mppi_ros.jit import compile_cached

_STATE: Dict[str, Any] = {}


def _rollout(x0, y0, psi0, v0, w0, controls, dt, a_min, a_max, alpha_max, v_min, v_max, omega_max,
             x, y, psi, v, w, applied):  # pragma: no cover - compiled
    """Per sample k from (``x0[k]`` … ``w0[k]``) under ``controls`` [K, T, 2]: the states ``x, y, psi, v, w``
    [K, T+1] (column 0 the start) and the realised accelerations ``applied`` [K, T, 2]."""
    k_total, steps = controls.shape[0], controls.shape[1]
    for k in range(k_total):
        xk, yk, pk, vk, wk = float(x0[k]), float(y0[k]), float(psi0[k]), float(v0[k]), float(w0[k])
        x[k, 0], y[k, 0], psi[k, 0], v[k, 0], w[k, 0] = xk, yk, pk, vk, wk
        for t in range(steps):
            a = float(controls[k, t, 0])
            a = a_min if a < a_min else (a_max if a > a_max else a)
            alpha = float(controls[k, t, 1])
            alpha = -alpha_max if alpha < -alpha_max else (alpha_max if alpha > alpha_max else alpha)
            v_next = vk + a * dt
            v_next = v_min if v_next < v_min else (v_max if v_next > v_max else v_next)
            w_next = wk + alpha * dt
            w_next = -omega_max if w_next < -omega_max else (omega_max if w_next > omega_max else w_next)
            p_next = pk + 0.5 * (wk + w_next) * dt
            mid = 0.5 * (pk + p_next)
            dist = 0.5 * (vk + v_next) * dt
            xk += dist * math.cos(mid)
            yk += dist * math.sin(mid)
            applied[k, t, 0] = (v_next - vk) / dt
            applied[k, t, 1] = (w_next - wk) / dt
            vk, wk, pk = v_next, w_next, p_next
            x[k, t + 1], y[k, t + 1], psi[k, t + 1], v[k, t + 1], w[k, t + 1] = xk, yk, pk, vk, wk


def compiled_rollout() -> Optional[Callable[..., None]]:
    """The jitted :func:`_rollout` (compiled once per process, cached on disk), or None without numba."""
    if "kernel" not in _STATE:
        try:
            import numba

            _STATE["kernel"] = compile_cached(lambda cache: numba.njit(cache=cache, nogil=True)(_rollout), _warm_up)
        except Exception:  # ImportError, or any numba compilation failure: the torch path runs
            _STATE["kernel"] = None
    return _STATE["kernel"]


def _warm_up(kernel: Callable[..., None]) -> None:
    """Compile for the planner's dtypes (float32 and float64 controls and outputs)."""
    for dtype in (np.float32, np.float64):
        start = np.zeros(1, dtype=dtype)
        out = [np.zeros((1, 3), dtype=dtype) for _ in range(5)]
        kernel(start, start, start, start, start, np.zeros((1, 2, 2), dtype=dtype), 0.2, -3.0, 3.0, 4.0, 0.0, 2.5,
               2.0, *out, np.zeros((1, 2, 2), dtype=dtype))
