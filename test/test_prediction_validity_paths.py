"""One validity rule for predicted agents on every path: the ROS conversion + check_prediction, a bag read by
the scorer, and the headless planner drop the same agents (and agree on the unsafe and the repaired ones).

The malformed forecast (2 modes, 20 steps of 0.2 s): agent 1 clean, agent 2 with a NaN mean at step 7
(dropped), agent 3 with a negative radius (unsafe: the planner brakes, the scorer leaves the step out of the CP),
agent 4 with an asymmetric covariance (repaired: symmetrised), agent 5 with weights summing to 0.6
(repaired: renormalised).
"""

from __future__ import annotations

import io
import re

import numpy as np
import pytest

from dra_mppi_ros.evaluation import SCORING_SCHEMA, read_run, score_bag
from dra_mppi_ros.evaluation.predictions import PredictionStructureError, mixture_from_record, prediction_step
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
from dra_mppi_ros.recording.records import prediction_array_raw
from dra_mppi_ros.recording.writer import MessageFactory
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import MixturePrediction
from dra_mppi_ros.validity import check_prediction

T0 = 50.0
STAMP = T0 + 1.0
DROPPED, UNSAFE, REPAIRED = [2], [3], [4, 5]


def malformed(stamp: float = STAMP, with_unsafe: bool = True) -> MixturePrediction:
    """Agents 1..5 ahead of a robot at (2, 0) (all within the planner's reach)."""
    ids = np.array([1, 2, 3, 4, 5])
    steps = np.arange(1, 21, dtype=float)[None, None, :, None]
    starts = np.array([[5.0, 1.0], [6.0, -1.0], [7.0, 1.5], [8.0, -1.5], [9.0, 0.5]])[:, None, None, :]
    means = np.concatenate([starts, starts + [0.0, 0.5]], axis=1) + steps * 0.2 * np.array([-1.0, 0.0])
    covariances = np.broadcast_to(0.04 * np.eye(2), (5, 2, 20, 2, 2)).copy()
    weights = np.array([[1.0, 0.0], [0.5, 0.5], [0.7, 0.3], [0.6, 0.4], [0.3, 0.3]])
    radii = np.array([0.3, 0.3, -0.3, 0.3, 0.3])
    means[1, 0, 7, 0] = np.nan  # agent 2
    covariances[3, 1, 4, 0, 1] += 0.01  # agent 4, mode 1 (weight 0.4), step 4: asymmetric
    prediction = MixturePrediction(ids, radii, means, covariances, weights, 0.2, stamp, "odom")
    return prediction if with_unsafe else prediction.select(ids != 3)


def _ids(problems):
    return sorted({p.agent_id for p in problems})


def _scorer_bag(tmp_path, prediction: MixturePrediction) -> str:
    """A simulated-run bag (RunRecorder via the synthetic writer) whose only forecast is ``prediction``."""
    scenario = Scenario.from_dict({
        "name": "validity", "timeout": 20.0,
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [20.05, 0.0], "goal_tolerance": 0.5},
        "pedestrians": {"count": 1},
    }).with_run(planner="dra_mppi")
    t = T0 + np.arange(81) / 20.0
    positions, velocities = linear_pedestrians(t, [9], [[10.0, 2.5]], [[0.0, 0.0]])
    run = SyntheticRun(t, straight_robot(t, 2.0), np.array([9]), positions, velocities)
    return write_run_bag(str(tmp_path / "malformed.bag"), scenario, run, predictions=[prediction])


def _scorer_step(path: str):
    recording = read_run(path, SCORING_SCHEMA.defaults()["topics"])
    (step,) = [s for s in recording.predictions if s.stamp == pytest.approx(STAMP)]
    return step


def _planner():
    from dra_mppi_ros.planning import make_planner

    planner = make_planner({"reference": {"path": [[0.0, 0.0], [30.0, 0.0]]}})
    return planner


def _planner_verdict(planner, prediction: MixturePrediction):
    """(status, dropped_agents, agent ids named in the reason) of one headless planner step at the robot
    position (2, 0), 0.1 s after the forecast."""
    result = planner.plan([2.0, 0.0, 0.0, 1.0, 0.0], prediction, STAMP + 0.1)
    d = result.diagnostics
    return d.status, d.dropped_agents, sorted({int(i) for i in re.findall(r"agent (\d+)", d.reason)}), d


def test_scorer_and_headless_planner_drop_the_same_agents(tmp_path):
    step = _scorer_step(_scorer_bag(tmp_path, malformed()))
    reference = check_prediction(malformed())
    assert list(step.dropped_ids) == DROPPED == _ids(reference.dropped)
    assert list(step.unsafe_ids) == UNSAFE == _ids(reference.unsafe)
    assert not step.usable and "agent 3 radius negative" in step.unsafe
    assert step.ids.tolist() == [1, 3, 4, 5] == reference.prediction.ids.tolist()

    planner = _planner()
    status, dropped, named, _ = _planner_verdict(planner, malformed())
    assert status == "braking" and dropped == len(DROPPED) and named == UNSAFE
    status, dropped, named, d = _planner_verdict(planner, malformed(with_unsafe=False))
    assert status == "ok" and dropped == len(DROPPED) and named == DROPPED, d.reason
    assert d.num_agents == 3  # agents 1, 4 and 5, the last two repaired

    score = score_bag(_scorer_bag(tmp_path, malformed()), SCORING_SCHEMA.defaults())
    assert not score.failed, score.error
    assert (score.dropped_predictions, score.unsafe_prediction_steps) == (1, 1)
    safe = _scorer_step(_scorer_bag(tmp_path, malformed(with_unsafe=False)))
    assert safe.usable and safe.ids.tolist() == [1, 4, 5] and list(safe.dropped_ids) == DROPPED
    repaired = check_prediction(malformed(with_unsafe=False))
    assert _ids(repaired.repaired) == REPAIRED
    np.testing.assert_allclose(safe.covariances, repaired.prediction.covariances[:, :, 0])
    np.testing.assert_allclose(safe.weights, repaired.prediction.weights)
    np.testing.assert_allclose(safe.weights[2], [0.5, 0.5])
    np.testing.assert_allclose(safe.covariances[1], np.swapaxes(safe.covariances[1], -1, -2))


def test_ros_conversion_drops_the_same_agents_as_the_scorer_and_the_planner(ros_env, tmp_path):
    """The same message through genpy (serialised and read back as a subscriber gets it), the scorer's bag reader,
    and the headless planner."""
    from dra_mppi_ros.msg import PredictionArray

    from dra_mppi_ros.ros import conversions

    prediction = malformed()
    buffer = io.BytesIO()
    conversions.prediction_array(prediction).serialize(buffer)
    raw = buffer.getvalue()
    factory = MessageFactory()
    assert raw == bytes(factory.store.serialize_ros1(factory.prediction_array(prediction),
                                                     "dra_mppi_ros/msg/PredictionArray"))  # the bag's bytes
    received = PredictionArray().deserialize(raw)
    ros = check_prediction(conversions.prediction_array_to_mixture(received, 20, 0.2))
    step = _scorer_step(_scorer_bag(tmp_path, prediction))
    status, dropped, named, _ = _planner_verdict(_planner(), prediction)

    assert _ids(ros.dropped) == list(step.dropped_ids) == DROPPED and dropped == len(DROPPED)
    assert _ids(ros.unsafe) == list(step.unsafe_ids) == named == UNSAFE and status == "braking"
    assert ros.prediction.ids.tolist() == step.ids.tolist() == [1, 3, 4, 5]
    assert _ids(ros.repaired) == REPAIRED
    np.testing.assert_allclose(ros.prediction.weights, step.weights)
    np.testing.assert_allclose(ros.prediction.covariances[:, :, 0], step.covariances)
    # the scorer's decoder from the same bytes
    scorer = check_prediction(mixture_from_record(*prediction_array_raw(raw)))
    assert [p.describe() for p in scorer.problems] == [p.describe() for p in ros.problems]


def test_structure_errors_are_the_conversions(ros_env):
    """What the ROS conversion rejects as a whole (MessageError), the scorer's decoder rejects with the same text."""
    from dra_mppi_ros.ros import conversions

    def both(edit):
        msg = conversions.prediction_array(malformed())
        edit(msg)
        buffer = io.BytesIO()
        msg.serialize(buffer)
        with pytest.raises(conversions.MessageError) as ros:
            conversions.prediction_array_to_mixture(msg)
        with pytest.raises(PredictionStructureError) as ours:
            prediction_step(*prediction_array_raw(buffer.getvalue()))
        assert str(ours.value) == str(ros.value)

    both(lambda m: setattr(m.predictions[2], "means", m.predictions[2].means[:-1]))
    both(lambda m: setattr(m.predictions[1], "dt", float("nan")))
    both(lambda m: setattr(m.predictions[0], "dt", -0.2))
    both(lambda m: setattr(m.predictions[4], "steps", 19))
    both(lambda m: setattr(m.predictions[3], "weights", []))
    both(lambda m: setattr(m.predictions[0], "steps", 10001))
    both(lambda m: setattr(m.predictions[2], "id", 2 ** 63))
    from dra_mppi_ros.evaluation import predictions

    assert predictions.MAX_PREDICTION_STEPS == conversions.MAX_PREDICTION_STEPS


def test_a_malformed_message_in_a_bag_is_an_invalid_message_row(tmp_path):
    """A prediction message the planner node would reject as a whole is an error row naming the topic and the
    agent (the scorer cannot tell which forecast the planner used instead)."""
    def build(msgs):
        message = msgs.prediction_array(malformed())
        message.predictions[4].means = message.predictions[4].means[:-2]
        return message

    extra = [("/pedestrians/predictions", "dra_mppi_ros/PredictionArray", STAMP, build)]
    scenario = Scenario.from_dict({"name": "validity", "timeout": 20.0, "pedestrians": {"count": 1},
                                   "robot": {"goal": [20.05, 0.0], "goal_tolerance": 0.5}})
    t = T0 + np.arange(81) / 20.0
    positions, velocities = linear_pedestrians(t, [9], [[10.0, 2.5]], [[0.0, 0.0]])
    run = SyntheticRun(t, straight_robot(t, 2.0), np.array([9]), positions, velocities)
    path = write_run_bag(str(tmp_path / "short.bag"), scenario, run, predictions=[], extra=extra)
    score = score_bag(path, SCORING_SCHEMA.defaults())
    assert score.error_kind == "invalid_message", score.error
    assert score.error.endswith("/pedestrians/predictions at t=%.3f s: agent 5 means: 2 modes x 20 steps need 80 "
                                "values, got 78" % STAMP), score.error


def test_scenario_yaml_is_read_as_every_project_yaml(tmp_path):
    """/scenario goes through configuration.parse_yaml: a key given twice is an invalid_scenario row naming it."""
    scenario = Scenario.from_dict({"name": "validity", "timeout": 20.0, "pedestrians": {"count": 1}})
    text = scenario.to_yaml().replace("timeout: 20.0\n", "timeout: 20.0\ntimeout: 30.0\n", 1)
    assert text.count("timeout:") == 2
    t = T0 + np.arange(41) / 20.0
    positions, velocities = linear_pedestrians(t, [9], [[10.0, 2.5]], [[0.0, 0.0]])
    run = SyntheticRun(t, straight_robot(t, 2.0), np.array([9]), positions, velocities)
    path = write_run_bag(str(tmp_path / "twice.bag"), scenario, run, scenario_text=text)
    score = score_bag(path, SCORING_SCHEMA.defaults())
    assert score.error_kind == "invalid_scenario", score.error
    assert "/scenario" in score.error and "timeout" in score.error and "duplicate" in score.error.lower(), score.error
    listed = write_run_bag(str(tmp_path / "list.bag"), scenario, run, scenario_text="- 1\n- 2\n")
    assert "expected a YAML mapping" in score_bag(listed, SCORING_SCHEMA.defaults()).error
