"""The project's targets for the DRA-MPPI planner, in one place, checked against a campaign's summaries.

Every threshold is here (:data:`SUITE_TARGETS`, :data:`COVERAGE_TARGET`, :data:`FISHER_TARGET`); the report's
"Targets" section (:func:`target_rows`, :func:`targets_markdown`) lists each target per scenario with the
measured value and PASS, MISS or NO DATA (a target whose inputs are missing: no DRA-MPPI runs, no free run, no
Vanilla MPPI cell, no forecast pairs). The targets are stated for :data:`TARGET_RUNS` runs per cell on seeds
not used for tuning.

Suites: a scenario of the campaign's paper part is ``paper``; of the stress part, ``open`` when its name
starts with ``open_`` (open space: the no-freezing targets), else ``stress``.

Duration ratios are to the scenario's *free run*: the same scenario without pedestrians
(:meth:`dra_mppi_ros.task.Scenario.without_pedestrians`, scenario name ``<name>_free``), driven by DRA-MPPI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from dra_mppi_ros.evaluation.aggregate import GroupSummary
from dra_mppi_ros.evaluation.calibration import REFERENCE_LEVEL
from dra_mppi_ros.evaluation.statistics import fisher_exact_p
from dra_mppi_ros.evaluation.tables import markdown_table, method_label

#: The planner the targets are for, and the baseline of the Fisher test.
TARGET_PLANNER = "dra_mppi"
BASELINE_PLANNER = "vanilla_mppi"
#: Runs per cell the targets are stated for.
TARGET_RUNS = 100


@dataclass(frozen=True)
class SuiteTargets:
    """The targets of one suite: SR (%) at least, mean task duration at most ``max_duration_ratio`` x the free
    run, optionally the duration's std (s) and the timeouts (%) at most."""

    title: str
    min_success_rate: float
    max_duration_ratio: float
    max_duration_std: Optional[float] = None
    max_timeout_rate: Optional[float] = None


SUITE_TARGETS: Dict[str, SuiteTargets] = {
    "paper": SuiteTargets("the paper's scenarios", 99.0, 1.10, max_duration_std=1.5),
    "stress": SuiteTargets("stress suite", 98.0, 1.20),
    "open": SuiteTargets("open space (no freezing)", 98.0, 1.50, max_timeout_rate=1.0),
}


@dataclass(frozen=True)
class CoverageTarget:
    """Coverage (%) of the forecasts' ``level`` region within [low, high] at each of ``steps``."""

    level: float
    low: float
    high: float
    steps: Tuple[int, ...]


COVERAGE_TARGET = CoverageTarget(REFERENCE_LEVEL, 90.0, 98.0, (1, 5, 10, 20))  # the level the paper model is tested at


@dataclass(frozen=True)
class FisherTarget:
    """In every scenario with at least ``min_pedestrians``, DRA-MPPI's SR above the baseline's, Fisher p below
    ``max_p``."""

    min_pedestrians: int
    max_p: float


FISHER_TARGET = FisherTarget(12, 0.01)

PASS, MISS, NO_DATA = "PASS", "MISS", "NO DATA"


def suite_of(scenario: str, stress: bool) -> str:
    """``paper``, ``stress`` or ``open`` (see the module docstring)."""
    if not stress:
        return "paper"
    return "open" if scenario.startswith("open_") else "stress"


@dataclass(frozen=True)
class TargetRow:
    scenario: str
    suite: str
    runs: int
    target: str
    measured: str
    result: str


def _status(ok: bool) -> str:
    return PASS if ok else MISS


def _percent(value: float) -> str:
    return "%.0f" % value if float(value).is_integer() else "%.1f" % value


def _p_text(p: float) -> str:
    return "%.2g" % p if p >= 1e-4 else "%.1e" % p


def scenario_target_rows(scenario: str, suite: str, summaries: Sequence[GroupSummary],
                         free_duration: Optional[float]) -> List[TargetRow]:
    """The rows of one scenario: ``summaries`` are its groups (any planner), ``free_duration`` the free run's
    task duration (None: no free run; NaN: it did not reach the goal)."""
    targets = SUITE_TARGETS[suite]
    dra = next((s for s in summaries if s.planner == TARGET_PLANNER), None)
    runs = dra.runs if dra is not None else 0
    rows: List[TargetRow] = []

    def row(target: str, measured: str, result: str) -> None:
        rows.append(TargetRow(scenario, suite, runs, target, measured, result))

    if dra is None:
        row("SR >= %g %%" % targets.min_success_rate, "no %s runs" % method_label(TARGET_PLANNER), NO_DATA)
    else:
        low, high = dra.success_interval
        row("SR >= %g %%" % targets.min_success_rate,
            "%s %% [%.1f, %.1f] (%d of %d)" % (_percent(dra.success_rate), low, high, dra.successes, dra.runs),
            _status(dra.success_rate >= targets.min_success_rate))

    duration_target = "mean task duration <= %.2f x free run" % targets.max_duration_ratio
    free_ok = free_duration is not None and not math.isnan(free_duration) and free_duration > 0
    if dra is None or dra.task_duration.n == 0:
        row(duration_target, "no run reached the goal" if dra is not None else "no runs", NO_DATA)
    elif not free_ok:
        row(duration_target, "mean %.2f s; %s" % (dra.task_duration.mean, "no free run" if free_duration is None
                                                 else "the free run did not reach the goal"), NO_DATA)
    else:
        ratio = dra.task_duration.mean / free_duration
        row(duration_target, "%.2f s / %.2f s = %.3f x" % (dra.task_duration.mean, free_duration, ratio),
            _status(ratio <= targets.max_duration_ratio))

    if targets.max_duration_std is not None:
        std_target = "task duration std <= %g s" % targets.max_duration_std
        if dra is None or math.isnan(dra.task_duration.std):
            row(std_target, "fewer than 2 runs reached the goal", NO_DATA)
        else:
            row(std_target, "%.2f s" % dra.task_duration.std,
                _status(dra.task_duration.std <= targets.max_duration_std))

    if targets.max_timeout_rate is not None:
        timeout_target = "timeouts <= %g %%" % targets.max_timeout_rate
        if dra is None:
            row(timeout_target, "no runs", NO_DATA)
        else:
            row(timeout_target, "%s %% (%d of %d)" % (_percent(dra.timeout_rate), dra.timeouts, dra.runs),
                _status(dra.timeout_rate <= targets.max_timeout_rate))

    cov = COVERAGE_TARGET
    coverage_target = "%d %% region coverage in [%g, %g] %% at steps %s" % (
        round(100 * cov.level), cov.low, cov.high, "/".join(str(k) for k in cov.steps))
    values = [] if dra is None else [100.0 * dra.coverage.get((cov.level, k), float("nan")) for k in cov.steps]
    if not values or any(math.isnan(v) for v in values):
        row(coverage_target, "no forecast pairs at some step" if values else "no runs", NO_DATA)
    else:
        paper = [100.0 * dra.paper_coverage.get(k, float("nan")) for k in cov.steps]
        beside = "" if any(math.isnan(v) for v in paper) else "; the paper's Sigma_w model: %s %%" % (
            " / ".join("%.1f" % v for v in paper))
        row(coverage_target, "%.1f-%.1f %% (%s)%s" % (min(values), max(values), " / ".join("%.1f" % v for v in values),
                                                      beside),
            _status(all(cov.low <= v <= cov.high for v in values)))

    pedestrians = dra.pedestrians if dra is not None else max((s.pedestrians for s in summaries), default=0)
    if pedestrians >= FISHER_TARGET.min_pedestrians:
        fisher_target = "SR > %s, Fisher p < %g" % (method_label(BASELINE_PLANNER), FISHER_TARGET.max_p)
        base = next((s for s in summaries if s.planner == BASELINE_PLANNER), None)
        if dra is None or base is None:
            row(fisher_target, "no %s runs" % method_label(TARGET_PLANNER if dra is None else BASELINE_PLANNER),
                NO_DATA)
        else:
            p = fisher_exact_p(dra.successes, dra.runs, base.successes, base.runs)
            row(fisher_target, "%s %% vs %s %%, p = %s" % (_percent(dra.success_rate), _percent(base.success_rate),
                                                          _p_text(p)),
                _status(dra.success_rate > base.success_rate and p < FISHER_TARGET.max_p))
    return rows


def target_rows(scenarios: Sequence[Tuple[str, bool]], summaries: Sequence[GroupSummary],
                free_durations: Mapping[str, float]) -> List[TargetRow]:
    """Every target of every scenario, in the order of ``scenarios`` (``(name, in the stress part)``); a
    scenario without any summary still gets its rows (NO DATA). ``free_durations``: scenario name -> the free
    run's task duration."""
    rows: List[TargetRow] = []
    for name, stress in scenarios:
        groups = [s for s in summaries if s.scenario == name]
        rows.extend(scenario_target_rows(name, suite_of(name, stress), groups, free_durations.get(name)))
    return rows


TARGET_COLUMNS = ("Scenario", "Suite", "Runs", "Target (%s)" % method_label(TARGET_PLANNER), "Measured", "Result")


def targets_markdown(rows: Sequence[TargetRow]) -> str:
    """The tally, a note when the cells have fewer than :data:`TARGET_RUNS` runs, and the table."""
    if not rows:
        return "No scenarios."
    counts = {status: sum(r.result == status for r in rows) for status in (PASS, MISS, NO_DATA)}
    lines = ["%d targets: %d PASS, %d MISS, %d NO DATA." % (len(rows), counts[PASS], counts[MISS], counts[NO_DATA])]
    fewer = sorted({r.runs for r in rows if r.runs < TARGET_RUNS})
    if fewer:
        lines.append("")
        lines.append("The targets are stated for %d runs per cell; cells here have %s: PASS and MISS are "
                     "indicative only (a Fisher p < %g needs many runs)."
                     % (TARGET_RUNS, ", ".join(str(n) for n in fewer), FISHER_TARGET.max_p))
    lines.append("")
    lines.append(markdown_table(TARGET_COLUMNS, [[r.scenario, SUITE_TARGETS[r.suite].title, str(r.runs), r.target,
                                                  r.measured, r.result] for r in rows]))
    return "\n".join(lines)


def targets_note() -> str:
    """The thresholds in words, from the constants above."""
    parts = []
    for suite, t in SUITE_TARGETS.items():
        extra = ""
        if t.max_duration_std is not None:
            extra += ", std <= %g s" % t.max_duration_std
        if t.max_timeout_rate is not None:
            extra += ", timeouts <= %g %%" % t.max_timeout_rate
        parts.append("%s (`%s`): SR >= %g %%, mean task duration <= %.2f x the free run%s"
                     % (t.title, suite, t.min_success_rate, t.max_duration_ratio, extra))
    cov = COVERAGE_TARGET
    return ("Targets for %s, %d runs per cell, seeds not used for tuning (`dra_mppi_ros.evaluation.targets`): "
            "%s; in every scenario the coverage of the %d %% forecast region in [%g, %g] %% at steps %s; in every "
            "scenario with >= %d pedestrians an SR above %s with Fisher p < %g. Open space: stress-part scenarios "
            "named `open_*`. SR with its 95 %% Wilson interval; durations of the runs that reached the goal; free "
            "run: the scenario without pedestrians (table above)."
            % (method_label(TARGET_PLANNER), TARGET_RUNS, "; ".join(parts), round(100 * cov.level), cov.low,
               cov.high, "/".join(str(k) for k in cov.steps), FISHER_TARGET.min_pedestrians,
               method_label(BASELINE_PLANNER), FISHER_TARGET.max_p))
