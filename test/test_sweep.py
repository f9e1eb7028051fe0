"""scripts/sweep: the grid, the statistics, the Pareto front, and one tiny end-to-end sweep (4 short runs)."""

from __future__ import annotations

import copy
import csv
import math
import os

import pytest
import yaml

from dra_mppi_ros.configuration import config_path, load_yaml
from dra_mppi_ros.experiments import sweep


def test_wilson_interval_matches_known_values():
    low, high = sweep.wilson_interval(27, 30)
    assert abs(low - 0.7438) < 1e-3 and abs(high - 0.9654) < 1e-3  # (p + z²/2n ± z sqrt(...)) / (1 + z²/n)
    low, high = sweep.wilson_interval(20, 20)
    assert high == 1.0 and abs(low - 0.8389) < 1e-3
    assert all(math.isnan(v) for v in sweep.wilson_interval(0, 0))


def test_pareto_front_keeps_the_undominated():
    points = [(0.9, 20.0), (0.95, 22.0), (0.9, 21.0), (1.0, 25.0), (0.95, 22.0), (0.8, 19.0), (1.0, float("nan"))]
    assert sweep.pareto_front(points) == [True, True, False, True, True, True, False]


def _row(scenario, seed, outcome, duration):
    return dict(scenario=scenario, seed=seed, outcome=outcome, reached_goal=outcome != "timeout" and duration > 0,
                task_duration=duration)


def test_configurations_are_compared_seed_by_seed_with_the_first():
    first = [_row("a", 0, "success", 20.0), _row("a", 1, "collision", 18.0), _row("a", 2, "success", 21.0),
             _row("b", 0, "timeout", 60.0)]
    second = [_row("a", 0, "success", 19.0), _row("a", 1, "success", 19.5), _row("a", 2, "collision", 20.0),
              _row("b", 0, "success", 30.0), _row("b", 7, "success", 25.0)]  # seed 7 has no partner
    configs = [{"k": 1}, {"k": 2}]
    rows_by = {("k=1", "a"): first[:3], ("k=1", "b"): first[3:], ("k=2", "a"): second[:3], ("k=2", "b"): second[3:]}
    table = {(r["config"], r["scenario"]): r for r in sweep.sweep_table(configs, ["a", "b"], rows_by)}
    assert all(table[("k=1", s)][k] == "" for s in ("a", "b", "all") for k in sweep.PAIRED_FIELDS)
    a = table[("k=2", "a")]
    assert a["paired_runs"] == 3 and (a["success_only_here"], a["success_only_first"]) == (1, 1)
    assert (a["collision_only_here"], a["collision_only_first"]) == (1, 1) and a["success_paired_p"] == 1.0
    # durations over the pairs that both reach the goal: seed 0 (-1.0), seed 1 (+1.5), seed 2 (-1.0)
    assert a["duration_paired_delta"] == pytest.approx((-1.0 + 1.5 - 1.0) / 3)
    b = table[("k=2", "b")]
    assert b["paired_runs"] == 1 and (b["success_only_here"], b["success_only_first"]) == (1, 0)
    assert math.isnan(b["duration_paired_delta"])  # the first timed out: no pair reached the goal twice
    pooled = table[("k=2", "all")]
    assert pooled["paired_runs"] == 4 and (pooled["success_only_here"], pooled["success_only_first"]) == (2, 1)
    assert pooled["success_paired_p"] == pytest.approx(1.0) and pooled["runs"] == 5


def test_grid_and_values():
    params = [sweep.parse_param("cost.risk_soft=20, 200"), sweep.parse_param("robot.v_max=2.0,2.5"),
              sweep.parse_param("estimator=null")]
    configs = sweep.grid(params)
    assert len(configs) == 4 and configs[0] == {"cost.risk_soft": 20, "robot.v_max": 2.0, "estimator": None}
    assert sweep.config_slug(configs[0]) == "cost.risk_soft=20__robot.v_max=2.0__estimator=null"
    base = {"cost": {"speed": 2.0}}
    assert sweep.with_values(base, configs[0]) == {"cost": {"speed": 2.0, "risk_soft": 20}, "robot": {"v_max": 2.0},
                                                   "estimator": None}
    assert base == {"cost": {"speed": 2.0}}
    for bad in ("cost.risk_soft", "=1", "cost..x=1", "cost.risk_soft="):
        with pytest.raises(sweep.ConfigError):
            sweep.parse_param(bad)


def test_unknown_key_is_an_error_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "out"
    assert sweep.main(["--scenario", "corridor_4_unimodal", "--param", "cost.risk_sotf=1,2", "--out", str(out)]) == 2
    assert "cost.risk_sotf" in capsys.readouterr().err
    assert not out.exists()


def test_tiny_sweep_runs_scores_writes_csv_and_plot_and_resumes(tmp_path, capsys):
    data = copy.deepcopy(load_yaml(config_path("scenarios/corridor_4_unimodal.yaml")))
    data.update(name="tiny", timeout=3.0)
    data["pedestrians"]["count"] = 2
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "sweep"
    argv = ["--scenario", str(scenario), "--param", "robot.v_max=1.0,2.0", "--runs", "2", "--seed", "1000",
            "--jobs", "1", "--out", str(out), "--quiet"]
    assert sweep.main(argv) == 0
    with open(out / "sweep.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert [(r["config"], r["scenario"]) for r in rows] == [
        ("robot.v_max=1.0", "tiny"), ("robot.v_max=2.0", "tiny"), ("robot.v_max=1.0", "all"),
        ("robot.v_max=2.0", "all")]
    for row in rows:
        assert int(row["runs"]) == 2 and int(row["timeouts"]) + int(row["collisions"]) == 2  # 3 s: nobody arrives
    assert rows[0]["paired_runs"] == "" and rows[1]["paired_runs"] == "2" and rows[3]["paired_runs"] == "2"
    assert os.path.getsize(out / "pareto.png") > 1000
    bags = sorted(os.listdir(out / "robot.v_max=1.0" / "tiny"))
    assert bags[:2] == ["tiny_dra_mppi_000.bag", "tiny_dra_mppi_001.bag"]
    with open(out / "scores.csv") as stream:
        scores = list(csv.DictReader(stream))
    assert [int(r["seed"]) for r in scores] == [1000, 1001, 1000, 1001]
    capsys.readouterr()
    assert sweep.main(argv) == 0  # resumed: nothing left to run, the same table
    assert "(0 to run)" in capsys.readouterr().err
