"""The public risk API: methods, inputs (numpy / torch), shapes, radii, bad input, devices."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dra_mppi_ros.risk import (
    DEFAULT_METHOD,
    METHODS,
    RiskInputError,
    joint_collision_probability,
    make_estimator,
)
from dra_mppi_ros.risk.scenes import crowd_scene


def small_scene(seed: int = 0, agents: int = 4, modes: int = 2):
    rng = np.random.default_rng(seed)
    return crowd_scene(rng, agents=agents, modes=modes, anisotropic=True, rollouts=30, horizon=5)


def test_methods_and_default():
    assert {"exact", "monte_carlo", "grid"} <= set(METHODS)
    assert DEFAULT_METHOD == "exact"
    with pytest.raises(ValueError, match="unknown risk method"):
        make_estimator("magic")


@pytest.mark.parametrize("method", ["exact", "monte_carlo", "grid"])
def test_no_agents_gives_zeros(method):
    positions = np.zeros((7, 3, 2))
    out = joint_collision_probability(positions, np.zeros((0, 1, 3, 2)), np.zeros((0, 1, 3, 2, 2)),
                                      np.zeros((0, 1)), 0.6, method=method)
    assert out.shape == (7, 3) and out.dtype == torch.float32 and torch.all(out == 0)
    # All modes padding (zero weight) is the same as no agent.
    out = joint_collision_probability(positions, np.zeros((2, 1, 3, 2)), np.zeros((2, 1, 3, 2, 2)),
                                      np.zeros((2, 1)), 0.6, method=method)
    assert torch.all(out == 0)


@pytest.mark.parametrize("method", ["exact", "monte_carlo", "grid"])
def test_numpy_and_torch_inputs_agree(method):
    scene = small_scene()
    from_numpy = joint_collision_probability(*scene.arrays, method=method)
    tensors = [torch.as_tensor(a, dtype=torch.float32) for a in scene.arrays]
    from_torch = joint_collision_probability(*tensors, method=method)
    assert isinstance(from_numpy, torch.Tensor) and from_numpy.shape == (30, 5)
    assert from_torch.device.type == "cpu" and from_torch.dtype == torch.float32
    assert (from_numpy - from_torch).abs().max() < 1e-4
    assert float(from_numpy.min()) >= 0.0 and float(from_numpy.max()) <= 1.0


@pytest.mark.parametrize("method", ["exact", "monte_carlo", "grid"])
def test_radius_float_or_per_agent(method):
    scene = small_scene(1)
    as_float = joint_collision_probability(*scene.arrays[:4], 0.6, method=method)
    as_array = joint_collision_probability(*scene.arrays[:4], np.full(4, 0.6), method=method)
    as_tensor = joint_collision_probability(*scene.arrays[:4], torch.full((4,), 0.6), method=method)
    assert torch.equal(as_float, as_array) and torch.equal(as_float, as_tensor)


def test_per_agent_radius_is_each_agents_own():
    scene = small_scene(2)
    positions, means, covs, weights, _ = scene.arrays
    radius = np.array([0.4, 0.6, 0.8, 0.5])
    joint = joint_collision_probability(positions, means, covs, weights, radius, dtype=torch.float64)
    survival = torch.ones_like(joint)
    for o in range(4):
        single = joint_collision_probability(positions, means[o:o + 1], covs[o:o + 1], weights[o:o + 1],
                                             radius[o], dtype=torch.float64)
        survival *= 1 - single
    assert (joint - (1 - survival)).abs().max() < 1e-12


def test_output_dtype_option():
    scene = small_scene()
    assert joint_collision_probability(*scene.arrays, dtype=torch.float64).dtype == torch.float64


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a.update(positions=np.zeros((4, 5))), "positions must be"),
        (lambda a: a.update(means=a["means"][:, :, :3]), "steps"),
        (lambda a: a.update(covariances=a["covariances"][:, :1]), "covariances must be"),
        (lambda a: a.update(weights=a["weights"][:, :1]), "weights must be"),
        (lambda a: a.update(radius=np.ones(3)), "radius must be"),
        (lambda a: a.update(radius=-0.1), "radius must be positive"),
        (lambda a: a.update(weights=-a["weights"]), "non-negative"),
    ],
)
def test_bad_shapes_and_values_raise(change, message):
    scene = small_scene()
    args = dict(zip(("positions", "means", "covariances", "weights", "radius"), scene.arrays))
    change(args)
    with pytest.raises(RiskInputError, match=message):
        joint_collision_probability(**args)


@pytest.mark.parametrize("name", ["positions", "means", "covariances", "weights"])
def test_non_finite_input_raises(name):
    scene = small_scene()
    args = dict(zip(("positions", "means", "covariances", "weights", "radius"), scene.arrays))
    value = np.array(args[name], dtype=float)
    value.reshape(-1)[0] = np.nan
    args[name] = value
    with pytest.raises(RiskInputError, match="NaN"):
        joint_collision_probability(**args)


def test_non_psd_covariance_raises():
    scene = small_scene()
    positions, means, covs, weights, radius = scene.arrays
    covs = covs.copy()
    covs[0, 0, 0] = np.array([[0.1, 0.5], [0.5, 0.1]])
    with pytest.raises(RiskInputError, match="positive semi-definite"):
        joint_collision_probability(positions, means, covs, weights, radius)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA not available")
@pytest.mark.parametrize("method", ["exact", "monte_carlo", "grid"])
def test_cuda_matches_cpu(method):
    scene = small_scene(3)
    cpu = joint_collision_probability(*scene.arrays, method=method)
    positions = torch.as_tensor(scene.positions, dtype=torch.float32, device="cuda")
    gpu = joint_collision_probability(positions, *scene.arrays[1:], method=method)
    assert gpu.device.type == "cuda"
    assert (gpu.cpu() - cpu).abs().max() < 1e-3


def test_cpu_checks_in_numpy_match_the_torch_checks(monkeypatch):
    """One set of mixture checks, run in numpy for CPU inputs and in torch otherwise: the same values (bit for
    bit) and the same errors either way, for tensors and arrays, float32 and float64, zero-weight padding, a float
    or per-agent radius; prepare_inputs on the CPU takes numpy."""
    from dra_mppi_ros.risk import inputs as risk_inputs

    libs = []
    checked = risk_inputs._checked_mixture
    monkeypatch.setattr(risk_inputs, "_checked_mixture", lambda *a: libs.append(a[-1]) or checked(*a))
    rng = np.random.default_rng(12)
    means = rng.normal(size=(5, 3, 4, 2))
    root = rng.normal(size=(5, 3, 4, 2, 2)) * 0.3
    covs = root @ np.swapaxes(root, -1, -2) + 1e-3 * np.eye(2)
    weights = rng.uniform(0.1, 1.0, (5, 3))
    weights[1, 2] = 0.0
    means[1, 2] = np.nan  # padding: ignored
    pos = rng.normal(size=(7, 4, 2)).astype(np.float32)

    def both(mu, cov, w, radius):
        """The checks on numpy arrays and on torch tensors of the same values: (numpy out, torch out)."""
        rad = np.asarray(radius, dtype=cov.dtype).reshape(-1)
        got = checked(pos, mu, cov, w, rad, 4, np)
        tensors = [torch.from_numpy(np.ascontiguousarray(x)) for x in (pos, mu, cov, w, rad)]
        want = checked(*tensors, 4, torch)
        return got, want

    for dtype in (np.float32, np.float64):
        for radius in (0.6, np.full(5, 0.55)):
            got, want = both(means.astype(dtype), covs.astype(dtype), weights.astype(dtype), radius)
            assert got[-1] == want[-1]
            for a, b in zip(got[:-1], want[:-1]):
                b = b.numpy()
                assert a.dtype == b.dtype and np.array_equal(a, b)
    bad_cov = covs.copy()
    bad_cov[0, 0, 0] = [[1.0, 2.0], [2.0, 1.0]]
    bad_mu = means.copy()
    bad_mu[2, 0, 1, 0] = np.inf
    for mu, cov, w, radius in ((bad_mu, covs, weights, 0.6), (means, bad_cov, weights, 0.6),
                               (means, covs, -weights, 0.6), (means, covs, weights, 0.0),
                               (means[:, :, :3], covs, weights, 0.6), (means, covs, weights, np.ones(4))):
        messages = []
        for lib in (np, torch):
            args = (pos, mu, cov, w, np.asarray(radius, dtype=float).reshape(-1))
            if lib is torch:
                args = tuple(torch.from_numpy(np.ascontiguousarray(x)) for x in args)
            with pytest.raises(RiskInputError) as caught:
                checked(*args, 4, lib)
            messages.append(str(caught.value))
        assert messages[0] == messages[1]
    libs.clear()
    prepare_inputs = risk_inputs.prepare_inputs
    prepare_inputs(torch.from_numpy(pos), means, covs, weights, 0.6, torch.device("cpu"), torch.float32)
    prepare_inputs(torch.from_numpy(pos), torch.as_tensor(means), torch.as_tensor(covs), torch.as_tensor(weights),
                   torch.full((5,), 0.6), torch.device("cpu"), torch.float32)
    assert libs == [np, np]
