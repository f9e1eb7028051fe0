"""Random crowd scenes for the risk estimators' accuracy report, benchmark and tests.

A scene is a fan of K robot rollouts (second-order unicycle with random constant accelerations
from the robot's current speed) and N_o pedestrians ahead of and around the robot, predicted with
constant velocity. Covariances grow like a constant-velocity prediction, s_t = √(s₀² + (q dt)² t)
for step t = 1..T; anisotropic scenes stretch them along each mode's walking direction, multi-modal
scenes turn each mode's velocity (straight, ±30°, stop) with Dirichlet weights.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import List, Optional

import numpy as np


@dataclass
class CrowdScene:
    """``positions`` [K, T, 2]; ``means`` [N_o, N_m, T, 2]; ``covariances`` [N_o, N_m, T, 2, 2];
    ``weights`` [N_o, N_m]; ``radius`` [N_o] combined radius (m); ``dt`` s."""

    positions: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    weights: np.ndarray
    radius: np.ndarray
    dt: float

    @property
    def arrays(self):
        """The five arrays in the order of ``joint_collision_probability``."""
        return self.positions, self.means, self.covariances, self.weights, self.radius


def robot_fan(rng: np.random.Generator, rollouts: int = 400, horizon: int = 20, dt: float = 0.2,
              speed: float = 1.0, max_speed: float = 2.0, max_omega: float = 1.5) -> np.ndarray:
    """K rollouts [K, T, 2] from the origin heading +x: constant random accelerations a ~ U(−1.5, 1.5)
    m/s² and α ~ N(0, 1.2) rad/s², speed clipped to [0, max_speed], yaw rate to ±max_omega; one
    rollout brakes to a stop."""
    accel = rng.uniform(-1.5, 1.5, rollouts)
    alpha = rng.normal(0.0, 1.2, rollouts)
    omega0 = rng.normal(0.0, 0.2)
    accel[0], alpha[0] = -2.0, 0.0
    x = np.zeros(rollouts)
    y = np.zeros(rollouts)
    psi = np.zeros(rollouts)
    v = np.full(rollouts, speed)
    w = np.full(rollouts, omega0)
    out = np.zeros((rollouts, horizon, 2))
    for t in range(horizon):
        v = np.clip(v + accel * dt, 0.0, max_speed)
        w = np.clip(w + alpha * dt, -max_omega, max_omega)
        psi = psi + w * dt
        x = x + v * np.cos(psi) * dt
        y = y + v * np.sin(psi) * dt
        out[:, t, 0], out[:, t, 1] = x, y
    return out


def crowd_scene(rng: np.random.Generator, agents: int = 8, modes: int = 1, anisotropic: bool = False,
                rollouts: int = 400, horizon: int = 20, dt: float = 0.2, radius: float = 0.6,
                noise: float = 0.3) -> CrowdScene:
    """A random scene (see module docstring). ``noise`` is q in s_t = √(s₀² + (q dt)² t), s₀ ~ U(0.02,
    0.1) m per agent; pedestrians start in x ∈ [−2, 10], y ∈ [−4, 4] m, at least 1.5 m from the
    robot, walking at 0.4–1.6 m/s in random directions."""
    positions = robot_fan(rng, rollouts, horizon, dt, speed=rng.uniform(0.3, 1.5))
    start = np.zeros((agents, 2))
    for o in range(agents):  # uniform in the area, at least 1.5 m from the robot
        while True:
            start[o] = rng.uniform([-2.0, -4.0], [10.0, 4.0])
            if np.hypot(*start[o]) >= 1.5:
                break
    heading = rng.uniform(-math.pi, math.pi, agents)
    speed = rng.uniform(0.4, 1.6, agents)
    turns = np.array([0.0, math.radians(30.0), -math.radians(30.0), 0.0])[:modes]
    scales = np.array([1.0, 1.0, 1.0, 0.0])[:modes] if modes > 1 else np.ones(1)
    steps = np.arange(1, horizon + 1) * dt
    s0 = rng.uniform(0.02, 0.1, agents)
    means = np.zeros((agents, modes, horizon, 2))
    covariances = np.zeros((agents, modes, horizon, 2, 2))
    for o in range(agents):
        std = np.sqrt(s0[o] ** 2 + (noise * dt) ** 2 * np.arange(1, horizon + 1))
        for m in range(modes):
            direction = heading[o] + turns[m]
            velocity = speed[o] * scales[m] * np.array([math.cos(direction), math.sin(direction)])
            means[o, m] = start[o] + steps[:, None] * velocity
            if anisotropic:
                stretch = rng.uniform(1.0, 3.0)
                c, s = math.cos(direction), math.sin(direction)
                rot = np.array([[c, -s], [s, c]])
                diag = np.stack([np.diag([(stretch * sd) ** 2, sd**2]) for sd in std])
                covariances[o, m] = rot @ diag @ rot.T
            else:
                covariances[o, m] = std[:, None, None] ** 2 * np.eye(2)
    if modes > 1:
        weights = rng.dirichlet(np.full(modes, 2.0), agents)
    else:
        weights = np.ones((agents, 1))
    return CrowdScene(positions, means, covariances, weights, np.full(agents, radius), dt)


def parse_methods(text: str) -> Optional[List[str]]:
    """Comma-separated estimator names for the risk scripts; None (after saying why on stderr) if any is unknown."""
    from dra_mppi_ros.risk import METHODS

    methods = [m for m in text.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        print("unknown method(s): %s; choose from %s" % (", ".join(unknown), ", ".join(METHODS)), file=sys.stderr)
        return None
    return methods
