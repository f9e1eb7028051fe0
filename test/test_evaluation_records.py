"""The scorer's raw-bytes decoders agree with rosbags' deserialization, and are used only for known definitions."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from dra_mppi_ros.evaluation import SCORING_SCHEMA, score_bag
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
from dra_mppi_ros.recording import project_typestore
from dra_mppi_ros.recording import records as rec
from dra_mppi_ros.recording.writer import MessageFactory
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction

STORE = project_typestore()
FACTORY = MessageFactory(STORE)


def serialize(message, msgtype: str):
    return bytes(STORE.serialize_ros1(message, msgtype))


def assert_same(a, b):
    """Records equal, numpy arrays compared element-wise."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    else:
        assert a == b


def test_digests_are_the_type_store_definitions():
    for (msgtype, md5), _ in rec.RAW_DECODERS.items():
        assert STORE.generate_msgdef(msgtype)[1] == md5, msgtype


def test_odometry_raw_equals_deserialized():
    for frame in ("odom", "", "a_much_longer_frame_name"):
        message = FACTORY.odometry(1234.56789, [1.5, -2.25, 0.7, 1.8, -0.3], frame, child_frame_id="base")
        raw = serialize(message, "nav_msgs/msg/Odometry")
        decoded = STORE.deserialize_ros1(raw, "nav_msgs/msg/Odometry")
        assert_same(rec.odometry_raw(raw), rec.odometry_record(decoded))
        assert rec.odometry_raw(raw)[1:3] == (1.5, -2.25) and rec.odometry_raw(raw)[7] == 1.8


def test_agent_array_raw_equals_deserialized():
    agents = [AgentState(7, [1.0, 2.0], [0.5, 0.1], 0.3, np.eye(2) * 0.1, None, "pedestrian"),
              AgentState(2 ** 40, [-3.5, 0.25], [0.0, 0.0], 0.45, None, np.eye(2), ""),
              AgentState(9, [1e3, -1e-3], [1.0, 1.0], 0.0, None, None, "a long type string")]
    for snapshot in (AgentSnapshot(17.05, agents, "map"), AgentSnapshot(0.0, [], "odom")):
        raw = serialize(FACTORY.agent_array(snapshot), "dra_mppi_ros/msg/AgentArray")
        decoded = STORE.deserialize_ros1(raw, "dra_mppi_ros/msg/AgentArray")
        assert_same(rec.agent_array_raw(raw), rec.agent_array_record(decoded))
    stamp, values = rec.agent_array_raw(serialize(FACTORY.agent_array(AgentSnapshot(17.05, agents, "map")),
                                                  "dra_mppi_ros/msg/AgentArray"))
    assert values[1] == (2 ** 40, -3.5, 0.25, 0.45) and stamp == pytest.approx(17.05)


def test_prediction_array_raw_equals_deserialized():
    rng = np.random.default_rng(3)
    n, modes, steps = 3, 4, 20
    prediction = MixturePrediction(np.array([4, 5, 6]), np.array([0.3, 0.35, 0.4]),
                                   rng.normal(size=(n, modes, steps, 2)),
                                   np.tile(np.eye(2) * 0.2, (n, modes, steps, 1, 1)),
                                   np.array([[0.7, 0.1, 0.1, 0.1]] * n), 0.2, 33.4)
    for p in (prediction, MixturePrediction.empty(steps, 0.2, 1.0)):
        raw = serialize(FACTORY.prediction_array(p), "dra_mppi_ros/msg/PredictionArray")
        decoded = STORE.deserialize_ros1(raw, "dra_mppi_ros/msg/PredictionArray")
        assert_same(rec.prediction_array_raw(raw), rec.prediction_array_record(decoded))


def test_wrong_sizes_are_errors():
    raw = serialize(FACTORY.odometry(1.0, [0, 0, 0, 0, 0]), "nav_msgs/msg/Odometry")
    with pytest.raises(rec.RecordSizeError, match="Odometry"):
        rec.odometry_raw(raw + b"\x00")
    agents = serialize(FACTORY.agent_array(AgentSnapshot(1.0, [AgentState(1, [0, 0], [0, 0])])),
                       "dra_mppi_ros/msg/AgentArray")
    for cut in (10, 100):
        with pytest.raises((struct.error, rec.RecordSizeError)):
            rec.agent_array_raw(agents[:-cut])


def test_scores_equal_without_the_raw_decoders(tmp_path, monkeypatch):
    """The generic path (any other definition) gives the same scores as the raw decoders."""
    t = np.arange(241) / 20.0
    positions, velocities = linear_pedestrians(t, [1, 2, 3], [[20.0, 0.1], [8.0, 1.0], [14.0, -2.0]],
                                               [[-1.0, 0.0], [0.0, 0.0], [0.2, 0.3]])
    run = SyntheticRun(t, straight_robot(t, 1.9), np.array([1, 2, 3]), positions, velocities)
    sc = Scenario.from_dict({"robot": {"goal": [20.0, 0.0]}, "pedestrians": {"count": 3}}).with_run(planner="x")
    path = write_run_bag(str(tmp_path / "run.bag"), sc, run)
    config = SCORING_SCHEMA.defaults()
    fast = score_bag(path, config).to_json_dict()
    monkeypatch.setattr(rec, "RAW_DECODERS", {})
    import dra_mppi_ros.evaluation.bag_reader as bag_reader

    monkeypatch.setattr(bag_reader, "RAW_DECODERS", {})
    generic = score_bag(path, config).to_json_dict()
    assert fast["outcome"] == "collision" and fast == generic
