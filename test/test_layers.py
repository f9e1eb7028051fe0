"""The package's layers, read from the source (every import statement, module level or inside a function):
ROS stays at the edges, the apps (experiments/, bench/) stay above the library, the live ROS path does not go
through the bag writer."""

from __future__ import annotations

import ast
import os
import re
from typing import Dict, List, Set

import pytest

SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src", "dra_mppi_ros")
ROS_ROOTS = {"rospy", "genpy", "roslib", "rosgraph", "tf2_ros", "tf2_py", "actionlib", "dynamic_reconfigure",
             "diagnostic_updater", "roslaunch", "rosbag"}
MSG_PACKAGES = {"std_msgs", "geometry_msgs", "nav_msgs", "tf2_msgs", "visualization_msgs", "actionlib_msgs",
                "move_base_msgs", "diagnostic_msgs", "rosgraph_msgs"}


#: A string that names a module for a lazy import: ``dra_mppi_ros.x.y`` or ``dra_mppi_ros.x.y:ATTRIBUTE``.
LAZY = re.compile(r"^dra_mppi_ros(\.\w+)+(:\w+)?$")


def _module_name(path: str) -> str:
    rel = os.path.relpath(path, os.path.dirname(SRC))[:-3].replace(os.sep, ".")
    return rel[: -len(".__init__")] if rel.endswith(".__init__") else rel


def _imports() -> Dict[str, Set[str]]:
    """``{module: {imported module, ...}}`` for every module of the package (relative imports resolved)."""
    found: Dict[str, Set[str]] = {}
    for root, _, files in os.walk(SRC):
        for name in files:
            if not name.endswith(".py"):
                continue
            path = os.path.join(root, name)
            module = _module_name(path)
            package = module if name == "__init__.py" else module.rsplit(".", 1)[0]
            with open(path) as stream:
                tree = ast.parse(stream.read(), path)
            names: Set[str] = set()
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    names.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom):
                    base = node.module or ""
                    if node.level:
                        parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                        base = ".".join(parts + ([base] if base else []))
                    names.add(base)
                    names.update("%s.%s" % (base, alias.name) for alias in node.names)
                elif isinstance(node, ast.Constant) and isinstance(node.value, str) and LAZY.match(node.value):
                    names.add(node.value.split(":")[0])  # a module named for a lazy import ("pkg.mod:ATTR")
            found[module] = names
    return found


IMPORTS = _imports()


def _offenders(allowed, forbidden) -> List[str]:
    return sorted("%s imports %s" % (module, name) for module, names in IMPORTS.items() if not allowed(module)
                  for name in names if forbidden(name))


def test_the_source_was_read():
    assert len(IMPORTS) > 50 and "dra_mppi_ros.ros.planner_node" in IMPORTS
    assert "rospy" in IMPORTS["dra_mppi_ros.ros.planner_node"]  # the check below can see what it forbids


def test_only_the_ros_layer_imports_ros():
    def is_ros(name: str) -> bool:
        root = name.split(".")[0]
        return root in ROS_ROOTS or root in MSG_PACKAGES or name.startswith("dra_mppi_ros.msg")

    # tools.check_setup reports on the ROS installation (message versions): set-up tooling, not the core
    allowed = ("dra_mppi_ros.ros", "dra_mppi_ros.tools.check_setup")
    assert _offenders(lambda m: m.startswith(allowed), is_ros) == []


@pytest.mark.parametrize("app", ["dra_mppi_ros.experiments", "dra_mppi_ros.bench"])
def test_no_library_module_imports_the_apps(app):
    def allowed(module: str) -> bool:
        # tools.config_files names every layer's schema (the campaign's too) to render config/: set-up tooling
        return module.startswith(("dra_mppi_ros.experiments", "dra_mppi_ros.bench", "dra_mppi_ros.tools.config_files"))

    assert _offenders(allowed, lambda name: name == app or name.startswith(app + ".")) == []


def test_the_live_ros_path_does_not_go_through_the_bag_writer():
    assert _offenders(lambda m: not m.startswith("dra_mppi_ros.ros"),
                      lambda name: name.startswith("dra_mppi_ros.recording.writer")) == []


def test_the_codec_and_the_status_contract_are_core():
    """The one message codec imports no message backend (genpy, rosbags): the backends bring their classes."""
    names = IMPORTS["dra_mppi_ros.codec"]
    assert not {n for n in names if n.split(".")[0] in ROS_ROOTS | MSG_PACKAGES | {"rosbags"}}


def test_only_the_simulator_node_and_the_apps_import_the_simulator():
    """The run contract (``task/``) is neutral: robot nodes, the scorer and the core read it without the simulator."""
    def allowed(module: str) -> bool:
        return module.startswith(("dra_mppi_ros.simulation", "dra_mppi_ros.experiments", "dra_mppi_ros.bench")) or \
            module in ("dra_mppi_ros.ros.simulator_node", "dra_mppi_ros.tools.config_files")

    offenders = _offenders(allowed, lambda name: name == "dra_mppi_ros.simulation" or
                           name.startswith("dra_mppi_ros.simulation."))
    assert offenders == []
    assert "dra_mppi_ros.simulation.checks" in IMPORTS["dra_mppi_ros.ros.simulator_node"]  # the check can see


def test_the_run_contract_imports_no_app_no_simulator_no_recorder():
    names = set().union(*(IMPORTS[m] for m in IMPORTS if m.startswith("dra_mppi_ros.task")))
    assert not {n for n in names if n.startswith(("dra_mppi_ros.simulation", "dra_mppi_ros.experiments",
                                                  "dra_mppi_ros.bench", "dra_mppi_ros.recording",
                                                  "dra_mppi_ros.evaluation", "dra_mppi_ros.ros"))}
