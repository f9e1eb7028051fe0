"""Scenario description: the corridor, the robot's task, the crowd, perception, timing.

A scenario is a YAML file (``config/scenarios/*.yaml``) validated by :data:`SCENARIO_SCHEMA`. Every
recorded run stores the validated scenario (plus run fields: planner, seed, run index) as YAML on
``/scenario``, so a bag is self-describing: the scorer rebuilds a :class:`Scenario` from it and uses
:meth:`Scenario.goal_reached` and :meth:`Scenario.collision_distance` exactly as the simulator does.

Beyond the schema, :meth:`Scenario.from_dict` checks what the keys mean together: the corridor's bounds
are ordered, the robot's start and goal lie in the corridor, the spawn layout is valid and the corridor
(or the circle) holds ``pedestrians.count`` pedestrians (:meth:`SpawnLayout.capacity`), the ``simulator``
overrides are valid social-force parameters, and a circle crossing has unimodal (social-force) walkers.
``corridor.walls: false`` makes the corridor open space (CrowdNav-style scenarios). Errors name the scenario's own
keys (``corridor.y_min``, ``pedestrians.count``) and the file or topic.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import Any, Dict, Optional, Union

import numpy as np
import yaml

from dra_mppi_ros.configuration import ConfigError, Field, Schema, load_yaml, parse_yaml
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.social_force import SIMULATOR_SCHEMA
from dra_mppi_ros.simulation.spawn import SpawnLayout

ROBOT_SCHEMA = Schema(
    {
        "start": Field("list", [0.0, 0.0, 0.0], "start pose [x, y, yaw] (m, m, rad)", item="float", length=3),
        "goal": Field("list", [35.0, 0.0], "goal position [x, y] (m): the end of the corridor", item="float", length=2),
        "goal_tolerance": Field("float", 0.5, "goal reached within this distance along the path (m)", minimum=0.0),
        "radius": Field("float", 0.3, "robot collision radius (m), Jackal-like", minimum=0.0),
        "v_ref": Field("float", 2.0, "reference speed along the path (m/s), paper: 2", minimum=0.0),
    }
)

CORRIDOR_SCHEMA = Schema(
    {
        "x_min": Field("float", -5.0, "corridor start (m)"),
        "x_max": Field("float", 40.0, "corridor end (m)"),
        "y_min": Field("float", -3.0, "lower wall (m); 6 m wide in the paper"),
        "y_max": Field("float", 3.0, "upper wall (m)"),
        "walls": Field(
            "bool", True,
            "false: open space (CrowdNav-style): no walls for pedestrians, robot or planner; the bounds only "
            "delimit where pedestrians spawn and re-enter",
        ),
    }
)

PEDESTRIAN_SCHEMA = Schema(
    {
        "count": Field("int", 4, "number of pedestrians (paper: 4, 8, 12)", minimum=0),
        "model": Field("str", "unimodal", "motion model", choices=("unimodal", "multimodal")),
        "radius": Field("float", 0.3, "pedestrian radius (m), paper: 0.3", minimum=0.0),
        "noise_std": Field("float", 0.3, "std of the velocity noise w_t (m/s), Sigma_w = s^2 I; paper: 0.3",
                           minimum=0.0),
        "preferred_speed_mean": Field("float", 1.3, "mean preferred walking speed (m/s)", minimum=0.0),
        "preferred_speed_std": Field("float", 0.2, "std of preferred speed across agents (m/s)", minimum=0.0),
        "preferred_speed_min": Field("float", 0.8, "clip preferred speeds below (m/s)", minimum=0.0),
        "preferred_speed_max": Field("float", 1.8, "clip preferred speeds above (m/s)", minimum=0.0),
        "switch_probability": Field("float", 0.025, "multimodal: per-step prob. of switching to diagonal",
                                    minimum=0.0, maximum=1.0),
        "chain_step": Field("float", 0.2, "multimodal: Markov-chain step (s), the planner's dt", minimum=0.0),
        "noise_step": Field(
            "float", 0.2,
            "step dt (s) of the paper's noise model d_{t+1} = d_t + (v + w_t) dt: w_t is drawn every noise_step "
            "and held over the simulator steps within (the planner's dt, as the predictor assumes)", minimum=0.0,
        ),
        "diagonal_y_sign": Field(
            "int", 1, "multimodal: y sign of the diagonal B = [+-1/sqrt2, 1/sqrt2 * sign] (x follows the walking "
            "direction); the predictor's markov_chain.diagonal_y_sign must agree", choices=(1, -1),
        ),
        "spawn": Field("dict", {}, "spawn layout options (see simulation.spawn.SPAWN_SCHEMA)"),
    }
)

PERCEPTION_SCHEMA = Schema(
    {
        "detection_noise_std": Field("float", 0.05, "std of detected positions (m)", minimum=0.0),
        "labelled": Field("bool", False, "detections carry ids (motion capture) instead of PoseArray"),
        "use_tracker": Field("bool", True, "runner: track detections (Kalman) instead of ground truth"),
        "predictor": Field("str", "constant_velocity", "predictor name (see dra_mppi_ros.prediction)"),
        "tracker_overrides": Field("dict", {}, "runner: overrides of config/tracker.yaml for this scenario"),
        "predictor_overrides": Field("dict", {}, "runner: overrides of config/predictor.yaml for this scenario"),
    }
)

SCENARIO_SCHEMA = Schema(
    {
        "name": Field("str", "corridor", "scenario name"),
        "description": Field("str", "", "free text"),
        "seed": Field("int", 0, "base random seed; run i uses seed + i", minimum=0),
        "timeout": Field("float", 60.0, "run ends unsuccessfully after this (s)", minimum=0.0,
                         exclusive_minimum=True),
        "sim_rate": Field("float", 20.0, "simulator rate (Hz), paper: 20", minimum=1.0),
        "control_rate": Field("float", 5.0, "planner rate (Hz), paper: 5", minimum=0.1),
        "stop_on_collision": Field("bool", False, "end the run at the first collision"),
        "frame_id": Field("str", "odom", "world frame of all recorded positions"),
        "corridor": CORRIDOR_SCHEMA,
        "robot": ROBOT_SCHEMA,
        "pedestrians": PEDESTRIAN_SCHEMA,
        "perception": PERCEPTION_SCHEMA,
        "simulator": Field("dict", {}, "social-force parameter overrides (see simulation.social_force)"),
        "planner_overrides": Field("dict", {}, "planner config overrides for this scenario"),
        "run": Field("dict", {}, "filled in per run: planner, seed, index, git commit, ..."),
    }
)


def check_consistency(values: Dict[str, Any]) -> None:
    """Checks across keys of a schema-validated scenario; a :class:`ConfigError` names the user's key."""
    c = values["corridor"]
    for low, high in (("x_min", "x_max"), ("y_min", "y_max")):
        if not c[low] < c[high]:
            raise ConfigError("corridor.%s: %r must be below corridor.%s %r" % (low, c[low], high, c[high]))
    robot = values["robot"]
    for key in ("start", "goal"):
        for axis, value in zip("xy", robot[key][:2]):
            low, high = c[axis + "_min"], c[axis + "_max"]
            if not low <= value <= high:
                raise ConfigError(
                    "robot.%s: %s = %r is outside the corridor (corridor.%s_min %r, corridor.%s_max %r)"
                    % (key, axis, value, axis, low, axis, high)
                )
    corridor = Corridor(c["x_min"], c["x_max"], c["y_min"], c["y_max"], c["walls"])
    peds = values["pedestrians"]
    layout = SpawnLayout.from_config(peds["spawn"], corridor, (robot["start"][0], robot["start"][1]),
                                     robot_goal=(robot["goal"][0], robot["goal"][1]))
    if layout.circle and peds["model"] == "multimodal":
        raise ConfigError("pedestrians.model: multimodal walkers follow the corridor's x axis; "
                          "pedestrians.spawn.pattern circle_crossing needs pedestrians.model unimodal")
    SIMULATOR_SCHEMA.validate(dict(values["simulator"] or {}), where="simulator")
    capacity = layout.capacity()
    if capacity is not None and peds["count"] > capacity:
        raise ConfigError("pedestrians.count: %d %s" % (peds["count"], layout.capacity_text(capacity)))


@dataclass
class Scenario:
    """A validated scenario. ``data`` is the full validated mapping (what goes on ``/scenario``)."""

    data: Dict[str, Any]

    @classmethod
    def from_dict(cls, data: Optional[Dict[str, Any]], source: str = "") -> Scenario:
        """Validate ``data`` (see the module docstring); ``source`` (file or topic) prefixes every error."""
        values = SCENARIO_SCHEMA.validate(data or {}, source=source)
        try:
            check_consistency(values)
        except ConfigError as exc:
            if source:
                raise ConfigError("%s: %s" % (source, exc)) from None
            raise
        return cls(values)

    @classmethod
    def from_yaml(cls, path: Union[str, os.PathLike]) -> Scenario:
        return cls.from_dict(load_yaml(path), source=os.fspath(path))

    @classmethod
    def from_yaml_text(cls, text: str, source: str = "/scenario") -> Scenario:
        """A scenario from YAML text (``/scenario``): invalid YAML, a duplicate key or anything but a
        mapping raise :class:`ConfigError` naming ``source``."""
        data = parse_yaml(text, source=source)
        if not isinstance(data, dict):
            raise ConfigError("%s: expected a YAML mapping" % source)
        return cls.from_dict(data, source=source)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.data, sort_keys=False)

    def with_run(self, **fields: Any) -> Scenario:
        """A copy whose ``run`` section holds ``fields`` (planner, seed, index, ...)."""
        data = copy.deepcopy(self.data)
        data["run"] = dict(data.get("run") or {}, **fields)
        return Scenario(data)

    # ---- task geometry -------------------------------------------------------------------------
    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.data["robot"]["start"], dtype=float)

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self.data["robot"]["goal"], dtype=float)

    @property
    def reference_path(self) -> np.ndarray:
        """[2, 2] polyline from the start position to the goal (the corridor centreline)."""
        return np.stack([self.start[:2], self.goal])

    @property
    def path_length(self) -> float:
        return float(np.linalg.norm(self.goal - self.start[:2]))

    def progress(self, xy: np.ndarray) -> np.ndarray:
        """Distance travelled along the start→goal line (m) for positions ``xy`` [..., 2]."""
        direction = (self.goal - self.start[:2]) / max(self.path_length, 1e-9)
        return (np.asarray(xy, dtype=float) - self.start[:2]) @ direction

    def goal_reached(self, xy: np.ndarray) -> np.ndarray:
        """True where the robot is within ``goal_tolerance`` of the end of the path (the corridor's end)."""
        return self.progress(xy) >= self.path_length - self.data["robot"]["goal_tolerance"]

    @property
    def collision_distance(self) -> float:
        """Robot–pedestrian centre distance below which they collide (m): r_robot + r_ped."""
        return float(self.data["robot"]["radius"] + self.data["pedestrians"]["radius"])

    @property
    def sim_dt(self) -> float:
        return 1.0 / float(self.data["sim_rate"])

    @property
    def control_dt(self) -> float:
        return 1.0 / float(self.data["control_rate"])
