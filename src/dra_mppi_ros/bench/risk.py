"""Micro-benchmark of the risk estimators alone (the planner's benchmark times the whole step).

``scripts/benchmark_risk`` prints one JSON object per line and (estimator, scene) with ``estimator,
agents, modes, anisotropic, K, T, n_mc, device, threads, median_ms, p90_ms, min_ms`` over
``--repeats`` calls on each of ``--scenes`` random crowd scenes (:mod:`.scenes`), after a warm-up
call per scene. Scenes: 4, 8, 12 pedestrians unimodal and 8 × 4 modes, isotropic and anisotropic.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Optional, Sequence

import numpy as np
import torch

from dra_mppi_ros.risk import METHODS, make_estimator
from dra_mppi_ros.risk.scenes import crowd_scene, parse_methods

#: (agents, modes) of the benchmark scenes.
SCENES = ((4, 1), (8, 1), (12, 1), (8, 4))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated estimators")
    parser.add_argument("--repeats", type=int, default=10, help="timed calls per scene (default 10)")
    parser.add_argument("--scenes", type=int, default=3, help="random scenes per configuration (default 3)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument("--rollouts", type=int, default=400, help="K (default 400)")
    parser.add_argument("--horizon", type=int, default=20, help="T (default 20)")
    parser.add_argument("--n-mc", type=int, default=20000, help="N_mc of monte_carlo (default 20000)")
    parser.add_argument("--isotropic-only", action="store_true", help="skip the anisotropic scenes")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    methods = parse_methods(args.methods)
    if methods is None:
        return 2
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    rng = np.random.default_rng(args.seed)
    for anisotropic in (False,) if args.isotropic_only else (False, True):
        for agents, modes in SCENES:
            scenes = []
            for _ in range(args.scenes):
                scene = crowd_scene(rng, agents=agents, modes=modes, anisotropic=anisotropic,
                                    rollouts=args.rollouts, horizon=args.horizon)
                scenes.append([torch.as_tensor(a, dtype=torch.float32, device=device) for a in scene.arrays])
            for method in methods:
                options = {"device": device}
                if method == "monte_carlo":
                    options["n_mc"] = args.n_mc
                estimator = make_estimator(method, **options)
                times = []  # type: List[float]
                for arrays in scenes:
                    estimator(*arrays)
                    for _ in range(args.repeats):
                        if device.type == "cuda":
                            torch.cuda.synchronize()
                        start = time.perf_counter()
                        estimator(*arrays)
                        if device.type == "cuda":
                            torch.cuda.synchronize()
                        times.append(1e3 * (time.perf_counter() - start))
                print(json.dumps({
                    "estimator": method, "agents": agents, "modes": modes, "anisotropic": anisotropic,
                    "K": args.rollouts, "T": args.horizon, "n_mc": args.n_mc if method == "monte_carlo" else None,
                    "device": str(device), "threads": torch.get_num_threads(),
                    "median_ms": round(float(np.median(times)), 2),
                    "p90_ms": round(float(np.percentile(times, 90)), 2),
                    "min_ms": round(float(np.min(times)), 2),
                }), flush=True)
    return 0
