"""Launch + driver tests: a launch runs the nodes while a driver process (a rospy node) owns /clock, feeds
the inputs and reports what it observed as one JSON line. Shared by the ROS integration tests."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any, Dict, Sequence

from test_ros_integration import start, stop, tail

#: The start of every driver: waits for roslaunch's /use_sim_time, then ``rospy.init_node("driver")``; defines
#: ``say(**fields)`` (one JSON line), ``clock_pub`` and ``conversions``.
PREAMBLE = textwrap.dedent(
    """
    import json, math, sys, threading, time
    import rosgraph, rospy
    from rosgraph_msgs.msg import Clock
    from dra_mppi_ros.ros import conversions

    def say(**fields):
        print(json.dumps(fields), flush=True)

    master = rosgraph.Master("/driver")
    deadline = time.time() + 60
    while not master.hasParam("/use_sim_time"):  # roslaunch sets it; rospy reads it in init_node
        assert time.time() < deadline, "no /use_sim_time"
        time.sleep(0.1)
    rospy.init_node("driver")
    clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
    """
)


def run_with_driver(roscore: Dict[str, str], tmp_path: Path, launch: Sequence[str], body: str,
                    *driver_args: str, timeout: float = 180.0) -> Dict[str, Any]:
    """Start ``launch`` (a roslaunch command line), run ``PREAMBLE + body`` with ``driver_args``; return the
    driver's last JSON line as a dict (the launch log's tail is in the assertion message when there is none)."""
    proc = driver = None
    log = tmp_path / "launch.log"
    try:
        proc = start(list(launch), roscore, log)
        driver = subprocess.Popen([sys.executable, "-c", PREAMBLE + textwrap.dedent(body), *driver_args],
                                  env=roscore, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  start_new_session=True)
        out, _ = driver.communicate(timeout=timeout)
    finally:
        stop(driver)
        stop(proc)
    lines = [line for line in out.splitlines() if line.startswith("{")]
    assert lines, out[-4000:] + "\n" + tail(log)
    return json.loads(lines[-1])
