"""``grid``: agrees with ``exact`` within its documented interpolation error."""

from __future__ import annotations

import numpy as np
import torch

from dra_mppi_ros.risk import make_estimator
from dra_mppi_ros.risk.scenes import crowd_scene


def test_agrees_with_exact_on_crowd_scenes():
    exact, grid = make_estimator("exact"), make_estimator("grid")
    rng = np.random.default_rng(21)
    mis, n, worst = 0.0, 0, 0.0
    for modes, anisotropic in ((1, False), (1, True), (4, True)):
        scene = crowd_scene(rng, agents=8, modes=modes, anisotropic=anisotropic, rollouts=150)
        e, g = exact(*scene.arrays), grid(*scene.arrays)
        mis += float(((e > 0.05) != (g > 0.05)).float().sum())
        n += e.numel()
        worst = max(worst, float((e - g).abs().max()))
    assert mis / n < 0.002 and worst < 5e-3, (mis / n, worst)


def test_exact_at_grid_nodes():
    # A rollout sitting on a node reads that node's value: the exact joint CP.
    grid = make_estimator("grid", dtype=torch.float64)
    means = np.array([[[[0.4, 0.1]]]])
    covs = (0.2**2 * np.eye(2))[None, None, None]
    positions = np.array([[[0.0, 0.0]], [[-1.0, 0.5]]])  # the grid origin is the lowest corner
    got = grid(positions, means, covs, np.ones((1, 1)), 0.6)
    expected = make_estimator("exact", dtype=torch.float64)(positions, means, covs, np.ones((1, 1)), 0.6)
    assert abs(float(got[1, 0] - expected[1, 0])) < 1e-12


def test_spacing_follows_the_sharpest_mode():
    grid = make_estimator("grid", spacing_ratio=0.5, min_spacing=0.01, max_spacing=0.2)
    from dra_mppi_ros.risk.inputs import prepare_inputs

    covs = np.stack([np.eye(2) * 0.1**2, np.eye(2) * 1.0**2])[None, None]  # T = 2
    inputs = prepare_inputs(np.zeros((3, 2, 2)), np.zeros((1, 1, 2, 2)), covs, np.ones((1, 1)), 0.6,
                            torch.device("cpu"), torch.float32)
    assert torch.allclose(grid.spacing(inputs), torch.tensor([0.05, 0.2]))
