"""Node parameters from rosparam, validated at start-up against the node's and the core's schemas.

Every node reads its private namespace (``~``) once, at start-up:

- node-level keys, declared by the node's own :class:`~dra_mppi_ros.configuration.Schema`
  (rates, timeouts, frames, topics);
- ``config_file``: the core YAML (``config/<node>.yaml``; empty: the package's default file);
- ``config``: a mapping of overrides merged over that file (what ``<rosparam ns="config">`` or
  ``<param name="config/...">`` in a launch file sets).

The merged core config is validated by the core schema. An unknown or ill-typed key raises
:class:`~dra_mppi_ros.configuration.ConfigError` naming it; :func:`run_node` turns that into a fatal
log line and exit status 2.

Why not ``<rosparam file="config/planner.yaml" command="load">`` alone: the ROS 1 parameter server
cannot hold ``null`` (XML-RPC has no None; roslaunch aborts with "cannot marshal None"), and the
core files use ``null`` for "not set" (e.g. ``estimator: null``). Overrides through rosparam
therefore cannot set a value to null; edit the file (or point ``config_file`` at another) for that.
"""

from __future__ import annotations

import traceback
from typing import Any, Callable, Dict, Mapping, Optional

import rospy
from std_msgs.msg import String

from dra_mppi_ros.configuration import ConfigError, Schema, config_path, deep_merge, load_yaml
from dra_mppi_ros.task import Scenario

#: Exit status of a node stopped by a configuration error.
CONFIG_ERROR_EXIT = 2


def private_parameters() -> Dict[str, Any]:
    """The node's private namespace as a dict (``{}`` when empty)."""
    values = rospy.get_param("~", {})
    return dict(values) if isinstance(values, Mapping) else {}


def node_parameters(schema: Schema, values: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Validate the private parameters (or ``values``) against ``schema``; errors name the node and key."""
    values = private_parameters() if values is None else values
    return schema.validate(values, source="%s parameters" % rospy.get_name())


def core_config(params: Mapping[str, Any], validate: Callable[[Mapping[str, Any]], Dict[str, Any]],
                default_file: str, *overrides: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """Load ``params['config_file']`` (default ``config/<default_file>``), merge ``overrides`` then
    ``params['config']``, and ``validate`` the result. Errors name the file and the key."""
    path = params.get("config_file") or config_path(default_file)
    data = load_yaml(path)
    for layer in overrides + (params.get("config") or {},):
        data = deep_merge(data, layer)
    try:
        return validate(data)
    except ConfigError as exc:
        raise ConfigError("%s (with ~config overrides %s): %s" % (path, dict(params.get("config") or {}), exc)) \
            from None


def wait_for_scenario(timeout: float, topic: str = "scenario") -> Scenario:
    """The latched scenario (YAML on ``topic``), waiting up to ``timeout`` wall seconds."""
    try:
        msg = rospy.wait_for_message(topic, String, timeout=timeout)
    except rospy.ROSException:
        if rospy.is_shutdown():  # the launch is ending (e.g. the simulator failed): not this node's error
            raise rospy.ROSInterruptException("shut down while waiting for %s" % topic) from None
        raise ConfigError("no scenario on %s within %.0f s (is the simulator running?)" % (topic, timeout)) from None
    return Scenario.from_yaml_text(msg.data, source=topic)


def check_recorded_run(run: Mapping[str, Any], planner: str, estimator: str) -> None:
    """The ``run`` section of ``/scenario`` must name the planner and estimator this node runs: a bag
    must record what actually ran (a stale parameter, or a launch that gave the simulator and the
    planner different settings, would make it lie). Raises :class:`ConfigError` on a mismatch."""
    if not run or not run.get("planner"):
        return
    recorded = (str(run.get("planner") or ""), str(run.get("estimator") or ""))
    if recorded != (planner or "", estimator or ""):
        raise ConfigError("/scenario records planner %r with estimator %r, but this node runs %r with %r: "
                          "set planner:= and estimator:= once, for the whole launch"
                          % (recorded + (planner, estimator)))


def use_sim_time() -> bool:
    return bool(rospy.get_param("/use_sim_time", False))


def run_node(name: str, build: Callable[[], Any], spin: Optional[Callable[[Any], None]] = None) -> None:
    """``rospy.init_node(name)``, ``node = build()``, then spin (or ``spin(node)``).

    A :class:`ConfigError` while building stops the node with a fatal log line naming the key and exit
    status :data:`CONFIG_ERROR_EXIT`; any other start-up error exits with status 1 and its traceback.
    """
    rospy.init_node(name)
    from dra_mppi_ros.ros.guards import bridge_core_logging

    bridge_core_logging()
    try:
        node = build()
    except ConfigError as exc:
        message = "%s: configuration error: %s" % (rospy.get_name(), exc)
        rospy.logfatal(message)  # rospy writes it to stderr as well
        raise SystemExit(CONFIG_ERROR_EXIT) from None
    except Exception as exc:  # start-up failure: report and exit non-zero
        if rospy.is_shutdown():
            rospy.loginfo("%s: shut down while starting (%s)", rospy.get_name(), exc)
            return
        message = "%s: failed to start: %s\n%s" % (rospy.get_name(), exc, traceback.format_exc())
        rospy.logfatal(message)
        raise SystemExit(1) from None
    if spin is not None:
        spin(node)
    else:
        rospy.spin()
