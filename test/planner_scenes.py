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


# -- the behaviours every planner must show (the same assertions for MPPI, SH-MPC and the Frenet planner) --------
def head_on_pedestrian_is_avoided(planner):
    """A pedestrian walking at 1.3 m/s straight at the robot (at 2 m/s): passed with clearance, CP below sigma."""
    log = closed_loop(planner, 40, pedestrians=[[15.0, 0.1]], velocities=[[-1.3, 0.0]], v0=2.0)
    assert log["min_distance"] > COMBINED_RADIUS + 0.2
    assert max(log["cp_first"]) <= SIGMA
    assert log["states"][-1, 0] > 15.0
    return log


def boxed_in_it_brakes(planner):
    """A line of pedestrians across the corridor 6 m ahead: the robot stops short of it, below sigma."""
    ys = np.arange(-2.7, 2.8, 0.6)
    wall = np.stack([np.full(len(ys), 6.0), ys], axis=1)
    log = closed_loop(planner, 40, pedestrians=wall, v0=2.0)
    assert log["states"][-1, 3] < 0.25
    assert np.abs(log["states"][-5:, 3]).max() < 0.3
    assert log["min_distance"] > COMBINED_RADIUS + 0.3
    assert log["states"][:, 0].max() < 6.0 - COMBINED_RADIUS
    assert max(log["cp_first"]) <= SIGMA
    return log
