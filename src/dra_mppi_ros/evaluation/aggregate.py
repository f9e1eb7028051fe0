"""Aggregate run scores per scenario (pedestrian model x count) x planner, as the paper's Tables I/II.

Which runs each column averages (mean and sample std, ddof = 1):

- **Task duration, velocity, path length**: runs that reached the goal (with or without a collision; the
  duration of a run that never arrived is undefined). The paper's small duration spread for Vanilla MPPI at
  a 43 % success rate suggests it does the same.
- **CP** (max a-posteriori CP per run), min clearance, time near pedestrians, mean jerk: all scored runs.
- **SR**: successful runs / scored runs, in %. Collision and timeout rates likewise.
- **Runtime**: pooled over every planner step of every scored run (mean and population std in ms).

Error rows (bags that could not be scored) belong to no group; they are listed separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.metrics import RunScore

MODEL_ORDER = ("unimodal", "multimodal")


@dataclass
class Statistic:
    """Mean and sample std of ``n`` values (NaN mean when n = 0, NaN std when n < 2)."""

    mean: float = float("nan")
    std: float = float("nan")
    n: int = 0

    @classmethod
    def of(cls, values: Sequence[float]) -> Statistic:
        v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
        if v.size == 0:
            return cls()
        return cls(float(np.mean(v)), float(np.std(v, ddof=1)) if v.size > 1 else float("nan"), int(v.size))


@dataclass
class GroupSummary:
    """One table row: ``planner`` on the ``model`` / ``pedestrians`` scenario."""

    model: str
    pedestrians: int
    planner: str
    scenarios: List[str] = field(default_factory=list)
    runs: int = 0
    successes: int = 0
    collisions: int = 0
    timeouts: int = 0
    incomplete: int = 0
    reached_goal: int = 0
    task_duration: Statistic = field(default_factory=Statistic)
    velocity: Statistic = field(default_factory=Statistic)
    path_length: Statistic = field(default_factory=Statistic)
    max_cp: Statistic = field(default_factory=Statistic)
    min_clearance: Statistic = field(default_factory=Statistic)
    time_near_pedestrians: Statistic = field(default_factory=Statistic)
    mean_jerk: Statistic = field(default_factory=Statistic)
    runtime_ms: Statistic = field(default_factory=Statistic)
    durations: List[float] = field(default_factory=list)  # per run that reached the goal, for box plots
    max_cps: List[float] = field(default_factory=list)  # per scored run with CP steps, for box plots

    @property
    def success_rate(self) -> float:
        return 100.0 * self.successes / self.runs if self.runs else float("nan")

    @property
    def collision_rate(self) -> float:
        return 100.0 * self.collisions / self.runs if self.runs else float("nan")

    @property
    def timeout_rate(self) -> float:
        return 100.0 * self.timeouts / self.runs if self.runs else float("nan")


def pooled_runtime(scores: Sequence[RunScore]) -> Statistic:
    """Mean and population std of compute time over all planner steps of ``scores`` (ms), from the per-run
    means, population stds and step counts (exact pooling)."""
    n = np.array([s.planner_steps for s in scores], dtype=float)
    mean = np.array([s.compute_time_mean_ms for s in scores], dtype=float)
    std = np.array([s.compute_time_std_ms for s in scores], dtype=float)
    ok = (n > 0) & np.isfinite(mean) & np.isfinite(std)
    if not np.any(ok):
        return Statistic()
    n, mean, std = n[ok], mean[ok], std[ok]
    total = float(np.sum(n))
    pooled_mean = float(np.sum(n * mean) / total)
    second = float(np.sum(n * (std ** 2 + mean ** 2)) / total)
    return Statistic(pooled_mean, math.sqrt(max(second - pooled_mean ** 2, 0.0)), int(total))


def group_key(score: RunScore) -> Tuple[str, int, str]:
    return (score.model, score.pedestrians, score.planner)


def summarize(scores: Sequence[RunScore], planner_order: Optional[Sequence[str]] = None) -> List[GroupSummary]:
    """One :class:`GroupSummary` per (model, pedestrians, planner) among the scored (non-error) runs, ordered
    unimodal before multimodal, by pedestrian count, then by ``planner_order`` (others alphabetically)."""
    groups: Dict[Tuple[str, int, str], List[RunScore]] = {}
    for score in scores:
        if not score.failed:
            groups.setdefault(group_key(score), []).append(score)
    order = list(planner_order or [])

    def sort_key(key: Tuple[str, int, str]):
        model, count, planner = key
        model_rank = MODEL_ORDER.index(model) if model in MODEL_ORDER else len(MODEL_ORDER)
        planner_rank = order.index(planner) if planner in order else len(order)
        return (model_rank, model, count, planner_rank, planner)

    summaries = []
    for key in sorted(groups, key=sort_key):
        runs = groups[key]
        arrived = [s for s in runs if s.reached_goal]
        summary = GroupSummary(
            model=key[0], pedestrians=key[1], planner=key[2],
            scenarios=sorted({s.scenario for s in runs}),
            runs=len(runs),
            successes=sum(s.success for s in runs),
            collisions=sum(s.collision for s in runs),
            timeouts=sum(s.timeout for s in runs),
            incomplete=sum(s.outcome == "incomplete" for s in runs),
            reached_goal=len(arrived),
            task_duration=Statistic.of([s.task_duration for s in arrived]),
            velocity=Statistic.of([s.velocity for s in arrived]),
            path_length=Statistic.of([s.path_length for s in arrived]),
            max_cp=Statistic.of([s.max_cp for s in runs]),
            min_clearance=Statistic.of([s.min_clearance for s in runs]),
            time_near_pedestrians=Statistic.of([s.time_near_pedestrians for s in runs]),
            mean_jerk=Statistic.of([s.mean_jerk for s in runs]),
            runtime_ms=pooled_runtime(runs),
            durations=[s.task_duration for s in arrived],
            max_cps=[s.max_cp for s in runs if not math.isnan(s.max_cp)],
        )
        summaries.append(summary)
    return summaries
