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
