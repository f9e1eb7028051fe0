"""rviz with the shipped config under Xvfb, during a simulated run: it renders, and a screenshot is kept.

The screenshot goes to ``build/test-artefacts/rviz.png``. Skips (with the reason) where rviz, Xvfb or
Pillow's X11 grab are missing; under ``make test`` (DRA_MPPI_ROS_REQUIRE_ROS=1) that fails instead.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from test_ros_integration import sim_launch, stop, tail

REPO = Path(__file__).resolve().parents[1]
ARTEFACT = REPO / "build" / "test-artefacts" / "rviz.png"
REQUIRE = os.environ.get("DRA_MPPI_ROS_REQUIRE_ROS") == "1"

#: Messages rviz prints on Debian 12 that are not rendering errors: the Debian build looks for a
#: catkin package ``media_export`` (an ogre plugin path helper) that Debian does not ship.
BENIGN = ("no such package media_export", "error while executing command")


def _missing():
    for tool in ("rviz", "Xvfb"):
        if shutil.which(tool) is None:
            return "%s not installed (make setup installs rviz and xvfb on Debian)" % tool
    try:
        from PIL import ImageGrab, features  # noqa: F401

        if not features.check("xcb"):
            return "Pillow was built without XCB: cannot grab an X screenshot"
    except ImportError:
        return "Pillow not installed: cannot take the screenshot"
    return None


@pytest.fixture
def xvfb():
    reason = _missing()
    if reason:
        if REQUIRE:
            pytest.fail("rviz test cannot run: " + reason)
        pytest.skip(reason)
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1280x720x24", "-nolisten", "tcp"],
                            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    os.close(write_fd)
    with os.fdopen(read_fd) as stream:
        display = stream.readline().strip()  # Xvfb writes the display number once it accepts clients
    try:
        if not display:
            pytest.fail("Xvfb did not start")
        yield ":" + display
    finally:
        stop(proc, grace=5.0)


def test_rviz_renders_the_run_with_the_shipped_config(roscore, xvfb, tmp_path):
    from PIL import ImageGrab

    env = dict(roscore, DISPLAY=xvfb, XDG_RUNTIME_DIR=tempfile.mkdtemp(dir=str(tmp_path)))
    log = tmp_path / "launch.log"
    launch = sim_launch(env, log, "scenario:=corridor_4_unimodal", "rviz:=true")
    try:
        deadline = time.monotonic() + 120
        while "run started" not in log.read_text(errors="replace"):
            assert launch.poll() is None and time.monotonic() < deadline, tail(log)
            time.sleep(0.5)
        time.sleep(6.0)  # let the robot drive into the crowd and rviz draw a few frames
        image = ImageGrab.grab(xdisplay=xvfb)
        output = log.read_text(errors="replace")
        rviz_alive = launch.poll() is None and "[rviz-" in output and "process has died" not in output
    finally:
        stop(launch)
    ARTEFACT.parent.mkdir(parents=True, exist_ok=True)
    image.save(str(ARTEFACT))
    print("rviz screenshot: %s" % ARTEFACT)
    assert rviz_alive, tail(log)
    errors = [line for line in output.splitlines()
              if re.search(r"\[ERROR\]|\[FATAL\]|Traceback", line) and not any(b in line for b in BENIGN)]
    assert not errors, "\n".join(errors)
    assert image.size == (1280, 720)
    # the scene holds the pedestrians (magenta cylinders) and the plan / robot (blue), not just the grid
    pixels = np.asarray(image.convert("RGB"), dtype=int).reshape(-1, 3)
    r, g, b = pixels.T
    magenta = int(np.sum((r > 150) & (g < 90) & (b > 80)))
    blue = int(np.sum((b > 150) & (r < 90)))
    walls = int(np.sum((r > 200) & (g > 200) & (b > 200)))
    assert magenta > 100 and blue > 100 and walls > 1000, (magenta, blue, walls)
