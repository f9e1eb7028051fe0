"""Live tuning through a real roscore: dynamic_reconfigure changes sigma and the estimator of a running
planner, and an invalid value is refused (the old one stays)."""

from __future__ import annotations

from ros_driver import run_with_driver

DRIVER = """
    import dynamic_reconfigure.client
    from geometry_msgs.msg import PoseArray, Twist
    from nav_msgs.msg import Odometry, Path
    from dra_mppi_ros.msg import PlannerStatus

    odom_pub = rospy.Publisher("/odom", Odometry, queue_size=10)
    det_pub = rospy.Publisher("/pedestrians/detections", PoseArray, queue_size=10)
    path_pub = rospy.Publisher("/reference_path", Path, queue_size=1, latch=True)
    state = {"phase": "start", "cmd": (0.0, 0.0)}
    estimators, answers = {}, {}

    def on_cmd(msg):
        state["cmd"] = (msg.linear.x, msg.angular.z)

    def on_status(msg):
        if msg.num_samples:
            estimators.setdefault(state["phase"], set()).add(msg.estimator)

    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=10)
    rospy.Subscriber("/planner/status", PlannerStatus, on_status, queue_size=50)

    def tune():
        client = dynamic_reconfigure.client.Client("/planner/tuning", timeout=60)
        answers["initial"] = client.get_configuration(timeout=30)
        for phase, change in (("sigma", {"risk_threshold": 0.1}), ("invalid", {"estimator": "magic"}),
                              ("grid", {"estimator": "grid"})):
            answers[phase] = client.update_configuration(change)
            state["phase"] = phase
            time.sleep(1.5)
        state["phase"] = "done"

    t = 6.0
    deadline = time.time() + 90
    while time.time() < deadline:
        t += 0.05
        clock_pub.publish(Clock(clock=conversions.to_time(t)))
        if odom_pub.get_num_connections() and det_pub.get_num_connections() and path_pub.get_num_connections():
            break
        time.sleep(0.05)
    path_pub.publish(conversions.reference_path(t, [[0.0, 0.0], [60.0, 0.0]]))
    threading.Thread(target=tune, daemon=True).start()
    x = 0.0
    deadline = time.time() + 120
    while state["phase"] != "done" and time.time() < deadline:
        t += 0.05
        clock_pub.publish(Clock(clock=conversions.to_time(t)))
        v = state["cmd"][0]
        x += 0.05 * v
        odom_pub.publish(conversions.odometry(t, [x, 0.0, 0.0, v, 0.0]))
        det_pub.publish(conversions.pose_array(t, [[x + 8.0, 2.0]]))
        time.sleep(0.05)
    keys = ("risk_threshold", "estimator", "v_ref")
    say(answers={k: {n: a[n] for n in keys} for k, a in answers.items()},
        estimators={k: sorted(v) for k, v in estimators.items()})
    """


def test_dynamic_reconfigure_retunes_a_running_planner_and_refuses_invalid_values(roscore, tmp_path):
    report = run_with_driver(roscore, tmp_path, ["roslaunch", "dra_mppi_ros", "robot.launch", "use_sim_time:=true",
                                                 "output:=screen"], DRIVER, timeout=240)
    answers, estimators = report["answers"], report["estimators"]
    assert answers["initial"] == {"risk_threshold": 0.05, "estimator": "exact", "v_ref": 2.0}  # what runs
    assert answers["sigma"]["risk_threshold"] == 0.1
    assert answers["invalid"]["estimator"] == "exact" and answers["invalid"]["risk_threshold"] == 0.1
    assert answers["grid"]["estimator"] == "grid"
    assert estimators["invalid"] == ["exact"] and "grid" in estimators["grid"], estimators
    log = (tmp_path / "launch.log").read_text(errors="replace")
    assert "live tuning rejected" in log and "'magic' is not one of" in log
