"""Aggregate run scores per scenario (pedestrian model x count x scenario name x the predictor's uncertainty
model) x planner, as the paper's
Tables I/II (the paper's four scenarios have one name per model x count; scenarios of the same model and count
but different names, e.g. a stress variant, are separate rows).

Which runs each column averages (mean and sample std, ddof = 1):

- **Task duration, velocity, path length**: runs that reached the goal (with or without a collision; the
  duration of a run that never arrived is undefined). The paper's small duration spread for Vanilla MPPI at
  a 43 % success rate suggests it does the same.
- **CP** (max a-posteriori CP per run), min clearance, time near pedestrians, mean jerk: all scored runs.
- **SR**: successful runs / scored runs, in %. Collision and timeout rates likewise.
- **Runtime**: pooled over every planner step of every scored run (mean and population std in ms), and the
  closed-loop latency percentiles p50 / p99 / max of ``PlannerStatus.compute_time`` over the same steps.
- **SR interval**: the 95 % Wilson score interval of successes / scored runs (:mod:`.statistics`).
- **Fisher p**: two-sided Fisher exact test of this planner's SR against the first planner of the same
  scenario and predictor uncertainty model (in ``planner_order``; NaN for that planner itself).
- **Task duration median**: of the runs that reached the goal, as the mean and std.
- **Expected collisions**: the sum over all scored runs of the a-posteriori CP of every control step
  (:mod:`.metrics`); beside it the observed colliding control steps and runs with a collision.
- **Coverage**: per horizon step and level, pooled over every (message, agent) pair of every scored run
  (:mod:`.calibration`).

Error rows (bags that could not be scored) belong to no group; they are listed separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.calibration import (
    COVERAGE_LEVELS,
    count_column,
    coverage_column,
    reference_coverage_column,
)
from dra_mppi_ros.evaluation.metrics import RunScore
from dra_mppi_ros.evaluation.predictions import COVERAGE_STEPS
from dra_mppi_ros.evaluation.statistics import fisher_exact_p, percentiles, wilson_interval

MODEL_ORDER = ("unimodal", "multimodal")


@dataclass
class Statistic:
    """Mean, sample std and median of ``n`` values (NaN mean and median when n = 0, NaN std when n < 2)."""

    mean: float = float("nan")
    std: float = float("nan")
    n: int = 0
    median: float = float("nan")

    @classmethod
    def of(cls, values: Sequence[float]) -> Statistic:
        v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
        if v.size == 0:
            return cls()
        return cls(float(np.mean(v)), float(np.std(v, ddof=1)) if v.size > 1 else float("nan"), int(v.size),
                   float(np.median(v)))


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
    scenario: str = ""
    uncertainty: str = ""  # the predictor's uncertainty model (paper / calibrated)
    success_interval: Tuple[float, float] = (float("nan"), float("nan"))  # 95 % Wilson, in %
    fisher_p: float = float("nan")  # vs fisher_reference on the same scenario
    fisher_reference: str = ""
    latency_ms: Tuple[float, float, float] = (float("nan"), float("nan"), float("nan"))  # p50, p99, max
    expected_collisions: float = float("nan")
    colliding_steps: int = 0
    cp_steps: int = 0
    coverage: Dict[Tuple[float, int], float] = field(default_factory=dict)  # (level, step) -> fraction
    coverage_pairs: Dict[int, int] = field(default_factory=dict)  # step -> pairs tested
    #: step -> fraction inside the 95 % region of the paper's Sigma_w model on the same pairs (NaN: not recorded)
    paper_coverage: Dict[int, float] = field(default_factory=dict)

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


def group_key(score: RunScore) -> Tuple[str, int, str, str, str]:
    return (score.model, score.pedestrians, score.scenario, score.uncertainty, score.planner)


def pooled_latency(scores: Sequence[RunScore]) -> Tuple[float, float, float]:
    """p50, p99 and max (ms) of every planner step's compute time of ``scores``."""
    values = [v for s in scores for v in s.compute_times_ms]
    p50, p99 = percentiles(values, (50.0, 99.0))
    return p50, p99, (float(np.max(values)) if values else float("nan"))


def _pooled_fraction(n: np.ndarray, scores: Sequence[RunScore], column: str) -> float:
    """The per-run fractions of ``column`` pooled over the runs' ``n`` tested pairs (NaN: none)."""
    fraction = np.array([getattr(s, column) for s in scores], dtype=float)
    ok = (n > 0) & np.isfinite(fraction)
    return float(np.sum(n[ok] * fraction[ok]) / np.sum(n[ok])) if np.any(ok) else float("nan")


def pooled_coverage(scores: Sequence[RunScore]) -> Tuple[Dict[Tuple[float, int], float], Dict[int, int],
                                                         Dict[int, float]]:
    """Coverage per (level, step) pooled over the runs' tested pairs, the pairs per step, and the paper model's
    95 % coverage per step (pooled over the runs that record it)."""
    coverage: Dict[Tuple[float, int], float] = {}
    pairs: Dict[int, int] = {}
    paper: Dict[int, float] = {}
    for k in COVERAGE_STEPS:
        n = np.array([getattr(s, count_column(k)) for s in scores], dtype=float)
        pairs[k] = int(np.sum(n))
        for level in COVERAGE_LEVELS:
            coverage[(level, k)] = _pooled_fraction(n, scores, coverage_column(level, k))
        paper[k] = _pooled_fraction(n, scores, reference_coverage_column(k))
    return coverage, pairs, paper


def summarize(scores: Sequence[RunScore], planner_order: Optional[Sequence[str]] = None) -> List[GroupSummary]:
    """One :class:`GroupSummary` per (model, pedestrians, planner) among the scored (non-error) runs, ordered
    unimodal before multimodal, by pedestrian count, then by ``planner_order`` (others alphabetically)."""
    groups: Dict[Tuple[str, int, str], List[RunScore]] = {}
    for score in scores:
        if not score.failed:
            groups.setdefault(group_key(score), []).append(score)
    order = list(planner_order or [])

    def sort_key(key: Tuple[str, int, str, str, str]):
        model, count, scenario, uncertainty, planner = key
        model_rank = MODEL_ORDER.index(model) if model in MODEL_ORDER else len(MODEL_ORDER)
        planner_rank = order.index(planner) if planner in order else len(order)
        return (model_rank, model, count, scenario, uncertainty, planner_rank, planner)

    summaries = []
    for key in sorted(groups, key=sort_key):
        runs = groups[key]
        arrived = [s for s in runs if s.reached_goal]
        low, high = wilson_interval(sum(s.success for s in runs), len(runs))
        coverage, pairs, paper_coverage = pooled_coverage(runs)
        expected = [s.expected_collisions for s in runs if not math.isnan(s.expected_collisions)]
        summary = GroupSummary(
            model=key[0], pedestrians=key[1], planner=key[4], scenario=key[2], uncertainty=key[3],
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
            success_interval=(100.0 * low, 100.0 * high),
            latency_ms=pooled_latency(runs),
            expected_collisions=float(np.sum(expected)) if expected else float("nan"),
            colliding_steps=sum(s.colliding_steps for s in runs),
            cp_steps=sum(s.cp_steps for s in runs),
            coverage=coverage,
            coverage_pairs=pairs,
            paper_coverage=paper_coverage,
        )
        summaries.append(summary)
    _fisher_tests(summaries)
    return summaries


def _fisher_tests(summaries: Sequence[GroupSummary]) -> None:
    """Set ``fisher_p`` of every planner but the first of its scenario against that first one."""
    first: Dict[Tuple[str, int, str, str], GroupSummary] = {}
    for s in summaries:
        key = (s.model, s.pedestrians, s.scenario, s.uncertainty)
        if key not in first:
            first[key] = s
            continue
        reference = first[key]
        s.fisher_reference = reference.planner
        s.fisher_p = fisher_exact_p(s.successes, s.runs, reference.successes, reference.runs)
