"""Halton-spline control noise (the "halton-spline" mode of Pezzato et al.'s mppi_torch, re-derived).

A scrambled Halton sequence gives ``K`` low-discrepancy points in ``[0, 1)^(n_knots * n_u)``; the
Gaussian inverse CDF maps each coordinate to a standard normal knot value; knots sit every
``knot_every`` steps on ``[0, T]`` and an interpolating spline of degree ``degree`` through them gives
a smooth value at every step ``0 .. T-1``. Interpolation is linear in the knot values, so it is one
``[T, n_knots]`` matrix; its rows are normalised to unit norm so that every step has unit variance
(between knots a spline of i.i.d. knots would otherwise have less). Each channel is then scaled by its
standard deviation.

The noise is generated once at construction. With ``shift_each_step`` a Cranley-Patterson rotation
(``u -> (u + s) mod 1`` with one uniform ``s`` per coordinate, from a seeded torch generator) is applied
at every :meth:`HaltonSplineNoise.sample`: the set stays low-discrepancy but differs between steps.
Without it (the paper's choice) the same ``K`` perturbations are reused around each warm start.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
import torch
from scipy.interpolate import make_interp_spline
from scipy.stats import norm

try:  # scipy >= 1.7
    from scipy.stats import qmc
except ImportError:  # pragma: no cover - older scipy (ROS Noetic's pins allow 1.6)
    qmc = None

_EPS = 1e-6


def _first_primes(count: int) -> np.ndarray:
    primes = []
    candidate = 2
    while len(primes) < count:
        if all(candidate % p for p in primes if p * p <= candidate):
            primes.append(candidate)
        candidate += 1
    return np.array(primes)


def scrambled_halton(num_points: int, dims: int, seed: int) -> np.ndarray:
    """``[num_points, dims]`` points of a Halton sequence in ``[0, 1)`` with seeded digit scrambling.

    ``scipy.stats.qmc.Halton(scramble=True, seed=seed)`` when available; otherwise the radical inverse in
    the first ``dims`` prime bases with one random permutation of the digits per base (same construction).
    """
    if qmc is not None:
        return qmc.Halton(d=dims, scramble=True, seed=seed).random(num_points)
    rng = np.random.default_rng(seed)
    out = np.zeros((num_points, dims))
    index = np.arange(num_points)
    for j, base in enumerate(_first_primes(dims)):
        perm = rng.permutation(int(base))
        value, scale, rest = np.zeros(num_points), 1.0 / base, index.copy()
        for _ in range(int(np.ceil(np.log(max(num_points, 2)) / np.log(base))) + 8):
            value += perm[rest % base] * scale
            rest //= base
            scale /= base
        out[:, j] = value
    return out


def spline_interpolation_matrix(horizon: int, knot_every: int, degree: int) -> np.ndarray:
    """Matrix ``W`` [horizon, n_knots] with ``noise[t] = W[t] @ knots``, rows normalised to unit norm.

    Knots lie at steps ``0, knot_every, 2 * knot_every, ...`` up to the first one ``>= horizon - 1``.
    The spline degree is lowered when there are too few knots (down to linear).
    """
    if horizon < 1 or knot_every < 1 or degree < 1:
        raise ValueError("spline_interpolation_matrix: horizon, knot_every, degree must be >= 1")
    n_knots = max(2, int(np.ceil((horizon - 1) / knot_every)) + 1)
    knot_t = np.arange(n_knots, dtype=float) * knot_every
    degree = min(degree, n_knots - 1)
    spline = make_interp_spline(knot_t, np.eye(n_knots), k=degree)
    matrix = spline(np.arange(horizon, dtype=float))
    return matrix / np.linalg.norm(matrix, axis=1, keepdims=True)


class HaltonSplineNoise:
    """``K`` smooth Gaussian-like noise sequences ``[K, T, n_u]`` built from a scrambled Halton set.

    ``std`` [n_u] scales each control channel. Deterministic for a given ``seed``.
    """

    def __init__(
        self,
        num_samples: int,
        horizon: int,
        std: Sequence[float],
        knot_every: int = 2,
        degree: int = 3,
        seed: int = 0,
        shift_each_step: bool = False,
        device: Optional[torch.device] = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        std_np = np.asarray(std, dtype=float).reshape(-1)
        if num_samples < 1:
            raise ValueError("HaltonSplineNoise: num_samples must be >= 1, got %r" % (num_samples,))
        if not np.all(np.isfinite(std_np)) or np.any(std_np < 0):
            raise ValueError("HaltonSplineNoise: std must be finite and >= 0, got %r" % (list(std_np),))
        self.num_samples = int(num_samples)
        self.horizon = int(horizon)
        self.num_controls = int(std_np.shape[0])
        self.seed = int(seed)
        self.shift_each_step = bool(shift_each_step)
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.dtype = dtype
        matrix = spline_interpolation_matrix(self.horizon, knot_every, degree)
        self.num_knots = matrix.shape[1]
        dims = self.num_knots * self.num_controls
        uniform = scrambled_halton(self.num_samples, dims, self.seed)
        self._uniform = torch.as_tensor(uniform, dtype=dtype, device=self.device)
        self._matrix_t = torch.as_tensor(matrix.T.copy(), dtype=dtype, device=self.device)  # [n_knots, T]
        self._std = torch.as_tensor(std_np, dtype=dtype, device=self.device)
        knots = norm.ppf(np.clip(uniform, _EPS, 1.0 - _EPS))
        knots = knots.reshape(self.num_samples, self.num_controls, self.num_knots)
        self._fixed = self._to_noise(torch.as_tensor(knots, dtype=dtype, device=self.device))
        self._generator = torch.Generator(device=self.device)
        self.reset()

    def reset(self) -> None:
        """Restart the per-step shifts from the seed (no effect without ``shift_each_step``)."""
        self._generator.manual_seed(self.seed + 7919)

    def _to_noise(self, knots: torch.Tensor) -> torch.Tensor:
        """Knot values [K, n_u, n_knots] -> scaled noise [K, T, n_u] (one [K n_u, n_knots] x [n_knots, T] product)."""
        k, n_u, n_knots = knots.shape
        flat = torch.mm(knots.reshape(k * n_u, n_knots), self._matrix_t)  # [K n_u, T]
        return flat.reshape(k, n_u, -1).transpose(1, 2) * self._std

    def sample(self) -> torch.Tensor:
        """Noise [K, T, n_u] for this step (the same tensor every call unless ``shift_each_step``; do not modify)."""
        if not self.shift_each_step:
            return self._fixed
        shift = torch.rand(self._uniform.shape[1], generator=self._generator, dtype=self._uniform.dtype,
                           device=self.device)
        uniform = torch.remainder(self._uniform + shift, 1.0).clamp_(_EPS, 1.0 - _EPS)
        knots = torch.erfinv(uniform.mul_(2.0).sub_(1.0)).mul_(np.sqrt(2.0))  # Gaussian inverse CDF
        return self._to_noise(knots.reshape(self.num_samples, self.num_controls, self.num_knots))
