"""The offline scorer on bags written in the test (RunRecorder) with known outcomes, and its error rows."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import ncx2

from dra_mppi_ros.evaluation import SCORING_SCHEMA, score_bag, score_bags
from dra_mppi_ros.evaluation.synthetic import (
    SyntheticRun,
    linear_pedestrians,
    straight_robot,
    write_run_bag,
)
from dra_mppi_ros.recording import EVALUATION_TOPICS
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import MixturePrediction

CONFIG = SCORING_SCHEMA.defaults()
RATE = 20.0
T0 = 100.0  # the run's clock does not start at 0


def scenario(timeout: float = 30.0, **run) -> Scenario:
    """Goal 19.55 m ahead of the start after the tolerance: a 2 m/s robot is there at sample 196 (9.8 s)."""
    data = {
        "name": "unit_corridor",
        "timeout": timeout,
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [20.05, 0.0], "goal_tolerance": 0.5, "radius": 0.3},
        "pedestrians": {"count": 2, "radius": 0.3, "model": "unimodal"},
    }
    return Scenario.from_dict(data).with_run(**dict(dict(planner="dra_mppi", seed=3, index=7), **run))


def stamps(duration: float) -> np.ndarray:
    return T0 + np.arange(int(round(duration * RATE)) + 1) / RATE


def clean_run(duration: float = 12.0, speed: float = 2.0) -> SyntheticRun:
    """Pedestrian 11 stands 1.5 m beside x = 10; pedestrian 5 stands 1.0 m beside x = 15."""
    t = stamps(duration)
    positions, velocities = linear_pedestrians(t, [11, 5], [[10.0, 1.5], [15.0, -1.0]], np.zeros((2, 2)))
    return SyntheticRun(t, straight_robot(t, speed), np.array([11, 5]), positions, velocities)


def collision_run() -> SyntheticRun:
    """Pedestrian 42 walks head-on at 1 m/s from x = 20: centre distance 20 - 3 t, below 0.6 m first at 6.5 s."""
    t = stamps(12.0)
    positions, velocities = linear_pedestrians(t, [7, 42], [[10.0, 2.5], [20.0, 0.0]], [[0.0, 0.0], [-1.0, 0.0]])
    return SyntheticRun(t, straight_robot(t, 2.0), np.array([7, 42]), positions, velocities)


def test_clean_run_duration_speed_distances(tmp_path):
    path = write_run_bag(str(tmp_path / "clean.bag"), scenario(), clean_run(),
                         compute_times=[0.010, 0.020, 0.030] * 20)
    score = score_bag(path, CONFIG)
    assert score.outcome == "success", score.error
    assert score.success and score.reached_goal and not score.collision and not score.timeout
    assert score.task_duration == pytest.approx(9.8, abs=1e-9)
    assert score.path_length == pytest.approx(19.6, abs=1e-9)
    assert score.velocity == pytest.approx(2.0, abs=1e-9)
    assert score.min_center_distance == pytest.approx(1.0, abs=1e-9)
    assert score.min_clearance == pytest.approx(0.4, abs=1e-9)
    # pedestrian 5 is closer than 1.2 m while |x - 15| < 0.663 m: x = 14.4 ... 15.6, 13 samples of 0.05 s
    assert score.time_near_pedestrians == pytest.approx(13 * 0.05, abs=1e-9)
    assert score.mean_jerk == pytest.approx(0.0, abs=1e-6)
    assert (score.planner, score.seed, score.index, score.pedestrians, score.model) == ("dra_mppi", 3, 7, 2,
                                                                                        "unimodal")
    assert score.collision_pedestrian == -1 and math.isnan(score.collision_time)
    # 61 control steps (every 4th of 241 samples); compute times cycle 10, 20, 30 ms (+ one 10 ms)
    times = np.array(([0.010, 0.020, 0.030] * 21)[:61])
    assert score.planner_steps == 61
    assert score.compute_time_mean_ms == pytest.approx(1e3 * times.mean())
    assert score.compute_time_std_ms == pytest.approx(1e3 * times.std())


def test_collision_time_and_pedestrian(tmp_path):
    path = write_run_bag(str(tmp_path / "collision.bag"), scenario(), collision_run())
    score = score_bag(path, CONFIG)
    assert score.outcome == "collision" and score.collision and not score.success
    assert score.collision_pedestrian == 42
    assert score.collision_time == pytest.approx(6.5, abs=1e-9)
    assert score.collision_count == 1
    assert score.reached_goal  # the robot drove on to the end of the corridor
    assert score.min_center_distance == pytest.approx(0.0, abs=0.05 + 1e-9)
    assert score.min_clearance < 0


def test_timeout_and_incomplete(tmp_path):
    t = stamps(30.0)
    positions, velocities = linear_pedestrians(t, [1, 2], [[30.0, 2.0], [35.0, -2.0]], np.zeros((2, 2)))
    slow = SyntheticRun(t, straight_robot(t, 0.5), np.array([1, 2]), positions, velocities)
    score = score_bag(write_run_bag(str(tmp_path / "timeout.bag"), scenario(timeout=30.0), slow), CONFIG)
    assert score.outcome == "timeout" and score.timeout and not score.success and not score.reached_goal
    assert math.isnan(score.task_duration)
    assert score.velocity == pytest.approx(0.5, abs=1e-9)
    assert score.recorded_duration == pytest.approx(30.0, abs=1e-9)

    short = SyntheticRun(t[:201], slow.robot[:201], slow.pedestrian_ids, positions[:201], velocities[:201])
    score = score_bag(write_run_bag(str(tmp_path / "short.bag"), scenario(timeout=30.0), short), CONFIG)
    assert score.outcome == "incomplete" and not score.timeout and not score.success


def test_header_stamps_not_receive_times(tmp_path):
    """rosbag record stores wall-clock receive times; the scorer must use the header stamps."""
    shifted = write_run_bag(str(tmp_path / "shifted.bag"), scenario(), collision_run(), receive_offset=1.7e9)
    plain = write_run_bag(str(tmp_path / "plain.bag"), scenario(), collision_run())
    a, b = score_bag(shifted, CONFIG), score_bag(plain, CONFIG)
    assert a.outcome == b.outcome == "collision"
    assert a.collision_time == b.collision_time == pytest.approx(6.5, abs=1e-9)
    assert a.task_duration == b.task_duration and a.max_cp == b.max_cp


def exact_disc_probability(distance: float, sigma: float, radius: float) -> float:
    """P(|X - p| <= r) for X ~ N(mu, sigma^2 I) with |mu - p| = distance (noncentral chi^2, 2 dof)."""
    return float(ncx2.cdf((radius / sigma) ** 2, 2, (distance / sigma) ** 2))


def prediction(stamp: float, means, sigmas, weights, radius: float = 0.3, dt: float = 0.2) -> MixturePrediction:
    """A one-step forecast; means [N_o, N_m, 2], sigmas [N_o, N_m], weights [N_o, N_m]."""
    means = np.asarray(means, dtype=float)[:, :, None, :]
    sigmas = np.asarray(sigmas, dtype=float)
    covariances = (sigmas ** 2)[:, :, None, None, None] * np.eye(2)
    n = means.shape[0]
    return MixturePrediction(np.arange(n) + 100, np.full(n, radius), means, covariances, np.asarray(weights, float),
                             dt, stamp)


def test_a_posteriori_cp_hand_computed(tmp_path):
    """Robot at 2 m/s from x = 0 at T0. The forecast stamped T0 + 2.025 is for T0 + 2.225, when the robot is at
    x = 4.45 (between two /odom samples: interpolated). Agent A's mean is exactly there (sigma 0.5), agent B
    1 m to the side (sigma 0.5), a two-mode agent C has 0.25 of its weight there (sigma 0.4).
    Collision radius 0.3 + 0.3 = 0.6 m."""
    sc = scenario()
    run = clean_run()
    here = (4.45, 0.0)
    peak = prediction(T0 + 2.025, [[here, here], [(4.45, 1.0), (4.45, 1.0)], [here, (30.0, 0.0)]],
                      [[0.5, 0.5], [0.5, 0.5], [0.4, 0.4]], [[1.0, 0.0], [1.0, 0.0], [0.25, 0.75]])
    low = prediction(T0 + 4.0, [[(9.0, 2.0)]], [[0.5]], [[1.0]])  # the robot is at x = 8.4 at T0 + 4.2
    p_a = 1.0 - math.exp(-0.6 ** 2 / (2 * 0.5 ** 2))  # the robot on the mean: 1 - exp(-r^2 / 2 sigma^2)
    p_b = exact_disc_probability(1.0, 0.5, 0.6)
    p_c = 0.25 * (1.0 - math.exp(-0.6 ** 2 / (2 * 0.4 ** 2)))
    expected = 1.0 - (1.0 - p_a) * (1.0 - p_b) * (1.0 - p_c)
    path = write_run_bag(str(tmp_path / "cp.bag"), sc, run, predictions=[low, peak])
    score = score_bag(path, CONFIG)
    assert score.outcome == "success", score.error
    assert score.cp_steps == 2
    assert score.max_cp == pytest.approx(expected, rel=1e-6)
    assert score.max_cp_time == pytest.approx(2.025, abs=1e-9)
    assert (p_a, p_b, p_c) == pytest.approx((0.51325, 0.12466, 0.16884), abs=1e-5)  # the reference itself


def test_cp_steps_batched_equal_single_calls():
    """Grouping control steps into one call (T axis) gives the per-step values (K = 1, T = 1 calls)."""
    from dra_mppi_ros.evaluation.bag_reader import PredictionStep
    from dra_mppi_ros.evaluation.collision_probability import step_collision_probabilities
    from dra_mppi_ros.risk import joint_collision_probability

    rng = np.random.default_rng(4)
    steps, robot = [], []
    for j in range(9):
        n_o = 2 if j % 3 else 3
        n_m = 1 if j < 6 else 2
        means = rng.normal(0.0, 0.8, (n_o, n_m, 2))
        a = rng.normal(0.0, 0.3, (n_o, n_m, 2, 2))
        covariances = a @ np.swapaxes(a, -1, -2) + 0.05 * np.eye(2)
        weights = np.full((n_o, n_m), 1.0 / n_m)
        radii = np.full(n_o, 0.3)
        if j == 8:
            radii[0] = 0.5
        steps.append(PredictionStep(float(j), 0.2, np.arange(n_o), means, covariances, weights, radii))
        robot.append(rng.normal(0.0, 0.5, 2))
    steps.append(PredictionStep(9.0, float("nan"), np.zeros(0, np.int64), np.zeros((0, 1, 2)),
                                np.zeros((0, 1, 2, 2)), np.zeros((0, 1)), np.zeros(0)))
    robot.append(np.zeros(2))
    batched = step_collision_probabilities(steps, np.array(robot), 0.3, 0.3)
    for j, step in enumerate(steps[:-1]):
        no_hit = 1.0
        for o in range(step.ids.shape[0]):
            single = joint_collision_probability(
                robot[j][None, None], step.means[o:o + 1, :, None], step.covariances[o:o + 1, :, None],
                step.weights[o:o + 1], float(step.radii[o] + 0.3), method="exact")
            no_hit *= 1.0 - float(single.reshape(-1)[0])
        assert batched[j] == pytest.approx(1.0 - no_hit, rel=1e-6, abs=1e-9)
    assert batched[-1] == 0.0
    assert np.all(batched[:-1] > 0.0)


# ---- bags that cannot be scored -----------------------------------------------------------------------

def test_truncated_bag_is_an_error_row(tmp_path):
    path = write_run_bag(str(tmp_path / "truncated.bag"), scenario(), clean_run())
    size = os.path.getsize(path)
    with open(path, "r+b") as stream:
        stream.truncate(size // 2)
    score = score_bag(path, CONFIG)
    assert score.failed and score.outcome == "error"
    assert score.error_kind == "corrupt"
    assert path in score.error and "truncated" in score.error


def test_bag_without_scenario_is_an_error_row(tmp_path):
    topics = [t for t in EVALUATION_TOPICS if t != "/scenario"]
    path = write_run_bag(str(tmp_path / "no_scenario.bag"), scenario(), clean_run(), topics=topics)
    score = score_bag(path, CONFIG)
    assert score.error_kind == "no_scenario"
    assert score.error.startswith(path + ": ") and "/scenario" in score.error


def test_bag_missing_a_needed_topic_is_an_error_row(tmp_path):
    topics = [t for t in EVALUATION_TOPICS if t != "/pedestrians/ground_truth"]
    path = write_run_bag(str(tmp_path / "no_truth.bag"), scenario(), clean_run(), topics=topics)
    score = score_bag(path, CONFIG)
    assert score.error_kind == "missing_topic"
    assert path in score.error and "/pedestrians/ground_truth" in score.error


def test_invalid_scenario_and_non_bag_files(tmp_path):
    unvalidated = Scenario(dict(scenario().data, robbot={}))  # a misspelt key the schema must reject
    path = write_run_bag(str(tmp_path / "bad_scenario.bag"), unvalidated, clean_run())
    score = score_bag(path, CONFIG)
    assert score.error_kind == "invalid_scenario" and "robbot" in score.error and path in score.error

    for text, problem in (("robot: [unclosed\n", "invalid YAML"), ("- a list\n", "expected a YAML mapping")):
        path = write_run_bag(str(tmp_path / "yaml.bag"), scenario(), clean_run(), scenario_text=text)
        score = score_bag(path, CONFIG)
        assert score.error_kind == "invalid_scenario" and problem in score.error and path in score.error

    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + b"\x00\x13" * 100)
    assert score_bag(str(garbage), CONFIG).error_kind == "corrupt"
    missing = str(tmp_path / "absent.bag")
    assert score_bag(missing, CONFIG).error_kind == "not_found"


def test_non_finite_odometry_is_an_error_row(tmp_path):
    run = clean_run()
    run.robot[50, 0] = np.nan
    path = write_run_bag(str(tmp_path / "nan.bag"), scenario(), run)
    score = score_bag(path, CONFIG)
    assert score.error_kind == "invalid_message" and "/odom" in score.error


def test_other_bags_still_scored_in_parallel(tmp_path):
    good = write_run_bag(str(tmp_path / "a_good.bag"), scenario(), collision_run())
    bad = write_run_bag(str(tmp_path / "b_bad.bag"), scenario(), clean_run(),
                        topics=[t for t in EVALUATION_TOPICS if t != "/planner/status"])
    also_good = write_run_bag(str(tmp_path / "c_good.bag"), scenario(), clean_run())
    scores = score_bags([good, bad, also_good], CONFIG, jobs=2, progress=False)
    assert [s.file for s in scores] == [good, bad, also_good]
    assert [s.outcome for s in scores] == ["collision", "error", "success"]
    assert scores[1].error_kind == "missing_topic" and "/planner/status" in scores[1].error


def test_evaluation_imports_no_ros():
    """The scorer runs on a laptop without ROS: nothing under evaluation/ imports rospy or genpy."""
    code = ("import sys, dra_mppi_ros.evaluation, dra_mppi_ros.experiments.score_bags, dra_mppi_ros.evaluation.plots, "
            "dra_mppi_ros.experiments.campaign, dra_mppi_ros.bench.scoring; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rospy', 'genpy', 'roslib')]; "
            "assert not bad, bad")
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
    env = dict(os.environ, PYTHONPATH=src)
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_bag_written_by_the_ros_tools_scores_the_same(ros_env, tmp_path):
    """A bag written by ROS's own rosbag library with genpy messages (as ``rosbag record`` writes it: ROS's
    message definitions in the connection headers, wall-clock receive times) scores like the RunRecorder bag
    it was copied from."""
    import rosbag
    import rospy

    source = write_run_bag(str(tmp_path / "recorder.bag"), scenario(), collision_run())
    copy = str(tmp_path / "ros.bag")
    wall = 1.7e9
    with rosbag.Bag(source) as reader, rosbag.Bag(copy, "w") as writer:
        for topic, message, _ in reader.read_messages():
            stamp = message.header.stamp.to_sec() if hasattr(message, "header") else T0
            writer.write(topic, message, rospy.Time.from_sec(wall + stamp + 0.013))
    with rosbag.Bag(copy) as check:
        assert check.get_start_time() > wall  # receive times really are wall-clock
    ours, theirs = score_bag(source, CONFIG).to_json_dict(), score_bag(copy, CONFIG).to_json_dict()  # NaN: None
    assert theirs["outcome"] == "collision", theirs["error"]
    ours.pop("file")
    theirs.pop("file")
    assert theirs == ours
