"""One headless closed-loop run: simulator → perception → planner → robot, recorded as a ROS 1 bag.

Timing (simulated time ``t = k / sim_rate``, every stamp is the time of the state it describes, as in a
ROS run whose nodes answer instantly):

- every simulator step ``k`` (20 Hz): ``/odom`` (robot state at ``t``), ``/pedestrians/ground_truth``,
  ``/pedestrians/detections`` (noisy, unlabelled ``PoseArray``) and ``/pedestrians/tracked`` (tracker
  output for those detections), all stamped ``t``; then the collision and goal checks at ``t``;
- every ``sim_rate / control_rate``-th step (5 Hz): the predictor forecasts the tracked agents
  (``/pedestrians/predictions``, stamp ``t``) and the planner plans from the state at ``t``
  (``/cmd_vel``, ``/planner/status``, ``/planner/plan`` at ``t``); the command is held until the next;
- then the crowd steps (feeling the robot at ``t``) and the robot follows the held velocity command
  within its acceleration limits for one simulator step (:meth:`UnicycleModel.track_velocity_command`).

``/scenario`` (t = 0) holds the scenario with the effective simulator parameters in ``simulator`` and,
under ``run``, the planner, seed, run index, estimator and the effective planner, tracker and predictor
configs: a bag is self-describing.

Outcome: a collision is a robot–pedestrian centre distance below ``r_robot + r_ped`` at a simulator step
(first time and pedestrian recorded; the run goes on unless ``stop_on_collision``); success = the goal
reached without any collision before the timeout. Randomness: the run's ``seed`` seeds the crowd, the
detector (independent numpy streams) and torch's global generator; the planner keeps its config seed.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional, Union

import numpy as np

from dra_mppi_ros.codec import status_fields
from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.planning import make_planner
from dra_mppi_ros.recording import RunRecorder
from dra_mppi_ros.simulation.checks import load_scenario
from dra_mppi_ros.simulation.crowd import steps_per_period
from dra_mppi_ros.simulation.perception import Perception
from dra_mppi_ros.simulation.social_force import SIMULATOR_SCHEMA
from dra_mppi_ros.simulation.world import SimulatedWorld
from dra_mppi_ros.task import ConfigSource, Scenario, load_config, planner_config_for, recorded_scenario
from dra_mppi_ros.types import AgentSnapshot

#: Episode outcomes; ``failed``: the run raised (set by the runner).
OUTCOMES = ("success", "collision", "timeout", "failed")


@dataclass
class EpisodeOutcome:
    """What one run did. Times in simulated seconds except ``wall_time`` (s) and ``compute_time_ms``."""

    scenario: str
    planner: str
    seed: int
    index: int = 0
    bag_path: str = ""
    outcome: str = "failed"
    reached_goal: bool = False
    goal_time: Optional[float] = None
    duration: float = 0.0
    collided: bool = False
    first_collision_time: Optional[float] = None
    first_collision_id: Optional[int] = None
    collided_ids: List[int] = field(default_factory=list)
    min_clearance: float = math.inf
    sim_steps: int = 0
    planner_steps: int = 0
    compute_time_ms: float = 0.0
    wall_time: float = 0.0
    estimator: str = ""
    error: str = ""
    traceback: str = ""

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def as_dict(self) -> Dict[str, Any]:
        out = asdict(self)
        out["success"] = self.success
        if not math.isfinite(out["min_clearance"]):
            out["min_clearance"] = None
        return out


class _NoRecorder:
    """Stands in for :class:`RunRecorder` when a run is not recorded."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


# ---------------------------------------------------------------------------------------- configuration
def simulator_config_for(scenario: Scenario, base: ConfigSource = None) -> Dict[str, Any]:
    """Validated social-force parameters: ``base`` (default ``config/simulator.yaml``) + the scenario's."""
    merged = dict(load_config(base, "simulator.yaml"))
    merged.update(scenario.data.get("simulator") or {})
    return SIMULATOR_SCHEMA.validate(merged, where="simulator")


# ---------------------------------------------------------------------------------------- the run
def run_episode(
    scenario: Union[Scenario, str, os.PathLike],
    planner_config: ConfigSource = None,
    seed: Optional[int] = None,
    bag_path: Optional[Union[str, os.PathLike]] = None,
    *,
    planner: Optional[str] = None,
    estimator: Optional[str] = None,
    index: int = 0,
    simulator_config: ConfigSource = None,
    tracker_config: ConfigSource = None,
    predictor_config: ConfigSource = None,
    record_compute_time: bool = True,
) -> EpisodeOutcome:
    """Simulate one run of ``scenario`` and record it to ``bag_path`` (None: not recorded).

    ``planner_config``: path or mapping (None: ``config/planner.yaml``); ``planner`` / ``estimator``
    override its variant and risk estimator. ``seed`` (None: the scenario's) seeds the world.
    ``record_compute_time=False`` writes 0 as the planner's compute time, the only wall-clock value a bag
    holds (the bag is then a pure function of its inputs). The bag is ``bag_path + ".active"`` while the run
    goes on, renamed to ``bag_path`` at its end. Raises on any error (the bag is closed, named ``.active``).
    """
    wall_start = time.perf_counter()
    scenario = load_scenario(scenario)
    seed = int(scenario.seed if seed is None else seed)
    if seed < 0:
        raise ConfigError("seed: must be >= 0, got %d" % seed)
    sim_config = simulator_config_for(scenario, simulator_config)
    plan_config = planner_config_for(scenario, planner_config, planner, estimator)
    perception = Perception(scenario, tracker_config, predictor_config)
    world = SimulatedWorld.from_planner_config(scenario, sim_config, plan_config, seed)
    mppi = make_planner(plan_config)
    name = scenario.name
    outcome = EpisodeOutcome(scenario=name, planner=mppi.name, seed=seed, index=index, estimator=mppi.estimator_name,
                             bag_path=os.fspath(bag_path) if bag_path else "")

    recorded = recorded_scenario(scenario, planner_config=plan_config, seed=seed, index=index,
                                 simulator_config=sim_config,
                                 tracker_config=perception.tracker_config if perception.use_tracker else None,
                                 predictor_config=perception.predictor.config)
    frame = scenario.frame_id
    dt = scenario.sim_dt
    control_every = steps_per_period(scenario.control_dt, dt, "control_rate")
    last_step = int(math.ceil(scenario.timeout / dt - 1e-9))
    stop_on_collision = scenario.stop_on_collision

    command = (0.0, 0.0)
    compute_times = []
    recorder = RunRecorder(os.fspath(bag_path)) if bag_path else _NoRecorder()
    complete = False
    try:
        recorder.scenario(0.0, recorded.to_yaml())
        for k in range(last_step + 1):
            t = round(k * dt, 9)  # the nanosecond grid of the recorded stamps
            truth, detections = world.observe(t)
            tracked = perception.update(detections, truth)
            recorder.odom(t, world.state, frame)
            recorder.agents("/pedestrians/ground_truth", truth)
            recorder.detections(t, detections.positions, frame)
            recorder.agents("/pedestrians/tracked", AgentSnapshot(t, tracked.agents, tracked.frame_id))
            outcome.sim_steps = k + 1
            outcome.duration = t
            world.check(t)
            if world.collided and stop_on_collision:
                break
            if world.goal_reached():
                outcome.reached_goal = True
                outcome.goal_time = t
                break
            if k == last_step:
                break
            if k % control_every == 0:
                prediction = perception.predict()
                result = mppi.plan(world.state, prediction, t)
                command = (float(result.command[0]), float(result.command[1]))
                compute_times.append(result.diagnostics.compute_time)
                outcome.planner_steps += 1
                recorder.predictions(prediction, t)
                recorder.cmd_vel(t, command[0], command[1])
                recorder.status(t, status_fields(result, t, record_compute_time), frame)
                recorder.plan(t, result.states, frame)
            world.advance(command)
        complete = True
    finally:
        recorder.close(complete=complete)  # a run that raised leaves BAG.active, never a partial BAG
    outcome.min_clearance = world.min_clearance
    outcome.collided_ids = list(world.collided_ids)
    if world.first_collision is not None:
        outcome.collided = True
        outcome.first_collision_time, outcome.first_collision_id = world.first_collision
    if outcome.collided:
        outcome.outcome = "collision"
    elif outcome.reached_goal:
        outcome.outcome = "success"
    else:
        outcome.outcome = "timeout"
    outcome.compute_time_ms = 1e3 * float(np.mean(compute_times)) if compute_times else 0.0
    outcome.wall_time = time.perf_counter() - wall_start
    return outcome
