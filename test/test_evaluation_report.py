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
    Part,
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
    parts = [Part("paper", [("x.yaml", scenario)], ["dra_mppi", "vanilla_mppi"], 3)]
    tasks, expected, skipped = plan_tasks(parts, out, 10, "planner.yaml", skip_existing=True)
    assert skipped == 0 and len(tasks) == len(expected) == 6
    assert [(t["index"], t["planner"], t["seed"]) for t in tasks[:3]] == [(0, "dra_mppi", 10),
                                                                         (0, "vanilla_mppi", 10),
                                                                         (1, "dra_mppi", 11)]
    write_run_bag(expected[0], scenario, small_run())  # a finished run
    write_run_bag(expected[3], scenario, small_run())  # an interrupted run: truncated, must be rerun
    data = open(expected[3], "rb").read()
    open(expected[3], "wb").write(data[: len(data) // 2])
    assert bag_is_complete(expected[0]) and not bag_is_complete(expected[3])
    tasks, expected2, skipped = plan_tasks(parts, out, 10, "planner.yaml", skip_existing=True)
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
    assert (full["runs"], full["stress_runs"], quick["runs"], quick["stress_runs"]) == (100, 100, 20, 20)
    assert full["results"] == "RESULTS.md" and quick["results"] != full["results"]
    assert quick["out"] != full["out"] and quick["plots"] != full["plots"]
    assert quick["planners"] == full["planners"] and quick["seed"] == full["seed"] == 20000
    assert quick["stress_scenarios"] == full["stress_scenarios"] and len(full["stress_scenarios"]) == 10
    assert campaign_config(build_parser().parse_args(["--quick", "--runs", "5"]))["runs"] == 5


def test_quick_runs_of_two_configs_stay_apart(tmp_path):
    from dra_mppi_ros.experiments.campaign import build_parser, campaign_config

    other = tmp_path / "experiments_other.yaml"
    other.write_text("runs: 3\n")
    paper = campaign_config(build_parser().parse_args(["--quick"]))
    mine = campaign_config(build_parser().parse_args(["--quick", "--config", str(other)]))
    assert paper["results"] != mine["results"] and paper["out"] != mine["out"]


# ---- one campaign: the paper's part, the stress part, the free runs, the targets ----------------------------

STRESS_NAMES = ["stress_headon_12", "stress_dense_16", "stress_dense_20", "stress_fast_12", "stress_oblivious_12",
                "stress_narrow_8", "stress_multimodal_12", "open_circle_crossing_5", "open_circle_crossing_15",
                "open_parallel_traffic_10"]
PAPER_NAMES = ["corridor_4_unimodal", "corridor_8_unimodal", "corridor_12_unimodal", "corridor_8_multimodal"]


def parse(*argv):
    from dra_mppi_ros.experiments.campaign import build_parser, campaign_config

    return campaign_config(build_parser().parse_args(list(argv)))


def stem(path):
    return os.path.splitext(os.path.basename(path))[0]


def test_the_schema_defaults_hold_both_parts_and_the_free_runs():
    from dra_mppi_ros.experiments.campaign import EXPERIMENTS_SCHEMA, load_experiments_config

    defaults = EXPERIMENTS_SCHEMA.defaults()
    assert [stem(s) for s in defaults["scenarios"]] == PAPER_NAMES
    assert defaults["planners"] == ["dra_mppi", "vanilla_mppi", "sh_mpc", "frenet"] and defaults["runs"] == 100
    assert [stem(s) for s in defaults["stress_scenarios"]] == STRESS_NAMES
    assert defaults["stress_planners"] == ["dra_mppi", "vanilla_mppi"] and defaults["stress_runs"] == 100
    assert defaults["free_runs"] is True
    assert set(defaults["seconds_per_run"]) >= set(defaults["planners"])
    assert load_experiments_config(os.path.join(REPO, "config", "experiments.yaml")) == defaults
    assert not os.path.exists(os.path.join(REPO, "config", "experiments_stress.yaml"))  # one campaign, one file


def test_cli_flags_restrict_both_parts():
    config = parse("--runs", "3", "--planners", "dra_mppi")
    assert (config["runs"], config["stress_runs"]) == (3, 3)
    assert config["planners"] == config["stress_planners"] == ["dra_mppi"]
    config = parse("--scenarios", "corridor_4_unimodal,config/scenarios/open_circle_crossing_5.yaml")
    assert config["scenarios"] == ["corridor_4_unimodal"]
    assert config["stress_scenarios"] == ["config/scenarios/open_circle_crossing_5.yaml"]
    assert parse("--no-stress")["stress_scenarios"] == [] and len(parse("--no-stress")["scenarios"]) == 4
    assert parse("--stress-only")["scenarios"] == [] and len(parse("--stress-only")["stress_scenarios"]) == 10
    assert parse("--no-free-runs")["free_runs"] is False
    with pytest.raises(ConfigError, match="no scenario x planner"):
        parse("--scenarios", "corridor_4_unimodal", "--stress-only")
    with pytest.raises(SystemExit):
        parse("--no-stress", "--stress-only")


def corridor(name, count=2):
    return Scenario.from_dict({
        "name": name, "timeout": 20.0,
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [10.05, 0.0], "goal_tolerance": 0.5},
        "pedestrians": {"count": count},
    })


def test_without_pedestrians_is_the_free_run_of_a_scenario_file():
    from dra_mppi_ros.configuration import config_path
    from dra_mppi_ros.simulation.checks import load_scenario

    for name in ("corridor_12_unimodal", "open_circle_crossing_15", "stress_multimodal_12"):
        scenario = load_scenario(config_path(os.path.join("scenarios", name + ".yaml")))
        free = load_scenario(scenario.without_pedestrians())  # the simulator's checks accept 0 pedestrians
        assert free.name == name + "_free" and free.pedestrians.count == 0
        assert scenario.pedestrians.count > 0 and scenario.name == name  # the original is untouched
        assert free.data["robot"] == scenario.data["robot"] and free.data["corridor"] == scenario.data["corridor"]
        assert free.data["planner_overrides"] == scenario.data["planner_overrides"]


def test_campaign_tasks_interleave_both_parts_and_the_free_runs(tmp_path):
    from dra_mppi_ros.experiments.campaign import campaign_parts, campaign_tasks

    config = dict(parse(), runs=3, stress_runs=2, planners=["dra_mppi", "vanilla_mppi"],
                  stress_planners=["dra_mppi"])
    paper, stress = [("a.yaml", corridor("pa"))], [("b.yaml", corridor("sa")), ("c.yaml", corridor("sb"))]
    parts = campaign_parts(config, paper, stress)
    assert [(p.name, p.runs, len(p.scenarios), list(p.planners)) for p in parts] == [
        ("free", 1, 3, ["dra_mppi"]), ("paper", 3, 1, ["dra_mppi", "vanilla_mppi"]), ("stress", 2, 2, ["dra_mppi"])]
    out = str(tmp_path / "bags")
    tasks = campaign_tasks(parts, out, 10, "planner.yaml")
    cells = [(t["scenario"]["name"], t["planner"], t["index"], t["seed"]) for t in tasks]
    assert cells == [
        ("pa_free", "dra_mppi", 0, 10), ("sa_free", "dra_mppi", 0, 10), ("sb_free", "dra_mppi", 0, 10),
        ("pa", "dra_mppi", 0, 10), ("pa", "vanilla_mppi", 0, 10), ("sa", "dra_mppi", 0, 10), ("sb", "dra_mppi", 0, 10),
        ("pa", "dra_mppi", 1, 11), ("pa", "vanilla_mppi", 1, 11), ("sa", "dra_mppi", 1, 11), ("sb", "dra_mppi", 1, 11),
        ("pa", "dra_mppi", 2, 12), ("pa", "vanilla_mppi", 2, 12),
    ]
    assert all(t["scenario"]["pedestrians"]["count"] == (0 if t["scenario"]["name"].endswith("_free") else 2)
               for t in tasks)
    assert tasks[0]["bag_path"] == os.path.join(out, "pa_free", "pa_free_dra_mppi_000.bag")
    assert len({t["bag_path"] for t in tasks}) == len(tasks)

    tasks, expected, skipped = plan_tasks(parts, out, 10, "planner.yaml", skip_existing=False)
    assert len(tasks) == len(expected) == 13 and skipped == 0

    assert [p.name for p in campaign_parts(dict(config, free_runs=False), paper, stress)] == ["paper", "stress"]
    no_dra = dict(config, planners=["vanilla_mppi"], stress_planners=["vanilla_mppi"])
    assert [p.name for p in campaign_parts(no_dra, paper, stress)] == ["paper", "stress"]  # no free runs
    only_stress_dra = dict(config, planners=["vanilla_mppi"])  # free runs of the parts that run DRA-MPPI
    free = campaign_parts(only_stress_dra, paper, stress)[0]
    assert [s.name for _, s in free.scenarios] == ["sa_free", "sb_free"]
    assert [p.name for p in campaign_parts(config, paper, [])] == ["free", "paper"]


def test_the_estimate_counts_each_planners_time_over_both_parts(monkeypatch):
    from dra_mppi_ros.experiments import campaign as campaign_module
    from dra_mppi_ros.experiments.campaign import campaign_parts, campaign_tasks, estimate_seconds, parts_text

    config = dict(parse(), runs=2, stress_runs=3, planners=["dra_mppi", "sh_mpc"], stress_planners=["dra_mppi"],
                  seconds_per_run={"dra_mppi": 2.0, "sh_mpc": 6.0}, seconds_per_score=1.0)
    parts = campaign_parts(config, [("a.yaml", corridor("pa"))], [("b.yaml", corridor("sa"))])
    tasks = campaign_tasks(parts, "bags", 0, "planner.yaml")
    # 2 free runs x 2 s + paper 2 x (2 + 6) s + stress 3 x 2 s = 26 s of runs, 9 bags to score; 2 processes
    assert len(tasks) == 9 and estimate_seconds(config, tasks, len(tasks), 2) == (13.0, 4.5)
    # sh_mpc not listed: the largest listed, 2 s, for its 2 runs
    assert estimate_seconds(dict(config, seconds_per_run={"dra_mppi": 2.0}), tasks, 0, 1) == (18.0, 0.0)
    assert parts_text(parts) == ("2 free runs + paper: 1 scenarios x 2 planners x 2 + "
                                 "stress: 1 scenarios x 1 planners x 3")
    assert parts_text(parts[1:2]) == "1 scenarios x 2 planners x 2"  # one part: as before
    monkeypatch.setattr(campaign_module, "load_experiments_config", lambda path: dict(
        campaign_module.EXPERIMENTS_SCHEMA.defaults(), seconds_per_run={"dra_mppi": "fast"}))
    with pytest.raises(ConfigError, match="seconds_per_run.dra_mppi"):
        parse()


def cell(scenario, planner, runs, successes=None, duration=20.0, spread=0.0, pedestrians=12, model="unimodal",
         coverage95=0.94, timeouts=0):
    """``runs`` synthetic scores of one cell: ``successes`` successes (default all), ``timeouts`` of the others
    time out, the rest collide; durations ``duration`` +- ``spread``; coverage of the 95 % region ``coverage95``
    (one value, or four: steps 1, 5, 10, 20) over 50 pairs per run and step."""
    successes = runs if successes is None else successes
    values = coverage95 if isinstance(coverage95, (list, tuple)) else [coverage95] * 4
    rows = []
    for i in range(runs):
        outcome = "success" if i < successes else ("timeout" if i < successes + timeouts else "collision")
        extra = {"coverage_n_s%d" % k: 50 for k in (1, 5, 10, 20)}
        extra.update({"coverage_95_s%d" % k: v for k, v in zip((1, 5, 10, 20), values)})
        run = score(planner=planner, count=pedestrians, model=model, outcome=outcome,
                    duration=duration + (spread if i % 2 else -spread), **extra)
        run.scenario, run.file = scenario, "%s/%s_%s_%03d.bag" % (scenario, scenario, planner, i)
        rows.append(run)
    return rows


def campaign_settings(tmp_path, runs=100):
    return dict(date="2026-01-01T00:00:00", commit="abc123 (subject)", machine="CPU X, 2 cores", runs=runs,
                seed=20000, jobs=2, executed=10, skipped=0, run_seconds=3600.0, score_seconds=600.0,
                total_seconds=4300.0, command="run_paper_experiments", out=str(tmp_path / "bags"), clear_margin=10.0,
                parts=[dict(name="free", scenarios=PAPER_NAMES + STRESS_NAMES, planners=["dra_mppi"], runs=1),
                       dict(name="paper", scenarios=PAPER_NAMES, planners=["dra_mppi", "vanilla_mppi"], runs=runs),
                       dict(name="stress", scenarios=STRESS_NAMES, planners=["dra_mppi", "vanilla_mppi"],
                            runs=runs)])


def section(text, title):
    start = text.index("## %s\n" % title)
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def table_row(text, *cells):
    """The lines of ``text`` that start with the table cells ``cells``."""
    prefix = "| " + " | ".join(cells) + " |"
    return [line for line in text.splitlines() if line.startswith(prefix)]


@pytest.fixture
def campaign_report(tmp_path):
    """A report of both parts: every scenario has DRA-MPPI and Vanilla MPPI cells and a free run; the targets
    pass except where noted."""
    counts = {"corridor_4_unimodal": 4, "corridor_8_unimodal": 8, "corridor_12_unimodal": 12,
              "corridor_8_multimodal": 8, "stress_dense_16": 16, "stress_dense_20": 20, "stress_narrow_8": 8,
              "open_circle_crossing_5": 5, "open_circle_crossing_15": 15, "open_parallel_traffic_10": 10}
    special = {  # the misses
        "corridor_8_unimodal": dict(successes=98),              # SR 98 < 99 (paper)
        "corridor_12_unimodal": dict(duration=21.0, spread=2.0),  # 21 / 18 = 1.17 > 1.10, std 2 > 1.5
        "stress_dense_20": dict(coverage95=[0.95, 0.93, 0.91, 0.85]),  # step 20 below 90 %
        "open_circle_crossing_15": dict(successes=98, timeouts=2, duration=19.0),  # 2 % timeouts, 1.46 x: PASS
    }
    scores = []
    for name in PAPER_NAMES + STRESS_NAMES:
        model = "multimodal" if "multimodal" in name else "unimodal"
        pedestrians = counts.get(name, 12)
        options = dict(dict(duration=19.0, spread=0.5), **special.get(name, {}))
        scores += cell(name, "dra_mppi", 100, pedestrians=pedestrians, model=model, **options)
        vanilla_successes = 99 if name == "stress_headon_12" else 80  # head-on: Fisher p not below 0.01
        scores += cell(name, "vanilla_mppi", 100, vanilla_successes, duration=18.5, pedestrians=pedestrians,
                       model=model)
        if name != "stress_fast_12":  # no free run there: NO DATA
            free = 18.0 if name.startswith("corridor") else (13.0 if name.startswith("open") else 16.5)
            scores += cell(name + "_free", "dra_mppi", 1, duration=free, pedestrians=0, model=model,
                           coverage95=float("nan"))
    scores[0].max_cp = 0.01
    results, plots = tmp_path / "RESULTS.md", tmp_path / "plots"
    write_report(str(results), str(plots), scores, summarize(scores, ["dra_mppi", "vanilla_mppi"]),
                 SCORING_SCHEMA.defaults(), campaign_settings(tmp_path))
    return results.read_text()


def test_the_report_has_the_papers_tables_for_the_paper_and_every_table_for_both_parts(campaign_report):
    text = campaign_report
    assert text.startswith("# Results: the paper's comparison to baselines (Tables I and II), the stress suite")
    assert "the paper's part 100 per scenario x planner (4 scenarios x 2 planners" in text
    assert "the stress part 100 per scenario x planner (10 scenarios x 2 planners" in text
    assert "Vanilla MPPI); 14 free runs (DRA-MPPI, no pedestrians); base seed 20000" in text
    assert "Wall time: runs 60 min, scoring 10 min; 72 min in all" in text
    table_one = section(text, "Table I: uni-modal pedestrian predictions (Gaussian noise)")
    rows = [line for line in table_one.splitlines() if "DRA-MPPI" in line]
    assert len(rows) == 3, rows
    assert "| 16 |" not in table_one and "| 20 |" not in table_one  # the stress cells are not in Table I
    statistics, calibration = section(text, "Statistics"), section(text, "Forecast calibration")
    details = section(text, "Details")
    for name in PAPER_NAMES + STRESS_NAMES:
        for planner in ("DRA-MPPI", "Vanilla MPPI"):
            assert len(table_row(statistics, name, planner)) == 1, (name, planner)
            assert len(table_row(calibration, name, planner)) == 1, (name, planner)
            assert len(table_row(details, name)) == 2, name
    assert "_free" not in statistics and "_free" not in calibration and "_free" not in details
    assert "| Frenét" not in text and "stress" not in section(text, "Expected shape")


def test_the_free_runs_table(campaign_report):
    free = section(campaign_report, "Free runs")
    assert table_row(free, "corridor_4_unimodal", "corridor_4_unimodal_free", "DRA-MPPI", "1", "success", "18.00 (-)")
    assert table_row(free, "open_circle_crossing_5", "open_circle_crossing_5_free", "DRA-MPPI", "1", "success",
                     "13.00 (-)")
    assert table_row(free, "stress_fast_12", "-", "-", "0", "missing")


def test_the_targets_section_passes_and_misses(campaign_report):
    targets = section(campaign_report, "Targets")
    assert "The targets are stated for" not in targets  # 100 runs per cell

    def result(name, target_start):
        rows = [line for line in targets.splitlines() if line.startswith("| %s |" % name)
                and ("| %s" % target_start) in line]
        assert len(rows) == 1, (name, target_start, rows)
        return rows[0].rstrip(" |").rsplit("| ", 1)[1]

    assert result("corridor_4_unimodal", "SR >= 99 %") == "PASS"
    assert result("corridor_8_unimodal", "SR >= 99 %") == "MISS"
    assert "98 % [" in table_row(targets, "corridor_8_unimodal", "the paper's scenarios", "100", "SR >= 99 %")[0]
    assert result("corridor_4_unimodal", "mean task duration <= 1.10 x free run") == "PASS"
    assert result("corridor_12_unimodal", "mean task duration <= 1.10 x free run") == "MISS"
    assert "21.00 s / 18.00 s = 1.167 x" in targets
    assert result("corridor_4_unimodal", "task duration std <= 1.5 s") == "PASS"
    assert result("corridor_12_unimodal", "task duration std <= 1.5 s") == "MISS"
    assert result("stress_dense_16", "SR >= 98 %") == "PASS"
    assert result("stress_dense_16", "mean task duration <= 1.20 x free run") == "PASS"  # 19 / 16.5 = 1.15
    assert result("stress_fast_12", "mean task duration <= 1.20 x free run") == "NO DATA"  # no free run
    assert "mean 19.00 s; no free run |" in targets
    assert result("stress_dense_20", "95 % region coverage") == "MISS"
    assert "85.0-95.0 % (95.0 / 93.0 / 91.0 / 85.0)" in targets
    assert result("stress_dense_16", "95 % region coverage") == "PASS"
    assert result("open_circle_crossing_15", "SR >= 98 %") == "PASS"
    assert result("open_circle_crossing_15", "timeouts <= 1 %") == "MISS"
    assert result("open_circle_crossing_5", "timeouts <= 1 %") == "PASS"
    assert result("open_circle_crossing_15", "mean task duration <= 1.50 x free run") == "PASS"
    assert result("stress_headon_12", "SR > Vanilla MPPI, Fisher p < 0.01") == "MISS"  # 100 vs 99 %
    assert result("stress_dense_20", "SR > Vanilla MPPI, Fisher p < 0.01") == "PASS"  # 100 vs 80 %
    assert result("corridor_12_unimodal", "SR > Vanilla MPPI, Fisher p < 0.01") == "PASS"
    assert not [line for line in targets.splitlines() if line.startswith("| corridor_8_unimodal |")
                and "Fisher" in line]  # fewer than 12 pedestrians: no Fisher target
    assert not [line for line in targets.splitlines() if line.startswith("| stress_dense_16 |")
                and "timeouts" in line]  # timeouts: open space only
    tally = targets.split("\n\n")[2]
    assert tally.startswith("%d targets: " % len([line for line in targets.splitlines()
                                                   if line.startswith("| ") and line.endswith((
                                                       "| PASS |", "| MISS |", "| NO DATA |"))]))
    assert "6 MISS, 1 NO DATA" in tally


def test_every_stress_scenario_of_the_schema_is_in_the_report(tmp_path):
    """The stress scenarios come from the schema's defaults: one the report dropped (or a default dropped from
    the schema) fails here."""
    from dra_mppi_ros.experiments.campaign import EXPERIMENTS_SCHEMA

    names = [stem(s) for s in EXPERIMENTS_SCHEMA.defaults()["stress_scenarios"]]
    assert names == STRESS_NAMES
    scores = [s for name in names for s in cell(name, "dra_mppi", 3)]
    settings = campaign_settings(tmp_path, runs=3)
    settings["parts"] = [dict(name="stress", scenarios=names, planners=["dra_mppi"], runs=3)]
    write_report(str(tmp_path / "R.md"), str(tmp_path / "plots"), scores, summarize(scores), SCORING_SCHEMA.defaults(),
                 settings)
    text = (tmp_path / "R.md").read_text()
    for name in names:
        for title in ("Statistics", "Forecast calibration", "Details", "Targets"):
            assert table_row(section(text, title), name), (name, title)
    targets = section(text, "Targets")
    assert "cells here have 3: PASS and MISS are indicative only" in targets
    assert "No free runs in this campaign" in section(text, "Free runs")


def test_a_scenario_without_runs_still_has_its_targets_as_no_data():
    from dra_mppi_ros.evaluation.targets import NO_DATA, target_rows

    rows = target_rows([("stress_dense_20", True)], [], {})
    assert rows and all(r.result == NO_DATA for r in rows)
    assert any("Fisher" in r.target for r in rows) is False  # pedestrians unknown without runs


def test_a_campaign_that_would_fill_the_disk_stops_before_the_first_run(tmp_path, monkeypatch, capsys):
    """The bags of the runs to make (megabytes_per_bag each) must fit the bag folder's file system: else one
    clear line and status 2 before any run; --ignore-disk-space runs anyway."""
    import collections

    from dra_mppi_ros import output_paths
    from dra_mppi_ros.experiments import campaign as campaign_module

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(output_paths.shutil, "disk_usage", lambda path: usage(10 ** 12, 10 ** 12 - 20 * 10 ** 6,
                                                                               20 * 10 ** 6))
    started = []

    class Reached(Exception):
        pass

    def run_tasks(tasks, *args, **kwargs):
        started.append(len(tasks))
        raise Reached()

    monkeypatch.setattr(campaign_module, "run_tasks", run_tasks)
    argv = ["--runs", "3", "--scenarios", "corridor_4_unimodal", "--planners", "dra_mppi,vanilla_mppi",
            "--no-free-runs", "--out", str(tmp_path / "bags" / "new"), "--results", str(tmp_path / "R.md"),
            "--plots", str(tmp_path / "plots"), "--no-progress", "--jobs", "1"]
    assert campaign_module.main(argv) == 2  # 6 runs x 4.5 MB = 27 MB > 20 MB free
    err = capsys.readouterr().err.strip().splitlines()
    assert not started and len(err) == 1, err  # one line, before the estimate
    assert err[0].startswith("run_paper_experiments: error: --out %s: 6 runs' bags (4.5 MB each, megabytes_per_bag) "
                             "need about 27 MB" % (tmp_path / "bags" / "new"))
    assert "20 MB free" in err[0] and "--ignore-disk-space" in err[0]
    with pytest.raises(Reached):
        campaign_module.main(argv + ["--ignore-disk-space"])
    assert started == [6]
    with pytest.raises(Reached):  # 2 runs fit
        campaign_module.main([a if a != "3" else "1" for a in argv])
    assert started == [6, 2]
