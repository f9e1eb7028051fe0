"""Check (and on Debian as root, install) the system packages the project needs.

Runs with ``/usr/bin/python3`` before any virtual environment exists, so it uses the standard
library only. ``make setup`` calls ``python3 -m dra_mppi_ros.tools.system_packages --install``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from typing import Callable, Iterable, List, Sequence

#: Debian 12 packages: ROS 1 runtime, catkin + message generation, msg definitions, actionlib (the move_base
#: action), diagnostic_updater, rviz + Xvfb.
REQUIRED_PACKAGES = (
    "ros-core",
    "python3-rospy",
    "python3-rosbag",
    "python3-roslaunch",
    "python3-rostopic",
    "python3-rostest",
    "librostest-dev",
    "rosbash",
    "catkin",
    "ros-message-generation",
    "ros-message-runtime",
    "ros-std-msgs",
    "ros-geometry-msgs",
    "ros-nav-msgs",
    "ros-visualization-msgs",
    "python3-std-msgs",
    "python3-geometry-msgs",
    "python3-nav-msgs",
    "python3-visualization-msgs",
    "python3-tf2-msgs",
    "python3-tf2-ros",
    "ros-actionlib-msgs",
    "python3-actionlib-msgs",
    "python3-actionlib",
    "ros-move-base-msgs",
    "python3-move-base-msgs",
    "ros-diagnostic-msgs",
    "python3-diagnostic-msgs",
    "python3-diagnostic-updater",
    "python3-dynamic-reconfigure",
    "libdynamic-reconfigure-config-init-mutex-dev",
    "python3-venv",
    "g++",
    "make",
    "rviz",
    "xvfb",
)


def dpkg_installed(package: str) -> bool:
    """True when dpkg reports ``package`` as installed."""
    if shutil.which("dpkg-query") is None:
        return False
    result = subprocess.run(
        ["dpkg-query", "-W", "-f=${Status}", package],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        check=False,
    )
    return result.returncode == 0 and result.stdout.strip().endswith("installed") and (
        "not-installed" not in result.stdout
    )


def missing_packages(
    required: Iterable[str] = REQUIRED_PACKAGES,
    is_installed: Callable[[str], bool] = dpkg_installed,
) -> List[str]:
    """The packages of ``required`` that ``is_installed`` says are missing, in order."""
    return [name for name in required if not is_installed(name)]


def apt_command(packages: Sequence[str]) -> str:
    """The exact command line that installs ``packages``."""
    return "apt-get install -y " + " ".join(packages)


def ensure_packages(
    required: Iterable[str] = REQUIRED_PACKAGES,
    is_installed: Callable[[str], bool] = dpkg_installed,
    is_root: bool | None = None,
    install: bool = True,
    run: Callable[..., object] = subprocess.check_call,
    out=sys.stderr,
) -> int:
    """Install what is missing when root; otherwise print the apt-get line. Returns an exit code."""
    missing = missing_packages(required, is_installed)
    if not missing:
        return 0
    if is_root is None:
        is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    if not (is_root and install):
        why = "not running as root" if not is_root else "installation disabled"
        print(
            "dra_mppi_ros: missing system packages (%s). Install them with:\n  sudo %s"
            % (why, apt_command(missing)),
            file=out,
        )
        return 1
    print("dra_mppi_ros: installing %d system packages: %s" % (len(missing), " ".join(missing)), file=out)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    run(["apt-get", "update", "-qq"], env=env)
    run(["apt-get", "install", "-y", "-qq", "--no-install-recommends"] + list(missing), env=env)
    still = missing_packages(missing, is_installed)
    if still:
        print("dra_mppi_ros: apt-get did not install: %s" % " ".join(still), file=out)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--install", action="store_true", help="apt-get install missing packages when root")
    args = parser.parse_args(argv)
    return ensure_packages(install=args.install)


if __name__ == "__main__":
    sys.exit(main())
