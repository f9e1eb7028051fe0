"""Gated global-nearest-neighbour assignment of detections to tracks.

Cost of a pair = squared Mahalanobis distance of the detection from the track's predicted position,
``d² = yᵀ S⁻¹ y`` with innovation ``y = z - H x`` and innovation covariance ``S = H P Hᵀ + R``.
Pairs with ``d²`` above the chi² gate are forbidden; the remaining pairs are matched to minimise the
summed cost (``scipy.optimize.linear_sum_assignment``).
"""

from __future__ import annotations

from typing import List, Tuple

import numpy as np
from scipy.optimize import linear_sum_assignment


def squared_mahalanobis(predicted: np.ndarray, innovation_covariances: np.ndarray,
                        detections: np.ndarray) -> np.ndarray:
    """Pairwise ``d²`` [N_t, N_d] of detections [N_d, 2] from predicted positions [N_t, 2] with ``S`` [N_t, 2, 2]."""
    residuals = detections[None, :, :] - predicted[:, None, :]  # [N_t, N_d, 2]
    inverses = np.linalg.inv(innovation_covariances)  # [N_t, 2, 2]
    return np.einsum("tdi,tij,tdj->td", residuals, inverses, residuals)


def assign(costs: np.ndarray, gate: float) -> Tuple[List[Tuple[int, int]], List[int], List[int]]:
    """Match rows (tracks) to columns (detections) of ``costs`` [N_t, N_d] within ``gate``.

    Returns ``(pairs, unmatched_rows, unmatched_columns)``; ``pairs`` holds ``(row, column)`` with
    ``costs[row, column] <= gate``, each row and column at most once, minimising the summed cost.
    """
    n_rows, n_cols = costs.shape
    if n_rows == 0 or n_cols == 0:
        return [], list(range(n_rows)), list(range(n_cols))
    allowed = costs <= gate
    # Forbidden pairs get a cost no feasible matching can beat, so the solver takes one only when a row
    # or column has no allowed partner left; such pairs are discarded below.
    forbidden_cost = gate * (min(n_rows, n_cols) + 1) + 1.0
    rows, cols = linear_sum_assignment(np.where(allowed, costs, forbidden_cost))
    pairs = [(int(r), int(c)) for r, c in zip(rows, cols) if allowed[r, c]]
    matched_rows = {r for r, _ in pairs}
    matched_cols = {c for _, c in pairs}
    return (
        pairs,
        [r for r in range(n_rows) if r not in matched_rows],
        [c for c in range(n_cols) if c not in matched_cols],
    )
