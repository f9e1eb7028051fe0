"""The scenario → component config layering (one function per component) and the recorded scenario.

Every component's config of a run is its base file (``config/<component>.yaml``, or a path or mapping
given instead), then what the scenario says about that component; a ROS node merges its ``~config``
overrides after the scenario's layer (tracker, predictor) or, for the planner, into the base before it
(so the task of the scenario, its path and walls, always wins on the planner). The headless loop, the
simulator node and the robot's nodes all layer with these functions, so a ROS run and a headless run of
one scenario configure their planner, tracker and predictor alike:

- :func:`planner_config_for`: base, then the task (reference path start → goal, goal tolerance, v_ref,
  robot radius, corridor walls unless ``corridor.walls`` is false), then ``planner`` / ``estimator`` when
  given, then ``planner_overrides``;
- :func:`tracker_layer` / :func:`tracker_config_for`: ``perception.tracker_overrides``;
- :func:`predictor_layer` / :func:`predictor_config_for`: ``perception.predictor_overrides``, then the
  predictor's name ``perception.predictor``.

:func:`recorded_scenario` is what ``/scenario`` holds for a run (headless and ROS): the scenario with the
effective simulator parameters in ``simulator`` and, under ``run``, the planner, seed, run index, the
estimator the planner resolves and the effective planner, tracker and predictor configs.
"""

from __future__ import annotations

import os
from typing import Any, Dict, Mapping, Optional, Union

from dra_mppi_ros.configuration import config_path, deep_merge, load_yaml
from dra_mppi_ros.task.scenario import Scenario

ConfigSource = Union[str, os.PathLike, Mapping[str, Any], None]


def load_config(source: ConfigSource, default_name: str) -> Dict[str, Any]:
    """A config mapping from a path, a mapping, or (None) the package's ``config/<default_name>``."""
    if source is None:
        return load_yaml(config_path(default_name))
    if isinstance(source, Mapping):
        return dict(source)
    return load_yaml(source)


def planner_task(scenario: Scenario) -> Dict[str, Any]:
    """What the scenario's task sets in the planner config (see the module docstring)."""
    corridor = scenario.data["corridor"]
    robot = scenario.data["robot"]
    return {
        "robot": {"radius": robot["radius"]},
        "cost": {"v_ref": robot["v_ref"]},
        "reference": {
            "path": [list(map(float, scenario.start[:2])), list(map(float, scenario.goal))],
            "goal": list(map(float, scenario.goal)),
            "goal_tolerance": robot["goal_tolerance"],
        },
        # open space (corridor.walls false): no walls for the planner either
        "boundary": ({"y_min": corridor["y_min"], "y_max": corridor["y_max"]} if corridor.get("walls", True)
                     else {"y_min": None, "y_max": None}),
    }


def planner_config_for(scenario: Scenario, base: ConfigSource = None, planner: Optional[str] = None,
                       estimator: Optional[str] = None) -> Dict[str, Any]:
    """The validated planner config of a run (see the module docstring for the layers)."""
    from dra_mppi_ros.planning import merge_config, validate_planner_config

    task = planner_task(scenario)
    if planner is not None:
        task["planner"] = planner
    if estimator is not None:
        task["estimator"] = estimator
    config = merge_config(merge_config(load_config(base, "planner.yaml"), task), scenario.data["planner_overrides"])
    return validate_planner_config(config, source="planner config")


def tracker_layer(scenario: Scenario) -> Dict[str, Any]:
    """What the scenario says about tracking: ``perception.tracker_overrides``."""
    return dict(scenario.data["perception"].get("tracker_overrides") or {})


def tracker_config_for(scenario: Scenario, base: ConfigSource = None) -> Dict[str, Any]:
    """The tracker config of a run: ``base`` (default ``config/tracker.yaml``), then :func:`tracker_layer`."""
    return deep_merge(load_config(base, "tracker.yaml"), tracker_layer(scenario))


def predictor_layer(scenario: Scenario) -> Dict[str, Any]:
    """What the scenario says about prediction: ``perception.predictor_overrides``, then the predictor's name."""
    perception = scenario.data["perception"]
    return deep_merge(perception.get("predictor_overrides") or {}, {"name": perception["predictor"]})


def predictor_config_for(scenario: Scenario, base: ConfigSource = None) -> Dict[str, Any]:
    """The validated predictor config of a run: ``base`` (default ``config/predictor.yaml``), then
    :func:`predictor_layer`."""
    from dra_mppi_ros.prediction import PREDICTOR_SCHEMA

    return PREDICTOR_SCHEMA.validate(deep_merge(load_config(base, "predictor.yaml"), predictor_layer(scenario)),
                                     where="predictor")


def recorded_scenario(scenario: Scenario, *, planner_config: Mapping[str, Any], seed: int, index: int,
                      simulator_config: Mapping[str, Any], tracker_config: Optional[Mapping[str, Any]],
                      predictor_config: Mapping[str, Any], **extra: Any) -> Scenario:
    """What ``/scenario`` holds for one run (see the module docstring). ``tracker_config`` None: the run used
    the ground truth instead of a tracker (``perception.use_tracker: false``). ``extra`` run fields follow
    (``source: ros`` from the simulator node)."""
    from dra_mppi_ros.planning.registry import estimator_name_for

    return Scenario(dict(scenario.data, simulator=dict(simulator_config))).with_run(
        planner=planner_config["planner"], seed=int(seed), index=int(index),
        estimator=estimator_name_for(planner_config), planner_config=dict(planner_config),
        tracker_config=None if tracker_config is None else dict(tracker_config),
        predictor_config=dict(predictor_config), **extra,
    )
