"""Planner step timing: ``scripts/benchmark_planner`` prints one JSON object per configuration and line.

Fields: ``planner, estimator, agents, modes, K, T, n_mc, device, threads, median_ms, p90_ms`` (plus
``plan_estimator`` and ``mean_ms``). Each configuration times the full :meth:`MppiPlanner.plan` step
(prediction handling, sampling, rollout, costs, risk, weights, plan evaluation) over a random crowd
scene in a 6 m corridor, after ``--warmup`` untimed steps. Scenes: 4, 8, 12 pedestrians unimodal and 8
pedestrians x 4 modes (the paper's Markov-chain mixture: horizontal, or turning diagonal after 5, 10, 15
steps), constant-velocity means with Sigma_t = (0.05^2 + t (0.3 dt)^2) I.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

from dra_mppi_ros.planning.config import merge_config
from dra_mppi_ros.planning.registry import make_planner
from dra_mppi_ros.types import MixturePrediction

SCENES = ((4, 1), (8, 1), (12, 1), (8, 4))


def crowd_prediction(rng: np.random.Generator, agents: int, modes: int, robot_x: float, now: float, horizon: int,
                     dt: float, noise: float = 0.3) -> MixturePrediction:
    """Random corridor crowd ahead of the robot: means [agents, modes, T, 2] (see module docstring)."""
    x = robot_x + rng.uniform(1.5, 12.0, agents)
    y = rng.uniform(-2.5, 2.5, agents)
    vx = rng.choice([-1.0, 1.0], agents) * rng.uniform(0.8, 1.6, agents)
    t = dt * np.arange(1, horizon + 1)
    means = np.empty((agents, modes, horizon, 2))
    weights = np.empty((agents, modes))
    for m in range(modes):
        switch = horizon if m == 0 else int(round(horizon * (modes - m) / modes))
        straight = np.minimum(t, switch * dt)
        diagonal = np.maximum(t - switch * dt, 0.0)
        means[:, m, :, 0] = x[:, None] + vx[:, None] * (straight + diagonal / np.sqrt(2.0))
        means[:, m, :, 1] = y[:, None] + np.abs(vx)[:, None] * diagonal / np.sqrt(2.0)
        weights[:, m] = 0.9 if m == 0 else 0.1 / max(modes - 1, 1)
    var = 0.05**2 + (noise * dt) ** 2 * np.arange(1, horizon + 1)
    cov = np.broadcast_to(var[None, None, :, None, None] * np.eye(2), (agents, modes, horizon, 2, 2)).copy()
    return MixturePrediction(np.arange(agents), np.full(agents, 0.3), means, cov, weights, dt, stamp=now)


def time_planner(config: Dict, agents: int, modes: int, repeats: int, warmup: int, seed: int = 0) -> Dict:
    """Median / p90 / mean wall time [ms] of ``plan`` steps on a fixed random scene."""
    planner = make_planner(config)
    rng = np.random.default_rng(seed)
    horizon, dt = planner.horizon, planner.dt
    state = np.array([0.0, 0.0, 0.0, 2.0, 0.0])
    prediction = crowd_prediction(rng, agents, modes, 0.0, 0.0, horizon, dt)
    times: List[float] = []
    for i in range(warmup + repeats):
        prediction.stamp = i * dt
        begin = time.perf_counter()
        result = planner.plan(state, prediction, i * dt)
        if planner.device.type == "cuda":
            torch.cuda.synchronize()
        elapsed = time.perf_counter() - begin
        if i >= warmup:
            times.append(elapsed * 1e3)
        # Keep the scene relevant: hold the robot in place, moving only its heading/speed state.
        state = np.array([0.0, 0.0, 0.0, float(result.command[0]), float(result.command[1])])
    arr = np.array(times)
    return {
        "planner": planner.name,
        "estimator": planner.estimator_name or None,
        "plan_estimator": getattr(planner, "plan_method", None),
        "agents": agents,
        "modes": modes,
        "K": planner.num_samples,
        "T": horizon,
        "n_mc": planner.config["n_mc"],
        "device": str(planner.device),
        "threads": torch.get_num_threads(),
        "median_ms": round(float(np.median(arr)), 3),
        "p90_ms": round(float(np.percentile(arr, 90)), 3),
        "mean_ms": round(float(arr.mean()), 3),
    }


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=30, help="timed steps per configuration (default 30)")
    parser.add_argument("--warmup", type=int, default=5, help="untimed steps first (default 5)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads, the planner's 'threads' setting (default: the planner config's, 1)")
    parser.add_argument("--device", default="auto", help="auto, cpu, cuda (default auto)")
    parser.add_argument("--estimators", nargs="*", default=None,
                        help="risk methods to time (default: all of dra_mppi_ros.risk.METHODS)")
    parser.add_argument("--no-vanilla", action="store_true", help="skip vanilla_mppi")
    parser.add_argument("--scenes", nargs="*", default=None,
                        help="AGENTSxMODES, e.g. 12x1 8x4 (default: 4x1 8x1 12x1 8x4)")
    parser.add_argument("--samples", type=int, default=400, help="K (default 400)")
    parser.add_argument("--horizon", type=int, default=20, help="T (default 20)")
    parser.add_argument("--n-mc", type=int, default=20000, help="Monte Carlo points (default 20000)")
    return parser.parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_args(argv)
    from dra_mppi_ros import risk

    methods = list(risk.METHODS) if args.estimators is None else list(args.estimators)
    scenes = SCENES if not args.scenes else tuple(tuple(int(v) for v in s.lower().split("x")) for s in args.scenes)
    base = {
        "device": args.device,
        "num_samples": args.samples,
        "horizon": args.horizon,
        "n_mc": args.n_mc,
        "reference": {"path": [[-10.0, 0.0], [100.0, 0.0]]},
        "boundary": {"y_min": -3.0, "y_max": 3.0},
    }
    if args.threads is not None:
        base["threads"] = args.threads
    variants = [merge_config(base, {"planner": "dra_mppi", "estimator": m}) for m in methods]
    if not args.no_vanilla:
        variants.append(merge_config(base, {"planner": "vanilla_mppi"}))
    for config in variants:
        for agents, modes in scenes:
            row = time_planner(config, agents, modes, args.repeats, args.warmup)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
