"""Synthetic run bags with known content, written with :class:`RunRecorder` (tests and the scoring benchmark).

A :class:`SyntheticRun` holds the robot and pedestrian trajectories sampled at the simulator rate;
:func:`write_run_bag` records them on the contract topics with constant-velocity Gaussian predictions
(the paper's noise model) and planner status at the control rate, unless explicit predictions are given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.recording import EVALUATION_TOPICS, RunRecorder
from dra_mppi_ros.recording.topics import rosbags_type
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction


@dataclass
class SyntheticRun:
    """``stamps`` [N] s; ``robot`` [N, 5] states [x, y, yaw, v, omega]; ``pedestrian_ids`` [P];
    ``pedestrian_positions`` and ``pedestrian_velocities`` [N, P, 2] (m, m/s)."""

    stamps: np.ndarray
    robot: np.ndarray
    pedestrian_ids: np.ndarray
    pedestrian_positions: np.ndarray
    pedestrian_velocities: np.ndarray


def straight_robot(stamps: np.ndarray, speed: float, start_xy: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """States [N, 5] of a robot driving along +x at ``speed`` from ``start_xy`` at ``stamps[0]``."""
    stamps = np.asarray(stamps, dtype=float)
    states = np.zeros((stamps.shape[0], 5))
    states[:, 0] = start_xy[0] + speed * (stamps - stamps[0])
    states[:, 1] = start_xy[1]
    states[:, 3] = speed
    return states


def linear_pedestrians(stamps: np.ndarray, ids: Sequence[int], starts: np.ndarray,
                       velocities: np.ndarray) -> tuple:
    """Positions and velocities [N, P, 2] of pedestrians walking at constant ``velocities`` [P, 2] from
    ``starts`` [P, 2] at ``stamps[0]``."""
    stamps = np.asarray(stamps, dtype=float)
    starts = np.asarray(starts, dtype=float).reshape(len(ids), 2)
    velocities = np.asarray(velocities, dtype=float).reshape(len(ids), 2)
    rel = (stamps - stamps[0])[:, None, None]
    positions = starts[None] + rel * velocities[None]
    return positions, np.broadcast_to(velocities, positions.shape).copy()


def constant_velocity_prediction(stamp: float, ids: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                                 radius: float, horizon: int, dt: float, noise_std: float) -> MixturePrediction:
    """Unimodal CV forecast (paper's model): mean p + v (i+1) dt, covariance (i+1) (noise_std dt)^2 I."""
    n = len(ids)
    steps = np.arange(1, horizon + 1, dtype=float)
    means = positions[:, None, None, :] + velocities[:, None, None, :] * (steps * dt)[None, None, :, None]
    covariances = ((noise_std * dt) ** 2 * steps)[None, None, :, None, None] * np.eye(2)
    covariances = np.broadcast_to(covariances, (n, 1, horizon, 2, 2)).copy()
    return MixturePrediction(ids, np.full(n, radius), means, covariances, np.ones((n, 1)), dt, stamp)


class _Recorder(RunRecorder):
    """A :class:`RunRecorder` that also records topics outside the contract (a robot bag's reference path or
    goal): :meth:`add_topic`, then :meth:`write` as for any topic."""

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Add ``topic`` of the ROS 1 type ``msgtype`` (``nav_msgs/Path``); a topic already recorded is kept."""
        typename = rosbags_type(msgtype)
        if topic in self._connections:
            if self._connections[topic][1] != typename:
                raise ValueError("%s is recorded as %s, not %s" % (topic, self._connections[topic][1], typename))
            return
        self._connections[topic] = (self._writer.add_connection(topic, typename, typestore=self.store), typename)


#: An extra message of :func:`write_run_bag`: (topic, ROS 1 type, receive time s, builder of the rosbags message
#: from the recorder's :class:`~dra_mppi_ros.recording.writer.MessageFactory`). The topic may be a contract topic
#: (e.g. a hand-made, malformed prediction message).
ExtraMessage = Tuple[str, str, float, Callable[[Any], Any]]


def reference_path_message(t: float, points: np.ndarray, frame_id: str = "odom") -> ExtraMessage:
    """A ``/reference_path`` (nav_msgs/Path through ``points`` [N, 2]) for ``write_run_bag(extra=...)``."""
    states = np.column_stack([np.asarray(points, dtype=float).reshape(-1, 2), np.zeros(len(points))])
    return "/reference_path", "nav_msgs/Path", t, lambda msgs: msgs.path(t, states, frame_id)


def goal_message(t: float, xy: Sequence[float], frame_id: str = "odom",
                 topic: str = "/move_base_simple/goal") -> ExtraMessage:
    """A goal (geometry_msgs/PoseStamped at ``xy``) for ``write_run_bag(extra=...)``."""
    return topic, "geometry_msgs/PoseStamped", t, lambda msgs: msgs.T["geometry_msgs/msg/PoseStamped"](
        header=msgs.header(t, frame_id), pose=msgs.pose(float(xy[0]), float(xy[1])))


def write_run_bag(
    path: str,
    scenario: Scenario,
    run: SyntheticRun,
    control_every: int = 4,
    horizon: int = 20,
    prediction_dt: float = 0.2,
    noise_std: float = 0.3,
    compute_times: Optional[Sequence[float]] = None,
    predictions: Optional[Iterable[MixturePrediction]] = None,
    topics: Sequence[str] = EVALUATION_TOPICS,
    receive_offset: float = 0.0,
    write_detections: bool = False,
    status_fields: Optional[Callable[[int], dict]] = None,
    scenario_text: Optional[str] = None,
    receive_times: Optional[Sequence[float]] = None,
    write_tracked: bool = False,
    extra: Sequence[ExtraMessage] = (),
) -> str:
    """Record ``run`` to ``path``. Every ``control_every``-th sample is a control step with a prediction (CV
    from the ground truth unless ``predictions`` are given) and a planner status (``compute_times[j]`` s, else
    10 ms). Topics not in ``topics`` are left out. Bag receive times are header stamps + ``receive_offset``
    (as ``rosbag record`` stores wall-clock receive times), or ``receive_times[i]`` for sample ``i`` when given.
    ``scenario_text`` replaces the ``/scenario`` YAML. ``write_tracked``: the pedestrians also on
    ``/pedestrians/tracked`` (as a tracker that follows them exactly), the robot bag's pedestrians; ``extra``:
    messages on topics outside the contract (:func:`reference_path_message`, :func:`goal_message`).
    Explicit ``predictions`` are recorded in stamp order, after the trajectories (a recorder writes messages
    as they arrive; the scorer rejects header stamps that go back in recording order)."""
    topics = tuple(topics)
    radius = float(scenario.pedestrians.radius)
    planner = str(scenario.run.get("planner", ""))
    frame = str(scenario.frame_id)
    explicit = sorted(predictions, key=lambda p: p.stamp) if predictions is not None else None
    bag_times = (np.asarray(run.stamps, dtype=float) + receive_offset if receive_times is None
                 else np.asarray(receive_times, dtype=float).reshape(len(run.stamps)))
    with _Recorder(path, topics=topics) as rec:
        msgs = rec.msgs
        for topic, msgtype in dict((e[0], e[1]) for e in extra).items():
            rec.add_topic(topic, msgtype)
        for topic, _, t_extra, build in extra:
            rec.write(topic, t_extra, build(msgs))
        if "/scenario" in topics:
            text = scenario.to_yaml() if scenario_text is None else scenario_text
            rec.write("/scenario", float(bag_times[0]), msgs.string(text))
        control_index = 0
        for i, t in enumerate(run.stamps):
            t = float(t)
            bag_t = float(bag_times[i])
            if "/odom" in topics:
                rec.write("/odom", bag_t, msgs.odometry(t, run.robot[i], frame))
            agents = [AgentState(int(pid), run.pedestrian_positions[i, p], run.pedestrian_velocities[i, p],
                                 radius) for p, pid in enumerate(run.pedestrian_ids)]
            if "/pedestrians/ground_truth" in topics:
                rec.write("/pedestrians/ground_truth", bag_t, msgs.agent_array(AgentSnapshot(t, agents, frame)))
            if write_tracked and "/pedestrians/tracked" in topics:
                rec.write("/pedestrians/tracked", bag_t, msgs.agent_array(AgentSnapshot(t, agents, frame)))
            if write_detections and "/pedestrians/detections" in topics:
                rec.write("/pedestrians/detections", bag_t, msgs.pose_array(t, run.pedestrian_positions[i], frame))
            if i % control_every:
                continue
            if "/pedestrians/predictions" in topics and explicit is None:
                prediction = constant_velocity_prediction(
                    t, run.pedestrian_ids, run.pedestrian_positions[i], run.pedestrian_velocities[i], radius,
                    horizon, prediction_dt, noise_std)
                prediction.frame_id = frame
                rec.write("/pedestrians/predictions", bag_t, msgs.prediction_array(prediction))
            if "/planner/status" in topics:
                fields = dict(planner=planner, compute_time=0.01, command=(float(run.robot[i, 3]), 0.0))
                if compute_times is not None and control_index < len(compute_times):
                    fields["compute_time"] = float(compute_times[control_index])
                if status_fields is not None:
                    fields.update(status_fields(control_index))
                rec.write("/planner/status", bag_t, msgs.planner_status(t, fields, frame))
            if "/cmd_vel" in topics:
                rec.write("/cmd_vel", bag_t, msgs.twist(float(run.robot[i, 3]), 0.0, 0.0))
            control_index += 1
        if explicit is not None and "/pedestrians/predictions" in topics:
            for prediction in explicit:
                rec.write("/pedestrians/predictions", prediction.stamp + receive_offset,
                          msgs.prediction_array(prediction))
    return path
