"""Metrics of a robot bag (no ground truth, usually no ``/scenario``): what the paper's real-robot section reports.

Read by :func:`~dra_mppi_ros.evaluation.bag_reader.read_robot_run`. Definitions (times are header stamps):

- **window**: from the first ``/odom`` message to the first one within ``robot.goal_tolerance`` of the goal (the
  scenario's goal test when the bag has a ``/scenario``), or to the last ``/odom`` message when no goal is known
  or it was not reached. **duration** is its length; every other metric is taken over it.
- **goal**: the scenario's, else the last point of the last ``/reference_path``, else the last
  ``/move_base_simple/goal`` (in the planning frame, as the planner takes them); none: no goal test.
- **radii**: the scenario's robot and pedestrian radius when the bag has a ``/scenario``, else ``robot.robot_radius``
  and ``robot.pedestrian_radius``; a pedestrian or forecast radius in a message wins where it is > 0.
- **CP** (per control step, a posteriori, as :mod:`.collision_probability` for simulated runs): the forecast
  published at step j against the robot's odometry at ``s_j + dt``; steps inside the window whose forecast time
  is covered by ``/odom``. ``cp_max`` (and its time), ``cp_mean``, ``cp_std`` (population) over those steps;
  ``time_above_threshold``: the number of steps with CP > ``cp_threshold`` (σ) times the median period of the
  prediction messages. Steps with an agent the validity rule calls unsafe are left out (``unsafe_prediction_steps``);
  ``dropped_predictions`` counts the agents it drops (non-finite values).
- **distances** to the pedestrians of the pedestrians topic (the tracker's output or motion capture), the robot's
  position interpolated from ``/odom`` at each message's stamp: ``min_center_distance`` (and its time and the
  pedestrian), ``min_clearance`` (minus both radii; negative: overlap), ``time_near_pedestrians``: messages with a
  pedestrian closer than ``personal_space`` (centre distance) times their median period; ``pedestrians_seen``:
  distinct ids in the window.
- **speed**: ``|twist.linear.x|`` of ``/odom``: ``speed_mean`` (time-weighted), ``speed_max``; ``path_length`` the
  sum of ``/odom`` segment lengths, ``velocity`` = path length / duration.
- **compute time**: ``PlannerStatus.compute_time`` of the planning steps (status OK) in the window: mean, 99th
  percentile, max (ms); ``planner_steps`` their number. NaN without ``/planner/status``.
- **stops**: spans of consecutive status messages that are BRAKING or ERROR (stale or invalid inputs, errors);
  a span lasts from its first message to the next message after it (the window's end for the last).
  ``stop_spans``, ``stop_time``, ``braking_steps``, ``error_steps``, and ``stop_reasons``: the
  ``robot.stop_reasons`` most frequent reasons (numbers replaced by ``#``) with their message counts.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.bag_reader import RobotRecording
from dra_mppi_ros.evaluation.collision_probability import step_collision_probabilities
from dra_mppi_ros.evaluation.errors import InvalidMessageError
from dra_mppi_ros.types import StatusCode

NAN = float("nan")

STATUS_OK, STATUS_BRAKING, STATUS_ERROR = StatusCode.OK, StatusCode.BRAKING, StatusCode.ERROR


@dataclass
class RobotSeries:
    """Time series behind the plot: ``cp_time`` [J] s from the start and ``cp`` [J]; ``distance_time`` [M] s and
    ``min_distance`` [M] m (centre distance to the nearest pedestrian, NaN where none is tracked)."""

    cp_time: np.ndarray
    cp: np.ndarray
    distance_time: np.ndarray
    min_distance: np.ndarray


@dataclass
class RobotScore:
    """One robot bag's metrics (definitions in the module docstring), or an error row (``error_kind`` set)."""

    file: str
    mode: str = ""
    planner: str = ""
    pedestrians_topic: str = ""
    duration: float = NAN
    recorded_duration: float = NAN
    goal_source: str = ""
    goal_x: float = NAN
    goal_y: float = NAN
    reached_goal: bool = False
    cp_max: float = NAN
    cp_max_time: float = NAN
    cp_mean: float = NAN
    cp_std: float = NAN
    time_above_threshold: float = NAN
    cp_steps: int = 0
    unsafe_prediction_steps: int = 0
    dropped_predictions: int = 0
    min_center_distance: float = NAN
    min_distance_time: float = NAN
    min_distance_pedestrian: int = -1
    min_clearance: float = NAN
    time_near_pedestrians: float = NAN
    pedestrians_seen: int = 0
    speed_mean: float = NAN
    speed_max: float = NAN
    path_length: float = NAN
    velocity: float = NAN
    compute_time_mean_ms: float = NAN
    compute_time_p99_ms: float = NAN
    compute_time_max_ms: float = NAN
    planner_steps: int = 0
    stop_spans: int = 0
    stop_time: float = 0.0
    braking_steps: int = 0
    error_steps: int = 0
    stop_reasons: str = ""
    robot_radius: float = NAN
    pedestrian_radius: float = NAN
    radius_source: str = ""
    error_kind: str = ""
    error: str = ""
    series: Optional[RobotSeries] = field(default=None, repr=False, compare=False)

    @property
    def failed(self) -> bool:
        return bool(self.error_kind)

    def to_dict(self) -> Dict[str, Any]:
        """The fields of :data:`ROBOT_FIELDS` (not the series)."""
        return {name: getattr(self, name) for name in ROBOT_FIELDS}

    def to_json_dict(self) -> Dict[str, Any]:
        """As :meth:`to_dict` with NaN as None and ``"kind": "robot"`` first (valid JSON)."""
        out: Dict[str, Any] = {"kind": "robot"}
        out.update((k, None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.to_dict().items())
        return out

    @classmethod
    def from_error(cls, path: str, kind: str, message: str, mode: str = "") -> RobotScore:
        return cls(file=path, mode=mode, error_kind=kind, error=message)


ROBOT_FIELDS = tuple(f.name for f in dataclasses.fields(RobotScore) if f.name != "series")


def score_robot_recording(recording: RobotRecording, config: Dict[str, Any]) -> RobotScore:
    """All metrics of one robot bag (module docstring). ``config``: ``SCORING_SCHEMA`` dict."""
    robot_config = config["robot"]
    odom = recording.odom
    if recording.scenario is not None:
        scenario = recording.scenario
        robot_radius, pedestrian_radius = float(scenario.robot.radius), float(scenario.pedestrians.radius)
        radius_source = "scenario"
    else:
        robot_radius, pedestrian_radius = float(robot_config["robot_radius"]), float(robot_config["pedestrian_radius"])
        radius_source = "config"
    start = float(odom.stamps[0])
    reached = np.zeros(odom.stamps.shape[0], dtype=bool)
    if recording.scenario is not None:
        reached = recording.scenario.goal_reached(odom.xy)
    elif recording.goal is not None:
        reached = np.linalg.norm(odom.xy - recording.goal[None, :], axis=1) <= float(robot_config["goal_tolerance"])
    hit = np.flatnonzero(reached)
    end = float(odom.stamps[hit[0]]) if hit.size else float(odom.stamps[-1])
    score = RobotScore(
        file=recording.path, mode=recording.mode_reason, planner=recording.planner,
        pedestrians_topic=recording.pedestrians_topic, duration=end - start,
        recorded_duration=float(odom.stamps[-1] - start), goal_source=recording.goal_source,
        reached_goal=bool(hit.size), robot_radius=robot_radius, pedestrian_radius=pedestrian_radius,
        radius_source=radius_source,
    )
    if recording.goal is not None:
        score.goal_x, score.goal_y = (float(v) for v in recording.goal[:2])
    _motion(score, recording, start, end)
    distance_time, min_distance = _distances(score, recording, start, end, robot_radius, pedestrian_radius,
                                             float(config["personal_space"]))
    cp_time, cp = _cp(score, recording, start, end, robot_radius, pedestrian_radius, config)
    _status(score, recording, start, end, int(robot_config["stop_reasons"]))
    score.series = RobotSeries(cp_time, cp, distance_time, min_distance)
    return score


def _window(stamps: np.ndarray, start: float, end: float) -> np.ndarray:
    return (stamps >= start - 1e-9) & (stamps <= end + 1e-9)


def _median_period(stamps: np.ndarray) -> float:
    return float(np.median(np.diff(stamps))) if stamps.shape[0] > 1 else 0.0


def _motion(score: RobotScore, recording: RobotRecording, start: float, end: float) -> None:
    odom = recording.odom
    inside = _window(odom.stamps, start, end)
    t, xy, speed = odom.stamps[inside], odom.xy[inside], np.abs(odom.speed[inside])
    score.path_length = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))) if xy.shape[0] > 1 else 0.0
    score.velocity = score.path_length / score.duration if score.duration > 0 else NAN
    score.speed_max = float(np.max(speed))
    if t.shape[0] > 1 and t[-1] > t[0]:
        score.speed_mean = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t)) / (t[-1] - t[0]))
    else:
        score.speed_mean = float(np.mean(speed))


def _distances(score: RobotScore, recording: RobotRecording, start: float, end: float, robot_radius: float,
               pedestrian_radius: float, personal_space: float) -> Tuple[np.ndarray, np.ndarray]:
    crowd = recording.pedestrians
    inside = _window(crowd.stamps, start, end)
    stamps = crowd.stamps[inside]
    score.time_near_pedestrians = 0.0
    if crowd.ids.shape[0] == 0 or not np.any(inside):
        return stamps - start, np.full(stamps.shape[0], NAN)
    centre = np.linalg.norm(crowd.positions[inside] - recording.odom.position_at(stamps)[:, None, :], axis=-1)
    present = ~np.isnan(centre)  # [M, P]
    nearest = np.where(np.any(present, axis=1), np.nanmin(np.where(present, centre, np.inf), axis=1), NAN)
    if not np.any(present):
        return stamps - start, nearest
    radii = np.where(crowd.radii > 0, crowd.radii, pedestrian_radius)
    clearance = centre - robot_radius - radii[None, :]
    row, col = np.unravel_index(int(np.nanargmin(np.where(present, centre, np.inf))), centre.shape)
    score.min_center_distance = float(centre[row, col])
    score.min_distance_time = float(stamps[row] - start)
    score.min_distance_pedestrian = int(crowd.ids[col])
    score.min_clearance = float(np.nanmin(np.where(present, clearance, np.inf)))
    near = np.any(np.where(present, centre < personal_space, False), axis=1)
    score.time_near_pedestrians = float(np.count_nonzero(near)) * _median_period(crowd.stamps)
    score.pedestrians_seen = int(np.count_nonzero(np.any(present, axis=0)))
    return stamps - start, nearest


def _cp(score: RobotScore, recording: RobotRecording, start: float, end: float, robot_radius: float,
        pedestrian_radius: float, config: Dict[str, Any]) -> Tuple[np.ndarray, np.ndarray]:
    odom = recording.odom
    score.dropped_predictions = int(sum(s.dropped for s in recording.predictions))
    steps = [s for s in recording.predictions
             if start - 1e-9 <= s.stamp < end and (math.isnan(s.dt) or s.stamp + s.dt <= odom.stamps[-1] + 1e-9)]
    score.unsafe_prediction_steps = sum(1 for s in steps if not s.usable)
    steps = [s for s in steps if s.usable]
    score.cp_steps = len(steps)
    if not steps:
        return np.zeros(0), np.zeros(0)
    when = np.array([s.stamp + (0.0 if math.isnan(s.dt) else s.dt) for s in steps])
    from dra_mppi_ros.risk import RiskInputError

    try:
        cp = step_collision_probabilities(steps, odom.position_at(when), robot_radius, pedestrian_radius,
                                          str(config["cp_method"]))
    except RiskInputError as exc:
        raise InvalidMessageError(recording.path, "predictions unusable for the CP: %s" % exc) from None
    worst = int(np.argmax(cp))
    score.cp_max = float(cp[worst])
    score.cp_max_time = float(steps[worst].stamp - start)
    score.cp_mean = float(np.mean(cp))
    score.cp_std = float(np.std(cp))
    period = _median_period(np.array([s.stamp for s in recording.predictions]))
    score.time_above_threshold = float(np.count_nonzero(cp > float(config["cp_threshold"]))) * period
    return np.array([s.stamp - start for s in steps]), cp


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def normalise_reason(reason: str) -> str:
    """A status reason with its numbers replaced by ``#`` (``"predictions stale (# s old)"``), so that the same
    cause counts as one."""
    return _NUMBER.sub("#", reason.strip())


def _status(score: RobotScore, recording: RobotRecording, start: float, end: float, top: int) -> None:
    status = recording.status
    inside = np.flatnonzero(_window(status.stamps, start, end))
    if inside.size == 0:
        return
    stamps, codes = status.stamps[inside], status.status[inside]
    ok = codes == STATUS_OK
    compute = status.compute_time[inside][ok] * 1e3
    score.planner_steps = int(compute.shape[0])
    if compute.size:
        score.compute_time_mean_ms = float(np.mean(compute))
        score.compute_time_p99_ms = float(np.percentile(compute, 99))
        score.compute_time_max_ms = float(np.max(compute))
    stopped = (codes == STATUS_BRAKING) | (codes == STATUS_ERROR)
    score.braking_steps = int(np.count_nonzero(codes == STATUS_BRAKING))
    score.error_steps = int(np.count_nonzero(codes == STATUS_ERROR))
    spans = _spans(stopped)
    score.stop_spans = len(spans)
    score.stop_time = float(sum((stamps[b] if b < stamps.shape[0] else end) - stamps[a] for a, b in spans))
    counts = collections.Counter(normalise_reason(status.reasons[i]) for i in inside[stopped])
    score.stop_reasons = "; ".join("%s (%d)" % (reason, n) for reason, n in _top(counts, top))


def _spans(flags: np.ndarray) -> List[Tuple[int, int]]:
    """``[(first, one past the last), ...]`` of the runs of True in ``flags``."""
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _top(counts: collections.Counter, n: int) -> List[Tuple[str, int]]:
    """The ``n`` most frequent items, ties by name (deterministic)."""
    return sorted(counts.items(), key=lambda item: (-item[1], item[0]))[:n]


def describe_robot(score: RobotScore) -> str:
    """One line for logs."""
    if score.failed:
        return "%s: %s" % (score.error_kind, score.error)
    return ("%s (robot bag, %s): %.1f s, CP max %.4f mean %.4f, min distance %.2f m, speed %.2f m/s, %d stop(s)"
            % (score.planner or "(unknown planner)", score.mode, score.duration, score.cp_max, score.cp_mean,
               score.min_center_distance, score.speed_mean, score.stop_spans))


# ---- tables ----------------------------------------------------------------------------------------------

ROBOT_COLUMNS = (
    "File", "Mode", "Planner", "Duration [s]", "Goal", "CP max", "CP mean (std)", "Time CP > σ [s]",
    "Min distance [m]", "Time < %g m [s]", "Speed mean / max [m/s]", "Compute mean / p99 [ms]", "Stops (n, s)",
    "Stop reasons",
)


def _f(value: float, digits: int) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else "%.*f" % (digits, value)


def robot_rows(scores: Sequence[RobotScore]) -> List[List[str]]:
    rows = []
    for s in scores:
        if s.failed:
            continue
        goal = "-" if not s.goal_source else ("reached" if s.reached_goal else "not reached")
        rows.append([
            s.file, "auto: %s" % s.mode if s.mode.startswith("no ") else s.mode, s.planner or "-",
            _f(s.duration, 2), goal, _f(s.cp_max, 4), "%s (%s)" % (_f(s.cp_mean, 4), _f(s.cp_std, 4)),
            _f(s.time_above_threshold, 2), _f(s.min_center_distance, 2), _f(s.time_near_pedestrians, 2),
            "%s / %s" % (_f(s.speed_mean, 2), _f(s.speed_max, 2)),
            "%s / %s" % (_f(s.compute_time_mean_ms, 1), _f(s.compute_time_p99_ms, 1)),
            "%d, %s" % (s.stop_spans, _f(s.stop_time, 2)), s.stop_reasons or "-",
        ])
    return rows


def robot_markdown(scores: Sequence[RobotScore], personal_space: float, cp_threshold: float,
                   heading_level: int = 2) -> str:
    """The robot bags' table (one row per scored bag) as markdown, with a line on how it was computed."""
    from dra_mppi_ros.evaluation.tables import markdown_table

    scored = [s for s in scores if not s.failed]
    if not scored:
        return ""
    header = [c % personal_space if "%g" in c else c for c in ROBOT_COLUMNS]
    topics = sorted({s.pedestrians_topic for s in scored})
    note = ("Scored as robot bags (no ground truth; \"auto\": the bag has no /scenario). CP a posteriori: the "
            "forecast of each control step against the robot's odometry one prediction step later (σ = %g); "
            "distances to the pedestrians on %s." % (cp_threshold, ", ".join(topics)))
    return "%s Robot bags\n\n%s\n\n%s\n" % ("#" * heading_level, note, markdown_table(header, robot_rows(scored)))


def robot_csv(scores: Sequence[RobotScore]) -> str:
    """One row per robot bag (scored or error), the columns of :data:`ROBOT_FIELDS`; NaN as an empty cell."""
    import csv
    import io

    from dra_mppi_ros.evaluation.tables import _csv_value

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(ROBOT_FIELDS)
    for score in scores:
        row = score.to_dict()
        writer.writerow([_csv_value(row[name]) for name in ROBOT_FIELDS])
    return out.getvalue()
