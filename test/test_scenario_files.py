"""The paper's scenarios in config/scenarios: valid, the geometry of the paper, consistent with their predictors."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError, config_path
from dra_mppi_ros.prediction import PREDICTOR_NAMES
from dra_mppi_ros.task import Scenario

SCENARIOS = {
    "corridor_4_unimodal": (4, "unimodal", "constant_velocity"),
    "corridor_8_unimodal": (8, "unimodal", "constant_velocity"),
    "corridor_12_unimodal": (12, "unimodal", "constant_velocity"),
    "corridor_8_multimodal": (8, "multimodal", "markov_chain"),
}
FOLDER = os.path.dirname(config_path(os.path.join("scenarios", "corridor_4_unimodal.yaml")))


def test_the_folder_holds_the_papers_scenarios():
    names = {os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(FOLDER, "*.yaml"))}
    assert set(SCENARIOS) <= names


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_file_matches_the_paper(name):
    count, model, predictor = SCENARIOS[name]
    scenario = Scenario.from_yaml(os.path.join(FOLDER, name + ".yaml"))
    data = scenario.data
    assert data["name"] == name
    peds = data["pedestrians"]
    assert (peds["count"], peds["model"], data["perception"]["predictor"]) == (count, model, predictor)
    assert predictor in PREDICTOR_NAMES
    assert data["corridor"]["y_max"] - data["corridor"]["y_min"] == 6.0
    assert scenario.start[1] == pytest.approx((data["corridor"]["y_max"] + data["corridor"]["y_min"]) / 2)
    assert scenario.path_length == pytest.approx(35.0) and data["robot"]["v_ref"] == 2.0
    assert (data["sim_rate"], data["control_rate"], peds["radius"], peds["noise_std"]) == (20.0, 5.0, 0.3, 0.3)
    assert data["perception"]["use_tracker"]
    assert scenario.collision_distance == pytest.approx(0.6)
    if model == "multimodal":
        chain = data["perception"]["predictor_overrides"]["markov_chain"]
        assert chain["switch_probability"] == peds["switch_probability"] == 0.025
        assert chain["diagonal_y_sign"] == peds["diagonal_y_sign"]


def test_scenario_round_trips_through_yaml_and_rejects_typos():
    scenario = Scenario.from_yaml(os.path.join(FOLDER, "corridor_8_unimodal.yaml"))
    again = Scenario.from_yaml_text(scenario.with_run(planner="dra_mppi", seed=3).to_yaml())
    assert again.data["run"] == {"planner": "dra_mppi", "seed": 3}
    np.testing.assert_array_equal(again.goal, scenario.goal)
    with pytest.raises(ConfigError, match="pedestrians.noise_stp"):
        Scenario.from_dict({"pedestrians": {"noise_stp": 0.2}})
