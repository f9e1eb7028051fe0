"""``compare_replays``: two planners' commands and collision probabilities on the same recording.

The two bags are replays of one recording (``scripts/replay`` with two planners), or the original bag and a
replay. Both are read as robot bags (:func:`~dra_mppi_ros.evaluation.bag_reader.read_robot_run`: odometry,
predictions, tracked pedestrians; planner status and plan). No ROS needed.

- **commands**: each planner step's set-point (``PlannerStatus.command``: what went to ``cmd_vel``, stamped with
  the step's odometry stamp). Steps of A and B are matched by stamp (the nearest B step within half of A's median
  step period); per matched step the differences ``v_B - v_A`` and ``omega_B - omega_A``: mean of the absolute
  value, max absolute, RMS; and the steps where exactly one of the two was not OK (braking, error).
- **CP a posteriori** (as :mod:`.robot`): each bag's forecasts against the recorded robot motion one prediction
  step later; in an open-loop replay the robot does not follow the commands, so this measures the forecasts.
- **plan CP**: the exact joint CP of each planner's *plan* (``/planner/plan``: pose i at the step's stamp + i dt,
  ``dt`` the planner's step from the recorded run, else ``--plan-dt``) against the forecast the planner used
  (``PlannerStatus.prediction_age`` before the step's stamp; else the newest one stamped no later than the step),
  aligned to the poses' times as the planner aligns it (:func:`dra_mppi_ros.planning.agents.align_prediction`;
  without its covariance floor of 1e-6 m²): at the first plan step and the max over the horizon, mean and max
  over the steps. Computed alike
  for both planners (vanilla MPPI computes none itself). ``reported CP``: the planner's own ``cp_first`` where it
  computed one (>= 0).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.bag_reader import RobotRecording, read_robot_run
from dra_mppi_ros.evaluation.errors import BagError
from dra_mppi_ros.evaluation.robot import RobotScore, score_robot_recording

NAN = float("nan")


@dataclass
class BagSide:
    """One bag of the comparison: its robot-bag score and the plan CP (module docstring); ``plan_time`` is from
    the comparison's start (the earlier first odometry of the two), ``odom_start`` this bag's first odometry."""

    label: str
    file: str
    planner: str
    score: RobotScore
    status_steps: int = 0
    plan_steps: int = 0
    plan_cp_first_mean: float = NAN
    plan_cp_first_max: float = NAN
    plan_cp_horizon_mean: float = NAN
    plan_cp_horizon_max: float = NAN
    reported_cp_mean: float = NAN
    reported_cp_max: float = NAN
    odom_start: float = 0.0
    plan_time: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    plan_cp_first: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    plan_cp_max: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def to_json_dict(self) -> Dict[str, Any]:
        out = {k: v for k, v in asdict(self).items() if k not in ("score", "plan_time", "plan_cp_first", "plan_cp_max",
                                                                    "odom_start")}
        out.update(cp_max=self.score.cp_max, cp_mean=self.score.cp_mean, compute_time_mean_ms=
                   self.score.compute_time_mean_ms, compute_time_p99_ms=self.score.compute_time_p99_ms,
                   stop_spans=self.score.stop_spans, stop_time=self.score.stop_time)
        return _json_safe(out)


@dataclass
class CommandDifference:
    """Per matched step: ``time`` [S] s from the first odometry of A, A's and B's commands [S, 2] and status."""

    time: np.ndarray
    a: np.ndarray
    b: np.ndarray
    status_a: np.ndarray
    status_b: np.ndarray
    tolerance: float

    @property
    def matched(self) -> int:
        return int(self.time.shape[0])

    def stats(self, column: int) -> Tuple[float, float, float]:
        """(mean |d|, max |d|, RMS) of B - A in ``column`` (0: v, 1: omega); NaN without matched steps."""
        if not self.matched:
            return NAN, NAN, NAN
        d = self.b[:, column] - self.a[:, column]
        return float(np.mean(np.abs(d))), float(np.max(np.abs(d))), float(np.sqrt(np.mean(d * d)))

    @property
    def status_disagreements(self) -> int:
        return int(np.count_nonzero((self.status_a == 0) != (self.status_b == 0)))


@dataclass
class Comparison:
    a: BagSide
    b: BagSide
    commands: CommandDifference
    start: float

    def to_json_dict(self) -> Dict[str, Any]:
        out: Dict[str, Any] = {"a": self.a.to_json_dict(), "b": self.b.to_json_dict(),
                               "matched_steps": self.commands.matched, "match_tolerance": self.commands.tolerance,
                               "status_disagreements": self.commands.status_disagreements}
        for name, column in (("v", 0), ("omega", 1)):
            mean, worst, rms = self.commands.stats(column)
            out.update({"%s_diff_mean_abs" % name: mean, "%s_diff_max_abs" % name: worst, "%s_diff_rms" % name: rms})
        return _json_safe(out)


def _json_safe(values: Dict[str, Any]) -> Dict[str, Any]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in values.items()}


def plan_dt_of(recording: RobotRecording, default: float) -> float:
    """The planner's step: the recorded run's (``/scenario`` ``run.planner_config.dt``), else ``default``."""
    if recording.scenario is not None:
        planner = recording.scenario.run.get("planner_config") or {}
        if isinstance(planner, dict) and planner.get("dt"):
            return float(planner["dt"])
    return default


def plan_collision_probabilities(recording: RobotRecording, robot_radius: float, pedestrian_radius: float,
                                 plan_dt: float, method: str = "exact") -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(stamps [S], CP of the first plan step [S], max CP over the plan [S])`` of the plans that have a usable
    forecast (module docstring)."""
    import torch

    from dra_mppi_ros.planning.agents import align_prediction
    from dra_mppi_ros.risk import joint_collision_probability

    forecast_stamps = np.array([s.stamp for s in recording.predictions])
    status = recording.status
    stamps, first, worst = [], [], []
    for stamp, xy in recording.plans:
        j = int(np.searchsorted(forecast_stamps, stamp + 1e-9, side="right")) - 1  # the newest one
        at = np.flatnonzero(np.abs(status.stamps - stamp) <= 1e-6)
        if at.size and status.prediction_age[at[0]] >= 0.0:  # the one the planner says it used
            used = np.flatnonzero(np.abs(forecast_stamps - (stamp - status.prediction_age[at[0]])) <= 1e-3)
            j = int(used[-1]) if used.size else j
        while j >= 0 and recording.forecasts[j] is None:
            j -= 1  # an unsafe forecast: the planner braked; the one before it is what it last planned with
        if j < 0 or xy.shape[0] < 2:
            continue
        forecast = recording.forecasts[j]
        if forecast.num_agents == 0:
            stamps.append(stamp)
            first.append(0.0)
            worst.append(0.0)
            continue
        means, covariances = align_prediction(forecast, stamp, plan_dt, xy.shape[0] - 1)  # as the planner does
        radius = np.where(forecast.radii > 0, forecast.radii, pedestrian_radius) + robot_radius
        cp = joint_collision_probability(
            xy[1:][None], means, covariances, forecast.weights, radius, method=method, dtype=torch.float64,
        ).detach().cpu().numpy().reshape(-1)
        stamps.append(stamp)
        first.append(float(cp[0]))
        worst.append(float(np.max(cp)))
    return np.array(stamps), np.clip(np.array(first), 0.0, 1.0), np.clip(np.array(worst), 0.0, 1.0)


def match_commands(a: RobotRecording, b: RobotRecording, start: float) -> CommandDifference:
    """A's steps matched to the nearest B step within half of A's median step period."""
    sa, sb = a.status.stamps, b.status.stamps
    tolerance = 0.5 * float(np.median(np.diff(sa))) if sa.shape[0] > 1 else 0.1
    if sa.shape[0] == 0 or sb.shape[0] == 0:
        empty = np.zeros((0, 2))
        return CommandDifference(np.zeros(0), empty, empty, np.zeros(0, int), np.zeros(0, int), tolerance)
    right = np.clip(np.searchsorted(sb, sa), 0, sb.shape[0] - 1)
    left = np.clip(right - 1, 0, sb.shape[0] - 1)
    nearest = np.where(np.abs(sb[left] - sa) <= np.abs(sb[right] - sa), left, right)
    ok = np.abs(sb[nearest] - sa) <= tolerance + 1e-9
    ia, ib = np.flatnonzero(ok), nearest[ok]
    return CommandDifference(sa[ia] - start, a.status.commands[ia], b.status.commands[ib], a.status.status[ia],
                             b.status.status[ib], tolerance)


def _side(label: str, recording: RobotRecording, config: Dict[str, Any], plan_dt: float, start: float) -> BagSide:
    score = score_robot_recording(recording, config)
    side = BagSide(label, recording.path, recording.planner, score, status_steps=int(recording.status.stamps.shape[0]),
                   odom_start=float(recording.odom.stamps[0]))
    stamps, first, worst = plan_collision_probabilities(recording, score.robot_radius, score.pedestrian_radius,
                                                        plan_dt_of(recording, plan_dt), str(config["cp_method"]))
    side.plan_steps = int(stamps.shape[0])
    side.plan_time, side.plan_cp_first, side.plan_cp_max = stamps - start, first, worst
    if stamps.size:
        if np.any(np.isfinite(first)):
            side.plan_cp_first_mean, side.plan_cp_first_max = float(np.nanmean(first)), float(np.nanmax(first))
        side.plan_cp_horizon_mean, side.plan_cp_horizon_max = float(np.mean(worst)), float(np.max(worst))
    reported = recording.status.cp_first[recording.status.cp_first >= 0.0]
    if reported.size:
        side.reported_cp_mean, side.reported_cp_max = float(np.mean(reported)), float(np.max(reported))
    return side


def compare(path_a: str, path_b: str, config: Dict[str, Any], labels: Sequence[str] = (),
            plan_dt: float = 0.2) -> Comparison:
    """The comparison of two bags (module docstring); raises :class:`BagError` when one cannot be read."""
    a = read_robot_run(path_a, config, "compare")
    b = read_robot_run(path_b, config, "compare")
    names = list(labels) or _labels(a, b)
    start = float(min(a.odom.stamps[0], b.odom.stamps[0]))
    return Comparison(_side(names[0], a, config, plan_dt, start), _side(names[1], b, config, plan_dt, start),
                      match_commands(a, b, start), start)


def _labels(a: RobotRecording, b: RobotRecording) -> List[str]:
    files = [os.path.basename(a.path), os.path.basename(b.path)]
    if a.planner and b.planner and a.planner != b.planner:
        return ["%s (%s)" % (a.planner, files[0]), "%s (%s)" % (b.planner, files[1])]
    return files


def _f(value: float, digits: int = 4) -> str:
    return "-" if value is None or math.isnan(value) else "%.*f" % (digits, value)


def markdown(result: Comparison) -> str:
    from dra_mppi_ros.evaluation.tables import markdown_table

    a, b = result.a, result.b
    def pair(x: float, y: float, digits: int = 4) -> str:
        return "%s / %s" % (_f(x, digits), _f(y, digits))

    def stops(side: BagSide) -> str:
        return "%d / %d, %s" % (side.score.planner_steps, side.score.stop_spans, _f(side.score.stop_time, 2))

    rows = [
        ("file", a.file, b.file),
        ("planner", a.planner or "-", b.planner or "-"),
        ("planner steps (status messages)", str(a.status_steps), str(b.status_steps)),
        ("OK steps / stops (n, s)", stops(a), stops(b)),
        ("CP a posteriori max / mean", pair(a.score.cp_max, a.score.cp_mean), pair(b.score.cp_max, b.score.cp_mean)),
        ("plan CP, first step: max / mean", pair(a.plan_cp_first_max, a.plan_cp_first_mean),
         pair(b.plan_cp_first_max, b.plan_cp_first_mean)),
        ("plan CP, over the horizon: max / mean", pair(a.plan_cp_horizon_max, a.plan_cp_horizon_mean),
         pair(b.plan_cp_horizon_max, b.plan_cp_horizon_mean)),
        ("reported CP (cp_first): max / mean", pair(a.reported_cp_max, a.reported_cp_mean),
         pair(b.reported_cp_max, b.reported_cp_mean)),
        ("compute mean / p99 [ms]", pair(a.score.compute_time_mean_ms, a.score.compute_time_p99_ms, 1),
         pair(b.score.compute_time_mean_ms, b.score.compute_time_p99_ms, 1)),
    ]
    c = result.commands
    diffs = [("v [m/s]",) + tuple(_f(x) for x in c.stats(0)), ("ω [rad/s]",) + tuple(_f(x) for x in c.stats(1))]
    return ("## Replays compared\n\n%s\n\n## Commands B − A (%d matched steps within %.3f s; status differs at %d)"
            "\n\n%s\n" % (markdown_table(("", "A: " + a.label, "B: " + b.label), rows), c.matched, c.tolerance,
                          c.status_disagreements, markdown_table(("", "mean |Δ|", "max |Δ|", "RMS"), diffs)))


def steps_csv(result: Comparison) -> str:
    import csv
    import io

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(("time", "v_a", "omega_a", "status_a", "v_b", "omega_b", "status_b", "dv", "domega"))
    c = result.commands
    for i in range(c.matched):
        writer.writerow(["%r" % float(c.time[i]), repr(float(c.a[i, 0])), repr(float(c.a[i, 1])), int(c.status_a[i]),
                         repr(float(c.b[i, 0])), repr(float(c.b[i, 1])), int(c.status_b[i]),
                         repr(float(c.b[i, 0] - c.a[i, 0])), repr(float(c.b[i, 1] - c.a[i, 1]))])
    return out.getvalue()


def plot(result: Comparison, path: str, cp_threshold: float) -> str:
    from dra_mppi_ros.evaluation.plots import time_series_plot

    c, a, b = result.commands, result.a, result.b

    def series(side: BagSide):
        s = side.score.series  # its times are from the bag's first odometry
        return s.cp_time + side.odom_start - result.start, s.cp

    panels = [
        ("v [m/s]", [(a.label, c.time, c.a[:, 0]), (b.label, c.time, c.b[:, 0])], None),
        ("ω [rad/s]", [(a.label, c.time, c.a[:, 1]), (b.label, c.time, c.b[:, 1])], None),
        ("plan CP (horizon max)", [(a.label, a.plan_time, a.plan_cp_max), (b.label, b.plan_time, b.plan_cp_max)],
         (cp_threshold, "σ = %g" % cp_threshold)),
        ("CP a posteriori", [(a.label,) + series(a), (b.label,) + series(b)], (cp_threshold, "σ = %g" % cp_threshold)),
    ]
    return time_series_plot(path, panels, "Commands and CP on the same recording")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="compare_replays", description=__doc__.split("\n\n")[0])
    parser.add_argument("a", metavar="BAG_A", help="a replay output bag, or the original recording")
    parser.add_argument("b", metavar="BAG_B", help="another replay of the same recording")
    parser.add_argument("--labels", default="", help="comma-separated names of A and B (default: planner and file)")
    parser.add_argument("--plot", metavar="FILE", help="PNG of v, ω, the plans' CP (max over the horizon) and the "
                        "a-posteriori CP over time")
    parser.add_argument("--csv", metavar="FILE", help="per matched step: both commands and their difference")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown")
    parser.add_argument("--plan-dt", type=float, default=None,
                        help="planner step (s) of bags that do not record it (default: the planner schema's)")
    parser.add_argument("--config", metavar="FILE", help="scorer configuration (default: config/scoring.yaml)")
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    from dra_mppi_ros.configuration import ConfigError
    from dra_mppi_ros.evaluation.config import load_scoring_config
    from dra_mppi_ros.evaluation.tables import write_text
    from dra_mppi_ros.output_paths import OutputPathError, check_output_file

    args = build_parser().parse_args(argv)
    labels = [x for x in args.labels.split(",") if x] if args.labels else []
    try:
        if labels and len(labels) != 2:
            raise ConfigError("--labels: expected two names, got %d" % len(labels))
        config = load_scoring_config(args.config)
        check_output_file(args.csv, "--csv")
        check_output_file(args.plot, "--plot")
        plan_dt = args.plan_dt
        if plan_dt is None:
            from dra_mppi_ros.planning.config import PLANNER_SCHEMA

            plan_dt = float(PLANNER_SCHEMA.defaults()["dt"])
        if not plan_dt > 0.0:
            raise ConfigError("--plan-dt must be > 0, got %r" % plan_dt)
    except (ConfigError, OutputPathError) as exc:
        print("compare_replays: %s" % exc, file=sys.stderr)
        return 2
    try:
        result = compare(args.a, args.b, config, labels, plan_dt)
    except BagError as exc:
        print("compare_replays: %s: %s" % (exc.kind, exc), file=sys.stderr)
        return 1
    write_text(args.csv, steps_csv(result))
    if args.plot:
        plot(result, args.plot, float(config["cp_threshold"]))
    if args.json:
        print(json.dumps(result.to_json_dict()))
    else:
        print(markdown(result), end="")
    return 0

