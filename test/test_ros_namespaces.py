"""Two namespaced stacks on one master: each robot's commands come only from its own planner."""

from __future__ import annotations

from pathlib import Path

from ros_driver import run_with_driver

LAUNCH = Path(__file__).resolve().parent / "launch" / "two_robots.launch"

DRIVER = """
    from geometry_msgs.msg import PoseArray, Twist
    from nav_msgs.msg import Odometry, Path
    from dra_mppi_ros.msg import PlannerStatus

    # robot1 drives +x from (0, 0), robot2 drives -x from (0, 10): each along its own reference path
    robots = {"robot1": {"x": 0.0, "y": 0.0, "yaw": 0.0, "path": [[0.0, 0.0], [40.0, 0.0]]},
              "robot2": {"x": 0.0, "y": 10.0, "yaw": math.pi, "path": [[0.0, 10.0], [-40.0, 10.0]]}}
    statuses = {name: 0 for name in robots}
    for name, r in robots.items():
        r["cmd"] = (0.0, 0.0)
        r["odom"] = rospy.Publisher("/%s/odom" % name, Odometry, queue_size=10)
        r["det"] = rospy.Publisher("/%s/pedestrians/detections" % name, PoseArray, queue_size=10)
        r["ref"] = rospy.Publisher("/%s/reference_path" % name, Path, queue_size=1, latch=True)

        def on_cmd(msg, r=r):
            r["cmd"] = (msg.linear.x, msg.angular.z)

        def on_status(msg, name=name):
            statuses[name] += 1

        rospy.Subscriber("/%s/cmd_vel" % name, Twist, on_cmd, queue_size=10)
        rospy.Subscriber("/%s/planner/status" % name, PlannerStatus, on_status, queue_size=10)
    t = 5.0
    deadline = time.time() + 90
    while time.time() < deadline:
        t += 0.05
        clock_pub.publish(Clock(clock=conversions.to_time(t)))
        if all(r["odom"].get_num_connections() and r["det"].get_num_connections() and r["ref"].get_num_connections()
               for r in robots.values()) and all(statuses.values()):
            break
        time.sleep(0.05)
    for r in robots.values():
        r["ref"].publish(conversions.reference_path(t, r["path"]))
    for k in range(100):  # 5 s of simulated time
        t += 0.05
        clock_pub.publish(Clock(clock=conversions.to_time(t)))
        for r in robots.values():
            v, w = r["cmd"]
            r["yaw"] += 0.05 * w
            r["x"] += 0.05 * v * math.cos(r["yaw"])
            r["y"] += 0.05 * v * math.sin(r["yaw"])
            r["odom"].publish(conversions.odometry(t, [r["x"], r["y"], r["yaw"], v, w]))
            r["det"].publish(conversions.pose_array(t, [[r["x"] + 15.0, r["y"] + 20.0]]))
        time.sleep(0.05)
    state = master.getSystemState()
    publishers = {topic: sorted(nodes) for topic, nodes in state[0]}
    say(robots={n: [r["x"], r["y"]] for n, r in robots.items()}, publishers=publishers, statuses=statuses)
    """


def test_two_namespaced_stacks_drive_each_robot_from_its_own_planner(roscore, tmp_path):
    report = run_with_driver(roscore, tmp_path, ["roslaunch", str(LAUNCH), "output:=screen"], DRIVER)
    publishers = report["publishers"]
    for name in ("robot1", "robot2"):
        assert publishers["/%s/cmd_vel" % name] == ["/%s/planner" % name], publishers
        assert publishers["/%s/pedestrians/predictions" % name] == ["/%s/predictor" % name], publishers
        assert publishers["/%s/pedestrians/tracked" % name] == ["/%s/tracker" % name], publishers
    assert "/cmd_vel" not in publishers and "/pedestrians/predictions" not in publishers
    (x1, y1), (x2, y2) = report["robots"]["robot1"], report["robots"]["robot2"]
    assert x1 > 2.0 and abs(y1) < 1.0, report  # robot1 followed its own path (+x) ...
    assert x2 < -2.0 and abs(y2 - 10.0) < 1.0, report  # ... robot2 its own (-x)
