"""The paper's published figures (Tables I and II) for the planners this package implements, for comparison.

Each entry: (task duration mean, std [s], velocity mean, std [m/s], CP mean, std (None: not reported),
success rate [%], runtime mean, std [ms]). Keys: (pedestrian model, pedestrian count, planner).
The paper's runtimes are on an RTX 2080 GPU; its Vanilla MPPI CP is not reported ("-").
"""

from __future__ import annotations

from typing import Dict, Optional, Tuple

PaperRow = Tuple[float, float, float, float, Optional[float], Optional[float], float, float, float]

PAPER_TABLES: Dict[Tuple[str, int, str], PaperRow] = {
    ("unimodal", 4, "vanilla_mppi"): (18.81, 0.14, 1.87, 0.01, None, None, 86, 48.1, 4.1),
    ("unimodal", 4, "dra_mppi"): (19.13, 0.12, 1.84, 0.04, 0.020, 0.013, 100, 96.9, 3.3),
    ("unimodal", 8, "vanilla_mppi"): (18.83, 0.23, 1.85, 0.01, None, None, 61, 58.45, 3.2),
    ("unimodal", 8, "dra_mppi"): (19.71, 0.26, 1.82, 0.15, 0.034, 0.046, 98, 109.9, 7.7),
    ("unimodal", 12, "vanilla_mppi"): (18.98, 0.54, 1.84, 0.03, None, None, 43, 68.64, 3.8),
    ("unimodal", 12, "dra_mppi"): (19.86, 0.14, 1.78, 0.22, 0.040, 0.064, 98, 114.2, 5.3),
    ("multimodal", 8, "vanilla_mppi"): (19.71, 0.13, 1.80, 0.01, None, None, 78, 86.41, 4.8),
    ("multimodal", 8, "dra_mppi"): (19.67, 0.17, 1.81, 0.01, 0.024, 0.025, 99, 118.9, 5.3),
    # the two baselines (SH-MPC: C++; Frenet planner), same tables
    ("unimodal", 4, "sh_mpc"): (19.63, 0.98, 1.79, 0.07, 0.047, 0.024, 99, 53.8, 5.2),
    ("unimodal", 4, "frenet"): (20.17, 1.38, 1.76, 0.11, 0.112, 0.086, 91, 105.9, 5.4),
    ("unimodal", 8, "sh_mpc"): (20.31, 1.48, 1.76, 0.11, 0.051, 0.022, 96, 58.6, 5.1),
    ("unimodal", 8, "frenet"): (20.88, 1.37, 1.71, 0.11, 0.196, 0.084, 82, 145.9, 9.4),
    ("unimodal", 12, "sh_mpc"): (21.34, 1.69, 1.68, 0.12, 0.051, 0.065, 96, 61.4, 5.4),
    ("unimodal", 12, "frenet"): (22.26, 1.55, 1.61, 0.11, 0.216, 0.164, 74, 171.3, 8.6),
    ("multimodal", 8, "sh_mpc"): (20.92, 3.53, 1.74, 0.18, 0.053, 0.028, 95, 74.8, 6.1),
    ("multimodal", 8, "frenet"): (22.26, 3.51, 1.73, 0.18, 0.268, 0.146, 86, 188.9, 6.8),
}


def paper_cells(row: PaperRow) -> Tuple[str, str, str, str, str]:
    """The row formatted as the tables' cells: duration, velocity, CP, SR, runtime."""
    duration, duration_std, velocity, velocity_std, cp, cp_std, success, runtime, runtime_std = row
    return (
        "%.2f (%.2f)" % (duration, duration_std),
        "%.2f (%.2f)" % (velocity, velocity_std),
        "-" if cp is None else "%.3f (%.3f)" % (cp, cp_std),
        "%.0f" % success,
        "%.1f (%.1f)" % (runtime, runtime_std),
    )
