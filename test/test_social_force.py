"""Social force model: pedsim's force terms against a scalar reference, and the crowd behaviours they produce."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.simulation.social_force import (
    SocialForceParameters,
    desired_forces,
    social_forces,
    wall_forces,
)
from dra_mppi_ros.task import Scenario

PARAMS = SocialForceParameters()


def pedsim_pair_force(p_i, v_i, p_j, v_j, params=PARAMS):
    """Scalar port of libpedsim's ``Tagent::socialForce`` loop body for one pair (the reference)."""
    dx, dy = p_j[0] - p_i[0], p_j[1] - p_i[1]
    dist = math.hypot(dx, dy)
    ex, ey = dx / dist, dy / dist
    tx = params.lambda_importance * (v_i[0] - v_j[0]) + ex
    ty = params.lambda_importance * (v_i[1] - v_j[1]) + ey
    tlen = math.hypot(tx, ty)
    tx, ty = tx / tlen, ty / tlen
    theta = math.atan2(ey, ex) - math.atan2(ty, tx)  # angleTo: other's polar angle minus this one's
    while theta > math.pi:
        theta -= 2 * math.pi
    while theta <= -math.pi:
        theta += 2 * math.pi
    b = params.gamma * tlen
    f_vel = -math.exp(-dist / b - (params.n_prime * b * theta) ** 2)
    f_ang = -(1.0 if theta >= 0 else -1.0) * math.exp(-dist / b - (params.n * b * theta) ** 2)
    return np.array([f_vel * tx + f_ang * -ty, f_vel * ty + f_ang * tx])


def test_social_force_matches_the_pedsim_formula_pair_by_pair():
    rng = np.random.default_rng(0)
    p = rng.uniform(-3, 3, size=(6, 2))
    v = rng.uniform(-1.5, 1.5, size=(6, 2))
    got = social_forces(p, v, p, v, PARAMS, same_agent=np.eye(6, dtype=bool))
    for i in range(6):
        expected = sum(pedsim_pair_force(p[i], v[i], p[j], v[j]) for j in range(6) if j != i)
        np.testing.assert_allclose(got[i], expected, rtol=1e-10, atol=1e-12)


def test_social_force_repels_and_ignores_far_or_coincident_agents():
    p = np.array([[0.0, 0.0]])
    force = social_forces(p, np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.zeros((1, 2)), PARAMS)
    assert force[0, 0] < 0.0  # pushed away from the agent at +x
    far = social_forces(p, np.zeros((1, 2)), np.array([[10.5, 0.0]]), np.zeros((1, 2)), PARAMS)
    same = social_forces(p, np.zeros((1, 2)), p.copy(), np.zeros((1, 2)), PARAMS)
    np.testing.assert_array_equal(far, 0.0)
    np.testing.assert_array_equal(same, 0.0)
    assert np.all(np.isfinite(same))


def test_robot_distance_scale_strengthens_the_robot_force():
    p, v = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    robot_p, robot_v = np.array([[4.0, 0.3]]), np.array([[-2.0, 0.0]])
    plain = social_forces(p, v, robot_p, robot_v, PARAMS, other_distance_scale=np.array([1.0]))
    scaled = social_forces(p, v, robot_p, robot_v, PARAMS, other_distance_scale=np.array([5.0]))
    assert np.linalg.norm(scaled) > 2.0 * np.linalg.norm(plain) > 0.0


def test_desired_and_wall_forces_match_their_formulas():
    force = desired_forces(np.array([[0.0, 0.0]]), np.array([[0.5, 0.0]]), np.array([[3.0, 4.0]]),
                           np.array([1.0]), 0.5)
    np.testing.assert_allclose(force, [[(0.6 - 0.5) / 0.5, 0.8 / 0.5]])
    walls = wall_forces(np.array([[0.0, 2.0], [0.0, -2.5]]), -3.0, 3.0, 0.3, PARAMS)
    np.testing.assert_allclose(walls[:, 0], 0.0)
    np.testing.assert_allclose(walls[:, 1], [-math.exp(-(1.0 - 0.3) / 0.2), math.exp(-(0.5 - 0.3) / 0.2)])


def test_parameters_reject_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="gama"):
        SocialForceParameters.from_config({"gama": 0.3})
    with pytest.raises(ConfigError, match="relaxation_time"):
        SocialForceParameters.from_config({"relaxation_time": 0.0})
    assert SocialForceParameters.from_config({}) == SocialForceParameters()


# ---- behaviours -----------------------------------------------------------------------------------------
def test_two_pedestrians_walking_head_on_pass_without_overlapping():
    crowd = Crowd([[0.0, 0.0], [12.0, 0.0]], [[1.3, 0.0], [-1.3, 0.0]], [[30.0, 0.0], [-20.0, 0.0]], [1.3, 1.3])
    closest = np.inf
    for _ in range(240):
        crowd.step()
        closest = min(closest, float(np.linalg.norm(crowd.positions[0] - crowd.positions[1])))
    assert closest >= 2 * crowd.radius
    assert crowd.positions[0, 0] > 12.0 and crowd.positions[1, 0] < 0.0  # they passed each other
    np.testing.assert_allclose(np.linalg.norm(crowd.velocities, axis=1), 1.3, atol=0.05)  # back to walking


def test_a_lone_pedestrian_relaxes_to_its_preferred_speed():
    crowd = Crowd([[0.0, 0.0]], [[0.0, 0.0]], [[200.0, 0.0]], [1.1])
    speeds = []
    for _ in range(100):
        crowd.step()
        speeds.append(np.linalg.norm(crowd.velocities[0]))
    # Semi-implicit Euler of dv/dt = (v0 - v) / tau: v_k = v0 (1 - (1 - dt/tau)^k).
    k = np.arange(1, 101)
    np.testing.assert_allclose(speeds, 1.1 * (1.0 - (1.0 - 0.05 / 0.5) ** k), rtol=1e-9)
    assert abs(speeds[-1] - 1.1) < 1e-3


def test_pedestrians_move_out_of_the_way_of_a_robot_driving_at_them():
    def run(with_robot):
        crowd = Crowd([[10.0, 0.2]], [[-1.3, 0.0]], [[-20.0, 0.2]], [1.3])
        robot = np.array([0.0, 0.0])
        lateral = 0.0
        while crowd.positions[0, 0] > robot[0]:
            crowd.step(robot if with_robot else None, np.array([2.0, 0.0]))
            robot = robot + np.array([2.0, 0.0]) * crowd.dt
            lateral = max(lateral, float(crowd.positions[0, 1]))
        return lateral

    assert run(with_robot=False) == pytest.approx(0.2, abs=1e-3)
    assert run(with_robot=True) > 0.2 + 0.3  # stepped aside, away from the robot's line


def test_no_pedestrian_crosses_a_wall():
    # One pedestrian heading into the wall at 45 degrees, and a dense noisy crowd over a minute.
    lone = Crowd([[0.0, 2.0]], [[1.0, 1.0]], [[10.0, 12.0]], [1.4])
    for _ in range(200):
        lone.step()
        assert lone.positions[0, 1] <= 3.0 - lone.radius + 1e-12
    assert lone.positions[0, 1] > 2.0  # it does get to the wall and walks along it
    scenario = Scenario.from_dict({"pedestrians": {"count": 12}})
    crowd = Crowd.from_scenario(scenario, rng=4)
    corridor = Corridor.from_scenario(scenario)
    for k in range(1200):
        crowd.step(np.array([0.1 * k, 0.0]), np.array([2.0, 0.0]))
        assert np.all(corridor.wall_distance(crowd.positions) >= crowd.radius - 1e-12)
    assert crowd.stats["arrivals"] > 0


def _random_crowd(rng, n: int, walls: bool, params: SocialForceParameters) -> Crowd:
    positions = np.column_stack([rng.uniform(0.0, 12.0, n), rng.uniform(-2.7, 2.7, n)])
    if n > 2:
        positions[1] = positions[0]  # two pedestrians at the same position exert nothing on each other
        positions[2] = positions[0] + [20.0, 0.0]  # beyond the neighbour range of some
    velocities = rng.normal(0.0, 1.0, size=(n, 2))
    goals = positions + rng.normal(0.0, 5.0, size=(n, 2))
    if n > 3:
        goals[3] = positions[3]  # standing on its goal: no desired direction
    speeds = rng.uniform(0.8, 1.8, n)
    corridor = Corridor(-5.0, 40.0, -3.0, 3.0, walls)
    return Crowd(positions, velocities, goals, speeds, dt=0.05, corridor=corridor, params=params, noise_std=0.0,
                 rng=0)


@pytest.mark.parametrize("factor,scale,walls", [(1.0, 1.0, True), (0.0, 1.0, True), (0.5, 5.0, False),
                                                (1.0, 2.0, False)])
def test_compiled_update_matches_the_numpy_model(factor, scale, walls):
    """The compiled velocity update (simulation/social_force_kernel.py) is the numpy functions' model: the same
    velocities to 1e-12 over random crowds, with and without the robot, with its force factor and distance scale,
    with and without walls; a crowd without numba takes the numpy path."""
    from dra_mppi_ros.simulation.social_force_kernel import compiled_update

    if compiled_update() is None:
        pytest.skip("numba is not available: the crowd runs the numpy path only")
    params = SocialForceParameters.from_config(dict(robot_force_factor=factor, robot_distance_scale=scale,
                                                    neighbor_range=8.0))
    rng = np.random.default_rng(11)
    moved = 0.0
    for trial in range(60):
        n = int(rng.integers(1, 22))
        fast, slow = (_random_crowd(np.random.default_rng(trial), n, walls, params) for _ in range(2))
        slow.compiled = False
        robot = (rng.uniform(0.0, 12.0), rng.uniform(-2.0, 2.0)) if trial % 4 else None
        robot_v = rng.normal(size=2) if trial % 3 else None
        start = fast.velocities.copy()
        for _ in range(5):
            fast.step(robot, robot_v)
            slow.step(robot, robot_v)
            np.testing.assert_allclose(fast.velocities, slow.velocities, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(fast.positions, slow.positions, rtol=1e-12, atol=1e-12)
        moved = max(moved, float(np.max(np.abs(fast.velocities - start), initial=0.0)))
    assert moved > 0.1  # the forces changed the velocities: the comparison compared something
