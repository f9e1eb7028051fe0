"""Bags the scorer must refuse (clock reset mid-bag, unstamped messages, unfinished recordings), error rows
that keep the markdown intact, and output paths checked before any scoring."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dra_mppi_ros.evaluation import SCORING_SCHEMA, find_bags, score_bag, score_bags, summarize
from dra_mppi_ros.evaluation.errors import TimeResetError
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
from dra_mppi_ros.evaluation.tables import markdown_report
from dra_mppi_ros.experiments import score_bags as cli
from dra_mppi_ros.recording import RunRecorder
from dra_mppi_ros.task import Scenario

CONFIG = SCORING_SCHEMA.defaults()
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T0 = 100.0


def scenario() -> Scenario:
    return Scenario.from_dict({
        "name": "bad_bag_corridor", "timeout": 20.0,
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [10.05, 0.0], "goal_tolerance": 0.5},
        "pedestrians": {"count": 1, "model": "unimodal"},
    }).with_run(planner="dra_mppi", seed=1, index=0)


def run(stamps: np.ndarray) -> SyntheticRun:
    """A robot at 2 m/s past a pedestrian standing 2 m to the side; ``stamps`` are the header stamps."""
    t = T0 + np.arange(stamps.shape[0]) / 20.0
    positions, velocities = linear_pedestrians(t, [3], [[5.0, 2.0]], [[0.0, 0.0]])
    return SyntheticRun(np.asarray(stamps, dtype=float), straight_robot(t, 2.0), np.array([3]), positions,
                        velocities)


def clean_stamps(n: int = 121) -> np.ndarray:
    return T0 + np.arange(n) / 20.0


def reset_stamps(n: int = 121, at: int = 60, back: float = 2.5) -> np.ndarray:
    """The run's clock jumps back by ``back`` s at sample ``at`` (e.g. the simulator restarted)."""
    stamps = clean_stamps(n)
    stamps[at:] -= back
    return stamps


@pytest.mark.parametrize("receive", ["reset_too", "monotonic"])
def test_time_reset_is_an_error_row_kept_out_of_the_tables(tmp_path, receive):
    """Header stamps that go back mid-bag: whether the bag's receive times jumped back with them (``rosbag record``
    on the simulated clock) or not (wall-clock receive times), the bag is a ``time_reset`` error row."""
    stamps = reset_stamps()
    receive_times = None if receive == "reset_too" else 1.7e9 + clean_stamps()
    bad = write_run_bag(str(tmp_path / "reset.bag"), scenario(), run(stamps), receive_times=receive_times)
    good = write_run_bag(str(tmp_path / "good.bag"), scenario(), run(clean_stamps()))
    scores = [score_bag(good, CONFIG), score_bag(bad, CONFIG)]
    assert scores[0].outcome == "success", scores[0].error
    reset = scores[1]
    assert reset.failed and reset.error_kind == "time_reset", (reset.outcome, reset.error)
    assert reset.error.startswith(bad + ": ") and "go back" in reset.error
    assert "102.950 s to 100.500 s" in reset.error  # sample 59 at T0 + 2.95, sample 60 at T0 + 3.0 - 2.5
    summaries = summarize(scores)
    assert len(summaries) == 1 and summaries[0].runs == 1 and summaries[0].max_cp.n == 1


def test_all_zero_stamps_are_an_unstamped_error_row(tmp_path):
    path = write_run_bag(str(tmp_path / "zero.bag"), scenario(), run(np.zeros(121)),
                         receive_times=1.7e9 + clean_stamps())
    score = score_bag(path, CONFIG)
    assert score.failed and score.error_kind == "unstamped", (score.outcome, score.error)
    assert "/odom" in score.error and "all 121 header stamps are zero" in score.error
    assert summarize([score]) == []
    # headless runs start at t = 0: one zero stamp is a time, not a missing stamp
    path = write_run_bag(str(tmp_path / "zero_start.bag"), scenario(), run(clean_stamps() - T0))
    assert score_bag(path, CONFIG).outcome == "success"


def test_unfinished_recordings_in_a_directory_are_error_rows(tmp_path, capsys):
    folder = tmp_path / "bags"
    folder.mkdir()
    good = write_run_bag(str(folder / "a_good.bag"), scenario(), run(clean_stamps()))
    recorder = RunRecorder(str(folder / "b_running.bag"))  # a recording under way: never closed here
    recorder.scenario(0.0, scenario().to_yaml())
    active = str(folder / "b_running.bag.active")
    assert os.path.isfile(active) and not os.path.exists(str(folder / "b_running.bag"))
    assert find_bags([str(folder)]) == [good, active]

    status = cli.main([str(folder), "--json", "--jobs", "1", "--no-progress"])
    captured = capsys.readouterr()
    rows = [json.loads(line) for line in captured.out.splitlines()]
    assert status == 1
    assert [os.path.basename(r["file"]) for r in rows] == ["a_good.bag", "b_running.bag.active"]
    assert rows[0]["outcome"] == "success"
    assert rows[1]["outcome"] == "error" and rows[1]["error_kind"] == "unfinished"
    assert "unfinished recording" in rows[1]["error"] and active in captured.err
    recorder.close()
    assert os.path.isfile(str(folder / "b_running.bag")) and not os.path.exists(active)


def test_multi_line_error_messages_keep_the_markdown_table_intact(tmp_path):
    good = write_run_bag(str(tmp_path / "good.bag"), scenario(), run(clean_stamps()))
    broken = write_run_bag(str(tmp_path / "yaml.bag"), scenario(), run(clean_stamps()),
                           scenario_text="robot: [unclosed\n")
    piped = write_run_bag(str(tmp_path / "pipe.bag"), scenario(), run(clean_stamps()),
                          scenario_text=scenario().to_yaml() + "ro|bot: {}\n")  # a misspelt key, with a '|'
    scores = score_bags([good, broken, piped], CONFIG, jobs=1, progress=False)
    errors = [s for s in scores if s.failed]
    assert len(errors) == 2 and "\n" in errors[0].error  # a YAML error spans several lines
    assert "ro|bot" in errors[1].error
    text = markdown_report(summarize(scores), errors)
    section = text[text.index("Bags that could not be scored"):].strip().splitlines()[2:]
    assert len(section) == 2 + len(errors)  # header, separator, one line per error row
    assert section[1] == "|---|---|---|"
    for line in section[:1] + section[2:]:
        assert line.startswith("| ") and line.endswith(" |"), line
        cells = line.replace("\\|", "").split(" | ")
        assert len(cells) == 3, line  # File, Kind, Problem: a '|' in a message does not add a column
    assert "<br>" in section[2] and section[2].startswith("| %s | invalid_scenario |" % broken)
    assert "ro\\|bot" in section[3]


def output_cases(tmp_path):
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("x")
    a_dir = tmp_path / "a_dir"
    a_dir.mkdir()
    return {
        "csv-under-a-file": (["--csv", str(a_file / "runs.csv")], "--csv"),
        "markdown-is-a-directory": (["--markdown", str(a_dir)], "--markdown"),
        "summary-in-missing-directory": (["--summary-csv", str(tmp_path / "missing" / "s.csv")], "--summary-csv"),
        "plots-is-a-file": (["--plots", str(a_file)], "--plots"),
        "plots-under-a-file": (["--plots", str(a_file / "plots")], "--plots"),
    }


@pytest.mark.parametrize("case", ["csv-under-a-file", "markdown-is-a-directory", "summary-in-missing-directory",
                                  "plots-is-a-file", "plots-under-a-file"])
def test_unwritable_output_paths_exit_2_before_scoring(tmp_path, monkeypatch, capsys, case):
    good = write_run_bag(str(tmp_path / "good.bag"), scenario(), run(clean_stamps()))
    extra, option = output_cases(tmp_path)[case]
    scored = []
    monkeypatch.setattr(cli, "score_bags", lambda *a, **k: scored.append(a) or [])
    status = cli.main([good, "--no-progress"] + extra)
    err = capsys.readouterr().err
    assert status == 2
    assert not scored  # checked before any work
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("score_bags: %s " % option), err
    assert "Traceback" not in err


def test_unwritable_output_path_from_the_script(tmp_path):
    good = write_run_bag(str(tmp_path / "good.bag"), scenario(), run(clean_stamps()))
    blocker = tmp_path / "a_file.txt"
    blocker.write_text("x")
    result = subprocess.run([sys.executable, os.path.join(REPO, "scripts", "score_bags"), good, "--no-progress",
                             "--csv", str(blocker / "runs.csv")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [result.stderr.strip()] and "--csv" in result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


def test_planner_status_may_step_back_by_the_odometry_age_but_not_by_a_clock_reset():
    """A brake's status is stamped with the node's clock, the next plan's with its (older) odometry: a small step
    back on /planner/status is the message contract, a larger one (or any on /odom) is a reset."""
    from dra_mppi_ros.evaluation.bag_reader import STATUS_STAMP_SLACK, _check_clock

    brake_then_plan = np.array([1.054, 1.204, 1.2, 1.4, 1.6])  # recorded order of a real replay
    _check_clock("x.bag", "/planner/status", brake_then_plan, None, STATUS_STAMP_SLACK)
    with pytest.raises(TimeResetError, match="from 1.204 s to 1.200 s at message 3 of 5"):
        _check_clock("x.bag", "/odom", brake_then_plan, None)
    reset = np.array([10.0, 10.2, 10.4, 10.4 - STATUS_STAMP_SLACK - 0.05, 10.6])
    with pytest.raises(TimeResetError, match="from 10.400 s to 9.350 s at message 4 of 5"):
        _check_clock("x.bag", "/planner/status", reset, None, STATUS_STAMP_SLACK)
    # the slack is measured from the latest stamp, so creeping back in small steps is still a reset
    creeping = np.array([5.0, 4.6, 4.2, 3.8])
    with pytest.raises(TimeResetError, match="from 5.000 s to 3.800 s at message 4 of 4"):
        _check_clock("x.bag", "/planner/status", creeping, None, STATUS_STAMP_SLACK)
