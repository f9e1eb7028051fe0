"""Read what the scorer needs from one run bag into numpy arrays, with rosbags alone (no ROS, no genpy).

Message types come from the bag's own connection definitions (``rosbags.highlevel.AnyReader``; a ROS 1 bag
with ``rosbags.rosbag1.Reader`` and a type store kept per process for the same definitions,
:mod:`.ros1_reader`), so a bag written by :class:`dra_mppi_ros.recording.RunRecorder` and one written by
``rosbag record`` read the same way, on a machine without ROS. All times are **header stamps** (the run's
clock: simulated time in simulation), never bag receive times (``rosbag record`` stores wall-clock receive
times).

A run has one clock: per needed topic, header stamps must not go backwards in the order the messages were
recorded (the chunk positions of a ROS 1 bag; a ROS 2 bag's time order) and must not all be zero. A bag that
breaks this (a mid-bag clock reset, an unstamped publisher) is an error, not a run: sorting its stamps would
mix two runs' data. A ``*.bag.active`` file is an unfinished recording (the recorders rename it when they
close it) and is not read.

Two kinds of bag: a simulated run (:func:`read_run`: ``/scenario``, ground truth) and a robot bag
(:func:`read_robot_run`: no ground truth; pedestrians from the tracker's or a motion-capture topic, the goal
from ``/reference_path`` or ``/move_base_simple/goal`` when recorded). :func:`read_recording` picks the kind
(``auto``: a robot bag when there is no ``/scenario``). Predictions are decoded and checked by
:mod:`.predictions` (the planner's validity rule).

Failures raise the :mod:`.errors` classes, each naming the file and the cause.
"""

from __future__ import annotations

import contextlib
import gc
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from dra_mppi_ros.configuration import ConfigError, parse_yaml
from dra_mppi_ros.evaluation.errors import (
    BagError,
    BagNotFoundError,
    CorruptBagError,
    InvalidMessageError,
    InvalidScenarioError,
    MissingScenarioError,
    MissingTopicError,
    TimeResetError,
    UnfinishedRecordingError,
    UnstampedError,
)
from dra_mppi_ros.evaluation.predictions import (
    PredictionStep,
    PredictionStructureError,
    check_record,
    step_from_checked,
)
from dra_mppi_ros.evaluation.ros1_reader import open_bag
from dra_mppi_ros.recording.records import MESSAGE_RECORDS, RAW_DECODERS, header_stamp
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import MixturePrediction

__all__ = [
    "ACTIVE_SUFFIX", "CrowdTrack", "OdometryTrack", "PredictionStep", "RobotRecording", "RunRecording", "StatusTrack",
    "read_recording", "read_robot_run", "read_run",
]

#: The roles (``SCORING_SCHEMA['topics']`` keys) a simulated run is read from.
SIM_ROLES = ("scenario", "odom", "ground_truth", "predictions", "status")

#: The name of a bag while its recorder writes it (``rosbag record``, :class:`~dra_mppi_ros.recording.RunRecorder`).
ACTIVE_SUFFIX = ".bag.active"


@dataclass
class OdometryTrack:
    """The robot's recorded poses: ``stamps`` [N] s (strictly increasing), ``xy`` [N, 2] m,
    ``yaw`` [N] rad, ``speed`` [N] m/s (body-frame ``twist.linear.x``)."""

    stamps: np.ndarray
    xy: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """Positions [..., 2] linearly interpolated at times ``t`` [...] (clamped to the recorded span)."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.stamps, self.xy[:, 0]), np.interp(t, self.stamps, self.xy[:, 1])], -1)


@dataclass
class CrowdTrack:
    """Ground-truth pedestrians: ``stamps`` [M] s, ``ids`` [P] (sorted), ``positions`` [M, P, 2] m with NaN
    where pedestrian p is absent from message m, ``radii`` [P] m (last radius seen; 0 when unknown)."""

    stamps: np.ndarray
    ids: np.ndarray
    positions: np.ndarray
    radii: np.ndarray


@dataclass
class StatusTrack:
    """Planner diagnostics: ``stamps`` [Q] s, ``compute_time`` [Q] s, ``status`` [Q] codes, ``planners``
    (distinct planner names seen, in order of appearance), ``reasons`` [Q], ``commands`` [Q, 2] (v m/s,
    omega rad/s: the set-point of each step), ``cp_first`` [Q] (the planner's CP of its plan's first step;
    -1 where not computed), ``prediction_age`` [Q] s (age of the forecast the step used; negative: none)."""

    stamps: np.ndarray
    compute_time: np.ndarray
    status: np.ndarray
    planners: List[str]
    reasons: List[str] = field(default_factory=list)
    commands: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    cp_first: np.ndarray = field(default_factory=lambda: np.zeros(0))
    prediction_age: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class RunRecording:
    """Everything the scorer reads from one bag."""

    path: str
    scenario: Scenario
    odom: OdometryTrack
    crowd: CrowdTrack
    predictions: List[PredictionStep]
    status: StatusTrack

    @property
    def planner(self) -> str:
        """``/scenario``'s ``run.planner``, else the planner named in ``/planner/status``, else ''."""
        name = self.scenario.run.get("planner")
        if name:
            return str(name)
        return self.status.planners[0] if self.status.planners else ""


@dataclass
class RobotRecording:
    """What the scorer reads from a robot bag (no ground truth): ``pedestrians`` from ``pedestrians_topic`` (the
    tracker's output or motion capture), ``status`` empty when the bag has no planner status, ``goal`` [2] m or
    None (``goal_source``: ``scenario``, the topic it came from, or ''), ``scenario`` when the bag has one
    (``--robot`` on a simulated run: its radii and goal are used), ``mode_reason`` why it was read as a robot
    bag (``no /scenario`` or ``--robot``). ``forecasts`` [J]: per prediction message the whole checked forecast
    (None where unsafe), ``plans``: ``(stamp, xy [T+1, 2])`` of each ``/planner/plan`` message."""

    path: str
    odom: OdometryTrack
    pedestrians: CrowdTrack
    predictions: List[PredictionStep]
    status: StatusTrack
    pedestrians_topic: str
    scenario: Optional[Scenario] = None
    goal: Optional[np.ndarray] = None
    goal_source: str = ""
    mode_reason: str = ""
    forecasts: List[Optional[MixturePrediction]] = field(default_factory=list)
    plans: List[Tuple[float, np.ndarray]] = field(default_factory=list)

    @property
    def planner(self) -> str:
        """The planner named in ``/planner/status`` (else ``/scenario``'s ``run.planner``, else '')."""
        if self.status.planners:
            return self.status.planners[0]
        if self.scenario is not None:
            return str(self.scenario.run.get("planner") or "")
        return ""


@dataclass
class _Selection:
    """What to read from a bag: ``topics`` role -> topic, the ``required`` roles (absent or empty: an error), the
    ``stamped`` roles whose header stamps must form one clock."""

    kind: str
    topics: Dict[str, str]
    required: Tuple[str, ...]
    stamped: Tuple[str, ...]
    reason: str = ""


#: How far (s) ``/planner/status`` stamps may step back without being a clock reset. A plan's status is stamped
#: with the time of the odometry it planned from, a brake's with the node's clock when it braked (there is no
#: state to plan from); at a brake -> plan transition the stamps step back by the odometry's age, which the
#: planner bounds by its ``stale_timeout`` (0.5 s by default: older odometry is a brake, not a plan).
STATUS_STAMP_SLACK = 1.0
_SLACK = {"status": STATUS_STAMP_SLACK}


#: Types a robot bag's optional roles must have (rosbags' names, without the ``/msg/`` part).
_ROBOT_TYPES = {"pedestrians": "dra_mppi_ros/AgentArray", "reference_path": "nav_msgs/Path",
                "goal": "geometry_msgs/PoseStamped", "plan": "nav_msgs/Path"}


def _has_messages(available: Mapping[str, Any], topic: str) -> bool:
    return topic in available and available[topic].msgcount > 0


def _short_type(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/")


def _sim_selection(path: str, topics: Mapping[str, str], available: Mapping[str, Any]) -> _Selection:
    if not _has_messages(available, topics["scenario"]):
        raise MissingScenarioError(path, "no %s message: the bag is not self-describing" % topics["scenario"])
    roles = {role: topics[role] for role in SIM_ROLES}
    return _Selection("sim", roles, tuple(r for r in SIM_ROLES if r != "scenario"),
                      tuple(r for r in SIM_ROLES if r != "scenario"))


def _robot_selection(path: str, config: Mapping[str, Any], available: Mapping[str, Any], reason: str) -> _Selection:
    topics = config["topics"]
    pedestrians = config["robot"]["pedestrians"] or topics["tracked"]
    roles = {"odom": topics["odom"], "predictions": topics["predictions"], "pedestrians": pedestrians,
             "status": topics["status"], "reference_path": topics["reference_path"], "goal": topics["goal"],
             "plan": topics["plan"]}
    if _has_messages(available, topics["scenario"]):
        roles["scenario"] = topics["scenario"]
    for role, expected in _ROBOT_TYPES.items():
        name = roles[role]
        if name in available and _short_type(available[name].msgtype) != expected:
            raise InvalidMessageError(path, "%s is %s, expected %s" % (
                name, _short_type(available[name].msgtype), expected))
    return _Selection("robot", roles, ("odom", "predictions", "pedestrians"), ("odom", "predictions", "pedestrians",
                                                                              "status"), reason)


def read_run(path: str, topics: Mapping[str, str]) -> RunRecording:
    """Read one simulated run. ``topics`` maps the roles ``scenario``, ``odom``, ``ground_truth``,
    ``predictions``, ``status`` to topic names (``SCORING_SCHEMA['topics']``; other roles are ignored).

    Raises BagNotFoundError, UnfinishedRecordingError, CorruptBagError, MissingTopicError, MissingScenarioError,
    InvalidScenarioError, InvalidMessageError, UnstampedError or TimeResetError.
    """
    selection, messages = _read(path, lambda available: _sim_selection(path, topics, available))
    return _run_recording(os.fspath(path), selection, messages)


def read_robot_run(path: str, config: Mapping[str, Any], reason: str = "--robot") -> RobotRecording:
    """Read one bag as a robot bag (``config``: ``SCORING_SCHEMA`` dict; ``reason`` is recorded). Needs odometry,
    predictions and the pedestrians topic (``robot.pedestrians``, else ``topics.tracked``); planner status,
    ``/scenario`` and the goal topics are used when present. Raises the errors of :func:`read_run` but
    MissingScenarioError and InvalidScenarioError only for a ``/scenario`` that is there but broken."""
    selection, messages = _read(path, lambda available: _robot_selection(path, config, available, reason))
    return _robot_recording(os.fspath(path), selection, messages)


def read_recording(path: str, config: Mapping[str, Any], mode: str = "sim") -> Union[RunRecording, RobotRecording]:
    """Read one bag as ``mode``: ``sim`` (:func:`read_run`), ``robot`` (:func:`read_robot_run`) or ``auto`` (a
    robot bag when it holds no ``/scenario`` message, else a simulated run)."""
    if mode not in ("sim", "robot", "auto"):
        raise ValueError("mode must be sim, robot or auto, got %r" % (mode,))
    topics = config["topics"]
    decided: Dict[str, str] = {"kind": "robot" if mode == "robot" else "sim", "reason": "--robot"}

    def choose(available: Mapping[str, Any]) -> _Selection:
        if mode == "auto" and not _has_messages(available, topics["scenario"]):
            decided.update(kind="robot", reason="no %s" % topics["scenario"])
        if decided["kind"] == "robot":
            return _robot_selection(path, config, available, decided["reason"])
        return _sim_selection(path, topics, available)

    try:
        selection, messages = _read(path, choose)
        if selection.kind == "robot":
            return _robot_recording(os.fspath(path), selection, messages)
        return _run_recording(os.fspath(path), selection, messages)
    except BagError as exc:
        exc.recording_kind, exc.recording_reason = decided["kind"], decided["reason"]  # which kind of error row
        raise


def _read(path: str, choose: Callable[[Mapping[str, Any]], _Selection]) -> Tuple[_Selection, Dict[str, List[Any]]]:
    """Open the bag, let ``choose`` pick the topics from those it holds, read them (one list of records or
    messages per role, in bag-time order) and check the stamped roles' clock."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise BagNotFoundError(path, "no such file or directory")
    if path.endswith(ACTIVE_SUFFIX):
        raise UnfinishedRecordingError(path, "unfinished recording (%s: its recorder is still writing it or was "
                                             "killed before closing it as .bag)" % ACTIVE_SUFFIX)
    if os.path.isfile(path) and not path.endswith(".bag"):
        raise CorruptBagError(path, "not a ROS 1 bag (expected a .bag file or a ROS 2 bag directory)")
    recorded_order: Dict[str, Optional[np.ndarray]] = {}
    try:
        with open_bag(path) as reader:
            available = reader.topics
            selection = choose(available)
            topics = selection.topics
            messages: Dict[str, List[Any]] = {role: [] for role in topics}
            missing = [topics[role] for role in selection.required if not _has_messages(available, topics[role])]
            if missing:
                absent = [name for name in missing if name not in available]
                raise MissingTopicError(path, "needed topic%s %s %s" % (
                    "s" if len(missing) > 1 else "", ", ".join(missing),
                    "not in the bag" if len(absent) == len(missing) else "absent or without messages"))
            role_of: Dict[str, str] = {}
            for role, name in topics.items():
                role_of.setdefault(name, role)
            connections = [c for c in reader.connections if c.topic in role_of]
            deserialize = _deserializer(reader, connections)
            decoders = {c.id: _decoder(role_of[c.topic], c, deserialize) for c in connections}
            sources: Dict[str, List[int]] = {role: [] for role in topics}  # connection id of each message
            with _gc_paused():  # tens of thousands of small objects, none of them cyclic garbage
                for connection, _, raw in reader.messages(connections=connections):
                    role = role_of[connection.topic]
                    messages[role].append(decoders[connection.id](raw))
                    sources[role].append(connection.id)
            by_id = {c.id: c for c in connections}
            recorded_order = {role: _recorded_order(ids, by_id) for role, ids in sources.items()}
    except BagError:
        raise
    except Exception as exc:  # rosbags raises several types for damaged files (ReaderError, struct, lz4 ...)
        raise CorruptBagError(path, "cannot read the bag (truncated, unindexed or damaged): %s: %s"
                              % (type(exc).__name__, exc)) from None
    for role in selection.stamped:
        if role in messages and messages[role]:
            _check_clock(path, topics[role], _stamps(role, messages[role]), recorded_order.get(role),
                         _SLACK.get(role, 0.0))
    return selection, messages


def _run_recording(path: str, selection: _Selection, messages: Dict[str, List[Any]]) -> RunRecording:
    topics = selection.topics
    scenario = _scenario(path, messages["scenario"], topics["scenario"])
    return RunRecording(
        path=path,
        scenario=scenario,
        odom=_odometry(path, messages["odom"], topics["odom"]),
        crowd=_crowd(path, messages["ground_truth"], topics["ground_truth"]),
        predictions=_prediction_steps(path, messages["predictions"], topics["predictions"]),
        status=_status(messages["status"]),
    )


def _robot_recording(path: str, selection: _Selection, messages: Dict[str, List[Any]]) -> RobotRecording:
    topics = selection.topics
    scenario = _scenario(path, messages["scenario"], topics["scenario"]) if messages.get("scenario") else None
    goal, source = None, ""
    if scenario is not None:
        goal, source = scenario.goal.copy(), "scenario"
    else:
        goal, source = _goal(path, messages, topics)
    forecasts: List[Optional[MixturePrediction]] = []
    return RobotRecording(
        path=path,
        odom=_odometry(path, messages["odom"], topics["odom"]),
        pedestrians=_crowd(path, messages["pedestrians"], topics["pedestrians"]),
        predictions=_prediction_steps(path, messages["predictions"], topics["predictions"], forecasts),
        status=_status(messages["status"]),
        pedestrians_topic=topics["pedestrians"],
        scenario=scenario,
        goal=goal,
        goal_source=source,
        mode_reason=selection.reason,
        forecasts=forecasts,
        plans=[(header_stamp(m.header), np.array([(p.pose.position.x, p.pose.position.y) for p in m.poses],
                                                 dtype=float).reshape(-1, 2)) for m in messages.get("plan", [])],
    )


def _goal(path: str, messages: Dict[str, List[Any]], topics: Mapping[str, str]) -> Tuple[Optional[np.ndarray], str]:
    """The last point of the last non-empty reference path, else the last goal pose; (None, '') without either."""
    candidates: List[Tuple[str, Sequence[float]]] = []
    for m in messages.get("reference_path", []):
        if len(m.poses):
            candidates.append(("reference_path", (m.poses[-1].pose.position.x, m.poses[-1].pose.position.y)))
    if not candidates:
        for m in messages.get("goal", []):
            candidates.append(("goal", (m.pose.position.x, m.pose.position.y)))
    if not candidates:
        return None, ""
    role, point = candidates[-1]
    goal = np.array(point, dtype=float)
    if not np.all(np.isfinite(goal)):
        raise InvalidMessageError(path, "%s: non-finite goal position %s" % (topics[role], goal.tolist()))
    return goal, topics[role]


def _decoder(role: str, connection: Any, deserialize: Callable[[bytes, str], Any]) -> Callable[[bytes], Any]:
    """Raw bytes -> what the role's extractor takes: a record (:mod:`.records`) for the high-rate topics (from
    the bytes when the definition is the known one, else from the deserialized message), else the message."""
    if role not in MESSAGE_RECORDS:
        return lambda raw: deserialize(raw, connection.msgtype)
    fast = RAW_DECODERS.get((connection.msgtype, connection.digest))
    if fast is not None:
        return fast
    record = MESSAGE_RECORDS[role]
    return lambda raw: record(deserialize(raw, connection.msgtype))


#: Type stores whose generated deserializers are reused across bags with the same definitions (per process).
_TYPESTORES: Dict[Tuple[Tuple[str, str], ...], Any] = {}


def _deserializer(reader: Any, connections: List[Any]) -> Callable[[bytes, str], Any]:
    """``reader.deserialize``, or the same from an earlier bag's type store when every connection's type and
    definition digest matches: rosbags generates (compiles) deserializers per type store, which costs more
    than deserializing a 25 s run; the types still come from the bag's own definitions. ``reader``: an open
    ``AnyReader`` or :class:`.ros1_reader.Ros1Bag`."""
    if reader.is2 or any(not c.digest for c in connections):
        return reader.deserialize
    key = tuple(sorted({(c.msgtype, c.digest) for c in connections}))
    store = _TYPESTORES.setdefault(key, reader.typestore)
    if len(_TYPESTORES) > 64:
        _TYPESTORES.clear()
    return store.deserialize_ros1


def _recorded_order(ids: List[int], connections: Mapping[int, Any]) -> Optional[np.ndarray]:
    """The permutation putting messages read in bag-time order (``ids``: each one's connection id) into the
    order they were written, from the ROS 1 reader's index (chunk position, offset within the chunk; the
    reader yields each connection's messages in its time-sorted index order). None when the reader keeps no
    such index (ROS 2 bags): the read order is then the recorded one."""
    if not ids:
        return None
    sources = np.asarray(ids, dtype=np.int64)
    keys = np.empty((sources.shape[0], 2), dtype=np.int64)
    for cid in np.unique(sources):
        owner = getattr(connections[int(cid)], "owner", None)
        indexes = getattr(owner, "indexes", None)
        entries = indexes.get(int(cid)) if isinstance(indexes, dict) else None
        rows = sources == cid
        if entries is None or len(entries) != int(np.count_nonzero(rows)):
            return None
        try:
            keys[rows] = [(entry.chunk_pos, entry.offset) for entry in entries]
        except (AttributeError, TypeError, ValueError):  # another rosbags index layout
            return None
    return np.lexsort((keys[:, 1], keys[:, 0]))


def _stamps(role: str, msgs: List[Any]) -> np.ndarray:
    """Header stamps (s) of a role's records (:mod:`.records`: the stamp first) or messages, in read order."""
    if role in MESSAGE_RECORDS:
        return np.array([r[0] for r in msgs], dtype=float)
    return np.array([header_stamp(m.header) for m in msgs], dtype=float)


def _check_clock(path: str, topic: str, stamps: np.ndarray, recorded_order: Optional[np.ndarray],
                 slack: float = 0.0) -> None:
    """UnstampedError when every stamp of ``topic`` is zero (two messages or more); TimeResetError when a stamp
    is earlier than the latest one recorded before it by more than ``slack`` (s)."""
    n = stamps.shape[0]
    if n > 1 and not np.any(stamps):
        raise UnstampedError(path, "%s: all %d header stamps are zero (its publisher does not stamp messages)"
                             % (topic, n))
    recorded = stamps if recorded_order is None else stamps[recorded_order]
    if n < 2:
        return
    latest = np.maximum.accumulate(recorded)
    back = np.flatnonzero(recorded[1:] < latest[:-1] - slack)
    if back.size:
        i = int(back[0])
        raise TimeResetError(path, "%s: header stamps go back from %.3f s to %.3f s at message %d of %d in "
                                   "recording order (a clock reset mid-bag; the bag mixes two time lines)"
                             % (topic, latest[i], recorded[i + 1], i + 2, n))


@contextlib.contextmanager
def _gc_paused():
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _scenario(path: str, msgs: List[Any], topic: str) -> Scenario:
    """The scenario of the first ``/scenario`` message, read as every YAML of the project is
    (:func:`dra_mppi_ros.configuration.parse_yaml`: a key given twice is an error) and validated."""
    text = msgs[0].data
    if not text.strip():
        raise MissingScenarioError(path, "%s is empty" % topic)
    try:
        data = parse_yaml(text, source=topic)
        if not isinstance(data, dict):
            raise ConfigError("%s: expected a YAML mapping" % topic)
        return Scenario.from_dict(data, source=topic)
    except ConfigError as exc:
        raise InvalidScenarioError(path, str(exc)) from None


def _require_finite(path: str, values: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values.reshape(values.shape[0], -1)))[0, 0]
        raise InvalidMessageError(path, "%s: non-finite value in message %d" % (what, bad))


def _order(stamps: np.ndarray) -> np.ndarray:
    """Indices sorting by stamp, keeping the first of equal stamps."""
    order = np.argsort(stamps, kind="stable")
    keep = np.ones(order.shape[0], dtype=bool)
    keep[1:] = np.diff(stamps[order]) > 0
    return order[keep]


def _odometry(path: str, records: List[Tuple[float, ...]], topic: str) -> OdometryTrack:
    values = np.array(records, dtype=float).reshape(len(records), 8)  # stamp, x, y, qx, qy, qz, qw, vx
    _require_finite(path, values, topic)
    values = values[_order(values[:, 0])]
    qx, qy, qz, qw = values[:, 3], values[:, 4], values[:, 5], values[:, 6]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return OdometryTrack(values[:, 0].copy(), values[:, 1:3].copy(), yaw, values[:, 7].copy())


def _crowd(path: str, records: List[Tuple[float, List[Tuple[int, float, float, float]]]], topic: str) -> CrowdTrack:
    stamps = np.array([r[0] for r in records], dtype=float)
    column: Dict[int, int] = {}
    rows, cols, values = [], [], []
    for i, (_, agents) in enumerate(records):
        for agent_id, x, y, radius in agents:
            rows.append(i)
            cols.append(column.setdefault(int(agent_id), len(column)))
            values.append((x, y, radius))
    positions = np.full((len(records), len(column), 2), np.nan)
    radii = np.zeros(len(column))
    if values:
        table = np.array(values, dtype=float)
        finite = np.all(np.isfinite(table[:, :2]), axis=1)
        if not np.all(finite):
            k = int(np.flatnonzero(~finite)[0])
            pid = [a for a, c in column.items() if c == cols[k]][0]
            raise InvalidMessageError(path, "%s: non-finite position of pedestrian %d at t=%.3f s"
                                      % (topic, pid, stamps[rows[k]]))
        positions[rows, cols] = table[:, :2]
        radii[cols] = np.where(np.isfinite(table[:, 2]), table[:, 2], 0.0)  # the last radius seen per id
    ids_unsorted = np.array(list(column), dtype=np.int64)
    by_id = np.argsort(ids_unsorted, kind="stable")
    order = _order(stamps)
    return CrowdTrack(stamps[order], ids_unsorted[by_id], positions[order][:, by_id], radii[by_id])


def _prediction_steps(path: str, records: List[Tuple[float, List[Tuple[Any, ...]]]], topic: str,
                      forecasts: Optional[List[Optional[MixturePrediction]]] = None) -> List[PredictionStep]:
    """Each record decoded and checked as the planner does (:mod:`.predictions`); a message whose arrays do not
    fit together is an InvalidMessageError, as the planner node rejects it. ``forecasts``: filled with each
    whole checked forecast (None where unsafe)."""
    steps = []
    for stamp, agents in records:
        try:
            _, checked = check_record(stamp, agents)
        except PredictionStructureError as exc:
            raise InvalidMessageError(path, "%s at t=%.3f s: %s" % (topic, stamp, exc)) from None
        steps.append(step_from_checked(checked, bool(agents)))
        if forecasts is not None:
            forecasts.append(checked.prediction if checked.safe else None)
    return steps


def _status(msgs: List[Any]) -> StatusTrack:
    planners: List[str] = []
    for m in msgs:
        if m.planner and m.planner not in planners:
            planners.append(m.planner)
    stamps = np.array([header_stamp(m.header) for m in msgs], dtype=float)
    order = np.argsort(stamps, kind="stable")
    compute = np.array([m.compute_time for m in msgs], dtype=float)
    codes = np.array([m.status for m in msgs], dtype=np.int64)
    commands = np.array([(m.command.linear.x, m.command.angular.z) for m in msgs], dtype=float).reshape(-1, 2)
    cp_first = np.array([m.cp_first for m in msgs], dtype=float)
    age = np.array([m.prediction_age for m in msgs], dtype=float)
    return StatusTrack(stamps[order], compute[order], codes[order], planners, [msgs[i].reason for i in order],
                       commands[order], cp_first[order], age[order])
