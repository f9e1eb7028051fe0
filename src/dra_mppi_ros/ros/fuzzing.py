"""Property-based fuzzing of the message -> core -> planner path (hypothesis), without a ROS master.

Strategies (:func:`odometries`, :func:`pose_arrays`, :func:`agent_arrays`, :func:`prediction_arrays`,
:func:`fuzz_cases`) build genpy messages with adversarial contents: NaN, +-inf, 1e300, negative and zero
values in every numeric field, integer fields at and beyond their wire ranges, arrays of the wrong
length, empty arrays, up to 1000 agents (rarely: most examples hold a handful), stamps equal to the
clock, slightly ahead, far in the future or past, zero or clamped from negative, and frame ids
``odom``, ``""``, ``map``, ``base_link``. Each case has a ``hostility`` (0: well-formed messages, only
their order and the clock are adversarial, ... 3: nearly every message is corrupted), so the planner
also really plans with agents and the tracker confirms tracks.

:func:`check_one` drives the real node logic (:class:`~dra_mppi_ros.ros.planner_node.PlannerNode`,
:class:`~dra_mppi_ros.ros.tracker_node.TrackerNode`, :class:`~dra_mppi_ros.ros.predictor_node.PredictorNode`,
built with ``connect=False``) on one case at the case's ROS times (``rospy.Time.now`` replaced for the
duration, a backwards jump included sometimes), the tracker's and the predictor's outputs fed onward
to the planner, and checks these properties:

- no exception escapes any callback (publishing included: the fake publishers serialise every message
  as ``rospy.Publisher.publish`` does, so an unserialisable output is a crash);
- every published ``cmd_vel`` is finite and followed by its ``PlannerStatus``;
- a command of exactly zero (``linear.x == 0 and angular.z == 0``) has a status with a non-empty reason;
- every published PlannerStatus has finite numeric fields and a known status code;
- :func:`~dra_mppi_ros.ros.conversions.prediction_array_to_mixture` either returns or raises
  :class:`~dra_mppi_ros.ros.conversions.MessageError`, for every prediction message the planner gets;
- every log record of the nodes and the core formats.

Input messages reach the callbacks as a subscriber receives them: serialised and deserialised (genpy),
unless they cannot be serialised (an integer beyond its field's range, a fixed-size array of the wrong
length); those are handed over as built, as an in-process caller would.

A segfault or abort in an extension (tf2) would end the process that runs :func:`check_one`;
:class:`IsolatedChecker` runs the cases in a forked worker instead and reports such a death (with
faulthandler's Python stack) or a case that never finishes as a crash, then forks a fresh worker.
A case may allocate at most :data:`MEMORY_HEADROOM` more address space (a MemoryError beyond).

:func:`run` runs ``examples`` cases through hypothesis (generation only: a violation is counted, not
shrunk) and :func:`main` is ``scripts/fuzz_inputs``.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import faulthandler
import io
import logging
import math
import os
import pickle
import re
import select
import signal
import struct
import sys
import tempfile
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import genpy
import numpy as np
import rospy
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion, TransformStamped, Twist, Vector3
from hypothesis import strategies as st

from dra_mppi_ros.msg import Agent, AgentArray, PlannerStatus, Prediction, PredictionArray
from dra_mppi_ros.ros import conversions

UINT32_MAX = 2 ** 32 - 1
UINT64_MAX = 2 ** 64 - 1
#: Float values every numeric field is tried with (besides arbitrary floats).
SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, -1.0, -1e-9, 5e-324,
                  sys.float_info.max)
#: Integer values of integer fields (id: uint64, steps: uint32); negative or too large ones cannot be serialised.
SPECIAL_INTS = (0, 1, 3, 2 ** 31 - 1, 2 ** 31, UINT32_MAX, 2 ** 63 - 1, 2 ** 63, UINT64_MAX, -1, -(2 ** 63), 2 ** 64)
SPECIAL_STRINGS = ("", "odom", "map", "base_link", "pedestrian", "x" * 300, "\x00", "\u00fc")
FRAMES = ("odom", "", "map", "base_link")
#: Length changes of arrays: negative truncates (-1000: empty), positive appends copies.
LENGTH_CHANGES = (-1000, -5, -1, 1, 3, 10)
#: Clock at the first event (s): 0 is ROS's "unset", the last is near the end of uint32 seconds.
START_TIMES = (0.0, 1e-3, 1.0, 100.0, 100.0, 100.0, 1.7e9, float(UINT32_MAX - 100))
#: ``steps`` of generated predictions: the planner's horizon (10) mostly; 2**31 and 2**32 - 1 are valid uint32.
PREDICTION_STEPS = (10, 10, 10, 10, 20, 1, 2, 9, 11, 0, 2 ** 31, UINT32_MAX)
PREDICTION_DTS = (0.2, 0.2, 0.2, 0.1, 0.4, 0.0, -0.2, math.nan, math.inf, 1e300, 1e-300, 5e-324)
#: Event kinds, repeated by weight: odom / predictions / control / watch go to the planner node,
#: detections to the tracker (PoseArray or AgentArray), ground_truth to a relaying tracker, tracked to the
#: predictor, predict is the predictor's timer; a cycle is odometry, predictions (direct or the predictor's) and
#: a control step at one clock time. Tracker and predictor outputs are fed onward.
EVENT_KINDS = ("odom", "odom", "predictions", "predictions", "control", "control", "watch", "detections", "detections",
               "ground_truth", "tracked", "predict", "predict", "cycle", "cycle", "cycle")
STATUS_NAMES = {PlannerStatus.OK: "OK", PlannerStatus.BRAKING: "BRAKING", PlannerStatus.ERROR: "ERROR",
                PlannerStatus.GOAL_REACHED: "GOAL_REACHED"}
#: The planner the fuzzer drives (small, for speed); the node's checks do not depend on its size.
FUZZ_PLANNER_CONFIG = {
    "device": "cpu", "num_samples": 32, "horizon": 10, "top_samples": 5,
    "reference": {"path": [[0.0, 0.0], [30.0, 0.0]]}, "boundary": {"y_min": -3.0, "y_max": 3.0},
}
#: tf2_py (0.7.6) segfaults or aborts on transforms stamped at or after this time (s, 2038-01-19).
TF_TIME_LIMIT = float(2 ** 31)
#: Address space a single case may add (bytes): a message that makes the code allocate more gets a
#: MemoryError (reported) instead of exhausting the machine.
MEMORY_HEADROOM = 4 * 2 ** 30


# ------------------------------------------------------------------------------------------ values
_ADVERSARIAL_FLOATS = st.one_of(st.sampled_from(SPECIAL_FLOATS), st.floats(allow_nan=True, allow_infinity=True),
                                st.floats(-50.0, 50.0))
_PERCENT = st.integers(0, 99)


def adversarial_floats() -> st.SearchStrategy[float]:
    """NaN, +-inf, 1e300, zero, negative, subnormal and arbitrary floats."""
    return _ADVERSARIAL_FLOATS


def _chance(draw: Callable, percent: int) -> bool:
    return percent > 0 and draw(_PERCENT) < percent


@st.composite
def frame_ids(draw, hostility: int = 3):
    """``odom`` (the planning frame) or, more often with higher hostility, ``""``, ``map``, ``base_link``."""
    if _chance(draw, (0, 10, 25, 60)[hostility]):
        return draw(st.sampled_from(FRAMES))
    return "odom"


def _to_stamp(t: float) -> genpy.Time:
    t = min(max(t, 0.0), UINT32_MAX + 0.999999999)  # negative stamps clamp to 0 (genpy.Time is unsigned)
    secs = int(math.floor(t))
    return genpy.Time(secs, min(int(round((t - secs) * 1e9)), 999_999_999))


STAMP_KINDS = ("now", "recent", "ahead", "far_future", "far_past", "zero", "negative", "max")


@st.composite
def stamps(draw, now: float, hostility: int = 3):
    """``(kind, genpy.Time)`` relative to the clock ``now`` (s): equal to it, recent, slightly ahead (within
    the nodes' 0.2 s tolerance or not), far in the future or past, zero, negative (clamped to 0), or the
    largest uint32 time."""
    if _chance(draw, (0, 20, 40, 80)[hostility]):
        kind = draw(st.sampled_from(STAMP_KINDS))
    else:
        kind = draw(st.sampled_from(("now", "recent", "recent")))
    if kind == "now":
        t = now
    elif kind == "recent":
        t = now - draw(st.floats(0.0, 0.3 if hostility == 0 else 0.7))
    elif kind == "ahead":
        t = now + draw(st.floats(0.0, 0.4))
    elif kind == "far_future":
        t = now + draw(st.sampled_from((1000.0, 1e6, 1e9)))
    elif kind == "far_past":
        t = now - draw(st.sampled_from((10.0, 1000.0, 1e6, 1e9)))
    elif kind == "zero":
        t = 0.0
    elif kind == "negative":
        t = -draw(st.floats(1e-9, 1e9))
    else:
        return kind, genpy.Time(UINT32_MAX, 999_999_999)
    return kind, _to_stamp(t)


# ------------------------------------------------------------------------------------------ mutations
@dataclass(frozen=True)
class Mutation:
    """Set the field at ``path`` (``agents[].radius``: ``index`` picks the element of every ``[]``;
    ``poses#``: resize the array by ``value``) to ``value``."""

    path: str
    index: int
    value: Any

    def __repr__(self) -> str:
        value = self.value if not isinstance(self.value, str) or len(self.value) < 12 else self.value[:8] + "..."
        return "%s[%d]=%r" % (self.path, self.index, value)


ODOMETRY_PATHS = (
    "pose.pose.position.x", "pose.pose.position.y", "pose.pose.position.z", "pose.pose.orientation.x",
    "pose.pose.orientation.y", "pose.pose.orientation.z", "pose.pose.orientation.w", "twist.twist.linear.x",
    "twist.twist.linear.y", "twist.twist.angular.z", "pose.covariance[]", "pose.covariance#",
    "twist.covariance[]", "child_frame_id",
)
POSE_ARRAY_PATHS = ("poses[].position.x", "poses[].position.y", "poses[].position.z", "poses[].orientation.z",
                    "poses[].orientation.w", "poses#")
AGENT_ARRAY_PATHS = (
    "agents[].id", "agents[].type", "agents[].pose.position.x", "agents[].pose.position.y",
    "agents[].pose.orientation.z", "agents[].twist.linear.x", "agents[].twist.linear.y", "agents[].radius",
    "agents[].position_covariance[]", "agents[].position_covariance#", "agents[].velocity_covariance[]",
    "agents[].velocity_covariance#", "agents#",
)
PREDICTION_ARRAY_PATHS = (
    "predictions[].id", "predictions[].radius", "predictions[].dt", "predictions[].steps",
    "predictions[].weights[]", "predictions[].weights#", "predictions[].means[]", "predictions[].means#",
    "predictions[].covariances[]", "predictions[].covariances#", "predictions#",
)
_INT_FIELDS = ("id", "steps")
_STR_FIELDS = ("type", "child_frame_id")


_LENGTHS = st.sampled_from(LENGTH_CHANGES)
_INTS = st.one_of(st.sampled_from(SPECIAL_INTS), st.integers(-5, 30))
_STRINGS = st.sampled_from(SPECIAL_STRINGS)
_INDICES = st.integers(0, 2 ** 16)


def _values_for(path: str) -> st.SearchStrategy[Any]:
    last = path.rsplit(".", 1)[-1]
    if last.endswith("#"):
        return _LENGTHS
    if last in _INT_FIELDS:
        return _INTS
    if last in _STR_FIELDS:
        return _STRINGS
    return _ADVERSARIAL_FLOATS


@st.composite
def mutations(draw, paths: Sequence[str], hostility: int = 3):
    """A list of :class:`Mutation` of fields in ``paths``: none (a well-formed message) or, with higher
    ``hostility``, more often and more of them."""
    if not _chance(draw, (0, 20, 50, 90)[hostility]):
        return []
    out = []
    for _ in range(draw(st.integers(1, (1, 2, 3, 6)[hostility]))):
        path = draw(st.sampled_from(paths))
        out.append(Mutation(path, draw(_INDICES), draw(_values_for(path))))
    return out


_MESSAGE_ARRAYS = ("agents", "poses", "predictions")


def _resize(items: list, change: int, messages: bool) -> list:
    if change < 0:
        return items[:max(len(items) + change, 0)]
    if not items:
        return [] if messages else [0.0] * change
    return items + [copy.deepcopy(items[(k % len(items))]) for k in range(change)]


def apply_mutation(msg: Any, mutation: Mutation) -> None:
    """Apply ``mutation`` to ``msg`` in place (a path through an empty array does nothing)."""
    obj = msg
    parts = mutation.path.split(".")
    for part in parts[:-1]:
        if part.endswith("[]"):
            items = getattr(obj, part[:-2])
            if not len(items):
                return
            obj = items[mutation.index % len(items)]
        else:
            obj = getattr(obj, part)
    last = parts[-1]
    if last.endswith("#"):
        name = last[:-1]
        setattr(obj, name, _resize(list(getattr(obj, name)), int(mutation.value), name in _MESSAGE_ARRAYS))
    elif last.endswith("[]"):
        items = list(getattr(obj, last[:-2]))
        if items:
            items[mutation.index % len(items)] = mutation.value
            setattr(obj, last[:-2], items)
    else:
        setattr(obj, last, mutation.value)


# ------------------------------------------------------------------------------------------ the world
@dataclass(frozen=True)
class Crowd:
    """The pedestrians of a case: ``n`` agents from ``seed``, walking at constant velocity from ``t0``."""

    seed: int
    n: int
    t0: float
    id_base: int = 0

    def state(self, t: float, detail: int = 0) -> Tuple[np.ndarray, np.ndarray, np.random.RandomState]:
        """Positions [n, 2] and velocities [n, 2] at clock ``t`` and a generator for message ``detail``."""
        rng = np.random.RandomState(self.seed)
        p0 = np.column_stack([rng.uniform(-5.0, 35.0, self.n), rng.uniform(-3.0, 3.0, self.n)])
        v = np.column_stack([rng.uniform(-1.5, 1.5, self.n), rng.uniform(-0.3, 0.3, self.n)])
        elapsed = min(max(t - self.t0, 0.0), 60.0)
        return p0 + v * elapsed, v, np.random.RandomState((self.seed + 7919 * (detail + 1)) % 2 ** 32)

    def ids(self) -> List[int]:
        return [self.id_base + k for k in range(self.n)]


def _header(stamp: genpy.Time, frame_id: str) -> Any:
    from std_msgs.msg import Header

    return Header(stamp=stamp, frame_id=frame_id)


def _pose(x: float, y: float, yaw: float = 0.0) -> Pose:
    return Pose(position=Point(float(x), float(y), 0.0),
                orientation=Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)))


def _built(msg: Any, muts: List[Mutation]) -> Any:
    for m in muts:
        apply_mutation(msg, m)
    return msg


@st.composite
def odometries(draw, now: float = 100.0, hostility: int = 3, robot: Optional[Sequence[float]] = None):
    """``(note, nav_msgs/Odometry)`` of a robot near the reference path, stamped relative to ``now``."""
    if robot is None:
        robot = (draw(st.floats(-2.0, 32.0)), draw(st.floats(-2.5, 2.5)), draw(st.floats(-math.pi, math.pi)),
                 draw(st.floats(0.0, 1.5)), draw(st.floats(-1.0, 1.0)))
    x, y, yaw, v, w = robot
    kind, stamp = draw(stamps(now, hostility))
    frame = draw(frame_ids(hostility))
    muts = draw(mutations(ODOMETRY_PATHS, hostility))
    msg = conversions.odometry(0.0, [x, y, yaw, v, w], frame_id=frame)
    msg.header.stamp = stamp
    return "%s %r %s" % (kind, frame, muts), _built(msg, muts)


@st.composite
def pose_arrays(draw, now: float = 100.0, hostility: int = 3, crowd: Optional[Crowd] = None, detail: int = 0):
    """``(note, geometry_msgs/PoseArray)``: unlabelled detections of ``crowd`` (missed ones, clutter, noise)."""
    if crowd is None:
        crowd = Crowd(draw(st.integers(0, UINT32_MAX)), draw(agent_counts()), now)
    positions, _, rng = crowd.state(now, detail)
    seen = positions[rng.uniform(size=crowd.n) < 0.9]
    seen = seen + rng.normal(0.0, 0.05, seen.shape)
    clutter = np.column_stack([rng.uniform(-5.0, 35.0, 2), rng.uniform(-3.0, 3.0, 2)])[:rng.randint(0, 3)]
    points = np.vstack([seen, clutter])
    kind, stamp = draw(stamps(now, hostility))
    frame = draw(frame_ids(hostility))
    muts = draw(mutations(POSE_ARRAY_PATHS, hostility))
    msg = PoseArray(header=_header(stamp, frame), poses=[_pose(p[0], p[1]) for p in points])
    return "%s %r %d poses %s" % (kind, frame, len(points), muts), _built(msg, muts)


@st.composite
def agent_arrays(draw, now: float = 100.0, hostility: int = 3, crowd: Optional[Crowd] = None, detail: int = 0,
                 covariances: bool = True):
    """``(note, dra_mppi_ros/AgentArray)`` of ``crowd`` (ids, poses, velocities, radii, covariances or the
    all-zero "unknown")."""
    if crowd is None:
        crowd = Crowd(draw(st.integers(0, UINT32_MAX)), draw(agent_counts()), now)
    positions, velocities, rng = crowd.state(now, detail)
    ids = crowd.ids()
    agents = []
    for k in range(crowd.n):
        if covariances:
            pc, vc = rng.uniform(0.001, 0.05), rng.uniform(0.01, 0.3)
            pcov, vcov = [pc, 0.0, 0.0, pc], [vc, 0.0, 0.0, vc]
        else:
            pcov = vcov = [0.0] * 4
        vx, vy = velocities[k]
        agents.append(Agent(id=ids[k], type="pedestrian", pose=_pose(positions[k, 0], positions[k, 1],
                                                                     math.atan2(vy, vx)),
                            twist=Twist(linear=Vector3(float(vx), float(vy), 0.0), angular=Vector3()),
                            radius=0.3, position_covariance=pcov, velocity_covariance=vcov))
    kind, stamp = draw(stamps(now, hostility))
    frame = draw(frame_ids(hostility))
    muts = draw(mutations(AGENT_ARRAY_PATHS, hostility))
    msg = AgentArray(header=_header(stamp, frame), agents=agents)
    return "%s %r %d agents %s" % (kind, frame, crowd.n, muts), _built(msg, muts)


@st.composite
def prediction_arrays(draw, now: float = 100.0, hostility: int = 3, crowd: Optional[Crowd] = None, detail: int = 0):
    """``(note, dra_mppi_ros/PredictionArray)``: constant-velocity mixtures of ``crowd`` over ``steps``
    (mostly 10, the fuzzed planner's horizon; also 0, 1, 20, 2**31, 2**32 - 1) of ``dt`` (mostly 0.2 s;
    also 0, negative, NaN, inf, 1e300); the arrays have the length ``steps`` asks for up to 40 steps."""
    if crowd is None:
        crowd = Crowd(draw(st.integers(0, UINT32_MAX)), draw(agent_counts()), now)
    odd = _chance(draw, (0, 20, 40, 70)[hostility])
    steps = draw(st.sampled_from(PREDICTION_STEPS if odd else (10, 10, 10, 20)))
    dt = draw(st.sampled_from(PREDICTION_DTS)) if odd else 0.2
    modes = draw(st.sampled_from((1, 1, 1, 2, 3) if hostility < 2 else (1, 1, 2, 3, 8)))
    positions, velocities, rng = crowd.state(now, detail)
    length = min(steps, 40)
    step_dt = dt if math.isfinite(dt) and 0.0 < abs(dt) < 10.0 else 0.2
    times = step_dt * np.arange(1, length + 1)
    turn = rng.normal(0.0, 0.3, (crowd.n, modes))  # each mode turns the agent's velocity a little
    c, s = np.cos(turn), np.sin(turn)
    vel = np.stack([c * velocities[:, None, 0] - s * velocities[:, None, 1],
                    s * velocities[:, None, 0] + c * velocities[:, None, 1]], axis=-1)  # [n, modes, 2]
    means = positions[:, None, None, :] + times[None, None, :, None] * vel[:, :, None, :]  # [n, modes, T, 2]
    covs = np.zeros((crowd.n, modes, length, 2, 2))
    covs[..., 0, 0] = covs[..., 1, 1] = 0.01 + 0.09 * times ** 2
    weights = rng.dirichlet(np.ones(modes), crowd.n) if crowd.n else np.zeros((0, modes))
    means = means.reshape(crowd.n, modes * length * 2).tolist()
    covs = covs.reshape(crowd.n, modes * length * 4).tolist()
    items = [Prediction(id=i, radius=0.3, dt=dt, steps=steps, weights=w, means=m, covariances=cv)
             for i, w, m, cv in zip(crowd.ids(), weights.tolist(), means, covs)]
    kind, stamp = draw(stamps(now, hostility))
    frame = draw(frame_ids(hostility))
    muts = draw(mutations(PREDICTION_ARRAY_PATHS, hostility))
    msg = PredictionArray(header=_header(stamp, frame), predictions=items)
    return ("%s %r %d agents x %d modes, steps %d dt %r %s" % (kind, frame, crowd.n, modes, steps, dt, muts),
            _built(msg, muts))


@st.composite
def agent_counts(draw):
    """Agents in a case: 0-4 in most, 5-40 in some, 100-1000 in about 3 % (1000 itself in about 2 %)."""
    bucket = draw(_PERCENT)
    if bucket < 80:
        return draw(st.integers(0, 4))
    if bucket < 97:
        return draw(st.integers(5, 40))
    if bucket < 98:
        return draw(st.integers(100, 999))
    return 1000


# ------------------------------------------------------------------------------------------ cases
class Event:
    """One thing that happens at ROS time ``clock``: a message arrives (``message``) or a timer fires.
    (Not a dataclass: hypothesis prints a falsifying example with ``repr``, not field by field.)"""

    def __init__(self, kind: str, clock: float, message: Any = None, note: str = ""):
        self.kind, self.clock, self.message, self.note = kind, clock, message, note

    def __repr__(self) -> str:
        return "%.9g %s%s" % (self.clock, self.kind, (" " + self.note) if self.note else "")


class FuzzCase:
    """The events of one example and the nodes' set-up; ``repr`` lists them (one per line).

    ``transform``: a map -> odom transform in the nodes' tf buffers (x, y, yaw, stamp, static) or None.
    """

    def __init__(self, events: List[Event], hostility: int = 0, agents: int = 0,
                 predictor_config: Optional[Dict[str, Any]] = None,
                 transform: Optional[Tuple[float, float, float, float, bool]] = None, markers: bool = False):
        self.events, self.hostility, self.agents = events, hostility, agents
        self.predictor_config = dict(predictor_config or {})
        self.transform, self.markers = transform, markers

    def __repr__(self) -> str:
        head = "FuzzCase(hostility=%d, agents=%d, predictor=%r, map->odom=%r, markers=%s" % (
            self.hostility, self.agents, self.predictor_config, self.transform, self.markers)
        return head + "".join("\n  %r" % e for e in self.events) + ")"


def _clock_step(draw: Callable, t: float, hostility: int) -> Tuple[float, str]:
    """The next clock value after ``t``: mostly a little later; sometimes backwards (a sim reset)."""
    if _chance(draw, (2, 4, 6, 10)[hostility]):
        back = draw(st.sampled_from((0.0005, 0.5, 95.0, t)))
        return max(t - back, 0.0), "jump back %.9g s" % back
    advance = draw(st.sampled_from((0.0, 0.01, 0.05, 0.1, 0.1, 0.1, 0.2, 0.2, 0.3, 0.5, 1.0, 3.0)))
    return min(t + advance, float(UINT32_MAX)), ""


@st.composite
def fuzz_cases(draw, max_events: int = 16):
    """One :class:`FuzzCase`: 1 to ``max_events`` events of :data:`EVENT_KINDS` at clock times that mostly
    advance, messages about one crowd (so tracks confirm and predictions cover agents near the robot).
    Detections are labelled (AgentArray) or unlabelled (PoseArray) event by event, each kind to its tracker."""
    hostility = draw(st.integers(0, 3))
    t = draw(st.sampled_from(START_TIMES))
    n = draw(agent_counts())
    bases = (0, 0, 0, 1000) if hostility < 2 else (0,) * 5 + (1000, 2 ** 63 - 2, UINT64_MAX - 1000)
    id_base = draw(st.sampled_from(bases))
    crowd = Crowd(draw(st.integers(0, UINT32_MAX)), n, t, min(id_base, UINT64_MAX - n))
    robot = (draw(st.floats(-2.0, 32.0)), draw(st.floats(-2.5, 2.5)), draw(st.floats(-math.pi, math.pi)),
             draw(st.floats(0.0, 1.5)), draw(st.floats(-1.0, 1.0)))
    transform = None
    if _chance(draw, 30):
        transform = (draw(st.one_of(st.floats(-10.0, 10.0), st.sampled_from((1e300, -1e300, 0.0)))),
                     draw(st.floats(-10.0, 10.0)), draw(st.floats(-math.pi, math.pi)), t, draw(st.booleans()))
    predictor = {"name": draw(st.sampled_from(("constant_velocity", "constant_velocity", "markov_chain"))),
                 "horizon": draw(st.sampled_from((10, 10, 10, 20, 1, 3)))}
    events = []
    for k in range(draw(st.integers(1, max_events))):
        if k:
            t, jump = _clock_step(draw, t, hostility)
        else:
            jump = ""
        kind = draw(st.sampled_from(EVENT_KINDS))
        message, note = None, jump
        x, y, yaw, v, w = robot
        rx = x + v * math.cos(yaw) * min(max(t - crowd.t0, 0.0), 60.0)
        ry = y + v * math.sin(yaw) * min(max(t - crowd.t0, 0.0), 60.0)
        if kind == "cycle":
            note, message = draw(odometries(t, hostility, (rx, ry, yaw, v, w)))
            events.append(Event("odom", t, message, (jump + "; " if jump else "") + "cycle " + note))
            if draw(st.booleans()):
                note, message = draw(prediction_arrays(t, hostility, crowd, k))
                events.append(Event("predictions", t, message, note))
            else:
                events.append(Event("predict", t))
            kind, message, note = "control", None, ""
        elif kind == "odom":
            note, message = draw(odometries(t, hostility, (rx, ry, yaw, v, w)))
        elif kind == "predictions":
            note, message = draw(prediction_arrays(t, hostility, crowd, k))
        elif kind == "detections":
            labelled = draw(st.booleans())
            kind = "labelled" if labelled else "unlabelled"
            strategy = agent_arrays(t, hostility, crowd, k, covariances=False) if labelled else pose_arrays(
                t, hostility, crowd, k)
            note, message = draw(strategy)
        elif kind == "ground_truth":
            note, message = draw(agent_arrays(t, hostility, crowd, k, covariances=False))
        elif kind == "tracked":
            note, message = draw(agent_arrays(t, hostility, crowd, k))
        if jump and message is not None:
            note = jump + "; " + note
        events.append(Event(kind, t, message, note))
    return FuzzCase(events, hostility, n, predictor, transform, draw(st.booleans()))


def nominal_case(t0: float = 100.0, agents: int = 3, steps: int = 6) -> FuzzCase:
    """A well-formed pipeline without hypothesis: every 0.1 s odometry, labelled detections (tracker ->
    predictor), the predictor's timer (-> planner), a control step and a watchdog check."""
    crowd = Crowd(1, agents, t0)
    events = []
    for k in range(steps):
        t = t0 + 0.1 * k
        positions, velocities, _ = crowd.state(t, k)
        events.append(Event("odom", t, conversions.odometry(t, [1.0 + 0.1 * k, 0.0, 0.0, 1.0, 0.0])))
        snapshot = AgentArray(header=conversions.header(t, "odom"), agents=[
            Agent(id=i, type="pedestrian", pose=_pose(*positions[i]), twist=Twist(linear=Vector3(*velocities[i], 0.0)),
                  radius=0.3, position_covariance=[0.0] * 4, velocity_covariance=[0.0] * 4) for i in range(agents)])
        events.append(Event("labelled", t, snapshot))
        events.append(Event("predict", t))
        events.append(Event("control", t))
        events.append(Event("watch", t))
    return FuzzCase(events, 0, agents, {"name": "constant_velocity", "horizon": 10})


# ------------------------------------------------------------------------------------------ the checker
class Sink:
    """Stands in for a ``rospy.Publisher``: serialises every message (as ``publish`` does, so a message that
    cannot be sent raises in the caller) and records the deserialised copy, in order, in ``log``."""

    def __init__(self, topic: str, log: List[Tuple[str, Any]], connections: int = 0):
        self.topic, self.log, self.connections = topic, log, connections
        self.messages: List[Any] = []

    def publish(self, message: Any) -> None:
        buff = io.BytesIO()
        message.serialize(buff)
        copy_ = type(message)()
        copy_.deserialize(buff.getvalue())
        self.messages.append(copy_)
        self.log.append((self.topic, copy_))

    def get_num_connections(self) -> int:
        return self.connections


def wire(message: Any) -> Tuple[Any, bool]:
    """``message`` as a subscriber gets it (serialised and deserialised) and True; the message itself and
    False when it cannot be serialised."""
    buff = io.BytesIO()
    try:
        message.serialize(buff)
    except Exception:  # noqa: BLE001 - genpy raises SerializationError, struct.error, TypeError, ...
        return message, False
    out = type(message)()
    out.deserialize(buff.getvalue())
    return out, True


class FuzzClock:
    """Replaces ``rospy.Time.now`` with ``t`` (s) inside ``with``; restores it after."""

    def __init__(self, t: float = 0.0):
        self.t = t
        self._saved: Any = None

    def now(self) -> rospy.Time:
        return rospy.Time.from_sec(self.t)

    def __enter__(self) -> FuzzClock:
        self._saved = rospy.Time.__dict__["now"]
        rospy.Time.now = staticmethod(self.now)
        return self

    def __exit__(self, *exc) -> None:
        rospy.Time.now = self._saved


class _FormatCheck(logging.Handler):
    """Formats every record (so a bad format string shows) and keeps nothing else."""

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.errors: List[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        try:
            record.getMessage()
        except Exception as exc:  # noqa: BLE001 - a log call that cannot format is what we look for
            self.errors.append("%s:%d %s: %s" % (record.pathname, record.lineno, type(exc).__name__, exc))

    def handleError(self, record: logging.LogRecord) -> None:  # noqa: N802 - logging's name
        self.errors.append("%s:%d unformattable" % (record.pathname, record.lineno))


@contextlib.contextmanager
def _logs_checked() -> Iterator[_FormatCheck]:
    """The nodes' (``rosout``) and the core's (``dra_mppi_ros``) records go to a :class:`_FormatCheck` only."""
    handler = _FormatCheck()
    saved = []
    for name in ("rosout", "dra_mppi_ros"):
        logger = logging.getLogger(name)
        saved.append((logger, logger.handlers[:], logger.propagate, logger.level))
        logger.handlers, logger.propagate = [handler], False
        logger.setLevel(logging.DEBUG)
    try:
        yield handler
    finally:
        for logger, handlers, propagate, level in saved:
            logger.handlers, logger.propagate = handlers, propagate
            logger.setLevel(level)


@contextlib.contextmanager
def _memory_guard(headroom: int = MEMORY_HEADROOM) -> Iterator[None]:
    """Limits the address space to the current size + ``headroom`` (Linux; elsewhere nothing)."""
    try:
        import resource

        with open("/proc/self/statm") as f:
            size = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = size + headroom
        for bound in (soft, hard):
            if bound != resource.RLIM_INFINITY:
                limit = min(limit, bound)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (ImportError, OSError, ValueError):
        yield
        return
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@dataclass
class Failure:
    """An exception that escaped ``callback`` at event ``event`` (or a conversion that raised the wrong kind).
    ``unserialisable``: the event's input could not have come over the wire (it was handed over as built)."""

    callback: str
    event: int
    error: str
    traceback: str
    signature: str
    unserialisable: bool = False


@dataclass
class CheckResult:
    """What :func:`check_one` saw: property violations and what was published."""

    crashes: List[Failure] = field(default_factory=list)
    conversion_errors: List[Failure] = field(default_factory=list)
    nonfinite_commands: List[str] = field(default_factory=list)
    zero_without_reason: List[str] = field(default_factory=list)
    nonfinite_status: List[str] = field(default_factory=list)
    unpaired_commands: List[str] = field(default_factory=list)
    log_errors: List[str] = field(default_factory=list)
    commands: int = 0
    zero_commands: int = 0
    statuses: Counter = field(default_factory=Counter)
    reasons: Counter = field(default_factory=Counter)
    callbacks: Counter = field(default_factory=Counter)
    raw_deliveries: int = 0
    forwarded: int = 0

    @property
    def violations(self) -> int:
        return (len(self.crashes) + len(self.conversion_errors) + len(self.nonfinite_commands)
                + len(self.zero_without_reason) + len(self.nonfinite_status) + len(self.unpaired_commands)
                + len(self.log_errors))

    @property
    def ok(self) -> bool:
        return self.violations == 0

    def describe(self) -> str:
        lines = []
        for f in self.crashes:
            lines.append("crash in %s at event %d: %s\n%s" % (f.callback, f.event, f.error, f.traceback))
        for f in self.conversion_errors:
            lines.append("prediction_array_to_mixture raised %s at event %d\n%s" % (f.error, f.event, f.traceback))
        for name in ("nonfinite_commands", "zero_without_reason", "nonfinite_status", "unpaired_commands",
                     "log_errors"):
            for text in getattr(self, name):
                lines.append("%s: %s" % (name.replace("_", " "), text))
        return "\n".join(lines) if lines else "all properties held"


_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _failure(callback: str, event: int, exc: BaseException, unserialisable: bool = False) -> Failure:
    frames = traceback.extract_tb(exc.__traceback__)
    inner = [f for f in frames if os.path.abspath(f.filename).startswith(_PACKAGE_DIR)
             and not f.filename.endswith("fuzzing.py")]
    where = inner[-1] if inner else (frames[-1] if frames else None)
    place = "%s:%d in %s" % (os.path.relpath(where.filename, os.path.dirname(_PACKAGE_DIR)), where.lineno,
                             where.name) if where is not None else "?"
    text = "%s: %s" % (type(exc).__name__, str(exc)[:300])
    return Failure(callback, event, text, "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
                   "%s in %s at %s%s" % (type(exc).__name__, callback, place,
                                         " [unserialisable input]" if unserialisable else ""), unserialisable)


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|nan|inf)", re.IGNORECASE)


def reason_kind(reason: str) -> str:
    """``reason`` with its numbers replaced by ``#`` (so reasons group by kind), at most 110 characters."""
    text = _NUMBER.sub("#", reason)
    return text if len(text) <= 110 else text[:107] + "..."


_STATUS_FLOATS = ("compute_time", "temperature", "eta", "min_cost", "cp_first", "cp_max", "prediction_age")


def _twist_values(tw: Twist) -> Tuple[float, ...]:
    return (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z)


_DEFAULT: Dict[str, Any] = {}


def default_planner() -> Any:
    """The planner :func:`check_one` drives unless given one: built once from :data:`FUZZ_PLANNER_CONFIG`."""
    if "planner" not in _DEFAULT:
        import torch

        from dra_mppi_ros.planning import make_planner, validate_planner_config

        torch.set_num_threads(1)
        config = validate_planner_config(copy.deepcopy(FUZZ_PLANNER_CONFIG))
        _DEFAULT["config"], _DEFAULT["planner"] = config, make_planner(config)
    return _DEFAULT["planner"]


def _frames(case: FuzzCase) -> Any:
    import tf2_ros

    from dra_mppi_ros.ros.guards import FrameResolver

    buffer = tf2_ros.BufferCore(rospy.Duration(10.0))
    if case.transform is not None:
        x, y, yaw, stamp, static = case.transform
        tf = TransformStamped()
        # tf2_py (0.7.6) crashes the process when it stores or returns a transform stamped at or after 2**31 s;
        # this set-up transform stays below (the nodes' own lookups at the messages' stamps are what is tested)
        tf.header.frame_id, tf.child_frame_id = "odom", "map"
        tf.header.stamp = _to_stamp(min(stamp, TF_TIME_LIMIT - 1.0))
        tf.transform.translation = Vector3(x, y, 0.0)
        tf.transform.rotation = Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
        if static:
            buffer.set_transform_static(tf, "fuzz")
        else:
            buffer.set_transform(tf, "fuzz")
    return FrameResolver("odom", buffer=buffer, listen=False)


class _Harness:
    """The nodes of one case, their fake publishers and the bookkeeping of :func:`check_one`."""

    def __init__(self, case: FuzzCase, planner: Any, config: Dict[str, Any], result: CheckResult,
                 progress: Optional[Callable[[int, str], None]] = None):
        from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA, PlannerNode

        self.case, self.result = case, result
        self.log: List[Tuple[str, Any]] = []
        self.event, self.progress = -1, progress
        self.unserialisable = False  # the current event's input could not be serialised
        connections = 1 if case.markers else 0
        self.planner = PlannerNode(PLANNER_NODE_SCHEMA.validate({}), config, planner=planner, connect=False,
                                   frames=_frames(case))
        self.planner.cmd_pub = Sink("cmd_vel", self.log)
        self.planner.status_pub = Sink("planner/status", self.log)
        self.planner.plan_pub = Sink("planner/plan", self.log)
        self.planner.marker_pub = Sink("planner/markers", self.log, connections)
        self._trackers: Dict[str, Any] = {}
        self._predictor: Any = None

    def tracker(self, kind: str) -> Any:
        """The tracker node for ``kind`` (unlabelled, labelled, ground_truth: the relay), built on first use."""
        if kind not in self._trackers:
            from dra_mppi_ros.ros.tracker_node import TRACKER_NODE_SCHEMA, TrackerNode
            from dra_mppi_ros.tracking import TRACKER_SCHEMA

            node = TrackerNode(TRACKER_NODE_SCHEMA.validate({}), TRACKER_SCHEMA.validate({}),
                               "labelled" if kind == "labelled" else "unlabelled", relay=kind == "ground_truth",
                               connect=False, frames=_frames(self.case))
            node.pub = Sink("pedestrians/tracked", self.log)
            node.marker_pub = Sink("pedestrians/tracked/markers", self.log, 1 if self.case.markers else 0)
            self._trackers[kind] = node
        return self._trackers[kind]

    def predictor(self) -> Any:
        if self._predictor is None:
            from dra_mppi_ros.prediction import PREDICTOR_SCHEMA
            from dra_mppi_ros.ros.predictor_node import PREDICTOR_NODE_SCHEMA, PredictorNode

            node = PredictorNode(PREDICTOR_NODE_SCHEMA.validate({}),
                                 PREDICTOR_SCHEMA.validate(copy.deepcopy(self.case.predictor_config)), connect=False)
            node.pub = Sink("pedestrians/predictions", self.log)
            self._predictor = node
        return self._predictor

    def call(self, name: str, callback: Callable[[Any], None], arg: Any) -> None:
        self.result.callbacks[name] += 1
        if self.progress is not None:
            self.progress(self.event, name + (" [unserialisable input]" if self.unserialisable else ""))
        try:
            callback(arg)
        except Exception as exc:  # noqa: BLE001 - what escapes a callback is the finding
            self.result.crashes.append(_failure(name, self.event, exc, self.unserialisable))

    def deliver(self, message: Any) -> Any:
        delivered, via_wire = wire(message)
        if not via_wire:
            self.result.raw_deliveries += 1
            self.unserialisable = True
        return delivered

    def check_conversion(self, msg: PredictionArray) -> None:
        horizon, dt = self.planner.planner.horizon, self.planner.planner.dt
        for args in ((horizon, dt), (None, None)):
            try:
                conversions.prediction_array_to_mixture(msg, *args)
            except conversions.MessageError:
                pass
            except Exception as exc:  # noqa: BLE001 - anything but MessageError breaks the contract
                self.result.conversion_errors.append(_failure("prediction_array_to_mixture", self.event, exc,
                                                              self.unserialisable))

    def predictions(self, msg: PredictionArray) -> None:
        self.check_conversion(msg)
        self.call("planner._predictions", self.planner._predictions, msg)

    def forward(self, sink: Sink, start: int, to: Callable[[Any], None]) -> None:
        for msg in sink.messages[start:]:
            self.result.forwarded += 1
            to(msg)

    def tracked(self, msg: AgentArray) -> None:
        self.call("predictor._tracked", self.predictor()._tracked, msg)

    def run(self, clock: FuzzClock) -> None:
        for index, ev in enumerate(self.case.events):
            self.event, self.unserialisable = index, False
            clock.t = ev.clock
            kind = ev.kind
            if kind == "odom":
                self.call("planner._odometry", self.planner._odometry, self.deliver(ev.message))
            elif kind == "predictions":
                self.predictions(self.deliver(ev.message))
            elif kind == "control":
                self.call("planner._control_step", self.planner._control_step, None)
            elif kind == "watch":
                self.call("planner._watch", self.planner._watch, None)
            elif kind in ("unlabelled", "labelled", "ground_truth"):
                node = self.tracker(kind)
                callback = {"unlabelled": node._unlabelled, "labelled": node._labelled,
                            "ground_truth": node._relay}[kind]
                start = len(node.pub.messages)
                self.call("tracker._%s" % ("relay" if kind == "ground_truth" else kind), callback,
                          self.deliver(ev.message))
                self.forward(node.pub, start, self.tracked)
            elif kind == "tracked":
                self.tracked(self.deliver(ev.message))
            elif kind == "predict":
                node = self.predictor()
                start = len(node.pub.messages)
                self.call("predictor._tick", node._tick, None)
                self.forward(node.pub, start, self.predictions)
            else:
                raise ValueError("unknown event kind %r" % kind)

    def check_outputs(self) -> None:
        r = self.result
        log = self.log
        for i, (topic, msg) in enumerate(log):
            if topic == "planner/status":
                bad = [name for name in _STATUS_FLOATS if not math.isfinite(getattr(msg, name))]
                bad += ["command"] if not all(math.isfinite(v) for v in _twist_values(msg.command)) else []
                if bad or msg.status not in STATUS_NAMES:
                    r.nonfinite_status.append("status %d %r: %s" % (msg.status, msg.reason, ", ".join(
                        "%s=%r" % (b, getattr(msg, b)) for b in bad) or "unknown status code"))
                r.statuses[STATUS_NAMES.get(msg.status, str(msg.status))] += 1
                r.reasons["%s: %s" % (STATUS_NAMES.get(msg.status, msg.status), reason_kind(msg.reason))] += 1
            if topic != "cmd_vel":
                continue
            r.commands += 1
            values = _twist_values(msg)
            if not all(math.isfinite(v) for v in values):
                r.nonfinite_commands.append("cmd_vel %r" % (values,))
            status = log[i + 1][1] if i + 1 < len(log) and log[i + 1][0] == "planner/status" else None
            if status is None:
                r.unpaired_commands.append("cmd_vel %r (publication %d) not followed by a status" % (values, i))
                continue
            if msg.linear.x == 0.0 and msg.angular.z == 0.0:
                r.zero_commands += 1
                if not status.reason.strip():
                    r.zero_without_reason.append("zero cmd_vel with status %d and reason %r" % (status.status,
                                                                                                 status.reason))


def check_one(example: FuzzCase, planner: Optional[Any] = None, config: Optional[Dict[str, Any]] = None,
              memory_headroom: int = MEMORY_HEADROOM,
              progress: Optional[Callable[[int, str], None]] = None) -> CheckResult:
    """Drive the planner, tracker and predictor nodes through ``example`` and check the properties (module
    docstring). ``planner``: the planner the node drives (default: :func:`default_planner`, reset first);
    ``config``: its validated configuration (default: ``planner.config``); ``progress(event, callback)`` is
    called before every callback. A crash of the interpreter itself (a segfault in an extension) ends the
    process: :class:`IsolatedChecker` survives those."""
    if planner is None:
        planner = default_planner()
    if config is None:
        config = getattr(planner, "config", None) or _DEFAULT.get("config") or FUZZ_PLANNER_CONFIG
    result = CheckResult()
    planner.reset()
    start = example.events[0].clock if example.events else 0.0
    with FuzzClock(start) as clock, _logs_checked() as logs, _memory_guard(memory_headroom):
        harness = _Harness(example, planner, config, result, progress)
        harness.run(clock)
    harness.check_outputs()
    result.log_errors.extend(logs.errors)
    return result


_FAULT_FRAME = re.compile(r'File "([^"]+)", line (\d+) in (\S+)')


def _native_failure(status: int, progress: str, stderr: str, timeout: Optional[float] = None) -> Failure:
    """The :class:`Failure` of a worker that died (``status`` from ``waitpid``; killed after ``timeout`` s
    when that is given) after ``progress`` lines (``event callback``), with its ``stderr`` (faulthandler's
    Python stack first)."""
    if timeout is not None:
        how = "no result after %.0f s" % timeout
    elif os.WIFSIGNALED(status):
        try:
            how = signal.Signals(os.WTERMSIG(status)).name
        except ValueError:
            how = "signal %d" % os.WTERMSIG(status)
    else:
        how = "exit status %d" % os.WEXITSTATUS(status)
    last = progress.strip().splitlines()[-1].split(" ", 1) if progress.strip() else ["-1", "setup"]
    event, callback = int(last[0]), last[1] if len(last) > 1 else "?"
    place = "?"
    for path, line, func in _FAULT_FRAME.findall(stderr):
        if os.path.abspath(path).startswith(_PACKAGE_DIR) and not path.endswith("fuzzing.py"):
            place = "%s:%s in %s" % (os.path.relpath(path, os.path.dirname(_PACKAGE_DIR)), line, func)
            break
    kind = "hang" if timeout is not None else "native crash"
    lines = [line for line in stderr.splitlines() if not line.startswith("Extension modules:")]
    text = "\n".join(lines[:25] + (["  ... %d more lines" % (len(lines) - 25)] if len(lines) > 25 else []))
    return Failure(callback, event, "%s (%s)" % (kind, how), text or "(no output)",
                   "%s (%s) in %s at %s" % (kind, how, callback, place))


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _send(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    _write_all(fd, struct.pack("<Q", len(data)) + data)


def _read_exact(fd: int, size: int, deadline: Optional[float]) -> Optional[bytes]:
    """``size`` bytes from ``fd``; None at end of file; raises TimeoutError after ``deadline``."""
    chunks, left = [], size
    while left:
        if deadline is not None:
            ready, _, _ = select.select([fd], [], [], max(deadline - time.monotonic(), 0.0))
            if not ready:
                raise TimeoutError
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _receive(fd: int, deadline: Optional[float] = None) -> Any:
    head = _read_exact(fd, 8, deadline)
    if head is None:
        return None
    data = _read_exact(fd, struct.unpack("<Q", head)[0], deadline)
    return None if data is None else pickle.loads(data)


class IsolatedChecker:
    """Runs :func:`check_one` in a forked worker process (POSIX; elsewhere in-process), case after case: a
    crash that kills the interpreter (a segfault or abort in an extension such as tf2) or a case that runs
    longer than ``timeout`` s becomes a reported crash, with faulthandler's Python stack, and the next case
    gets a fresh worker, forked again from this (warm) process. Build the planner before the first case
    (:func:`default_planner`) so that every worker inherits it. Use as a context manager or call
    :meth:`close`."""

    def __init__(self, planner: Optional[Any] = None, config: Optional[Dict[str, Any]] = None,
                 memory_headroom: int = MEMORY_HEADROOM, timeout: Optional[float] = 300.0):
        self.planner = planner if planner is not None else default_planner()
        self.config, self.memory_headroom, self.timeout = config, memory_headroom, timeout
        self._pid: Optional[int] = None
        self._to_worker = self._from_worker = -1
        self._progress = tempfile.TemporaryFile()
        self._stderr = tempfile.TemporaryFile()
        self.workers = 0

    def __enter__(self) -> IsolatedChecker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self) -> None:
        to_read, to_write = os.pipe()
        from_read, from_write = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the worker: serve cases until the pipe closes; never return into the caller's stack
            code = 0
            try:
                os.close(to_write)
                os.close(from_read)
                os.dup2(self._stderr.fileno(), 2)
                faulthandler.enable(file=2, all_threads=False)
                self._serve(to_read, from_write)
            except BaseException:  # noqa: BLE001 - reported to the parent as the worker's death
                code = 3
                with contextlib.suppress(Exception):
                    os.write(2, traceback.format_exc().encode())
            finally:
                os._exit(code)
        os.close(to_read)
        os.close(from_write)
        self._pid, self._to_worker, self._from_worker = pid, to_write, from_read
        self.workers += 1

    def _serve(self, requests: int, replies: int) -> None:
        progress = self._progress.fileno()

        def note(event: int, name: str) -> None:
            os.write(progress, b"%d %s\n" % (event, name.encode()))

        while True:
            case = _receive(requests)
            if case is None:
                return
            for fd in (progress, 2):
                os.ftruncate(fd, 0)
                os.lseek(fd, 0, os.SEEK_SET)
            _send(replies, check_one(case, self.planner, self.config, self.memory_headroom, progress=note))

    def _stop(self, kill: bool = False) -> int:
        """Ends the worker; its ``waitpid`` status."""
        if kill:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self._pid, signal.SIGKILL)
        for fd in (self._to_worker, self._from_worker):
            with contextlib.suppress(OSError):
                os.close(fd)
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        return status

    def check(self, example: FuzzCase) -> CheckResult:
        if not hasattr(os, "fork"):
            return check_one(example, self.planner, self.config, self.memory_headroom)
        if self._pid is None:
            self._start()
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        result, hung = None, False
        try:
            _send(self._to_worker, example)
            result = _receive(self._from_worker, deadline)
        except TimeoutError:
            hung = True
        except BrokenPipeError:  # the worker died before it read the case
            pass
        if isinstance(result, CheckResult):
            return result
        status = self._stop(kill=hung)
        self._progress.seek(0)
        self._stderr.seek(0)
        failure = _native_failure(status, self._progress.read().decode(errors="replace"),
                                  self._stderr.read().decode(errors="replace"), self.timeout if hung else None)
        result = CheckResult()
        result.crashes.append(failure)
        return result

    def close(self) -> None:
        if self._pid is not None:
            with contextlib.suppress(OSError):
                os.close(self._to_worker)
            self._stop()
        self._progress.close()
        self._stderr.close()


def check_isolated(example: FuzzCase, planner: Optional[Any] = None, config: Optional[Dict[str, Any]] = None,
                   memory_headroom: int = MEMORY_HEADROOM, timeout: Optional[float] = 300.0) -> CheckResult:
    """:func:`check_one` of one case in a forked worker (see :class:`IsolatedChecker`)."""
    with IsolatedChecker(planner, config, memory_headroom, timeout) as checker:
        return checker.check(example)


# ------------------------------------------------------------------------------------------ the run
@dataclass
class FuzzSummary:
    """Counts over many :func:`check_one` results."""

    examples: int = 0
    failing_examples: int = 0
    crashes: int = 0
    conversion_errors: int = 0
    unserialisable_failures: int = 0  # crashes and conversion errors on inputs no subscriber can receive
    nonfinite_commands: int = 0
    zero_without_reason: int = 0
    nonfinite_status: int = 0
    unpaired_commands: int = 0
    log_errors: int = 0
    commands: int = 0
    zero_commands: int = 0
    raw_deliveries: int = 0
    forwarded: int = 0
    max_agents: int = 0
    large_cases: int = 0
    signatures: Counter = field(default_factory=Counter)
    first: Dict[str, Tuple[str, str]] = field(default_factory=dict)  # signature -> (case repr, traceback)
    statuses: Counter = field(default_factory=Counter)
    reasons: Counter = field(default_factory=Counter)
    callbacks: Counter = field(default_factory=Counter)
    hostility: Counter = field(default_factory=Counter)
    workers: int = 0
    other_violations: List[str] = field(default_factory=list)

    def add(self, case: FuzzCase, result: CheckResult) -> None:
        self.examples += 1
        self.failing_examples += not result.ok
        self.crashes += len(result.crashes)
        self.conversion_errors += len(result.conversion_errors)
        for name in ("nonfinite_commands", "zero_without_reason", "nonfinite_status", "unpaired_commands",
                     "log_errors"):
            items = getattr(result, name)
            setattr(self, name, getattr(self, name) + len(items))
            if items and len(self.other_violations) < 5:
                self.other_violations.append("%s: %s\n%r" % (name.replace("_", " "), items[0], case))
        self.commands += result.commands
        self.zero_commands += result.zero_commands
        self.raw_deliveries += result.raw_deliveries
        self.forwarded += result.forwarded
        self.max_agents = max(self.max_agents, case.agents)
        self.large_cases += case.agents >= 100
        self.hostility[case.hostility] += 1
        for failure in result.crashes + result.conversion_errors:
            self.unserialisable_failures += failure.unserialisable or "[unserialisable input]" in failure.callback
            self.signatures[failure.signature] += 1
            if failure.signature not in self.first:
                self.first[failure.signature] = ("at event %d of %s" % (failure.event, repr(case)[:3000]),
                                                 failure.traceback)
        self.statuses.update(result.statuses)
        self.reasons.update(result.reasons)
        self.callbacks.update(result.callbacks)

    @property
    def ok(self) -> bool:
        return self.failing_examples == 0

    def report(self, tracebacks: int = 3, reasons: int = 12) -> str:
        def counts(counter: Counter) -> str:
            return ", ".join("%s %d" % (k, v) for k, v in sorted(counter.items(), key=lambda kv: (-kv[1], str(kv[0]))))

        lines = [
            "examples run: %d (%d failing)" % (self.examples, self.failing_examples),
            "  by hostility: %s; max agents %d, cases with >= 100 agents %d" % (
                counts(self.hostility), self.max_agents, self.large_cases),
            "  callbacks: %s" % counts(self.callbacks),
            "  node outputs fed onward: %d; inputs handed over unserialisable: %d; worker processes: %d" % (
                self.forwarded, self.raw_deliveries, self.workers),
            "crashes (exceptions escaping callbacks): %d" % self.crashes,
            "prediction_array_to_mixture raising other than MessageError: %d" % self.conversion_errors,
            "  of these, on inputs no subscriber can receive (unserialisable): %d" % self.unserialisable_failures,
            "non-finite commands: %d" % self.nonfinite_commands,
            "zero commands without a reason: %d" % self.zero_without_reason,
            "statuses with non-finite fields: %d" % self.nonfinite_status,
            "commands without a status: %d" % self.unpaired_commands,
            "log records that cannot be formatted: %d" % self.log_errors,
            "commands published: %d (zero: %d)" % (self.commands, self.zero_commands),
            "statuses: %s" % (counts(self.statuses) or "none"),
            "top reasons:",
        ]
        lines += ["  %6d  %s" % (n, r) for r, n in self.reasons.most_common(reasons)]
        if self.signatures:
            lines.append("failures by kind:")
            lines += ["  %6d  %s" % (n, s) for s, n in self.signatures.most_common()]
            for signature, _ in self.signatures.most_common(tracebacks):
                case, tb = self.first[signature]
                lines += ["--- first %s" % signature, case, tb.rstrip()]
        for text in self.other_violations:
            lines += ["--- " + text]
        lines.append("result: %s" % ("all properties held" if self.ok else "PROPERTIES VIOLATED"))
        return "\n".join(lines)


def run(examples: int = 1000, seed: int = 0, progress: bool = False, max_events: int = 16,
        planner: Optional[Any] = None, isolate: bool = True) -> FuzzSummary:
    """Check ``examples`` hypothesis-generated cases (generation phase only, no database, ``seed``); every
    case is counted, none is shrunk. ``isolate``: in a forked worker (:class:`IsolatedChecker`), so that a
    native crash or a hang is counted too."""
    from hypothesis import HealthCheck, Phase, Verbosity, given, settings
    from hypothesis import seed as hypothesis_seed

    health_checks = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
                     HealthCheck.large_base_example]
    summary = FuzzSummary()
    if planner is None:
        planner = default_planner()
    check_one(nominal_case(), planner)  # warm up (torch, numba) once here rather than in every worker
    checker = IsolatedChecker(planner) if isolate else None
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: the cases run in forked children
        bar = tqdm(total=examples, unit="ex", file=sys.stderr, dynamic_ncols=True)

    @settings(max_examples=examples, deadline=None, database=None, derandomize=False, phases=[Phase.generate],
              suppress_health_check=health_checks, verbosity=Verbosity.quiet, report_multiple_bugs=False)
    @hypothesis_seed(seed)
    @given(fuzz_cases(max_events))
    def one(case: FuzzCase) -> None:
        summary.add(case, checker.check(case) if checker is not None else check_one(case, planner))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failing=summary.failing_examples, refresh=False)

    try:
        one()
    finally:
        if bar is not None:
            bar.close()
        if checker is not None:
            summary.workers = checker.workers
            checker.close()
    return summary


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``scripts/fuzz_inputs``: prints the counts; exit status 0 when every property held, else 1."""
    parser = argparse.ArgumentParser(
        prog="fuzz_inputs", description="Property-based fuzzing of the message -> tracker/predictor -> planner "
        "path with hypothesis (no ROS master needed): counts crashes, non-finite commands, zero commands "
        "without a reason and the published statuses.")
    parser.add_argument("--examples", type=int, default=1000, help="cases to generate (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed (default 0: reproducible)")
    parser.add_argument("--max-events", type=int, default=16, help="most events per case (default 16)")
    parser.add_argument("--tracebacks", type=int, default=3, help="first tracebacks to print (default 3)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.examples < 1 or args.max_events < 1:
        parser.error("--examples and --max-events must be >= 1")
    start = time.perf_counter()
    summary = run(args.examples, args.seed, progress=not args.no_progress, max_events=args.max_events)
    print("fuzz_inputs: seed %d, %.1f s" % (args.seed, time.perf_counter() - start))
    print(summary.report(args.tracebacks))
    return 0 if summary.ok else 1
