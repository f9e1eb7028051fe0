"""Tracker parameters: :data:`TRACKER_SCHEMA` (``config/tracker.yaml``: its rendering, scripts/write_configs)."""

from __future__ import annotations

import math

from dra_mppi_ros.configuration import Field, Schema

TRACKER_SCHEMA = Schema(
    {
        "process_noise_std": Field(
            "float", 0.5,
            "std of the white-noise acceleration of the constant-velocity model (m/s^2); "
            "Q = Q_discrete_white_noise(dim=2, dt, var=std^2) per axis",
            minimum=1e-6,
        ),
        "measurement_noise_std": Field(
            "float", 0.05, "std of a detected position per axis (m); R = std^2 I", minimum=1e-6,
        ),
        "initial_velocity_std": Field(
            "float", 1.5, "std of the velocity of a newborn track (m/s), its velocity starts at 0",
            minimum=1e-6,
        ),
        "gate_probability": Field(
            "float", 0.999999,
            "unlabelled input: a detection may join a track when its squared Mahalanobis distance is "
            "below the chi^2 (2 dof) quantile of this probability (0.999999 -> 27.6; 0.999, 13.8, lost a "
            "pedestrian turning round or onto a diagonal, whose new track then starts at velocity 0: 38 tracks "
            "for 15 pedestrians in the circle crossing against 22, docs/results/sweep.md round 6)",
            minimum=0.5, maximum=1.0 - 1e-12,
        ),
        "confirmation_hits": Field(
            "int", 3, "a tentative track is confirmed (born, published) after this many consecutive hits; "
            "a miss before that discards it", minimum=1,
        ),
        "deletion_timeout": Field(
            "float", 1.0, "a track without updates for longer than this is deleted (s)", minimum=0.0,
        ),
        "agent_radius": Field("float", 0.3, "radius published with every track (m), paper: 0.3", minimum=0.0),
    },
    doc="Multi-target constant-velocity Kalman tracker (dra_mppi_ros.tracking).",
)


def chi2_gate(probability: float) -> float:
    """Squared-Mahalanobis gate of a 2-D innovation: the chi^2 (2 dof) quantile, ``-2 ln(1 - p)``."""
    return -2.0 * math.log(1.0 - probability)
