"""Live tuning: the planner's retune (validated like the YAML) and the dynamic_reconfigure callback."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def planner():
    import torch

    from dra_mppi_ros.planning import make_planner, validate_planner_config

    torch.set_num_threads(1)
    return make_planner(validate_planner_config({
        "device": "cpu", "num_samples": 32, "horizon": 10, "reference": {"path": [[0.0, 0.0], [30.0, 0.0]]}}))


def test_retune_applies_valid_values_and_rejects_invalid_ones_changing_nothing(planner):
    from dra_mppi_ros.configuration import ConfigError

    assert planner.live_values() == {"risk_threshold": 0.05, "risk_soft": 200.0, "risk_hard": 1000.0,
                                     "v_ref": 2.0, "estimator": "exact"}
    values = planner.retune({"risk_threshold": 0.1, "v_ref": 1.5, "estimator": "grid"})
    assert values["risk_threshold"] == planner.threshold == 0.1 and planner.weights["v_ref"] == 1.5
    risk = next(c for c in planner.critics if c.name == "risk")
    assert planner.estimator_name == "grid" and type(risk.estimator).__name__ == "GridEstimator"
    before = planner.live_values()
    for bad, key in (({"risk_threshold": -0.5}, "risk_threshold"), ({"estimator": "magic"}, "estimator"),
                     ({"v_ref": 1.0, "risk_soft": -1.0}, "risk_soft"), ({"sigma": 0.1}, "sigma")):
        with pytest.raises(ConfigError, match=key):
            planner.retune(bad)
        assert planner.live_values() == before  # a rejected change changes nothing, not even its valid part


def test_the_cfg_offers_every_estimator_of_the_risk_package_and_every_live_key():
    from dra_mppi_ros import risk
    from dra_mppi_ros.planning import MppiPlanner

    text = (REPO / "cfg" / "Planner.cfg").read_text()
    names = re.findall(r'gen\.add\("(\w+)"', text)
    assert sorted(names) == sorted(MppiPlanner.LIVE_KEYS)
    consts = [ast.literal_eval(c) for c in re.findall(r'gen\.const\(("\w+")', text)]
    assert tuple(consts) == risk.METHODS


def test_reconfigure_callback_reports_the_values_in_force(ros_env, planner):
    from dra_mppi_ros.ros.reconfigure import PlannerTuning

    made, params = {}, {}

    def server(config_type, callback, namespace):
        made.update(config_type=config_type, callback=callback, namespace=namespace)
        return object()

    tuning = PlannerTuning(planner.retune, planner.live_values, server_factory=server,
                           set_param=lambda name, value: params.__setitem__(name, value))
    assert made["namespace"] == "~tuning" and params["~tuning/risk_threshold"] == 0.05  # what runs shows first
    config = dict(planner.live_values(), risk_threshold=0.2)
    assert tuning.callback(config)["risk_threshold"] == 0.2 and planner.threshold == 0.2
    config = dict(planner.live_values(), risk_threshold=1.5, v_ref=1.0)  # sigma > 1: invalid
    out = tuning.callback(config)
    assert out["risk_threshold"] == 0.2 and out["v_ref"] == 2.0 and planner.weights["v_ref"] == 2.0
    assert "risk_threshold" in tuning.rejected
