"""The run contract: what a scenario says and what ``/scenario`` holds.

A scenario is a YAML file (``config/scenarios/*.yaml``) validated by :data:`SCENARIO_SCHEMA`. Every
recorded run stores the validated scenario (plus the run section, :func:`dra_mppi_ros.task.recorded_scenario`)
as YAML on ``/scenario``, so a bag is self-describing: the scorer rebuilds a :class:`Scenario` from it and
uses :meth:`Scenario.goal_reached` and :meth:`Scenario.collision_distance` exactly as the simulator does.
Robot nodes, the scorer and the headless loop read the same type; nothing here imports the simulator.

Beyond the schema, :meth:`Scenario.from_dict` checks what the task's keys mean together: the corridor's
bounds are ordered and the robot's start and goal lie in the corridor. The crowd's own sections
(``pedestrians.spawn``, ``simulator``: where the simulated pedestrians spawn and how they move) are the
simulator's to check: :func:`dra_mppi_ros.simulation.checks.load_scenario` (what everything that simulates
loads a scenario with) adds those checks (the spawn layout is valid and holds ``pedestrians.count``, the
social-force overrides are valid, a circle crossing has unimodal walkers). ``corridor.walls: false``
makes the corridor open space (CrowdNav-style scenarios). Errors name the scenario's own keys
(``corridor.y_min``, ``pedestrians.count``) and the file or topic.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple, Union

import numpy as np
import yaml

from dra_mppi_ros.configuration import ConfigError, Field, Schema, load_yaml, parse_yaml, schema_dataclass, section_of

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
        "spawn": Field("dict", {}, "spawn layout options (the simulator checks them: simulation.spawn.SPAWN_SCHEMA)"),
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
        "simulator": Field("dict", {}, "social-force parameter overrides (the simulator checks them: "
                                         "simulation.social_force.SIMULATOR_SCHEMA)"),
        "planner_overrides": Field("dict", {}, "planner config overrides for this scenario"),
        "run": Field("dict", {}, "filled in per run: planner, seed, index, git commit, ..."),
    }
)


@schema_dataclass(ROBOT_SCHEMA)
class RobotSection:
    """The scenario's ``robot`` section (typed; defaults and docs: :data:`ROBOT_SCHEMA`)."""

    start: Tuple[float, float, float]
    goal: Tuple[float, float]
    goal_tolerance: float
    radius: float
    v_ref: float


@schema_dataclass(CORRIDOR_SCHEMA)
class CorridorSection:
    """The scenario's ``corridor`` section (typed; :data:`CORRIDOR_SCHEMA`)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    walls: bool


@schema_dataclass(PEDESTRIAN_SCHEMA)
class PedestrianSection:
    """The scenario's ``pedestrians`` section (typed; :data:`PEDESTRIAN_SCHEMA`; ``spawn`` is the simulator's)."""

    count: int
    model: str
    radius: float
    noise_std: float
    preferred_speed_mean: float
    preferred_speed_std: float
    preferred_speed_min: float
    preferred_speed_max: float
    switch_probability: float
    chain_step: float
    noise_step: float
    diagonal_y_sign: int
    spawn: Dict[str, Any]


@schema_dataclass(PERCEPTION_SCHEMA)
class PerceptionSection:
    """The scenario's ``perception`` section (typed; :data:`PERCEPTION_SCHEMA`)."""

    detection_noise_std: float
    labelled: bool
    use_tracker: bool
    predictor: str
    tracker_overrides: Dict[str, Any]
    predictor_overrides: Dict[str, Any]


def check_task(values: Dict[str, Any]) -> None:
    """Checks across the task's keys of a schema-validated scenario; a :class:`ConfigError` names the user's key."""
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


#: Name suffix of a scenario's free run (:meth:`Scenario.without_pedestrians`).
FREE_RUN_SUFFIX = "_free"


@dataclass
class Scenario:
    """A validated scenario. ``data`` is the full validated mapping (what goes on ``/scenario``)."""

    data: Dict[str, Any]

    @classmethod
    def from_dict(cls, data: Optional[Dict[str, Any]], source: str = "") -> Scenario:
        """Validate ``data`` (see the module docstring); ``source`` (file or topic) prefixes every error."""
        values = SCENARIO_SCHEMA.validate(data or {}, source=source)
        try:
            check_task(values)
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

    def without_pedestrians(self, suffix: str = FREE_RUN_SUFFIX) -> Scenario:
        """The free run of this scenario: a copy with ``pedestrians.count`` 0, named ``<name><suffix>`` (so its
        bags and scores never join the crowded scenario's), everything else (corridor, robot, timeout, planner
        overrides) unchanged. The reference of the campaign's duration targets."""
        data = copy.deepcopy(self.data)
        data["name"] = self.name + suffix
        data["pedestrians"]["count"] = 0
        data["description"] = "free run of %s (no pedestrians)" % self.name
        return Scenario(data)

    # ---- typed sections (built from ``data`` on each access, so they always show what it holds) ----------
    @property
    def name(self) -> str:
        return str(self.data["name"])

    @property
    def seed(self) -> int:
        """Base seed (run i uses seed + i)."""
        return int(self.data["seed"])

    @property
    def timeout(self) -> float:
        return float(self.data["timeout"])

    @property
    def frame_id(self) -> str:
        return str(self.data["frame_id"])

    @property
    def stop_on_collision(self) -> bool:
        return bool(self.data["stop_on_collision"])

    @property
    def robot(self) -> RobotSection:
        return section_of(RobotSection, self.data["robot"])

    @property
    def corridor(self) -> CorridorSection:
        return section_of(CorridorSection, self.data["corridor"])

    @property
    def pedestrians(self) -> PedestrianSection:
        return section_of(PedestrianSection, self.data["pedestrians"])

    @property
    def perception(self) -> PerceptionSection:
        return section_of(PerceptionSection, self.data["perception"])

    @property
    def run(self) -> Dict[str, Any]:
        """The run section (planner, seed, index, estimator, effective configs; empty for a scenario file)."""
        return dict(self.data.get("run") or {})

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
