"""The package's configuration files and how layers of configuration combine: one lookup, one merge.

- :func:`config_path`: ``config/<name>`` of the package, found in ``DRA_MPPI_ROS_CONFIG_DIR``, the source
  tree (a checkout or a catkin workspace linking it), or ``share/dra_mppi_ros/config`` of every
  ``CMAKE_PREFIX_PATH`` entry (a catkin install);
- :func:`deep_merge`: a layer of overrides merged over a base, nested mappings key by key.
"""

from __future__ import annotations

import copy
import os
from typing import Any, Dict, List, Mapping, Optional

PACKAGE = "dra_mppi_ros"


def deep_merge(base: Mapping[str, Any], overrides: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """Deep copy of ``base`` with ``overrides`` merged in (nested mappings key by key; neither is modified)."""
    out = copy.deepcopy(dict(base))
    for key, value in (overrides or {}).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def source_config_dir() -> str:
    """``config/`` of the source tree this module is in (a checkout, or a catkin workspace linking it)."""
    here = os.path.dirname(os.path.realpath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", "..", "config"))


def config_directories() -> List[str]:
    """Candidate ``config/`` folders, most specific first: ``DRA_MPPI_ROS_CONFIG_DIR``, the source tree,
    ``share/dra_mppi_ros/config`` of every ``CMAKE_PREFIX_PATH`` entry."""
    candidates = []
    if os.environ.get("DRA_MPPI_ROS_CONFIG_DIR"):
        candidates.append(os.environ["DRA_MPPI_ROS_CONFIG_DIR"])
    candidates.append(source_config_dir())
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
