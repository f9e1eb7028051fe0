"""A real ROS recording scored as a robot bag, replayed through robot.launch with two planners, and compared.

One short simulated run (sim.launch record:=true, corridor_4_unimodal cut to 6 s) is recorded once for the
module. Then: the bag without /scenario and ground truth scores with --robot (CP statistics; the minimum
distance is the tracked pedestrians'); scripts/replay re-runs it open-loop with vanilla_mppi and dra_mppi (in
parallel, each with its own roscore) and scripts/compare_replays prints both.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from dra_mppi_ros.evaluation import compare, load_scoring_config
from dra_mppi_ros.evaluation.bag_reader import read_robot_run
from dra_mppi_ros.experiments import score_bags as cli

REPO = Path(__file__).resolve().parents[1]
RUN_SECONDS = 6.0


def _messages(path, topics):
    """``{topic: [(receive s, message), ...]}`` (rosbags)."""
    from rosbags.highlevel import AnyReader

    out = {t: [] for t in topics}
    with AnyReader([Path(path)]) as reader:
        connections = [c for c in reader.connections if c.topic in out]
        for connection, t, raw in reader.messages(connections=connections):
            out[connection.topic].append((t * 1e-9, reader.deserialize(raw, connection.msgtype)))
    return out


def _stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def strip_topics(source: str, target: str, drop) -> None:
    """Copy ``source`` to ``target`` without the topics in ``drop`` (rosbags: the raw messages, the bag's own
    connection definitions)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer

    with AnyReader([Path(source)]) as reader, Writer(Path(target)) as writer:
        kept = {}
        for c in reader.connections:
            if c.topic not in drop:
                definition = getattr(c.msgdef, "data", c.msgdef)  # a MessageDefinition in newer rosbags
                kept[c.id] = writer.add_connection(c.topic, c.msgtype, msgdef=definition, md5sum=c.digest)
        for connection, t, raw in reader.messages(connections=[c for c in reader.connections if c.id in kept]):
            writer.write(kept[connection.id], t, raw)


@pytest.fixture(scope="module")
def recording(ros_env, tmp_path_factory):
    """A bag of a 6 s sim.launch run (own roscore, the demo's helpers)."""
    from dra_mppi_ros.ros.demo import free_port, launch_failures, ros_environment, stop_group, wait_for_master

    folder = tmp_path_factory.mktemp("recording")
    scenario = yaml.safe_load((REPO / "config" / "scenarios" / "corridor_4_unimodal.yaml").read_text())
    scenario["timeout"] = RUN_SECONDS
    (folder / "short.yaml").write_text(yaml.safe_dump(scenario))
    env = ros_environment(free_port(), str(folder / "ros_home"), str(folder / "logs"), ros_env)
    bag = folder / "run.bag"
    core = launch = None
    try:
        core = subprocess.Popen(["roscore", "-p", env["ROS_MASTER_URI"].rsplit(":", 1)[1]], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
        assert wait_for_master(env["ROS_MASTER_URI"], 30.0, core)
        with open(str(folder / "launch.log"), "w") as log:
            launch = subprocess.Popen(
                ["roslaunch", "dra_mppi_ros", "sim.launch", "scenario_file:=%s" % (folder / "short.yaml"),
                 "record:=true", "bag:=%s" % bag, "output:=screen"],
                env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        launch.wait(timeout=150)
    finally:
        stop_group(launch)
        stop_group(core)
    text = (folder / "launch.log").read_text(errors="replace")
    assert not launch_failures(text), text[-3000:]
    assert bag.is_file(), text[-3000:]
    return str(bag)


def test_a_ros_bag_without_scenario_and_ground_truth_scores_as_a_robot_bag(recording, tmp_path, capsys):
    stripped = str(tmp_path / "robot_like.bag")
    strip_topics(recording, stripped, {"/scenario", "/pedestrians/ground_truth"})
    assert cli.main([stripped, "--robot", "--json", "--no-progress", "--jobs", "1"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    score = json.loads(line)
    assert score["kind"] == "robot" and score["mode"] == "--robot" and score["planner"] == "dra_mppi"
    assert score["cp_steps"] >= 20 and score["cp_max"] is not None and 0.0 <= score["cp_mean"] <= score["cp_max"]
    assert score["cp_std"] is not None and score["time_above_threshold"] is not None
    assert score["duration"] == pytest.approx(RUN_SECONDS, abs=0.3) and score["planner_steps"] >= 20
    assert score["radius_source"] == "config" and score["speed_max"] > 0.5

    # the minimum distance is the tracked pedestrians' (robot position interpolated at each message's stamp)
    data = _messages(stripped, ["/odom", "/pedestrians/tracked"])
    odom = np.array([(_stamp(m), m.pose.pose.position.x, m.pose.pose.position.y) for _, m in data["/odom"]])
    nearest = []
    for _, m in data["/pedestrians/tracked"]:
        t = _stamp(m)
        if m.agents and odom[0, 0] <= t <= odom[-1, 0]:
            robot = np.array([np.interp(t, odom[:, 0], odom[:, 1]), np.interp(t, odom[:, 0], odom[:, 2])])
            nearest.append(min(np.hypot(a.pose.position.x - robot[0], a.pose.position.y - robot[1])
                               for a in m.agents))
    assert nearest and score["min_center_distance"] == pytest.approx(min(nearest), abs=1e-9)

    # without --robot the bag is found to have no /scenario
    assert cli.main([stripped, "--no-progress", "--jobs", "1"]) == 0
    out, err = capsys.readouterr()
    assert "no /scenario: scored as a robot bag" in err and "| auto: no /scenario | dra_mppi |" in out


def test_replay_with_two_planners_and_compare(recording, tmp_path, capsys):
    outputs = {planner: str(tmp_path / ("%s.bag" % planner)) for planner in ("vanilla_mppi", "dra_mppi")}
    runs = {planner: subprocess.Popen([sys.executable, str(REPO / "scripts" / "replay"), recording, "-o", out,
                                       "--planner", planner], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True, start_new_session=True)
            for planner, out in outputs.items()}
    logs = {}
    try:
        for planner, process in runs.items():
            logs[planner] = process.communicate(timeout=150)[0]
    finally:
        for process in runs.values():
            if process.poll() is None:
                os.killpg(process.pid, 9)
                process.wait()
    for planner, process in runs.items():
        assert process.returncode == 0, logs[planner][-3000:]

    source = _messages(recording, ["/odom"])["/odom"]
    first, last = _stamp(source[0][1]), _stamp(source[-1][1])
    config = load_scoring_config()
    for planner, out in outputs.items():
        data = _messages(out, ["/planner/status", "/cmd_vel", "/odom"])
        stamps = np.array([_stamp(m) for _, m in data["/planner/status"]])
        assert {m.planner for _, m in data["/planner/status"]} == {planner}
        assert stamps[0] <= first + 1.0 and stamps[-1] >= last - 0.5, (first, last, stamps[[0, -1]])
        assert np.count_nonzero(np.diff(stamps) > 0) >= 0.8 * (last - first) * 5.0  # ~5 Hz over the input
        received = np.array([t for t, _ in data["/cmd_vel"]])
        assert received.shape[0] >= 0.8 * (last - first) * 5.0
        assert received[0] <= first + 1.0 and received[-1] >= last - 0.5
        assert sum(1 for _, m in data["/planner/status"] if m.status == 0) >= 0.7 * stamps.shape[0]

    # the plan CP recomputed by compare_replays is the one DRA-MPPI reports (same forecast, same alignment)
    dra = read_robot_run(outputs["dra_mppi"], config)
    stamps, _, worst = compare.plan_collision_probabilities(dra, 0.3, 0.3, 0.2)
    reported = _reported_cp_max(outputs["dra_mppi"])
    assert stamps.shape[0] >= 20
    np.testing.assert_allclose(worst, [reported[round(float(s), 6)] for s in stamps], atol=2e-4)

    plot = tmp_path / "compare.png"
    assert compare.main([outputs["vanilla_mppi"], outputs["dra_mppi"], "--plot", str(plot), "--csv",
                         str(tmp_path / "steps.csv")]) == 0
    out = capsys.readouterr().out
    assert "| A: vanilla_mppi (vanilla_mppi.bag) | B: dra_mppi (dra_mppi.bag) |" in out
    assert "CP a posteriori max / mean" in out and "plan CP, over the horizon" in out and "| v [m/s] |" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert compare.main([recording, outputs["dra_mppi"], "--json"]) == 0  # the original against a replay
    result = json.loads(capsys.readouterr().out)
    assert result["a"]["planner"] == result["b"]["planner"] == "dra_mppi" and result["matched_steps"] >= 20


def _reported_cp_max(path):
    """``{stamp: PlannerStatus.cp_max}`` of the planning steps (status OK)."""
    return {round(_stamp(m), 6): float(m.cp_max) for _, m in _messages(path, ["/planner/status"])["/planner/status"]
            if m.status == 0}


def test_replay_exits_non_zero_when_a_node_dies(ros_env, tmp_path):
    """A tracker that refuses its configuration (an unknown key: exit status 2) fails the replay with its name."""
    from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
    from dra_mppi_ros.task import Scenario

    t = 10.0 + np.arange(41) / 20.0
    positions, velocities = linear_pedestrians(t, [1], [[8.0, 1.0]], [[-1.0, 0.0]])
    bag = write_run_bag(str(tmp_path / "input.bag"), Scenario.from_dict({"name": "x", "pedestrians": {"count": 1}}),
                        SyntheticRun(t, straight_robot(t, 1.0), np.array([1]), positions, velocities),
                        topics=["/odom", "/pedestrians/detections"], write_detections=True)
    (tmp_path / "tracker.yaml").write_text("gating_thresold: 3.0\n")
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "replay"), bag, "-o", str(tmp_path / "out.bag"),
                             "--tracker-config", str(tmp_path / "tracker.yaml"), "--start-timeout", "60"],
                            capture_output=True, text=True, timeout=150)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "died: tracker-1: exit code 2" in result.stderr, result.stderr
