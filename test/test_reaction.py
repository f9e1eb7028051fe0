"""Forecasts conditioned on the robot's plan (agents.reaction): the pedestrians' expected reactions shift the means
beyond from_step, DRA-MPPI only, off by default."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from planner_scenes import DT, T, corridor_planner, cv_prediction

from dra_mppi_ros.planning.agents import prepare_agents
from dra_mppi_ros.planning.config import PLANNER_SCHEMA
from dra_mppi_ros.planning.reaction import ReactionModel, agent_states, deviations

CONFIG = PLANNER_SCHEMA.defaults()["agents"]["reaction"]


def model(**changes):
    return ReactionModel(dict(CONFIG, **changes), DT)


def test_off_by_default_and_never_for_vanilla_mppi():
    assert CONFIG["enabled"] is False
    assert corridor_planner().reaction is None
    on = {"agents": {"reaction": {"enabled": True}}}
    assert isinstance(corridor_planner(**on).reaction, ReactionModel)
    assert corridor_planner(planner="vanilla_mppi", **on).reaction is None


def test_agent_states_recover_a_constant_velocity_forecast():
    prediction = cv_prediction(0.0, [[1.0, 2.0], [-3.0, 0.5]], [[1.2, 0.0], [0.0, -0.7]])
    positions, velocities = agent_states(prediction.means, prediction.weights, DT)
    np.testing.assert_allclose(positions, [[1.0, 2.0], [-3.0, 0.5]], atol=1e-12)
    np.testing.assert_allclose(velocities, [[1.2, 0.0], [0.0, -0.7]], atol=1e-12)


def test_a_pedestrian_walking_at_the_robot_steps_aside_and_slows_a_far_one_does_not():
    robot = np.zeros((T, 2))  # the robot stands at the origin
    start = np.array([[3.0, 0.2], [30.0, 0.2]])
    velocity = np.array([[-1.3, 0.0], [-1.3, 0.0]])
    out = deviations(start, velocity, np.full(2, 0.6), robot, DT, 2.0, 2.0, 0.35, 0.5, 1.0)
    near, far = out[0], out[1]
    assert np.all(np.diff(near[:10, 1]) > 0.0)  # sidesteps towards its own side (y > 0), more and more
    assert near[9, 0] > 0.0                     # and falls behind its constant-velocity forecast (slows)
    assert np.abs(far).max() < 1e-4
    # a robot behind the pedestrian weighs lambda, so the same distance pushes less
    behind = deviations(np.array([[3.0, 0.2]]), np.array([[1.3, 0.0]]), np.full(1, 0.6), robot, DT, 2.0, 2.0,
                        0.35, 0.5, 1.0)
    assert np.linalg.norm(behind[0, 3]) < np.linalg.norm(near[3])
    # gain 0: the plain forecast
    assert not deviations(start, velocity, np.full(2, 0.6), robot, DT, 2.0, 2.0, 0.35, 0.5, 0.0).any()


def test_offsets_keep_the_first_steps_and_are_bounded():
    robot, plan = np.zeros(2), np.zeros((T, 2))
    start, velocity, radii = np.array([[2.0, 0.1]]), np.array([[-1.3, 0.0]]), np.full(1, 0.6)
    shifts = model(from_step=5, max_offset=0.3).offsets(start, velocity, radii, robot, plan)
    assert shifts.shape == (1, T, 2)
    assert not shifts[0, :5].any() and shifts[0, 5:].any()
    assert np.linalg.norm(shifts, axis=-1).max() <= 0.3 + 1e-12
    unbounded = model(from_step=0, max_offset=100.0).offsets(start, velocity, radii, robot, plan)
    assert unbounded[0, 0].any() and np.linalg.norm(unbounded, axis=-1).max() > 0.3


def test_condition_moves_the_means_only():
    prediction = cv_prediction(0.0, [[3.0, 0.2], [25.0, 0.0]], [[-1.3, 0.0], [-1.0, 0.0]])
    agents = prepare_agents(prediction, 0.0, DT, T, [0.0, 0.0], 0.3, 40.0, 0.0, torch.device("cpu"), torch.float64)
    moved = model().condition(agents, np.zeros(2), np.zeros((T, 2)))
    shift = (moved.means - agents.means).numpy()
    assert not shift[:, :, :5].any()                 # from_step 5
    assert np.abs(shift[0, :, 5:]).max() > 0.05      # the near pedestrian reacts
    assert np.abs(shift[1]).max() < 1e-3             # the far one hardly
    assert moved.covariances is agents.covariances and moved.weights is agents.weights
    np.testing.assert_array_equal(moved.ids, agents.ids)
    assert model(gain=0.0).condition(agents, np.zeros(2), np.zeros((T, 2))) is agents


def test_the_planner_conditions_on_its_nominal_plan(monkeypatch):
    planner = corridor_planner(agents={"reaction": {"enabled": True}})
    calls = []
    original = ReactionModel.condition

    def spy(self, agents, robot_xy, plan_xy):
        calls.append((np.array(robot_xy), np.array(plan_xy)))
        return original(self, agents, robot_xy, plan_xy)

    monkeypatch.setattr(ReactionModel, "condition", spy)
    state = [0.0, 0.0, 0.0, 1.0, 0.0]
    for i in range(3):
        result = planner.plan(state, cv_prediction(0.2 * i, [[5.0, 0.3]], [[-1.3, 0.0]]), now=0.2 * i)
        assert np.all(np.isfinite(result.command))
    assert len(calls) == 3
    robot_xy, plan_xy = calls[-1]
    np.testing.assert_allclose(robot_xy, [0.0, 0.0])
    assert plan_xy.shape == (T, 2) and plan_xy[-1, 0] > 0.5  # the warm start drives forward


@pytest.mark.parametrize("enabled", [False, True])
def test_a_head_on_pedestrian_is_still_avoided(enabled):
    from planner_scenes import head_on_pedestrian_is_avoided

    head_on_pedestrian_is_avoided(corridor_planner(agents={"reaction": {"enabled": enabled}}))


def test_boxed_in_it_still_brakes():
    """A standing line across the corridor does not step aside in the test (it is not simulated), and the near-term
    steps keep the plain forecast: the robot stops short of it as without the reaction model."""
    from planner_scenes import boxed_in_it_brakes

    boxed_in_it_brakes(corridor_planner(agents={"reaction": {"enabled": True}}))
