"""agents.covariance_hold_step: the planner's risk holds the forecast covariances beyond a step at that step's;
the means, the other steps and vanilla MPPI are unchanged; off by default and in the paper configuration."""

from __future__ import annotations

import numpy as np
import torch
from planner_scenes import DT, T, corridor_planner, cv_prediction

from dra_mppi_ros.configuration import config_path, load_yaml
from dra_mppi_ros.planning.agents import hold_covariances, prepare_agents
from dra_mppi_ros.planning.config import PLANNER_SCHEMA
from dra_mppi_ros.risk import joint_collision_probability


def agents():
    prediction = cv_prediction(0.0, [[6.0, 0.4], [9.0, -1.0]], [[-1.0, 0.0], [0.0, 0.5]])
    return prepare_agents(prediction, 0.0, DT, T, [0.0, 0.0], 0.3, 100.0, 0.0, torch.device("cpu"), torch.float64)


def test_off_by_default_and_in_the_paper_configuration():
    assert PLANNER_SCHEMA.defaults()["agents"]["covariance_hold_step"] is None  # measured, off (rounds 15-16)
    assert load_yaml(config_path("planner_paper.yaml"))["agents"]["covariance_hold_step"] is None  # the paper


def test_the_steps_beyond_the_hold_take_its_covariance_and_nothing_else_changes():
    before = agents()
    held = hold_covariances(before, 5)
    cov, cov0 = held.covariances.numpy(), before.covariances.numpy()
    np.testing.assert_array_equal(cov[:, :, :5], cov0[:, :, :5])  # steps 1..5 as predicted
    for t in range(5, T):
        np.testing.assert_array_equal(cov[:, :, t], cov0[:, :, 4])  # steps 6..T: step 5's
    assert np.all(cov0[:, :, 19, 0, 0] > cov0[:, :, 4, 0, 0])  # the forecast's spread did grow
    np.testing.assert_array_equal(held.means.numpy(), before.means.numpy())
    np.testing.assert_array_equal(held.ids, before.ids)
    np.testing.assert_array_equal(before.covariances.numpy(), cov0)  # the input is not modified
    assert hold_covariances(before, T) is before  # no step beyond the horizon's last: nothing to hold


CROSSING = ([[6.5, -3.0]], [[0.0, 0.9]])  # a pedestrian crossing the path 6-7 m ahead: the far steps only
STATE = np.array([0.0, 0.0, 0.0, 1.5, 0.0])


def plan_cp_and_exact(hold):
    planner = corridor_planner(seed=3, agents={"covariance_hold_step": hold})
    prediction = cv_prediction(0.0, *CROSSING)
    result = planner.plan(STATE, prediction, now=0.0)
    forecast = prepare_agents(prediction, 0.0, DT, T, STATE[:2], 0.3, 100.0, 0.0, torch.device("cpu"),
                              torch.float64)
    positions = torch.as_tensor(result.states[None, 1:, :2])
    exact = {h: joint_collision_probability(positions, a.means, a.covariances, a.weights, a.radii,
                                            method="exact", dtype=torch.float64)[0].numpy()
             for h, a in ((None, forecast), (5, hold_covariances(forecast, 5)))}
    return result.cp, exact


def test_dra_mppi_plans_on_the_held_covariances():
    for hold in (None, 5):
        cp, exact = plan_cp_and_exact(hold)
        assert cp[5:].max() > 1e-3  # the plan meets the crossing at the far steps
        np.testing.assert_allclose(cp, exact[hold], atol=2e-5)  # the planner's CP: the held forecast's
        assert np.abs(exact[5][5:] - exact[None][5:]).max() > 1e-3  # which differs from the forecast's there
        np.testing.assert_allclose(exact[5][:5], exact[None][:5], atol=1e-12)  # and nowhere else


def test_vanilla_mppi_is_not_affected():
    kwargs = dict(planner="vanilla_mppi", seed=3)
    off = corridor_planner(agents={"covariance_hold_step": None}, **kwargs)
    held = corridor_planner(agents={"covariance_hold_step": 5}, **kwargs)
    prediction = cv_prediction(0.0, *CROSSING)
    np.testing.assert_array_equal(off.plan(STATE, prediction, now=0.0).states,
                                  held.plan(STATE, prediction, now=0.0).states)
