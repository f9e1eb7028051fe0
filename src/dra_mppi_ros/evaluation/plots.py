"""Box plots of task duration and max CP per planner and pedestrian density (the paper's figures), PNG."""

from __future__ import annotations

import os
from typing import Callable, List, Optional, Sequence

from dra_mppi_ros.evaluation.aggregate import GroupSummary
from dra_mppi_ros.evaluation.tables import method_label

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def _grouped_boxplot(path: str, summaries: Sequence[GroupSummary], values: Callable[[GroupSummary], List[float]],
                     ylabel: str, title: str, threshold: Optional[float] = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    return written
