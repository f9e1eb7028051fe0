"""The MPPI update: importance weights, the online temperature, the weighted average and the time shift.

``rho = min_k S_k``, ``w_k = exp(-(S_k - rho) / beta) / eta`` with ``eta = sum_k exp(-(S_k - rho) / beta)``,
``U* = sum_k w_k V_k`` (paper eqs. IS and mppi_update). ``eta`` is an effective-sample-size proxy
(1 when one sample dominates, K when all weigh the same); :class:`TemperatureAdapter` keeps it in
``[eta_min, eta_max]`` by ``beta *= decrease`` while it is above and ``beta *= increase`` while below,
as in Pezzato et al.'s mppi_torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import torch

#: float32 ``exp`` is ~100x slower for arguments below about -88 (denormals); nothing below this matters.
_EXP_FLOOR = -80.0
#: Costs that are not finite are replaced by this (such samples get zero weight unless all are invalid).
INVALID_COST = 1e9


def sanitize_costs(costs: torch.Tensor) -> torch.Tensor:
    """Replace NaN / inf costs ``[K]`` by :data:`INVALID_COST`."""
    return torch.nan_to_num(costs, nan=INVALID_COST, posinf=INVALID_COST, neginf=-INVALID_COST)


def importance_weights(costs: torch.Tensor, beta: float) -> Tuple[torch.Tensor, float, float]:
    """``(w [K], eta, rho)`` for costs ``[K]`` at temperature ``beta``."""
    rho = costs.min()
    unnormalised = torch.exp(torch.clamp(-(costs - rho) / beta, min=_EXP_FLOOR))
    eta = unnormalised.sum()
    return unnormalised / eta, float(eta), float(rho)


@dataclass
class TemperatureAdapter:
    """Online temperature ``beta``; :meth:`weights` updates it at most ``updates_per_step`` times per call."""

    beta: float = 5.0
    eta_min: float = 5.0
    eta_max: float = 10.0
    decrease: float = 0.9
    increase: float = 1.2
    beta_min: float = 1e-3
    beta_max: float = 1e5
    updates_per_step: int = 1

    def __post_init__(self) -> None:
        self.initial_beta = self.beta

    def reset(self) -> None:
        self.beta = self.initial_beta

    def _update(self, eta: float) -> bool:
        """One multiplicative step; False when eta is in range or beta is at its bound."""
        if eta > self.eta_max:
            new = max(self.beta * self.decrease, self.beta_min)
        elif eta < self.eta_min:
            new = min(self.beta * self.increase, self.beta_max)
        else:
            return False
        changed = new != self.beta
        self.beta = new
        return changed

    def weights(self, costs: torch.Tensor) -> Tuple[torch.Tensor, float, float]:
        """Weights for ``costs`` [K] with the temperature adapted: returns ``(w [K], eta, rho)``.

        The weights use the current ``beta``; if ``eta`` is out of range, ``beta`` is updated and the weights
        recomputed, up to ``updates_per_step`` times (1 reproduces the paper's once-per-iteration update,
        where the new ``beta`` only applies from the next step).
        """
        w, eta, rho = importance_weights(costs, self.beta)
        if self.updates_per_step <= 1:
            self._update(eta)
            return w, eta, rho
        for _ in range(self.updates_per_step):
            if not self._update(eta):
                break
            w, eta, rho = importance_weights(costs, self.beta)
        return w, eta, rho


def weighted_controls(weights: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """``U* = sum_k w_k V_k``: ``weights`` [K], ``controls`` [K, T, n_u] -> [T, n_u]."""
    k, steps, n_u = controls.shape
    return torch.mv(controls.reshape(k, steps * n_u).t(), weights).reshape(steps, n_u)


def shift_controls(controls: torch.Tensor) -> torch.Tensor:
    """Warm start for the next step: drop the first control, repeat the last. [T, n_u] -> [T, n_u]."""
    return torch.cat((controls[1:], controls[-1:]), dim=0)
