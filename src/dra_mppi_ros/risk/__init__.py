"""Joint collision probability (CP) of robot rollouts with pedestrians predicted as Gaussian mixtures.

One call for every method::

    cp = joint_collision_probability(positions, means, covariances, weights, radius, method="exact")

``positions`` [K, T, 2] robot positions (K rollouts, T steps); ``means`` [N_o, N_m, T, 2],
``covariances`` [N_o, N_m, T, 2, 2], ``weights`` [N_o, N_m] the mixture of each of N_o agents
(zero-weight modes are padding); ``radius`` float or [N_o], robot radius + agent radius (m). Torch
or numpy in; a torch [K, T] tensor out (float32 unless ``dtype=`` says otherwise, on the device of
``positions`` if it is a tensor, else the CPU). N_o = 0 gives zeros. For the planner's hot path
build the estimator once, ``est = make_estimator(method, device=..., dtype=..., **options)``, and
call ``est(positions, means, covariances, weights, radius)``: everything random or tabulated is made
at construction.

Methods (:data:`METHODS`; :data:`DEFAULT_METHOD` is ``exact``). Errors are against ``exact``,
misclassification is of P̂ > σ = 0.05 on random crowd scenes (``scripts/risk_accuracy``, K = 400,
T = 20, 4–12 pedestrians); costs are one CPU thread of the development machine
(``scripts/benchmark_risk``), K = 400, T = 20.

- ``exact`` — the true joint CP under independence, 1 − Π_o (1 − P^o), P^o the mixture's mass in the
  disc: the noncentral χ² CDF as a Poisson series (Horner in d²/2s²) or Gauss–Hermite for isotropic
  modes, an adaptive 1-D integral (only where the mode can reach the disc) for anisotropic ones
  (:mod:`.exact`, :mod:`.disc_mass`). Error < 1e-6 (float32; 1e-7 float64).
  (rollout, step, mode) entries that provably hold less than 1e-9 / N_o of their mode are culled (the
  joint CP moves by < 1e-9; :func:`.exact.cull_sigmas`); on CPUs with numba the rest runs in a compiled
  kernel (:mod:`.exact_kernel`: series for both kinds of mode, ~1e-10 per entry) — 6–13 % of the
  entries survive in a 48 × 4-mode crowd.
  Cost with numba 0.35–0.5 ms for 4–12 agents, ~0.7 ms for 8 agents × 4 modes, 0.5–1.0 ms when anisotropic
  (2026-12-19); the torch path (CUDA tensors, or no numba) takes several times that on a CPU.
- ``monte_carlo`` — the paper's estimator exactly (rectangle per step, N_mc uniform points drawn once,
  P_joint = 1 − Π(1 − p) on *densities*, P̂ = π r² / N_in Σ P_joint 1[in disc]) with a sorted
  band/cell structure instead of the dense K × N_mc mask (:mod:`.monte_carlo`, which also documents
  the density-mixing bias). Misclassified ~0.4 %, mean abs. error ~3e-3, N_mc = 20000. Cost on a CPU
  ~21–32 ms with the numba kernel (:mod:`.monte_carlo_kernel`, compiled at construction), 70–110 ms in
  plain torch (CUDA tensors, or no numba); see :mod:`.monte_carlo`.
- ``grid`` — exact disc masses at the nodes of a per-step grid whose spacing follows the sharpest
  mode, joint on the grid, bilinear interpolation at the rollouts (:mod:`.grid`), any mixture.
  Misclassified ~0.04 %, max error ~3e-3. Cost independent of K once the rollouts fill the grid; at
  K = 400 on a CPU it is slower than ``exact`` (~2–3×) — meant for large K or GPUs.
"""

from __future__ import annotations

import inspect
from typing import Any, Dict, Tuple, Union

import torch

from dra_mppi_ros.risk.estimator import RiskEstimator
from dra_mppi_ros.risk.exact import ExactEstimator
from dra_mppi_ros.risk.grid import GridEstimator
from dra_mppi_ros.risk.inputs import ArrayLike, RiskInputError, resolve_device
from dra_mppi_ros.risk.monte_carlo import MonteCarloEstimator

_CLASSES = {cls.name: cls for cls in (ExactEstimator, MonteCarloEstimator, GridEstimator)}

#: Names of the available methods, for ``method=`` and configuration choices.
METHODS: Tuple[str, ...] = tuple(_CLASSES)
#: The method used when none is named.
DEFAULT_METHOD = "exact"

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "RiskEstimator",
    "RiskInputError",
    "estimator_options",
    "joint_collision_probability",
    "make_estimator",
]


def estimator_options(method: str) -> Tuple[str, ...]:
    """The construction options ``method``'s class takes besides ``device`` and ``dtype`` (its signature)."""
    if method not in _CLASSES:
        raise ValueError("unknown risk method %r; choose one of %s" % (method, ", ".join(METHODS)))
    params = inspect.signature(_CLASSES[method].__init__).parameters
    return tuple(name for name in params if name not in ("self", "device", "dtype"))


def make_estimator(method: str = DEFAULT_METHOD, **options: Any) -> RiskEstimator:
    """A reusable estimator of ``method`` (one of :data:`METHODS`); ``options`` go to its class
    (all take ``device`` and ``dtype``; see each class for the rest)."""
    if method not in _CLASSES:
        raise ValueError("unknown risk method %r; choose one of %s" % (method, ", ".join(METHODS)))
    return _CLASSES[method](**options)


_CACHE: Dict[Tuple[Any, ...], RiskEstimator] = {}


def joint_collision_probability(positions: ArrayLike, means: ArrayLike, covariances: ArrayLike,
                                weights: ArrayLike, radius: Union[float, ArrayLike],
                                method: str = DEFAULT_METHOD, **options: Any) -> torch.Tensor:
    """Joint CP [K, T] of ``positions`` [K, T, 2] with the mixture (see the module docstring).

    ``options`` are the estimator's construction options (e.g. ``n_mc``, ``seed``, ``dtype``); one
    estimator per distinct (method, device, options) is built and cached.
    """
    options = dict(options)
    options["device"] = resolve_device(positions, options.get("device"))
    key = (method,) + tuple(sorted((name, repr(value)) for name, value in options.items()))
    estimator = _CACHE.get(key)
    if estimator is None:
        estimator = make_estimator(method, **options)
        _CACHE[key] = estimator
    return estimator(positions, means, covariances, weights, radius)
