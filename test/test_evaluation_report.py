"""Aggregation, tables, plots, the score_bags CLI (exit status, CSV, markdown, JSON) and the experiment
pipeline's pieces (config, resume, report), on synthetic scores and bags."""

from __future__ import annotations

import csv
import io
import json
import math
import os

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.evaluation import RunScore, summarize
from dra_mppi_ros.evaluation.aggregate import Statistic, pooled_runtime
from dra_mppi_ros.evaluation.config import SCORING_SCHEMA
from dra_mppi_ros.evaluation.metrics import FIELDS
from dra_mppi_ros.evaluation.plots import box_plots
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
from dra_mppi_ros.evaluation.tables import markdown_report, runs_csv, summary_csv
from dra_mppi_ros.experiments.campaign import (
    bag_is_complete,
    plan_tasks,
    runner_agreement,
    shape_checks,
    write_report,
)
from dra_mppi_ros.experiments.score_bags import main as score_main
from dra_mppi_ros.task import Scenario

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def score(planner="dra_mppi", count=8, model="unimodal", outcome="success", duration=19.0, velocity=1.8,
          max_cp=0.02, steps=100, mean_ms=100.0, std_ms=5.0, **extra) -> RunScore:
    reached = outcome in ("success", "collision") and not math.isnan(duration)
    return RunScore(file="%s_%d_%s.bag" % (planner, count, outcome), outcome=outcome, scenario="c%d" % count,
                    model=model, pedestrians=count, planner=planner, success=outcome == "success",
                    reached_goal=reached, collision=outcome == "collision", timeout=outcome == "timeout",
                    task_duration=duration if reached else float("nan"), velocity=velocity, max_cp=max_cp,
                    planner_steps=steps, compute_time_mean_ms=mean_ms, compute_time_std_ms=std_ms,
                    min_clearance=0.5, time_near_pedestrians=1.0, path_length=34.5, mean_jerk=2.0, **extra)


def test_statistic_and_pooled_runtime():
    stat = Statistic.of([1.0, 2.0, 3.0, float("nan")])
    assert (stat.mean, stat.std, stat.n) == (2.0, 1.0, 3)
    assert math.isnan(Statistic.of([4.0]).std) and Statistic.of([]).n == 0
    rng = np.random.default_rng(0)
    a, b = rng.normal(100, 5, 40), rng.normal(120, 9, 75)
    runs = [score(steps=a.size, mean_ms=a.mean(), std_ms=a.std()), score(steps=b.size, mean_ms=b.mean(),
                                                                       std_ms=b.std())]
    pooled = pooled_runtime(runs)
    both = np.concatenate([a, b])
    assert pooled.mean == pytest.approx(both.mean()) and pooled.std == pytest.approx(both.std())
    assert pooled.n == 115


def test_summary_groups_and_the_runs_each_column_uses():
    scores = [
        score(duration=19.0, velocity=1.8, max_cp=0.01),
        score(duration=21.0, velocity=1.6, max_cp=0.03),
        score(outcome="collision", duration=20.0, velocity=1.7, max_cp=0.5),
        score(outcome="timeout", duration=float("nan"), velocity=0.4, max_cp=0.1),
        score(planner="vanilla_mppi", outcome="collision", duration=18.0, max_cp=0.9),
        score(count=4),
        score(model="multimodal"),
        RunScore.from_error("broken.bag", "corrupt", "broken.bag: cannot read"),
    ]
    summaries = summarize(scores, ["dra_mppi", "vanilla_mppi"])
    keys = [(s.model, s.pedestrians, s.planner) for s in summaries]
    assert keys == [("unimodal", 4, "dra_mppi"), ("unimodal", 8, "dra_mppi"), ("unimodal", 8, "vanilla_mppi"),
                    ("multimodal", 8, "dra_mppi")]
    dra8 = summaries[1]
    assert dra8.runs == 4 and dra8.successes == 2 and dra8.collisions == 1 and dra8.timeouts == 1
    assert dra8.success_rate == 50.0
    assert dra8.task_duration.mean == pytest.approx(20.0) and dra8.task_duration.n == 3  # runs that arrived
    assert dra8.velocity.mean == pytest.approx(1.7) and dra8.velocity.n == 3
    assert dra8.max_cp.mean == pytest.approx((0.01 + 0.03 + 0.5 + 0.1) / 4) and dra8.max_cp.n == 4  # all runs
    assert sorted(dra8.durations) == [19.0, 20.0, 21.0]


def test_markdown_and_csv_tables():
    scores = [score(duration=19.0), score(duration=21.0), score(planner="vanilla_mppi", outcome="collision"),
              RunScore.from_error("x/broken.bag", "corrupt", "x/broken.bag: cannot read the bag (truncated)")]
    summaries = summarize(scores, ["dra_mppi", "vanilla_mppi"])
    text = markdown_report(summaries, [s for s in scores if s.failed])
    assert "| # Pedestrians | Method | Task Duration [s] | Velocity [m/s] | CP | SR (%) | Runtime [ms] |" in text
    assert "| 8 | DRA-MPPI | 20.00 (1.41) | 1.80 (0.00) | 0.020 (0.000) | 100 | 100.0 (5.0) |" in text
    assert "|  | Vanilla MPPI | 19.00 (-) | 1.80 (-) | 0.020 (-) | 0 | 100.0 (5.0) |" in text
    assert "| x/broken.bag | corrupt | cannot read the bag (truncated) |" in text
    rows = list(csv.DictReader(io.StringIO(summary_csv(summaries))))
    assert rows[0]["Method"] == "dra_mppi" and float(rows[0]["Task Duration [s] mean"]) == 20.0
    assert float(rows[1]["SR (%)"]) == 0.0 and rows[1]["Task Duration [s] std"] == ""
    runs = list(csv.DictReader(io.StringIO(runs_csv(scores))))
    assert list(runs[0]) == list(FIELDS) and runs[3]["outcome"] == "error" and runs[3]["task_duration"] == ""


def test_box_plots_written(tmp_path):
    scores = [score(duration=19 + 0.1 * i, max_cp=0.01 * i) for i in range(5)]
    scores += [score(planner="vanilla_mppi", count=12, duration=18 + 0.1 * i, max_cp=0.1) for i in range(5)]
    written = box_plots(summarize(scores), str(tmp_path))
    assert sorted(os.path.basename(p) for p in written) == ["max_cp_unimodal.png", "task_duration_unimodal.png"]
    for path in written:
        with open(path, "rb") as stream:
            assert stream.read(8) == b"\x89PNG\r\n\x1a\n"


def test_scoring_schema_rejects_an_unknown_key():
    # config/scoring.yaml and config/experiments.yaml are their schemas' renderings (test_config_render)
    with pytest.raises(ConfigError, match="personal_spaec"):
        SCORING_SCHEMA.validate({"personal_spaec": 1.0})


# ---- CLI on bags ------------------------------------------------------------------------------------------

def small_scenario(planner: str) -> Scenario:
    return Scenario.from_dict({
        "name": "cli_corridor", "timeout": 20.0,
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [10.05, 0.0], "goal_tolerance": 0.5},
        "pedestrians": {"count": 1},
    }).with_run(planner=planner, seed=1, index=0)


def small_run() -> SyntheticRun:
    t = np.arange(121) / 20.0
    positions, velocities = linear_pedestrians(t, [3], [[5.0, 2.0]], [[0.0, 0.0]])
    return SyntheticRun(t, straight_robot(t, 2.0), np.array([3]), positions, velocities)


@pytest.fixture
def bag_dir(tmp_path):
    folder = tmp_path / "bags"
    (folder / "sub").mkdir(parents=True)
    write_run_bag(str(folder / "a.bag"), small_scenario("dra_mppi"), small_run())
    write_run_bag(str(folder / "sub" / "b.bag"), small_scenario("vanilla_mppi"), small_run())
    return folder


def test_cli_all_good_exit_zero_and_outputs(bag_dir, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    status = score_main([str(bag_dir), "--csv", str(out / "runs.csv"), "--markdown", str(out / "t.md"),
                         "--summary-csv", str(out / "s.csv"), "--plots", str(out / "plots"), "--jobs", "1",
                         "--no-progress"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "| 1 | DRA-MPPI | 4.80 (-) | 2.00 (-) |" in printed  # goal at 4.75 m: sample 96, 4.8 s
    rows = list(csv.DictReader(open(str(out / "runs.csv"))))
    assert [os.path.basename(r["file"]) for r in rows] == ["a.bag", "b.bag"]
    assert [r["outcome"] for r in rows] == ["success", "success"]
    assert float(rows[0]["task_duration"]) == pytest.approx(4.8)
    assert open(str(out / "t.md")).read() == printed
    assert len(list(csv.DictReader(open(str(out / "s.csv"))))) == 2
    assert sorted(os.listdir(str(out / "plots"))) == ["forecast_coverage.png", "max_cp_unimodal.png",
                                                     "task_duration_unimodal.png"]


def test_cli_failed_bag_gives_error_row_and_status_one(bag_dir, tmp_path, capsys):
    broken = bag_dir / "c_broken.bag"
    good = open(str(bag_dir / "a.bag"), "rb").read()
    broken.write_bytes(good[: len(good) // 3])
    status = score_main([str(bag_dir), "--json", "--csv", str(tmp_path / "runs.csv"), "--jobs", "2",
                         "--no-progress"])
    assert status == 1
    captured = capsys.readouterr()
    lines = [json.loads(line) for line in captured.out.splitlines()]
    assert [os.path.basename(r["file"]) for r in lines] == ["a.bag", "c_broken.bag", "b.bag"]
    assert lines[1]["outcome"] == "error" and lines[1]["error_kind"] == "corrupt"
    assert lines[1]["task_duration"] is None and lines[0]["outcome"] == "success"
    assert str(broken) in captured.err and "1 failed" in captured.err
    rows = list(csv.DictReader(open(str(tmp_path / "runs.csv"))))
    assert rows[1]["error_kind"] == "corrupt" and str(broken) in rows[1]["error"]


def test_cli_no_bags_and_bad_config(tmp_path, capsys):
    assert score_main([str(tmp_path), "--no-progress"]) == 1
    bad = tmp_path / "scoring.yaml"
    bad.write_text("personal_space: -1\n")
    assert score_main([str(tmp_path), "--config", str(bad)]) == 2
    assert "personal_space" in capsys.readouterr().err


# ---- experiment pipeline pieces ----------------------------------------------------------------------------

def test_plan_tasks_skips_complete_bags_only(tmp_path):
    scenario = small_scenario("dra_mppi")
    out = str(tmp_path / "bags")
    tasks, expected, skipped = plan_tasks([("x.yaml", scenario)], ["dra_mppi", "vanilla_mppi"], 3, out, 10,
                                          "planner.yaml", skip_existing=True)
    assert skipped == 0 and len(tasks) == len(expected) == 6
    assert [(t["index"], t["planner"], t["seed"]) for t in tasks[:3]] == [(0, "dra_mppi", 10),
                                                                         (0, "vanilla_mppi", 10),
                                                                         (1, "dra_mppi", 11)]
    write_run_bag(expected[0], scenario, small_run())  # a finished run
    write_run_bag(expected[3], scenario, small_run())  # an interrupted run: truncated, must be rerun
    data = open(expected[3], "rb").read()
    open(expected[3], "wb").write(data[: len(data) // 2])
    assert bag_is_complete(expected[0]) and not bag_is_complete(expected[3])
    tasks, expected2, skipped = plan_tasks([("x.yaml", scenario)], ["dra_mppi", "vanilla_mppi"], 3, out, 10,
                                           "planner.yaml", skip_existing=True)
    assert skipped == 1 and expected2 == expected
    assert [t["bag_path"] for t in tasks] == expected[1:]


def test_shape_checks_and_runner_agreement(tmp_path):
    scores = [score(count=8, max_cp=0.01)] * 3 + [score(planner="vanilla_mppi", outcome="collision")] * 3
    lines = shape_checks(summarize(scores), 10.0)
    assert lines[0].startswith("- unimodal, 8 pedestrians: DRA-MPPI SR 100 %") and "PASS" in lines[0]
    assert "+100 points" in lines[1] and lines[1].endswith("PASS")
    lines = shape_checks(summarize([score(max_cp=0.2, outcome="collision")]), 10.0)
    assert lines[0].count("MISS") == 2

    out = str(tmp_path)
    run = score(outcome="collision", collision_pedestrian=4)
    run.scenario, run.file = "c8", os.path.join(out, "c8", "r.bag")
    os.makedirs(os.path.join(out, "c8"))
    with open(os.path.join(out, "c8", "outcomes.jsonl"), "w") as stream:
        stream.write(json.dumps({"bag_path": run.file, "outcome": "success", "goal_time": 19.0,
                                 "first_collision_id": None, "planner": "dra_mppi", "index": 0}) + "\n")
    compared, mismatches = runner_agreement([run], out)
    assert compared == 1 and "outcome success vs collision" in mismatches[0]


def test_report_written_with_tables_figures_and_provenance(tmp_path):
    scores = [score(duration=19 + 0.1 * i) for i in range(4)] + [score(planner="vanilla_mppi")]
    results = tmp_path / "RESULTS.md"
    plots = tmp_path / "docs" / "results"
    settings = dict(date="2026-01-01T00:00:00", commit="abc123 (subject)", machine="CPU X, 2 cores", runs=5,
                    seed=0, jobs=2, executed=5, skipped=0, run_seconds=125.0, score_seconds=3.0,
                    command="run_paper_experiments --runs 5", out=str(tmp_path / "bags"), clear_margin=10.0)
    written = write_report(str(results), str(plots), scores, summarize(scores), SCORING_SCHEMA.defaults(),
                           settings)
    text = results.read_text()
    for needle in ("Commit: abc123", "Machine: CPU X, 2 cores", "Date: 2026-01-01", "runs 2 min",
                   "## Table I", "![task duration unimodal](docs/results/task_duration_unimodal.png)",
                   "DRA-MPPI (paper) | 19.71 (0.26)", "## Expected shape"):
        assert needle in text, needle
    assert os.path.isfile(str(plots / "summary.csv")) and str(results) in written
    assert "## Analysis" not in text  # none written yet

    (plots / "analysis.md").write_text("Vanilla collides because it grazes the mean predictions.\n")
    write_report(str(results), str(plots), scores, summarize(scores), SCORING_SCHEMA.defaults(), settings)
    text = results.read_text()
    assert "## Analysis\n\nVanilla collides because it grazes the mean predictions.\n" in text
    assert text.index("## Analysis") < text.index("## Runner and scorer agree")


def test_quick_mode_is_twenty_runs_per_cell_and_keeps_the_committed_report():
    from dra_mppi_ros.experiments.campaign import build_parser, campaign_config

    full = campaign_config(build_parser().parse_args([]))
    quick = campaign_config(build_parser().parse_args(["--quick"]))
    assert (full["runs"], quick["runs"]) == (100, 20)
    assert full["results"] == "RESULTS.md" and quick["results"] != full["results"]
    assert quick["out"] != full["out"] and quick["plots"] != full["plots"]
    assert quick["planners"] == full["planners"] and quick["seed"] == full["seed"] == 20000
    assert campaign_config(build_parser().parse_args(["--quick", "--runs", "5"]))["runs"] == 5


def test_quick_runs_of_two_campaigns_stay_apart():
    from dra_mppi_ros.experiments.campaign import build_parser, campaign_config

    paper = campaign_config(build_parser().parse_args(["--quick"]))
    stress = campaign_config(build_parser().parse_args(["--quick", "--config", "config/experiments_stress.yaml"]))
    assert paper["results"] != stress["results"] and paper["out"] != stress["out"]
