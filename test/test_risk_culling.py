"""``exact``'s culling: skipped (rollout, step, mode) entries change no CP by more than 1e-9."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dra_mppi_ros.risk import make_estimator
from dra_mppi_ros.risk.exact import CULL_TOLERANCE, cull_sigmas, normal_tail
from dra_mppi_ros.risk.inputs import prepare_inputs
from dra_mppi_ros.risk.scenes import crowd_scene

CPU = torch.device("cpu")


def estimators(dtype=torch.float64):
    """(culled, reference) per path: the culled torch path against the unculled torch estimator and, where numba
    is there, the compiled path against itself evaluating every entry (its kernels are more accurate than the
    torch path's, so each path is checked against its own unculled self)."""
    torch_path = make_estimator("exact", dtype=dtype)
    torch_path._kernel = None
    pairs = [(torch_path, make_estimator("exact", dtype=dtype, cull=False))]
    compiled = make_estimator("exact", dtype=dtype)
    if compiled._kernel is not None:
        everything = make_estimator("exact", dtype=dtype)
        everything.kernel_sigmas = math.inf
        pairs.append((compiled, everything))
    return pairs


def rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("agents", [1, 2, 12, 48, 96, 500])
def test_cull_sigmas_is_the_smallest_k_meeting_the_tolerance(agents):
    k = cull_sigmas(agents)
    assert agents * normal_tail(k) <= CULL_TOLERANCE
    assert agents * normal_tail(k - 1e-6) > CULL_TOLERANCE * (1 - 1e-6)


@pytest.mark.parametrize("modes,anisotropic", [(1, False), (1, True), (4, True), (4, False)])
def test_culled_equals_unculled_on_random_crowds(modes, anisotropic):
    rng = np.random.default_rng(11 + modes + 10 * anisotropic)
    for _ in range(2):
        scene = crowd_scene(rng, agents=int(rng.integers(4, 12)), modes=modes, anisotropic=anisotropic, rollouts=50,
                            horizon=10)
        inputs = prepare_inputs(*scene.arrays, CPU, torch.float64)
        for est, reference in estimators():
            expected_agents = reference.agent_probabilities(inputs)
            expected = reference(*scene.arrays)
            assert reference.stats["evaluated"] == reference.stats["candidates"]
            assert (est.agent_probabilities(inputs) - expected_agents).abs().max() < 1e-9
            got = est(*scene.arrays)
            assert (got - expected).abs().max() < CULL_TOLERANCE
            assert est.stats["evaluated"] < est.stats["candidates"]


def test_culled_float32_matches_within_rounding():
    rng = np.random.default_rng(5)
    scene = crowd_scene(rng, agents=6, modes=4, anisotropic=True, rollouts=50, horizon=10)
    expected = make_estimator("exact", dtype=torch.float64, cull=False)(*scene.arrays).to(torch.float32)
    for est, _ in estimators(torch.float32):
        got = est(*scene.arrays)
        assert got.dtype == torch.float32
        assert (got - expected).abs().max() < 2e-6


def _ring(radius: float, offset: float, count: int = 64) -> np.ndarray:
    angle = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    return offset * np.stack([np.cos(angle), np.sin(angle)], axis=-1)


@pytest.mark.parametrize("std1,std2,angle", [(0.2, 0.2, 0.0), (0.05, 0.05, 0.0), (0.1, 0.5, 0.4),
                                             (0.03, 0.24, 1.2), (0.6, 0.9, 2.0)])
def test_entries_right_at_the_bound(std1, std2, angle):
    """Discs at r + k σ_major ± 1e-6 around one mode (plus a second, far agent so that N_o = 2): every entry
    culled or not agrees with the reference, and the reference mass at the bound is below Φ̄(k)."""
    r = 0.6
    n_o = 2
    k = cull_sigmas(n_o)
    cov = rotation(angle) @ np.diag([std1**2, std2**2]) @ rotation(angle).T
    centre = np.array([2.0, -1.0])
    bound = r + k * std2
    points = []
    for offset in (bound - 1e-6, bound, bound + 1e-6, r + k * std1, r + k * std1 + 1e-6):
        points.append(centre + _ring(r, offset))
    # Along the principal axes exactly, at the per-axis bounds.
    minor = rotation(angle) @ np.array([1.0, 0.0])
    major = rotation(angle) @ np.array([0.0, 1.0])
    for axis, std in ((minor, std1), (major, std2)):
        for delta in (-1e-6, 0.0, 1e-6):
            points.append(centre + np.outer([1.0, -1.0], axis) * (r + k * std + delta))
    positions = np.concatenate(points)[:, None, :]
    means = np.zeros((n_o, 1, 1, 2))
    means[0, 0, 0] = centre
    means[1, 0, 0] = centre + [50.0, 0.0]
    covs = np.broadcast_to(cov, (n_o, 1, 1, 2, 2)).copy()
    weights = np.ones((n_o, 1))
    for est, reference in estimators():
        expected = reference(positions, means, covs, weights, r)
        assert float(expected.max()) < 1.0  # some entries are inside the reach, some beyond
        got = est(positions, means, covs, weights, r)
        assert (got - expected).abs().max() < CULL_TOLERANCE
    # Beyond the reach of the major axis the mass is below the bound (the proof's claim).
    d = np.linalg.norm(positions[:, 0] - centre, axis=1)
    beyond = d >= bound
    assert float(expected[torch.from_numpy(beyond), 0].max()) <= normal_tail(k) * (1 + 1e-6)


def test_compiled_path_is_deterministic():
    rng = np.random.default_rng(9)
    scene = crowd_scene(rng, agents=16, modes=4, anisotropic=True, rollouts=200)
    est = make_estimator("exact")
    first = est(*scene.arrays)
    again = make_estimator("exact")(*scene.arrays)
    assert torch.equal(first, est(*scene.arrays))
    assert torch.equal(first, again)


def test_mixture_with_sharp_and_wide_modes():
    """Hermite (sharp isotropic), series and anisotropic modes of one agent, rollouts grazing each reach."""
    rng = np.random.default_rng(2)
    steps = 6
    means = np.zeros((3, 3, steps, 2))
    covs = np.zeros((3, 3, steps, 2, 2))
    for o in range(3):
        for m, (s1, s2) in enumerate(((0.02, 0.02), (0.3, 0.3), (0.1, 0.7))):
            means[o, m] = rng.uniform(-2, 2, 2) + np.linspace(0, 1, steps)[:, None]
            rot = rotation(rng.uniform(0, math.pi))
            covs[o, m] = rot @ np.diag([s1**2, s2**2]) @ rot.T
    weights = np.array([[0.5, 0.3, 0.2], [0.2, 0.0, 0.8], [1.0, 0.0, 0.0]])
    positions = rng.uniform(-4, 4, (300, steps, 2))
    for est, reference in estimators():
        expected = reference(positions, means, covs, weights, 0.55)
        assert (est(positions, means, covs, weights, 0.55) - expected).abs().max() < CULL_TOLERANCE


def test_input_cache_reuses_only_unchanged_tensors():
    """The estimator reuses the checked mixture for the same tensors (the planner's samples, then plan) and
    notices in-place changes and new objects."""
    rng = np.random.default_rng(4)
    scene = crowd_scene(rng, agents=5, modes=4, anisotropic=True, rollouts=30, horizon=8)
    positions, means, covs, weights, radius = (torch.as_tensor(a) for a in scene.arrays)
    est, fresh = make_estimator("exact"), make_estimator("exact")
    first = est(positions, means, covs, weights, radius)
    assert torch.equal(first, fresh(positions, means, covs, weights, radius))
    other = positions[:1] + 0.3
    assert torch.equal(est(other, means, covs, weights, radius), make_estimator("exact")(other, means, covs,
                                                                                         weights, radius))
    means.add_(0.5)  # in place: the version changes, the cache must not answer
    assert torch.equal(est(positions, means, covs, weights, radius),
                       make_estimator("exact")(positions, means, covs, weights, radius))
    bad = means.clone()
    bad[0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError):
        est(positions, bad, covs, weights, radius)


def test_the_pair_table_is_reused_only_for_the_same_prediction():
    """The compiled path keeps its per-pair table for the next call on the same prediction tensors (the planner's
    samples then plan); new rollouts, a new prediction or one changed in place give the fresh estimator's CP."""
    rng = np.random.default_rng(23)
    scene = crowd_scene(rng, agents=10, modes=4, anisotropic=False, rollouts=60, horizon=10)
    positions, means, covariances, weights, radius = (torch.as_tensor(np.asarray(x)) if not isinstance(x, float)
                                                      else x for x in scene.arrays)
    shared = make_estimator("exact", dtype=torch.float64)

    def fresh(*arrays):
        return make_estimator("exact", dtype=torch.float64)(*arrays)

    first = shared(positions, means, covariances, weights, radius)
    assert torch.equal(first, fresh(positions, means, covariances, weights, radius))
    moved = positions + torch.tensor([0.4, -0.3], dtype=positions.dtype)
    assert torch.equal(shared(moved, means, covariances, weights, radius),
                       fresh(moved, means, covariances, weights, radius))
    covariances.mul_(2.0)  # in place: the cached table must not be used
    widened = shared(positions, means, covariances, weights, radius)
    assert torch.equal(widened, fresh(positions, means, covariances, weights, radius))
    assert not torch.equal(widened, first)
    other = covariances.clone() * 0.5
    assert torch.equal(shared(positions, means, other, weights, radius), first)


def test_compiled_path_with_an_agent_s_modes_not_contiguous():
    """The compiled path folds an agent once its last pair of a step is done; inputs whose modes are not grouped by
    agent (any hand-built MixtureInputs) are regrouped first and give the same CP as the grouped ones."""
    import dataclasses

    rng = np.random.default_rng(31)
    scene = crowd_scene(rng, agents=6, modes=3, anisotropic=True, rollouts=80, horizon=6)
    est = make_estimator("exact", dtype=torch.float64)
    if est._kernel is None:
        pytest.skip("numba is not importable here")
    inputs = prepare_inputs(*scene.arrays, CPU, torch.float64)
    perm = torch.from_numpy(rng.permutation(inputs.num_modes))
    assert bool((inputs.agent[perm][1:] < inputs.agent[perm][:-1]).any())
    shuffled = dataclasses.replace(inputs, means=inputs.means[perm], covariances=inputs.covariances[perm],
                                   weights=inputs.weights[perm], agent=inputs.agent[perm], radius=inputs.radius[perm])
    grouped = est.joint_probability(inputs)
    again = make_estimator("exact", dtype=torch.float64)
    assert (again.joint_probability(shuffled) - grouped).abs().max() < 1e-14
    assert (again.agent_probabilities(shuffled) - est.agent_probabilities(inputs)).abs().max() < 1e-14
    assert float(grouped.max()) > 1e-3
