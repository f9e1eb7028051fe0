"""Live tuning of the planner node with dynamic_reconfigure (``rqt_reconfigure`` shows ``/planner/tuning``).

Tunable (``cfg/Planner.cfg``, :attr:`dra_mppi_ros.planning.MppiPlanner.LIVE_KEYS`): ``risk_threshold``
(sigma), ``risk_soft``, ``risk_hard``, ``v_ref`` and the risk ``estimator``. Before the server starts the
node writes the values its configuration actually runs with to ``~tuning`` (values left there by an
earlier run are replaced), so the first thing a user sees is what runs. Every change is validated by the
planner schema exactly like the YAML and applied between two control steps
(:meth:`~dra_mppi_ros.ros.planner_node.PlannerNode.retune`); a rejected change keeps the old values,
which the server reports back to the client, and the node logs why.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional

import rospy

from dra_mppi_ros.configuration import ConfigError

#: Private namespace of the reconfigure server (under the planner node).
NAMESPACE = "~tuning"


class PlannerTuning:
    """The dynamic_reconfigure server of a planner node.

    ``retune(changes) -> values``: applies changes (raising ``ConfigError`` when rejected) and returns the
    values in force; ``current() -> values``. ``server_factory(config_type, callback, namespace)``: the
    server (default ``dynamic_reconfigure.server.Server``; tests inject one without a master).
    """

    def __init__(self, retune: Callable[[Dict[str, Any]], Dict[str, Any]], current: Callable[[], Dict[str, Any]],
                 namespace: str = NAMESPACE, server_factory: Optional[Callable[..., Any]] = None,
                 set_param: Callable[[str, Any], None] = rospy.set_param):
        from dra_mppi_ros.cfg import PlannerConfig

        self._retune, self._current = retune, current
        self.rejected: Optional[str] = None  # why the last change was refused
        for key, value in current().items():
            set_param("%s/%s" % (namespace, key), value)
        if server_factory is None:
            from dynamic_reconfigure.server import Server as server_factory
        self.server = server_factory(PlannerConfig, self.callback, namespace=namespace)

    def callback(self, config: Dict[str, Any], level: int = 0) -> Dict[str, Any]:
        """dynamic_reconfigure's callback: apply what changed; return the values in force."""
        current = self._current()
        changes = {key: config[key] for key in current if key in config and config[key] != current[key]}
        if not changes:
            return config
        try:
            applied = self._retune(changes)
        except ConfigError as exc:
            self.rejected = str(exc)
            rospy.logwarn("%s: live tuning rejected (%s): %s; keeping %s", rospy.get_name(), _text(changes), exc,
                          _text({k: current[k] for k in changes}))
            config.update(current)
            return config
        self.rejected = None
        rospy.loginfo("%s: live tuning: %s", rospy.get_name(), _text(changes))
        config.update(applied)
        return config


def _text(values: Dict[str, Any]) -> str:
    return ", ".join("%s=%r" % item for item in sorted(values.items()))
