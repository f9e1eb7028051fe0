"""Open space (``corridor.walls: false``), the circle-crossing spawn pattern, the robot's force on pedestrians
(``simulator.robot_force_factor``), and the schema errors of the new keys (key and file named)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError, config_path, load_yaml
from dra_mppi_ros.simulation.checks import load_scenario
from dra_mppi_ros.simulation.closed_loop import run_episode
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.simulation.social_force import SocialForceParameters
from dra_mppi_ros.task import Scenario, planner_config_for

CIRCLE = config_path("scenarios/open_circle_crossing_15.yaml")
PARALLEL = config_path("scenarios/open_parallel_traffic_10.yaml")


def scenario_data(path):
    return copy.deepcopy(load_yaml(path))


def test_open_space_has_no_walls_for_planner_or_pedestrians():
    scenario = Scenario.from_yaml(PARALLEL)
    assert scenario.data["corridor"]["walls"] is False
    boundary = planner_config_for(scenario)["boundary"]
    assert boundary["y_min"] is None and boundary["y_max"] is None
    walled = Scenario.from_yaml(config_path("scenarios/corridor_8_unimodal.yaml"))
    assert planner_config_for(walled)["boundary"]["y_min"] == -3.0
    # A walker heading out of the band keeps going (no wall force, no projection back).
    for walls, expect_outside in ((False, True), (True, False)):
        corridor = Corridor(-10.0, 10.0, -1.5, 1.5, walls)
        crowd = Crowd([[0.0, 1.0]], [[0.0, 1.0]], [[0.0, 20.0]], [1.0], corridor=corridor)
        for _ in range(40):
            crowd.step()
        assert (crowd.positions[0, 1] > 1.5) == expect_outside
    assert np.isinf(Corridor(walls=False).wall_distance(np.zeros((3, 2)))).all()


def test_circle_crossing_starts_on_the_circle_clear_of_the_robot_and_walks_to_the_antipode():
    scenario = Scenario.from_yaml(CIRCLE)
    centre = 0.5 * (scenario.start[:2] + scenario.goal)
    spawn = scenario.data["pedestrians"]["spawn"]
    for seed in range(5):
        crowd = Crowd.from_scenario(scenario, {}, seed)
        assert crowd.count == 15
        radius = np.linalg.norm(crowd.positions - centre, axis=1)
        assert np.all(np.abs(radius - spawn["circle_radius"]) <= spawn["circle_noise"] * math.sqrt(2) + 1e-9)
        np.testing.assert_allclose(crowd.goals, 2 * centre - crowd.positions)
        for point in (scenario.start[:2], scenario.goal):
            assert np.linalg.norm(crowd.positions - point, axis=1).min() >= spawn["robot_clearance"]
        gaps = np.linalg.norm(crowd.positions[:, None] - crowd.positions[None], axis=2) + 1e9 * np.eye(15)
        assert gaps.min() >= spawn["min_separation"]
        # initial velocities point at the goals
        heading = crowd.velocities / np.linalg.norm(crowd.velocities, axis=1, keepdims=True)
        to_goal = crowd.goals - crowd.positions
        np.testing.assert_allclose(heading, to_goal / np.linalg.norm(to_goal, axis=1, keepdims=True), atol=1e-12)


def test_circle_crossing_arrivals_turn_round_and_keep_their_id():
    scenario = Scenario.from_yaml(config_path("scenarios/open_circle_crossing_5.yaml"))
    crowd = Crowd.from_scenario(scenario, {}, 3)
    ids = crowd.ids.copy()
    for _ in range(int(16.0 / crowd.dt)):  # 12 m across at ~1 m/s: everyone has arrived once
        crowd.step()
    assert crowd.stats["arrivals"] >= 5
    np.testing.assert_array_equal(crowd.ids, ids)
    centre = 0.5 * (scenario.start[:2] + scenario.goal)
    assert np.linalg.norm(crowd.positions - centre, axis=1).max() < 8.0  # nobody walked off


def test_circle_capacity_and_key_errors_name_key_and_file(tmp_path):
    data = scenario_data(CIRCLE)
    data["pedestrians"]["count"] = 80
    path = tmp_path / "too_many.yaml"
    path.write_text(__import__("yaml").safe_dump(data))
    with pytest.raises(ConfigError, match=r"too_many\.yaml: pedestrians\.count: 80 .*circle_radius"):
        load_scenario(path)
    bad = [
        (("pedestrians", "spawn", "pattern"), "spiral", r"pedestrians\.spawn\.pattern"),
        (("pedestrians", "spawn", "circle_radius"), -1.0, r"pedestrians\.spawn\.circle_radius"),
        (("corridor", "walls"), "no", r"corridor\.walls"),
        (("simulator", "robot_force_factor"), -1.0, r"simulator\.robot_force_factor"),
        (("simulator", "robot_forcefactor"), 0.0, r"simulator\.robot_forcefactor"),
        (("pedestrians", "model"), "multimodal", r"pedestrians\.model.*circle_crossing"),
    ]
    for keys, value, message in bad:
        data = scenario_data(CIRCLE)
        node = data
        for key in keys[:-1]:
            node = node.setdefault(key, {})
        node[keys[-1]] = value
        path = tmp_path / ("bad_%s.yaml" % keys[-1])
        path.write_text(__import__("yaml").safe_dump(data))
        with pytest.raises(ConfigError, match=r"bad_%s\.yaml.*%s" % (keys[-1], message)):
            load_scenario(path)


def head_on_pair(robot_force_factor):
    """One pedestrian walking at a robot that drives towards it: the pedestrian's lateral drift after 3 s."""
    params = SocialForceParameters(robot_force_factor=robot_force_factor)
    crowd = Crowd([[6.0, 0.05]], [[-1.2, 0.0]], [[-30.0, 0.05]], [1.2], corridor=Corridor(-50, 50, -50, 50),
                  params=params)
    robot = np.array([0.0, 0.0])
    for _ in range(60):
        crowd.step(robot, np.array([1.0, 0.0]))
        robot = robot + [0.05, 0.0]
    return abs(crowd.positions[0, 1] - 0.05)


def test_robot_force_factor_zero_makes_pedestrians_oblivious():
    assert head_on_pair(1.0) > 0.3  # avoids the robot
    assert head_on_pair(0.0) < 1e-9  # walks straight at it
    assert 1e-9 < head_on_pair(0.5) < head_on_pair(1.0)


def test_open_space_run_records_a_scoreable_bag(tmp_path):
    from dra_mppi_ros.evaluation.config import load_scoring_config
    from dra_mppi_ros.evaluation.scoring import score_bag

    data = scenario_data(config_path("scenarios/open_circle_crossing_5.yaml"))
    data["timeout"] = 3.0
    bag = str(tmp_path / "open.bag")
    outcome = run_episode(Scenario.from_dict(data), seed=1, bag_path=bag)
    assert outcome.outcome == "timeout" and outcome.sim_steps == 61
    score = score_bag(bag, load_scoring_config())
    assert score.error == "" and score.outcome == "timeout" and score.pedestrians == 5
