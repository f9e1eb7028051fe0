"""Planar rigid transforms between frames, applied to the core types (no ROS, no tf).

A :class:`Pose2D` ``(x, y, yaw)`` is the pose of a source frame in a target frame: a point ``p`` in the
source frame is ``R(yaw) p + (x, y)`` in the target frame. The ROS nodes obtain it from tf2
(:mod:`dra_mppi_ros.ros.frames`) and use these functions to bring odometry, detections, tracks,
predictions and paths into the planning frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction


@dataclass(frozen=True)
class Pose2D:
    """Pose of the source frame in the target frame (m, m, rad)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    @property
    def is_identity(self) -> bool:
        return self.x == 0.0 and self.y == 0.0 and self.yaw == 0.0

    def points(self, points: np.ndarray) -> np.ndarray:
        """Points [..., 2] in the source frame -> the target frame."""
        points = np.asarray(points, dtype=float)
        return points @ self.rotation.T + np.array([self.x, self.y])

    def vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Free vectors [..., 2] (velocities) -> the target frame (rotation only)."""
        return np.asarray(vectors, dtype=float) @ self.rotation.T

    def covariances(self, covs: np.ndarray) -> np.ndarray:
        """Covariances [..., 2, 2] -> the target frame: R C R^T."""
        r = self.rotation
        return r @ np.asarray(covs, dtype=float) @ r.T

    def state(self, state: np.ndarray) -> np.ndarray:
        """Robot state [x, y, yaw, v, omega] (v, omega in the body frame: unchanged)."""
        out = np.array(state, dtype=float)
        out[:2] = self.points(out[:2])
        out[2] = math.atan2(math.sin(out[2] + self.yaw), math.cos(out[2] + self.yaw))
        return out

    def agent(self, agent: AgentState) -> AgentState:
        return replace(
            agent,
            position=self.points(agent.position),
            velocity=self.vectors(agent.velocity),
            position_covariance=None if agent.position_covariance is None
            else self.covariances(agent.position_covariance),
            velocity_covariance=None if agent.velocity_covariance is None
            else self.covariances(agent.velocity_covariance),
        )

    def snapshot(self, snapshot: AgentSnapshot, frame_id: str) -> AgentSnapshot:
        return AgentSnapshot(snapshot.stamp, [self.agent(a) for a in snapshot.agents], frame_id)

    def prediction(self, prediction: MixturePrediction, frame_id: str) -> MixturePrediction:
        return MixturePrediction(
            prediction.ids, prediction.radii, self.points(prediction.means), self.covariances(prediction.covariances),
            prediction.weights, prediction.dt, prediction.stamp, frame_id,
        )
