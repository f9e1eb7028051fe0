"""Faults through a real roscore: clock jumps and future stamps (the test owns /clock), launches that fail
as a whole (a node's configuration error, a recorder that cannot open its bag)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

from ros_driver import run_with_driver
from test_ros_integration import stop, tail

REPO = Path(__file__).resolve().parents[1]

DRIVER = """
    import rosnode
    from geometry_msgs.msg import PoseArray, Twist
    from nav_msgs.msg import Odometry, Path
    from dra_mppi_ros.msg import PlannerStatus, PredictionArray

    odom_pub = rospy.Publisher("/odom", Odometry, queue_size=10)
    det_pub = rospy.Publisher("/pedestrians/detections", PoseArray, queue_size=10)
    path_pub = rospy.Publisher("/reference_path", Path, queue_size=1, latch=True)
    log, state = [], {"phase": "start", "cmd": (0.0, 0.0)}

    def on_cmd(msg):
        state["cmd"] = (msg.linear.x, msg.angular.z)
        log.append(("cmd", state["phase"], msg.linear.x, msg.angular.z))

    def on_status(msg):
        log.append(("status", state["phase"], msg.status, msg.reason))

    def on_prediction(msg):
        log.append(("prediction", state["phase"], msg.header.stamp.to_sec()))

    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=10)
    rospy.Subscriber("/planner/status", PlannerStatus, on_status, queue_size=50)
    rospy.Subscriber("/pedestrians/predictions", PredictionArray, on_prediction, queue_size=50)

    # wait (the clock running, no data yet) until the planner and the tracker are connected and planning
    t = 6.0
    deadline = time.time() + 90
    while time.time() < deadline:
        t += 0.05
        clock_pub.publish(Clock(clock=conversions.to_time(t)))
        if odom_pub.get_num_connections() >= 1 and det_pub.get_num_connections() >= 1 \\
                and path_pub.get_num_connections() >= 1 and len([e for e in log if e[0] == "status"]) > 0:
            break
        time.sleep(0.05)
    path_pub.publish(conversions.reference_path(t, [[0.0, 0.0], [40.0, 0.0]]))
    x, v = 0.0, 0.0
    # (phase, first sim time, duration s, stamp offset of detections and odometry)
    t0 = t + 0.05
    phases = [("drive", t0, 3.0, 0.0), ("future", t0 + 3.0, 1.0, 1000.0), ("recover", t0 + 4.0, 2.5, 0.0),
              ("jumped", t0 - 5.0, 3.5, 0.0)]
    for name, begin, duration, offset in phases:
        state["phase"] = name
        for k in range(int(round(duration * 20))):
            t = begin + 0.05 * k
            clock_pub.publish(Clock(clock=conversions.to_time(t)))
            v = state["cmd"][0]
            x += 0.05 * v
            stamp = t + offset
            odom_pub.publish(conversions.odometry(stamp, [x, 0.0, 0.0, v, 0.0]))
            det_pub.publish(conversions.pose_array(stamp, [[x + 9.0, 2.4], [x + 12.0, -2.4]]))
            time.sleep(0.05)
    alive = sorted(n for n in ("/tracker", "/predictor", "/planner") if rosnode.rosnode_ping(n, max_count=1))
    say(log=log, alive=alive)
    """


def _phase(log, kind, phase):
    return [e for e in log if e[0] == kind and e[1] == phase]


def test_future_stamps_and_a_clock_jump_through_robot_launch(roscore, tmp_path):
    """robot.launch (tracker, predictor, planner) on a /clock the test owns."""
    report = run_with_driver(roscore, tmp_path, ["roslaunch", "dra_mppi_ros", "robot.launch", "use_sim_time:=true",
                                                 "output:=screen"], DRIVER)
    log = report["log"]
    assert report["alive"] == ["/planner", "/predictor", "/tracker"], (report["alive"], tail(tmp_path / "launch.log"))

    drive = _phase(log, "cmd", "drive")
    assert any(e[2] > 0.3 for e in drive), drive[-5:]
    # +1000 s stamps: rejected, the robot brakes and the status says why
    future = _phase(log, "status", "future")
    reasons = [e[3] for e in future if e[2] != 0]
    # the offset the planner reads is 1000 s give or take the tick between its clock and the stamp (1000.05 s seen)
    offsets = [float(m.group(1)) for m in (re.search(r"odometry rejected: stamped ([0-9.]+) s in the future", r)
                                            for r in reasons) if m]
    assert any(abs(offset - 1000.0) <= 0.15 for offset in offsets), future
    assert any(e[2] == 0.0 and e[3] == 0.0 for e in _phase(log, "cmd", "future"))
    # correct stamps again: the tracker's time was not moved, the robot drives on
    recover = _phase(log, "status", "recover")
    assert any(e[2] == 0 for e in recover), recover
    assert any(e[2] > 0.3 for e in _phase(log, "cmd", "recover"))
    # the clock jumps back 11.45 s: zero velocity with the reason, then planning again on fresh data
    jumped = _phase(log, "status", "jumped")
    assert jumped, "no planner status after the clock jump: a timer died\n" + tail(tmp_path / "launch.log")
    first_braking = next(e for e in jumped if e[2] != 0)
    assert "clock jumped back" in first_braking[3], jumped[:5]
    assert jumped[-1][2] == 0, jumped[-5:]  # OK again
    assert any(e[2] > 0.3 for e in _phase(log, "cmd", "jumped"))
    assert _phase(log, "prediction", "jumped"), "the predictor stopped after the clock jump"
    assert "ROSTimeMovedBackwardsException" not in Path(tmp_path / "launch.log").read_text(errors="replace")


def _demo(env, tmp_path, *args, timeout=150):
    began = time.monotonic()
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "demo"), "--out", str(tmp_path / "demo"),
                           "--scenario", "corridor_4_unimodal", "--timeout", "100", *args], env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, time.monotonic() - began


def test_a_node_that_exits_on_a_config_error_fails_the_whole_launch(ros_env, tmp_path):
    bad = tmp_path / "planner.yaml"
    bad.write_text((REPO / "config" / "planner.yaml").read_text().replace("\nrisk_threshold:", "\nrisk_treshold:"))
    code, out, wall = _demo(ros_env, tmp_path, "--launch-arg", "planner_config:=%s" % bad)
    assert code == 1, out
    # the simulator reads the planner config too (the robot's limits): whichever exits first ends the launch
    assert re.search(r"a node of the launch died: (planner|simulator)-\d+: exit code 2", out), out
    assert wall < 60.0, out  # the launch ended at once, not at the scenario's timeout


def test_a_simulator_config_error_ends_the_launch_without_misleading_waits(ros_env, tmp_path):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text((REPO / "config" / "scenarios" / "corridor_4_unimodal.yaml").read_text()
                        .replace("\ntimeout:", "\ntimeuot:"))
    code, out, wall = _demo(ros_env, tmp_path, "--launch-arg", "scenario_file:=%s" % scenario)
    assert code == 1 and "simulator" in out and "exit code 2" in out, out
    logs = "".join(p.read_text(errors="replace") for p in (tmp_path / "demo" / "logs").rglob("*.log"))
    assert "no scenario on /scenario within" not in logs
    assert wall < 60.0, out


def test_a_recorder_that_cannot_open_its_bag_fails_the_run(ros_env, tmp_path):
    if os.path.exists("/proc/dra_mppi_test.bag"):  # pragma: no cover - /proc never holds such a file
        raise AssertionError("unexpected file in /proc")
    code, out, wall = _demo(ros_env, tmp_path, "--bag", "/proc/dra_mppi_test.bag")
    assert code == 1, out
    assert "a node of the launch died: recorder" in out, out
    assert wall < 60.0, out


def test_a_node_that_dies_mid_run_fails_the_demo_naming_it(ros_env, tmp_path):
    """The planner is killed while the robot drives: the required node ends the launch, the demo exits 1."""
    out_dir = tmp_path / "demo"
    demo = subprocess.Popen([sys.executable, str(REPO / "scripts" / "demo"), "--out", str(out_dir), "--scenario",
                             "corridor_4_unimodal", "--timeout", "100"], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        killed = False
        while not killed and time.monotonic() < deadline and demo.poll() is None:
            if any("run started" in log.read_text(errors="replace") for log in out_dir.rglob("simulator*.log")):
                found = subprocess.run(["pgrep", "-f", "__name:=planner "], capture_output=True, text=True)
                pids = found.stdout.split()
                for pid in pids:
                    os.kill(int(pid), 9)
                killed = bool(pids)
            time.sleep(0.5)
        out, _ = demo.communicate(timeout=120)
    finally:
        stop(demo)
    assert killed, out
    assert demo.returncode == 1, out
    assert re.search(r"a node of the launch died: planner-\d+: exit code -9", out), out


def test_parameters_left_on_the_master_are_not_reused(roscore, tmp_path):
    """An earlier launch left estimator grid, use_scenario false and a misspelt key: sim.launch clears them."""
    from test_ros_integration import read_bag, sim_launch

    from dra_mppi_ros.task import Scenario

    for name, value in (("/planner/config/estimator", "grid"), ("/planner/use_scenario", "false"),
                        ("/planner/rat", "5"), ("/tracker/inptu", "labelled")):
        subprocess.run(["rosparam", "set", name, value], env=roscore, check=True, timeout=30)
    bag = tmp_path / "run.bag"
    launch = sim_launch(roscore, tmp_path / "launch.log", "scenario:=corridor_4_unimodal", "record:=true",
                        "bag:=%s" % bag)
    try:
        launch.wait(timeout=180)
    finally:
        stop(launch)
    assert bag.exists(), tail(tmp_path / "launch.log")
    messages = read_bag(bag)
    scenario = Scenario.from_yaml_text(messages["/scenario"][0][1].data)
    run = scenario.data["run"]
    statuses = [m for _, m in messages["/planner/status"]]
    assert run["estimator"] == "exact" and {s.estimator for s in statuses} == {"exact"}, run
    last = messages["/odom"][-1][1].pose.pose.position
    assert scenario.goal_reached([last.x, last.y])  # it took the scenario's task (use_scenario) to its goal
