"""The estimator interface shared by every risk method: one call, positions + mixture → joint CP."""

from __future__ import annotations

import abc
from typing import Optional, Union

import torch

from dra_mppi_ros.risk.inputs import ArrayLike, MixtureInputs, prepare_inputs, resolve_device


class RiskEstimator(abc.ABC):
    """Callable ``est(positions, means, covariances, weights, radius) -> [K, T]`` joint CP.

    ``positions`` [K, T, 2]; ``means`` [N_o, N_m, T, 2]; ``covariances`` [N_o, N_m, T, 2, 2];
    ``weights`` [N_o, N_m]; ``radius`` float or [N_o] (robot + agent radius, m). Torch or numpy in;
    a torch tensor of ``dtype`` out, on ``device`` (if None: the device of ``positions`` when it is
    a tensor, else the CPU). No agents (N_o = 0) or no mode with positive weight gives zeros.

    Subclasses implement :meth:`joint_probability` on validated :class:`MixtureInputs`; whatever
    they set up (random points, quadrature nodes) is made once in ``__init__``.
    """

    #: Method name under which :func:`dra_mppi_ros.risk.make_estimator` builds the class.
    name = ""

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32) -> None:
        if dtype not in (torch.float32, torch.float64):
            raise ValueError("dtype must be torch.float32 or torch.float64, got %s" % (dtype,))
        self.device = None if device is None else torch.device(device)
        self.dtype = dtype

    def __call__(self, positions: ArrayLike, means: ArrayLike, covariances: ArrayLike,
                 weights: ArrayLike, radius: Union[float, ArrayLike]) -> torch.Tensor:
        device = resolve_device(positions, self.device)
        inputs = prepare_inputs(positions, means, covariances, weights, radius, device, self.dtype,
                                cache=self.__dict__.setdefault("_input_cache", {}))
        if inputs.num_modes == 0 or inputs.num_rollouts == 0 or inputs.horizon == 0:
            return torch.zeros(inputs.num_rollouts, inputs.horizon, dtype=self.dtype, device=device)
        with torch.no_grad():
            return self.joint_probability(inputs)

    @abc.abstractmethod
    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        """Joint CP [K, T] for validated inputs with at least one active mode."""
