"""rviz markers: the plan, the best samples by relative cost, predictions, the reference path, walls, agents.

Each builder returns a list of ``visualization_msgs/Marker``; :func:`marker_array` prepends a
DELETEALL so that rviz drops the markers of the previous message (agents come and go).
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

import numpy as np
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from dra_mppi_ros.ros.conversions import header, pose
from dra_mppi_ros.types import AgentSnapshot, MixturePrediction

Colour = Tuple[float, float, float, float]

PLAN_COLOUR: Colour = (0.1, 0.4, 1.0, 1.0)
REFERENCE_COLOUR: Colour = (0.6, 0.6, 0.6, 0.8)
WALL_COLOUR: Colour = (0.85, 0.85, 0.85, 1.0)  # light: rviz draws on dark grey
PREDICTION_COLOUR: Colour = (1.0, 0.5, 0.0, 1.0)
AGENT_COLOUR: Colour = (0.9, 0.2, 0.6, 0.9)
ROBOT_COLOUR: Colour = (0.1, 0.4, 1.0, 0.9)


def _rgba(colour: Colour) -> ColorRGBA:
    return ColorRGBA(*(float(c) for c in colour))


def _points(xy: np.ndarray, z: float = 0.0) -> List[Point]:
    return [Point(float(p[0]), float(p[1]), z) for p in np.asarray(xy, dtype=float).reshape(-1, 2)]


def _marker(t: float, frame_id: str, ns: str, mid: int, kind: int, colour: Colour, width: float = 0.05) -> Marker:
    m = Marker(header=header(t, frame_id), ns=ns, id=mid, type=kind, action=Marker.ADD)
    m.pose.orientation.w = 1.0
    m.scale = Vector3(width, width, width)
    m.color = _rgba(colour)
    m.frame_locked = False
    return m


def line_strip(t: float, frame_id: str, ns: str, mid: int, xy: np.ndarray, colour: Colour,
               width: float = 0.05, z: float = 0.0) -> Marker:
    m = _marker(t, frame_id, ns, mid, Marker.LINE_STRIP, colour, width)
    m.points = _points(xy, z)
    return m


def relative_cost_colours(costs: np.ndarray) -> List[Colour]:
    """Green (the lowest cost) to red (the highest), by cost relative to the range of ``costs`` [n]."""
    costs = np.asarray(costs, dtype=float).reshape(-1)
    finite = costs[np.isfinite(costs)]
    if costs.size == 0:
        return []
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    span = high - low if high > low else 1.0
    rel = np.clip(np.where(np.isfinite(costs), (costs - low) / span, 1.0), 0.0, 1.0)
    return [(float(r), float(1.0 - r), 0.0, 0.6) for r in rel]


def plan_markers(t: float, frame_id: str, plan_states: np.ndarray, top_states: np.ndarray,
                 top_costs: np.ndarray) -> List[Marker]:
    """The plan ``plan_states`` [T+1, >=2] and the best samples ``top_states`` [n, T+1, >=2], coloured by cost."""
    out = []
    plan_states = np.asarray(plan_states, dtype=float)
    if plan_states.size:
        out.append(line_strip(t, frame_id, "plan", 0, plan_states[:, :2], PLAN_COLOUR, 0.08, z=0.02))
    for i, (states, colour) in enumerate(zip(np.asarray(top_states, dtype=float),
                                             relative_cost_colours(top_costs))):
        out.append(line_strip(t, frame_id, "samples", i, states[:, :2], colour, 0.02, z=0.01))
    return out


def ellipse_points(mean: np.ndarray, covariance: np.ndarray, sigmas: float = 3.0, segments: int = 24) -> np.ndarray:
    """[segments + 1, 2] points of the ``sigmas``-sigma ellipse of a 2-D Gaussian (closed)."""
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    axes = sigmas * np.sqrt(np.clip(values, 0.0, None))
    angle = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    circle = np.stack([np.cos(angle) * axes[0], np.sin(angle) * axes[1]], axis=1)
    return mean + circle @ vectors.T


def prediction_markers(t: float, frame_id: str, prediction: MixturePrediction, ellipse_every: int = 5,
                       sigmas: float = 3.0) -> List[Marker]:
    """Per agent and mode with positive weight: the mean path, and the ``sigmas``-sigma ellipses every
    ``ellipse_every`` steps (the last step included); opacity follows the mode weight."""
    out = []
    steps = prediction.horizon
    shown = sorted(set(range(ellipse_every - 1, steps, max(1, ellipse_every))) | {steps - 1}) if steps else []
    mid = 0
    for o in range(prediction.num_agents):
        for m in range(prediction.num_modes):
            weight = float(prediction.weights[o, m])
            if not weight > 0.0:
                continue
            alpha = 0.3 + 0.7 * min(weight, 1.0)  # weights of an unrepaired prediction can exceed 1
            colour = PREDICTION_COLOUR[:3] + (alpha,)
            out.append(line_strip(t, frame_id, "prediction_mean", mid, prediction.means[o, m], colour, 0.04))
            rings = _marker(t, frame_id, "prediction_3sigma", mid, Marker.LINE_LIST, colour, 0.02)
            for i in shown:
                ring = ellipse_points(prediction.means[o, m, i], prediction.covariances[o, m, i], sigmas)
                segments = np.repeat(ring, 2, axis=0)[1:-1]  # p0 p1 p1 p2 ... for LINE_LIST
                rings.points.extend(_points(segments))
            out.append(rings)
            mid += 1
    return out


def reference_markers(t: float, frame_id: str, path_xy: Optional[np.ndarray]) -> List[Marker]:
    if path_xy is None or len(path_xy) < 2:
        return []
    return [line_strip(t, frame_id, "reference", 0, path_xy, REFERENCE_COLOUR, 0.04)]


def wall_markers(t: float, frame_id: str, y_min: Optional[float], y_max: Optional[float],
                 x_range: Tuple[float, float], segments: Sequence[Sequence[float]] = ()) -> List[Marker]:
    """Corridor walls (lines y = y_min / y_max over ``x_range``) and extra segments [x0, y0, x1, y1]."""
    points = []
    for y in (y_min, y_max):
        if y is not None:
            points += [(x_range[0], y), (x_range[1], y)]
    for seg in segments:
        points += [(seg[0], seg[1]), (seg[2], seg[3])]
    if not points:
        return []
    m = _marker(t, frame_id, "walls", 0, Marker.LINE_LIST, WALL_COLOUR, 0.1)
    m.points = _points(np.array(points, dtype=float))
    return [m]


def agent_markers(snapshot: AgentSnapshot, ns: str = "agents", colour: Colour = AGENT_COLOUR,
                  height: float = 1.7, labels: bool = True) -> List[Marker]:
    """A cylinder of the agent's radius and an id label per agent of ``snapshot``."""
    out = []
    for i, agent in enumerate(snapshot.agents):
        body = _marker(snapshot.stamp, snapshot.frame_id, ns, i, Marker.CYLINDER, colour)
        body.pose = pose(agent.position[0], agent.position[1])
        body.pose.position.z = 0.5 * height
        body.scale = Vector3(2.0 * agent.radius, 2.0 * agent.radius, height)
        out.append(body)
        if labels:
            text = _marker(snapshot.stamp, snapshot.frame_id, ns + "_id", i, Marker.TEXT_VIEW_FACING,
                           (1.0, 1.0, 1.0, 1.0), 0.4)
            text.pose = pose(agent.position[0], agent.position[1])
            text.pose.position.z = height + 0.3
            text.text = str(agent.id)
            out.append(text)
    return out


def robot_marker(t: float, frame_id: str, state: Sequence[float], radius: float) -> Marker:
    body = _marker(t, frame_id, "robot", 0, Marker.CYLINDER, ROBOT_COLOUR)
    body.pose = pose(state[0], state[1], state[2])
    body.pose.position.z = 0.2
    body.scale = Vector3(2.0 * radius, 2.0 * radius, 0.4)
    return body


def marker_array(markers: List[Marker]) -> MarkerArray:
    """The markers after a DELETEALL (rviz clears the previous message's markers first)."""
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = markers[0].header.frame_id if markers else ""
    return MarkerArray(markers=[clear] + list(markers))
