"""Per-run metrics from a :class:`RunRecording` (ground truth + ``/scenario``), vectorised over time.

Definitions (all times are header stamps, relative to the run's start):

- **start**: the stamp of the first ``/odom`` message.
- **reached goal**: the first ``/odom`` sample where :meth:`Scenario.goal_reached` holds (the robot is at the
  end of the corridor), if it comes no later than ``timeout`` after the start. **task duration** = its time.
- **task window**: from the start to the goal time; for a run that did not reach the goal, to the end of the
  recording or ``start + timeout``, whichever is first. All other metrics are taken over this window.
- **collision**: a ground-truth sample where the robot-pedestrian centre distance is below
  ``r_robot + r_ped`` (the robot's position interpolated from ``/odom`` at the sample's stamp; ``r_ped`` from
  the message, the scenario's radius when 0), as the simulator decides it. Reported: the time of the first
  one, the pedestrian id (the deepest overlap at that sample) and the number of distinct pedestrians hit.
- **timeout**: the goal was not reached and the recording covers the whole ``timeout`` (to within 1.5
  simulator steps). A run that neither reached the goal nor timed out nor collided is **incomplete**.
- **outcome**: ``collision`` if any collision, else ``success`` if the goal was reached, else ``timeout``,
  else ``incomplete``. **success** = reached the goal without collision (the paper's SR).
- **path length**: the sum of ``/odom`` segment lengths over the window; **velocity**: path length / window
  length (= task duration for runs that reached the goal).
- **min clearance**: min over the window of centre distance - r_robot - r_ped (negative: overlap);
  **min centre distance**: the same without radii. NaN without pedestrians.
- **time near pedestrians**: the number of ground-truth samples with a pedestrian closer than
  ``personal_space`` (centre distance) times the median sample period.
- **mean jerk**: the mean norm of d³p/dt³ of the ``/odom`` positions (``numpy.gradient`` three times on the
  recorded stamps) over the window; NaN with fewer than 4 samples.
- **max CP**: see :mod:`.collision_probability`; its time is that of the prediction message. Only control
  steps inside the window whose forecast time ``s + dt`` is covered by ``/odom`` count, and of those only the
  usable ones: a step with an agent :func:`~dra_mppi_ros.validity.check_prediction` calls unsafe (negative
  radius, covariance not PSD, negative weights: the planner brakes on it) is counted in ``unsafe_prediction_steps``
  instead. ``dropped_predictions``: agents the rule drops (non-finite values), summed over all messages.
- **compute time**: mean and std (population) of ``PlannerStatus.compute_time`` over all its messages, ms; and
  its percentiles p50 / p99 and max (the closed-loop latency; numpy's linear interpolation). A headless run
  recorded without wall-clock values writes 0 (``record_compute_time=False``).
- **expected collisions**: the sum over the CP's control steps of the a-posteriori ``CP_j``
  (:mod:`.collision_probability`): the number of control steps at which the forecasts expected the robot's
  actual next position to overlap a pedestrian. Beside it, **colliding steps**: at the same steps and times
  (``s_j + dt``) the number where the robot and a ground-truth pedestrian actually overlapped. Calibrated
  forecasts make the two agree on average over many runs (the tables pool them per scenario x planner).
- **uncertainty**: the predictor's uncertainty model (``paper`` or ``calibrated``) from the recorded predictor
  config (``run.predictor_config``).
- **coverage**: the fraction of ground-truth positions inside the forecasts' 50 / 90 / 95 % regions at horizon
  steps 1, 5, 10, 20, and the number of pairs tested per step (:mod:`.calibration`); beside it the 95 % region
  of the paper's Sigma_w model on the same means (``coverage_paper_95_s*``; NaN without a recorded noise_std).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np

from dra_mppi_ros.evaluation.bag_reader import RunRecording
from dra_mppi_ros.evaluation.calibration import (
    COVERAGE_LEVELS,
    count_column,
    coverage_column,
    coverage_counts,
    reference_coverage_column,
)
from dra_mppi_ros.evaluation.collision_probability import step_collision_probabilities
from dra_mppi_ros.evaluation.errors import InvalidMessageError
from dra_mppi_ros.evaluation.predictions import COVERAGE_STEPS

NAN = float("nan")

OUTCOMES = ("success", "collision", "timeout", "incomplete", "error")


@dataclass
class RunScore:
    """One row of the results: a scored run, or an error row (``outcome == 'error'``, ``error`` set)."""

    file: str
    outcome: str = "error"
    scenario: str = ""
    model: str = ""
    pedestrians: int = -1
    planner: str = ""
    uncertainty: str = ""
    seed: int = -1
    index: int = -1
    success: bool = False
    reached_goal: bool = False
    collision: bool = False
    collision_time: float = NAN
    collision_pedestrian: int = -1
    collision_count: int = 0
    timeout: bool = False
    task_duration: float = NAN
    velocity: float = NAN
    path_length: float = NAN
    max_cp: float = NAN
    max_cp_time: float = NAN
    cp_steps: int = 0
    min_clearance: float = NAN
    min_center_distance: float = NAN
    time_near_pedestrians: float = NAN
    mean_jerk: float = NAN
    compute_time_mean_ms: float = NAN
    compute_time_std_ms: float = NAN
    compute_time_p50_ms: float = NAN
    compute_time_p99_ms: float = NAN
    compute_time_max_ms: float = NAN
    expected_collisions: float = NAN
    colliding_steps: int = 0
    coverage_n_s1: int = 0
    coverage_n_s5: int = 0
    coverage_n_s10: int = 0
    coverage_n_s20: int = 0
    coverage_50_s1: float = NAN
    coverage_90_s1: float = NAN
    coverage_95_s1: float = NAN
    coverage_50_s5: float = NAN
    coverage_90_s5: float = NAN
    coverage_95_s5: float = NAN
    coverage_50_s10: float = NAN
    coverage_90_s10: float = NAN
    coverage_95_s10: float = NAN
    coverage_50_s20: float = NAN
    coverage_90_s20: float = NAN
    coverage_95_s20: float = NAN
    coverage_paper_95_s1: float = NAN
    coverage_paper_95_s5: float = NAN
    coverage_paper_95_s10: float = NAN
    coverage_paper_95_s20: float = NAN
    planner_steps: int = 0
    dropped_predictions: int = 0
    unsafe_prediction_steps: int = 0
    recorded_duration: float = NAN
    error_kind: str = ""
    error: str = ""
    #: Every ``PlannerStatus.compute_time`` of the run (ms), for pooled percentiles; not a CSV column.
    compute_times_ms: List[float] = field(default_factory=list, repr=False)

    @property
    def failed(self) -> bool:
        return self.outcome == "error"

    def to_dict(self) -> Dict[str, Any]:
        """The fields of :data:`FIELDS` (not the per-step compute times)."""
        return {name: getattr(self, name) for name in FIELDS}

    def to_json_dict(self) -> Dict[str, Any]:
        """As :meth:`to_dict` with NaN as None (valid JSON)."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.to_dict().items()}

    @classmethod
    def from_error(cls, path: str, kind: str, message: str) -> RunScore:
        return cls(file=path, outcome="error", error_kind=kind, error=message)


FIELDS = tuple(f.name for f in dataclasses.fields(RunScore) if f.name != "compute_times_ms")
assert all(count_column(k) in FIELDS and reference_coverage_column(k) in FIELDS
           and all(coverage_column(a, k) in FIELDS for a in COVERAGE_LEVELS)
           for k in COVERAGE_STEPS), "RunScore must have a coverage field per calibration step and level"


def score_recording(recording: RunRecording, config: Dict[str, Any]) -> RunScore:
    """All metrics of one run (definitions in the module docstring). ``config``: ``SCORING_SCHEMA`` dict."""
    scenario = recording.scenario
    run = scenario.run
    odom = recording.odom
    robot_radius = float(scenario.robot.radius)
    default_radius = float(scenario.pedestrians.radius)
    timeout = float(scenario.timeout)
    start = float(odom.stamps[0])
    rel = odom.stamps - start

    reached = np.flatnonzero(scenario.goal_reached(odom.xy) & (rel <= timeout + 1e-9))
    reached_goal = reached.size > 0
    if reached_goal:
        end = float(odom.stamps[reached[0]])
    else:
        end = min(float(odom.stamps[-1]), start + timeout)
    in_window = odom.stamps <= end + 1e-9
    xy = odom.xy[in_window]
    t = odom.stamps[in_window]
    path_length = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))) if xy.shape[0] > 1 else 0.0
    elapsed = end - start
    score = RunScore(
        file=recording.path,
        scenario=str(scenario.name),
        model=str(scenario.pedestrians.model),
        pedestrians=int(scenario.pedestrians.count),
        planner=recording.planner,
        uncertainty=_uncertainty(run),
        seed=int(run.get("seed", scenario.seed)),
        index=int(run.get("index", -1)),
        reached_goal=reached_goal,
        task_duration=elapsed if reached_goal else NAN,
        path_length=path_length,
        velocity=path_length / elapsed if elapsed > 0 else NAN,
        mean_jerk=_mean_jerk(t, xy),
        recorded_duration=float(odom.stamps[-1] - start),
    )
    _crowd_metrics(score, recording, start, end, robot_radius, default_radius, float(config["personal_space"]))
    score.timeout = (not reached_goal) and float(odom.stamps[-1]) - start >= timeout - 1.5 * scenario.sim_dt
    if score.collision:
        score.outcome = "collision"
    elif reached_goal:
        score.outcome = "success"
    elif score.timeout:
        score.outcome = "timeout"
    else:
        score.outcome = "incomplete"
    score.success = score.outcome == "success"
    _cp_metrics(score, recording, start, end, robot_radius, default_radius, str(config["cp_method"]))
    compute = recording.status.compute_time
    score.planner_steps = int(compute.shape[0])
    score.compute_time_mean_ms = float(np.mean(compute)) * 1e3
    score.compute_time_std_ms = float(np.std(compute)) * 1e3
    if compute.size:
        score.compute_times_ms = [float(v) for v in compute * 1e3]
        p50, p99 = np.percentile(compute, [50.0, 99.0]) * 1e3
        score.compute_time_p50_ms, score.compute_time_p99_ms = float(p50), float(p99)
        score.compute_time_max_ms = float(np.max(compute)) * 1e3
    return score


def _crowd_metrics(score: RunScore, recording: RunRecording, start: float, end: float, robot_radius: float,
                   default_radius: float, personal_space: float) -> None:
    crowd = recording.crowd
    window = (crowd.stamps >= start - 1e-9) & (crowd.stamps <= end + 1e-9)
    if crowd.ids.shape[0] == 0 or not np.any(window):
        score.time_near_pedestrians = 0.0
        return
    stamps = crowd.stamps[window]
    robot = recording.odom.position_at(stamps)  # [M, 2]
    centre = np.linalg.norm(crowd.positions[window] - robot[:, None, :], axis=-1)  # [M, P], NaN where absent
    radii = np.where(crowd.radii > 0, crowd.radii, default_radius)
    clearance = centre - robot_radius - radii[None, :]
    present = ~np.isnan(centre)
    if not np.any(present):
        score.time_near_pedestrians = 0.0
        return
    score.min_center_distance = float(np.nanmin(centre))
    score.min_clearance = float(np.nanmin(clearance))
    period = float(np.median(np.diff(crowd.stamps))) if crowd.stamps.shape[0] > 1 else 0.0
    near = np.any(np.where(present, centre < personal_space, False), axis=1)
    score.time_near_pedestrians = float(np.count_nonzero(near)) * period
    hit = np.where(present, clearance < 0.0, False)  # [M, P]
    hit_rows = np.flatnonzero(np.any(hit, axis=1))
    if hit_rows.size:
        first = hit_rows[0]
        score.collision = True
        score.collision_time = float(stamps[first] - start)
        depth = np.where(hit[first], clearance[first], np.inf)
        score.collision_pedestrian = int(crowd.ids[int(np.argmin(depth))])
        score.collision_count = int(np.count_nonzero(np.any(hit, axis=0)))


def _cp_metrics(score: RunScore, recording: RunRecording, start: float, end: float, robot_radius: float,
                default_radius: float, method: str) -> None:
    odom = recording.odom
    steps = [s for s in recording.predictions
             if start - 1e-9 <= s.stamp < end and (math.isnan(s.dt) or s.stamp + s.dt <= odom.stamps[-1] + 1e-9)]
    score.dropped_predictions = int(sum(s.dropped for s in recording.predictions))
    score.unsafe_prediction_steps = sum(1 for s in steps if not s.usable)
    steps = [s for s in steps if s.usable]
    score.cp_steps = len(steps)
    if not steps:
        return
    when = np.array([s.stamp + (0.0 if math.isnan(s.dt) else s.dt) for s in steps])
    from dra_mppi_ros.risk import RiskInputError

    try:
        cp = step_collision_probabilities(steps, odom.position_at(when), robot_radius, default_radius, method)
    except RiskInputError as exc:  # e.g. a covariance that is not positive semi-definite
        raise InvalidMessageError(recording.path, "predictions unusable for the CP: %s" % exc) from None
    worst = int(np.argmax(cp))
    score.max_cp = float(cp[worst])
    score.max_cp_time = float(steps[worst].stamp - start)
    score.expected_collisions = float(np.sum(cp))
    score.colliding_steps = _colliding_steps(recording, when, robot_radius, default_radius)
    coverage = coverage_counts(steps, recording.crowd.stamps, recording.crowd.positions,
                               reference_noise_std=_noise_std(recording.scenario.run))
    for name, value in coverage.items():
        setattr(score, name, int(value) if name.startswith("coverage_n_") else value)


def _colliding_steps(recording: RunRecording, when: np.ndarray, robot_radius: float, default_radius: float) -> int:
    """How many of the times ``when`` [J] the robot and a ground-truth pedestrian overlap (both interpolated)."""
    from dra_mppi_ros.evaluation.calibration import interpolate_crowd

    crowd = recording.crowd
    if crowd.ids.shape[0] == 0:
        return 0
    pedestrians = interpolate_crowd(crowd.stamps, crowd.positions, when)  # [J, P, 2]
    centre = np.linalg.norm(pedestrians - recording.odom.position_at(when)[:, None, :], axis=-1)
    radii = np.where(crowd.radii > 0, crowd.radii, default_radius)
    overlap = np.where(np.isfinite(centre), centre < robot_radius + radii[None, :], False)
    return int(np.count_nonzero(np.any(overlap, axis=1)))


def _uncertainty(run: Dict[str, Any]) -> str:
    """The predictor's uncertainty model recorded under ``run.predictor_config`` (bags from before the option:
    ``paper``, the only model then; '' when the bag records no predictor config)."""
    config = run.get("predictor_config")
    if not isinstance(config, dict):
        return ""
    return str(config.get("uncertainty", "paper"))


def _noise_std(run: Dict[str, Any]) -> Optional[float]:
    """The predictor's ``noise_std`` (s of the paper's Sigma_w = s^2 I) recorded under ``run.predictor_config``;
    None when the bag records none (no paper-model coverage then)."""
    config = run.get("predictor_config")
    value = config.get("noise_std") if isinstance(config, dict) else None
    return float(value) if isinstance(value, (int, float)) and value > 0 else None


def _mean_jerk(t: np.ndarray, xy: np.ndarray) -> float:
    if t.shape[0] < 4:
        return NAN
    velocity = np.gradient(xy, t, axis=0)
    acceleration = np.gradient(velocity, t, axis=0)
    jerk = np.gradient(acceleration, t, axis=0)
    return float(np.mean(np.linalg.norm(jerk, axis=1)))


def describe_outcome(score: RunScore) -> Optional[str]:
    """A short human-readable line for logs."""
    if score.failed:
        return "%s: %s" % (score.error_kind, score.error)
    text = "%s %s: %s" % (score.planner, score.scenario, score.outcome)
    if score.collision:
        text += " (pedestrian %d at %.2f s)" % (score.collision_pedestrian, score.collision_time)
    if score.reached_goal:
        text += ", %.2f s" % score.task_duration
    return text
