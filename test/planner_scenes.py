"""Closed-loop scenes shared by the planner tests (MPPI, SH-MPC, Frenet): a corridor y in [-3, 3] along x,
pedestrians predicted with constant velocity and the paper's noise model Sigma_t = (0.05^2 + t (0.3 dt)^2) I,
the unicycle itself as the plant at 20 Hz."""

from __future__ import annotations

import numpy as np

from dra_mppi_ros.planning import make_planner, merge_config
from dra_mppi_ros.types import MixturePrediction

T, DT, SIGMA = 20, 0.2, 0.05
COMBINED_RADIUS = 0.6  # robot 0.3 + pedestrian 0.3


def corridor_planner(**overrides):
    base = {
        "device": "cpu",
        "reference": {"path": [[0.0, 0.0], [80.0, 0.0]]},
        "boundary": {"y_min": -3.0, "y_max": 3.0},
    }
    return make_planner(merge_config(base, overrides))


def cv_prediction(now, positions, velocities, noise=0.3, radius=0.3) -> MixturePrediction:
    positions = np.asarray(positions, float).reshape(-1, 2)
    velocities = np.asarray(velocities, float).reshape(-1, 2)
    n = len(positions)
    t = DT * np.arange(1, T + 1)
    means = positions[:, None, None, :] + velocities[:, None, None, :] * t[None, None, :, None]
    var = 0.05**2 + (noise * DT) ** 2 * np.arange(1, T + 1)
    cov = np.broadcast_to(var[None, None, :, None, None] * np.eye(2), (n, 1, T, 2, 2)).copy()
    return MixturePrediction(np.arange(n), np.full(n, radius), means, cov, np.ones((n, 1)), DT, stamp=now)


def closed_loop(planner, steps, pedestrians=(), velocities=None, v0=0.0):
    """Run ``steps`` control periods; pedestrians move at constant velocity. Returns a log dict."""
    state = np.array([0.0, 0.0, 0.0, v0, 0.0])
    peds = np.asarray(pedestrians, float).reshape(-1, 2)
    vels = np.zeros_like(peds) if velocities is None else np.asarray(velocities, float).reshape(-1, 2)
    log = {"states": [], "cp_first": [], "results": [], "min_distance": np.inf}
    for i in range(steps):
        now = i * DT
        prediction = cv_prediction(now, peds, vels) if len(peds) else None
        result = planner.plan(state, prediction, now)
        assert np.all(np.isfinite(result.command))
        log["results"].append(result)
        log["cp_first"].append(result.diagnostics.cp_first)
        for _ in range(4):
            state = planner.model.track_velocity_command(state, result.command[0], result.command[1], DT / 4)
            peds = peds + vels * DT / 4
            if len(peds):
                log["min_distance"] = min(log["min_distance"], float(np.linalg.norm(peds - state[:2], axis=1).min()))
        log["states"].append(state.copy())
    log["states"] = np.array(log["states"])
    return log
