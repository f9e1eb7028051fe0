"""What makes a predicted agent usable: the one validity rule for planner, ROS nodes and scorer.

:func:`check_prediction` sorts every agent of a :class:`~dra_mppi_ros.types.MixturePrediction` into
one of four classes and returns the prediction the planner may use:

- **valid**: finite means, covariances, weights and radius; radius >= 0; weights >= 0 summing to 1
  (within ``WEIGHT_TOLERANCE``); every covariance of a mode with weight > 0 symmetric positive
  semi-definite. Kept as it is.
- **repaired** (kept, with a warning): the defect has one well-defined fix. A covariance that is
  asymmetric is symmetrised, and one whose smallest eigenvalue is negative by no more than
  ``PSD_TOLERANCE`` of its largest (rounding of a filter) has its eigenvalues floored at zero; weights
  that are >= 0 with a positive sum other than 1 are renormalised.
- **dropped** (removed, counted): a non-finite value anywhere in the agent's used fields (a NaN
  agent is a filter that lost the track: the message says nothing about where the agent is).
- **unsafe**: the agent exists but its numbers cannot be trusted and no fix is well defined: a negative
  radius, a covariance that is clearly not positive semi-definite (a negative variance, or an
  eigenvalue below ``-PSD_TOLERANCE`` of the largest), negative weights or weights summing to 0.
  Callers that plan must not move on such a prediction (the planner brakes, naming agent and field).

Modes with weight 0 (padding of agents with fewer modes) may hold any finite numbers. Non-finite
numbers in a padding mode drop the agent like any other non-finite value.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import List

import numpy as np

from dra_mppi_ros.logging_utils import LogThrottle
from dra_mppi_ros.types import MixturePrediction

#: |sum of weights - 1| accepted without renormalising.
WEIGHT_TOLERANCE = 1e-6
#: Smallest eigenvalue >= -PSD_TOLERANCE * largest: rounding, repaired by flooring at zero.
PSD_TOLERANCE = 1e-6
#: |C - C^T| (largest entry) accepted as symmetric.
SYMMETRY_TOLERANCE = 1e-9

_THROTTLE = LogThrottle(logging.getLogger(__name__), period=5.0)

DROPPED, REPAIRED, UNSAFE = "dropped", "repaired", "unsafe"
#: ``AgentProblem.agent_id`` of a defect of the whole prediction (its ``dt`` or ``stamp``).
WHOLE_PREDICTION = -1


@dataclass(frozen=True)
class AgentProblem:
    """One defect of one agent: ``action`` is ``dropped``, ``repaired`` or ``unsafe``."""

    agent_id: int
    field: str
    detail: str
    action: str

    def describe(self) -> str:
        if self.agent_id == WHOLE_PREDICTION:
            return "prediction %s %s" % (self.field, self.detail)
        return "agent %d %s %s" % (self.agent_id, self.field, self.detail)


@dataclass
class CheckedPrediction:
    """The usable prediction (dropped agents removed, repairs applied) and every problem found."""

    prediction: MixturePrediction
    problems: List[AgentProblem] = field(default_factory=list)

    def _with(self, action: str) -> List[AgentProblem]:
        return [p for p in self.problems if p.action == action]

    @property
    def dropped(self) -> List[AgentProblem]:
        return self._with(DROPPED)

    @property
    def repaired(self) -> List[AgentProblem]:
        return self._with(REPAIRED)

    @property
    def unsafe(self) -> List[AgentProblem]:
        return self._with(UNSAFE)

    @property
    def num_dropped(self) -> int:
        return len({p.agent_id for p in self.dropped})

    @property
    def safe(self) -> bool:
        """False when an agent is unsafe: do not move on this prediction."""
        return not self.unsafe

    def summary(self, action: str, limit: int = 3) -> str:
        """``"agent 3 covariance not finite; agent 5 radius negative (-0.30 m)"`` (first ``limit``)."""
        items = self._with(action)
        text = "; ".join(p.describe() for p in items[:limit])
        return text + ("; %d more" % (len(items) - limit) if len(items) > limit else "")


def _covariance_flags(covs: np.ndarray):
    """Per covariance [..., 2, 2] (finite): (negative variance, not PSD, asymmetric, slightly indefinite),
    each a bool array [...], and the eigenvalues (smallest, largest) of the symmetric part."""
    a, d = covs[..., 0, 0], covs[..., 1, 1]
    b = 0.5 * (covs[..., 0, 1] + covs[..., 1, 0])
    half_trace = 0.5 * (a + d)
    disc = np.sqrt((0.5 * (a - d)) ** 2 + b * b)
    low, high = half_trace - disc, half_trace + disc
    scale = np.maximum(np.abs(low), np.abs(high))
    negative = (a < 0.0) | (d < 0.0)
    not_psd = ~negative & (low < -PSD_TOLERANCE * scale)
    asym = np.abs(covs[..., 0, 1] - covs[..., 1, 0]) > SYMMETRY_TOLERANCE * np.maximum(scale, 1.0)
    slight = ~negative & ~not_psd & (low < 0.0)
    return negative, not_psd, asym, slight, low, high


def _repair_covariances(covs: np.ndarray) -> np.ndarray:
    """Symmetrise and floor the eigenvalues of covariances [..., 2, 2] at zero."""
    sym = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    eig, vec = np.linalg.eigh(sym)
    eig = np.maximum(eig, 0.0)
    return np.einsum("...ij,...j,...kj->...ik", vec, eig, vec)


def check_prediction(prediction: MixturePrediction) -> CheckedPrediction:
    """Apply the validity rule (module docstring) to every agent of ``prediction``.

    Vectorised over agents, modes and steps; the per-agent loop runs only over agents with a defect.
    """
    for name, value in (("dt", prediction.dt), ("stamp", prediction.stamp)):
        if not (np.isfinite(value) and (value > 0.0 or name == "stamp")):
            problem = AgentProblem(WHOLE_PREDICTION, name, "must be finite%s, got %r"
                                   % (" and > 0" if name == "dt" else "", value), UNSAFE)
            return CheckedPrediction(prediction.select(np.zeros(prediction.num_agents, dtype=bool)), [problem])
    n = prediction.num_agents
    if n == 0:
        return CheckedPrediction(prediction)
    means, covs, weights, radii = prediction.means, prediction.covariances, prediction.weights, prediction.radii
    finite = {
        "radius": np.isfinite(radii),
        "weights": np.isfinite(weights).all(axis=1),
        "means": np.isfinite(means.reshape(n, -1)).all(axis=1),
        "covariance": np.isfinite(covs.reshape(n, -1)).all(axis=1),
    }
    keep = np.logical_and.reduce(list(finite.values()))
    safe_covs = np.where(np.isfinite(covs), covs, 0.0)
    negative, not_psd, asym, slight, low, high = _covariance_flags(safe_covs)
    active = (np.where(np.isfinite(weights), weights, 0.0) > 0.0)[:, :, None]  # [N, M, 1]
    negative, not_psd, asym, slight = (flag & active for flag in (negative, not_psd, asym, slight))
    clean_w = np.where(np.isfinite(weights), weights, 0.0)
    totals = clean_w.sum(axis=1)
    bad_weights = (clean_w < 0.0).any(axis=1) | (totals <= 0.0) | (np.abs(totals - 1.0) > WEIGHT_TOLERANCE)
    flagged = ~keep | (radii < 0.0) | bad_weights | (negative | not_psd | asym | slight).reshape(n, -1).any(axis=1)
    if not flagged.any():
        return CheckedPrediction(prediction)

    problems: List[AgentProblem] = []
    covs, weights = covs.copy(), weights.copy()
    for o in np.flatnonzero(flagged):
        aid = int(prediction.ids[o])

        def problem(field_name: str, detail: str, action: str, aid: int = aid) -> None:
            problems.append(AgentProblem(aid, field_name, detail, action))

        if not keep[o]:
            for name, ok in finite.items():
                if not ok[o]:
                    problem(name, "not finite", DROPPED)
            continue
        if radii[o] < 0.0:
            problem("radius", "negative (%.3g m)" % radii[o], UNSAFE)
        w, total = weights[o], float(totals[o])
        if np.any(w < 0.0):
            problem("weights", "negative (%s)" % np.array2string(w, precision=3), UNSAFE)
        elif total <= 0.0:
            problem("weights", "sum to 0", UNSAFE)
        elif abs(total - 1.0) > WEIGHT_TOLERANCE:
            problem("weights", "sum to %.6g: renormalised" % total, REPAIRED)
            weights[o] = w / total
        repair = False
        for flags, action, text in (
            (negative, UNSAFE, "has a negative variance"),
            (not_psd, UNSAFE, "not positive semi-definite"),
            (asym, REPAIRED, "asymmetric: symmetrised"),
            (slight, REPAIRED, "slightly indefinite: eigenvalues floored at 0"),
        ):
            hits = np.argwhere(flags[o])
            if len(hits):
                m, t = (int(i) for i in hits[0])
                problem("covariance", "%s (mode %d, step %d, eigenvalues %.3g, %.3g%s)" % (
                    text, m, t, low[o, m, t], high[o, m, t],
                    ", %d more" % (len(hits) - 1) if len(hits) > 1 else ""), action)
                repair |= action == REPAIRED
        if repair:
            covs[o] = _repair_covariances(covs[o])
    checked = MixturePrediction(prediction.ids, prediction.radii, means, covs, weights, prediction.dt,
                                prediction.stamp, prediction.frame_id)
    if not keep.all():
        checked = checked.select(keep)
    return CheckedPrediction(checked, problems)


def report_repairs(checked: CheckedPrediction) -> None:
    """Log (throttled per kind) the repairs and drops of a checked prediction as warnings."""
    for action in (REPAIRED, DROPPED):
        if checked._with(action):
            _THROTTLE.warning(action, "prediction: %s %s", action, checked.summary(action))
