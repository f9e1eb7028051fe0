"""``make demo``: one simulated crowd run through real ROS, recorded to a bag, then scored offline.

1. a private ``roscore`` on 127.0.0.1 (a free port; ROS_HOME and logs under the output folder);
2. ``roslaunch dra_mppi_ros sim.launch`` with the scenario (default: 8 pedestrians), headless,
   ``record:=true`` (``rosbag record`` of the evaluation topics) and ``shutdown_on_finish``: the
   simulator ends the launch at the goal or at the scenario's timeout;
3. the master is stopped, and the bag is scored by :mod:`dra_mppi_ros.evaluation` (rosbags, no ROS).

Every process started here runs in its own process group and is stopped (SIGINT, then SIGKILL) on
every exit path. The exit status is 0 when the run was recorded and scored, 1 otherwise: also when any
node of the launch died (roslaunch itself exits 0 when a required node dies; the demo reads its log,
:func:`launch_failures`), so a configuration error or a recorder that could not write its bag fails the
demo with the node's name and exit code.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from typing import Dict, List, Optional

from dra_mppi_ros.recording.topics import EVALUATION_TOPICS


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def ros_environment(port: int, home: str, log_dir: str, base: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """``base`` (default os.environ) with a private master on 127.0.0.1:``port``."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_MASTER_URI="http://127.0.0.1:%d" % port, ROS_IP="127.0.0.1", ROS_HOME=home,
               ROS_LOG_DIR=log_dir, PYTHONUNBUFFERED="1")
    env.pop("ROS_HOSTNAME", None)
    return env


def wait_for_master(uri: str, timeout: float, process: Optional[subprocess.Popen] = None) -> bool:
    """True once the master at ``uri`` answers (False after ``timeout`` s or when ``process`` died)."""
    master = xmlrpc.client.ServerProxy(uri)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if master.getSystemState("/demo")[0] == 1:
                return True
        except OSError:
            pass
        if process is not None and process.poll() is not None:
            return False
        time.sleep(0.2)
    return False


def stop_group(process: Optional[subprocess.Popen], grace: float = 20.0) -> None:
    """SIGINT to the process group of ``process`` (started with ``start_new_session``), SIGKILL after ``grace`` s.

    The grace covers the whole group, not only ``process``: ``rosbag record`` is a Python front end that exits
    at once on SIGINT while its C++ recorder is still closing the bag (index written, ``.active`` renamed);
    killing that child as a straggler then leaves a truncated ``.active`` file.
    """
    if process is None:
        return
    deadline = time.monotonic() + grace
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            process.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            pass
    while time.monotonic() < deadline and _group_alive(process.pid):
        time.sleep(0.05)
    try:  # stragglers of the group (children that did not end within the grace)
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    if process.poll() is None:
        process.wait()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a member we may not signal still exists
        return True
    return True


_REQUIRED_DEATH = re.compile(r"REQUIRED process \[(?P<name>[^\]]+)\] has died!\s*\n(?P<how>[^\n]*)")
_DEATH = re.compile(r"\[(?P<name>[^\]\s]+)\] process has died \[pid \d+, exit code (?P<code>-?\d+)")
_EXIT_CODE = re.compile(r"exit code (-?\d+)")


def launch_failures(log_text: str, finisher: str = "simulator") -> List[str]:
    """Node deaths in a roslaunch log that mean the launch failed, one line each (``"planner-4: exit code 2"``):
    every process that exited with a non-zero code, and a required one other than ``finisher`` (the
    simulator, which ends a run by exiting cleanly) that exited at all."""
    failures = ["%s: exit code %s" % (m.group("name"), m.group("code")) for m in _DEATH.finditer(log_text)]
    for match in _REQUIRED_DEATH.finditer(log_text):
        name, how = match.group("name"), match.group("how").strip()
        code = _EXIT_CODE.search(how)
        if code is not None and code.group(1) != "0":
            failures.append("%s: exit code %s" % (name, code.group(1)))
        elif not name.startswith(finisher + "-"):
            failures.append("%s: required node exited (%s)" % (name, how))
    return failures


def launch_arguments(args: argparse.Namespace, bag: str) -> List[str]:
    return [
        "roslaunch", "--wait", "dra_mppi_ros", "sim.launch",
        "scenario:=%s" % args.scenario, "planner:=%s" % args.planner, "seed:=%d" % args.seed,
        "record:=true", "bag:=%s" % bag, "rviz:=%s" % str(args.rviz).lower(),
        "real_time_factor:=%g" % args.real_time_factor, "shutdown_on_finish:=true",
    ] + list(args.launch_arg)


def score(bag: str) -> bool:
    """Print the scorer's metrics for ``bag``; False when it could not be scored."""
    from dra_mppi_ros.evaluation import load_scoring_config, score_bag
    from dra_mppi_ros.evaluation.metrics import describe_outcome

    result = score_bag(bag, load_scoring_config())
    print("\n== score (dra_mppi_ros.evaluation) ==")
    print(describe_outcome(result))
    if result.failed:
        return False
    for key, value in result.to_json_dict().items():
        if isinstance(value, float):
            print("  %-28s %.4g" % (key, value))
        elif isinstance(value, (int, bool, str)) and key not in ("file", "path") and value != "":
            print("  %-28s %s" % (key, value))
    return True


def topic_counts(bag: str) -> Dict[str, int]:
    """Messages per topic of ``bag`` (rosbags, no ROS)."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="corridor_8_unimodal", help="config/scenarios/NAME.yaml")
    parser.add_argument("--planner", default="dra_mppi", help="a registered planner (planning.planner_names())")
    parser.add_argument("--seed", type=int, default=-1, help="simulation seed (-1: the scenario's)")
    parser.add_argument("--real-time-factor", type=float, default=1.0,
                        help="simulated seconds per wall second (<1 gives a slow machine the planner's 5 Hz)")
    parser.add_argument("--rviz", action="store_true", help="show the run in rviz (needs a display)")
    parser.add_argument("--out", default=os.path.join("build", "demo"), help="folder of bags and logs")
    parser.add_argument("--timeout", type=float, default=150.0, help="wall seconds before the run is stopped")
    parser.add_argument("--bag", default=None, help="bag path (default: OUT/<scenario>_<planner>_<time>.bag)")
    parser.add_argument("--launch-arg", action="append", default=[], metavar="NAME:=VALUE",
                        help="a further sim.launch argument (repeatable), e.g. planner_config:=/tmp/planner.yaml")
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    for tool in ("roscore", "roslaunch"):
        if shutil.which(tool) is None:
            print("demo: %s not on PATH; source build/ws/devel/setup.bash (make demo does)" % tool, file=sys.stderr)
            return 1
    began = time.monotonic()
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = os.path.abspath(args.out)
    logs = os.path.join(out, "logs", stamp)
    os.makedirs(logs, exist_ok=True)
    bag = os.path.abspath(args.bag) if args.bag else os.path.join(out, "%s_%s_%s.bag" % (args.scenario, args.planner,
                                                                                        stamp))
    from dra_mppi_ros.planning import planner_names

    if args.planner not in planner_names():
        print("demo: --planner %r is not one of %s" % (args.planner, ", ".join(planner_names())), file=sys.stderr)
        return 2
    bad = [a for a in args.launch_arg if ":=" not in a]
    if bad:
        print("demo: --launch-arg %r is not NAME:=VALUE" % bad[0], file=sys.stderr)
        return 2
    port = free_port()
    env = ros_environment(port, os.path.join(out, "ros_home"), logs)
    core = launch = None
    launch_log = os.path.join(logs, "roslaunch.log")
    try:
        with open(os.path.join(logs, "roscore.log"), "w") as core_log:
            core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=core_log,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        if not wait_for_master(env["ROS_MASTER_URI"], 30.0, core):
            print("demo: roscore did not start (see %s)" % os.path.join(logs, "roscore.log"), file=sys.stderr)
            return 1
        print("demo: roscore on %s; roslaunch dra_mppi_ros sim.launch scenario:=%s planner:=%s (log: %s)"
              % (env["ROS_MASTER_URI"], args.scenario, args.planner, launch_log), flush=True)
        with open(launch_log, "w") as log:
            launch = subprocess.Popen(launch_arguments(args, bag), env=env, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True)
        try:
            launch.wait(timeout=args.timeout)
            finished = True
        except subprocess.TimeoutExpired:
            finished = False
            print("demo: the run did not end within %.0f s; stopping it" % args.timeout, file=sys.stderr)
        stop_group(launch)
        launch = None
    finally:
        stop_group(launch)
        stop_group(core)
    wall = time.monotonic() - began
    with open(launch_log) as log:
        died = launch_failures(log.read())
    for line in died:
        print("demo: a node of the launch died: %s (see %s)" % (line, launch_log), file=sys.stderr)
    if died:
        return 1
    if not os.path.isfile(bag):
        print("demo: no bag was written (%s); see the logs in %s" % (bag, logs), file=sys.stderr)
        return 1
    counts = topic_counts(bag)
    missing = [t for t in EVALUATION_TOPICS if not counts.get(t)]
    print("demo: run %s in %.1f s wall; bag %s (%d messages%s)"
          % ("finished" if finished else "stopped", wall, bag, sum(counts.values()),
             ", missing: " + ", ".join(missing) if missing else ""))
    try:
        scored = score(bag)
    except ImportError as exc:  # the scorer is optional at this level: print what the bag holds
        print("demo: scorer unavailable (%s); topics: %s" % (exc, counts))
        scored = True
    print("\ndemo: bag: %s" % bag)
    print("demo: logs: %s" % logs)
    return 0 if finished and scored and not missing else 1
