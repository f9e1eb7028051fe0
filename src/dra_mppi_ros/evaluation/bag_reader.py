"""Read what the scorer needs from one run bag into numpy arrays, with rosbags alone (no ROS, no genpy).

Message types come from the bag's own connection definitions (``rosbags.highlevel.AnyReader``), so a
bag written by :class:`dra_mppi_ros.recording.RunRecorder` and one written by ``rosbag record`` read
the same way, on a machine without ROS. All times are **header stamps** (the run's clock: simulated
time in simulation), never bag receive times (``rosbag record`` stores wall-clock receive times).

A run has one clock: per needed topic, header stamps must not go backwards in the order the messages were
recorded (the chunk positions of a ROS 1 bag; a ROS 2 bag's time order) and must not all be zero. A bag that
breaks this (a mid-bag clock reset, an unstamped publisher) is an error, not a run: sorting its stamps would
mix two runs' data. A ``*.bag.active`` file is an unfinished recording (the recorders rename it when they
close it) and is not read.

Failures raise the :mod:`.errors` classes, each naming the file and the cause.
"""

from __future__ import annotations

import contextlib
import gc
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np
import yaml
from rosbags.highlevel import AnyReader

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.evaluation.errors import (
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
from dra_mppi_ros.evaluation.records import MESSAGE_RECORDS, RAW_DECODERS, header_stamp
from dra_mppi_ros.simulation.scenario import Scenario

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
class PredictionStep:
    """The first horizon step of one ``PredictionArray`` (one control step).

    The forecast is for time ``stamp + dt``. ``means`` [N_o, N_m, 2] m, ``covariances`` [N_o, N_m, 2, 2] m²,
    ``weights`` [N_o, N_m] (zero-padded where an agent has fewer modes), ``radii`` [N_o] m, ``ids`` [N_o].
    ``dt`` is NaN when the array holds no agent. ``dropped`` counts agents left out for non-finite values.
    """

    stamp: float
    dt: float
    ids: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    weights: np.ndarray
    radii: np.ndarray
    dropped: int = 0


@dataclass
class StatusTrack:
    """Planner diagnostics: ``stamps`` [Q] s, ``compute_time`` [Q] s, ``status`` [Q] codes, ``planners``
    (distinct planner names seen, in order of appearance)."""

    stamps: np.ndarray
    compute_time: np.ndarray
    status: np.ndarray
    planners: List[str]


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
        name = (self.scenario.data.get("run") or {}).get("planner")
        if name:
            return str(name)
        return self.status.planners[0] if self.status.planners else ""


def read_run(path: str, topics: Mapping[str, str]) -> RunRecording:
    """Read one bag. ``topics`` maps the roles ``scenario``, ``odom``, ``ground_truth``, ``predictions``,
    ``status`` to topic names (``SCORING_SCHEMA['topics']``).

    Raises BagNotFoundError, UnfinishedRecordingError, CorruptBagError, MissingTopicError, MissingScenarioError,
    InvalidScenarioError, InvalidMessageError, UnstampedError or TimeResetError.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise BagNotFoundError(path, "no such file or directory")
    if path.endswith(ACTIVE_SUFFIX):
        raise UnfinishedRecordingError(path, "unfinished recording (%s: its recorder is still writing it or was "
                                             "killed before closing it as .bag)" % ACTIVE_SUFFIX)
    if os.path.isfile(path) and not path.endswith(".bag"):
        raise CorruptBagError(path, "not a ROS 1 bag (expected a .bag file or a ROS 2 bag directory)")
    messages: Dict[str, List[Any]] = {role: [] for role in topics}
    recorded_order: Dict[str, Optional[np.ndarray]] = {}
    try:
        with AnyReader([Path(path)]) as reader:
            available = reader.topics
            if topics["scenario"] not in available or available[topics["scenario"]].msgcount == 0:
                raise MissingScenarioError(path, "no %s message: the bag is not self-describing" % topics["scenario"])
            missing = [name for role, name in topics.items() if role != "scenario" and
                       (name not in available or available[name].msgcount == 0)]
            if missing:
                absent = [name for name in missing if name not in available]
                raise MissingTopicError(path, "needed topic%s %s %s" % (
                    "s" if len(missing) > 1 else "", ", ".join(missing),
                    "not in the bag" if len(absent) == len(missing) else "absent or without messages"))
            role_of = {name: role for role, name in topics.items()}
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
    except (MissingScenarioError, MissingTopicError):
        raise
    except Exception as exc:  # rosbags raises several types for damaged files (ReaderError, struct, lz4 ...)
        raise CorruptBagError(path, "cannot read the bag (truncated, unindexed or damaged): %s: %s"
                              % (type(exc).__name__, exc)) from None
    scenario = _scenario(path, messages["scenario"], topics["scenario"])
    for role, msgs in messages.items():
        if role != "scenario":
            _check_clock(path, topics[role], _stamps(role, msgs), recorded_order.get(role))
    return RunRecording(
        path=path,
        scenario=scenario,
        odom=_odometry(path, messages["odom"], topics["odom"]),
        crowd=_crowd(path, messages["ground_truth"], topics["ground_truth"]),
        predictions=[_prediction_step(path, m, topics["predictions"]) for m in messages["predictions"]],
        status=_status(messages["status"]),
    )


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


def _deserializer(reader: AnyReader, connections: List[Any]) -> Callable[[bytes, str], Any]:
    """``reader.deserialize``, or the same from an earlier bag's type store when every connection's type and
    definition digest matches: rosbags generates (compiles) deserializers per type store, which costs more
    than deserializing a 25 s run; the types still come from the bag's own definitions."""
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


def _check_clock(path: str, topic: str, stamps: np.ndarray, recorded_order: Optional[np.ndarray]) -> None:
    """UnstampedError when every stamp of ``topic`` is zero (two messages or more); TimeResetError when a stamp
    is earlier than the one recorded before it."""
    n = stamps.shape[0]
    if n > 1 and not np.any(stamps):
        raise UnstampedError(path, "%s: all %d header stamps are zero (its publisher does not stamp messages)"
                             % (topic, n))
    recorded = stamps if recorded_order is None else stamps[recorded_order]
    back = np.flatnonzero(np.diff(recorded) < 0.0)
    if back.size:
        i = int(back[0])
        raise TimeResetError(path, "%s: header stamps go back from %.3f s to %.3f s at message %d of %d in "
                                   "recording order (a clock reset mid-bag; the bag mixes two time lines)"
                             % (topic, recorded[i], recorded[i + 1], i + 2, n))


@contextlib.contextmanager
def _gc_paused():
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _scenario(path: str, msgs: List[Any], topic: str) -> Scenario:
    text = msgs[0].data
    if not text.strip():
        raise MissingScenarioError(path, "%s is empty" % topic)
    try:
        data = yaml.load(text, Loader=_YAML_LOADER)  # as Scenario.from_yaml_text, with libyaml when present
    except yaml.YAMLError as exc:
        raise InvalidScenarioError(path, "%s: invalid YAML: %s" % (topic, exc)) from None
    if not isinstance(data, dict):
        raise InvalidScenarioError(path, "%s: expected a YAML mapping" % topic)
    try:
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


def _prediction_step(path: str, record: Tuple[float, List[Tuple[Any, ...]]], topic: str) -> PredictionStep:
    stamp, agents = record
    n_m = 1
    for agent_id, _, _, steps, weights, means, covariances in agents:
        modes = weights.shape[0]
        if modes < 1 or steps < 1 or means.size != modes * steps * 2 or covariances.size != modes * steps * 4:
            raise InvalidMessageError(path, "%s at t=%.3f s: agent %d has %d weights, %d steps, %d means and %d "
                                      "covariance values (expected N_m*T*2 and N_m*T*4)"
                                      % (topic, stamp, agent_id, modes, steps, means.size, covariances.size))
        n_m = max(n_m, modes)
    n = len(agents)
    means0 = np.zeros((n, n_m, 2))
    covariances0 = np.tile(np.eye(2), (n, n_m, 1, 1))  # padded modes: weight 0, a valid covariance
    weights0 = np.zeros((n, n_m))
    scalars = np.empty((n, 3))  # id, radius, dt
    for o, (agent_id, radius, dt, steps, weights, means, covariances) in enumerate(agents):
        modes = weights.shape[0]
        means0[o, :modes] = means.reshape(modes, steps, 2)[:, 0]
        covariances0[o, :modes] = covariances.reshape(modes, steps, 2, 2)[:, 0]
        weights0[o, :modes] = weights
        scalars[o] = (agent_id, radius, dt)
    # as the planner does: an agent with a non-finite forecast (or dt <= 0) is left out and counted
    valid = (np.all(np.isfinite(means0.reshape(n, n_m * 2)), axis=1)
             & np.all(np.isfinite(covariances0.reshape(n, n_m * 4)), axis=1)
             & np.all(np.isfinite(weights0), axis=1) & np.all(np.isfinite(scalars), axis=1) & (scalars[:, 2] > 0))
    dts = scalars[valid, 2]
    if dts.size and float(np.max(dts) - np.min(dts)) > 1e-9:
        raise InvalidMessageError(path, "%s at t=%.3f s: agents disagree on the step dt (%s)"
                                  % (topic, stamp, sorted(set(dts.tolist()))))
    return PredictionStep(stamp, float(dts[0]) if dts.size else float("nan"),
                          np.array([agents[o][0] for o in np.flatnonzero(valid)], dtype=np.int64),
                          means0[valid], covariances0[valid], weights0[valid], scalars[valid, 1],
                          int(n - np.count_nonzero(valid)))


def _status(msgs: List[Any]) -> StatusTrack:
    planners: List[str] = []
    for m in msgs:
        if m.planner and m.planner not in planners:
            planners.append(m.planner)
    stamps = np.array([header_stamp(m.header) for m in msgs])
    order = np.argsort(stamps, kind="stable")
    compute = np.array([m.compute_time for m in msgs], dtype=float)
    codes = np.array([m.status for m in msgs], dtype=np.int64)
    return StatusTrack(stamps[order], compute[order], codes[order], planners)
