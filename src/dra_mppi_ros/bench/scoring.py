"""``benchmark_scoring``: write synthetic 25 s run bags with RunRecorder and time the scorer on them.

Each bag: 20 Hz ``/odom`` and ``/pedestrians/ground_truth`` with 12 pedestrians, 5 Hz constant-velocity
predictions (T = 20) and planner status, ``/scenario``. Prints one JSON object with the figures
(target: 100 bags in <= 30 s on the 2-core development machine).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from typing import List, Optional

import numpy as np

from dra_mppi_ros.evaluation.config import load_scoring_config
from dra_mppi_ros.evaluation.provenance import cpu_model
from dra_mppi_ros.evaluation.scoring import score_bags
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, straight_robot, write_run_bag
from dra_mppi_ros.task import Scenario


def crowd_run(seed: int, duration: float, pedestrians: int, rate: float = 20.0) -> SyntheticRun:
    """A robot at ~1.8 m/s down the corridor among ``pedestrians`` walking both ways with jitter."""
    rng = np.random.default_rng(seed)
    stamps = np.arange(int(round(duration * rate)) + 1) / rate
    robot = straight_robot(stamps, 1.8 + 0.05 * rng.standard_normal())
    robot[:, 1] = 0.3 * np.sin(0.4 * stamps + rng.uniform(0, 6.28))
    direction = np.where(np.arange(pedestrians) % 2 == 0, -1.0, 1.0)
    start = np.stack([np.where(direction < 0, rng.uniform(10, 40, pedestrians), rng.uniform(-5, 20, pedestrians)),
                      rng.uniform(-2.5, 2.5, pedestrians)], axis=1)
    velocity = np.stack([direction * rng.uniform(1.0, 1.6, pedestrians), np.zeros(pedestrians)], axis=1)
    noise = np.cumsum(rng.normal(0.0, 0.3 / rate, (stamps.shape[0], pedestrians, 2)), axis=0)
    positions = start[None] + stamps[:, None, None] * velocity[None] + noise
    velocities = np.gradient(positions, stamps, axis=0)
    return SyntheticRun(stamps, robot, np.arange(pedestrians), positions, velocities)


def write_benchmark_bags(directory: str, count: int, duration: float, pedestrians: int) -> List[str]:
    scenario = Scenario.from_dict({"name": "benchmark", "timeout": 60.0,
                                   "pedestrians": {"count": pedestrians, "model": "unimodal"}})
    paths = []
    for i in range(count):
        run_scenario = scenario.with_run(planner="dra_mppi" if i % 2 == 0 else "vanilla_mppi", seed=i, index=i)
        path = os.path.join(directory, "run_%03d.bag" % i)
        write_run_bag(path, run_scenario, crowd_run(i, duration, pedestrians),
                      compute_times=np.full(int(duration * 5) + 1, 0.02))
        paths.append(path)
    return paths


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmark_scoring", description=__doc__.split("\n\n")[0])
    parser.add_argument("--bags", type=int, default=100, help="number of synthetic bags (default 100)")
    parser.add_argument("--duration", type=float, default=25.0, help="run length (s), default 25")
    parser.add_argument("--pedestrians", type=int, default=12, help="pedestrians per bag (default 12)")
    parser.add_argument("--jobs", type=int, default=0, help="scorer worker processes (default: one per CPU)")
    parser.add_argument("--keep", metavar="DIR", help="write the bags to DIR and keep them")
    args = parser.parse_args(argv)
    directory = args.keep or tempfile.mkdtemp(prefix="dra_mppi_scoring_")
    os.makedirs(directory, exist_ok=True)
    try:
        began = time.perf_counter()
        paths = write_benchmark_bags(directory, args.bags, args.duration, args.pedestrians)
        written = time.perf_counter() - began
        config = load_scoring_config()
        began = time.perf_counter()
        scores = score_bags(paths, config, jobs=args.jobs, progress=sys.stderr.isatty())
        elapsed = time.perf_counter() - began
    finally:
        if not args.keep:
            shutil.rmtree(directory, ignore_errors=True)
    failed = [s.error for s in scores if s.failed]
    print(json.dumps({
        "bags": args.bags, "duration_s": args.duration, "pedestrians": args.pedestrians,
        "jobs": args.jobs or os.cpu_count(), "cpu": cpu_model(),
        "cores": os.cpu_count(), "write_s": round(written, 2), "score_s": round(elapsed, 2),
        "per_bag_ms": round(1e3 * elapsed / max(args.bags, 1), 1), "failed": len(failed),
        "load_average_1min": round(os.getloadavg()[0], 2), "target_s": 30.0,
        "within_target": bool(elapsed <= 30.0 * args.bags / 100.0),
    }))
    for error in failed[:5]:
        print(error, file=sys.stderr)
    return 1 if failed else 0
