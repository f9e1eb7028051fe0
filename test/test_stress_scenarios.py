"""The stress suite and the open-space scenarios (config/scenarios/stress_*.yaml, open_*.yaml): each loads,
spawns its crowd, and has what its name promises."""

from __future__ import annotations

import numpy as np
import pytest

from dra_mppi_ros.configuration import config_path
from dra_mppi_ros.simulation.closed_loop import simulator_config_for
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.task import Scenario, planner_config_for

STRESS = ["stress_headon_12", "stress_dense_16", "stress_dense_20", "stress_fast_12", "stress_oblivious_12",
          "stress_narrow_8", "stress_multimodal_12"]
OPEN = ["open_circle_crossing_5", "open_circle_crossing_15", "open_parallel_traffic_10"]


def load(name):
    return Scenario.from_yaml(config_path("scenarios/%s.yaml" % name))


@pytest.mark.parametrize("name", STRESS + OPEN)
def test_scenario_loads_and_spawns_its_count(name):
    scenario = load(name)
    assert scenario.data["name"] == name
    for seed in (0, 1):
        crowd = Crowd.from_scenario(scenario, simulator_config_for(scenario), seed)
        assert crowd.count == scenario.data["pedestrians"]["count"]
        crowd.step(scenario.start[:2], np.zeros(2))
        assert np.isfinite(crowd.positions).all()


def test_stress_scenarios_are_what_their_names_say():
    directions = Crowd.from_scenario(load("stress_headon_12"), {}, 0).directions
    assert np.all(directions < 0)  # every pedestrian walks towards the robot
    assert {n: load(n).data["pedestrians"]["count"] for n in ("stress_dense_16", "stress_dense_20")} == {
        "stress_dense_16": 16, "stress_dense_20": 20}
    fast = load("stress_fast_12")
    assert fast.data["pedestrians"]["preferred_speed_mean"] == 1.6
    assert Crowd.from_scenario(fast, {}, 0).preferred_speeds.min() >= 1.2
    assert simulator_config_for(load("stress_oblivious_12"))["robot_force_factor"] == 0.0
    assert simulator_config_for(load("corridor_12_unimodal"))["robot_force_factor"] == 1.0
    narrow = load("stress_narrow_8").data["corridor"]
    assert narrow["y_max"] - narrow["y_min"] == 4.0
    multi = load("stress_multimodal_12")
    assert multi.data["pedestrians"]["model"] == "multimodal"
    assert multi.data["perception"]["predictor"] == "markov_chain"


@pytest.mark.parametrize("name", OPEN)
def test_open_space_scenarios_are_crowdnav_style(name):
    scenario = load(name)
    assert scenario.data["corridor"]["walls"] is False
    assert scenario.path_length == 12.0
    config = planner_config_for(scenario)
    assert config["boundary"]["y_min"] is None and config["boundary"]["y_max"] is None
    assert config["reference"]["path"] == [[0.0, 0.0], [12.0, 0.0]]  # the straight line to the goal
    assert config["robot"]["v_max"] == config["cost"]["v_ref"] == 1.0
