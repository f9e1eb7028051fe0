"""Robot bags (no /scenario, no ground truth) through the scorer: every metric on a bag of known geometry,
written without ROS by the synthetic writer, and the CLI's outputs and error rows."""

from __future__ import annotations

import copy
import csv
import json
import math

import numpy as np
import pytest
from scipy.stats import ncx2

from dra_mppi_ros.evaluation import SCORING_SCHEMA, score_bag
from dra_mppi_ros.evaluation.robot import RobotScore, normalise_reason
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, reference_path_message, write_run_bag
from dra_mppi_ros.experiments import score_bags as cli
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import MixturePrediction

CONFIG = SCORING_SCHEMA.defaults()
T0 = 200.0
RATE = 20.0
ROBOT_TOPICS = ("/odom", "/cmd_vel", "/pedestrians/detections", "/pedestrians/tracked", "/pedestrians/predictions",
                "/planner/status", "/planner/plan")
SIGMA = 0.5  # forecast std (m), isotropic
NEAR_STEPS = (20, 21, 22)  # control steps whose forecast sits on the robot's position one step later
COMPUTE_MS = 10.0 + np.arange(60) % 7  # per control step


def x_of(t):
    """The robot accelerates from 0.5 m/s at 0.1 m/s^2 along +x: x = 0.5 t + 0.05 t^2, v = 0.5 + 0.1 t."""
    return 0.5 * t + 0.05 * t * t


PEDESTRIAN_X = x_of(7.0)  # 5.95: the robot passes pedestrian 4 (standing 0.8 m to the side) at t = 7.0 s


def run_and_predictions(duration: float = 10.0):
    rel = np.arange(int(round(duration * RATE)) + 1) / RATE
    stamps = T0 + rel
    robot = np.zeros((rel.shape[0], 5))
    robot[:, 0] = x_of(rel)
    robot[:, 3] = 0.5 + 0.1 * rel
    positions = np.broadcast_to([[PEDESTRIAN_X, 0.8]], (rel.shape[0], 1, 2)).copy()
    run = SyntheticRun(stamps, robot, np.array([4]), positions, np.zeros_like(positions))
    predictions = []
    for j in range(int(duration / 0.2)):
        future = x_of(0.2 * j + 0.2)
        offset = 0.0 if j in NEAR_STEPS else 3.0
        means = np.array([future, offset])[None, None, None, :] + np.zeros((1, 1, 20, 2))
        covariances = np.broadcast_to(SIGMA ** 2 * np.eye(2), (1, 1, 20, 2, 2)).copy()
        predictions.append(MixturePrediction([77], [0.3], means, covariances, np.ones((1, 1)), 0.2, T0 + 0.2 * j))
    return run, predictions


def status_fields(j: int) -> dict:
    if 10 <= j < 15:
        return {"status": "braking", "reason": "predictions stale (0.%d s old)" % (j - 4), "compute_time": 0.0}
    if j in (30, 31):
        return {"status": "error", "reason": "error: RuntimeError: boom", "compute_time": 0.0}
    return {"compute_time": COMPUTE_MS[j] * 1e-3}


def scenario() -> Scenario:
    """Only for the writer (frame, planner name, pedestrian radius): /scenario itself is not recorded."""
    return Scenario.from_dict({
        "name": "robot_lab", "timeout": 30.0, "pedestrians": {"count": 1, "radius": 0.3},
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [9.5, 0.0], "goal_tolerance": 0.5, "radius": 0.3},
    }).with_run(planner="dra_mppi")


def robot_bag(path: str, topics=ROBOT_TOPICS, goal: bool = True, **kwargs) -> str:
    run, predictions = run_and_predictions()
    extra = [reference_path_message(T0, [[0.0, 0.0], [9.5, 0.0]])] if goal else []
    return write_run_bag(path, scenario(), run, topics=topics, predictions=predictions, write_tracked=True,
                         status_fields=status_fields, extra=extra, **kwargs)


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return robot_bag(str(tmp_path_factory.mktemp("robot") / "lab_run.bag"))


def test_every_metric_of_a_robot_bag_of_known_geometry(bag):
    score = score_bag(bag, CONFIG, mode="auto")
    assert isinstance(score, RobotScore) and not score.failed, score.error
    assert (score.mode, score.planner, score.pedestrians_topic) == ("no /scenario", "dra_mppi", "/pedestrians/tracked")
    assert (score.robot_radius, score.pedestrian_radius, score.radius_source) == (0.3, 0.3, "config")

    rel = np.arange(201) / RATE
    x = x_of(rel)
    reached = np.flatnonzero(np.abs(x - 9.5) <= 0.5)[0]  # goal: the reference path's last point, within 0.5 m
    end = rel[reached]
    assert score.goal_source == "/reference_path" and (score.goal_x, score.goal_y) == (9.5, 0.0)
    assert score.reached_goal and score.duration == pytest.approx(end) and end == pytest.approx(9.35)
    assert score.recorded_duration == pytest.approx(10.0)

    # CP a posteriori: the control steps before the goal (stamp < end); on the robot's next position for three
    r = 0.6
    steps = [j for j in range(50) if 0.2 * j < end - 1e-9]
    expected = np.array([ncx2.cdf(r * r / SIGMA ** 2, 2, (0.0 if j in NEAR_STEPS else 3.0) ** 2 / SIGMA ** 2)
                         for j in steps])
    assert score.cp_steps == len(steps) == 47
    assert score.cp_max == pytest.approx(1.0 - math.exp(-r * r / (2 * SIGMA ** 2)), rel=1e-6)  # 0.5132
    assert score.cp_max_time == pytest.approx(0.2 * NEAR_STEPS[0])
    assert score.cp_mean == pytest.approx(np.mean(expected), rel=1e-6)
    assert score.cp_std == pytest.approx(np.std(expected), rel=1e-6)
    assert score.time_above_threshold == pytest.approx(3 * 0.2)
    assert (score.dropped_predictions, score.unsafe_prediction_steps) == (0, 0)

    # distances to the tracked pedestrian: closest (0.8 m) at t = 7 s
    inside = rel <= end + 1e-9
    centre = np.hypot(x[inside] - PEDESTRIAN_X, 0.8)
    assert score.min_center_distance == pytest.approx(0.8, abs=1e-9)
    assert score.min_distance_time == pytest.approx(7.0) and score.min_distance_pedestrian == 4
    assert score.min_clearance == pytest.approx(0.8 - 0.6, abs=1e-9)
    assert score.time_near_pedestrians == pytest.approx(np.count_nonzero(centre < 1.2) / RATE)
    assert score.time_near_pedestrians == pytest.approx(1.5)  # |x - 5.95| < 0.894 m at about 1.2 m/s
    assert score.pedestrians_seen == 1

    # speed 0.5 + 0.1 t up to the goal: time-weighted mean (exact for a linear ramp) and max
    assert score.speed_mean == pytest.approx(0.5 + 0.05 * end, rel=1e-9)
    assert score.speed_max == pytest.approx(0.5 + 0.1 * end)
    assert score.path_length == pytest.approx(x[reached], rel=1e-9)
    assert score.velocity == pytest.approx(x[reached] / end)

    # planner status: OK steps' compute time; braking (10-14) and error (30, 31) spans
    ok = [j for j in steps if not (10 <= j < 15 or j in (30, 31))]
    assert score.planner_steps == len(ok)
    assert score.compute_time_mean_ms == pytest.approx(np.mean(COMPUTE_MS[ok]))
    assert score.compute_time_p99_ms == pytest.approx(np.percentile(COMPUTE_MS[ok], 99))
    assert score.compute_time_max_ms == pytest.approx(16.0)
    assert (score.stop_spans, score.braking_steps, score.error_steps) == (2, 5, 2)
    assert score.stop_time == pytest.approx(5 * 0.2 + 2 * 0.2)
    assert score.stop_reasons == "predictions stale (# s old) (5); error: RuntimeError: boom (2)"

    series = score.series
    assert series.cp.shape == (47,) and np.nanmin(series.min_distance) == pytest.approx(0.8)


def test_radii_and_pedestrian_topic_from_the_config(bag, tmp_path):
    config = copy.deepcopy(CONFIG)
    config["robot"].update(robot_radius=0.5)
    score = score_bag(bag, config, mode="auto")
    assert score.min_clearance == pytest.approx(0.8 - 0.8, abs=1e-9)
    assert score.cp_max == pytest.approx(1.0 - math.exp(-0.8 ** 2 / (2 * SIGMA ** 2)), rel=1e-6)

    # motion capture on another AgentArray topic (here the ground truth of a bag without a tracker)
    mocap = robot_bag(str(tmp_path / "mocap.bag"),
                      topics=[t for t in ROBOT_TOPICS if t != "/pedestrians/tracked"] + ["/pedestrians/ground_truth"])
    assert score_bag(mocap, CONFIG, mode="robot").error_kind == "missing_topic"
    config = copy.deepcopy(CONFIG)
    config["robot"]["pedestrians"] = "/pedestrians/ground_truth"
    other = score_bag(mocap, config, mode="robot")
    assert other.pedestrians_topic == "/pedestrians/ground_truth" and other.mode == "--robot"
    assert other.min_center_distance == pytest.approx(0.8, abs=1e-9)
    config["robot"]["pedestrians"] = "/odom"
    wrong = score_bag(mocap, config, mode="robot")
    assert wrong.error_kind == "invalid_message" and "/odom is nav_msgs/Odometry, expected dra_mppi_ros/AgentArray" \
        in wrong.error


def test_no_goal_topic_scores_the_whole_recording(tmp_path):
    score = score_bag(robot_bag(str(tmp_path / "nogoal.bag"), goal=False), CONFIG, mode="auto")
    assert score.goal_source == "" and not score.reached_goal and math.isnan(score.goal_x)
    assert score.duration == pytest.approx(10.0) and score.cp_steps == 50  # the last forecast is for t = 10 s


def test_robot_mode_on_a_simulated_run_uses_its_scenario(tmp_path):
    run, predictions = run_and_predictions()
    path = write_run_bag(str(tmp_path / "sim.bag"), scenario(), run, predictions=predictions, write_tracked=True)
    assert not score_bag(path, CONFIG).failed  # a simulated run as before
    score = score_bag(path, CONFIG, mode="robot")
    assert score.mode == "--robot" and score.radius_source == "scenario" and score.goal_source == "scenario"
    assert score.reached_goal and score.duration == pytest.approx(9.35)  # the scenario's goal test: progress
    assert score_bag(path, CONFIG, mode="auto").__class__.__name__ == "RunScore"


@pytest.mark.parametrize("missing", ["/odom", "/pedestrians/predictions", "/pedestrians/tracked"])
def test_a_robot_bag_lacking_a_needed_topic_is_an_error_row(tmp_path, missing, capsys):
    path = robot_bag(str(tmp_path / "lacking.bag"), topics=[t for t in ROBOT_TOPICS if t != missing])
    score = score_bag(path, CONFIG, mode="auto")
    assert isinstance(score, RobotScore) and score.error_kind == "missing_topic"
    assert score.error.endswith("needed topic %s not in the bag" % missing)
    good = robot_bag(str(tmp_path / "good.bag"))
    status = cli.main([good, path, "--no-progress", "--jobs", "1", "--csv", str(tmp_path / "rows.csv")])
    out, err = capsys.readouterr()
    assert status == 1
    assert "## Robot bags" in out and "Bags that could not be scored (1)" in out and missing in out
    rows = list(csv.DictReader(open(str(tmp_path / "rows.csv"))))
    assert [r["error_kind"] for r in rows] == ["", "missing_topic"] and rows[0]["mode"] == "no /scenario"
    assert "no /scenario: scored as a robot bag" in err


def test_cli_robot_outputs(bag, tmp_path, capsys):
    plots = tmp_path / "plots"
    status = cli.main([bag, "--robot", "--no-progress", "--jobs", "1", "--plots", str(plots), "--markdown",
                       str(tmp_path / "robot.md"), "--robot-csv", str(tmp_path / "robot.csv")])
    out, _ = capsys.readouterr()
    assert status == 0
    assert out == (tmp_path / "robot.md").read_text()
    assert "| File | Mode | Planner | Duration [s] | Goal | CP max |" in out and "| --robot | dra_mppi | 9.35 |" in out
    assert "0.5132" in out and "0.80" in out
    rows = list(csv.DictReader(open(str(tmp_path / "robot.csv"))))
    assert len(rows) == 1 and float(rows[0]["cp_max"]) == pytest.approx(0.5132, abs=1e-4)
    with open(str(plots / "lab_run_robot.png"), "rb") as stream:
        assert stream.read(8) == b"\x89PNG\r\n\x1a\n"
    assert cli.main([bag, "--json", "--no-progress", "--jobs", "1"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    record = json.loads(line)
    assert record["kind"] == "robot" and record["mode"] == "no /scenario" and record["min_center_distance"] == 0.8


def test_reasons_are_grouped_without_their_numbers():
    assert normalise_reason("predictions stale (0.53 s old)") == "predictions stale (# s old)"
    assert normalise_reason(" clock jumped back 95.00 s: inputs dropped") == "clock jumped back # s: inputs dropped"
    assert normalise_reason("prediction invalid: agent 3 radius negative (-0.3 m)") == \
        "prediction invalid: agent # radius negative (# m)"


def test_robot_scoring_and_compare_import_no_ros():
    """Robot bags and replay comparisons are scored on a laptop without ROS, as simulated runs are."""
    import os
    import subprocess
    import sys

    code = ("import sys, dra_mppi_ros.evaluation.robot, dra_mppi_ros.evaluation.compare, "
            "dra_mppi_ros.evaluation.predictions; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rospy', 'genpy', 'roslib')]; assert not bad, bad")
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
    result = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=src), capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr
