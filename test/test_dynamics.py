"""Second-order unicycle: integration accuracy, bounds, torch/numpy agreement, velocity tracking, braking."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dra_mppi_ros.dynamics import UnicycleLimits, UnicycleModel

DT = 0.2


def fine_integration(state, control, dt, substeps=2000):
    """Reference: forward Euler with tiny steps (no bounds active)."""
    x, y, psi, v, w = map(float, state)
    a, alpha = control
    h = dt / substeps
    for _ in range(substeps):
        x += v * np.cos(psi) * h
        y += v * np.sin(psi) * h
        psi += w * h
        v += a * h
        w += alpha * h
    return np.array([x, y, psi, v, w])


def test_straight_motion_is_exact():
    model = UnicycleModel()
    state = np.array([1.0, 2.0, 0.3, 1.5, 0.0])
    nxt = model.step(state, [0.5, 0.0], DT)
    dist = (1.5 + 1.6) / 2 * DT
    np.testing.assert_allclose(nxt, [1.0 + dist * np.cos(0.3), 2.0 + dist * np.sin(0.3), 0.3, 1.6, 0.0], atol=1e-12)


@pytest.mark.parametrize("control", [(0.0, 0.0), (1.0, 1.0), (-1.0, -2.0), (0.5, 3.0)])
def test_step_matches_fine_integration(control):
    model = UnicycleModel(UnicycleLimits(v_max=5.0, omega_max=5.0))
    state = np.array([0.0, 0.0, 0.4, 1.2, 0.8])
    np.testing.assert_allclose(model.step(state, control, DT), fine_integration(state, control, DT), atol=5e-3)


def test_speed_and_rate_bounds_hold():
    lim = UnicycleLimits(v_min=0.0, v_max=2.0, omega_max=1.0, a_min=-3.0, a_max=2.0, alpha_max=4.0)
    model = UnicycleModel(lim)
    state = np.array([0.0, 0.0, 0.0, 1.9, 0.9])
    nxt = model.step(state, [10.0, 10.0], DT)
    assert nxt[3] == pytest.approx(2.0) and nxt[4] == pytest.approx(1.0)
    nxt = model.step(np.array([0, 0, 0, 1.0, 0.0]), [10.0, -10.0], DT)
    assert nxt[3] == pytest.approx(1.0 + 2.0 * DT)  # acceleration clipped at a_max
    assert nxt[4] == pytest.approx(-4.0 * DT)
    nxt = model.step(np.array([0, 0, 0, 0.2, 0.0]), [-10.0, 0.0], DT)
    assert nxt[3] == pytest.approx(0.0)  # never below v_min
    # Above the bound: back towards it at the strongest braking, not a jump.
    nxt = model.step(np.array([0, 0, 0, 3.0, 0.0]), [0.0, 0.0], DT)
    assert nxt[3] == pytest.approx(3.0 - 3.0 * DT)


def test_torch_batch_matches_numpy_steps():
    model = UnicycleModel()
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.normal(size=(64, 3)), rng.uniform(0, 2.5, 64), rng.uniform(-2, 2, 64)])
    controls = rng.normal(scale=3.0, size=(64, 2))
    ref = np.stack([model.step(s, c, DT) for s, c in zip(states, controls)])
    out = model.step(torch.as_tensor(states), torch.as_tensor(controls), DT)
    assert isinstance(out, torch.Tensor)
    np.testing.assert_allclose(out.numpy(), ref, atol=1e-10)


@pytest.mark.parametrize("v0", [1.0, 3.2])  # inside the bounds (fast path) and above v_max (general path)
def test_rollout_matches_repeated_steps(v0):
    model = UnicycleModel()
    rng = np.random.default_rng(1)
    controls = rng.normal(scale=2.0, size=(8, 20, 2))
    state = np.array([0.5, -0.2, 0.1, v0, 0.3])
    states, applied = model.rollout(torch.as_tensor(state), torch.as_tensor(controls), DT)
    assert states.shape == (8, 21, 5) and applied.shape == (8, 20, 2)
    for k in range(8):
        s = state.copy()
        for t in range(20):
            s = model.step(s, controls[k, t], DT)
            np.testing.assert_allclose(states[k, t + 1].numpy(), s, atol=1e-9)
        # The realised accelerations reproduce the same trajectory.
    again, _ = model.rollout(torch.as_tensor(state), applied, DT)
    np.testing.assert_allclose(again.numpy(), states.numpy(), atol=1e-9)
    assert float(applied[..., 0].max()) <= model.limits.a_max + 1e-9
    assert float(states[:, 1:, 3].max()) <= max(v0, model.limits.v_max) + 1e-9


def test_track_velocity_command_reaches_set_point_within_limits():
    model = UnicycleModel()
    state = np.zeros(5)
    speeds = []
    for _ in range(40):
        state = model.track_velocity_command(state, 2.0, 0.5, 0.05)
        speeds.append(state[3])
    assert np.all(np.diff(speeds) <= model.limits.a_max * 0.05 + 1e-12)
    assert state[3] == pytest.approx(2.0) and state[4] == pytest.approx(0.5)
    assert np.all(np.isfinite(model.track_velocity_command(state, float("nan"), 0.0, 0.05)))


def test_brake_controls_stop_as_fast_as_allowed():
    model = UnicycleModel()
    state = np.array([0.0, 0.0, 0.0, 2.0, -1.0])
    controls = model.brake_controls(state, 20, DT)
    assert controls.shape == (20, 2)
    s = state
    for t, c in enumerate(controls):
        s = model.step(s, c, DT)
        if t == 0:
            assert s[3] == pytest.approx(2.0 + model.limits.a_min * DT)
    assert s[3] == pytest.approx(0.0) and s[4] == pytest.approx(0.0)
    # 2 m/s at 3 m/s^2: stopped after ceil(2 / 0.6) = 4 steps.
    speeds = [state[3]]
    s = state
    for c in controls:
        s = model.step(s, c, DT)
        speeds.append(s[3])
    assert speeds[3] > 0 and speeds[4] == pytest.approx(0.0)


def test_bad_limits_and_inputs_raise():
    with pytest.raises(ValueError):
        UnicycleLimits(v_min=1.0)
    with pytest.raises(ValueError):
        UnicycleModel().step(np.zeros(4), np.zeros(2), DT)
    with pytest.raises(ValueError):
        UnicycleModel().step(np.zeros(5), np.zeros(2), 0.0)


@pytest.mark.parametrize("dtype,tolerance", [(torch.float64, 1e-12), (torch.float32, 2e-5)])
def test_compiled_rollout_matches_the_torch_path(dtype, tolerance):
    """The compiled CPU rollout (start inside the bounds) and the torch path give the same trajectories and
    realised accelerations; a start outside the bounds takes the torch path."""
    from dra_mppi_ros.dynamics.rollout_kernel import compiled_rollout

    if compiled_rollout() is None:
        pytest.skip("numba is not importable here")
    rng = np.random.default_rng(7)
    compiled, plain = UnicycleModel(), UnicycleModel(compiled=False)
    controls = torch.as_tensor(rng.normal(scale=3.0, size=(300, 20, 2)), dtype=dtype)
    for start in ([0.5, -0.2, 0.1, 1.0, 0.3], [0.0, 0.0, 3.0, 2.5, -2.0], [1.0, 2.0, -1.0, 0.0, 0.0]):
        state = torch.as_tensor(start, dtype=dtype)
        for limit in (None, 1.8):
            got, got_applied = compiled.rollout(state, controls, DT, speed_limit=limit)
            want, want_applied = plain.rollout(state, controls, DT, speed_limit=limit)
            assert got.dtype == dtype and got.shape == want.shape
            assert float((got - want).abs().max()) < tolerance
            assert float((got_applied - want_applied).abs().max()) < tolerance * 50  # divided by dt
    assert compiled._compiled not in (None, False)
    outside = torch.as_tensor([0.0, 0.0, 0.0, 3.2, 0.0], dtype=dtype)
    got, _ = compiled.rollout(outside, controls, DT)
    want, _ = plain.rollout(outside, controls, DT)
    assert torch.equal(got, want)
