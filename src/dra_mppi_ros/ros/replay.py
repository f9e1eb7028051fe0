"""``scripts/replay``: re-run tracker, predictor and planner open-loop on a recorded bag, recording their outputs.

1. The input bag is inspected with rosbags (no ROS): it must hold odometry and detections (``--odom``,
   ``--detections``); a ``dra_mppi_ros/AgentArray`` detections topic is replayed as labelled (motion capture).
   The planner config is ``--planner-config`` (default: the one the run recorded in ``/scenario``'s ``run``
   section, else the scenario's task on ``config/planner.yaml``, else ``config/planner.yaml``) with ``--planner``
   and ``--estimator`` applied, written to the log folder; likewise the tracker and predictor configs the run
   recorded. The predictor is ``--predictor``, else the recorded one, else ``constant_velocity``.
2. A private ``roscore`` on 127.0.0.1 (a free port; :mod:`dra_mppi_ros.ros.demo`'s helpers), then
   ``roslaunch dra_mppi_ros robot.launch use_sim_time:=true`` with those configs, and ``rosbag record`` of the
   new outputs and the replayed inputs to the output bag (``*.bag.active`` until it is closed).
3. Once the planner, tracker, predictor and recorder are subscribed, ``rosbag play --clock`` of the input
   topics only (odometry, detections, and ``/reference_path`` / ``/move_base_simple/goal`` when the bag has
   them): the recorded planner outputs are not played, so they cannot collide with the new ones, and the
   clock is the recording's. The robot does not move: the commands are computed on the recorded motion.
4. When the input bag ends (plus ``--grace`` wall seconds for the last step), the recorder is stopped (SIGINT:
   it closes the bag), then the launch and the master.

Exit status: 0 when the output bag holds planner status and commands; 1 when a node of the launch died
(:func:`~dra_mppi_ros.ros.demo.launch_failures` on the roslaunch log, read before the launch is stopped),
roscore, the recorder or the player failed, or the output lacks those topics; 2 for bad arguments or an input
bag that cannot be replayed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from dra_mppi_ros.ros.demo import free_port, launch_failures, ros_environment, stop_group, topic_counts, wait_for_master

#: What the replayed nodes publish (all recorded to the output bag, with the replayed inputs).
OUTPUT_TOPICS = ("/cmd_vel", "/pedestrians/tracked", "/pedestrians/predictions", "/planner/status", "/planner/plan")
#: Inputs played when the bag holds them, besides odometry and detections.
OPTIONAL_INPUTS = ("/reference_path", "/move_base_simple/goal")
RECORDER = "replay_recorder"


class ReplayError(Exception):
    """The input cannot be replayed (exit status 2) or the replay failed (1); ``status`` holds which."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


def inspect_bag(path: str) -> Dict[str, Any]:
    """``{"topics": {topic: (ROS 1 type, count)}, "start": s, "end": s, "scenario": YAML text or None}`` of a bag
    (receive times: what ``rosbag play`` paces by)."""
    from rosbags.highlevel import AnyReader

    if not os.path.isfile(path):
        raise ReplayError("no such bag: %s" % path, 2)
    try:
        with AnyReader([Path(path)]) as reader:
            topics = {c.topic: (c.msgtype.replace("/msg/", "/"), c.msgcount) for c in reader.connections}
            scenario = None
            if topics.get("/scenario", ("", 0))[1]:
                connections = [c for c in reader.connections if c.topic == "/scenario"]
                for connection, _, raw in reader.messages(connections=connections):
                    scenario = reader.deserialize(raw, connection.msgtype).data
                    break
            return {"topics": topics, "start": reader.start_time * 1e-9, "end": reader.end_time * 1e-9,
                    "scenario": scenario}
    except ReplayError:
        raise
    except Exception as exc:  # rosbags raises several types for damaged files
        raise ReplayError("cannot read %s: %s: %s" % (path, type(exc).__name__, exc), 2) from None


def node_configs(args: argparse.Namespace, scenario_text: Optional[str], folder: str) -> Tuple[List[str], str]:
    """The robot.launch arguments giving the planner (and, when the run recorded them, tracker and predictor)
    configs as files written to ``folder``, and the predictor's name."""
    import yaml

    from dra_mppi_ros.configuration import load_yaml
    from dra_mppi_ros.planning import merge_config, validate_planner_config
    from dra_mppi_ros.task import Scenario, planner_config_for

    run: Dict[str, Any] = {}
    scenario = None
    if scenario_text is not None:
        scenario = Scenario.from_yaml_text(scenario_text)
        run = scenario.run
    if args.planner_config:
        planner = load_yaml(args.planner_config)
    elif isinstance(run.get("planner_config"), dict):
        planner = run["planner_config"]
    elif scenario is not None:
        planner = planner_config_for(scenario)
    else:
        planner = load_yaml(_package_config("planner.yaml"))
    overrides: Dict[str, Any] = {"planner": args.planner}
    if args.estimator:
        overrides["estimator"] = args.estimator
    planner = validate_planner_config(merge_config(planner, overrides), source="replay planner config")
    launch = []
    files = {"planner_config": planner}
    if args.tracker_config:
        launch.append("tracker_config:=%s" % os.path.abspath(args.tracker_config))
    elif isinstance(run.get("tracker_config"), dict):
        files["tracker_config"] = run["tracker_config"]
    predictor_name = args.predictor or "constant_velocity"
    if args.predictor_config:
        launch.append("predictor_config:=%s" % os.path.abspath(args.predictor_config))
    elif isinstance(run.get("predictor_config"), dict):
        files["predictor_config"] = run["predictor_config"]
        predictor_name = args.predictor or str(run["predictor_config"].get("name") or predictor_name)
    elif scenario is not None and not args.predictor:
        predictor_name = str(scenario.perception.predictor)
    for name, config in files.items():
        path = os.path.join(folder, name.replace("_config", ".yaml"))
        with open(path, "w") as stream:
            yaml.safe_dump(config, stream, sort_keys=False)
        launch.append("%s:=%s" % (name, path))
    return launch, predictor_name


def _package_config(name: str) -> str:
    from dra_mppi_ros.configuration import config_path

    return config_path(name)


def launch_command(args: argparse.Namespace, config_args: List[str], predictor: str, labelled: bool) -> List[str]:
    return [
        "roslaunch", "--wait", "dra_mppi_ros", "robot.launch", "use_sim_time:=true", "output:=screen",
        "planner:=%s" % args.planner, "predictor:=%s" % predictor, "odom:=%s" % args.odom,
        "detections:=%s" % args.detections, "labelled:=%s" % str(labelled).lower(),
    ] + config_args + list(args.launch_arg)


def wait_until_connected(uri: str, odom: str, detections: str, timeout: float,
                         alive: List[subprocess.Popen]) -> Optional[str]:
    """None once the nodes are subscribed (planner to odometry and predictions, tracker to detections, predictor to
    the tracks, the recorder to the outputs) and the planner publishes its status; else what is missing."""
    master = xmlrpc.client.ServerProxy(uri)
    needed = {odom: ("/planner", "/" + RECORDER), detections: ("/tracker", "/" + RECORDER),
              "/pedestrians/tracked": ("/predictor", "/" + RECORDER),
              "/pedestrians/predictions": ("/planner", "/" + RECORDER),
              "/planner/status": ("/" + RECORDER,), "/cmd_vel": ("/" + RECORDER,)}
    deadline = time.monotonic() + timeout
    missing = ["the master"]
    while time.monotonic() < deadline:
        if any(p.poll() is not None for p in alive):
            return "a process exited while waiting for the nodes"
        try:
            _, _, (publishers, subscribers, _) = master.getSystemState("/replay")
        except OSError:
            time.sleep(0.5)
            continue
        subs = {topic: set(nodes) for topic, nodes in subscribers}
        pubs = {topic: set(nodes) for topic, nodes in publishers}
        missing = ["%s on %s" % (node, topic) for topic, nodes in needed.items() for node in nodes
                   if node not in subs.get(topic, set())]
        if "/planner" not in pubs.get("/planner/status", set()):
            missing.append("/planner publishing /planner/status")
        if not missing:
            return None
        time.sleep(0.5)
    return "not connected after %.0f s: %s" % (timeout, ", ".join(missing))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="recorded bag (odometry + detections; a robot bag or a simulated run)")
    parser.add_argument("-o", "--out", help="output bag (default: BAG without .bag + _replay_PLANNER.bag)")
    from dra_mppi_ros.planning.registry import planner_names

    parser.add_argument("--planner", default="dra_mppi", choices=planner_names(),
                        help="a registered planner (dra_mppi_ros.planning.registry)")
    parser.add_argument("--estimator", default="", help="risk estimator (default: the planner config's)")
    parser.add_argument("--predictor", default="", help="constant_velocity | markov_chain (default: the recorded "
                        "run's, else constant_velocity)")
    parser.add_argument("--planner-config", default="", help="planner YAML (default: the recorded run's, see above)")
    parser.add_argument("--tracker-config", default="", help="tracker YAML (default: the recorded run's, else "
                        "config/tracker.yaml)")
    parser.add_argument("--predictor-config", default="", help="predictor YAML (default: the recorded run's, else "
                        "config/predictor.yaml)")
    parser.add_argument("--odom", default="/odom", help="odometry topic in the bag (default /odom)")
    parser.add_argument("--detections", default="/pedestrians/detections",
                        help="detections topic in the bag (PoseArray, or AgentArray: labelled)")
    parser.add_argument("--rate", type=float, default=1.0, help="rosbag play rate factor (default 1)")
    parser.add_argument("--grace", type=float, default=1.5, help="wall seconds to record after the bag ended")
    parser.add_argument("--start-timeout", type=float, default=90.0, help="wall seconds for the nodes to start")
    parser.add_argument("--logs", default="", help="folder of logs and configs (default: OUT without .bag + .logs)")
    parser.add_argument("--launch-arg", action="append", default=[], metavar="NAME:=VALUE",
                        help="a further robot.launch argument (repeatable)")
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _replay(args)
    except ReplayError as exc:
        print("replay: %s" % exc, file=sys.stderr)
        return exc.status


def _replay(args: argparse.Namespace) -> int:
    for tool in ("roscore", "roslaunch", "rosbag"):
        if shutil.which(tool) is None:
            raise ReplayError("%s not on PATH; source the catkin workspace (build/ws/devel/setup.bash)" % tool, 2)
    bad = [a for a in args.launch_arg if ":=" not in a]
    if bad:
        raise ReplayError("--launch-arg %r is not NAME:=VALUE" % bad[0], 2)
    if not args.rate > 0.0:
        raise ReplayError("--rate must be > 0, got %r" % args.rate, 2)
    source = os.path.abspath(args.bag)
    info = inspect_bag(source)
    topics = info["topics"]
    for name, option in ((args.odom, "--odom"), (args.detections, "--detections")):
        if not topics.get(name, ("", 0))[1]:
            raise ReplayError("%s has no %s messages (%s)" % (source, name, option), 2)
    labelled = topics[args.detections][0] == "dra_mppi_ros/AgentArray"
    stem = source[:-len(".bag")] if source.endswith(".bag") else source
    out = os.path.abspath(args.out) if args.out else "%s_replay_%s.bag" % (stem, args.planner)
    if os.path.abspath(out) == source:
        raise ReplayError("the output bag would replace the input", 2)
    logs = os.path.abspath(args.logs) if args.logs else (out[:-len(".bag")] if out.endswith(".bag") else out) + ".logs"
    os.makedirs(logs, exist_ok=True)
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    try:
        config_args, predictor = node_configs(args, info["scenario"], logs)
    except Exception as exc:  # ConfigError, an unreadable file: the replay cannot start
        raise ReplayError("configuration: %s" % exc, 2) from None
    played = [args.odom, args.detections] + [t for t in OPTIONAL_INPUTS if topics.get(t, ("", 0))[1]]
    recorded = sorted(set(OUTPUT_TOPICS) | set(played))
    for stale in (out, out + ".active"):
        if os.path.exists(stale):
            os.remove(stale)

    env = ros_environment(free_port(), os.path.join(logs, "ros_home"), logs)
    launch_log = os.path.join(logs, "roslaunch.log")
    core = launch = recorder = player = None
    span = (info["end"] - info["start"]) / args.rate
    began = time.monotonic()
    died: List[str] = []
    try:
        port = env["ROS_MASTER_URI"].rsplit(":", 1)[1]
        core = _start(["roscore", "-p", port], env, os.path.join(logs, "roscore.log"))
        if not wait_for_master(env["ROS_MASTER_URI"], 30.0, core):
            raise ReplayError("roscore did not start (see %s)" % os.path.join(logs, "roscore.log"))
        command = launch_command(args, config_args, predictor, labelled)
        print("replay: %s -> %s: %s (log: %s)" % (source, out, " ".join(command[3:]), launch_log), flush=True)
        launch = _start(command, env, launch_log)
        if not _wait_for_param(env["ROS_MASTER_URI"], "/use_sim_time", 60.0, launch):
            raise ReplayError("robot.launch did not set /use_sim_time (see %s)" % launch_log)
        recorder = _start(["rosbag", "record", "-O", out, "__name:=" + RECORDER] + recorded, env,
                          os.path.join(logs, "record.log"))
        problem = wait_until_connected(env["ROS_MASTER_URI"], args.odom, args.detections, args.start_timeout,
                                       [core, launch, recorder])
        if problem is not None:
            died = _failures(launch_log)
            raise ReplayError("the nodes did not start: %s%s (see %s)" % (
                problem, "; died: " + ", ".join(died) if died else "", logs))
        player = _start(["rosbag", "play", "--clock", "-r", "%g" % args.rate, source, "--topics"] + played, env,
                        os.path.join(logs, "play.log"))
        try:
            player.wait(timeout=span + 60.0)
        except subprocess.TimeoutExpired:
            raise ReplayError("rosbag play did not finish within %.0f s (see %s)" % (span + 60.0, logs)) from None
        if player.returncode != 0:
            raise ReplayError("rosbag play exited with %d (see %s)" % (player.returncode,
                                                                       os.path.join(logs, "play.log")))
        time.sleep(max(args.grace, 0.0))
        died = _failures(launch_log)  # before anything is stopped: a node that died during the replay
        if launch.poll() is not None and not died:
            died = ["roslaunch exited early (status %s)" % launch.returncode]
        stop_group(recorder)
        recorder_status, recorder = recorder.returncode, None
    finally:
        for process in (player, recorder, launch, core):
            stop_group(process)
    for line in died:
        print("replay: a node of the launch died: %s (see %s)" % (line, launch_log), file=sys.stderr)
    if not os.path.isfile(out):
        print("replay: the recorder wrote no bag (status %s; see %s)" % (recorder_status, logs), file=sys.stderr)
        return 1
    counts = topic_counts(out)
    missing = [t for t in ("/planner/status", "/cmd_vel") if not counts.get(t)]
    print("replay: %s: %.1f s of bag replayed in %.1f s wall; %s%s" % (
        out, info["end"] - info["start"], time.monotonic() - began,
        ", ".join("%s %d" % (t, counts.get(t, 0)) for t in recorded),
        "; missing: " + ", ".join(missing) if missing else ""))
    print("replay: logs and configs: %s" % logs)
    return 1 if died or missing else 0


def _start(command: List[str], env: Dict[str, str], log_path: str) -> subprocess.Popen:
    with open(log_path, "w") as log:
        return subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _failures(launch_log: str) -> List[str]:
    with open(launch_log, errors="replace") as log:
        return launch_failures(log.read(), finisher="")


def _wait_for_param(uri: str, name: str, timeout: float, process: subprocess.Popen) -> bool:
    master = xmlrpc.client.ServerProxy(uri)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        try:
            if master.hasParam("/replay", name)[2]:
                return True
        except OSError:
            pass
        time.sleep(0.3)
    return False
