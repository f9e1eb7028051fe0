"""``rosrun dra_mppi_ros benchmark_perception``: time the tracker and the predictors, one JSON line each.

Budgets: a tracker update with 20 pedestrians ≤ 2 ms (labelled and unlabelled); a
prediction of 12 pedestrians × 4 modes × 20 steps ≤ 2 ms. Each line holds the median, 95th percentile
and maximum time per call in milliseconds and whether the median is within the budget.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from dra_mppi_ros.prediction import make_predictor
from dra_mppi_ros.tracking import MultiTargetTracker
from dra_mppi_ros.types import AgentSnapshot

BUDGET_MS = 2.0
RATE = 20.0


def _timings(call: Callable[[int], object], repeats: int) -> np.ndarray:
    """Milliseconds per ``call(k)`` for k = 0 .. repeats - 1."""
    out = np.empty(repeats)
    for k in range(repeats):
        start = time.perf_counter()
        call(k)
        out[k] = (time.perf_counter() - start) * 1e3
    return out


def _record(name: str, timings: np.ndarray, **extra) -> Dict[str, object]:
    median = float(np.median(timings))
    record: Dict[str, object] = {"benchmark": name}
    record.update(extra)
    record.update({
        "calls": int(timings.size),
        "median_ms": round(median, 4),
        "p95_ms": round(float(np.percentile(timings, 95)), 4),
        "max_ms": round(float(timings.max()), 4),
        "budget_ms": BUDGET_MS,
        "within_budget": median <= BUDGET_MS,
    })
    return record


def _crowd(rng: np.random.Generator, count: int):
    """Start positions and velocities [count, 2]: lanes 0.6 m apart across a 6 m corridor, alternate
    lanes walking in opposite directions, pedestrians of a lane 4 m apart at the lane's speed."""
    lanes = 10
    lane = np.arange(count) % lanes
    starts = np.stack([(np.arange(count) // lanes) * 4.0 + rng.uniform(0.0, 2.0, lanes)[lane],
                       -2.7 + 0.6 * lane], axis=1)
    speeds = rng.uniform(0.8, 1.8, lanes)[lane] * np.where(lane % 2 == 0, 1.0, -1.0)
    return starts, np.stack([speeds, np.zeros(count)], axis=1)


def benchmark_tracker(labelled: bool, pedestrians: int, repeats: int, warmup: int, seed: int) -> Dict[str, object]:
    """Steady-state update time with ``pedestrians`` confirmed tracks and 5 cm detection noise."""
    rng = np.random.default_rng(seed)
    starts, velocities = _crowd(rng, pedestrians)
    ids = np.arange(pedestrians)
    tracker = MultiTargetTracker()
    noise = rng.normal(0.0, 0.05, (warmup + repeats, pedestrians, 2))

    def step(k: int) -> None:
        t = k / RATE
        positions = starts + velocities * t + noise[k]
        if labelled:
            tracker.update_labelled(t, ids, positions)
        else:
            tracker.update_unlabelled(t, positions[rng.permutation(pedestrians)])

    for k in range(warmup):
        step(k)
    timings = _timings(lambda k: step(warmup + k), repeats)
    return _record("tracker_update_" + ("labelled" if labelled else "unlabelled"), timings,
                   pedestrians=pedestrians, confirmed_tracks=tracker.diagnostics["confirmed_tracks"])


def benchmark_predictor(name: str, agents: int, repeats: int, seed: int) -> Dict[str, object]:
    """Time ``predict`` on a snapshot of ``agents`` tracked pedestrians (with covariances)."""
    rng = np.random.default_rng(seed)
    tracker = MultiTargetTracker()
    starts, velocities = _crowd(rng, agents)
    snapshot = AgentSnapshot(stamp=0.0)
    for k in range(20):
        snapshot = tracker.update_labelled(k / RATE, np.arange(agents), starts + velocities * k / RATE)
    predictor = make_predictor({"name": name, "include_tracker_covariance": True})
    predictor.predict(snapshot)
    timings = _timings(lambda k: predictor.predict(snapshot), repeats)
    prediction = predictor.predict(snapshot)
    return _record("predict_" + name, timings, agents=prediction.num_agents, modes=prediction.num_modes,
                   steps=prediction.horizon)


def run(repeats: int = 400, seed: int = 0, pedestrians: int = 20, agents: int = 12) -> List[Dict[str, object]]:
    """All benchmarks, as records."""
    return [
        benchmark_tracker(True, pedestrians, repeats, warmup=20, seed=seed),
        benchmark_tracker(False, pedestrians, repeats, warmup=20, seed=seed),
        benchmark_predictor("constant_velocity", agents, repeats, seed),
        benchmark_predictor("markov_chain", agents, repeats, seed),
    ]


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=400, help="timed calls per benchmark")
    parser.add_argument("--pedestrians", type=int, default=20, help="tracked pedestrians")
    parser.add_argument("--agents", type=int, default=12, help="predicted pedestrians")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    for record in run(args.repeats, args.seed, args.pedestrians, args.agents):
        print(json.dumps(record), flush=True)
    return 0
