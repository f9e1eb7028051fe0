"""SH-MPC (planner: sh_mpc) in the closed-loop scenes of the MPPI tests, its solver fallback and bad inputs.

IPOPT's wall-clock limit is raised in these tests (``max_time``) so that the result does not depend on the
machine's load: the iteration limit alone bounds the solver, and every run is the same.
"""

from __future__ import annotations

import numpy as np
import pytest
from planner_scenes import (
    COMBINED_RADIUS,
    SIGMA,
    boxed_in_it_brakes,
    closed_loop,
    corridor_planner,
    cv_prediction,
    head_on_pedestrian_is_avoided,
)

from dra_mppi_ros.planning import STATUS_BRAKING, STATUS_OK
from dra_mppi_ros.planning.config import validate_planner_config
from dra_mppi_ros.planning.registry import estimator_name_for
from dra_mppi_ros.planning.sh_mpc import removable_scenarios

pytest.importorskip("casadi")


def sh_mpc(**overrides):
    sh = dict({"max_time": 5.0}, **overrides.pop("sh_mpc", {}))
    return corridor_planner(planner="sh_mpc", sh_mpc=sh, **overrides)


def test_empty_corridor_tracks_centreline_at_reference_speed():
    log = closed_loop(sh_mpc(), 45)
    late = log["states"][25:]
    assert np.abs(late[:, 3] - 2.0).max() < 0.4
    assert abs(late[:, 3].mean() - 2.0) < 0.15
    assert np.abs(late[:, 1]).max() < 0.3
    assert np.abs(late[:, 2]).max() < 0.2
    assert log["states"][-1, 0] > 15.0
    assert all(r.status == STATUS_OK and r.diagnostics.extra["solver_status"] == "Solve_Succeeded"
               for r in log["results"])


def test_static_pedestrian_on_path_is_passed_below_threshold():
    log = closed_loop(sh_mpc(), 45, pedestrians=[[8.0, 0.0]])
    assert max(log["cp_first"]) <= SIGMA
    assert all(r.diagnostics.cp_max <= SIGMA for r in log["results"][3:])  # applied plans below sigma
    # the scenario program keeps ~2-3 prediction std of clearance (MPPI's test: + 0.2 m)
    assert log["min_distance"] > COMBINED_RADIUS + 0.1
    assert log["states"][-1, 0] > 14.0  # got past
    assert abs(log["states"][-1, 1]) < 0.5  # and back to the centreline
    assert not any(r.diagnostics.extra["fallback"] for r in log["results"])


def test_head_on_pedestrian_is_avoided():
    head_on_pedestrian_is_avoided(sh_mpc())


def test_boxed_in_by_pedestrians_it_brakes():
    log = boxed_in_it_brakes(sh_mpc())
    assert all(r.diagnostics.cp_max <= SIGMA for r in log["results"][5:])


# ---------------------------------------------------------------------------------------------- fallback
def test_solver_failure_brakes_with_the_reason():
    planner = sh_mpc(sh_mpc={"max_iter": 1, "accept_inexact": False})
    state = np.array([0.0, 0.0, 0.0, 1.5, 0.0])
    result = planner.plan(state, cv_prediction(0.0, [[5.0, 0.0]], [[0.0, 0.0]]), 0.0)
    assert result.status == STATUS_BRAKING
    assert "solver failed (Maximum_Iterations_Exceeded" in result.diagnostics.reason
    assert "braking (fallback)" in result.diagnostics.reason
    assert result.diagnostics.extra["fallback"] is True
    np.testing.assert_allclose(result.command, planner.brake_command(state))
    assert result.diagnostics.cp_first >= 0.0  # the braking plan's CP is reported

    def broken(**kwargs):
        raise RuntimeError("injected")

    planner._solver = planner._solver_warm = broken
    result = planner.plan(state, None, 0.0)
    assert result.status == STATUS_BRAKING and "solver raised RuntimeError: injected" in result.diagnostics.reason
    np.testing.assert_allclose(result.command, planner.brake_command(state))


def test_an_inexact_feasible_iterate_is_used_and_said_so():
    # the cold start is dynamically feasible, so an iterate stopped after 3 iterations is too
    planner = sh_mpc(sh_mpc={"max_iter": 3})
    result = planner.plan([0.0, 0.0, 0.0, 1.5, 0.0], None, 0.0)
    extra = result.diagnostics.extra
    assert extra["solver_status"] == "Maximum_Iterations_Exceeded" and extra["iterations"] == 3
    assert result.status == STATUS_OK and "feasible iterate used" in result.diagnostics.reason
    assert extra["violation"] <= 1e-3 and not extra["fallback"]
    strict = sh_mpc(sh_mpc={"max_iter": 3, "accept_inexact": False}).plan([0.0, 0.0, 0.0, 1.5, 0.0], None, 0.0)
    assert strict.status == STATUS_BRAKING and strict.diagnostics.extra["fallback"]


# ---------------------------------------------------------------------------------------------- inputs, config
def test_nan_agent_is_dropped_and_counted():
    prediction = cv_prediction(0.0, [[5.0, 0.0], [7.0, 1.0], [9.0, -1.0]], np.zeros((3, 2)))
    prediction.means[1, 0, 4, 0] = np.nan
    prediction.covariances[2, 0, 0, 1, 1] = np.inf
    result = sh_mpc().plan([0.0, 0.0, 0.0, 1.0, 0.0], prediction, 0.0)
    assert result.diagnostics.dropped_agents == 2 and result.diagnostics.num_agents == 1
    assert "dropped 2 invalid agent(s)" in result.diagnostics.reason
    assert np.all(np.isfinite(result.command)) and np.all(np.isfinite(result.states))
    everything_bad = cv_prediction(0.0, [[5.0, 0.0]], [[0.0, 0.0]])
    everything_bad.weights[:] = np.nan
    result = sh_mpc().plan([0.0, 0.0, 0.0, 1.0, 0.0], everything_bad, 0.0)
    assert result.diagnostics.dropped_agents == 1 and np.all(np.isfinite(result.command))


def test_mixture_prediction_constrains_every_mode():
    # one agent, two modes: straight on the path, or moving up off it; the plan must respect both
    straight = cv_prediction(0.0, [[6.0, 0.0]], [[-1.0, 0.0]])
    up = cv_prediction(0.0, [[6.0, 0.0]], [[-0.7, 0.7]])
    means = np.concatenate([straight.means, up.means], axis=1)
    covs = np.concatenate([straight.covariances, up.covariances], axis=1)
    mixture = type(straight)([0], [0.3], means, covs, [[0.6, 0.4]], straight.dt, stamp=0.0)
    planner = sh_mpc()
    state = np.array([0.0, 0.0, 0.0, 1.5, 0.0])
    for _ in range(4):
        result = planner.plan(state, mixture, 0.0)
    assert result.status == STATUS_OK and result.diagnostics.num_agents == 1
    assert result.diagnostics.cp_max <= SIGMA
    assert result.diagnostics.extra["constraints"] > 20  # both modes give half-spaces over the horizon


def test_removal_count_meets_the_sample_and_discard_bound():
    removed, bound = removable_scenarios(500, 0.05, 1e-3, 2)
    assert 0 < removed < 25 and bound <= 1e-3
    assert removable_scenarios(500, 0.05, 1e-3, 2)[0] < removable_scenarios(2000, 0.05, 1e-3, 2)[0]
    from scipy.special import comb
    from scipy.stats import binom

    assert comb(removed + 2, removed + 1) * binom.cdf(removed + 2, 500, 0.05) > 1e-3  # one more breaks it
    assert removable_scenarios(20, 0.05, 1e-3, 2)[0] == 0  # too few scenarios: nothing may be removed


def test_config_and_registry():
    cfg = validate_planner_config({"planner": "sh_mpc"})
    assert cfg["horizon"] == 20 and cfg["dt"] == 0.2 and cfg["risk_threshold"] == 0.05
    assert estimator_name_for(cfg) == ""
    planner = sh_mpc()
    assert planner.name == "sh_mpc" and planner.estimator_name == "" and planner.num_samples == 500
    assert planner.horizon == 20 and planner.dt == 0.2 and planner.device.type == "cpu"
    assert planner.live_values()["risk_threshold"] == 0.05
    planner.retune({"risk_threshold": 0.1})
    assert planner.removed > removable_scenarios(500, 0.05, 1e-3, 2)[0]
