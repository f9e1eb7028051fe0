"""A planner is one module plus one registry line: the runner and the scorer take it as it is."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from dra_mppi_ros.planning import PLANNERS, PlanDiagnostics, PlanResult, planner_names, register_planner
from dra_mppi_ros.planning.config import validate_planner_config
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.tuning import LiveTuning
from dra_mppi_ros.validity import check_prediction

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class StraightLinePlanner(LiveTuning):
    """The test planner's whole module: drive along the path at v_ref, stop at the goal (ignores agents)."""

    name = "straight_line"
    estimator_name = ""

    def __init__(self, config):
        self.config = validate_planner_config(config)
        self.horizon, self.dt, self.num_samples = self.config["horizon"], self.config["dt"], 0
        self.goal_tolerance = self.config["reference"]["goal_tolerance"]
        self.robot_radius = self.config["robot"]["radius"]
        self.device, self.path = "cpu", None
        ref = self.config["reference"]
        if ref["path"]:
            self.set_reference_path(ref["path"], ref["goal"])

    def _apply_live(self, cfg):
        self.config = cfg

    def set_reference_path(self, points, goal=None):
        self.path = ReferencePath(points, goal)
        self.goal = np.asarray(points[-1] if goal is None else goal, dtype=float)

    def set_boundary(self, *args, **kwargs):
        pass

    def reset(self):
        pass

    def brake_command(self, state):
        return np.zeros(2)

    def plan(self, state, prediction=None, now=0.0):
        start = time.perf_counter()
        dropped = check_prediction(prediction).num_dropped if prediction is not None else 0
        remaining = self.path.remaining(np.asarray(state[:2], dtype=float))
        done = remaining <= self.goal_tolerance
        v = 0.0 if done else min(self.config["cost"]["v_ref"], float(state[3]) + 3.0 * self.dt)
        heading = np.arctan2(self.goal[1] - state[1], self.goal[0] - state[0])
        omega = float(np.clip(2.0 * np.arctan2(np.sin(heading - state[2]), np.cos(heading - state[2])), -2.0, 2.0))
        t = self.dt * np.arange(self.horizon + 1)[:, None]
        states = np.hstack([state[0] + v * t * np.cos(state[2]), state[1] + v * t * np.sin(state[2]),
                            np.full_like(t, state[2]), np.full_like(t, v), np.full_like(t, omega)])
        diag = PlanDiagnostics(planner=self.name, estimator="", status="goal_reached" if done else "ok",
                               reason="goal reached" if done else "ok", dropped_agents=dropped,
                               compute_time=time.perf_counter() - start, stamp=now)
        return PlanResult(command=np.array([v, omega]), controls=np.zeros((self.horizon, 2)), states=states,
                          top_states=np.zeros((0, self.horizon + 1, 5)), top_costs=np.zeros(0), diagnostics=diag)


@pytest.fixture
def registered():
    register_planner("straight_line", StraightLinePlanner)  # the one registry line
    yield
    PLANNERS.pop("straight_line")


def test_a_registered_planner_runs_headless_and_its_bag_scores(registered, tmp_path):
    from dra_mppi_ros.evaluation import load_scoring_config, score_bag
    from dra_mppi_ros.simulation.closed_loop import run_episode

    assert "straight_line" in planner_names()
    bag = tmp_path / "run.bag"
    scenario = os.path.join(ROOT, "config", "scenarios", "corridor_4_unimodal.yaml")
    outcome = run_episode(scenario, None, 3, str(bag), planner="straight_line", record_compute_time=False)
    assert outcome.planner == "straight_line" and bag.exists()
    score = score_bag(str(bag), load_scoring_config())
    assert not score.failed and score.planner == "straight_line", score


def test_an_unknown_planner_name_is_a_config_error_listing_the_registered_ones():
    from dra_mppi_ros.configuration import ConfigError

    with pytest.raises(ConfigError, match="planner: 'no_such_planner' is not one of 'dra_mppi', 'vanilla_mppi'"):
        validate_planner_config({"planner": "no_such_planner"})


def test_the_plan_shares_the_samples_estimator_when_the_methods_agree():
    """``plan_estimator`` equal to (or defaulting to) ``estimator`` is one instance, whose input cache then serves
    the plan's call; a different method is its own estimator."""
    from dra_mppi_ros.planning.critics import RiskCritic
    from dra_mppi_ros.planning.registry import make_planner

    def risk(cfg):
        planner = make_planner(validate_planner_config(cfg))
        return next(c for c in planner.critics if isinstance(c, RiskCritic))

    same = risk({"estimator": "exact", "plan_estimator": "exact"})
    assert same.plan_estimator is same.estimator and same.for_plan() is same
    assert risk({"estimator": "exact", "plan_estimator": None}).plan_estimator is not None
    other = risk({"estimator": "grid", "plan_estimator": "exact"})
    assert other.plan_estimator is not other.estimator and other.plan_method == "exact"
