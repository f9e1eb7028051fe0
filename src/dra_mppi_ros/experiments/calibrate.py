"""``calibrate_predictor``: a residual set for the predictor's offline calibration, from recorded run bags.

Usage::

    calibrate_predictor BAG_OR_DIR... --out config/calibration/open_circle_crossing_15.npz \\
                        [--predictor-config FILE] [--per-cell 400] [--seed 0]
    calibrate_predictor --scenario config/scenarios/open_circle_crossing_15.yaml --runs 20 --seed 50000 \\
                        --bags results/calibration/open_circle_crossing_15 --jobs 2 \\
                        --out config/calibration/open_circle_crossing_15.npz

The second form first runs the calibration runs (DRA-MPPI, the shipped planner, the scenario's predictor with its
offline set switched off, so that a set never depends on an earlier set; runs whose bag is there already are
kept) and then replays their bags. Use seeds that no table you report and no tuning run uses (README: the
campaign reports seeds 20000-20099; 50000 on are free).

Every bag (simulated or from the robot: it needs ``/pedestrians/tracked`` and ``/pedestrians/predictions``) is
replayed through a fresh predictor: the tracked agents of each recorded forecast's stamp are decoded by the
message codec (:func:`dra_mppi_ros.codec.decode_agent_array`) and given to ``predict`` exactly as the predictor
node and the headless runner give them, so the predictor's own calibrator
(:class:`dra_mppi_ros.prediction.calibration.ResidualCalibrator`) checks its forecasts against the later tracked
positions and logs every residual it takes -- one rule for what a residual is, whether online or offline. The
forecast means do not depend on the uncertainty, so the set does not depend on how the bags' runs were
calibrated.

The predictor is the one recorded in the first bag's ``/scenario`` (``run.predictor_config``) unless
``--predictor-config`` names one (a robot bag has no ``/scenario``: give it); every bag is replayed with it. The
residuals are pooled over the bags and at most ``--per-cell`` per horizon step and context are kept (a seeded
uniform subsample), then written with what they depend on (predictor, horizon, dt, context and frame rules:
:func:`~dra_mppi_ros.prediction.calibration.write_residual_set`); a predictor configured with
``calibration.offline: FILE`` refuses a set made for another configuration.

Exit status: 0 written; 1 a bag could not be read or held no residual; 2 bad arguments or configuration.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.codec import MessageError, decode_agent_array
from dra_mppi_ros.configuration import ConfigError, deep_merge, load_yaml, parse_yaml
from dra_mppi_ros.evaluation.ros1_reader import open_bag
from dra_mppi_ros.evaluation.scoring import find_bags
from dra_mppi_ros.output_paths import OutputPathError, check_output_file
from dra_mppi_ros.prediction import PREDICTOR_SCHEMA, make_predictor
from dra_mppi_ros.prediction.calibration import write_residual_set
from dra_mppi_ros.recording.records import header_stamp

TRACKED, PREDICTIONS, SCENARIO = "/pedestrians/tracked", "/pedestrians/predictions", "/scenario"


class CalibrationError(RuntimeError):
    """A bag cannot be used; the text names it."""


def read_bag(path: str) -> Tuple[Optional[Dict[str, Any]], List[Any], List[float]]:
    """``(recorded predictor config or None, tracked AgentArray messages in bag order, forecast stamps)``."""
    try:
        with open_bag(path) as reader:
            topics = {c.topic for c in reader.connections}
            missing = [t for t in (TRACKED, PREDICTIONS) if t not in topics]
            if missing:
                raise CalibrationError("%s: needed topic%s %s not in the bag" % (
                    path, "s" if len(missing) > 1 else "", ", ".join(missing)))
            wanted = [c for c in reader.connections if c.topic in (TRACKED, PREDICTIONS, SCENARIO)]
            config, tracked, stamps = None, [], []
            for connection, _, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, connection.msgtype)
                if connection.topic == TRACKED:
                    tracked.append(msg)
                elif connection.topic == PREDICTIONS:
                    stamps.append(header_stamp(msg.header))
                elif config is None:
                    data = parse_yaml(msg.data, source="%s %s" % (path, SCENARIO))
                    config = ((data or {}).get("run") or {}).get("predictor_config")
    except CalibrationError:
        raise
    except ConfigError as exc:
        raise CalibrationError("%s: %s" % (path, exc)) from None
    except Exception as exc:  # rosbags raises several types for damaged files
        raise CalibrationError("%s: cannot read the bag: %s: %s" % (path, type(exc).__name__, exc)) from None
    return config, tracked, stamps


def replay(config: Dict[str, Any], tracked: List[Any], stamps: List[float], path: str = "") -> List[Tuple]:
    """The residuals ``[(contexts, steps, residuals), ...]`` the predictor ``config`` (its offline set switched
    off) takes when it forecasts the ``tracked`` snapshots at ``stamps``, in time order."""
    config = deep_merge(config, {"uncertainty": "calibrated", "calibration": {"offline": None}})
    predictor = make_predictor(config)
    predictor.calibrator.log = []
    by_stamp = {}
    for msg in tracked:
        by_stamp.setdefault(round(header_stamp(msg.header), 9), msg)
    for stamp in sorted(set(round(s, 9) for s in stamps)):  # each forecast's stamp once, in time order
        msg = by_stamp.get(stamp)
        if msg is None:
            continue
        try:
            snapshot = decode_agent_array(msg, header_stamp(msg.header))
        except MessageError as exc:
            raise CalibrationError("%s: %s at %.3f s: %s" % (path, TRACKED, stamp, exc)) from None
        predictor.predict(snapshot)
    return predictor.calibrator.log


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="calibrate_predictor",
        description="Replay recorded bags through the predictor and write the residual set of its forecasts "
                    "(per horizon step and context) for calibration.offline.")
    parser.add_argument("paths", nargs="*", metavar="BAG_OR_DIR", help="bag files or directories (searched "
                        "recursively for *.bag)")
    parser.add_argument("--out", required=True, metavar="FILE", help="the residual set to write (.npz)")
    parser.add_argument("--predictor-config", metavar="FILE", help="predictor configuration (default: the one "
                        "recorded in the first bag's /scenario)")
    parser.add_argument("--per-cell", type=int, default=400, help="residuals kept per horizon step and context "
                        "(a seeded uniform subsample; default 400)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the subsample (default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    runs = parser.add_argument_group("calibration runs (instead of recorded bags)")
    runs.add_argument("--scenario", metavar="FILE", help="run the calibration runs of this scenario first")
    runs.add_argument("--runs", type=int, default=20, help="calibration runs (default 20)")
    runs.add_argument("--run-seed", type=int, default=50000, help="seed of the first run (default 50000)")
    runs.add_argument("--bags", metavar="DIR", help="where the calibration runs' bags go (needed with --scenario)")
    runs.add_argument("--jobs", type=int, default=2, help="worker processes for the runs (default 2)")
    return parser


def run_calibration_runs(scenario_path: str, runs: int, seed: int, out: str, jobs: int, progress: bool) -> int:
    """Record ``runs`` DRA-MPPI runs of the scenario (seeds ``seed + i``; its predictor's offline set off) into
    ``out``, keeping bags that are there; returns the number of failed runs."""
    from dra_mppi_ros.experiments.runner import OutcomeLog, bag_name, outcome_log_name, run_tasks, task_configs
    from dra_mppi_ros.simulation.checks import load_scenario

    scenario = load_scenario(scenario_path)
    data = deep_merge(scenario.data, {"perception": {"predictor_overrides": {"calibration": {"offline": None}}}})
    os.makedirs(out, exist_ok=True)
    configs = task_configs(None)
    tasks = [dict(scenario=data, planner="dra_mppi", estimator=None, seed=seed + i, index=i,
                  bag_path=os.path.join(out, bag_name(scenario.name, "dra_mppi", i)), **configs)
             for i in range(runs)]
    todo = [t for t in tasks if not os.path.isfile(t["bag_path"])]
    outcome_path = os.path.join(out, outcome_log_name(scenario.name, "dra_mppi"))
    log = OutcomeLog(lambda outcome: outcome_path, os.path.join(out, "failures.log"), outcome_path)
    outcomes = run_tasks(todo, jobs, progress=progress, desc="%s calibration" % scenario.name, log=log) \
        if todo else []
    return sum(o["outcome"] == "failed" for o in outcomes)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.per_cell < 1:
        parser.error("--per-cell must be >= 1")
    try:
        check_output_file(args.out, "--out")
        base = None
        if args.predictor_config:
            base = PREDICTOR_SCHEMA.validate(load_yaml(args.predictor_config), where=args.predictor_config)
    except (ConfigError, OutputPathError) as exc:
        print("calibrate_predictor: %s" % exc, file=sys.stderr)
        return 2
    if args.scenario:
        if not args.bags:
            parser.error("--scenario needs --bags DIR")
        if args.runs < 1 or args.jobs < 1 or args.run_seed < 0:
            parser.error("--runs and --jobs must be >= 1, --run-seed >= 0")
        try:
            failed_runs = run_calibration_runs(args.scenario, args.runs, args.run_seed, args.bags, args.jobs,
                                               not args.no_progress)
        except (ConfigError, OutputPathError, FileNotFoundError) as exc:
            print("calibrate_predictor: %s" % exc, file=sys.stderr)
            return 2
        if failed_runs:
            print("calibrate_predictor: %d calibration run(s) failed (%s/failures.log)" % (failed_runs, args.bags),
                  file=sys.stderr)
            return 1
        args.paths = [args.bags]
    if not args.paths:
        parser.error("give bags (BAG_OR_DIR) or --scenario")
    bags = [b for b in find_bags(args.paths) if b.endswith(".bag")]
    if not bags:
        print("calibrate_predictor: no .bag found in %s" % ", ".join(args.paths), file=sys.stderr)
        return 1
    try:
        from tqdm import tqdm
    except ImportError:  # progress is optional
        def tqdm(items, **_):
            return items
    logs: List[Tuple] = []
    config = base
    failed = 0
    for path in tqdm(bags, desc="bags", unit="bag", disable=args.no_progress):
        try:
            recorded, tracked, stamps = read_bag(path)
            if config is None:
                if recorded is None:
                    raise CalibrationError("%s: no /scenario with the run's predictor config: give "
                                           "--predictor-config" % path)
                config = PREDICTOR_SCHEMA.validate(recorded, where="%s %s run.predictor_config" % (path, SCENARIO))
            logs.extend(replay(config, tracked, stamps, path))
        except (CalibrationError, ConfigError) as exc:
            print("calibrate_predictor: %s" % exc, file=sys.stderr)
            failed += 1
    if not logs:
        print("calibrate_predictor: no residual in %d bag(s)" % len(bags), file=sys.stderr)
        return 1
    contexts = np.concatenate([c for c, _, _ in logs])
    steps = np.concatenate([k for _, k, _ in logs])
    residuals = np.concatenate([r for _, _, r in logs])
    rng = np.random.default_rng(args.seed)
    keep = np.zeros(contexts.shape[0], dtype=bool)
    horizon = int(config["horizon"])
    for cell in np.unique(contexts * horizon + steps):
        members = np.flatnonzero(contexts * horizon + steps == cell)
        chosen = members if members.shape[0] <= args.per_cell else rng.choice(members, args.per_cell, replace=False)
        keep[chosen] = True
    calibration = config["calibration"]
    write_residual_set(
        args.out, predictor=config["name"], horizon=horizon, dt=config["dt"],
        interaction_distance=calibration["interaction_distance"], min_speed=calibration["min_speed"],
        contexts=contexts[keep], steps=steps[keep], residuals=residuals[keep],
        source="%d bag(s): %s%s; %d residuals, %d kept" % (
            len(bags) - failed, ", ".join(os.path.basename(b) for b in bags[:3]), " ..." if len(bags) > 3 else "",
            contexts.shape[0], int(np.count_nonzero(keep))))
    print("calibrate_predictor: %d residuals from %d bag(s), %d kept (at most %d per step and context) -> %s"
          % (contexts.shape[0], len(bags) - failed, int(np.count_nonzero(keep)), args.per_cell, args.out))
    return 1 if failed else 0
