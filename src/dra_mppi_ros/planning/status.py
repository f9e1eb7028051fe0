"""The status policy of an MPPI step: which status and reason a step reports (``PlannerStatus``)."""

from __future__ import annotations

from typing import Tuple

from dra_mppi_ros.planning.result import STATUS_BRAKING, STATUS_OK


def step_status(best_is_brake: bool, num_samples: int, samples_over: int, used_best: bool, plan_over: bool,
                steps_over: int) -> Tuple[str, str]:
    """``(status, reason)`` of a step: BRAKING when the braking sample has the lowest cost, else OK; the reason
    names the most telling fact (every sample over the threshold, the best-sample fallback, a plan over it)."""
    status, reason = STATUS_OK, "ok"
    if best_is_brake:
        status, reason = STATUS_BRAKING, "the braking sample has the lowest cost"
    if num_samples and samples_over == num_samples:
        reason = "every sample exceeds the risk threshold: plan minimises it"
    elif used_best:
        reason = "averaged plan crossed the threshold: lowest-cost sample used"
    elif plan_over:
        reason = "plan exceeds the risk threshold at %d steps" % steps_over
    return status, reason
