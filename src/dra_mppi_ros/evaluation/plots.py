"""Box plots of task duration and max CP per planner and pedestrian density (the paper's figures), the forecast
coverage per horizon step (calibration), and time series of robot bags (CP and minimum distance over time), PNG."""

from __future__ import annotations

import os
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.aggregate import GroupSummary
from dra_mppi_ros.evaluation.calibration import COVERAGE_LEVELS
from dra_mppi_ros.evaluation.predictions import COVERAGE_STEPS
from dra_mppi_ros.evaluation.tables import method_label

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grouped_boxplot(path: str, summaries: Sequence[GroupSummary], values: Callable[[GroupSummary], List[float]],
                     ylabel: str, title: str, threshold: Optional[float] = None) -> None:
    plt = _pyplot()

    counts = sorted({s.pedestrians for s in summaries})
    planners: List[str] = []
    for s in summaries:
        if s.planner not in planners:
            planners.append(s.planner)
    width = 0.8 / max(len(planners), 1)
    fig, ax = plt.subplots(figsize=(1.6 + 1.6 * len(counts) * max(len(planners), 1) ** 0.5, 3.6))
    for p, planner in enumerate(planners):
        data, positions = [], []
        for c, count in enumerate(counts):
            match = [s for s in summaries if s.pedestrians == count and s.planner == planner]
            if match and values(match[0]):
                data.append(values(match[0]))
                positions.append(c + (p - (len(planners) - 1) / 2.0) * width)
        if not data:
            continue
        colour = _COLOURS[p % len(_COLOURS)]
        boxes = ax.boxplot(data, positions=positions, widths=width * 0.85, patch_artist=True,
                           manage_ticks=False, flierprops=dict(marker=".", markersize=3, markeredgecolor=colour))
        for box in boxes["boxes"]:
            box.set(facecolor=colour, alpha=0.35, edgecolor=colour)
        for part in ("whiskers", "caps", "medians"):
            for line in boxes[part]:
                line.set(color=colour)
        ax.plot([], [], color=colour, linewidth=6, alpha=0.5, label=method_label(planner))
    if threshold is not None:
        ax.axhline(threshold, color="0.3", linestyle="--", linewidth=1, label="σ = %g" % threshold)
    ax.set_xticks(range(len(counts)))
    ax.set_xticklabels([str(c) for c in counts])
    ax.set_xlim(-0.6, len(counts) - 0.4)
    ax.set_xlabel("# pedestrians")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def box_plots(summaries: Sequence[GroupSummary], directory: str, cp_threshold: Optional[float] = 0.05) -> List[str]:
    """Write ``task_duration_<model>.png`` and ``max_cp_<model>.png`` per pedestrian model to ``directory``;
    returns the paths written. Durations are of the runs that reached the goal; CP of all scored runs."""
    os.makedirs(directory, exist_ok=True)
    written = []
    models: List[str] = []
    for s in summaries:
        if s.model not in models:
            models.append(s.model)
    for model in models:
        block = [s for s in summaries if s.model == model]
        if any(s.durations for s in block):
            path = os.path.join(directory, "task_duration_%s.png" % model)
            _grouped_boxplot(path, block, lambda s: s.durations, "task duration [s]",
                             "Task duration, %s predictions (runs that reached the goal)" % model)
            written.append(path)
        if any(s.max_cps for s in block):
            path = os.path.join(directory, "max_cp_%s.png" % model)
            _grouped_boxplot(path, block, lambda s: s.max_cps, "max CP (a posteriori)",
                             "Maximum joint collision probability, %s predictions" % model, cp_threshold)
            written.append(path)
    if any(s.coverage_pairs.get(k, 0) for s in summaries for k in COVERAGE_STEPS):
        path = os.path.join(directory, "forecast_coverage.png")
        coverage_plot(path, summaries)
        written.append(path)
    return written


def coverage_plot(path: str, summaries: Sequence[GroupSummary]) -> None:
    """Coverage of the forecasts' regions against the horizon step, one panel per level (the level dashed),
    one line per scenario x planner."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(COVERAGE_LEVELS), figsize=(3.4 * len(COVERAGE_LEVELS), 3.4), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, level in zip(axes, COVERAGE_LEVELS):
        for i, s in enumerate(summaries):
            values = [100.0 * s.coverage.get((level, k), float("nan")) for k in COVERAGE_STEPS]
            ax.plot(COVERAGE_STEPS, values, marker="o", markersize=3, color=_COLOURS[i % len(_COLOURS)],
                    linestyle="-" if i < len(_COLOURS) else "--",
                    label="%s, %s" % (s.scenario or s.pedestrians, method_label(s.planner)))
        ax.axhline(100.0 * level, color="0.3", linestyle="--", linewidth=1)
        ax.set_xticks(COVERAGE_STEPS)
        ax.set_xlabel("horizon step")
        ax.set_title("%d %% region" % round(100 * level), fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("coverage [%]")
    axes[0].set_ylim(0, 100)
    axes[-1].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def time_series_plot(path: str, panels: Sequence[Tuple[str, Sequence[Tuple[str, Sequence[float], Sequence[float]]],
                                                        Optional[Tuple[float, str]]]],
                     title: str, xlabel: str = "time [s]") -> str:
    """Stacked panels sharing the time axis, in the style of the box plots: each panel is ``(ylabel, [(label,
    t, values), ...], (reference level, its label) or None)`` (the y axis starts at 0 where no value is negative).
    Writes the PNG to ``path`` and returns it."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.0, 1.0 + 2.2 * len(panels)), sharex=True, squeeze=False)
    for ax, (ylabel, lines, reference) in zip(axes[:, 0], panels):
        for i, (label, t, values) in enumerate(lines):
            ax.plot(t, values, color=_COLOURS[i % len(_COLOURS)], linewidth=1.2, label=label)
        if reference is not None:
            ax.axhline(reference[0], color="0.3", linestyle="--", linewidth=1, label=reference[1])
        ax.set_ylabel(ylabel)
        finite = [v for _, _, values in lines for v in np.asarray(values, dtype=float).ravel() if np.isfinite(v)]
        if finite and min(finite) >= 0.0:
            ax.set_ylim(bottom=0.0)  # CP, distances
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel(xlabel)
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def robot_plot(score, directory: str, cp_threshold: float, personal_space: float) -> Optional[str]:
    """``<bag name>_robot.png`` in ``directory``: the a-posteriori CP per control step and the centre distance
    to the nearest pedestrian over time, of a scored :class:`~dra_mppi_ros.evaluation.robot.RobotScore`
    (None for an error row)."""
    series = score.series
    if score.failed or series is None:
        return None
    os.makedirs(directory, exist_ok=True)
    name = os.path.basename(os.path.normpath(score.file))
    name = name[:-len(".bag")] if name.endswith(".bag") else name
    label = method_label(score.planner)
    return time_series_plot(
        os.path.join(directory, "%s_robot.png" % name),
        [("CP (a posteriori)", [(label, series.cp_time, series.cp)], (cp_threshold, "σ = %g" % cp_threshold)),
         ("min distance [m]", [("nearest pedestrian (%s)" % score.pedestrians_topic, series.distance_time,
                                series.min_distance)], (personal_space, "%g m" % personal_space))],
        "%s: CP and distance to the nearest pedestrian" % name)
