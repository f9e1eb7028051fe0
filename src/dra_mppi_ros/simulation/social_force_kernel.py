"""Compiled (numba) velocity update of the unimodal crowd: :meth:`.crowd.Crowd._social_force_update` in one loop.

The numpy path (:mod:`.social_force`: ``desired_forces``, ``social_forces``, ``wall_forces``, ``cap_speed``) runs
~40 array operations on [N, N + 1] arrays per simulator step; at 20 Hz with 12-20 pedestrians that was 8-11 % of a
headless run (0.29 s of a 3.5 s run of ``stress_dense_20``), almost all of it per-operation overhead. This kernel
evaluates the same terms, in the same order, for each pedestrian ``i`` and each other agent ``j`` (the pedestrians,
then the robot): the desired force, the pedsim social force of every active pair (within ``neighbor_range``, not the
agent itself, not at the same position), the nearest wall's force and the speed cap, in float64.

It is the same model as the numpy functions, which stay the reference and the fallback (no numba, or a compilation
failure, or ``Crowd.compiled = False``): ``test_social_force`` checks both agree to 1e-12 over random crowds with and
without the robot, its force factor 0, 0.5 and 1, a distance scale and walls. Here they agree bit for bit: the bags
of five runs (all four planners, corridor, dense and open-space scenarios) are byte-identical with either path; a
compiler or libm that rounds differently may change the last bits, as with the other compiled kernels
(:mod:`dra_mppi_ros.jit`).
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable, Dict, Optional

import numpy as np

from dra_mppi_ros.jit import compile_cached, optional_kernel

LOGGER = logging.getLogger(__name__)
_STATE: Dict[str, Any] = {}


def _update(positions, velocities, goals, speeds, robot, robot_scale, robot_weight, relaxation_time, desired_factor,
            social_factor, lambda_importance, gamma, n_angle, n_prime, neighbor_range, walls, y_min, y_max, radius,
            obstacle_factor, obstacle_sigma, max_speed_factor, dt, out):  # pragma: no cover - compiled
    """The new velocities ``out`` [N, 2] of pedestrians at ``positions``, ``velocities``, ``goals`` [N, 2] with
    preferred ``speeds`` [N]. ``robot`` [4] (x, y, vx, vy) is one more other agent when ``robot_weight > 0``
    (its distance divided by ``robot_scale``, its force times ``robot_weight``); ``walls``: the corridor's two
    walls ``y_min`` / ``y_max`` act (``radius`` the pedestrians'). Parameters as
    :class:`~.social_force.SocialForceParameters`; ``n_angle`` is its ``n``."""
    count = positions.shape[0]
    others = count + 1 if robot_weight > 0.0 else count
    for i in range(count):
        pix, piy = positions[i, 0], positions[i, 1]
        vix, viy = velocities[i, 0], velocities[i, 1]
        # desired force (v0 e - v) / tau; no direction on the goal
        gx, gy = goals[i, 0] - pix, goals[i, 1] - piy
        dist_goal = math.sqrt(gx * gx + gy * gy)
        ex_goal, ey_goal = (gx / dist_goal, gy / dist_goal) if dist_goal > 1e-9 else (0.0, 0.0)
        ax = desired_factor * ((speeds[i] * ex_goal - vix) / relaxation_time)
        ay = desired_factor * ((speeds[i] * ey_goal - viy) / relaxation_time)
        if social_factor > 0.0:
            sx, sy = 0.0, 0.0
            for j in range(others):
                if j == i:
                    continue
                if j < count:
                    ojx, ojy, vjx, vjy, scale, weight = (positions[j, 0], positions[j, 1], velocities[j, 0],
                                                         velocities[j, 1], 1.0, 1.0)
                else:
                    ojx, ojy, vjx, vjy, scale, weight = robot[0], robot[1], robot[2], robot[3], robot_scale, \
                        robot_weight
                dx, dy = ojx - pix, ojy - piy
                raw = math.sqrt(dx * dx + dy * dy)
                if not (raw > 1e-9 and raw <= neighbor_range):
                    continue
                dx, dy = dx / scale, dy / scale
                dist = raw / scale
                ex, ey = dx / dist, dy / dist
                tx = lambda_importance * (vix - vjx) + ex
                ty = lambda_importance * (viy - vjy) + ey
                t_len = math.sqrt(tx * tx + ty * ty)
                if not t_len > 1e-9:
                    t_len = 1e-9
                hx, hy = tx / t_len, ty / t_len
                theta = math.atan2(hx * ey - hy * ex, hx * ex + hy * ey)
                b = gamma * t_len
                base = -dist / b
                velocity_amount = -math.exp(base - (n_prime * b * theta) ** 2)
                angle_amount = -(1.0 if theta >= 0.0 else -1.0) * math.exp(base - (n_angle * b * theta) ** 2)
                sx += weight * (velocity_amount * hx + angle_amount * -hy)
                sy += weight * (velocity_amount * hy + angle_amount * hx)
            ax += social_factor * sx
            ay += social_factor * sy
        if walls and obstacle_factor > 0.0:
            to_lower, to_upper = piy - y_min, y_max - piy
            lower = to_lower <= to_upper
            amount = math.exp(-((to_lower if lower else to_upper) - radius) / obstacle_sigma)
            ay += obstacle_factor * (amount if lower else -amount)
        nvx, nvy = vix + ax * dt, viy + ay * dt
        speed = math.sqrt(nvx * nvx + nvy * nvy)
        cap = max_speed_factor * speeds[i]
        factor = cap / max(speed, 1e-12) if speed > cap else 1.0
        out[i, 0], out[i, 1] = nvx * factor, nvy * factor


def compiled_update() -> Optional[Callable[..., None]]:
    """The jitted :func:`_update` (compiled once per process, cached on disk), or None without numba."""
    def load() -> Callable[..., None]:
        import numba

        return compile_cached(lambda cache: numba.njit(cache=cache, nogil=True)(_update), _warm_up)
    return optional_kernel(_STATE, load, "social force", "numpy", LOGGER)


def _warm_up(kernel: Callable[..., None]) -> None:
    z2, z1 = np.zeros((1, 2)), np.zeros(1)
    kernel(z2, z2, z2, z1, np.zeros(4), 1.0, 1.0, 0.5, 1.0, 5.0, 2.0, 0.35, 2.0, 3.0, 10.0, True, -3.0, 3.0, 0.3,
           10.0, 0.2, 1.3, 0.05, np.zeros((1, 2)))
