"""Test set-up: the package is importable with or without the catkin workspace sourced.

With ``build/ws/devel/setup.bash`` sourced, ``dra_mppi_ros`` resolves to catkin's devel package,
which also holds the generated ``dra_mppi_ros.msg``; otherwise ``src/`` is put on ``sys.path``
(core tests need no ROS at all).
"""

from __future__ import annotations

import importlib.util
import os
import sys

SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
if importlib.util.find_spec("dra_mppi_ros") is None:
    sys.path.insert(0, SRC)

import shutil  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402

import pytest  # noqa: E402

#: Set by ``make test``: ROS tests must run, a missing ROS installation fails instead of skipping.
REQUIRE_ROS = os.environ.get("DRA_MPPI_ROS_REQUIRE_ROS") == "1"
REPO = os.path.dirname(SRC)


def ros_missing_reason():
    """None when rospy, roscore and the generated messages are available; else why not."""
    if shutil.which("roscore") is None:
        return "roscore not on PATH (source build/ws/devel/setup.bash after make setup)"
    for module in ("rospy", "genpy", "dra_mppi_ros.msg"):
        try:
            importlib.import_module(module)
        except ImportError as exc:
            return "cannot import %s: %s (build the catkin workspace: make setup)" % (module, exc)
    return None


@pytest.fixture(scope="session")
def ros_env():
    """Environment for ROS subprocesses; skips (or fails under make test) without ROS."""
    reason = ros_missing_reason()
    if reason:
        if REQUIRE_ROS:
            pytest.fail("ROS integration test cannot run: " + reason)
        pytest.skip(reason)
    return dict(os.environ)


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def roscore(ros_env, tmp_path):
    """A private ROS master on 127.0.0.1 (random port); yields the env to run ROS processes with."""
    port = _free_port()
    env = dict(ros_env)
    env.update(
        ROS_MASTER_URI="http://127.0.0.1:%d" % port,
        ROS_IP="127.0.0.1",
        ROS_HOME=str(tmp_path / "ros_home"),
        ROS_LOG_DIR=str(tmp_path / "ros_log"),
        PYTHONUNBUFFERED="1",
    )
    env.pop("ROS_HOSTNAME", None)
    log = open(str(tmp_path / "roscore.log"), "w")
    proc = subprocess.Popen(
        ["roscore", "-p", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    deadline = time.time() + 30.0
    import xmlrpc.client

    master = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"])
    while True:
        try:
            code, _, _ = master.getSystemState("/pytest")
            if code == 1:
                break
        except OSError:
            pass
        if proc.poll() is not None or time.time() > deadline:
            log.close()
            raise RuntimeError("roscore did not start: %s" % open(str(tmp_path / "roscore.log")).read()[-2000:])
        time.sleep(0.2)
    try:
        yield env
    finally:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=15)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()
