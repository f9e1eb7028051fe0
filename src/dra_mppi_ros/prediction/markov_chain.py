"""Markov-chain mixture predictor (paper: "Pedestrians with Mixture of Gaussians").

The chain (the same one the simulator's multimodal pedestrians follow):

- states *horizontal* (``B = [1, 0]``) and *diagonal* (``B = [1/√2, ±1/√2]``); the pedestrian moves
  ``δ_{t+1} = δ_t + (B v + w_t) dt`` with ``v`` its preferred speed and ``w_t ~ N(0, s² I)``;
- at every step of ``dt`` a horizontal pedestrian turns diagonal with probability ``q`` (paper 0.025)
  and stays horizontal with ``1 - q``; the diagonal state is absorbing. Over a span ``τ`` (e.g. a
  simulator tick) the switch probability is ``1 - (1 - q)^(τ / dt)`` (:func:`switch_probability_over`);
- x keeps the sign of the pedestrian's x-velocity; the diagonal's y sign is a parameter (default +).

The first-switch step ``S`` is geometric: ``P(S = k) = (1 - q)^k q``. Step i (position after i + 1
steps) has ``n_i(S) = max(0, i + 1 - S)`` diagonal steps, so the position is
``p + v dt [(i + 1) h + n_i(S) (d - h)]`` plus the accumulated noise.

Modes. Switches are grouped in blocks of ``k = switch_interval`` steps (paper: every 5 steps over
T = 20 → 4 modes). Mode b (b < N_m - 1) holds the pedestrians whose first switch falls in steps
``[b k, (b + 1) k)``; the last mode holds the first switches from ``(N_m - 1) k`` on *and* "no switch
within the horizon". The weight of a mode is the chain's probability of its block,
``w_b = (1 - q)^{bk} - (1 - q)^{(b+1)k}`` and ``w_last = (1 - q)^{(N_m - 1) k}`` (sum 1; T=20, q=0.025:
0.119, 0.105, 0.092, 0.684). Each mode is the Gaussian with the block's exact first two moments: the
mean uses the expected ``n_i`` within the block and the covariance adds the spread of the switching
time, ``(v dt)² Var[n_i | block] (d - h)(d - h)ᵀ``, to the noise model's ``(i + 1) dt² Σ_w`` (and the
tracker's uncertainty when configured; with ``uncertainty: calibrated`` the noise term is the calibrated
per-step covariance, learnt from the residuals to the nearest mode, :mod:`.calibration`). So no mass of the
chain is left out, and a block's mixture
of switch times is covered by its mode instead of being collapsed on the block's first step.

Option ``infer_state_from_heading`` (default on): a pedestrian whose velocity points closer to the
diagonal than to the horizontal (more than 22.5°) has switched already; as the diagonal state is
absorbing its forecast is one diagonal mode (weight 1, the other modes copies with weight 0). The chain's
state is observable, so the forecast conditions on it; without this a pedestrian that has turned is
forecast as if still horizontal, and in the 8-pedestrian multimodal corridor DRA-MPPI then collided in
10 of 100 runs (0 of 100 with it; RESULTS.md).
"""

from __future__ import annotations

import math
from typing import List, Tuple

import numpy as np

from dra_mppi_ros.prediction.base import AgentArrays, Predictor
from dra_mppi_ros.prediction.noise_model import step_counts

#: Heading (rad) from the horizontal above which a pedestrian counts as diagonal (midway to 45°).
DIAGONAL_HEADING = math.radians(22.5)


def switch_probability_over(duration: float, switch_probability: float, chain_step: float) -> float:
    """Probability that the chain (``switch_probability`` per ``chain_step`` s) switches within ``duration`` s."""
    return 1.0 - (1.0 - switch_probability) ** (duration / chain_step)


def direction_vectors(x_sign: float, y_sign: float) -> Tuple[np.ndarray, np.ndarray]:
    """Unit directions ``(h, d)`` [2] each: horizontal ``[±1, 0]`` and diagonal ``[±1, ±1] / √2``."""
    sx = 1.0 if x_sign >= 0 else -1.0
    sy = 1.0 if y_sign >= 0 else -1.0
    return np.array([sx, 0.0]), np.array([sx, sy]) / math.sqrt(2.0)


def first_switch_probabilities(switch_probability: float, horizon: int) -> np.ndarray:
    """``[P(S=0), ..., P(S=T-1), P(S≥T)]`` [T + 1] of the first switch step S; sums to 1."""
    stay = 1.0 - switch_probability
    k = np.arange(horizon, dtype=float)
    return np.concatenate([stay ** k * switch_probability, [stay ** horizon]])


def mode_blocks(horizon: int, switch_interval: int) -> List[Tuple[int, int]]:
    """Ranges ``[start, stop)`` of first-switch outcomes (indices of :func:`first_switch_probabilities`)
    per mode; the last range ends at T + 1, i.e. includes "no switch within the horizon"."""
    num_modes = max(1, -(-horizon // switch_interval))
    starts = [b * switch_interval for b in range(num_modes)]
    return [(start, starts[b + 1] if b + 1 < num_modes else horizon + 1) for b, start in enumerate(starts)]


def mode_weights(switch_probability: float, horizon: int, switch_interval: int) -> np.ndarray:
    """The chain's probability of each mode's block [N_m]; sums to 1."""
    outcomes = first_switch_probabilities(switch_probability, horizon)
    return np.array([outcomes[a:b].sum() for a, b in mode_blocks(horizon, switch_interval)])


def diagonal_step_moments(switch_probability: float, horizon: int,
                          switch_interval: int) -> Tuple[np.ndarray, np.ndarray]:
    """Mean and variance [N_m, T] of ``n_i`` (diagonal steps up to step i) given each mode's block.

    A block the chain never reaches (weight 0, e.g. q = 0) is averaged uniformly, so its mode is still
    a well-defined Gaussian.
    """
    outcomes = first_switch_probabilities(switch_probability, horizon)
    switch_steps = np.arange(horizon + 1, dtype=float)  # index T stands for "no switch": n_i = 0
    steps = step_counts(horizon)  # i + 1
    diagonal = np.maximum(0.0, steps[None, :] - switch_steps[:, None])  # [T + 1, T]
    diagonal[horizon] = 0.0
    blocks = mode_blocks(horizon, switch_interval)
    means = np.zeros((len(blocks), horizon))
    variances = np.zeros((len(blocks), horizon))
    for b, (start, stop) in enumerate(blocks):
        mass = outcomes[start:stop]
        total = mass.sum()
        conditional = mass / total if total > 0 else np.full(stop - start, 1.0 / (stop - start))
        block = diagonal[start:stop]
        means[b] = conditional @ block
        variances[b] = np.maximum(0.0, conditional @ block ** 2 - means[b] ** 2)
    return means, variances


class MarkovChainPredictor(Predictor):
    """The chain's mixture (see module docstring): ``means`` [N, N_m, T, 2], ``covariances``
    [N, N_m, T, 2, 2], ``weights`` [N, N_m] with N_m = ceil(T / switch_interval)."""

    name = "markov_chain"

    def __init__(self, config=None) -> None:
        super().__init__(config)
        chain = self.config["markov_chain"]
        self.switch_probability = float(chain["switch_probability"])
        self.switch_interval = int(chain["switch_interval"])
        self.diagonal_y_sign = int(chain["diagonal_y_sign"])
        self.infer_state_from_heading = bool(chain["infer_state_from_heading"])
        #: Mode weights [N_m], the same for every horizontally walking pedestrian.
        self.weights = mode_weights(self.switch_probability, self.horizon, self.switch_interval)
        self._diagonal_mean, self._diagonal_var = diagonal_step_moments(
            self.switch_probability, self.horizon, self.switch_interval
        )

    @property
    def num_modes(self) -> int:
        return int(self.weights.shape[0])

    def _predict_arrays(self, agents: AgentArrays):
        n, m = len(agents), self.num_modes
        velocity = agents.velocities
        speed = np.linalg.norm(velocity, axis=1)  # [N]
        x_sign = np.where(velocity[:, 0] < 0, -1.0, 1.0)
        horizontal = np.stack([x_sign, np.zeros(n)], axis=1)  # [N, 2]
        diagonal = np.stack([x_sign, np.full(n, float(self.diagonal_y_sign))], axis=1) / math.sqrt(2.0)
        turn = diagonal - horizontal  # [N, 2]
        step_length = speed * self.dt  # [N]
        steps = step_counts(self.horizon)  # [T]

        travel = steps[None, None, :, None] * horizontal[:, None, None, :] \
            + self._diagonal_mean[None, :, :, None] * turn[:, None, None, :]  # [N, M, T, 2]
        means = agents.positions[:, None, None, :] + step_length[:, None, None, None] * travel
        spread = (step_length ** 2)[:, None, None, None, None] * self._diagonal_var[None, :, :, None, None] \
            * (turn[:, :, None] * turn[:, None, :])[:, None, None]  # [N, M, T, 2, 2]
        base = self.base_covariances(agents)  # [N, T, 2, 2]
        covariances = base[:, None] + spread
        weights = np.broadcast_to(self.weights, (n, m)).copy()

        if self.infer_state_from_heading:
            switched = (np.abs(velocity[:, 1]) > math.tan(DIAGONAL_HEADING) * np.abs(velocity[:, 0])) & (speed > 0)
            if np.any(switched):
                y_sign = np.where(velocity[switched, 1] < 0, -1.0, 1.0)
                own_diagonal = np.stack([x_sign[switched], y_sign], axis=1) / math.sqrt(2.0)
                means[switched] = (agents.positions[switched, None, :]
                                   + (step_length[switched, None, None] * steps[None, :, None])
                                   * own_diagonal[:, None, :])[:, None]
                covariances[switched] = base[switched][:, None]
                weights[switched] = np.eye(1, m)[0]
        return means, covariances, weights
