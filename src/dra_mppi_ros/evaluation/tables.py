"""Markdown and CSV output: the paper's Tables I/II layout, a detail table, per-run rows and error rows."""

from __future__ import annotations

import csv
import io
import math
from typing import List, Optional, Sequence

from dra_mppi_ros.evaluation.aggregate import GroupSummary, Statistic
from dra_mppi_ros.evaluation.metrics import FIELDS, RunScore

#: How planners are named in tables and plots (others appear under their config name).
METHOD_LABELS = {"dra_mppi": "DRA-MPPI", "vanilla_mppi": "Vanilla MPPI"}

#: Table titles per pedestrian model, as the paper's captions.
MODEL_TITLES = {
    "unimodal": "Table I: uni-modal pedestrian predictions (Gaussian noise)",
    "multimodal": "Table II: multi-modal pedestrian predictions (mixture of Gaussians)",
}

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


def detail_rows(summaries: Sequence[GroupSummary], personal_space: float) -> List[List[str]]:
    return [[
        s.model, str(s.pedestrians), method_label(s.planner), str(s.runs), str(s.reached_goal),
        _percent(s.collision_rate), _percent(s.timeout_rate), str(s.incomplete),
        mean_std(s.min_clearance, 2), mean_std(s.time_near_pedestrians, 2), mean_std(s.path_length, 2),
        mean_std(s.mean_jerk, 2),
    ] for s in summaries]


def detail_header(personal_space: float) -> List[str]:
    return ["Model", "# Pedestrians", "Method", "Runs", "Reached goal", "Collisions (%)", "Timeouts (%)",
            "Incomplete", "Min clearance [m]", "Time < %g m [s]" % personal_space, "Path length [m]",
            "Mean jerk [m/s^3]"]


def _cause(score: RunScore) -> str:
    """The error message without the leading ``"<file>: "`` (the table names the file already)."""
    prefix = score.file + ": "
    return score.error[len(prefix):] if score.error.startswith(prefix) else score.error


def markdown_report(
    summaries: Sequence[GroupSummary],
    errors: Sequence[RunScore] = (),
    personal_space: float = 1.2,
    heading_level: int = 2,
) -> str:
    """Tables I/II (one per pedestrian model present), the detail table and the error rows, as markdown."""
    hashes = "#" * heading_level
    parts = []
    models = []
    for s in summaries:
        if s.model not in models:
            models.append(s.model)
    for model in models:
        block = [s for s in summaries if s.model == model]
        parts.append("%s %s\n\n%s" % (hashes, MODEL_TITLES.get(model, "Pedestrian model: %s" % model),
                                      markdown_table(PAPER_COLUMNS, paper_rows(block))))
    if summaries:
        parts.append("%s Details\n\n%s" % (hashes, markdown_table(detail_header(personal_space),
                                                                  detail_rows(summaries, personal_space))))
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
)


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
