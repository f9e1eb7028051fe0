"""The a-posteriori joint collision probability (CP) of a recorded run, as the paper reports it.

Definition (paper, "Comparison to Baselines": "the CP is only reported for the current time step"):
at each control step j, i.e. each ``/pedestrians/predictions`` message stamped ``s_j`` whose forecast
step 0 is for time ``s_j + dt``, the CP is the joint probability of collision

    CP_j = 1 - prod_o (1 - P_o),   P_o = sum_m w_om * Pr(|| X_om - p_robot(s_j + dt) || <= r_robot + r_o),
    X_om ~ N(mean_om, Sigma_om) (step 0 of the forecast)

of the robot's **actual** position one prediction step later (``/odom`` linearly interpolated at
``s_j + dt``) against the forecast published at step j, evaluated with the ``exact`` estimator of
:func:`dra_mppi_ros.risk.joint_collision_probability`. ``r_o`` is the radius in the forecast (the
scenario's pedestrian radius when it is 0). The forecast is the one the planner used: decoded and checked
by :mod:`.predictions` (agents with non-finite values left out, repairable ones repaired); a step with an
agent the validity rule calls unsafe (the planner braked on it) has no CP and is counted instead. Computed
in float64. A run's CP is ``max_j CP_j``. The same
definition is used for every planner (the paper leaves Vanilla MPPI's CP out; it is reported here as measured).
"""

from __future__ import annotations

from typing import Dict, List, Sequence, Tuple

import numpy as np

from dra_mppi_ros.evaluation.predictions import PredictionStep


def step_collision_probabilities(
    steps: Sequence[PredictionStep],
    robot_xy: np.ndarray,
    robot_radius: float,
    default_agent_radius: float,
    method: str = "exact",
) -> np.ndarray:
    """CP_j [J] of ``steps`` (J control steps) at the robot positions ``robot_xy`` [J, 2], in float64.

    Steps whose forecasts share the agent count and the mode weights are evaluated in one call (they form
    the T axis of :func:`joint_collision_probability`, K = 1, which treats every step independently); a step
    without agents has CP 0.
    """
    import torch

    from dra_mppi_ros.risk import joint_collision_probability  # torch is imported only when CP is needed

    robot_xy = np.asarray(robot_xy, dtype=float).reshape(len(steps), 2)
    cp = np.zeros(len(steps))
    groups: Dict[Tuple, List[int]] = {}
    for j, step in enumerate(steps):
        if step.ids.shape[0]:
            groups.setdefault((step.weights.shape, step.weights.tobytes()), []).append(j)
    for indices in groups.values():
        first = steps[indices[0]]
        means = np.stack([steps[j].means for j in indices], axis=2)  # [N_o, N_m, G, 2]
        covariances = np.stack([steps[j].covariances for j in indices], axis=2)  # [N_o, N_m, G, 2, 2]
        radii = np.stack([np.where(steps[j].radii > 0, steps[j].radii, default_agent_radius) for j in indices])
        positions = robot_xy[indices][None]  # [1, G, 2]
        for radius in np.unique(radii, axis=0):  # radius is per agent, not per step: split on differing radii
            same = np.flatnonzero(np.all(radii == radius, axis=1))
            joint = joint_collision_probability(
                positions[:, same], means[:, :, same], covariances[:, :, same], first.weights,
                radius + robot_radius, method=method, dtype=torch.float64,
            )
            cp[np.asarray(indices)[same]] = joint.detach().cpu().numpy().reshape(same.shape[0])
    return np.clip(cp, 0.0, 1.0)
