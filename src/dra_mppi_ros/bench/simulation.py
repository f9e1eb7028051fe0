"""Time the crowd simulator and whole headless runs; prints one JSON line per benchmark.

- ``crowd_step``: one simulator step of the social-force (unimodal) and Markov-chain (multimodal) crowd
  with the robot as an agent, per pedestrian count (target: <= 1 ms with 12 pedestrians).
- ``episode``: whole closed-loop runs of a scenario (recorded to a temporary bag), wall seconds per run
  and the planner's share, extrapolated to ``100`` runs over ``--jobs`` processes (target: 100 runs of
  the 8-pedestrian scenario with 2 jobs in <= 10 minutes).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from typing import Optional, Sequence

import numpy as np

from dra_mppi_ros.configuration import config_path
from dra_mppi_ros.simulation.closed_loop import run_episode
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.task import Scenario


def time_crowd_step(count: int, model: str, steps: int = 2000) -> float:
    """Mean seconds of one :meth:`Crowd.step` with ``count`` pedestrians and the robot driving through."""
    scenario = Scenario.from_dict({"pedestrians": {"count": count, "model": model}})
    crowd = Crowd.from_scenario(scenario, rng=0)
    robot_v = np.array([2.0, 0.0])
    start = time.perf_counter()
    for k in range(steps):
        crowd.step(np.array([0.1 * (k % 350), 0.0]), robot_v)
    return (time.perf_counter() - start) / steps


def time_episodes(scenario_file: str, planner: str, runs: int) -> dict:
    scenario = Scenario.from_yaml(scenario_file)
    walls, planner_s, sim_s, outcomes = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs):
            out = run_episode(scenario, seed=i, bag_path=os.path.join(tmp, "run.bag"), planner=planner, index=i)
            walls.append(out.wall_time)
            planner_s.append(out.compute_time_ms * 1e-3 * out.planner_steps)
            sim_s.append(out.duration)
            outcomes.append(out.outcome)
    return dict(wall_s_per_run=float(np.mean(walls)), planner_s_per_run=float(np.mean(planner_s)),
                sim_s_per_run=float(np.mean(sim_s)), outcomes=outcomes)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmark_simulation", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=config_path(os.path.join("scenarios", "corridor_8_unimodal.yaml")))
    parser.add_argument("--planner", default="dra_mppi", help="a registered planner (planning.planner_names())")
    parser.add_argument("--runs", type=int, default=2, help="runs to time (default 2)")
    parser.add_argument("--jobs", type=int, default=2, help="processes for the 100-run extrapolation")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the runner uses 1)")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    for model in ("unimodal", "multimodal"):
        for count in (4, 8, 12):
            seconds = time_crowd_step(count, model)
            print(json.dumps({"benchmark": "crowd_step", "model": model, "pedestrians": count,
                              "ms": round(1e3 * seconds, 4), "target_ms": 1.0}))
    if args.runs > 0:
        result = time_episodes(args.scenario, args.planner, args.runs)
        minutes_100 = 100 * result["wall_s_per_run"] / args.jobs / 60.0
        print(json.dumps({"benchmark": "episode", "scenario": os.path.basename(args.scenario),
                          "planner": args.planner, "runs": args.runs, "torch_threads": args.threads,
                          "wall_s_per_run": round(result["wall_s_per_run"], 3),
                          "planner_s_per_run": round(result["planner_s_per_run"], 3),
                          "sim_s_per_run": round(result["sim_s_per_run"], 2), "outcomes": result["outcomes"],
                          "extrapolated_minutes_100_runs": round(minutes_100, 2), "jobs": args.jobs,
                          "target_minutes_100_runs": 10.0}))
    return 0
