"""A rosbags type store with ROS Noetic's standard types and this package's messages.

Pure Python: no ROS, no genpy. The message definitions are read from the package's ``msg/`` folder
(source checkout, or ``share/dra_mppi_ros/msg`` of an install; ``DRA_MPPI_ROS_MSG_DIR`` overrides).
"""

from __future__ import annotations

import functools
import glob
import os
from typing import Dict

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

PACKAGE = "dra_mppi_ros"


def msg_directory() -> str:
    """The folder holding this package's ``*.msg`` files."""
    candidates = []
    if os.environ.get("DRA_MPPI_ROS_MSG_DIR"):
        candidates.append(os.environ["DRA_MPPI_ROS_MSG_DIR"])
    here = os.path.dirname(os.path.realpath(__file__))
    candidates.append(os.path.normpath(os.path.join(here, "..", "..", "..", "msg")))  # source tree
    for prefix in os.environ.get("CMAKE_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(os.path.join(prefix, "share", PACKAGE, "msg"))
    for path in candidates:
        if os.path.isfile(os.path.join(path, "AgentArray.msg")):
            return path
    raise FileNotFoundError(
        "cannot find the %s msg/ folder (looked in: %s); set DRA_MPPI_ROS_MSG_DIR" % (PACKAGE, ", ".join(candidates))
    )


def package_message_definitions(directory: str = "") -> Dict[str, str]:
    """``{"dra_mppi_ros/msg/Agent": "<definition text>", ...}`` read from ``directory``."""
    directory = directory or msg_directory()
    defs = {}
    for path in sorted(glob.glob(os.path.join(directory, "*.msg"))):
        name = os.path.splitext(os.path.basename(path))[0]
        with open(path) as stream:
            defs["%s/msg/%s" % (PACKAGE, name)] = stream.read()
    if not defs:
        raise FileNotFoundError("no .msg files in %s" % directory)
    return defs


@functools.lru_cache(maxsize=None)
def project_typestore(directory: str = ""):
    """ROS1 Noetic type store with the package messages registered (cached per directory)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    for name, text in package_message_definitions(directory).items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store
