"""Predictor node: ``/pedestrians/tracked`` -> ``/pedestrians/predictions`` at ``rate`` Hz (default 5).

Every period the latest tracked snapshot is forecast by the configured predictor (``config/name``:
``constant_velocity`` or ``markov_chain``); the prediction is stamped with the snapshot's stamp, so
when tracking stops the planner sees the predictions age. With ``use_scenario`` the predictor name and
``perception.predictor_overrides`` come from the latched ``/scenario`` (:func:`dra_mppi_ros.task.predictor_layer`,
the layer the headless runner applies; launch overrides still win).

Safety: tracked snapshots stamped more than ``future_tolerance`` (s) ahead of the clock are rejected
(throttled warning); a snapshot is forecast for at most ``max_snapshot_age`` seconds after it was
received (the planner sees the predictions' stamp age meanwhile); when the clock moves backwards the
held snapshot is dropped. The timer survives clock jumps and exceptions.
"""

from __future__ import annotations

import threading
from typing import Any, Dict

import rospy

from dra_mppi_ros.configuration import Field, Schema
from dra_mppi_ros.msg import AgentArray, PredictionArray
from dra_mppi_ros.prediction import PREDICTOR_SCHEMA, make_predictor
from dra_mppi_ros.ros import conversions
from dra_mppi_ros.ros.guards import safe_timer
from dra_mppi_ros.ros.params import core_config, node_parameters, run_node, wait_for_scenario
from dra_mppi_ros.task import predictor_layer
from dra_mppi_ros.timing import ClockMonitor, InputSlot, StampPolicy
from dra_mppi_ros.types import AgentSnapshot

PREDICTOR_NODE_SCHEMA = Schema(
    {
        "config_file": Field("str", "", "predictor YAML (empty: the package's config/predictor.yaml)"),
        "config": Field("dict", {}, "overrides merged over config_file (e.g. name: markov_chain)"),
        "rate": Field("float", 5.0, "prediction rate (Hz)", minimum=0.1),
        "use_scenario": Field("bool", False, "take the predictor name and overrides from the latched /scenario"),
        "scenario_timeout": Field("float", 60.0, "wall seconds to wait for /scenario", minimum=0.0),
        "future_tolerance": Field("float", 0.2, "tracks stamped more than this (s) ahead of the clock are rejected",
                                  minimum=0.0),
        "max_snapshot_age": Field("float", 2.0, "stop forecasting a snapshot this long (s) after it was received "
                                  "or stamped", minimum=0.01),
    }
)


class PredictorNode:
    """Forecasts the latest tracked snapshot every ``1 / rate`` seconds (ROS time)."""

    def __init__(self, params: Dict[str, Any], config: Dict[str, Any], connect: bool = True):
        self.params = params
        self.predictor = make_predictor(config)
        self.lock = threading.Lock()
        self.snapshot: InputSlot[AgentSnapshot] = InputSlot(
            "tracks", StampPolicy(params["max_snapshot_age"], params["future_tolerance"]))
        self.clock = ClockMonitor()
        if not connect:
            return
        self.pub = rospy.Publisher("pedestrians/predictions", PredictionArray, queue_size=10)
        self.sub = rospy.Subscriber("pedestrians/tracked", AgentArray, self._tracked, queue_size=10)
        self.timer = safe_timer(1.0 / params["rate"], self._tick, "prediction")
        rospy.loginfo("%s: %s predictor, %d steps of %.2f s, %.1f Hz", rospy.get_name(), self.predictor.name,
                      self.predictor.horizon, self.predictor.dt, params["rate"])

    @classmethod
    def from_parameters(cls) -> PredictorNode:
        params = node_parameters(PREDICTOR_NODE_SCHEMA)
        scenario_layer = None
        if params["use_scenario"]:
            scenario_layer = predictor_layer(wait_for_scenario(params["scenario_timeout"]))
        config = core_config(params, lambda data: PREDICTOR_SCHEMA.validate(data, where="predictor"),
                             "predictor.yaml", scenario_layer)
        return cls(params, config)

    def _now(self) -> float:
        now = rospy.Time.now().to_sec()
        with self.lock:
            if self.clock.jumped(now):
                self.snapshot.clear()
                rospy.logwarn("%s: clock jumped back: tracks dropped", rospy.get_name())
        return now

    def _tracked(self, msg: AgentArray) -> None:
        now = self._now()
        try:
            snapshot = conversions.agent_array_to_snapshot(msg)
        except ValueError as exc:
            rospy.logwarn_throttle(5.0, "%s: dropped a tracked message: %s" % (rospy.get_name(), exc))
            return
        with self.lock:
            rejected = self.snapshot.offer(snapshot, snapshot.stamp, now)
        if rejected is not None:
            rospy.logwarn_throttle(5.0, "%s: %s" % (rospy.get_name(), rejected))

    def _tick(self, _event) -> None:
        now = self._now()
        with self.lock:
            if self.snapshot.problem(now) is not None:
                return
            snapshot = self.snapshot.item.value
        try:
            prediction = self.predictor.predict(snapshot)
            self.pub.publish(conversions.prediction_array(prediction))
        except Exception as exc:  # a bad snapshot must not stop the node
            rospy.logerr_throttle(5.0, "%s: prediction failed: %s" % (rospy.get_name(), exc))


def main() -> int:
    """``rosrun dra_mppi_ros predictor_node``: exit status 0 after a clean shutdown (start-up errors exit non-zero)."""
    run_node("predictor", PredictorNode.from_parameters)
    return 0
