"""Free-space cruise: with robot.v_max = v_ref the robot cruises at v_ref.

The paper configuration's linear overspeed penalty has a kink at v_max; with v_ref = v_max the weighted average
of the samples is pulled below v_max (20.5 s on the empty 35 m corridor instead of 18.6 s). The shipped
quadratic penalty has no slope at v_max. One headless run per case (~1.5 s each).
"""

from __future__ import annotations

import copy

import pytest
import torch

from dra_mppi_ros.configuration import config_path, load_yaml
from dra_mppi_ros.simulation.closed_loop import run_episode
from dra_mppi_ros.task import Scenario


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def empty_run(planner_file, v_max, v_ref=2.0):
    data = copy.deepcopy(load_yaml(config_path("scenarios/corridor_4_unimodal.yaml")))
    data["pedestrians"]["count"] = 0
    data["robot"]["v_ref"] = v_ref
    data["planner_overrides"] = {"robot": {"v_max": v_max}}
    outcome = run_episode(Scenario.from_dict(data), load_yaml(config_path(planner_file)), seed=0)
    assert outcome.outcome == "success"
    return outcome.goal_time


def test_cruise_at_v_ref_when_v_max_equals_v_ref():
    loose = empty_run("planner.yaml", 2.5)  # v_max above v_ref: the reference cruise
    tight = empty_run("planner.yaml", 2.0)
    assert 18.0 < loose < 19.0
    # 34.5 m at exactly v_ref, with the start's acceleration and the goal's deceleration (goal_decel), is ~18.5 s;
    # measured 18.55 s (tight) vs 18.25 s (loose: the samples' average a little above v_ref) at K = 1000, 18.75 vs
    # 18.55 s at K = 400; the paper's linear penalty gives 20.5 s (below)
    assert tight < 18.8 and tight < loose + 0.4


def test_paper_configuration_keeps_the_old_linear_penalty_and_its_bias():
    assert load_yaml(config_path("planner_paper.yaml"))["cost"]["overspeed_form"] == "linear"
    assert empty_run("planner_paper.yaml", 2.0) > 20.0  # measured 20.5 s: the bias of the linear overspeed kink
