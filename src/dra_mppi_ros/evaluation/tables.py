"""Markdown and CSV output: the paper's Tables I/II layout, a detail table, the statistics table (SR with its
95 % Wilson interval, Fisher's exact p between planners, durations as mean (std) and median, expected vs
observed collisions, closed-loop latency percentiles), the forecast-calibration table (coverage of the 50 / 90 /
95 % regions at horizon steps 1, 5, 10, 20), per-run rows and error rows."""

from __future__ import annotations

import csv
import io
import math
from typing import List, Optional, Sequence, Tuple

from dra_mppi_ros.evaluation.aggregate import GroupSummary, Statistic
from dra_mppi_ros.evaluation.calibration import COVERAGE_LEVELS, REFERENCE_LEVEL
from dra_mppi_ros.evaluation.metrics import FIELDS, RunScore
from dra_mppi_ros.evaluation.predictions import COVERAGE_STEPS

#: How planners are named in tables and plots (others appear under their config name).
METHOD_LABELS = {"dra_mppi": "DRA-MPPI", "vanilla_mppi": "Vanilla MPPI", "sh_mpc": "SH-MPC", "frenet": "Frenét"}

#: Table titles per pedestrian model, as the paper's captions.
MODEL_TITLES = {
    "unimodal": "Table I: uni-modal pedestrian predictions (Gaussian noise)",
    "multimodal": "Table II: multi-modal pedestrian predictions (mixture of Gaussians)",
}

STATISTICS_NOTE = (
    "SR with its 95 % Wilson score interval; Fisher p: two-sided Fisher exact test of the SR against the planner "
    "named (the first of the scenario); durations of the runs that reached the goal. Colliding steps: control "
    "steps at which the robot's actual next position overlapped a pedestrian; expected: the sum of the "
    "a-posteriori CP of every control step (well-calibrated forecasts make the two agree). Runtime: "
    "PlannerStatus.compute_time over every planner step (closed-loop latency).")

CALIBRATION_NOTE = (
    "Empirical coverage (%) of the forecasts' 50 / 90 / 95 % highest-density regions at horizon steps 1, 5, 10, "
    "20 (the fraction of matched ground-truth positions inside; a mixture's region is its highest-density region, "
    "tested by Monte Carlo), pooled over every forecast agent of every run; [pairs] tested. Below the level: "
    "overconfident forecasts. Last column: the same pairs against the paper's Sigma_w model (every mode's "
    "covariance k dt^2 s^2 I at step k, s the run's predictor noise_std, on the recorded means): what the paper's "
    "uncertainty would have covered.")

PAPER_COLUMNS = ("# Pedestrians", "Method", "Task Duration [s]", "Velocity [m/s]", "CP", "SR (%)", "Runtime [ms]")


def method_label(planner: str) -> str:
    return METHOD_LABELS.get(planner, planner or "(unknown)")


def mean_std(stat: Statistic, digits: int) -> str:
    """``"19.13 (0.12)"``; ``"-"`` without values; the std is ``-`` for a single value."""
    if stat.n == 0 or math.isnan(stat.mean):
        return "-"
    std = "-" if math.isnan(stat.std) else "%.*f" % (digits, stat.std)
    return "%.*f (%s)" % (digits, stat.mean, std)


def _percent(value: float) -> str:
    return "-" if math.isnan(value) else ("%.0f" % value if float(value).is_integer() else "%.1f" % value)


def markdown_cell(value) -> str:
    """``value`` as one table cell: ``|`` escaped, line breaks as ``<br>`` (a multi-line error message must not
    end the row)."""
    text = str(value).replace("\\", "\\\\").replace("|", "\\|")
    return "<br>".join(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"))


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown table; every cell goes through :func:`markdown_cell`."""
    lines = ["| " + " | ".join(markdown_cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(markdown_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def paper_rows(summaries: Sequence[GroupSummary]) -> List[List[str]]:
    """Rows of :data:`PAPER_COLUMNS`; the pedestrian count is written on the first row of its block."""
    rows, previous = [], None
    for s in summaries:
        rows.append([
            str(s.pedestrians) if s.pedestrians != previous else "",
            method_label(s.planner),
            mean_std(s.task_duration, 2),
            mean_std(s.velocity, 2),
            mean_std(s.max_cp, 3),
            _percent(s.success_rate),
            mean_std(s.runtime_ms, 1),
        ])
        previous = s.pedestrians
    return rows


def detail_rows(summaries: Sequence[GroupSummary], personal_space: float,
                scenario_column: bool = False) -> List[List[str]]:
    return [([s.scenario or "-"] if scenario_column else []) + [
        s.model, str(s.pedestrians), method_label(s.planner), str(s.runs), str(s.reached_goal),
        _percent(s.collision_rate), _percent(s.timeout_rate), str(s.incomplete),
        mean_std(s.min_clearance, 2), mean_std(s.time_near_pedestrians, 2), mean_std(s.path_length, 2),
        mean_std(s.mean_jerk, 2),
    ] for s in summaries]


def detail_header(personal_space: float, scenario_column: bool = False) -> List[str]:
    return (["Scenario"] if scenario_column else []) + [
        "Model", "# Pedestrians", "Method", "Runs", "Reached goal", "Collisions (%)", "Timeouts (%)",
        "Incomplete", "Min clearance [m]", "Time < %g m [s]" % personal_space, "Path length [m]",
        "Mean jerk [m/s^3]"]


FREE_RUN_COLUMNS = ("Scenario", "Free run", "Method", "Runs", "Outcome", "Task Duration [s]", "Velocity [m/s]",
                    "Path length [m]")


def free_run_rows(pairs: Sequence[Tuple[str, Optional[GroupSummary]]]) -> List[List[str]]:
    """Rows of :data:`FREE_RUN_COLUMNS`: ``(scenario, its free run's summary or None)``; the outcome is
    ``success`` / ``collision`` / ``timeout`` / ``incomplete`` counts of the group, or ``missing``."""
    rows = []
    for scenario, s in pairs:
        if s is None:
            rows.append([scenario, "-", "-", "0", "missing", "-", "-", "-"])
            continue
        outcomes = [(s.successes, "success"), (s.collisions, "collision"), (s.timeouts, "timeout"),
                    (s.incomplete, "incomplete")]
        outcome = ", ".join("%d %s" % (n, name) if s.runs > 1 else name for n, name in outcomes if n) or "-"
        rows.append([scenario, s.scenario, method_label(s.planner), str(s.runs), outcome,
                     mean_std(s.task_duration, 2), mean_std(s.velocity, 2), mean_std(s.path_length, 2)])
    return rows


STATISTICS_COLUMNS = (
    "Scenario", "Method", "Forecasts", "Runs", "SR (%) [95 % CI]", "Fisher p (vs)", "Task Duration [s] mean (std)",
    "Task Duration [s] median", "Collisions: runs / colliding steps", "Expected colliding steps (sum CP)",
    "Runtime p50 / p99 / max [ms]",
)


def _p_value(s: GroupSummary) -> str:
    if math.isnan(s.fisher_p):
        return "-"
    text = "%.2g" % s.fisher_p if s.fisher_p >= 1e-4 else "%.1e" % s.fisher_p
    return "%s (%s)" % (text, method_label(s.fisher_reference))


def _number(value: float, digits: int) -> str:
    return "-" if math.isnan(value) else "%.*f" % (digits, value)


def statistics_rows(summaries: Sequence[GroupSummary]) -> List[List[str]]:
    """Rows of :data:`STATISTICS_COLUMNS`."""
    rows = []
    for s in summaries:
        low, high = s.success_interval
        interval = "-" if math.isnan(low) else "%s [%.1f, %.1f]" % (_percent(s.success_rate), low, high)
        rows.append([
            s.scenario or "%s %d" % (s.model, s.pedestrians), method_label(s.planner), s.uncertainty or "-",
            str(s.runs), interval,
            _p_value(s), mean_std(s.task_duration, 2), _number(s.task_duration.median, 2),
            "%d / %d" % (s.collisions, s.colliding_steps),
            "-" if math.isnan(s.expected_collisions) else "%.2f" % s.expected_collisions,
            " / ".join(_number(v, 1) for v in s.latency_ms),
        ])
    return rows


def calibration_header() -> List[str]:
    levels = "/".join("%d" % round(100 * a) for a in COVERAGE_LEVELS)
    return ["Scenario", "Method", "Forecasts"] + ["Step %d: %s %% [pairs]" % (k, levels) for k in COVERAGE_STEPS] \
        + ["Paper's Sigma_w model: %d %% at steps %s" % (round(100 * REFERENCE_LEVEL),
                                                          "/".join(str(k) for k in COVERAGE_STEPS))]


def calibration_rows(summaries: Sequence[GroupSummary]) -> List[List[str]]:
    """Coverage (%) of the 50 / 90 / 95 % forecast regions per horizon step, with the pairs tested."""
    rows = []
    for s in summaries:
        cells = []
        for k in COVERAGE_STEPS:
            values = [s.coverage.get((a, k), float("nan")) for a in COVERAGE_LEVELS]
            if all(math.isnan(v) for v in values):
                cells.append("-")
            else:
                cells.append("%s [%d]" % (" / ".join(_number(100 * v, 1) for v in values),
                                          s.coverage_pairs.get(k, 0)))
        paper = [s.paper_coverage.get(k, float("nan")) for k in COVERAGE_STEPS]
        cells.append("-" if all(math.isnan(v) for v in paper) else " / ".join(_number(100 * v, 1) for v in paper))
        rows.append([s.scenario or "%s %d" % (s.model, s.pedestrians), method_label(s.planner),
                     s.uncertainty or "-"] + cells)
    return rows


def _cause(score: RunScore) -> str:
    """The error message without the leading ``"<file>: "`` (the table names the file already)."""
    prefix = score.file + ": "
    return score.error[len(prefix):] if score.error.startswith(prefix) else score.error


def markdown_report(
    summaries: Sequence[GroupSummary],
    errors: Sequence[RunScore] = (),
    personal_space: float = 1.2,
    heading_level: int = 2,
    table_summaries: Optional[Sequence[GroupSummary]] = None,
    scenario_column: bool = False,
) -> str:
    """Tables I/II (one per pedestrian model present), the detail table and the error rows, as markdown.

    ``table_summaries``: the rows of Tables I/II (default: ``summaries``; the campaign gives the paper's
    scenarios only, the other tables cover every scenario); ``scenario_column``: the detail table names each
    row's scenario (several scenarios share a model and pedestrian count)."""
    hashes = "#" * heading_level
    parts = []
    models = []
    tables = summaries if table_summaries is None else table_summaries
    for s in tables:
        if s.model not in models:
            models.append(s.model)
    for model in models:
        block = [s for s in tables if s.model == model]
        parts.append("%s %s\n\n%s" % (hashes, MODEL_TITLES.get(model, "Pedestrian model: %s" % model),
                                      markdown_table(PAPER_COLUMNS, paper_rows(block))))
    if summaries:
        parts.append("%s Details\n\n%s" % (hashes, markdown_table(
            detail_header(personal_space, scenario_column), detail_rows(summaries, personal_space, scenario_column))))
        parts.append("%s Statistics\n\n%s\n\n%s" % (hashes, STATISTICS_NOTE,
                                                    markdown_table(STATISTICS_COLUMNS, statistics_rows(summaries))))
        parts.append("%s Forecast calibration\n\n%s\n\n%s" % (hashes, CALIBRATION_NOTE, markdown_table(
            calibration_header(), calibration_rows(summaries))))
    if errors:
        parts.append("%s Bags that could not be scored (%d)\n\n%s" % (
            hashes, len(errors), markdown_table(("File", "Kind", "Problem"),
                                                 [(e.file, e.error_kind, _cause(e)) for e in errors])))
    if not parts:
        parts.append("No bags scored.")
    return "\n\n".join(parts) + "\n"


def _csv_value(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def runs_csv(scores: Sequence[RunScore]) -> str:
    """One row per bag (scored or error), the columns of :class:`RunScore`; NaN as an empty cell."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(FIELDS)
    for score in scores:
        row = score.to_dict()
        writer.writerow([_csv_value(row[name]) for name in FIELDS])
    return out.getvalue()


SUMMARY_COLUMNS = (
    "Model", "# Pedestrians", "Method", "Runs",
    "Task Duration [s] mean", "Task Duration [s] std", "Velocity [m/s] mean", "Velocity [m/s] std",
    "CP mean", "CP std", "SR (%)", "Runtime [ms] mean", "Runtime [ms] std",
    "Reached goal", "Collisions (%)", "Timeouts (%)", "Incomplete",
    "Min clearance [m] mean", "Min clearance [m] std", "Time near [s] mean", "Time near [s] std",
    "Path length [m] mean", "Path length [m] std", "Mean jerk [m/s^3] mean", "Mean jerk [m/s^3] std",
    "Scenario", "Forecasts", "SR low (%)", "SR high (%)", "Fisher p", "Fisher reference", "Task Duration [s] median",
    "Runtime p50 [ms]", "Runtime p99 [ms]", "Runtime max [ms]", "Expected colliding steps", "Colliding steps",
    "CP steps",
) + tuple("Coverage %d%% step %d" % (round(100 * a), k) for k in COVERAGE_STEPS for a in COVERAGE_LEVELS) \
  + tuple("Coverage pairs step %d" % k for k in COVERAGE_STEPS) \
  + tuple("Paper model coverage %d%% step %d" % (round(100 * REFERENCE_LEVEL), k) for k in COVERAGE_STEPS)


def summary_csv(summaries: Sequence[GroupSummary]) -> str:
    """The tables' layout as CSV with numeric mean and std columns (one row per scenario x planner)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for s in summaries:
        values = [s.model, s.pedestrians, s.planner, s.runs]
        for stat in (s.task_duration, s.velocity, s.max_cp):
            values += [stat.mean, stat.std]
        values += [s.success_rate, s.runtime_ms.mean, s.runtime_ms.std, s.reached_goal, s.collision_rate,
                   s.timeout_rate, s.incomplete]
        for stat in (s.min_clearance, s.time_near_pedestrians, s.path_length, s.mean_jerk):
            values += [stat.mean, stat.std]
        values += [s.scenario, s.uncertainty, s.success_interval[0], s.success_interval[1], s.fisher_p,
                   s.fisher_reference, s.task_duration.median] + list(s.latency_ms) \
            + [s.expected_collisions, s.colliding_steps, s.cp_steps]
        values += [s.coverage.get((a, k), float("nan")) for k in COVERAGE_STEPS for a in COVERAGE_LEVELS]
        values += [s.coverage_pairs.get(k, 0) for k in COVERAGE_STEPS]
        values += [s.paper_coverage.get(k, float("nan")) for k in COVERAGE_STEPS]
        writer.writerow([_csv_value(v) for v in values])
    return out.getvalue()


def write_text(path: Optional[str], text: str) -> None:
    """Write ``text`` to ``path`` (``-`` for stdout)."""
    if path is None:
        return
    if path == "-":
        print(text, end="")
        return
    with open(path, "w") as stream:
        stream.write(text)
