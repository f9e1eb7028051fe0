"""Social force model (Helbing & Molnár 1995) with libpedsim's force terms, vectorised over agents.

Each pedestrian ``i`` (position ``p_i``, velocity ``v_i``, preferred speed ``v0_i``, goal ``g_i``)
feels, in m/s² (unit mass):

- desired force ``(v0_i e_i - v_i) / tau`` with ``e_i = (g_i - p_i) / |g_i - p_i|`` (pedsim
  ``Twaypoint::getForce``);
- social force from each other agent ``j`` within ``neighbor_range`` (pedsim ``Tagent::socialForce``,
  after Moussaïd et al. 2009): with ``d = p_j - p_i`` (divided by ``robot_distance_scale`` when ``j``
  is the robot), ``e = d / |d|``, interaction vector ``t = lambda (v_i - v_j) + e``, ``B = gamma |t|``,
  ``theta`` the signed angle from ``t`` to ``e``::

      f_ij = -exp(-|d|/B - (n' B theta)^2) t/|t|  -  sign(theta) exp(-|d|/B - (n B theta)^2) left(t/|t|)

  (``left`` rotates by +90°; ``sign(0) = +1``, so an exactly head-on pair still sidesteps);
- the robot is one more other agent, its force weighted by ``robot_force_factor`` (0: pedestrians
  ignore the robot);
- wall force from the nearest corridor wall (pedsim ``Tagent::obstacleForce``):
  ``exp(-(d_w - r) / sigma_w) n_w`` with ``d_w`` the centre–wall distance and ``n_w`` the wall normal.

Total acceleration ``a = k_d f_desired + k_s sum_j f_ij + k_o f_wall``; integration as pedsim's
``Tagent::move`` (semi-implicit Euler): ``v += a dt``, ``|v|`` capped at ``max_speed_factor * v0``,
``p += v dt``. Parameters: :data:`SIMULATOR_SCHEMA`, file ``config/simulator.yaml``.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Mapping, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.configuration import Field, Schema, schema_dataclass
from dra_mppi_ros.simulation.social_force_kernel import compiled_update

#: Social-force parameters. Sources: libpedsim (C. Gloor, ``ped_agent.cpp`` as shipped with
#: pedsim_ros), Helbing & Molnár, Phys. Rev. E 51 (1995), Moussaïd et al., Proc. R. Soc. B 276 (2009).
SIMULATOR_SCHEMA = Schema(
    {
        "relaxation_time": Field(
            "float", 0.5, "tau (s): time to relax to the desired velocity; pedsim relaxationTime, Helbing 0.5",
            minimum=1e-3,
        ),
        "desired_factor": Field("float", 1.0, "k_d, weight of the desired force; pedsim forceFactorDesired",
                                minimum=0.0),
        "social_factor": Field(
            "float", 5.0, "k_s (m/s^2), weight of the agent-agent force; pedsim_ros force_social 5 (libpedsim 2.1)",
            minimum=0.0,
        ),
        "lambda_importance": Field(
            "float", 2.0, "lambda (s/m), weight of the velocity difference in t; pedsim after Moussaid 2009",
            minimum=0.0,
        ),
        "gamma": Field("float", 0.35, "gamma (s), B = gamma |t|; pedsim after Moussaid 2009", minimum=1e-6),
        "n": Field("float", 2.0, "n, angular width of the sideways force; pedsim after Moussaid 2009", minimum=0.0),
        "n_prime": Field(
            "float", 3.0, "n', angular width of the deceleration force; pedsim after Moussaid 2009", minimum=0.0
        ),
        "neighbor_range": Field(
            "float", 10.0, "agents farther than this (m) exert no social force; pedsim neighborhoodRange",
            minimum=0.0,
        ),
        "obstacle_factor": Field(
            "float", 10.0, "k_o (m/s^2), weight of the wall force; pedsim forceFactorObstacle (Helbing U0 10)",
            minimum=0.0,
        ),
        "obstacle_sigma": Field(
            "float", 0.2,
            "sigma_w (m), range of the wall force; pedsim_ros sigma_obstacle 0.2, Helbing & Molnar R 0.2 "
            "(libpedsim's 0.8 with k_o = 10 pushes every pedestrian of a 6 m corridor onto its centreline)",
            minimum=1e-3,
        ),
        "max_speed_factor": Field(
            "float", 1.3, "speed cap = factor * preferred speed; Helbing & Molnar 1.3 (pedsim 1.0)", minimum=1.0
        ),
        "robot_distance_scale": Field(
            "float", 1.0,
            "the robot's distance is divided by this in the social force (>1: avoided from farther away); "
            "1 treats the robot as a pedestrian, pedsim_ros robot_diff_scaling_factor is 5", minimum=1e-3,
        ),
        "robot_force_factor": Field(
            "float", 1.0,
            "weight of the robot's social force on pedestrians relative to another pedestrian's: 1 avoids the robot "
            "as a pedestrian, 0 makes pedestrians oblivious of the robot (they still avoid each other and the walls)",
            minimum=0.0,
        ),
    },
    doc="Social-force crowd parameters (dra_mppi_ros.simulation.social_force).",
)


@schema_dataclass(SIMULATOR_SCHEMA)
class SocialForceParameters:
    """Validated :data:`SIMULATOR_SCHEMA` values (SI units; defaults and docs: the schema's)."""

    relaxation_time: float
    desired_factor: float
    social_factor: float
    lambda_importance: float
    gamma: float
    n: float
    n_prime: float
    neighbor_range: float
    obstacle_factor: float
    obstacle_sigma: float
    max_speed_factor: float
    robot_distance_scale: float
    robot_force_factor: float

    @classmethod
    def from_config(cls, config: Optional[Mapping[str, Any]] = None, source: str = "") -> SocialForceParameters:
        """Validate ``config`` (missing keys take defaults; unknown keys raise ConfigError)."""
        values = SIMULATOR_SCHEMA.validate(dict(config or {}), source=source)
        return cls(**{f.name: values[f.name] for f in fields(cls)})


def desired_forces(positions: np.ndarray, velocities: np.ndarray, goals: np.ndarray,
                   preferred_speeds: np.ndarray, relaxation_time: float) -> np.ndarray:
    """``(v0 e - v) / tau`` [N, 2] from positions, velocities, goals [N, 2] and speeds [N].

    An agent standing on its goal (no direction) relaxes to rest, as pedsim's agent without waypoint.
    """
    to_goal = goals - positions
    dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
    direction = np.divide(to_goal, dist, out=np.zeros_like(to_goal), where=dist > 1e-9)
    return (preferred_speeds[:, None] * direction - velocities) / relaxation_time


def social_forces(positions: np.ndarray, velocities: np.ndarray, other_positions: np.ndarray,
                  other_velocities: np.ndarray, params: SocialForceParameters,
                  other_distance_scale: Optional[np.ndarray] = None,
                  same_agent: Optional[np.ndarray] = None,
                  other_weight: Optional[np.ndarray] = None) -> np.ndarray:
    """Summed pedsim social force [N, 2] on N agents from M others (unweighted by ``social_factor``).

    ``positions``/``velocities`` [N, 2] of the agents that feel the force, ``other_*`` [M, 2] of the
    agents that exert it (usually the same N plus the robot). ``other_distance_scale`` [M] divides the
    distance to each other agent (the robot's ``robot_distance_scale``; 1 elsewhere); ``same_agent``
    [N, M] bool marks pairs that are the same agent (no self-force); ``other_weight`` [M] scales the force each
    other agent exerts (the robot's ``robot_force_factor``; 1 elsewhere). Agents at the same position, or
    beyond ``neighbor_range`` (unscaled distance), exert nothing.
    """
    n, m = positions.shape[0], other_positions.shape[0]
    if n == 0 or m == 0:
        return np.zeros((n, 2))
    diff = other_positions[None, :, :] - positions[:, None, :]  # [N, M, 2]
    raw_dist = np.sqrt(np.einsum("nmk,nmk->nm", diff, diff))
    active = (raw_dist > 1e-9) & (raw_dist <= params.neighbor_range)
    if same_agent is not None:
        active &= ~same_agent
    if other_distance_scale is not None:
        diff = diff / other_distance_scale[None, :, None]
    dist = raw_dist if other_distance_scale is None else raw_dist / other_distance_scale[None, :]
    safe_dist = np.where(active, dist, 1.0)
    e = diff / safe_dist[..., None]
    t = params.lambda_importance * (velocities[:, None, :] - other_velocities[None, :, :]) + e
    t_len = np.sqrt(np.einsum("nmk,nmk->nm", t, t))
    t_len = np.where(t_len > 1e-9, t_len, 1e-9)
    t_hat = t / t_len[..., None]
    # Signed angle from t to e, in (-pi, pi].
    cross = t_hat[..., 0] * e[..., 1] - t_hat[..., 1] * e[..., 0]
    dot = np.einsum("nmk,nmk->nm", t_hat, e)
    theta = np.arctan2(cross, dot)
    b = params.gamma * t_len
    base = -safe_dist / b
    velocity_amount = -np.exp(base - (params.n_prime * b * theta) ** 2)
    angle_amount = -np.where(theta >= 0.0, 1.0, -1.0) * np.exp(base - (params.n * b * theta) ** 2)
    left = np.stack((-t_hat[..., 1], t_hat[..., 0]), axis=-1)
    pair_force = velocity_amount[..., None] * t_hat + angle_amount[..., None] * left
    pair_force = np.where(active[..., None], pair_force, 0.0)
    if other_weight is not None:
        pair_force = pair_force * np.asarray(other_weight, dtype=float)[None, :, None]
    return pair_force.sum(axis=1)


def wall_forces(positions: np.ndarray, y_min: float, y_max: float, radius: float,
                params: SocialForceParameters) -> np.ndarray:
    """Force [N, 2] of the nearest of the two corridor walls ``y = y_min`` / ``y = y_max`` (unweighted).

    ``exp(-(d_w - radius) / sigma_w)`` along the wall's inward normal, as pedsim's obstacle force
    (``radius`` is the pedestrian's, pedsim's agentRadius).
    """
    y = positions[:, 1]
    to_lower, to_upper = y - y_min, y_max - y
    lower_closer = to_lower <= to_upper
    dist = np.where(lower_closer, to_lower, to_upper)
    normal_y = np.where(lower_closer, 1.0, -1.0)
    amount = np.exp(-(dist - radius) / params.obstacle_sigma)
    out = np.zeros_like(positions)
    out[:, 1] = amount * normal_y
    return out


def cap_speed(velocities: np.ndarray, max_speeds: np.ndarray) -> np.ndarray:
    """``velocities`` [N, 2] with each norm limited to ``max_speeds`` [N] (pedsim's vmax cap)."""
    speed = np.linalg.norm(velocities, axis=1)
    scale = np.where(speed > max_speeds, max_speeds / np.maximum(speed, 1e-12), 1.0)
    return velocities * scale[:, None]


def velocity_update(positions: np.ndarray, velocities: np.ndarray, goals: np.ndarray, preferred_speeds: np.ndarray,
                    params: SocialForceParameters, dt: float, robot_position: Optional[Sequence[float]] = None,
                    robot_velocity: Optional[Sequence[float]] = None, walls: Optional[Tuple[float, float]] = None,
                    radius: float = 0.3, compiled: bool = True) -> np.ndarray:
    """The velocities [N, 2] after one step ``dt`` of the model (module docstring): ``v + a dt``, capped, for N >= 1
    agents at ``positions``, ``velocities``, ``goals`` [N, 2] with ``preferred_speeds`` [N]; the robot
    (``robot_position``, ``robot_velocity`` [2], velocity None: at rest) is one more other agent unless
    ``params.robot_force_factor`` is 0; ``walls`` the corridor's ``(y_min, y_max)`` (None: open space), ``radius``
    the agents'. The crowd simulator and the social-force predictor both step with it. ``compiled``: through the
    numba kernel (:mod:`.social_force_kernel`) where available; the numpy functions above otherwise (the same
    model)."""
    p = params
    n = positions.shape[0]
    kernel = compiled_update() if compiled else None
    if kernel is not None:
        with_robot = robot_position is not None and p.robot_force_factor > 0.0
        robot = np.zeros(4)
        if with_robot:
            robot[0:2] = np.asarray(robot_position, dtype=float).reshape(2)
            if robot_velocity is not None:
                robot[2:4] = np.asarray(robot_velocity, dtype=float).reshape(2)
        out = np.empty((n, 2))
        arrays = (np.ascontiguousarray(a, dtype=float) for a in (positions, velocities, goals, preferred_speeds))
        y_min, y_max = walls if walls is not None else (0.0, 0.0)
        kernel(*arrays, robot, float(p.robot_distance_scale), float(p.robot_force_factor) if with_robot else 0.0,
               float(p.relaxation_time), float(p.desired_factor), float(p.social_factor), float(p.lambda_importance),
               float(p.gamma), float(p.n), float(p.n_prime), float(p.neighbor_range), walls is not None,
               float(y_min), float(y_max), float(radius), float(p.obstacle_factor), float(p.obstacle_sigma),
               float(p.max_speed_factor), float(dt), out)
        return out
    others_p, others_v = positions, velocities
    scale = np.ones(n)
    weight = None
    same = np.eye(n, dtype=bool)
    if robot_position is not None and p.robot_force_factor > 0.0:
        robot_v = np.zeros(2) if robot_velocity is None else np.asarray(robot_velocity, dtype=float).reshape(2)
        others_p = np.vstack((others_p, np.asarray(robot_position, dtype=float).reshape(1, 2)))
        others_v = np.vstack((others_v, robot_v.reshape(1, 2)))
        scale = np.append(scale, p.robot_distance_scale)
        if p.robot_force_factor != 1.0:
            weight = np.append(np.ones(n), p.robot_force_factor)
        same = np.hstack((same, np.zeros((n, 1), dtype=bool)))
    accel = p.desired_factor * desired_forces(positions, velocities, goals, preferred_speeds, p.relaxation_time)
    if p.social_factor > 0.0:
        accel += p.social_factor * social_forces(positions, velocities, others_p, others_v, p,
                                                 other_distance_scale=scale, same_agent=same, other_weight=weight)
    if p.obstacle_factor > 0.0 and walls is not None:
        accel += p.obstacle_factor * wall_forces(positions, walls[0], walls[1], radius, p)
    return cap_speed(velocities + accel * dt, p.max_speed_factor * preferred_speeds)
