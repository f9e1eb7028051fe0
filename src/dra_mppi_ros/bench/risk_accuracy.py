"""Accuracy report: each estimator's threshold decision P̂ > σ against ``exact`` on random crowds.

``scripts/risk_accuracy --scenes N --seed S`` draws N scenes of each kind (unimodal isotropic,
unimodal anisotropic, 4-mode anisotropic; 4–12 pedestrians; a K = 400 rollout fan; see
:mod:`.scenes`) and prints one JSON object per line and (method, kind), then one per method over
all kinds, with:

- ``misclassified_pct``: (k, t) pairs where (P̂ > σ) ≠ (P_exact > σ), in %;
- ``missed_pct``: pairs the estimator calls safe although ``exact`` says P > σ, in %;
- ``mae`` and ``max_abs_error`` of P̂ − P_exact; ``above_pct``: pairs with P_exact > σ, in %.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

from dra_mppi_ros.risk import METHODS, make_estimator
from dra_mppi_ros.risk.scenes import crowd_scene, parse_methods

#: Scene kinds of the report: name → (modes, anisotropic).
SCENE_KINDS = {"unimodal": (1, False), "unimodal_anisotropic": (1, True), "4_modes_anisotropic": (4, True)}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=10, help="scenes per kind (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the scenes (default 0)")
    parser.add_argument("--methods", default=",".join(m for m in METHODS if m != "exact"),
                        help="comma-separated estimators to compare with exact")
    parser.add_argument("--threshold", type=float, default=0.05, help="σ (default 0.05)")
    parser.add_argument("--rollouts", type=int, default=400, help="K (default 400)")
    parser.add_argument("--horizon", type=int, default=20, help="T (default 20)")
    parser.add_argument("--n-mc", type=int, default=20000, help="N_mc of monte_carlo (default 20000)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    return parser


def _summary(method: str, kind: str, scenes: int, stats: Dict[str, float]) -> Dict[str, object]:
    pairs = stats["pairs"]
    return {
        "method": method, "kind": kind, "scenes": scenes, "pairs": int(pairs),
        "misclassified_pct": round(100.0 * stats["misclassified"] / pairs, 4),
        "missed_pct": round(100.0 * stats["missed"] / pairs, 4),
        "mae": float("%.3g" % (stats["abs_error"] / pairs)),
        "max_abs_error": float("%.3g" % stats["max_abs_error"]),
        "above_pct": round(100.0 * stats["above"] / pairs, 2),
    }


def compare(methods: Sequence[str], scenes: int, seed: int, threshold: float = 0.05,
            rollouts: int = 400, horizon: int = 20, n_mc: int = 20000) -> List[Dict[str, object]]:
    """The report's rows (see module docstring)."""
    exact = make_estimator("exact")
    estimators = {m: make_estimator(m, n_mc=n_mc) if m == "monte_carlo" else make_estimator(m) for m in methods}
    rng = np.random.default_rng(seed)
    totals = {m: {} for m in methods}  # type: Dict[str, Dict[str, float]]
    rows = []
    for kind, (modes, anisotropic) in SCENE_KINDS.items():
        per_kind = {m: {} for m in methods}  # type: Dict[str, Dict[str, float]]
        for _ in range(scenes):
            scene = crowd_scene(rng, agents=int(rng.integers(4, 13)), modes=modes, anisotropic=anisotropic,
                                rollouts=rollouts, horizon=horizon)
            reference = exact(*scene.arrays)
            above = reference > threshold
            for method, estimator in estimators.items():
                estimate = estimator(*scene.arrays)
                error = (estimate - reference).abs()
                values = {
                    "pairs": float(reference.numel()),
                    "misclassified": float(((estimate > threshold) != above).sum()),
                    "missed": float((above & (estimate <= threshold)).sum()),
                    "abs_error": float(error.sum()),
                    "above": float(above.sum()),
                }
                for stats in (per_kind[method], totals[method]):
                    for key, value in values.items():
                        stats[key] = stats.get(key, 0.0) + value
                    stats["max_abs_error"] = max(stats.get("max_abs_error", 0.0), float(error.max()))
        rows.extend(_summary(m, kind, scenes, per_kind[m]) for m in methods)
    rows.extend(_summary(m, "all", scenes * len(SCENE_KINDS), totals[m]) for m in methods)
    return rows


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    methods = parse_methods(args.methods)
    if methods is None:
        return 2
    if args.scenes < 1:
        print("--scenes must be at least 1", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    for row in compare(methods, args.scenes, args.seed, args.threshold, args.rollouts, args.horizon, args.n_mc):
        print(json.dumps(row))
    return 0
