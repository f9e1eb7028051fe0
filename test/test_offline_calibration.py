"""Offline calibration (calibration.offline): a residual set from recorded runs joins the online window."""

from __future__ import annotations

import copy
import math
import os

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError, config_path
from dra_mppi_ros.experiments import calibrate
from dra_mppi_ros.prediction import make_predictor
from dra_mppi_ros.prediction.calibration import ResidualCalibrator, read_residual_set, write_residual_set
from dra_mppi_ros.task import Scenario

CHI2_95 = -2.0 * math.log(0.05)
BASE = dict(window=300, prior_weight=20.0, min_samples=30, coverage=0.95, interaction_distance=0.0, max_gap=0.5,
            max_residual_speed=2.5, add_noise_model=True, min_speed=0.2, offline=None, offline_weight=1.0)


def residual_set(path, residuals_by_step, horizon=20, predictor="constant_velocity", interaction_distance=0.0):
    """Write a set with ``residuals_by_step[k]`` [n, 2] for every step k (context 0)."""
    steps = np.concatenate([np.full(len(r), k) for k, r in enumerate(residuals_by_step)])
    write_residual_set(str(path), predictor=predictor, horizon=horizon, dt=0.2,
                       interaction_distance=interaction_distance, min_speed=0.2,
                       contexts=np.zeros(steps.shape[0]), steps=steps,
                       residuals=np.concatenate(residuals_by_step), source="test")
    return str(path)


def calibrator(**changes):
    return ResidualCalibrator(20, 0.2, 0.3, dict(BASE, **changes), predictor="constant_velocity")


def covered(cal, residuals, step):
    """Fraction of ``residuals`` [n, 2] inside the 95 % ellipse of step ``step`` (context 0)."""
    cov = cal.step_covariances()[0, step]
    d2 = np.einsum("ni,ij,nj->n", residuals, np.linalg.inv(cov), residuals)
    return float(np.mean(d2 <= CHI2_95))


def test_a_set_round_trips_and_the_predictor_starts_calibrated(tmp_path):
    rng = np.random.default_rng(0)
    path = residual_set(tmp_path / "set.npz", [rng.normal(0, 0.5, (400, 2)) for _ in range(20)])
    data = read_residual_set(path, predictor="constant_velocity", horizon=20, dt=0.2, interaction_distance=0.0,
                             min_speed=0.2)
    assert data["residuals"].shape == (8000, 2) and data["source"] == "test"
    # before any online residual: the paper's prior (0.06 m at step 1) without the set, the set's spread with it
    online, offline = calibrator(), calibrator(offline=path)
    assert online.step_covariances()[0, 0, 0, 0] == pytest.approx(0.2 ** 2 * 0.3 ** 2)
    fresh = rng.normal(0, 0.5, (4000, 2))
    assert covered(offline, fresh, 0) == pytest.approx(0.95, abs=0.02)
    assert covered(offline, fresh, 19) == pytest.approx(0.95, abs=0.02)
    assert covered(online, fresh, 0) < 0.2 and covered(online, fresh, 19) < 0.7


def test_without_a_set_or_with_weight_zero_nothing_changes(tmp_path):
    rng = np.random.default_rng(1)
    path = residual_set(tmp_path / "set.npz", [rng.normal(0, 2.0, (100, 2)) for _ in range(20)])
    plain, zero = calibrator(), calibrator(offline=path, offline_weight=0.0)
    window = rng.normal(0, 0.3, (1000, 2))
    for cal in (plain, zero):
        cal._push(np.zeros(20 * 50, dtype=np.int64), np.repeat(np.arange(20), 50), window)
    np.testing.assert_allclose(zero.step_covariances(), plain.step_covariances(), rtol=1e-9, atol=1e-15)


def test_the_set_keeps_rare_large_errors_the_window_has_not_seen(tmp_path):
    """The online window holds only small errors; the set also holds the rare large ones (10 % at 2 m, the
    pedestrians who turned round). With the set the region covers fresh data of that mix; without it, not."""
    rng = np.random.default_rng(2)

    def mix(n):
        small = rng.normal(0, 0.2, (n, 2))
        large = rng.normal(0, 2.0, (n, 2))
        return np.where((rng.random(n) < 0.1)[:, None], large, small)

    path = residual_set(tmp_path / "set.npz", [mix(400) for _ in range(20)])
    window = rng.normal(0, 0.2, (20 * 300, 2))
    fresh = mix(20000)
    coverage = {}
    for weight in (0.0, 0.1, 1.0, 4.0):
        cal = calibrator(offline=path, offline_weight=weight)
        cal._push(np.zeros(6000, dtype=np.int64), np.repeat(np.arange(20), 300), window)
        coverage[weight] = covered(cal, fresh, 19)
    # the weight says how much the set counts against the window: online only misses the large errors, a set
    # four windows heavy covers nearly as the set alone would
    assert coverage[0.0] < 0.91
    assert coverage[0.0] < coverage[0.1] < coverage[1.0] < coverage[4.0]
    assert coverage[4.0] > 0.92


def test_a_set_for_another_configuration_or_no_set_is_an_error_naming_the_key_and_file(tmp_path):
    rng = np.random.default_rng(3)
    path = residual_set(tmp_path / "set.npz", [rng.normal(0, 0.5, (50, 2)) for _ in range(20)])
    with pytest.raises(ConfigError, match=r"calibration.offline: .*set.npz was made with horizon = 20.*10"):
        ResidualCalibrator(10, 0.2, 0.3, dict(BASE, offline=path))
    with pytest.raises(ConfigError, match=r"calibration.offline: .*predictor = 'constant_velocity'.*markov_chain"):
        ResidualCalibrator(20, 0.2, 0.3, dict(BASE, offline=path), predictor="markov_chain")
    with pytest.raises(ConfigError, match=r"interaction_distance"):
        ResidualCalibrator(20, 0.2, 0.3, dict(BASE, offline=path, interaction_distance=1.5))
    with pytest.raises(ConfigError, match=r"calibration.offline: cannot find config/nowhere.npz"):
        ResidualCalibrator(20, 0.2, 0.3, dict(BASE, offline="nowhere.npz"))
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match=r"calibration.offline: .*junk.npz is not a residual set"):
        ResidualCalibrator(20, 0.2, 0.3, dict(BASE, offline=str(junk)))
    with pytest.raises(ConfigError, match=r"calibration.offline"):
        make_predictor({"calibration": {"offline": str(junk)}})


def test_replaying_a_bag_takes_exactly_the_residuals_the_live_run_took(tmp_path, monkeypatch):
    """The tool replays the recorded tracked agents through a fresh predictor: the residuals are the ones the
    run's own predictor logged, value for value (one rule for a residual, online and offline)."""
    torch = pytest.importorskip("torch")
    from dra_mppi_ros.simulation import closed_loop, perception

    data = copy.deepcopy(Scenario.from_yaml(config_path(os.path.join("scenarios", "corridor_4_unimodal.yaml"))).data)
    data["timeout"] = 6.0
    live = []
    real = perception.make_predictor

    def logging_predictor(config):
        predictor = real(config)
        predictor.calibrator.log = live
        return predictor

    monkeypatch.setattr(perception, "make_predictor", logging_predictor)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        bag = str(tmp_path / "run.bag")
        closed_loop.run_episode(Scenario.from_dict(data), seed=3, bag_path=bag, planner="dra_mppi")
    finally:
        torch.set_num_threads(threads)
    out = str(tmp_path / "set.npz")
    assert calibrate.main([bag, "--out", out, "--per-cell", "100000", "--no-progress"]) == 0
    recorded = read_residual_set(out, predictor="constant_velocity", horizon=20, dt=0.2, interaction_distance=1.5,
                                 min_speed=0.2)
    live_steps = np.concatenate([k for _, k, _ in live])
    live_residuals = np.concatenate([r for _, _, r in live])
    assert live_residuals.shape[0] > 100
    order = np.lexsort((live_residuals[:, 1], live_residuals[:, 0], live_steps))
    again = np.lexsort((recorded["residuals"][:, 1], recorded["residuals"][:, 0], recorded["steps"]))
    np.testing.assert_array_equal(recorded["steps"][again], live_steps[order])
    np.testing.assert_allclose(recorded["residuals"][again], live_residuals[order], atol=1e-6)  # stored float32
    # a bag without the tracked agents: a clear error, exit 1, nothing written
    assert calibrate.main([str(tmp_path / "missing.bag"), "--out", str(tmp_path / "x.npz"), "--no-progress"]) == 1
    assert not os.path.exists(tmp_path / "x.npz")


def test_calibration_runs_switch_the_scenarios_offline_set_off(tmp_path):
    """--scenario records the calibration runs first; a scenario naming an offline set (here one that does not
    exist) is run without it, so that a set never depends on an earlier one; the runs' outcomes are logged."""
    import yaml

    data = copy.deepcopy(Scenario.from_yaml(config_path(os.path.join("scenarios", "corridor_4_unimodal.yaml"))).data)
    data["timeout"] = 4.0
    data["perception"]["predictor_overrides"] = {"calibration": {"offline": str(tmp_path / "absent.npz")}}
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out, bags = str(tmp_path / "set.npz"), str(tmp_path / "bags")
    assert calibrate.main(["--scenario", str(scenario), "--runs", "1", "--run-seed", "5", "--bags", bags,
                           "--jobs", "1", "--out", out, "--no-progress"]) == 0
    assert os.path.isfile(os.path.join(bags, "corridor_4_unimodal_dra_mppi_000.bag"))
    assert os.path.isfile(os.path.join(bags, "corridor_4_unimodal_dra_mppi_outcomes.jsonl"))
    assert read_residual_set(out, predictor="constant_velocity", horizon=20, dt=0.2, interaction_distance=1.5,
                             min_speed=0.2)["residuals"].shape[0] > 0


def shipped_offline_scenarios():
    """The shipped scenarios whose predictor_overrides name an offline residual set."""
    from dra_mppi_ros.simulation.checks import load_scenario

    directory = os.path.dirname(config_path("scenarios/corridor_12_unimodal.yaml"))
    found = []
    for name in sorted(os.listdir(directory)):
        scenario = load_scenario(os.path.join(directory, name))
        offline = (scenario.data["perception"].get("predictor_overrides") or {}).get("calibration", {}).get("offline")
        if offline:
            found.append((scenario, offline))
    return found


def test_the_shipped_residual_sets_fit_their_scenarios():
    """Each shipped set (make calibration) is named calibration/<scenario>.npz, is accepted by the predictor its
    scenario runs (a change to the predictor's horizon, dt or context rules makes this fail: rebuild the sets),
    and holds residuals at every step of both contexts."""
    from dra_mppi_ros.task.components import predictor_config_for

    shipped = shipped_offline_scenarios()
    assert {s.name for s, _ in shipped} == {"open_circle_crossing_5", "open_circle_crossing_15"}
    for scenario, offline in shipped:
        assert offline == "calibration/%s.npz" % scenario.name
        config = predictor_config_for(scenario)
        predictor = make_predictor(config)
        counts = predictor.calibrator._offline_valid.sum(axis=2)
        assert counts.shape == (2, config["horizon"]) and np.all(counts >= 100), (scenario.name, counts)
        assert predictor.calibrator.scales().min() > 0.0
