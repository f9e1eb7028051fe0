"""scripts/benchmark_planner: the scale rows, percentiles, pruning counts and the phase split."""

from __future__ import annotations

import json

import pytest

from dra_mppi_ros.bench import planner as bench


def run(capsys, argv):
    assert bench.main(argv) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]


def test_table_row_has_percentiles_pruning_and_phases(capsys):
    rows = run(capsys, ["--table", "--scenes", "12x4", "--samples", "40", "--covariance", "aniso", "--steps", "4",
                        "--warmup", "1", "--phases"])
    assert len(rows) == 1
    row = rows[0]
    assert (row["agents"], row["modes"], row["K"], row["covariance"], row["scene"]) == (12, 4, 40, "aniso", "crowd")
    assert row["median_ms"] <= row["p90_ms"] <= row["p99_ms"] <= row["max_ms"]
    assert row["steps"] == 4
    assert 0 < row["entries_evaluated"] < row["entries"] == 40 * 20 * 12 * 4
    assert 0 < row["surviving_pct"] < 100
    phases = row["phases_ms"]
    assert set(phases) == set(bench.PHASES)
    assert phases["risk"] > 0 and phases["rollout"] > 0 and phases["sampling"] > 0
    assert sum(phases.values()) == pytest.approx(row["mean_ms"], rel=0.05, abs=0.05)


def test_any_registered_planner_and_unknown_names(capsys):
    rows = run(capsys, ["--table", "--planner", "vanilla_mppi", "--scenes", "12x1", "--samples", "30",
                        "--covariance", "iso", "--steps", "2", "--warmup", "0"])
    assert [r["planner"] for r in rows] == ["vanilla_mppi"]
    assert "phases_ms" not in rows[0]
    with pytest.raises(SystemExit):
        bench.parse_args(["--planner", "no_such_planner"])


def test_table_rows_cover_the_issue_grid():
    args = bench.parse_args(["--table", "--quick"])
    grid = {(a, m, c["num_samples"], kind) for c, a, m, _, kind in bench.rows(args)}
    assert grid == {(a, m, k, kind) for a in (12, 24, 48, 96) for m in (1, 4) for k in (400, 1000, 2000)
                    for kind in ("iso", "aniso")}


def test_moving_crowd_prediction_is_valid():
    import numpy as np

    from dra_mppi_ros.validity import check_prediction

    crowd = bench.MovingCrowd(np.random.default_rng(0), 24, 4, True)
    for step in range(3):
        crowd.advance(0.2)
        checked = check_prediction(crowd.prediction(0.2 * step, 20, 0.2))
        assert checked.safe and not checked.dropped
