"""Forecast calibration of a recorded run: empirical coverage of the forecasts' probability regions.

Definitions:

- **Region.** The level-``a`` region of a forecast (one agent, one horizon step) is its **highest-density
  region** (HDR, Hyndman 1996): ``{x : p(x) >= tau_a}`` with ``tau_a`` chosen so that it holds mass ``a``. For
  one Gaussian it is the Mahalanobis ellipse ``d^2 <= -2 ln(1 - a)`` (the chi-square quantile of 2 degrees of
  freedom); for a mixture it is the smallest set holding mass ``a``, possibly several disjoint pieces around the
  modes (neither the union of per-mode ellipses, which over-covers, nor one ellipse of the mixture's moments).
- **Coverage test.** The actual position ``x`` is inside the level-``a`` HDR iff ``u(x) = P_X(p(X) > p(x)) <= a``
  (``X`` drawn from the forecast). For one Gaussian ``u = 1 - exp(-d^2 / 2)`` exactly; for a mixture ``u`` is
  estimated by Monte Carlo with :data:`HDR_SAMPLES` draws (stratified over the weights, fixed seed: the same
  bag scores the same; standard error about 0.7 % of ``u`` near ``a = 0.95``). Modes of zero weight are ignored.
- **Which forecasts.** Every usable ``/pedestrians/predictions`` message of the task window (the CP's
  selection, :mod:`.metrics`), at the horizon steps :data:`~.predictions.COVERAGE_STEPS` (1, 5, 10, 20: the
  positions at ``stamp + k dt``), whose time ``stamp + k dt`` lies within the recorded ground truth.
- **Actual position.** The ground-truth pedestrian matched to the forecast agent, linearly interpolated at
  ``stamp + k dt``. Tracker ids are not the simulator's, so agents are matched at the message's stamp: the
  forecast's implied current position (:attr:`~.predictions.PredictionStep.origins`) against the ground truth
  at ``stamp``, greedily by distance, each pedestrian at most once, within :data:`ASSOCIATION_GATE` (a
  forecast of a track with no pedestrian that close, e.g. a false track, is left out). The match is made once
  per message, before the outcome is known, so it does not favour coverage.
- **The paper's model beside it.** With ``reference_noise_std`` (the run's predictor ``noise_std``), the same
  pairs are tested once more against the paper's Sigma_w model on the recorded means and weights: every mode's
  covariance replaced by ``k dt^2 s^2 I`` at step ``k``
  (:func:`dra_mppi_ros.prediction.noise_model.motion_noise_covariances`, the covariances the predictor publishes
  with ``uncertainty: paper``; the means and weights do not depend on the uncertainty model). Reported for the
  95 % region (:func:`reference_coverage_column`): what the paper's model would have covered in a calibrated run.
- **Coverage** at (level, step): the fraction of these (message, agent) pairs inside the region. Perfectly
  calibrated forecasts give ``a``; below ``a`` the forecasts are overconfident. Pairs of one run are
  correlated (the same pedestrian over successive messages), so a run's coverage is noisier than its count
  suggests; the tables pool every run of a scenario x planner.
"""

from __future__ import annotations

import logging
import math
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.predictions import COVERAGE_STEPS, PredictionStep
from dra_mppi_ros.jit import optional_kernel
from dra_mppi_ros.prediction.noise_model import motion_noise_covariances

#: Probability levels of the regions whose coverage is reported.
COVERAGE_LEVELS = (0.5, 0.9, 0.95)
#: Largest distance (m) between a forecast's implied current position and its matched ground-truth pedestrian.
ASSOCIATION_GATE = 0.75
#: Level of the region tested against the paper's Sigma_w model (:func:`reference_coverage_column`).
REFERENCE_LEVEL = 0.95
#: Monte Carlo draws per forecast for a mixture's HDR test.
HDR_SAMPLES = 1000
_SEED = 20240613

_LOG = logging.getLogger(__name__)
_KERNEL_STATE: Dict[str, object] = {}


def coverage_column(level: float, step: int) -> str:
    """Name of the per-run field: ``coverage_95_s10`` is the fraction inside the 95 % region at step 10."""
    return "coverage_%d_s%d" % (int(round(100 * level)), step)


def reference_coverage_column(step: int) -> str:
    """Name of the per-run field: ``coverage_paper_95_s10`` is the fraction inside the 95 % region of the paper's
    Sigma_w model (on the recorded means) at step 10."""
    return "coverage_paper_%d_s%d" % (int(round(100 * REFERENCE_LEVEL)), step)


def count_column(step: int) -> str:
    """Name of the per-run field counting the (message, agent) pairs tested at ``step``."""
    return "coverage_n_s%d" % step


def interpolate_crowd(stamps: np.ndarray, positions: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Positions [Q, P, 2] of every pedestrian at times ``t`` [Q], linear between the recorded samples ``stamps``
    [M] / ``positions`` [M, P, 2] (NaN where absent); NaN outside the recorded span or next to an absent sample."""
    t = np.asarray(t, dtype=float)
    out = np.full((t.shape[0],) + positions.shape[1:], np.nan)
    if stamps.shape[0] == 0 or t.shape[0] == 0:
        return out
    inside = (t >= stamps[0] - 1e-9) & (t <= stamps[-1] + 1e-9)
    hi = np.clip(np.searchsorted(stamps, t, side="left"), 0, stamps.shape[0] - 1)
    lo = np.clip(hi - 1, 0, stamps.shape[0] - 1)
    exact = np.abs(stamps[hi] - t) <= 1e-9
    lo = np.where(exact, hi, lo)
    span = stamps[hi] - stamps[lo]
    frac = np.where(span > 0, (t - stamps[lo]) / np.where(span > 0, span, 1.0), 0.0)
    value = positions[lo] + frac[:, None, None] * (positions[hi] - positions[lo])
    out[inside] = value[inside]
    return out


def associate(origins: np.ndarray, truth: np.ndarray, gate: float = ASSOCIATION_GATE) -> np.ndarray:
    """For each forecast agent (``origins`` [N, 2]) the column of its ground-truth pedestrian in ``truth`` [P, 2]
    (NaN rows: absent), or -1: greedy by distance, one-to-one, within ``gate``."""
    n = origins.shape[0]
    match = np.full(n, -1, dtype=np.int64)
    if n == 0 or truth.shape[0] == 0:
        return match
    distance = np.linalg.norm(origins[:, None, :] - truth[None, :, :], axis=-1)
    distance = np.where(np.isfinite(distance), distance, np.inf)
    order = np.argsort(distance, axis=None, kind="stable")
    used_rows, used_cols = set(), set()
    for flat in order:
        d = distance.flat[flat]
        if not d <= gate:
            break
        row, col = divmod(int(flat), truth.shape[0])
        if row in used_rows or col in used_cols:
            continue
        match[row] = col
        used_rows.add(row)
        used_cols.add(col)
        if len(used_rows) == n:
            break
    return match


def _inverse_and_logdet(covariances: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Inverse and log-determinant of 2 x 2 covariances [..., 2, 2] (a tiny floor keeps singular ones usable)."""
    c = 0.5 * (covariances + np.swapaxes(covariances, -1, -2)) + 1e-12 * np.eye(2)
    a, b, d = c[..., 0, 0], c[..., 0, 1], c[..., 1, 1]
    det = np.maximum(a * d - b * b, 1e-24)
    inverse = np.stack([np.stack([d, -b], -1), np.stack([-b, a], -1)], -2) / det[..., None, None]
    return inverse, np.log(det)


def _mixture_density(x: np.ndarray, means: np.ndarray, inverse: np.ndarray, logdet: np.ndarray,
                     weights: np.ndarray) -> np.ndarray:
    """Mixture density at ``x`` [Q, L, 2] of Q mixtures (``means`` [Q, M, 2], ``inverse`` [Q, M, 2, 2], ``logdet``
    [Q, M], ``weights`` [Q, M]) -> [Q, L]."""
    diff = x[:, :, None, :] - means[:, None, :, :]  # [Q, L, M, 2]
    d2 = np.einsum("qlmi,qmij,qlmj->qlm", diff, inverse, diff)
    log_mode = -0.5 * d2 - 0.5 * logdet[:, None, :] - math.log(2.0 * math.pi)
    return np.einsum("qlm,qm->ql", np.exp(log_mode), weights)


def hdr_levels(x: np.ndarray, means: np.ndarray, covariances: np.ndarray, weights: np.ndarray,
               samples: int = HDR_SAMPLES, seed: int = _SEED) -> np.ndarray:
    """``u(x)`` [Q]: the mass of the forecast's density above its value at ``x`` (module docstring), for Q
    forecasts (``x`` [Q, 2], ``means`` [Q, M, 2], ``covariances`` [Q, M, 2, 2], ``weights`` [Q, M]); ``x`` is in
    the level-``a`` HDR iff ``u(x) <= a``.

    Mixtures run in the compiled kernel of :mod:`.hdr_kernel` when numba is available, otherwise in numpy
    (:func:`_hdr_levels_numpy`); both make the same draws and agree up to the rounding of ``exp``."""
    return _hdr_levels(x, means, covariances, weights, samples, seed, _compiled_kernel())


def _hdr_levels_numpy(x: np.ndarray, means: np.ndarray, covariances: np.ndarray, weights: np.ndarray,
                      samples: int = HDR_SAMPLES, seed: int = _SEED) -> np.ndarray:
    """:func:`hdr_levels` in numpy (the path without numba): chunks of 256 forecasts, [Q, L, M] temporaries."""
    return _hdr_levels(x, means, covariances, weights, samples, seed, None)


def _hdr_levels(x: np.ndarray, means: np.ndarray, covariances: np.ndarray, weights: np.ndarray, samples: int,
                seed: int, kernel: Optional[Callable[..., None]]) -> np.ndarray:
    """:func:`hdr_levels` with the mixtures' Monte Carlo test in ``kernel`` (:func:`.hdr_kernel._hdr_rows`) or,
    when None, in numpy."""
    q = x.shape[0]
    u = np.zeros(q)
    if q == 0:
        return u
    weights = np.where(weights > 0, weights, 0.0)
    weights = weights / np.sum(weights, axis=1, keepdims=True)
    inverse, logdet = _inverse_and_logdet(covariances)
    single = np.count_nonzero(weights > 0, axis=1) == 1
    if np.any(single):
        mode = np.argmax(weights[single], axis=1)
        rows = np.flatnonzero(single)
        diff = x[single] - means[rows, mode]
        d2 = np.einsum("qi,qij,qj->q", diff, inverse[rows, mode], diff)
        u[single] = 1.0 - np.exp(-0.5 * d2)
    rows = np.flatnonzero(~single)
    if rows.size:
        rng = np.random.default_rng(seed)
        z = rng.standard_normal((samples, 2))
        strata = (np.arange(samples) + 0.5) / samples  # stratified mode choice: each mode gets ~ w * L draws
        rng.shuffle(strata)
        c = 0.5 * (covariances[rows] + np.swapaxes(covariances[rows], -1, -2))
        a, b, d = c[..., 0, 0], c[..., 0, 1], c[..., 1, 1]
        l11 = np.sqrt(np.maximum(a, 0.0))
        l21 = np.where(l11 > 0, b / np.where(l11 > 0, l11, 1.0), 0.0)
        l22 = np.sqrt(np.maximum(d - l21 ** 2, 0.0))
        if kernel is not None:
            out = np.zeros(rows.size)
            f64 = np.ascontiguousarray
            kernel(np.arange(rows.size, dtype=np.int64), f64(x[rows], dtype=float), f64(means[rows], dtype=float),
                   f64(inverse[rows], dtype=float), f64(logdet[rows], dtype=float), f64(weights[rows], dtype=float),
                   f64(l11, dtype=float), f64(l21, dtype=float), f64(l22, dtype=float), z, strata, out)
            u[rows] = out
            return u
        for chunk in np.array_split(np.arange(rows.size), max(1, rows.size // 256)):
            r = rows[chunk]
            cumulative = np.cumsum(weights[r], axis=1)
            mode = np.minimum((strata[None, :, None] > cumulative[:, None, :]).sum(-1), weights.shape[1] - 1)  # [Q, L]
            pick = np.take_along_axis
            mx = pick(means[r][..., 0], mode, 1)
            my = pick(means[r][..., 1], mode, 1)
            s11, s21, s22 = pick(l11[chunk], mode, 1), pick(l21[chunk], mode, 1), pick(l22[chunk], mode, 1)
            draws = np.stack([mx + s11 * z[None, :, 0], my + s21 * z[None, :, 0] + s22 * z[None, :, 1]], -1)
            density_draws = _mixture_density(draws, means[r], inverse[r], logdet[r], weights[r])
            density_x = _mixture_density(x[r][:, None, :], means[r], inverse[r], logdet[r], weights[r])
            u[r] = np.mean(density_draws > density_x, axis=1)
    return u


def _compiled_kernel() -> Optional[Callable[..., None]]:
    """The compiled kernel of :mod:`.hdr_kernel` (compiled or loaded from numba's cache once per process), or
    None when numba is not importable or cannot compile here (the reason is logged once at debug level and the
    numpy path runs)."""
    return optional_kernel(_KERNEL_STATE, _compile_hdr, "hdr_levels", "numpy", _LOG)


def _compile_hdr() -> Callable[..., None]:
    from dra_mppi_ros.evaluation.hdr_kernel import compile_kernel

    return compile_kernel()


def coverage_counts(steps: Sequence[PredictionStep], crowd_stamps: np.ndarray, crowd_positions: np.ndarray,
                    levels: Sequence[float] = COVERAGE_LEVELS,
                    reference_noise_std: Optional[float] = None) -> Dict[str, float]:
    """Per-run coverage fields: :func:`count_column` (pairs tested per step) and :func:`coverage_column`
    (fraction inside, NaN without pairs) for every step of :data:`COVERAGE_STEPS` and ``levels``; with
    ``reference_noise_std`` also :func:`reference_coverage_column` (the paper's model, module docstring)."""
    out: Dict[str, float] = {}
    pairs: Dict[int, List[Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {
        k: [] for k in COVERAGE_STEPS}
    usable = [s for s in steps if s.ids.shape[0] and not math.isnan(s.dt)]
    if usable and crowd_positions.shape[1]:
        now = interpolate_crowd(crowd_stamps, crowd_positions, np.array([s.stamp for s in usable]))
        for j, step in enumerate(usable):
            match = associate(step.origins, now[j])
            agents = np.flatnonzero(match >= 0)
            if agents.size == 0:
                continue
            targets = np.array([step.stamp + k * step.dt for k in step.horizon_steps])
            later = interpolate_crowd(crowd_stamps, crowd_positions, targets)  # [S, P, 2]
            for s_index, k in enumerate(step.horizon_steps):
                x = later[s_index, match[agents]]  # [A, 2]
                seen = np.all(np.isfinite(x), axis=1)
                if np.any(seen):
                    a = agents[seen]
                    pairs[k].append((x[seen], step.horizon_means[a, :, s_index],
                                     step.horizon_covariances[a, :, s_index], step.weights[a],
                                     np.full(a.shape[0], step.dt)))
    for k in COVERAGE_STEPS:
        reference = float("nan")
        if pairs[k]:
            modes = max(p[1].shape[1] for p in pairs[k])
            x = np.concatenate([p[0] for p in pairs[k]])
            means = np.concatenate([_pad(p[1], modes, 0.0) for p in pairs[k]])
            covariances = np.concatenate([_pad(p[2], modes, 1.0) for p in pairs[k]])
            weights = np.concatenate([_pad(p[3], modes, 0.0) for p in pairs[k]])
            u = hdr_levels(x, means, covariances, weights)
            if reference_noise_std is not None:
                periods, which = np.unique(np.concatenate([p[4] for p in pairs[k]]), return_inverse=True)
                paper = np.stack([motion_noise_covariances(k, float(d), reference_noise_std)[k - 1]
                                  for d in periods])[which]
                paper = np.broadcast_to(paper[:, None], covariances.shape)
                reference = float(np.mean(hdr_levels(x, means, paper, weights) <= REFERENCE_LEVEL))
        else:
            u = np.zeros(0)
        out[count_column(k)] = float(u.shape[0])
        for level in levels:
            out[coverage_column(level, k)] = float(np.mean(u <= level)) if u.size else float("nan")
        if reference_noise_std is not None:
            out[reference_coverage_column(k)] = reference
    return out


def _pad(values: np.ndarray, modes: int, fill: float) -> np.ndarray:
    """Pad the mode axis (1) of ``values`` to ``modes``; covariances are padded with the identity."""
    missing = modes - values.shape[1]
    if missing <= 0:
        return values
    shape = list(values.shape)
    shape[1] = missing
    if values.ndim == 4:  # covariances [A, M, 2, 2]
        pad = np.broadcast_to(np.eye(2), shape).copy()
    else:
        pad = np.full(shape, fill)
    return np.concatenate([values, pad], axis=1)
