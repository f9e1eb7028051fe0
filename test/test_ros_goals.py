"""Goals through a real roscore: robot.launch (tracker, predictor, planner) on a /clock the test owns, with a
driver that simulates a unicycle integrating /cmd_vel and two pedestrians standing beside the way.

- move_base_simple/goal 6 m ahead is reached; /diagnostics says OK while driving and ERROR once the
  detections stop (the predictions go stale);
- the move_base action: a goal succeeds, one is aborted on goal_timeout, a cancel brakes with "goal
  cancelled" (PREEMPTED), a new goal pre-empts the active one.

The launch is robot.launch itself, included by a small launch file that sets the planner's ``goals`` and
``diagnostics`` parameters (roslaunch clears a node's parameters before it sets every parameter of the
launch, so these survive robot.launch's ``clear_params``).
"""

from __future__ import annotations

from ros_driver import run_with_driver
from test_ros_integration import tail

DRIVER = """
    import actionlib
    from actionlib_msgs.msg import GoalStatus
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray, PoseStamped, Twist
    from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String
    from dra_mppi_ros.msg import PlannerStatus

    MODE = sys.argv[1]
    PEDESTRIANS = [[4.0, 3.2], [11.0, -3.2]]
    STATES = {v: k for k, v in vars(GoalStatus).items() if k.isupper() and isinstance(v, int)}

    odom_pub = rospy.Publisher("/odom", Odometry, queue_size=10)
    det_pub = rospy.Publisher("/pedestrians/detections", PoseArray, queue_size=10)
    goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1)
    world = {"t": 6.0, "x": 0.0, "y": 0.0, "yaw": 0.0, "cmd": (0.0, 0.0), "detections": True, "run": True}
    log = {"status": [], "diag": [], "progress": []}

    def on_cmd(msg):
        world["cmd"] = (msg.linear.x, msg.angular.z)

    def on_status(msg):
        log["status"].append((world["t"], msg.status, msg.reason))

    def on_diagnostics(msg):
        for s in msg.status:
            if s.name == "planner: control loop":
                log["diag"].append((world["t"], s.level, s.message, s.hardware_id, world["cmd"][0]))

    def on_progress(msg):
        log["progress"].append(json.loads(msg.data))

    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=10)
    rospy.Subscriber("/planner/status", PlannerStatus, on_status, queue_size=50)
    rospy.Subscriber("/diagnostics", DiagnosticArray, on_diagnostics, queue_size=50)
    rospy.Subscriber("/planner/goal_progress", String, on_progress, queue_size=50)

    def simulate():
        while world["run"]:
            dt = 0.05
            world["t"] += dt
            t = world["t"]
            clock_pub.publish(Clock(clock=conversions.to_time(t)))
            v, w = world["cmd"]
            world["x"] += dt * v * math.cos(world["yaw"])
            world["y"] += dt * v * math.sin(world["yaw"])
            world["yaw"] += dt * w
            odom_pub.publish(conversions.odometry(t, [world["x"], world["y"], world["yaw"], v, w]))
            if world["detections"]:
                det_pub.publish(conversions.pose_array(t, PEDESTRIANS))
            time.sleep(dt)

    threading.Thread(target=simulate, daemon=True).start()

    def wait(condition, seconds, what):
        deadline = time.time() + seconds
        while not condition():
            if time.time() > deadline:
                say(error="timed out waiting for " + what, log=log, world=world)
                world["run"] = False
                sys.exit(1)
            time.sleep(0.05)

    # ready: odometry and predictions fresh, no path yet
    wait(lambda: any(r == "no reference path" for _, _, r in log["status"]), 90, "the planner to plan")

    def goal(dx, dy):
        g = MoveBaseGoal()
        g.target_pose = PoseStamped(header=conversions.header(0.0, "odom"),
                                    pose=conversions.pose(world["x"] + dx, world["y"] + dy))
        return g

    def distance(g):
        p = g.target_pose.pose.position
        return math.hypot(world["x"] - p.x, world["y"] - p.y)

    report = {}
    if MODE == "simple":
        target = goal(6.0, 0.0)
        wait(lambda: goal_pub.get_num_connections() >= 1, 30, "a subscriber of move_base_simple/goal")
        goal_pub.publish(target.target_pose)
        begin = world["t"]
        wait(lambda: distance(target) < 0.5 and abs(world["cmd"][0]) < 0.05, 40, "the goal to be reached")
        report["reached"] = dict(distance=distance(target), sim_time=world["t"] - begin)
        report["driving_diag"] = [d for d in log["diag"] if d[0] > begin and d[4] > 0.3]
        world["detections"] = False
        stopped = world["t"]
        wait(lambda: any(d[0] > stopped + 0.5 and d[1] >= 1 for d in log["diag"]), 20, "a diagnostics warning")
        report["stopped_diag"] = [d for d in log["diag"] if d[0] > stopped]
        report["stopped_status"] = [s for s in log["status"] if s[0] > stopped]
    else:
        clients = [actionlib.SimpleActionClient("move_base", MoveBaseAction) for _ in range(2)]
        for c in clients:
            assert c.wait_for_server(rospy.Duration(30.0)), "no move_base action server"
        client = clients[0]
        feedback = []

        def run_goal(g, seconds, what, **kwargs):
            client.send_goal(g, feedback_cb=lambda fb: feedback.append(fb.base_position.pose.position.x), **kwargs)
            wait(lambda: client.get_state() not in (GoalStatus.PENDING, GoalStatus.ACTIVE), seconds, what)
            return STATES[client.get_state()], client.get_goal_status_text()

        target = goal(3.0, 0.0)
        state, text = run_goal(target, 30, "the goal to succeed")
        report["succeed"] = dict(state=state, text=text, distance=distance(target), feedback=len(feedback),
                                 feedback_x=feedback[-1] if feedback else None)
        begin = world["t"]
        state, text = run_goal(goal(40.0, 0.0), 30, "the goal timeout")
        report["timeout"] = dict(state=state, text=text, sim_time=world["t"] - begin)
        time.sleep(1.0)
        report["timeout"]["after"] = log["status"][-1]

        client.send_goal(goal(30.0, 0.0))
        wait(lambda: world["cmd"][0] > 0.3, 20, "the robot to drive")
        client.cancel_goal()
        wait(lambda: client.get_state() == GoalStatus.PREEMPTED, 20, "the goal to be preempted")
        time.sleep(1.5)
        report["cancel"] = dict(state=STATES[client.get_state()], text=client.get_goal_status_text(),
                                cmd=world["cmd"], status=log["status"][-1])

        client.send_goal(goal(30.0, 0.0))
        wait(lambda: world["cmd"][0] > 0.3 and client.get_state() == GoalStatus.ACTIVE, 20, "the first goal")
        second = goal(25.0, 1.0)
        clients[1].send_goal(second)
        wait(lambda: client.get_state() == GoalStatus.PREEMPTED, 20, "the first goal to be preempted")
        wait(lambda: clients[1].get_state() == GoalStatus.ACTIVE, 20, "the second goal to be active")
        time.sleep(1.0)
        report["preempt"] = dict(first=STATES[client.get_state()], first_text=client.get_goal_status_text(),
                                 second=STATES[clients[1].get_state()], cmd=world["cmd"],
                                 progress=log["progress"][-1])
        clients[1].cancel_goal()
    world["run"] = False
    say(report=report)
    """

WRAPPER = """<launch>
  <include file="$(find dra_mppi_ros)/launch/robot.launch">
    <arg name="use_sim_time" value="true"/>
    <arg name="output" value="screen"/>
  </include>
  <rosparam ns="planner/goals">{goals}</rosparam>
  <!-- the machine running the tests is shared: timing thresholds loose, the levels' logic is unit-tested -->
  <rosparam ns="planner/diagnostics">
    {{compute_warn: 1.0, compute_error: 2.0, rate_tolerance: 0.5, age_warn: 0.45}}
  </rosparam>
</launch>
"""


def _run(roscore, tmp_path, mode, goals):
    launch_file = tmp_path / "goals.launch"
    launch_file.write_text(WRAPPER.format(goals=goals))
    last = run_with_driver(roscore, tmp_path, ["roslaunch", str(launch_file)], DRIVER, mode, timeout=150)
    assert "report" in last, (last, tail(tmp_path / "launch.log"))
    return last["report"], tail(tmp_path / "launch.log")


def test_a_simple_goal_is_reached_and_diagnostics_follow_the_inputs(roscore, tmp_path):
    report, log = _run(roscore, tmp_path, "simple", "{}")
    assert report["reached"]["distance"] < 0.5, (report["reached"], log)
    driving = report["driving_diag"]
    assert driving and all(d[1] == 0 for d in driving), (driving, log)
    assert all(d[3] == "/planner" for d in driving)  # hardware id: the node name
    stopped = report["stopped_diag"]
    late = [d for d in stopped if d[0] > stopped[0][0] + 1.0] or stopped
    assert any(d[1] == 2 and "predictions stale" in d[2] for d in late), (stopped, report["stopped_status"])


def test_the_move_base_action_succeeds_times_out_cancels_and_preempts(roscore, tmp_path):
    report, log = _run(roscore, tmp_path, "action", "{goal_timeout: 6.0}")
    succeed = report["succeed"]
    assert succeed["state"] == "SUCCEEDED" and succeed["text"].startswith("goal reached"), (succeed, log)
    assert succeed["distance"] < 0.6 and succeed["feedback"] >= 3 and succeed["feedback_x"] > 1.0, succeed

    timeout = report["timeout"]
    assert timeout["state"] == "ABORTED", (timeout, log)
    assert timeout["text"].startswith("timeout: goal not reached within 6.0 s"), timeout
    assert 5.5 < timeout["sim_time"] < 9.0, timeout
    assert timeout["after"][1] == 1 and timeout["after"][2].startswith("goal aborted: timeout"), timeout

    cancel = report["cancel"]
    assert cancel["state"] == "PREEMPTED" and cancel["text"] == "goal cancelled", (cancel, log)
    assert cancel["cmd"] == [0.0, 0.0] and cancel["status"][1:] == [1, "goal cancelled"], cancel

    preempt = report["preempt"]
    assert preempt["first"] == "PREEMPTED" and preempt["first_text"] == "preempted by a new goal", (preempt, log)
    assert preempt["second"] == "ACTIVE" and preempt["cmd"][0] > 0.3, preempt
    assert preempt["progress"]["state"] == "ACTIVE" and preempt["progress"]["source"] == "move_base", preempt
