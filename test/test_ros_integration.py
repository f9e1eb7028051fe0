"""The ROS graph end to end, through a private roscore: sim.launch runs, predictor failure, bad configs.

Every ROS process runs in a subprocess of its own process group and is stopped in ``finally``.
Assertions are on observed behaviour (the recorded bag, a monitor node's observations, exit codes of
single nodes), in simulated time: ``roslaunch`` itself exits 0 even when a node fails.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from dra_mppi_ros.recording.topics import EVALUATION_TOPICS, TOPICS
from dra_mppi_ros.task import Scenario

REPO = Path(__file__).resolve().parents[1]


def start(command, env, log_path, **kwargs):
    log = open(str(log_path), "w")
    proc = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, **kwargs)
    proc.log_file = log
    return proc


def stop(proc, grace=30.0):
    """SIGINT to the process group, SIGKILL after ``grace`` seconds (and to any stragglers)."""
    if proc is None:
        return
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=grace)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    log = getattr(proc, "log_file", None)
    if log is not None:
        log.close()


def tail(path, lines=60):
    text = Path(path).read_text(errors="replace").splitlines() if Path(path).exists() else []
    return "\n".join(text[-lines:])


def sim_launch(env, log_path, *args):
    return start(["roslaunch", "dra_mppi_ros", "sim.launch", "output:=screen", *args], env, log_path)


def read_bag(path):
    """``{topic: [(receive time s, message), ...]}`` of a bag (rosbags)."""
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t * 1e-9, reader.deserialize(raw, conn.msgtype)))
    return out


def stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_sim_launch_reaches_the_goal_and_records_every_topic_at_its_rate(roscore, tmp_path):
    bag = tmp_path / "run.bag"
    log = tmp_path / "launch.log"
    launch = sim_launch(roscore, log, "scenario:=corridor_4_unimodal", "record:=true", "bag:=%s" % bag)
    try:
        launch.wait(timeout=180)
    except subprocess.TimeoutExpired:
        pass
    finally:
        stop(launch)
    assert bag.exists(), "no bag; launch log:\n" + tail(log)
    messages = read_bag(bag)
    assert sorted(messages) == sorted(EVALUATION_TOPICS), tail(log)

    # every evaluation topic at its contract rate (simulated time: rosbag record runs on /clock)
    rates = {}
    for topic, items in messages.items():
        nominal = TOPICS[topic].rate
        if nominal is None:
            assert len(items) == 1  # /scenario, latched, once
            continue
        times = np.array([t for t, _ in items])
        rates[topic] = (len(times) - 1) / (times[-1] - times[0])
        assert abs(rates[topic] / nominal - 1.0) <= 0.10, (topic, rates[topic], nominal)
    print("rates (Hz):", {k: round(float(v), 2) for k, v in rates.items()})

    # the robot reached the goal without a collision (the simulator's rules, from the bag's own scenario)
    scenario = Scenario.from_yaml_text(messages["/scenario"][0][1].data)
    assert scenario.data["pedestrians"]["count"] == 4 and scenario.data["run"]["source"] == "ros"
    odom = {round(stamp(m), 3): np.array([m.pose.pose.position.x, m.pose.pose.position.y])
            for _, m in messages["/odom"]}
    last = odom[max(odom)]
    assert scenario.goal_reached(last), "final position %s" % last
    distances = []
    for _, truth in messages["/pedestrians/ground_truth"]:
        robot = odom.get(round(stamp(truth), 3))
        for agent in truth.agents:
            distances.append(np.hypot(agent.pose.position.x - robot[0], agent.pose.position.y - robot[1]))
    assert min(distances) > scenario.collision_distance
    duration = max(odom) - min(odom)
    assert duration < 1.5 * scenario.path_length / scenario.data["robot"]["v_ref"], duration

    # the status reports the compute time of every planning step
    statuses = [m for _, m in messages["/planner/status"]]
    planned = [s for s in statuses if s.status in (0, 3) and s.num_samples > 0]
    assert len(planned) >= 0.8 * len(statuses)
    assert all(s.compute_time > 0.0 for s in planned)
    assert statuses[-1].planner == "dra_mppi" and statuses[-1].estimator
    print("compute time: mean %.1f ms, max %.1f ms over %d steps; task %.2f s"
          % (1e3 * np.mean([s.compute_time for s in planned]), 1e3 * max(s.compute_time for s in planned),
             len(planned), duration))


MONITOR = textwrap.dedent(
    """
    import json, os, signal, sys, time, xmlrpc.client
    import rosgraph, rospy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from dra_mppi_ros.msg import PlannerStatus, PredictionArray

    phase, speed, events, trace = ["drive"], [0.0], {}, []

    def say(**fields):
        print(json.dumps(fields), flush=True)

    master = rosgraph.Master("/monitor")
    deadline = time.time() + 60
    while not master.hasParam("/use_sim_time"):  # roslaunch sets it; rospy reads it in init_node
        assert time.time() < deadline, "no /use_sim_time"
        time.sleep(0.1)
    rospy.init_node("monitor")
    assert rospy.get_param("/use_sim_time")
    while True:
        try:
            pid = xmlrpc.client.ServerProxy(master.lookupNode("/predictor")).getPid("/monitor")[2]
            break
        except Exception:
            if time.time() > deadline:
                raise
            time.sleep(0.2)

    def now():
        return rospy.Time.now().to_sec()

    def on_odom(msg):
        speed[0] = msg.twist.twist.linear.x

    def on_prediction(msg):
        if phase[0] == "drive" and speed[0] > 1.0:
            os.kill(pid, signal.SIGKILL)  # the predictor crashes right after a publication
            events.update(kill=now(), last_prediction_stamp=msg.header.stamp.to_sec())
            phase[0] = "killed"
        elif phase[0] == "restart" and "first_new_prediction" not in events:
            events["first_new_prediction"] = now()
            phase[0] = "restarted"

    def on_cmd(msg):
        if phase[0] == "killed":
            trace.append((now(), "cmd_vel", msg.linear.x, msg.angular.z))
        if phase[0] == "killed" and msg.linear.x == 0.0 and msg.angular.z == 0.0 and "brake" not in events:
            events["brake"] = now()
        if phase[0] == "restarted" and msg.linear.x > 0.3 and "resume" not in events:
            events["resume"] = now()

    def on_status(msg):
        if phase[0] == "killed":
            trace.append((now(), "status", msg.header.stamp.to_sec(), msg.status, msg.reason, msg.prediction_age))
        if phase[0] == "killed" and msg.status == PlannerStatus.BRAKING and "stale_reason" not in events:
            events.update(stale_reason=msg.reason, stale_status=now())
        if phase[0] == "restarted" and msg.status == PlannerStatus.OK and "resume_status" not in events:
            events["resume_status"] = now()

    rospy.Subscriber("/odom", Odometry, on_odom, queue_size=1)
    rospy.Subscriber("/pedestrians/predictions", PredictionArray, on_prediction, queue_size=1)
    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=10)
    rospy.Subscriber("/planner/status", PlannerStatus, on_status, queue_size=10)
    deadline = time.time() + 150
    while not rospy.is_shutdown() and time.time() < deadline:
        if phase[0] == "killed" and "brake" in events and "stale_reason" in events and now() > events["kill"] + 1.5:
            phase[0] = "restart"
            say(event="restart", **events)
        if "resume" in events and "resume_status" in events:
            break
        time.sleep(0.01)
    say(event="done", trace=trace, **events)
    """
)


def test_predictor_crash_brakes_the_robot_and_a_restart_lets_it_drive_on(roscore, tmp_path):
    launch = monitor = restarted = None
    try:
        launch = sim_launch(roscore, tmp_path / "launch.log", "scenario:=corridor_4_unimodal",
                            "shutdown_on_finish:=false", "required:=false")  # the predictor is killed and restarted
        monitor = subprocess.Popen([sys.executable, "-c", MONITOR], env=roscore, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, start_new_session=True)
        report = None
        for line in monitor.stdout:
            if not line.startswith("{"):
                continue
            report = json.loads(line)
            if report["event"] == "restart":  # the node comes back with the launch's private parameters
                restarted = start(["rosrun", "dra_mppi_ros", "predictor_node", "__name:=predictor"], roscore,
                                  tmp_path / "restarted_predictor.log")
            if report["event"] == "done":
                break
        monitor.wait(timeout=30)
    finally:
        for proc in (monitor, restarted, launch):
            stop(proc)
    assert report is not None and report["event"] == "done", tail(tmp_path / "launch.log")
    assert "brake" in report, report
    latency = report["brake"] - report["kill"]
    print("brake latency %.3f s (simulated) after the kill; last prediction stamped %.3f s before the kill; "
          "driving again %.2f s after the restarted predictor's first prediction"
          % (latency, report["kill"] - report["last_prediction_stamp"],
             report["resume"] - report["first_new_prediction"]))
    for row in report.get("trace", [])[:12]:
        print("  after the kill:", row)
    assert 0.0 <= latency <= 0.5 + 1e-6, report
    assert "predictions stale" in report["stale_reason"], report
    assert "resume" in report and "resume_status" in report, (report, tail(tmp_path / "restarted_predictor.log"))
    assert report["resume"] > report["first_new_prediction"] > report["brake"]


BAD_CONFIGS = {
    "tracker_node": ("tracker.yaml", "measurement_noise_std", "measurment_noise_std"),
    "predictor_node": ("predictor.yaml", "noise_std", "nosie_std"),
    "planner_node": ("planner.yaml", "risk_threshold", "risk_treshold"),
}


def test_a_misspelt_key_stops_the_node_naming_the_key(roscore, tmp_path):
    procs = {}
    try:
        for node, (name, key, typo) in BAD_CONFIGS.items():
            text = (REPO / "config" / name).read_text()
            assert ("\n%s:" % key) in text
            bad = tmp_path / name
            bad.write_text(text.replace("\n%s:" % key, "\n%s:" % typo))
            procs[node] = subprocess.Popen(
                ["rosrun", "dra_mppi_ros", node, "_config_file:=%s" % bad], env=roscore,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        scenario = tmp_path / "scenario.yaml"
        scenario.write_text((REPO / "config" / "scenarios" / "corridor_4_unimodal.yaml").read_text()
                            .replace("\ntimeout:", "\ntimeuot:"))
        procs["simulator_node"] = subprocess.Popen(
            ["rosrun", "dra_mppi_ros", "simulator_node", "_scenario_file:=%s" % scenario], env=roscore,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        # a misspelt node parameter
        procs["planner_node param"] = subprocess.Popen(
            ["rosrun", "dra_mppi_ros", "planner_node", "__name:=planner2", "_stale_timout:=0.3"], env=roscore,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        outputs = {node: proc.communicate(timeout=120)[0] for node, proc in procs.items()}
    finally:
        for proc in procs.values():
            stop(proc)
    for node, (name, key, typo) in BAD_CONFIGS.items():
        assert procs[node].returncode == 2, (node, outputs[node])
        assert re.search(r"unknown key '(\w+\.)?%s'" % typo, outputs[node]), outputs[node]
        assert "did you mean '%s'" % key in outputs[node], outputs[node]
        assert name in outputs[node]  # the file is named too
    assert procs["simulator_node"].returncode == 2 and "unknown key 'timeuot'" in outputs["simulator_node"]
    assert procs["planner_node param"].returncode == 2
    assert "unknown key 'stale_timout'" in outputs["planner_node param"]
    assert "did you mean 'stale_timeout'" in outputs["planner_node param"]
