"""Property-based fuzzing of the message -> tracker/predictor -> planner path (``dra_mppi_ros.ros.fuzzing``).

- the properties over hypothesis-generated cases (each case in a forked worker, so a native crash is a
  finding rather than the end of the test run);
- the defects the fuzzer found, each as one precise case;
- that the harness can fail: broken planners, callbacks, conversions and a native crash are reported;
- ``scripts/fuzz_inputs`` end to end.

No master needed; genpy and the generated messages are (the ``ros_env`` fixture skips without them).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def fz(ros_env):
    import torch

    from dra_mppi_ros.ros import fuzzing

    torch.set_num_threads(1)
    fuzzing.default_planner()
    fuzzing.check_one(fuzzing.nominal_case())  # warm up before the workers fork
    return fuzzing


@pytest.fixture(scope="module")
def checker(fz):
    with fz.IsolatedChecker(timeout=120.0) as c:
        yield c


# ----------------------------------------------------------------------------------------- properties
def test_the_properties_hold_for_generated_inputs(fz, checker):
    """No exception escapes a callback, every command is finite and has a status, a zero command has a
    reason, statuses are finite, prediction_array_to_mixture raises only MessageError (200 cases)."""
    from hypothesis import HealthCheck, Phase, given, settings

    seen = []

    @settings(max_examples=200, deadline=None, database=None, derandomize=True, phases=[Phase.explicit, Phase.generate],
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(fz.fuzz_cases())
    def properties(case):
        result = checker.check(case)
        seen.append(result)
        assert result.ok, result.describe()

    properties()
    assert sum(r.commands for r in seen) > 0


def test_a_well_formed_pipeline_plans_and_its_outputs_reach_the_planner(fz):
    result = fz.check_one(fz.nominal_case())
    assert result.ok, result.describe()
    assert result.statuses["OK"] == 6 and result.commands == 6
    assert result.callbacks["tracker._labelled"] == 6 and result.callbacks["predictor._tracked"] == 6
    assert result.callbacks["planner._predictions"] == 6 and result.forwarded == 12


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::hypothesis.errors.HypothesisWarning")
def test_the_strategies_reach_every_kind_of_adversarial_input(fz):
    from hypothesis import Phase, find, settings

    quick = settings(max_examples=2000, database=None, deadline=None, phases=[Phase.generate])  # no shrinking
    assert find(fz.agent_counts(), lambda n: n == 1000, settings=quick) == 1000
    for kind in fz.STAMP_KINDS:
        find(fz.stamps(100.0), lambda s, kind=kind: s[0] == kind, settings=quick)
    find(fz.frame_ids(), lambda f: f == "", settings=quick)
    find(fz.prediction_arrays(hostility=3),
                  lambda nm: any(len(p.means) != len(p.weights) * p.steps * 2 for p in nm[1].predictions),
                  settings=quick)
    find(fz.odometries(), lambda nm: not all(math.isfinite(v) for v in (
        nm[1].pose.pose.position.x, nm[1].pose.pose.position.y, nm[1].twist.twist.linear.x)), settings=quick)
    find(fz.agent_arrays(), lambda nm: any(a.radius < 0 for a in nm[1].agents), settings=quick)
    find(fz.pose_arrays(), lambda nm: any(math.isinf(p.position.y) for p in nm[1].poses), settings=quick)
    case = find(fz.fuzz_cases(), lambda c: any("jump back" in e.note for e in c.events), settings=quick)
    assert any(e.clock < p.clock for p, e in zip(case.events, case.events[1:])) or case.events[0].note


# ----------------------------------------------------------------------------------------- found defects
def _prediction(fz, steps=10, ids=(3,)):
    from dra_mppi_ros.msg import Prediction, PredictionArray

    from dra_mppi_ros.ros import conversions

    return PredictionArray(header=conversions.header(100.0, "odom"), predictions=[
        Prediction(id=i, radius=0.3, dt=0.2, steps=steps, weights=[1.0], means=[0.0] * 20,
                   covariances=[0.05, 0.0, 0.0, 0.05] * 10) for i in ids])


def _case(fz, *events, **kwargs):
    return fz.FuzzCase([fz.Event(kind, t, msg) for kind, t, msg in events], **kwargs)


def _odometry(t=100.0, frame_id="odom", stamp=None):
    from dra_mppi_ros.ros import conversions

    msg = conversions.odometry(t, [1.0, 0.0, 0.0, 1.0, 0.0], frame_id=frame_id)
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


def test_a_prediction_of_uint32_max_steps_is_refused_not_a_memory_error(fz):
    """``steps`` = 2**32 - 1 (a valid uint32) and 20 means: conversions allocate [n, modes, steps, 2] before
    checking the lengths (MemoryError, or ValueError 'Maximum allowed dimension exceeded')."""
    from dra_mppi_ros.ros import conversions

    msg = _prediction(fz, steps=2 ** 32 - 1)
    with pytest.raises(conversions.MessageError):
        conversions.prediction_array_to_mixture(msg, 10, 0.2)
    result = fz.check_one(_case(fz, ("odom", 100.0, _odometry()), ("predictions", 100.0, msg),
                                ("control", 100.0, None)))
    assert result.ok, result.describe()


def test_agent_ids_beyond_int64_are_handled(fz):
    """Agent ids are uint64 on the wire; ids >= 2**63 overflow ``np.int64`` (OverflowError, not a
    MessageError) in prediction_array_to_mixture and in the tracker's labelled_detections."""
    from dra_mppi_ros.msg import Agent, AgentArray

    from dra_mppi_ros.ros import conversions

    msg = _prediction(fz, ids=(2 ** 64 - 1,))
    try:
        conversions.prediction_array_to_mixture(msg, 10, 0.2)
    except conversions.MessageError:
        pass
    detections = AgentArray(header=conversions.header(100.0, "odom"), agents=[
        Agent(id=2 ** 63, radius=0.3, position_covariance=[0.0] * 4, velocity_covariance=[0.0] * 4)])
    result = fz.check_one(_case(fz, ("odom", 100.0, _odometry()), ("predictions", 100.0, msg),
                                ("labelled", 100.0, detections), ("control", 100.0, None)))
    assert result.ok, result.describe()


def test_a_stamp_after_2038_in_a_transformed_frame_does_not_kill_the_planner(fz, checker):
    """Odometry in ``map`` (a static map -> odom transform) stamped 2**31 s: FrameResolver.pose asks tf2 for
    the transform at that stamp before the future-stamp check, and tf2_py 0.7.6 aborts the process."""
    import genpy

    case = _case(fz, ("odom", 100.0, _odometry(frame_id="map", stamp=genpy.Time(2 ** 31, 0))),
                 ("control", 100.0, None), transform=(0.0, 0.0, 0.0, 100.0, True))
    result = checker.check(case)
    assert result.ok, result.describe()


def test_planner_markers_of_a_prediction_with_huge_weights_can_be_sent(fz):
    """Weights [1e300] are renormalised for planning, but the markers take alpha = 0.3 + 0.7 * weight from the
    unrepaired prediction: float32 overflows and the MarkerArray cannot be serialised (OverflowError escapes
    _control_step after cmd_vel and the status went out)."""
    msg = _prediction(fz)
    msg.predictions[0].weights = [1e300]
    result = fz.check_one(_case(fz, ("odom", 100.0, _odometry()), ("predictions", 100.0, msg),
                                ("control", 100.0, None), markers=True))
    assert result.statuses == {"OK": 1}
    assert result.ok, result.describe()


# ----------------------------------------------------------------------------------------- the harness fails
class _Wrapped:
    """A real planner whose results ``change`` alters."""

    def __init__(self, inner, change):
        self.inner, self.change = inner, change

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def plan(self, state, prediction, now):
        result = self.inner.plan(state, prediction, now)
        self.change(result)
        return result


def test_a_planner_returning_nan_is_braked_by_the_node_and_reported_as_error(fz):
    def nan_command(result):
        result.command = np.array([math.nan, 0.0])

    planner = _Wrapped(fz.default_planner(), nan_command)
    result = fz.check_one(fz.nominal_case(), planner=planner)
    assert result.ok, result.describe()  # the node itself refuses to send it: zero velocity, ERROR, reason
    assert result.statuses == {"ERROR": 6}
    assert any("FloatingPointError: non-finite command" in r for r in result.reasons)


def test_non_finite_status_fields_are_reported(fz):
    def nan_diagnostics(result):
        result.diagnostics.beta = math.nan
        result.diagnostics.cp_max = math.inf

    result = fz.check_one(fz.nominal_case(), planner=_Wrapped(fz.default_planner(), nan_diagnostics))
    assert not result.ok and len(result.nonfinite_status) == 6
    assert "temperature=nan" in result.nonfinite_status[0] and "cp_max=inf" in result.nonfinite_status[0]


def test_a_zero_command_without_a_reason_is_reported(fz):
    def silent_stop(result):
        result.command = np.zeros(2)
        result.diagnostics.reason = ""

    result = fz.check_one(fz.nominal_case(), planner=_Wrapped(fz.default_planner(), silent_stop))
    assert not result.ok and len(result.zero_without_reason) == 6 and result.zero_commands == 6


def test_a_non_finite_published_command_is_reported(fz, monkeypatch):
    from dra_mppi_ros.ros import conversions

    real = conversions.cmd_vel
    monkeypatch.setattr(conversions, "cmd_vel", lambda v, w: real(math.nan, w))
    result = fz.check_one(fz.nominal_case())
    assert not result.ok and len(result.nonfinite_commands) == result.commands == 6


def test_an_exception_escaping_a_callback_is_a_crash(fz, monkeypatch):
    from dra_mppi_ros.ros.tracker_node import TrackerNode

    def broken(self, msg):
        raise KeyError("synthetic")

    monkeypatch.setattr(TrackerNode, "_labelled", broken)
    result = fz.check_one(fz.nominal_case())
    assert not result.ok and len(result.crashes) == 6
    assert result.crashes[0].signature.startswith("KeyError in tracker._labelled")
    assert "synthetic" in result.crashes[0].traceback


def test_a_crash_on_an_input_no_subscriber_can_receive_is_marked(fz, monkeypatch):
    from dra_mppi_ros.ros.planner_node import PlannerNode

    def broken(self, msg):
        raise KeyError("synthetic")

    monkeypatch.setattr(PlannerNode, "_odometry", broken)
    odometry = _odometry()
    odometry.pose.covariance = [0.0] * 35  # float64[36]: cannot be serialised, handed over as built
    result = fz.check_one(_case(fz, ("odom", 100.0, odometry), ("odom", 100.0, _odometry())))
    assert result.raw_deliveries == 1 and [c.unserialisable for c in result.crashes] == [True, False]
    assert result.crashes[0].signature.endswith("[unserialisable input]")


def test_a_conversion_raising_other_than_message_error_is_reported(fz, monkeypatch):
    from dra_mppi_ros.ros import conversions

    def broken(msg, horizon=None, dt=None):
        raise TypeError("synthetic")

    monkeypatch.setattr(conversions, "prediction_array_to_mixture", broken)
    result = fz.check_one(fz.nominal_case())
    assert not result.ok and len(result.conversion_errors) == 12  # with and without the planner's horizon
    assert result.crashes and result.crashes[0].callback == "planner._predictions"


def test_an_unformattable_log_record_is_reported(fz, monkeypatch):
    import rospy

    from dra_mppi_ros.ros.planner_node import PlannerNode

    real = PlannerNode._watch

    def chatty(self, event):
        rospy.logwarn("%d agents", "three")
        real(self, event)

    monkeypatch.setattr(PlannerNode, "_watch", chatty)
    result = fz.check_one(fz.nominal_case())
    assert not result.ok and len(result.log_errors) == 6


def test_a_native_crash_and_a_hang_are_reported_and_the_worker_replaced(fz, monkeypatch):
    import time

    from dra_mppi_ros.ros.predictor_node import PredictorNode

    monkeypatch.setattr(PredictorNode, "_tick", lambda self, event: os.abort())
    with fz.IsolatedChecker(timeout=3.0) as isolated:
        result = isolated.check(fz.nominal_case())
        assert not result.ok and len(result.crashes) == 1
        crash = result.crashes[0]
        assert crash.signature.startswith("native crash (SIGABRT) in predictor._tick")
        assert crash.event == 2 and "Fatal Python error: Aborted" in crash.traceback
        monkeypatch.setattr(PredictorNode, "_tick", lambda self, event: time.sleep(30.0))
        result = isolated.check(fz.nominal_case())
        assert result.crashes[0].signature.startswith("hang (no result after 3 s) in predictor._tick")
        monkeypatch.undo()
        assert isolated.check(fz.nominal_case()).ok  # a fresh worker
        assert isolated.workers == 3


# ----------------------------------------------------------------------------------------- the script
def test_the_script_prints_the_counts_and_exits_0_when_all_properties_hold(ros_env):
    proc = subprocess.run([sys.executable, os.path.join(REPO, "scripts", "fuzz_inputs"), "--examples", "50",
                           "--no-progress"], capture_output=True, text=True, timeout=300, env=ros_env)
    out = proc.stdout
    assert re.search(r"^examples run: 50 \(\d+ failing\)$", out, re.M), out + proc.stderr
    for line in ("crashes (exceptions escaping callbacks): ", "non-finite commands: ",
                 "zero commands without a reason: ", "statuses with non-finite fields: ", "statuses: ",
                 "top reasons:"):
        assert line in out, out
    held = "result: all properties held" in out
    assert proc.returncode == (0 if held else 1), out + proc.stderr
    assert proc.returncode == 0, out
