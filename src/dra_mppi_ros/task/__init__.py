"""The run contract, shared by the headless loop, the ROS nodes and the scorer (no simulator, no ROS).

- :mod:`.scenario`: :class:`Scenario` (what a scenario file says and ``/scenario`` holds) and its schema;
- :mod:`.components`: the scenario → component config layering (planner, tracker, predictor: one
  function each) and :func:`recorded_scenario`, the ``/scenario`` of a run.

The simulator's own checks of a scenario's crowd sections are :func:`dra_mppi_ros.simulation.checks.load_scenario`.
"""

from dra_mppi_ros.task.components import (
    ConfigSource,
    load_config,
    planner_config_for,
    planner_task,
    predictor_config_for,
    predictor_layer,
    recorded_scenario,
    tracker_config_for,
    tracker_layer,
)
from dra_mppi_ros.task.scenario import SCENARIO_SCHEMA, Scenario, check_task

__all__ = [
    "ConfigSource", "SCENARIO_SCHEMA", "Scenario", "check_task", "load_config", "planner_config_for", "planner_task",
    "predictor_config_for", "predictor_layer", "recorded_scenario", "tracker_config_for", "tracker_layer",
]
