"""Forecasts conditioned on the robot's plan: how far each pedestrian is expected to step aside for the robot.

The predictors forecast every pedestrian as if the robot were not there. Pedestrians who see the robot step
aside; a planner that forecasts them walking straight on must leave room for a collision course that will not
happen, and in a crowd that re-converges on it (the circle crossing) it may find no such room and freeze
(Trautman & Krause 2010, "Unfreezing the robot"). With ``agents.reaction.enabled`` DRA-MPPI shifts the forecast
means by the pedestrians' reaction to its nominal plan (the shifted previous plan, the one every sample is drawn
around):

- a deviation ``e_t`` from the forecast, driven by a repulsion from the robot and relaxing back to the forecast's
  velocity (Helbing & Molnár 1995, the circular specification with the usual anisotropy)::

      e'' = g A exp((r - d) / B) w(phi) n  -  e' / tau,    w = lambda + (1 - lambda) (1 + cos phi) / 2

  with ``d`` the pedestrian–robot distance along the forecast plus the deviation, ``n`` the unit vector from the
  robot to the pedestrian, ``r`` the collision distance (both radii), ``phi`` the angle between the pedestrian's
  velocity and the direction to the robot (a robot behind it counts ``lambda``), ``g`` the gain; semi-implicit
  Euler over the planning steps, the same offset added to every mode of the agent (the reaction moves the
  pedestrian, whichever mode it follows), at most ``max_offset``;
- steps ``1 .. from_step`` keep the plain forecast: the near-term constraint (``cost.risk_strict_steps``) does not
  count on anyone stepping aside; only the later steps, where the freeze comes from, do;
- the covariances stay the predictor's (calibrated against the plain forecasts' errors, which include the
  reactions, so no narrower).

Measured (docs/results/sweep.md, round 11): over 160 runs of the 15-human crossing it halves the timeouts and
adds collisions (15 -> 7, 5 -> 8), elsewhere it changes nothing but where the collisions fall, and pedestrians who
ignore the robot collide a little more (oblivious 12: 4 -> 6 of 160); a gain learnt per
pedestrian from its hindcast reactions was built, and did not tell reactive pedestrians from oblivious ones (the
robot's own avoidance correlates with their deviations), so it was removed. Off by default; vanilla MPPI never
uses it (the paper's baseline).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Tuple

import numpy as np
import torch

from dra_mppi_ros.planning.agents import PlanningAgents


def agent_states(means: np.ndarray, weights: np.ndarray, dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """Positions and velocities [N, 2] now, from the aligned means [N, M, T >= 2, 2] at now + t dt, t = 1..T:
    the mixture mean's first two steps extrapolated back one step (exact for constant-velocity modes)."""
    mean = np.einsum("nm,nmtd->ntd", weights, means[:, :, :2])
    velocity = (mean[:, 1] - mean[:, 0]) / dt
    return mean[:, 0] - velocity * dt, velocity


def deviations(start: np.ndarray, velocity: np.ndarray, radii: np.ndarray, robot: np.ndarray, dt: float,
               strength: float, decay: float, anisotropy: float, tau: float, gain: float) -> np.ndarray:
    """The reaction offsets [N, S, 2] at steps 1..S of pedestrians at ``start`` [N, 2] walking at ``velocity``
    [N, 2] (the forecast: ``start + velocity t dt``) to a robot at ``robot`` [S, 2] (at the start of each step),
    with ``gain``; ``radii`` [N] the collision distances (robot + pedestrian radius)."""
    n, steps = start.shape[0], robot.shape[0]
    offset, rate = np.zeros((n, 2)), np.zeros((n, 2))
    out = np.zeros((n, steps, 2))
    speed = np.linalg.norm(velocity, axis=1)
    heading = np.where(speed[:, None] > 1e-6, velocity / np.maximum(speed, 1e-6)[:, None], 0.0)
    for t in range(steps):
        position = start + velocity * (t * dt) + offset  # the state the step starts from
        away = position - robot[t]
        distance = np.maximum(np.linalg.norm(away, axis=1), 1e-6)
        normal = away / distance[:, None]
        cos_phi = -np.sum(heading * normal, axis=1)  # 1: the robot straight ahead
        weight = np.where(speed > 1e-6, anisotropy + (1.0 - anisotropy) * 0.5 * (1.0 + cos_phi), 1.0)
        push = (gain * strength * np.exp((radii - distance) / decay) * weight)[:, None] * normal
        rate = rate + dt * (push - rate / tau)
        offset = offset + dt * rate
        out[:, t] = offset
    return out


class ReactionModel:
    """The pedestrians' reactions to the robot's plan (see the module docstring); ``config``: ``agents.reaction``.
    Stateless: each step's shifts depend on that step's forecast and plan alone."""

    def __init__(self, config: Mapping[str, Any], dt: float) -> None:
        self.config, self.dt = dict(config), float(dt)

    def offsets(self, positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray, robot_xy: np.ndarray,
                plan_xy: np.ndarray) -> np.ndarray:
        """The shifts [N, T, 2] of the forecast means of pedestrians at ``positions`` walking at ``velocities``
        [N, 2] (collision distances ``radii`` [N]) for the robot at ``robot_xy`` [2] now and ``plan_xy`` [T, 2]
        at the steps 1..T: zero for steps 1..from_step, each at most ``max_offset`` long."""
        c = self.config
        plan = np.asarray(plan_xy, dtype=float).reshape(-1, 2)
        robot = np.vstack((np.asarray(robot_xy, dtype=float).reshape(1, 2), plan[:-1]))  # at each step's start
        out = deviations(positions, velocities, radii, robot, self.dt, c["strength"], c["range"], c["anisotropy"],
                         c["relaxation_time"], float(c["gain"]))
        size = np.linalg.norm(out, axis=-1, keepdims=True)
        out = out * np.minimum(1.0, float(c["max_offset"]) / np.maximum(size, 1e-12))
        out[:, :int(c["from_step"])] = 0.0
        return out

    def condition(self, agents: PlanningAgents, robot_xy: np.ndarray, plan_xy: np.ndarray) -> PlanningAgents:
        """``agents`` with their means moved by the reactions to ``plan_xy`` [T, 2] (the robot's nominal
        positions at now + t dt, t = 1..T; ``robot_xy`` [2] the robot now)."""
        if agents.num_agents == 0 or agents.means.shape[2] < 2 or float(self.config["gain"]) <= 0.0:
            return agents
        means = agents.means.detach().cpu().numpy().astype(float)
        weights = agents.weights.detach().cpu().numpy().astype(float)
        radii = agents.radii.detach().cpu().numpy().astype(float)
        positions, velocities = agent_states(means, weights, self.dt)
        shift = self.offsets(positions, velocities, radii, robot_xy, plan_xy)
        shifted = agents.means + torch.as_tensor(shift[:, None], dtype=agents.means.dtype, device=agents.means.device)
        return dataclasses.replace(agents, means=shifted)
