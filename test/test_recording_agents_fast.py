"""The recorder's packed AgentArray (recording/packed.py) is byte for byte rosbags' serialisation of the codec's
message, and a recorded bag holds exactly those bytes."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from rosbags.rosbag1 import Reader

from dra_mppi_ros.recording.packed import PackedCodec, packed_classes
from dra_mppi_ros.recording.writer import MessageFactory, RunRecorder
from dra_mppi_ros.types import AgentSnapshot, AgentState

TYPE = "dra_mppi_ros/msg/AgentArray"
TYPES = ["pedestrian", "", "ÄgÉnt-β 人", "x" * 300]


@pytest.fixture(scope="module")
def codecs():
    factory = MessageFactory()
    return factory, PackedCodec(factory.store)


def _reference(factory, snapshot) -> bytes:
    return bytes(factory.store.serialize_ros1(factory.agent_array(snapshot), TYPE))


def _random_snapshot(rng, n: int) -> AgentSnapshot:
    agents = []
    for _ in range(n):
        scale = 10.0 ** rng.integers(-12, 300)
        velocity = rng.normal(size=2) * scale if rng.random() < 0.7 else np.zeros(2)
        if rng.random() < 0.2:
            velocity = np.array([1e-7, -1e-7])  # below the yaw threshold
        agents.append(AgentState(
            id=int(rng.integers(0, 2 ** 63)) * int(rng.integers(1, 3)),  # up to ~2**64
            position=rng.normal(size=2) * scale,
            velocity=velocity,
            radius=float(rng.choice([0.0, -0.5, 0.3, 1e300, -1e-300])),
            position_covariance=rng.normal(size=(2, 2)) if rng.random() < 0.5 else None,
            velocity_covariance=rng.normal(size=(2, 2)) * 1e200 if rng.random() < 0.5 else None,
            type=TYPES[int(rng.integers(len(TYPES)))],
        ))
    frame = ["odom", "", "map/ü"][int(rng.integers(3))]
    stamp = float(rng.choice([0.0, 1e-9, 0.05 * int(rng.integers(0, 10 ** 6)), 2.0 ** 31 - 1.0]))
    return AgentSnapshot(stamp, agents, frame)


def test_packed_bytes_equal_rosbags_for_many_snapshots(codecs):
    factory, packed = codecs
    rng = np.random.default_rng(20240601)
    for k in range(400):
        snapshot = _random_snapshot(rng, int(rng.integers(0, 20)) if k else 0)
        assert packed.agent_array(snapshot) == _reference(factory, snapshot), k


def test_packed_bytes_special_values(codecs):
    factory, packed = codecs
    agents = [
        AgentState(0, [0.0, -0.0], [0.0, 0.0], 0.0, type=""),
        AgentState(2 ** 64 - 1, [np.inf, -np.inf], [np.nan, 1.0], np.nan, np.full((2, 2), -np.inf), np.eye(2)),
        AgentState(7, [-1e308, 5e-324], [-3.0, 4.0], 0.3, type="ped\x00estrian\n"),
    ]
    for snapshot in (AgentSnapshot(0.0), AgentSnapshot(12.3456789, agents, "odom"), AgentSnapshot(3.0, agents[:1], "")):
        assert packed.agent_array(snapshot) == _reference(factory, snapshot)


def test_packed_rejects_what_rosbags_rejects(codecs):
    factory, packed = codecs
    for bad in (AgentState(-1, [0, 0], [0, 0]), AgentState(2 ** 64, [0, 0], [0, 0])):
        snapshot = AgentSnapshot(1.0, [bad])
        with pytest.raises(struct.error):
            _reference(factory, snapshot)
        with pytest.raises(struct.error):
            packed.agent_array(snapshot)
    with pytest.raises(ValueError):
        packed.agent_array(AgentSnapshot(-1.0))  # the codec's own check, both backends


def test_packed_builders_need_every_field(codecs):
    factory, _ = codecs
    point = packed_classes(factory.store)("geometry_msgs/Point")
    assert point(x=1.0, y=2.0, z=3.0) == bytes(factory.store.serialize_ros1(
        factory.T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0), "geometry_msgs/msg/Point"))
    with pytest.raises(TypeError):
        point(x=1.0, y=2.0)
    with pytest.raises(TypeError):
        point(1.0, 2.0, 3.0)


def test_recorded_bag_holds_the_codec_bytes(codecs, tmp_path):
    factory, _ = codecs
    rng = np.random.default_rng(5)
    snapshots = [_random_snapshot(rng, n) for n in (0, 1, 16, 3)]
    for k, snapshot in enumerate(snapshots):
        snapshot.stamp = 0.05 * (k + 1)  # the bag reads back in time order
    path = tmp_path / "agents.bag"
    with RunRecorder(str(path), topics=["/pedestrians/ground_truth"]) as rec:
        for snapshot in snapshots:
            rec.agents("/pedestrians/ground_truth", snapshot)
    with Reader(path) as reader:
        raws = [bytes(raw) for _, _, raw in reader.messages()]
    assert raws == [_reference(factory, s) for s in snapshots]


class _StoreWithoutFieldDefinitions:
    """A type store as rosbags releases before the Typestore API give it: no ``fielddefs``."""

    def __init__(self, store) -> None:
        self._store = store

    def __getattr__(self, name):
        if name == "fielddefs":
            raise AttributeError(name)
        return getattr(self._store, name)


def test_a_store_without_field_definitions_records_the_same_bytes(codecs, tmp_path):
    factory, _ = codecs
    rng = np.random.default_rng(6)
    snapshots = [_random_snapshot(rng, n) for n in (2, 0, 5)]
    for k, snapshot in enumerate(snapshots):
        snapshot.stamp = 0.05 * (k + 1)
    path = tmp_path / "agents_objects.bag"
    with RunRecorder(str(path), topics=["/pedestrians/ground_truth"],
                     typestore=_StoreWithoutFieldDefinitions(factory.store)) as rec:
        assert rec._packed is None  # the object path
        for snapshot in snapshots:
            rec.agents("/pedestrians/ground_truth", snapshot)
    with Reader(path) as reader:
        raws = [bytes(raw) for _, _, raw in reader.messages()]
    assert raws == [_reference(factory, s) for s in snapshots]


def _record_every_topic(path, typestore=None) -> list:
    """Every RunRecorder wrapper once or more (random values), then the bag's raw messages in order."""
    from dra_mppi_ros.recording.topics import EVALUATION_TOPICS
    from dra_mppi_ros.types import MixturePrediction

    rng = np.random.default_rng(11)
    topics = list(EVALUATION_TOPICS)
    with RunRecorder(str(path), topics=topics, typestore=typestore) as rec:
        rec.scenario(0.0, "name: ünïcode\nrobot: {goal: [1, 2]}\n")
        for k in range(1, 6):
            t = 0.2 * k
            rec.odom(t, rng.normal(size=5) * 10.0 ** k, "odom" if k % 2 else "map")
            rec.cmd_vel(t, float(rng.normal()), float(rng.normal()))
            for topic in ("/pedestrians/ground_truth", "/pedestrians/tracked"):
                snapshot = _random_snapshot(rng, k)
                snapshot.stamp = t
                rec.agents(topic, snapshot)
            rec.detections(t, rng.normal(size=(k - 1, 2)))
            n, modes, steps = k - 1, 1 + k % 3, 4
            weights = rng.random((n, modes))
            rec.predictions(MixturePrediction(np.arange(n) * 7, rng.random(n), rng.normal(size=(n, modes, steps, 2)),
                                              np.tile(np.eye(2) * rng.random(), (n, modes, steps, 1, 1)),
                                              weights / weights.sum(1, keepdims=True), 0.2, t))
            rec.status(t, dict(planner="dra_mppi", status=["ok", "braking", 2][k % 3], reason="β %d" % k,
                               compute_time=rng.random(), cp_first=rng.random(), steps_over_threshold=k,
                               num_samples=400, prediction_age=-1.0, command=(0.5 * k, -0.1 * k)))
            rec.plan(t, rng.normal(size=(1 + k, 5)))
    with Reader(path) as reader:
        return [(c.topic, ts, bytes(raw)) for c, ts, raw in reader.messages()]


def test_every_topic_packed_equals_the_object_path(codecs, tmp_path):
    from dra_mppi_ros.recording.topics import EVALUATION_TOPICS

    factory, _ = codecs
    packed = _record_every_topic(tmp_path / "packed.bag")
    objects = _record_every_topic(tmp_path / "objects.bag", _StoreWithoutFieldDefinitions(factory.store))
    assert len(packed) == 1 + 5 * 8 and {topic for topic, _, _ in packed} == set(EVALUATION_TOPICS)
    assert packed == objects


def test_every_other_field_kind_packs_as_rosbags_serialises_it():
    """Arrays and sequences of the other primitives and of strings (no project message has them): the same bytes
    as rosbags' serialize_ros1, and an array of the wrong length is an error."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    name = "test_msgs/msg/Mixed"
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("uint8[] a\nint32[3] b\nstring[] c\nbool d\nfloat32[] e\nstring[2] f\n"
                                      "bool[] g\nint64[] h\nuint16[2] i\nstring s", name))
    build = packed_classes(store)(name)
    rng = np.random.default_rng(4)
    for n in (0, 1, 5):
        values = dict(a=rng.integers(0, 256, n).astype(np.uint8), b=rng.integers(-2 ** 31, 2 ** 31, 3).astype(np.int32),
                      c=["", "ü" * n, "x"][:n], d=bool(n % 2), e=rng.normal(size=n).astype(np.float32),
                      f=["a", "βγ"], g=rng.random(n) < 0.5, h=rng.integers(-2 ** 62, 2 ** 62, n).astype(np.int64),
                      i=rng.integers(0, 2 ** 16, 2).astype(np.uint16), s="end")
        reference = bytes(store.serialize_ros1(store.types[name](**values), name))
        assert build(**values) == reference
    with pytest.raises(ValueError, match="Mixed.b"):
        build(**dict(values, b=np.zeros(2, dtype=np.int32)))
    with pytest.raises(ValueError, match="Mixed.f"):
        build(**dict(values, f=["a"]))
