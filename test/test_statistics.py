"""Wilson intervals, Fisher's exact test, percentiles, and the statistics the tables aggregate from run scores."""

from __future__ import annotations

import math

import pytest

from dra_mppi_ros.evaluation import RunScore, summarize
from dra_mppi_ros.evaluation.statistics import fisher_exact_p, mcnemar_exact_p, percentiles, wilson_interval
from dra_mppi_ros.evaluation.tables import markdown_report, summary_csv


def test_wilson_interval_reference_values():
    # Brown, Cai & DasGupta (2001) / textbook values of the 95 % Wilson score interval
    low, high = wilson_interval(50, 100)
    assert low == pytest.approx(0.4038, abs=1e-4) and high == pytest.approx(0.5962, abs=1e-4)
    low, high = wilson_interval(100, 100)
    assert low == pytest.approx(0.9630, abs=1e-4) and high == 1.0
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def _fisher_by_enumeration(a: int, n_a: int, b: int, n_b: int) -> float:
    """Two-sided Fisher p by enumerating every table with the same margins (hypergeometric probabilities)."""
    total = a + b

    def probability(x: int) -> float:
        return math.comb(n_a, x) * math.comb(n_b, total - x) / math.comb(n_a + n_b, total)

    observed = probability(a)
    support = range(max(0, total - n_b), min(n_a, total) + 1)
    return sum(p for p in (probability(x) for x in support) if p <= observed * (1 + 1e-7))


@pytest.mark.parametrize("a,n_a,b,n_b", [(97, 100, 90, 100), (3, 10, 10, 10), (20, 20, 20, 20), (0, 5, 4, 7)])
def test_fisher_exact_matches_enumeration(a, n_a, b, n_b):
    assert fisher_exact_p(a, n_a, b, n_b) == pytest.approx(_fisher_by_enumeration(a, n_a, b, n_b), rel=1e-6)


def test_fisher_exact_is_symmetric_and_small_for_clear_differences():
    assert fisher_exact_p(99, 100, 76, 100) < 1e-5
    assert fisher_exact_p(99, 100, 76, 100) == pytest.approx(fisher_exact_p(76, 100, 99, 100))
    assert fisher_exact_p(97, 100, 96, 100) > 0.5
    assert math.isnan(fisher_exact_p(1, 0, 1, 2))


def test_mcnemar_exact_is_the_two_sided_binomial_of_the_discordant_pairs():
    assert mcnemar_exact_p(0, 0) == 1.0 and mcnemar_exact_p(1, 0) == 1.0 and mcnemar_exact_p(3, 3) == 1.0
    assert mcnemar_exact_p(0, 5) == pytest.approx(2 * 0.5**5)  # all five discordant pairs one way
    assert mcnemar_exact_p(6, 13) == mcnemar_exact_p(13, 6) == pytest.approx(0.16707, abs=1e-5)
    # by enumeration: 2 * P(X <= 2), X ~ Binomial(10, 1/2)
    assert mcnemar_exact_p(2, 8) == pytest.approx(2 * (1 + 10 + 45) / 2**10)
    with pytest.raises(ValueError):
        mcnemar_exact_p(-1, 3)


def test_percentiles():
    assert percentiles(list(range(1, 101)), (50, 99)) == pytest.approx((50.5, 99.01))
    assert all(math.isnan(v) for v in percentiles([float("nan")], (50, 99)))


def _run(planner: str, success: bool, duration: float, times, scenario="corridor_12_unimodal", **extra) -> RunScore:
    return RunScore(file="%s.bag" % planner, outcome="success" if success else "collision", scenario=scenario,
                    model="unimodal", pedestrians=12, planner=planner, success=success, reached_goal=True,
                    collision=not success, task_duration=duration, planner_steps=len(times),
                    compute_time_mean_ms=sum(times) / len(times), compute_time_std_ms=0.0,
                    compute_times_ms=list(times), **extra)


def test_summary_statistics_pool_runs_and_compare_planners():
    dra = [_run("dra_mppi", True, d, [5.0, 6.0, 7.0], expected_collisions=0.1, colliding_steps=0, cp_steps=10)
           for d in (20.0, 21.0, 25.0)]
    dra[0].compute_times_ms = [5.0] * 98 + [50.0, 60.0]
    vanilla = [_run("vanilla_mppi", ok, 19.0, [3.0], expected_collisions=0.5, colliding_steps=int(not ok))
               for ok in (False, False, True)]
    other = [_run("dra_mppi", True, 30.0, [1.0], scenario="head_on_12")]
    summaries = summarize(dra + vanilla + other, ["dra_mppi", "vanilla_mppi"])
    assert [(s.scenario, s.planner) for s in summaries] == [
        ("corridor_12_unimodal", "dra_mppi"), ("corridor_12_unimodal", "vanilla_mppi"), ("head_on_12", "dra_mppi")]
    first, second, third = summaries
    assert first.task_duration.median == 21.0 and first.task_duration.mean == pytest.approx(22.0)
    assert first.success_interval == pytest.approx(tuple(100 * v for v in wilson_interval(3, 3)))
    assert math.isnan(first.fisher_p) and math.isnan(third.fisher_p)  # first planner of its scenario
    assert second.fisher_reference == "dra_mppi" and second.fisher_p == pytest.approx(fisher_exact_p(1, 3, 3, 3))
    pooled = [5.0] * 98 + [50.0, 60.0] + [5.0, 6.0, 7.0] * 2  # every step of every run, not per-run percentiles
    assert first.latency_ms == pytest.approx(tuple(percentiles(pooled, (50, 99))) + (60.0,))
    assert first.expected_collisions == pytest.approx(0.3) and second.colliding_steps == 2
    text = markdown_report(summaries)
    assert "| corridor_12_unimodal | Vanilla MPPI | - | 3 | 33.3 [6.1, 79.2] | 0.4 (DRA-MPPI) |" in text
    assert "## Forecast calibration" in text and "5.0 / 47.9 / 60.0" in text
    csv_text = summary_csv(summaries)
    assert "Runtime p99 [ms]" in csv_text.splitlines()[0]


def test_coverage_is_pooled_by_pairs():
    a = _run("dra_mppi", True, 20.0, [1.0], coverage_n_s1=100, coverage_95_s1=0.9)
    b = _run("dra_mppi", True, 20.0, [1.0], coverage_n_s1=300, coverage_95_s1=0.5)
    c = _run("dra_mppi", True, 20.0, [1.0])  # no pairs: NaN coverage, weight 0
    (summary,) = summarize([a, b, c])
    assert summary.coverage[(0.95, 1)] == pytest.approx((90 + 150) / 400)
    assert summary.coverage_pairs[1] == 400 and math.isnan(summary.coverage[(0.5, 5)])

