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

Methods (:data:`METHODS`; :data:`DEFAULT_METHOD` is ``exact``):

- ``exact`` — the true joint CP under independence, 1 − Π_o (1 − P^o), P^o the mixture's mass in the
  disc: noncentral χ² (Poisson series / Gauss–Hermite) for isotropic modes, a rotated 1-D
  Gauss–Legendre integral for anisotropic ones (:mod:`.exact`, :mod:`.disc_mass`). Error < 1e-6.
"""

from __future__ import annotations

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
    "joint_collision_probability",
    "make_estimator",
]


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
