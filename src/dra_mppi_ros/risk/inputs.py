"""Conversion and validation of the risk estimators' inputs (torch or numpy in, torch out).

Shapes: ``positions`` [K, T, 2] robot positions of K rollouts over T steps; ``means``
[N_o, N_m, T, 2], ``covariances`` [N_o, N_m, T, 2, 2], ``weights`` [N_o, N_m] a Gaussian mixture per
agent; ``radius`` a float or [N_o] (robot radius + agent radius, m).

Modes whose weight is zero are padding: they are dropped before any check, so their means and
covariances may hold anything. The remaining (active) modes are flattened to Q = Σ_o #active(o)
entries with the owning agent's index, which is what every estimator works on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional, Tuple, Union

import numpy as np
import torch

#: Smallest standard deviation (m) a covariance is floored to, so that a deterministic prediction
#: (zero covariance) is a sharp but finite Gaussian.
MIN_STD = 1e-4

ArrayLike = Union[np.ndarray, torch.Tensor]


class RiskInputError(ValueError):
    """An input of a risk estimator has the wrong shape, a non-finite value or an invalid value."""


@dataclass
class MixtureInputs:
    """Validated inputs, flattened over the active modes, on one device in one dtype.

    - ``positions`` [K, T, 2], relative to ``origin``
    - ``means`` [Q, T, 2] (relative to ``origin``), ``covariances`` [Q, T, 2, 2]
    - ``weights`` [Q], ``agent`` [Q] int64 index of the owning agent, ``radius`` [Q] combined radius
    - ``agent_radius`` [N_o]; ``num_agents`` N_o (agents whose modes all have zero weight still count)
    - ``origin`` [2] (float64 tensor) that was subtracted from positions and means
    """

    positions: torch.Tensor
    means: torch.Tensor
    covariances: torch.Tensor
    weights: torch.Tensor
    agent: torch.Tensor
    radius: torch.Tensor
    agent_radius: torch.Tensor
    num_agents: int
    origin: torch.Tensor

    @property
    def num_rollouts(self) -> int:
        return int(self.positions.shape[0])

    @property
    def horizon(self) -> int:
        return int(self.positions.shape[1])

    @property
    def num_modes(self) -> int:
        return int(self.means.shape[0])


def _as_tensor(value: Any, name: str, device: torch.device) -> torch.Tensor:
    """``value`` as a tensor on ``device``, keeping float64 precision until the origin is removed."""
    if isinstance(value, torch.Tensor):
        tensor = value.detach()
        if not tensor.is_floating_point():
            tensor = tensor.to(torch.float64)
        return tensor.to(device)
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise RiskInputError("%s: cannot be read as a float array (%s)" % (name, error)) from None
    if not array.flags.writeable:
        array = array.copy()
    return torch.from_numpy(array).to(device)


def _check_finite(values: Union[np.ndarray, torch.Tensor], name: str) -> None:
    """Raise naming ``name`` and the first bad index when ``values`` (an array or a tensor) holds NaN or inf."""
    lib = np if isinstance(values, np.ndarray) else torch
    finite = lib.isfinite(values)
    if not bool(finite.all()):
        bad = (np.argwhere(~finite) if lib is np else torch.nonzero(~finite))[0].tolist()
        raise RiskInputError("%s contains NaN or inf (first at index %s)" % (name, bad))


def resolve_device(positions: Any, device: Optional[Union[str, torch.device]]) -> torch.device:
    """``device`` if given, else the device of ``positions`` when it is a tensor, else the CPU."""
    if device is not None:
        return torch.device(device)
    if isinstance(positions, torch.Tensor):
        return positions.device
    return torch.device("cpu")


def prepare_inputs(
    positions: ArrayLike,
    means: ArrayLike,
    covariances: ArrayLike,
    weights: ArrayLike,
    radius: Union[float, ArrayLike],
    device: torch.device,
    dtype: torch.dtype,
    cache: Optional[Dict[str, Any]] = None,
) -> MixtureInputs:
    """Check shapes and values, drop zero-weight modes, re-centre, convert to ``dtype``.

    Raises :class:`RiskInputError` naming the input on a wrong shape, a NaN / inf in a used value, a
    negative weight, a non-positive radius or a covariance that is not positive semi-definite.

    ``cache`` (a dict the caller keeps, e.g. an estimator): when ``means``, ``covariances``, ``weights``
    (and ``radius``, if a tensor) are the very tensor objects of the previous call, unmodified (same
    ``_version``), with the same steps, device and dtype, their checked and converted form is reused
    and only ``positions`` are processed (the planner calls its estimator for the samples and then for
    the plan with one prediction). The cache holds references to those tensors, so their ids stay valid.
    """
    pos = _as_tensor(positions, "positions", device)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise RiskInputError("positions must be [K, T, 2], got %s" % (tuple(pos.shape),))
    k, steps = int(pos.shape[0]), int(pos.shape[1])
    key = _cache_key(means, covariances, weights, radius, steps, device, dtype) if cache is not None else None
    mixture = None
    if key is not None and _same_key(cache.get("key"), key):
        mixture = cache["mixture"]
        _check_finite(pos, "positions")
    else:
        mixture = _prepare_mixture(pos, means, covariances, weights, radius, steps, device, dtype)
        if key is not None:
            cache["key"], cache["mixture"] = key, mixture
    mu64, cov_active, w_active, agent_index, rad, n_o = mixture
    if k and steps:
        origin = pos[0, 0].to(torch.float64)
    else:
        origin = torch.zeros(2, dtype=torch.float64, device=device)
    return MixtureInputs(
        positions=(pos.to(torch.float64) - origin).to(dtype),
        means=(mu64 - origin).to(dtype),
        covariances=cov_active,
        weights=w_active,
        agent=agent_index,
        radius=rad[agent_index],
        agent_radius=rad,
        num_agents=n_o,
        origin=origin,
    )


def _cache_key(means: Any, covariances: Any, weights: Any, radius: Any, steps: int, device: torch.device,
               dtype: torch.dtype) -> Optional[Tuple[Any, ...]]:
    """Identity key of a mixture given as tensors (None when any part is not a tensor / float)."""
    parts = []
    for value in (means, covariances, weights):
        if not isinstance(value, torch.Tensor):
            return None
        parts.append((value, value._version))
    if isinstance(radius, torch.Tensor):
        parts.append((radius, radius._version))
    elif isinstance(radius, (int, float)) and not isinstance(radius, bool):
        parts.append((None, float(radius)))
    else:
        return None
    return tuple(parts) + ((steps, str(device), dtype),)


def _same_key(old: Optional[Tuple[Any, ...]], new: Tuple[Any, ...]) -> bool:
    if old is None or len(old) != len(new):
        return False
    for (obj_a, ver_a), (obj_b, ver_b) in zip(old[:-1], new[:-1]):
        if obj_a is not obj_b or ver_a != ver_b:
            return False
    return old[-1] == new[-1]


_NUMPY_DTYPES = (torch.float32, torch.float64)


def _as_array(value: Any, name: str) -> Optional[np.ndarray]:
    """``value`` as a numpy array for the CPU checks (a CPU tensor's own memory; other values as float64), or
    None when it is a tensor numpy cannot hold exactly (half precision, another device): the torch checks run."""
    if isinstance(value, torch.Tensor):
        tensor = value.detach()
        if tensor.device.type != "cpu":
            return None
        if not tensor.is_floating_point():
            tensor = tensor.to(torch.float64)
        if tensor.dtype not in _NUMPY_DTYPES:
            return None
        return tensor.numpy()
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise RiskInputError("%s: cannot be read as a float array (%s)" % (name, error)) from None


def _prepare_mixture(pos: torch.Tensor, means: ArrayLike, covariances: ArrayLike, weights: ArrayLike,
                     radius: Union[float, ArrayLike], steps: int, device: torch.device, dtype: torch.dtype):
    """The mixture's checks and conversions: ``(means float64 [Q, T, 2] absolute, covariances [Q, T, 2, 2],
    weights [Q], agent [Q], radius [N_o] (dtype), N_o)``; ``pos`` is checked for NaN / inf in turn.

    One set of checks (:func:`_checked_mixture`), run in numpy on the CPU (a few µs per operation instead of
    torch's ~10 µs on these small arrays; the same arithmetic in the inputs' dtype, so the same tensors and
    errors), in torch elsewhere or for dtypes numpy lacks."""
    if device.type == "cpu" and pos.device.type == "cpu" and pos.dtype in _NUMPY_DTYPES:
        arrays = [_as_array(value, name) for value, name in ((means, "means"), (covariances, "covariances"),
                                                             (weights, "weights"))]
        plain = isinstance(radius, (int, float)) and not isinstance(radius, bool)
        rad = np.array([float(radius)]) if plain else _as_array(radius, "radius")
        if all(x is not None for x in arrays) and rad is not None:
            mu_a, cov_a, w_a, agent, rad, n_o = _checked_mixture(pos.detach().numpy(), arrays[0], arrays[1],
                                                                 arrays[2], rad.reshape(-1), steps, np)
            return (torch.from_numpy(np.ascontiguousarray(mu_a, dtype=np.float64)),
                    torch.from_numpy(np.ascontiguousarray(cov_a)).to(dtype),
                    torch.from_numpy(np.ascontiguousarray(w_a)).to(dtype),
                    torch.from_numpy(np.ascontiguousarray(agent, dtype=np.int64)),
                    torch.from_numpy(np.ascontiguousarray(rad)).to(dtype), n_o)
    mu = _as_tensor(means, "means", device)
    cov = _as_tensor(covariances, "covariances", device)
    w = _as_tensor(weights, "weights", device)
    rad = _as_tensor(radius, "radius", device).reshape(-1)
    mu_a, cov_a, w_a, agent, rad, n_o = _checked_mixture(pos, mu, cov, w, rad, steps, torch)
    return mu_a.to(torch.float64), cov_a.to(dtype), w_a.to(dtype), agent, rad.to(dtype), n_o


def _checked_mixture(pos: Any, mu: Any, cov: Any, w: Any, rad: Any, steps: int, lib: Any):
    """The mixture's checks on numpy arrays (``lib`` numpy) or tensors (``lib`` torch), in the inputs' dtype:
    ``(means [Q, T, 2], covariances [Q, T, 2, 2] symmetrised, weights [Q], agent [Q], radius [N_o], N_o)`` of the
    modes with positive weight; raises :class:`RiskInputError` naming the input."""
    if mu.ndim != 4 or mu.shape[-1] != 2:
        raise RiskInputError("means must be [N_o, N_m, T, 2], got %s" % (tuple(mu.shape),))
    n_o, n_m = int(mu.shape[0]), int(mu.shape[1])
    if int(mu.shape[2]) != steps:
        raise RiskInputError("means have %d steps but positions have %d" % (int(mu.shape[2]), steps))
    if tuple(cov.shape) != (n_o, n_m, steps, 2, 2):
        raise RiskInputError(
            "covariances must be %s, got %s" % ((n_o, n_m, steps, 2, 2), tuple(cov.shape))
        )
    if tuple(w.shape) != (n_o, n_m):
        raise RiskInputError("weights must be %s, got %s" % ((n_o, n_m), tuple(w.shape)))
    count = int(rad.shape[0])
    if count == 1:
        rad = rad.expand(n_o) if lib is torch else np.full(n_o, rad[0], dtype=rad.dtype)
    if count not in (1, n_o):
        raise RiskInputError("radius must be a float or [N_o=%d], got %d values" % (n_o, count))
    _check_finite(pos, "positions")
    _check_finite(w, "weights")
    _check_finite(rad, "radius")
    if bool((w < 0).any()):
        raise RiskInputError("weights must be non-negative")
    if n_o and bool((rad <= 0).any()):
        raise RiskInputError("radius must be positive")

    active = w > 0
    owner = lib.arange(n_o)[:, None]
    agent_index = (owner.expand(n_o, n_m) if lib is torch else np.broadcast_to(owner, (n_o, n_m)))[active]
    mu_active = mu[active]
    cov_active = cov[active]
    _check_finite(mu_active, "means (modes with positive weight)")
    _check_finite(cov_active, "covariances (modes with positive weight)")
    cov_active = 0.5 * (cov_active + cov_active.swapaxes(-1, -2))
    if cov_active.shape[0]:
        a, b, c = cov_active[..., 0, 0], cov_active[..., 0, 1], cov_active[..., 1, 1]
        scale = (a + c).clip(min=MIN_STD**2)
        minor = 0.5 * (a + c) - lib.sqrt((0.5 * (a - c)) ** 2 + b * b)
        if bool((minor < -1e-6 * scale).any()) or bool((a < 0).any()) or bool((c < 0).any()):
            raise RiskInputError("covariances must be positive semi-definite")
    return mu_active, cov_active, w[active], agent_index, rad, n_o


def combine_agents(agent_probability: torch.Tensor) -> torch.Tensor:
    """Joint CP under independence, 1 − Π_o (1 − P^o): [K, T, N_o] → [K, T] (P^o clamped to [0, 1])."""
    if agent_probability.shape[-1] == 0:
        return agent_probability.new_zeros(agent_probability.shape[:-1])
    survival = (1.0 - agent_probability.clamp(0.0, 1.0)).prod(dim=-1)
    return (1.0 - survival).clamp(0.0, 1.0)
