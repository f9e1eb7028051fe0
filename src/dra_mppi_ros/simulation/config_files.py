"""Locate the package's ``config/`` files (source checkout or catkin install) by name."""

from __future__ import annotations

import os
from typing import List

PACKAGE = "dra_mppi_ros"


def config_directories() -> List[str]:
    """Candidate ``config/`` folders, most specific first: ``DRA_MPPI_ROS_CONFIG_DIR``, the source tree,
    ``share/dra_mppi_ros/config`` of every ``CMAKE_PREFIX_PATH`` entry."""
    candidates = []
    if os.environ.get("DRA_MPPI_ROS_CONFIG_DIR"):
        candidates.append(os.environ["DRA_MPPI_ROS_CONFIG_DIR"])
    here = os.path.dirname(os.path.realpath(__file__))
    candidates.append(os.path.normpath(os.path.join(here, "..", "..", "..", "config")))
    for prefix in os.environ.get("CMAKE_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(os.path.join(prefix, "share", PACKAGE, "config"))
    return candidates


def config_path(name: str) -> str:
    """The path of ``config/<name>`` (e.g. ``"simulator.yaml"``); FileNotFoundError naming the places tried."""
    tried = []
    for directory in config_directories():
        path = os.path.join(directory, name)
        if os.path.isfile(path):
            return path
        tried.append(path)
    raise FileNotFoundError("cannot find config/%s (looked in: %s); set DRA_MPPI_ROS_CONFIG_DIR"
                            % (name, ", ".join(tried)))
