"""Risk-aware Frenet planner (planner: frenet) in the closed-loop scenes of the MPPI tests, its fallback and
bad inputs."""

from __future__ import annotations

import numpy as np
from planner_scenes import (
    COMBINED_RADIUS,
    DT,
    SIGMA,
    T,
    boxed_in_it_brakes,
    closed_loop,
    corridor_planner,
    cv_prediction,
    head_on_pedestrian_is_avoided,
)

from dra_mppi_ros.planning import STATUS_BRAKING, STATUS_OK
from dra_mppi_ros.planning.config import validate_planner_config
from dra_mppi_ros.planning.registry import estimator_name_for
from dra_mppi_ros.types import MixturePrediction


def frenet(**overrides):
    return corridor_planner(planner="frenet", **overrides)


def test_empty_corridor_tracks_centreline_at_reference_speed():
    log = closed_loop(frenet(), 45)
    late = log["states"][25:]
    assert np.abs(late[:, 3] - 2.0).max() < 0.4
    assert abs(late[:, 3].mean() - 2.0) < 0.15
    assert np.abs(late[:, 1]).max() < 0.3
    assert np.abs(late[:, 2]).max() < 0.2
    assert log["states"][-1, 0] > 15.0
    assert all(r.status == STATUS_OK for r in log["results"])


def test_static_pedestrian_on_path_is_passed_below_threshold():
    log = closed_loop(frenet(), 45, pedestrians=[[8.0, 0.0]])
    assert max(log["cp_first"]) <= SIGMA
    assert all(r.diagnostics.cp_max <= SIGMA for r in log["results"][3:])  # applied plans below sigma
    assert log["min_distance"] > COMBINED_RADIUS + 0.2
    assert log["states"][-1, 0] > 14.0  # got past
    assert abs(log["states"][-1, 1]) < 0.5  # and back to the centreline
    assert np.abs(log["states"][:, 1]).max() > 0.6  # by leaving it


def test_head_on_pedestrian_is_avoided():
    head_on_pedestrian_is_avoided(frenet())


def test_boxed_in_by_pedestrians_it_brakes():
    boxed_in_it_brakes(frenet())


# ---------------------------------------------------------------------------------------------- fallback
def test_no_feasible_candidate_brakes_with_the_reason():
    # a yaw rate no candidate can take over within the curvature limit: only the braking plan is left
    planner = frenet(frenet={"curvature_max": 0.01})
    state = np.array([0.0, 0.0, 0.0, 1.5, 1.0])
    result = planner.plan(state, None, 0.0)
    assert result.status == STATUS_BRAKING and result.diagnostics.reason == "no feasible candidate: braking"
    assert result.diagnostics.extra["feasible"] == 0 and result.diagnostics.extra["braking"] is True
    np.testing.assert_allclose(result.command, planner.brake_command(state))
    ok = frenet().plan(state, None, 0.0)  # the default limits leave candidates
    assert ok.status == STATUS_OK and ok.diagnostics.extra["feasible"] > 0


def test_candidates_respect_the_unicycle_limits_and_refinement_helps():
    planner = frenet()
    lim = planner.model.limits
    state = np.array([0.0, 0.3, 0.1, 1.2, 0.2])
    prediction = cv_prediction(0.0, [[5.0, 0.2], [7.0, -1.0]], [[-0.5, 0.0], [0.0, 0.3]])
    result = planner.plan(state, prediction, 0.0)
    plan = result.states
    assert plan.shape == (T + 1, 5) and result.controls.shape == (T, 2)
    np.testing.assert_allclose(plan[0], state, atol=1e-9)
    assert np.all(plan[:, 3] <= lim.v_max + 1e-3) and np.all(plan[:, 3] >= -1e-3)
    assert np.all(np.abs(plan[:, 4]) <= lim.omega_max + 1e-3)
    assert np.all(np.diff(plan[:, 3]) / DT <= lim.a_max + 0.05) and np.all(np.diff(plan[:, 3]) / DT >= lim.a_min - 0.05)
    np.testing.assert_allclose(result.command, plan[1, 3:5])
    assert result.top_states.shape[1:] == (T + 1, 5) and np.all(np.diff(result.top_costs) >= 0)
    plain = frenet(frenet={"refine_iterations": 0}).plan(state, prediction, 0.0)
    assert result.diagnostics.min_cost <= plain.diagnostics.min_cost + 1e-9
    assert result.diagnostics.num_samples > plain.diagnostics.num_samples


# ---------------------------------------------------------------------------------------------- inputs, config
def test_nan_agent_is_dropped_and_counted():
    prediction = cv_prediction(0.0, [[5.0, 0.0], [7.0, 1.0], [9.0, -1.0]], np.zeros((3, 2)))
    prediction.means[1, 0, 4, 0] = np.nan
    prediction.covariances[2, 0, 0, 1, 1] = np.inf
    result = frenet().plan([0.0, 0.0, 0.0, 1.0, 0.0], prediction, 0.0)
    assert result.diagnostics.dropped_agents == 2 and result.diagnostics.num_agents == 1
    assert np.all(np.isfinite(result.command)) and np.all(np.isfinite(result.states))
    everything_bad = cv_prediction(0.0, [[5.0, 0.0]], [[0.0, 0.0]])
    everything_bad.weights[:] = np.nan
    result = frenet().plan([0.0, 0.0, 0.0, 1.0, 0.0], everything_bad, 0.0)
    assert result.diagnostics.dropped_agents == 1 and np.all(np.isfinite(result.command))


def test_mixture_mode_off_the_path_is_respected():
    # a pedestrian ahead that either stays (weight 0.5) or steps to y = +1 (0.5): the plan avoids both
    stay = cv_prediction(0.0, [[4.0, 0.0]], [[0.0, 0.0]])
    step = cv_prediction(0.0, [[4.0, 0.0]], [[0.0, 0.4]])
    means = np.concatenate([stay.means, step.means], axis=1)
    covs = np.concatenate([stay.covariances, step.covariances], axis=1)
    mixture = MixturePrediction([0], [0.3], means, covs, [[0.5, 0.5]], DT, stamp=0.0)
    result = frenet().plan([0.0, 0.0, 0.0, 1.5, 0.0], mixture, 0.0)
    assert result.diagnostics.cp_max <= SIGMA
    assert result.states[-1, 1] < -0.3 or result.states[:, 0].max() < 4.0 - COMBINED_RADIUS  # right, or waits


def test_config_and_registry():
    cfg = validate_planner_config({"planner": "frenet"})
    assert estimator_name_for(cfg) == "exact"
    assert estimator_name_for(validate_planner_config({"planner": "frenet", "estimator": "grid"})) == "grid"
    planner = frenet()
    assert planner.name == "frenet" and planner.estimator_name == "exact"
    assert planner.horizon == 20 and planner.dt == 0.2 and planner.device.type == "cpu"
    planner.retune({"estimator": "monte_carlo", "risk_threshold": 0.1})
    assert planner.estimator_name == "monte_carlo" and planner.threshold == 0.1
    assert planner.live_values()["estimator"] == "monte_carlo"


def test_start_above_threshold_minimises_risk():
    planner = frenet()
    state = np.array([0.0, 0.0, 0.0, 0.5, 0.0])
    prediction = cv_prediction(0.0, [[0.7, 0.0]], [[0.0, 0.0]])  # a pedestrian right in front
    result = planner.plan(state, prediction, 0.0)
    diag = result.diagnostics
    assert diag.reason.startswith("every candidate exceeds the risk threshold")
    assert diag.cp_first > SIGMA and diag.steps_over_threshold >= 1
    assert diag.samples_over_threshold == diag.extra["feasible"]  # no candidate is free of risk
    # the plan's summed CP is the least of all plans, the braking one included
    brake = planner.rollout(state, planner.model.brake_controls(state, T, DT))
    brake_cp = planner.collision_probability(brake[None, 1:, :2], _agents(planner, prediction))[0]
    assert result.cp.sum() <= brake_cp.sum() + 1e-9


def _agents(planner, prediction):
    from dra_mppi_ros.planning.agents import prepare_agents

    return prepare_agents(prediction, 0.0, DT, T, [0.0, 0.0], planner.robot_radius, planner._reach, 1e-6,
                          planner.device, planner.dtype)
