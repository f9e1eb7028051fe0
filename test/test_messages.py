"""The package's messages: genpy round trips, rosbags bags readable without ROS, rospy transport."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from dra_mppi_ros.recording import RunRecorder, msg_directory
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction

MESSAGES = ("Agent", "AgentArray", "Prediction", "PredictionArray", "PlannerStatus")


def test_the_status_codes_are_the_message_constants():
    """StatusCode (the one home of the status contract in Python) and PlannerStatus.msg's constants agree, and a
    status given by label or code is encoded as that constant."""
    from dra_mppi_ros.codec import planner_status_values
    from dra_mppi_ros.types import StatusCode

    constants = {}
    with open(os.path.join(msg_directory(), "PlannerStatus.msg")) as stream:
        for line in stream:
            code = line.split("#", 1)[0].strip()
            if code.startswith("uint8 ") and "=" in code:
                name, value = code[len("uint8 "):].split("=")
                constants[name.strip()] = int(value)
    assert constants == {c.name: int(c) for c in StatusCode}
    for c in StatusCode:
        assert planner_status_values({"status": c.label})["status"] == int(c)
        assert planner_status_values({"status": int(c)})["status"] == int(c)
    with pytest.raises(ValueError, match="unknown planner status 'parked'"):
        planner_status_values({"status": "parked"})


def test_every_message_file_documents_its_fields():
    """Each field line of each .msg carries a comment (units and frames are documented)."""
    for name in MESSAGES:
        with open(os.path.join(msg_directory(), name + ".msg")) as stream:
            for line in stream:
                code = line.split("#", 1)[0].strip()
                if code and "=" not in code:  # constants are self-describing
                    assert "#" in line, "%s.msg: undocumented field %r" % (name, code)


def _sample_genpy_messages():
    from dra_mppi_ros.msg import Agent, AgentArray, PlannerStatus, Prediction, PredictionArray
    from geometry_msgs.msg import Point, Pose, Quaternion, Twist, Vector3

    agent = Agent(
        id=7, type="pedestrian",
        pose=Pose(position=Point(1.5, -2.0, 0.0), orientation=Quaternion(0, 0, 0.3826834, 0.9238795)),
        twist=Twist(linear=Vector3(1.2, 0.1, 0.0)), radius=0.3,
        position_covariance=[0.01, 0.0, 0.0, 0.02], velocity_covariance=[0.1, 0.01, 0.01, 0.1],
    )
    array = AgentArray(agents=[agent, Agent(id=8, radius=0.25)])
    array.header.stamp.secs, array.header.stamp.nsecs, array.header.frame_id = 12, 500000000, "odom"
    steps, modes = 20, 4
    prediction = Prediction(
        id=7, radius=0.3, dt=0.2, steps=steps, weights=[0.7, 0.1, 0.1, 0.1],
        means=list(np.arange(modes * steps * 2, dtype=float) * 0.1),
        covariances=list(np.tile([0.09, 0.0, 0.0, 0.09], modes * steps)),
    )
    predictions = PredictionArray(predictions=[prediction, Prediction(id=8, steps=0)])
    predictions.header.frame_id = "odom"
    status = PlannerStatus(
        planner="dra_mppi", estimator="exact", status=PlannerStatus.BRAKING, reason="braking: predictions stale",
        compute_time=0.0123, temperature=0.5, eta=7.5, min_cost=12.0, cp_first=0.01, cp_max=0.04,
        steps_over_threshold=2, samples_over_threshold=31, num_samples=400, num_agents=12, dropped_agents=1,
        prediction_age=0.7, command=Twist(linear=Vector3(0.5, 0, 0), angular=Vector3(0, 0, -0.2)),
    )
    return [agent, array, prediction, predictions, status]


def test_genpy_round_trip_of_every_message(ros_env):
    for message in _sample_genpy_messages():
        buffer = io.BytesIO()
        message.serialize(buffer)
        copy = type(message)()
        copy.deserialize(buffer.getvalue())
        assert copy == message, type(message).__name__
        assert len(buffer.getvalue()) > 0
    assert {type(m)._type for m in _sample_genpy_messages()} == {"dra_mppi_ros/%s" % n for n in MESSAGES}


def test_genpy_md5_matches_rosbags_type_store(ros_env):
    """Bags written without ROS carry the same md5sums as genpy's classes, so rosbag reads them."""
    import dra_mppi_ros.msg as generated

    from dra_mppi_ros.recording import project_typestore

    store = project_typestore()
    for name in MESSAGES:
        assert store.generate_msgdef("dra_mppi_ros/msg/" + name)[1] == getattr(generated, name)._md5sum, name


def _write_sample_bag(path):
    scenario = Scenario.from_dict({"name": "unit", "pedestrians": {"count": 1}}).with_run(planner="dra_mppi", seed=3)
    with RunRecorder(str(path)) as rec:
        rec.scenario(0.0, scenario.to_yaml())
        for i in range(1, 11):
            t = 0.05 * i
            rec.odom(t, [0.1 * i, 0.0, 0.05, 1.0, 0.01])
            snap = AgentSnapshot(t, [AgentState(4, [5.0 - 0.06 * i, 1.0], [-1.2, 0.0], 0.3)])
            rec.agents("/pedestrians/ground_truth", snap)
            rec.agents("/pedestrians/tracked", snap)
            rec.detections(t, [[5.0 - 0.06 * i, 1.0]])
            if i % 4 == 0:
                means = np.zeros((1, 2, 20, 2))
                means[0, 1, :, 1] = 1.0
                covs = np.tile(np.eye(2) * 0.09, (1, 2, 20, 1, 1))
                rec.predictions(MixturePrediction([4], [0.3], means, covs, [[0.75, 0.25]], 0.2, t))
                rec.cmd_vel(t, 1.0, 0.01)
                rec.status(t, {"planner": "dra_mppi", "compute_time": 0.01 * i, "command": (1.0, 0.01)})
                rec.plan(t, np.zeros((21, 5)))
    return scenario


READER = textwrap.dedent(
    """
    import sys
    sys.modules["rospy"] = None      # any import of rospy / genpy / rosbag now raises ImportError
    sys.modules["genpy"] = None
    sys.modules["rosbag"] = None
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    counts = {}
    with AnyReader([Path(sys.argv[1])]) as reader:
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/pedestrians/predictions":
                pred = msg.predictions[0]
                assert (pred.id, pred.steps, list(pred.weights)) == (4, 20, [0.75, 0.25]), pred
                assert len(pred.means) == 2 * 20 * 2 and len(pred.covariances) == 2 * 20 * 4
            if conn.topic == "/pedestrians/ground_truth":
                assert msg.agents[0].id == 4 and abs(msg.agents[0].radius - 0.3) < 1e-12
            if conn.topic == "/scenario":
                assert "planner: dra_mppi" in msg.data
            if conn.topic == "/planner/status":
                last_compute = msg.compute_time
    assert "rospy" not in [m for m, v in sys.modules.items() if v is not None]
    print(sorted(counts.items()), round(last_compute, 6))
    """
)


def test_rosbags_bag_reads_back_without_ros(tmp_path):
    bag = tmp_path / "run.bag"
    _write_sample_bag(bag)
    env = dict(os.environ, PYTHONPATH="")  # the reader sees rosbags only, not the package or ROS paths
    out = subprocess.run([sys.executable, "-c", READER, str(bag)], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == (
        "[('/cmd_vel', 2), ('/odom', 10), ('/pedestrians/detections', 10), ('/pedestrians/ground_truth', 10), "
        "('/pedestrians/predictions', 2), ('/pedestrians/tracked', 10), ('/planner/plan', 2), "
        "('/planner/status', 2), ('/scenario', 1)] 0.08"
    )


def test_rosbag_python_reads_rosbags_bag(ros_env, tmp_path):
    """The ROS tools (rosbag) read the bags the headless runner writes."""
    import rosbag

    bag = tmp_path / "run.bag"
    _write_sample_bag(bag)
    with rosbag.Bag(str(bag)) as reader:
        info = reader.get_type_and_topic_info()
        assert info.topics["/odom"].message_count == 10
        assert info.topics["/planner/status"].msg_type == "dra_mppi_ros/PlannerStatus"
        status = [m for _, m, _ in reader.read_messages(topics=["/planner/status"])]
    assert [round(s.compute_time, 6) for s in status] == [0.04, 0.08]


ROUND_TRIP_NODE = textwrap.dedent(
    """
    import sys, rospy
    from dra_mppi_ros.msg import Agent, AgentArray
    received = []
    rospy.init_node("round_trip", anonymous=True)
    pub = rospy.Publisher("/pedestrians/tracked", AgentArray, queue_size=10)
    rospy.Subscriber("/pedestrians/tracked", AgentArray, received.append)
    msg = AgentArray(agents=[Agent(id=i, radius=0.3 + i) for i in range(3)])
    msg.header.frame_id = "odom"
    deadline = rospy.Time.now() + rospy.Duration(20.0)
    while not received and rospy.Time.now() < deadline and not rospy.is_shutdown():
        msg.header.stamp = rospy.Time.now()
        pub.publish(msg)
        rospy.sleep(0.1)
    got = received[0]
    assert [a.id for a in got.agents] == [0, 1, 2] and got.agents[2].radius == 2.3 and got.header.frame_id == "odom"
    print("received", len(got.agents))
    """
)


def test_rospy_publisher_subscriber_round_trip(roscore):
    out = subprocess.run(
        [sys.executable, "-c", ROUND_TRIP_NODE], env=roscore, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "received 3" in out.stdout


def test_missing_msg_dir_is_a_clear_error(monkeypatch, tmp_path):
    from dra_mppi_ros.recording import typestore

    monkeypatch.setenv("DRA_MPPI_ROS_MSG_DIR", str(tmp_path))
    monkeypatch.setattr(typestore.os.path, "realpath", lambda p: str(tmp_path / "x" / "y" / "z"))
    monkeypatch.setenv("CMAKE_PREFIX_PATH", "")
    with pytest.raises(FileNotFoundError, match="DRA_MPPI_ROS_MSG_DIR"):
        typestore.msg_directory()
