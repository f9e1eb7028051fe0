"""Planner behaviour in closed loop (K=1000 as shipped, T=20, the unicycle itself as the plant at 20 Hz).

Pedestrians are predicted with constant velocity and the paper's noise model
(Sigma_t = (0.05^2 + t (0.3 dt)^2) I); the corridor is y in [-3, 3], the reference its centreline.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch
from planner_scenes import (
    COMBINED_RADIUS,
    DT,
    SIGMA,
    T,
    boxed_in_it_brakes,
    closed_loop,
    corridor_planner,
    cv_prediction,
    head_on_pedestrian_is_avoided,
)

from dra_mppi_ros.configuration import ConfigError, load_yaml
from dra_mppi_ros.planning import (
    PLANNER_SCHEMA,
    STATUS_BRAKING,
    STATUS_GOAL_REACHED,
    make_planner,
    planner_from_yaml,
)
from dra_mppi_ros.risk import joint_collision_probability
from dra_mppi_ros.types import MixturePrediction

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLANNER_YAML = os.path.join(ROOT, "config", "planner.yaml")


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# ---------------------------------------------------------------------------------------------- config
def test_defaults_are_the_papers():
    # config/planner.yaml is the rendering of PLANNER_SCHEMA (test_config_render); it keeps the paper's T, dt,
    # N_mc, sigma and v_ref, with K = 1000 instead of 400; config/planner_paper.yaml is the paper's throughout
    def key(cfg):
        return (cfg["num_samples"], cfg["horizon"], cfg["dt"], cfg["n_mc"], cfg["risk_threshold"], cfg["cost"]["v_ref"])
    assert key(PLANNER_SCHEMA.defaults()) == (1000, 20, 0.2, 20000, 0.05, 2.0)
    paper = PLANNER_SCHEMA.validate(load_yaml(os.path.join(ROOT, "config", "planner_paper.yaml")))
    assert key(paper) == (400, 20, 0.2, 20000, 0.05, 2.0)


def test_unknown_and_bad_keys_raise_config_error():
    with pytest.raises(ConfigError, match="cost.speeed"):
        make_planner({"cost": {"speeed": 1.0}})
    with pytest.raises(ConfigError, match="planner"):
        make_planner({"planner": "no_such_planner"})
    with pytest.raises(ConfigError, match="estimator"):
        make_planner({"estimator": "no_such_method"})
    with pytest.raises(ConfigError, match="plan_estimator"):
        make_planner({"plan_estimator": "no_such_method"})
    with pytest.raises(ConfigError, match="eta_min"):
        make_planner({"mppi": {"eta_min": 20.0, "eta_max": 10.0}})


def test_factory_and_from_yaml_pick_the_variant():
    dra = planner_from_yaml(PLANNER_YAML, {"device": "cpu"})
    assert dra.name == "dra_mppi" and dra.estimator_name == "exact"
    assert [c.name for c in dra.critics] == ["tracking", "speed", "rotation", "overspeed", "walls", "risk"]
    vanilla = planner_from_yaml(PLANNER_YAML, {"planner": "vanilla_mppi", "device": "cpu"})
    assert vanilla.name == "vanilla_mppi" and vanilla.estimator_name == ""
    assert [c.name for c in vanilla.critics][-1] == "proximity"
    with pytest.raises(ConfigError, match="planner.yaml.*planner: 'no_such_planner' is not one of"):
        planner_from_yaml(PLANNER_YAML, {"planner": "no_such_planner"})


# ---------------------------------------------------------------------------------------------- behaviour
def test_empty_corridor_tracks_centreline_at_reference_speed():
    log = closed_loop(corridor_planner(), 45)
    late = log["states"][25:]
    assert np.abs(late[:, 3] - 2.0).max() < 0.4
    assert abs(late[:, 3].mean() - 2.0) < 0.15
    assert np.abs(late[:, 1]).max() < 0.3
    assert np.abs(late[:, 2]).max() < 0.2
    assert log["states"][-1, 0] > 15.0


def test_static_pedestrian_on_path_is_passed_below_threshold():
    planner = corridor_planner()
    log = closed_loop(planner, 45, pedestrians=[[8.0, 0.0]])
    assert max(log["cp_first"]) <= SIGMA
    # applied plans below sigma over the steps where sigma is a constraint (the shipped risk budget: the first
    # cost.risk_strict_steps; the paper: all T)
    strict = planner.config["cost"]["risk_strict_steps"] or planner.horizon
    assert all(float(np.max(r.cp[:strict])) <= SIGMA for r in log["results"][3:])
    assert log["min_distance"] > COMBINED_RADIUS + 0.2
    assert log["states"][-1, 0] > 14.0  # got past
    assert abs(log["states"][-1, 1]) < 0.5  # and back to the centreline


def test_head_on_pedestrian_is_avoided():
    head_on_pedestrian_is_avoided(corridor_planner())


def test_boxed_in_by_pedestrians_it_brakes():
    boxed_in_it_brakes(corridor_planner())


def test_vanilla_avoids_static_pedestrian_by_distance():
    planner = corridor_planner(planner="vanilla_mppi")
    log = closed_loop(planner, 45, pedestrians=[[8.0, 0.0]])
    assert log["min_distance"] > COMBINED_RADIUS + planner.weights["proximity_margin"] / 2
    assert log["states"][-1, 0] > 14.0
    assert log["results"][-1].diagnostics.cp_first == -1.0  # no CP in the baseline


# ---------------------------------------------------------------------------------------------- MPPI mechanics
def test_eta_stays_in_range_after_a_few_iterations():
    # Default: up to 5 temperature updates per step -> in the band at every step after the first few.
    log = closed_loop(corridor_planner(), 15, pedestrians=[[8.0, 1.0]])
    etas = np.array([r.diagnostics.eta for r in log["results"]])
    assert np.all((etas[3:] >= 5.0) & (etas[3:] <= 10.0)), etas
    # The paper's single update per step lags the changing costs but keeps eta near the band.
    log = closed_loop(corridor_planner(mppi={"beta_updates_per_step": 1}), 30, pedestrians=[[8.0, 1.0]])
    etas = np.array([r.diagnostics.eta for r in log["results"]])[5:]
    assert np.mean((etas >= 5.0 * 0.8) & (etas <= 10.0 * 1.25)) >= 0.75, etas
    # Far from the band at the start (beta much too large): pulled in within a few steps.
    log = closed_loop(corridor_planner(mppi={"beta_init": 200.0}), 12)
    assert 5.0 <= log["results"][-1].diagnostics.eta <= 10.0


def test_warm_start_is_the_shifted_plan():
    planner = corridor_planner()
    state = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    result = planner.plan(state, cv_prediction(0.0, [[6.0, 0.5]], [[0.0, 0.0]]), 0.0)
    expected = np.concatenate([result.controls[1:], result.controls[-1:]])
    np.testing.assert_allclose(planner.warm_start, expected, atol=1e-6)
    # The next step's warm-start sample is that sequence: rolled out it gives the shifted plan's states.
    assert result.states.shape == (T + 1, 5) and result.controls.shape == (T, 2)
    assert result.top_states.shape == (30, T + 1, 5) and np.all(np.diff(result.top_costs) >= 0)
    np.testing.assert_allclose(result.command, result.states[1, 3:5])
    planner.reset()
    np.testing.assert_array_equal(planner.warm_start, np.zeros((T, 2)))


def test_same_seed_same_command_and_reset_repeats():
    def commands(planner):
        state = np.array([0.0, 0.0, 0.0, 1.5, 0.0])
        out = []
        for i in range(4):
            out.append(planner.plan(state, cv_prediction(i * DT, [[6.0, 0.3]], [[-0.5, 0.0]]), i * DT).command)
            state = planner.model.step(state, planner.model.velocity_tracking_control(state, *out[-1], DT), DT)
        return np.array(out)

    first, second = corridor_planner(seed=5), corridor_planner(seed=5)
    a, b = commands(first), commands(second)
    np.testing.assert_array_equal(a, b)
    first.reset()
    np.testing.assert_array_equal(commands(first), a)
    assert np.abs(commands(corridor_planner(seed=6)) - a).max() > 1e-4


# ---------------------------------------------------------------------------------------------- robustness
def test_no_pedestrians_empty_prediction_and_far_pedestrians_agree():
    state = np.array([0.0, 0.1, 0.0, 1.0, 0.0])
    none = corridor_planner().plan(state, None, 0.0)
    empty = corridor_planner().plan(state, MixturePrediction.empty(T, DT, stamp=0.0), 0.0)
    far = corridor_planner().plan(state, cv_prediction(0.0, [[60.0, 0.0]], [[0.0, 0.0]]), 0.0)
    np.testing.assert_allclose(empty.command, none.command)
    np.testing.assert_allclose(far.command, none.command)
    assert far.diagnostics.ignored_agents == 1 and far.diagnostics.num_agents == 0
    assert none.diagnostics.cp_max == 0.0


def test_nan_agent_is_dropped_and_counted():
    prediction = cv_prediction(0.0, [[5.0, 0.0], [7.0, 1.0], [9.0, -1.0]], np.zeros((3, 2)))
    prediction.means[1, 0, 4, 0] = np.nan
    prediction.covariances[2, 0, 0, 1, 1] = np.inf
    result = corridor_planner().plan([0.0, 0.0, 0.0, 1.0, 0.0], prediction, 0.0)
    assert result.diagnostics.dropped_agents == 2 and result.diagnostics.num_agents == 1
    assert np.all(np.isfinite(result.command)) and np.all(np.isfinite(result.states))
    everything_bad = cv_prediction(0.0, [[5.0, 0.0]], [[0.0, 0.0]])
    everything_bad.weights[:] = np.nan
    result = corridor_planner().plan([0.0, 0.0, 0.0, 1.0, 0.0], everything_bad, 0.0)
    assert result.diagnostics.dropped_agents == 1 and np.all(np.isfinite(result.command))


#: The paper's risk form (config/planner_paper.yaml): sigma a constraint at every step, no discount or speed term.
PAPER_RISK = {"risk_strict_steps": None, "risk_discount": 1.0, "risk_speed": 0.0}


def test_start_above_threshold_minimises_risk():
    # The paper's form minimises the number of steps over sigma over the whole horizon. (The shipped risk budget
    # counts them over the first risk_strict_steps only and charges speed near likely collisions: with a
    # pedestrian 0.7 m ahead it brakes, see the next test.)
    planner = corridor_planner(cost=PAPER_RISK)
    state = np.array([0.0, 0.0, 0.0, 0.5, 0.0])
    prediction = cv_prediction(0.0, [[0.7, 0.0]], [[0.0, 0.0]])  # a pedestrian right in front
    for _ in range(3):
        result = planner.plan(state, prediction, 0.0)
    diag = result.diagnostics
    assert np.all(np.isfinite(result.command))
    assert diag.cp_first > SIGMA and diag.steps_over_threshold >= 1
    assert diag.samples_over_threshold == diag.num_samples  # no escape is free of risk
    # Fewer risky steps than braking on the spot, and a lower CP summed over the horizon.
    brake_states = [state]
    for control in planner.model.brake_controls(state, T, DT):
        brake_states.append(planner.model.step(brake_states[-1], control, DT))
    brake_xy = torch.as_tensor(np.array(brake_states)[1:, :2][None])
    m = prediction
    brake_cp = joint_collision_probability(brake_xy, m.means, m.covariances, m.weights, m.radii + 0.3)[0].numpy()
    assert diag.steps_over_threshold < int((brake_cp > SIGMA).sum())
    assert result.cp.sum() < brake_cp.sum()


def test_start_above_threshold_with_the_risk_budget_never_closes_in():
    planner = corridor_planner()
    assert planner.config["cost"]["risk_strict_steps"] == 5
    state = np.array([0.0, 0.0, 0.0, 0.5, 0.0])
    prediction = cv_prediction(0.0, [[0.7, 0.0]], [[0.0, 0.0]])  # a pedestrian right in front
    for _ in range(3):
        result = planner.plan(state, prediction, 0.0)
    assert np.all(np.isfinite(result.command))
    assert result.diagnostics.samples_over_threshold == result.diagnostics.num_samples
    assert result.command[0] <= state[3]  # no faster towards the person
    distance = np.linalg.norm(result.states[1:6, :2] - np.array([0.7, 0.0]), axis=1)
    assert distance.min() >= 0.7 - 0.15  # over the strict steps it keeps (about) its distance


def test_goal_reached_stale_prediction_and_bad_state():
    planner = corridor_planner(reference={"path": [[0.0, 0.0], [10.0, 0.0]]})
    result = planner.plan([9.8, 0.0, 0.0, 1.0, 0.0], None, 0.0)
    assert result.status == STATUS_GOAL_REACHED and np.all(result.command == 0.0)
    stale = planner.plan([2.0, 0.0, 0.0, 1.0, 0.0], cv_prediction(0.0, [[5.0, 0.0]], [[0.0, 0.0]]), 5.0)
    assert stale.status == STATUS_BRAKING and "stale" in stale.diagnostics.reason
    assert stale.command[0] == pytest.approx(1.0 - 3.0 * DT)
    with pytest.raises(ValueError, match="finite"):
        planner.plan([0.0, np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="5 values"):
        planner.plan([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="now"):
        planner.plan([0.0, 0.0, 0.0, 0.0, 0.0], None, float("nan"))
    with pytest.raises(TypeError, match="MixturePrediction"):
        planner.plan([0.0, 0.0, 0.0, 0.0, 0.0], {"means": []}, 0.0)
    no_path = make_planner({"device": "cpu"}).plan([0.0, 0.0, 0.0, 1.0, 0.0])
    assert no_path.status == STATUS_BRAKING and "reference" in no_path.diagnostics.reason


def test_goal_is_approached_and_stopped_at():
    planner = corridor_planner(reference={"path": [[0.0, 0.0], [8.0, 0.0]]})
    log = closed_loop(planner, 40)
    assert log["results"][-1].status == STATUS_GOAL_REACHED
    assert log["states"][:, 0].max() < 8.0 + 0.5
    assert log["states"][-1, 3] < 0.2


def test_iterations_sample_around_the_previous_average_and_lower_the_cost():
    planner = corridor_planner(num_samples=40, top_samples=10, mppi={"iterations": 3})
    centres = []
    sample = planner._sample_controls

    def spy(centre, brake):
        centres.append(centre.clone())
        return sample(centre, brake)

    planner._sample_controls = spy
    state = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    prediction = cv_prediction(0.0, [[5.0, 0.2]], [[-0.5, 0.0]])
    planner.plan(state, prediction, 0.0)
    assert len(centres) == 3  # one sampling per iteration
    np.testing.assert_array_equal(centres[0].numpy(), np.zeros((T, 2)))  # the first: around the warm start
    assert float((centres[1] - centres[0]).abs().max()) > 1e-3 and float((centres[2] - centres[1]).abs().max()) > 1e-3

    # Iterating refines: with few samples, the cheapest sample of the last iteration costs less than with one,
    # from the same states (a closed loop would compare different states).
    def min_costs(iterations):
        costs = []
        for x in np.linspace(0.0, 3.0, 10):
            planner = corridor_planner(num_samples=40, top_samples=10, mppi={"iterations": iterations})
            state = np.array([x, 0.1 * x, 0.0, 1.0, 0.0])
            result = planner.plan(state, cv_prediction(0.0, [[6.0, 0.3]], [[-0.5, 0.0]]), 0.0)
            costs.append(result.diagnostics.min_cost)
        return np.array(costs)

    one, three = min_costs(1), min_costs(3)
    assert np.mean(three) < np.mean(one), (one, three)
