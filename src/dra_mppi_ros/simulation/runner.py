"""``run_experiments``: N headless closed-loop runs of one scenario and planner, one bag per run, in parallel.

Usage::

    run_experiments --scenario config/scenarios/corridor_8_unimodal.yaml --planner dra_mppi \\
                    --runs 100 --seed 0 --out results/bags --jobs 2

Run ``i`` (``first_run <= i < first_run + runs``) uses seed ``seed + i`` and writes
``OUT/<scenario>_<planner>_<i:03d>.bag``. Runs go to a pool of ``jobs`` processes (``spawn``, one torch
thread each); a tqdm bar shows progress. A run that raises is recorded as failed: its error and
traceback are appended to ``OUT/failures.log``, its partial bag is renamed ``*.bag.failed``, and the
other runs go on. Every run's outcome (see :class:`~.closed_loop.EpisodeOutcome`) is kept in
``OUT/<scenario>_<planner>_outcomes.jsonl``; one summary line is printed at the end. Exit status: 0 when
every run finished, 1 when any failed, 2 for a bad command line or configuration.
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing
import os
import sys
import traceback
from typing import Any, Dict, List, Optional, Sequence

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.simulation.closed_loop import EpisodeOutcome, planner_config_for, run_episode
from dra_mppi_ros.simulation.config_files import config_path
from dra_mppi_ros.simulation.scenario import Scenario

PLANNER_CHOICES = ("dra_mppi", "vanilla_mppi")
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def bag_name(scenario: str, planner: str, index: int) -> str:
    return "%s_%s_%03d.bag" % (scenario, planner, index)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="run_experiments", description="Headless closed-loop runs of a scenario, recorded as ROS 1 bags."
    )
    parser.add_argument("--scenario", required=True, help="scenario YAML (config/scenarios/*.yaml)")
    parser.add_argument("--planner", required=True, choices=PLANNER_CHOICES, help="planner variant")
    parser.add_argument("--runs", type=int, default=1, help="number of runs (default 1)")
    parser.add_argument("--seed", type=int, default=None, help="base seed; run i uses seed + i (default: scenario's)")
    parser.add_argument("--out", required=True, help="output folder for the bags and logs")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    parser.add_argument("--planner-config", default=None, help="planner YAML (default config/planner.yaml)")
    parser.add_argument("--estimator", default=None, help="risk estimator of dra_mppi (default: planner config's)")
    parser.add_argument("--first-run", type=int, default=0, help="index of the first run (to extend a set)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set in this process
        pass


def run_task(task: Dict[str, Any]) -> Dict[str, Any]:
    """Run one episode described by ``task``; never raises (a failure is returned as ``outcome: failed``)."""
    try:
        outcome = run_episode(
            Scenario(task["scenario"]), task["planner_config"], task["seed"], task["bag_path"],
            planner=task["planner"], estimator=task["estimator"], index=task["index"],
        )
        return outcome.as_dict()
    except Exception as exc:  # noqa: BLE001 - every failure of one run is recorded, the others go on
        failed = EpisodeOutcome(scenario=task["scenario"]["name"], planner=task["planner"], seed=task["seed"],
                                index=task["index"], bag_path=task["bag_path"], outcome="failed",
                                error="%s: %s" % (type(exc).__name__, exc), traceback=traceback.format_exc())
        if os.path.exists(task["bag_path"]):
            os.replace(task["bag_path"], task["bag_path"] + ".failed")
            failed.bag_path = task["bag_path"] + ".failed"
        return failed.as_dict()


def _write_failures(out_dir: str, failures: List[Dict[str, Any]]) -> str:
    path = os.path.join(out_dir, "failures.log")
    if not failures:
        return path
    now = datetime.datetime.now().isoformat(timespec="seconds")
    with open(path, "a") as stream:
        for f in failures:
            stream.write("=== %s %s %s run %03d seed %d: %s\n%s\n"
                         % (now, f["scenario"], f["planner"], f["index"], f["seed"], f["error"], f["traceback"]))
    return path


def _write_outcomes(path: str, outcomes: List[Dict[str, Any]]) -> None:
    """Merge ``outcomes`` into the JSON-lines file at ``path`` (one line per run index, sorted)."""
    by_index: Dict[int, Dict[str, Any]] = {}
    if os.path.exists(path):
        with open(path) as stream:
            for line in stream:
                line = line.strip()
                if line:
                    row = json.loads(line)
                    by_index[int(row["index"])] = row
    for row in outcomes:
        by_index[int(row["index"])] = row
    with open(path, "w") as stream:
        for index in sorted(by_index):
            stream.write(json.dumps(by_index[index], sort_keys=True) + "\n")


def run_tasks(tasks: List[Dict[str, Any]], jobs: int, progress: bool = True, desc: str = "runs"
              ) -> List[Dict[str, Any]]:
    """Run ``tasks`` (:func:`run_task` dicts) in ``jobs`` spawned processes, one torch thread each, with a
    progress bar; returns the outcome dicts in completion order. Ctrl-C terminates the workers."""
    from tqdm import tqdm

    outcomes: List[Dict[str, Any]] = []
    if not tasks:
        return outcomes
    jobs = max(1, min(jobs, len(tasks)))
    bar = tqdm(total=len(tasks), desc=desc, unit="run", disable=not progress, file=sys.stderr)
    pool = None
    try:
        if jobs == 1:
            _init_worker()
            results = map(run_task, tasks)
        else:
            for var in _THREAD_VARIABLES:  # read by torch / BLAS at import in the spawned workers
                os.environ[var] = "1"
            pool = multiprocessing.get_context("spawn").Pool(jobs, initializer=_init_worker)
            results = pool.imap_unordered(run_task, tasks)
        for result in results:
            outcomes.append(result)
            bar.update(1)
            bar.set_postfix({k: sum(1 for o in outcomes if o["outcome"] == k)
                             for k in ("success", "collision", "timeout", "failed")}, refresh=False)
        if pool is not None:
            pool.close()
            pool.join()
    except BaseException:
        if pool is not None:
            pool.terminate()
            pool.join()
        raise
    finally:
        bar.close()
    return outcomes


def summary_line(scenario: str, planner: str, outcomes: Sequence[Dict[str, Any]]) -> str:
    counts = {k: sum(1 for o in outcomes if o["outcome"] == k) for k in ("success", "collision", "timeout", "failed")}
    finished = [o for o in outcomes if o["outcome"] != "failed"]
    reached = [o["goal_time"] for o in finished if o["goal_time"] is not None]
    wall = [o["wall_time"] for o in finished]
    return "%s %s: %d runs, %d success, %d collision, %d timeout, %d failed; goal time %s; %s" % (
        scenario, planner, len(outcomes), counts["success"], counts["collision"], counts["timeout"],
        counts["failed"], "%.2f s mean" % (sum(reached) / len(reached)) if reached else "-",
        "%.2f s wall per run" % (sum(wall) / len(wall)) if wall else "-",
    )


def run_experiments(args: argparse.Namespace) -> int:
    """Run the episodes of parsed ``args``; returns the exit status."""
    scenario = Scenario.from_yaml(args.scenario)
    planner_config = args.planner_config or config_path("planner.yaml")
    # Fail fast on a bad planner config or estimator, before any process starts.
    planner_config_for(scenario, planner_config, args.planner, args.estimator)
    if args.estimator is not None and args.planner == "dra_mppi":
        from dra_mppi_ros import risk

        if args.estimator not in risk.METHODS:
            raise ConfigError("--estimator: %r is not one of %s" % (args.estimator, ", ".join(risk.METHODS)))
    if args.runs < 1 or args.jobs < 1 or args.first_run < 0:
        raise ConfigError("--runs and --jobs must be >= 1 and --first-run >= 0")
    base_seed = scenario.data["seed"] if args.seed is None else args.seed
    if base_seed < 0:
        raise ConfigError("--seed: must be >= 0, got %d" % base_seed)
    os.makedirs(args.out, exist_ok=True)
    name = scenario.data["name"]
    tasks = [
        dict(scenario=scenario.data, planner_config=os.path.abspath(planner_config), planner=args.planner,
             estimator=args.estimator, seed=base_seed + i, index=i,
             bag_path=os.path.join(args.out, bag_name(name, args.planner, i)))
        for i in range(args.first_run, args.first_run + args.runs)
    ]
    outcomes = run_tasks(tasks, args.jobs, progress=not args.quiet, desc="%s %s" % (name, args.planner))
    outcomes.sort(key=lambda o: o["index"])
    failures = [o for o in outcomes if o["outcome"] == "failed"]
    log = _write_failures(args.out, failures)
    _write_outcomes(os.path.join(args.out, "%s_%s_outcomes.jsonl" % (name, args.planner)), outcomes)
    print(summary_line(name, args.planner, outcomes))
    if failures:
        print("%d of %d runs failed (first: run %03d, %s); tracebacks in %s"
              % (len(failures), len(outcomes), failures[0]["index"], failures[0]["error"], log), file=sys.stderr)
        return 1
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run_experiments(args)
    except (ConfigError, FileNotFoundError) as exc:
        print("run_experiments: error: %s" % exc, file=sys.stderr)
        return 2
