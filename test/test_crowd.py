"""The crowd: the paper's two pedestrian models, noise statistics, spawning, respawning, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.task import Scenario

WIDE = Corridor(-1000.0, 1000.0, -1000.0, 1000.0)


def walkers(n, speed=1.2, direction=1.0, **kwargs):
    """n pedestrians on one line far from everything, walking along x."""
    positions = np.stack((np.zeros(n), np.linspace(-500.0, 500.0, n)), axis=1)
    velocities = np.tile([speed * direction, 0.0], (n, 1))
    goals = positions + [900.0 * direction, 0.0]
    return Crowd(positions, velocities, goals, np.full(n, speed), corridor=WIDE, **kwargs)


def test_markov_chain_switches_at_the_configured_rate_on_chain_steps_only():
    crowd = walkers(4000, model="multimodal", switch_probability=0.025, chain_step=0.2, rng=1)
    diagonal_before = crowd.diagonal.copy()
    for k in range(40):  # 10 chain steps of 4 simulator steps
        crowd.step()
        if k % 4 != 0:
            np.testing.assert_array_equal(crowd.diagonal, diagonal_before)  # no switch between chain steps
        diagonal_before = crowd.diagonal.copy()
    trials, switches = crowd.stats["chain_trials"], crowd.stats["chain_switches"]
    rate = switches / trials
    sigma = math.sqrt(0.025 * 0.975 / trials)
    assert abs(rate - 0.025) < 4 * sigma
    # Absorbing: the fraction still horizontal after 10 chain steps is 0.975^10.
    assert abs((~crowd.diagonal).mean() - 0.975 ** 10) < 4 * math.sqrt(0.78 * 0.22 / 4000)


def test_markov_chain_velocity_is_the_paper_b_times_a_constant_preferred_speed():
    crowd = walkers(2, speed=1.5, model="multimodal", switch_probability=1.0, rng=0)
    crowd.directions[1] = -1.0
    crowd.step()
    inv = 1.0 / math.sqrt(2.0)
    np.testing.assert_allclose(crowd.velocities, [[1.5 * inv, 1.5 * inv], [-1.5 * inv, 1.5 * inv]])
    down = walkers(1, speed=1.0, model="multimodal", switch_probability=1.0, diagonal_y_sign=-1, rng=0)
    down.step()
    np.testing.assert_allclose(down.velocities, [[inv, -inv]])


def test_multimodal_pedestrians_ignore_the_robot_as_in_the_papers_equation():
    crowd = Crowd([[5.0, 0.1]], [[-1.2, 0.0]], [[-20.0, 0.1]], [1.2], model="multimodal", switch_probability=0.0)
    for _ in range(40):
        crowd.step(np.array([crowd.positions[0, 0] - 0.5, 0.0]), np.array([2.0, 0.0]))
    np.testing.assert_allclose(crowd.positions[0], [5.0 - 1.2 * 2.0, 0.1])


def test_a_diagonal_walker_at_the_wall_turns_horizontal():
    crowd = Crowd([[0.0, 2.5]], [[1.0, 0.0]], [[40.0, 2.5]], [1.0], model="multimodal", switch_probability=1.0)
    for _ in range(20):
        crowd.step()
    assert crowd.positions[0, 1] == pytest.approx(3.0 - crowd.radius)
    assert not crowd.diagonal[0]
    np.testing.assert_allclose(crowd.velocities[0], [1.0, 0.0])


@pytest.mark.parametrize("model", ["unimodal", "multimodal"])
def test_noise_spread_matches_the_papers_discrete_model(model):
    # Free walkers (no interactions, no switches): the spread about the mean after k noise steps is
    # k (noise_step * s)^2 per axis, as the predictor assumes.
    n, s = 3000, 0.3
    crowd = walkers(n, model=model, noise_std=s, noise_step=0.2, switch_probability=0.0, rng=7)
    crowd.params = crowd.params.__class__(social_factor=0.0, obstacle_factor=0.0)
    start = crowd.positions.copy()
    for _ in range(20):  # 1 s = 5 noise steps
        crowd.step()
    offsets = crowd.positions - start
    expected = 5 * (0.2 * s) ** 2
    for axis in range(2):
        assert abs(offsets[:, axis].var() / expected - 1.0) < 0.1
    # The velocity state is not the noisy one (w has std 0.3 m/s); the unimodal desired force only reacts to
    # the displaced positions, by a few mm/s.
    np.testing.assert_allclose(crowd.velocities, np.tile([1.2, 0.0], (n, 1)), atol=1e-3)


def test_noise_step_must_be_a_multiple_of_the_simulator_step():
    with pytest.raises(ConfigError, match="noise_step"):
        walkers(1, noise_step=0.07)
    with pytest.raises(ConfigError, match="model"):
        walkers(1, model="bimodal")


def test_scenario_crowd_spawns_on_both_sides_ahead_of_the_robot():
    scenario = Scenario.from_dict({"pedestrians": {"count": 12}})
    crowd = Crowd.from_scenario(scenario, rng=3)
    forward = crowd.directions > 0
    assert forward.sum() == 6
    assert np.all((crowd.positions[forward, 0] >= 3.0) & (crowd.positions[forward, 0] <= 15.0))
    assert np.all((crowd.positions[~forward, 0] >= 10.0) & (crowd.positions[~forward, 0] <= 40.0))
    assert np.all(np.abs(crowd.positions[:, 1]) <= 3.0 - 0.6)
    np.testing.assert_array_equal(crowd.goals[:, 0], np.where(forward, 40.0, -5.0))  # the opposing side
    gaps = np.linalg.norm(crowd.positions[:, None] - crowd.positions[None], axis=-1) + np.eye(12) * 99
    assert gaps.min() >= 1.0
    speeds = crowd.preferred_speeds
    assert np.all((speeds >= 0.8) & (speeds <= 1.8)) and len(np.unique(speeds)) == 12


def test_arrivals_reenter_at_their_end_as_new_pedestrians_keeping_the_density():
    scenario = Scenario.from_dict({"pedestrians": {"count": 8}})
    crowd = Crowd.from_scenario(scenario, rng=5)
    first_ids = set(crowd.ids.tolist())
    for _ in range(1200):  # 60 s: everybody crosses the 45 m corridor at least once
        crowd.step()
        assert crowd.count == 8
    assert crowd.stats["arrivals"] >= 8
    assert len(first_ids & set(crowd.ids.tolist())) < 8  # new ids for new pedestrians
    assert len(set(crowd.ids.tolist())) == 8
    leaving = Crowd.from_scenario(Scenario.from_dict({"pedestrians": {"count": 8, "spawn": {"respawn": False}}}),
                                  rng=5)
    for _ in range(1200):
        leaving.step()
    assert leaving.count == 0


def test_same_seed_same_crowd_different_seed_different_crowd():
    scenario = Scenario.from_dict({"pedestrians": {"count": 8}})

    def trajectory(seed):
        crowd = Crowd.from_scenario(scenario, rng=seed)
        out = []
        for k in range(100):
            crowd.step(np.array([0.1 * k, 0.0]), np.array([2.0, 0.0]))
            out.append(crowd.positions.copy())
        return np.array(out)

    np.testing.assert_array_equal(trajectory(11), trajectory(11))
    assert not np.allclose(trajectory(11), trajectory(12))


def test_snapshot_reports_ground_truth():
    crowd = walkers(3)
    crowd.step()
    snap = crowd.snapshot()
    assert snap.stamp == pytest.approx(0.05) and [a.id for a in snap.agents] == [0, 1, 2]
    np.testing.assert_allclose(snap.agents[1].position, crowd.positions[1])
    assert snap.agents[0].radius == 0.3 and snap.agents[0].position_covariance is None


def test_bad_spawn_config_names_the_key():
    with pytest.raises(ConfigError, match="pedestrians.spawn.*forward_fractoin"):
        Crowd.from_scenario(Scenario.from_dict({"pedestrians": {"spawn": {"forward_fractoin": 0.5}}}))
    with pytest.raises(ConfigError, match="simulator.*gamma"):
        Crowd.from_scenario(Scenario.from_dict({"simulator": {"gamma": -1.0}}))
