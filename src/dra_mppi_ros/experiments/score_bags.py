"""``score_bags``: score run bags offline (rosbags only, no ROS) into tables, CSV, JSON and box plots.

Simulated runs (with ``/scenario`` and ground truth) go into the paper's tables; a bag without ``/scenario`` (or
every bag, with ``--robot``) is scored as a robot bag (:mod:`dra_mppi_ros.evaluation.robot`: a posteriori CP,
distances to the tracked pedestrians, speed, compute time, stops) into its own table, CSV rows and a CP / distance
plot per bag.

Exit status: 0 when every bag was scored, 1 when any bag became an error row (or none was found),
2 for bad arguments, configuration or an output path that cannot be written (checked before scoring).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import List, Optional, Sequence

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.evaluation.aggregate import summarize
from dra_mppi_ros.evaluation.config import load_scoring_config
from dra_mppi_ros.evaluation.metrics import RunScore
from dra_mppi_ros.evaluation.plots import box_plots, robot_plot
from dra_mppi_ros.evaluation.robot import RobotScore, robot_csv, robot_markdown
from dra_mppi_ros.evaluation.scoring import Score, find_bags, score_bags
from dra_mppi_ros.evaluation.tables import markdown_report, runs_csv, summary_csv, write_text
from dra_mppi_ros.experiments.backends import BackendError, add_backend_arguments, backend_from_args
from dra_mppi_ros.experiments.scoring import score_bags_on
from dra_mppi_ros.output_paths import OutputPathError, check_output_dir, check_output_file


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="score_bags",
        description="Score run bags (success, collisions, timeout, task duration, velocity, a-posteriori max "
                    "joint CP, compute time, clearance, ...) and aggregate them per scenario x planner in the "
                    "layout of the paper's Tables I/II. Prints the markdown tables (or JSON lines) on stdout.",
    )
    parser.add_argument("paths", nargs="+", metavar="BAG_OR_DIR", help="bag files or directories (searched "
                        "recursively for *.bag)")
    parser.add_argument("--csv", metavar="FILE", help="per-run rows (error rows included) as CSV; the robot bags' "
                        "rows when no bag was read as a simulated run (and no --robot-csv)")
    parser.add_argument("--robot-csv", metavar="FILE", help="robot bags' rows (error rows included) as CSV")
    parser.add_argument("--summary-csv", metavar="FILE", help="the aggregated tables as CSV (mean, std columns)")
    parser.add_argument("--markdown", metavar="FILE", help="the aggregated tables and error rows as markdown")
    parser.add_argument("--plots", metavar="DIR", help="write box plots of task duration and max CP, and per robot "
                        "bag <name>_robot.png of CP and minimum distance over time (PNG)")
    parser.add_argument("--robot", action="store_true", help="score every bag as a robot bag (no ground truth "
                        "needed; default: only bags without /scenario)")
    parser.add_argument("--pedestrians", metavar="TOPIC", help="robot bags: dra_mppi_ros/AgentArray topic of the "
                        "pedestrians, e.g. motion capture (default: the config's robot.pedestrians, else "
                        "/pedestrians/tracked)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per bag instead of the tables")
    parser.add_argument("--jobs", type=int, default=0, help="worker processes (default: one per CPU)")
    parser.add_argument("--config", metavar="FILE", help="scorer configuration (default: config/scoring.yaml)")
    parser.add_argument("--planner-order", default="dra_mppi,vanilla_mppi",
                        help="comma-separated order of planners in the tables (others follow, sorted)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_arguments(parser, shared_out=False)  # --backend ray: one Ray task per bag (its bytes sent along)
    return parser


def report(scores: Sequence[Score], config, args) -> None:
    """Write the outputs ``args`` asks for."""
    order = [p for p in args.planner_order.split(",") if p]
    sim = [s for s in scores if isinstance(s, RunScore)]
    robot = [s for s in scores if isinstance(s, RobotScore)]
    summaries = summarize(sim, order)
    errors = [s for s in scores if s.failed]
    personal_space = float(config["personal_space"])
    parts = []
    if summaries:
        parts.append(markdown_report(summaries, (), personal_space))
    if robot:
        parts.append(robot_markdown(robot, personal_space, float(config["cp_threshold"])))
    if errors or not any(parts):
        parts.append(markdown_report((), errors, personal_space))
    markdown = "\n".join(p for p in parts if p)
    robot_rows_to_csv = args.robot_csv or (args.csv if robot and not sim else None)
    if robot and args.csv and robot_rows_to_csv is None:
        print("score_bags: %d robot bag row%s not in %s (its columns are the simulated runs'): give --robot-csv"
              % (len(robot), "" if len(robot) == 1 else "s", args.csv), file=sys.stderr)
    write_text(args.csv if robot_rows_to_csv != args.csv else None, runs_csv(sim))
    write_text(robot_rows_to_csv, robot_csv(robot))
    write_text(args.summary_csv, summary_csv(summaries))
    write_text(args.markdown, markdown)
    if args.plots:
        box_plots(summaries, args.plots, float(config["cp_threshold"]))
        for score in robot:
            robot_plot(score, args.plots, float(config["cp_threshold"]), float(config["personal_space"]))
    if args.json:
        for score in scores:
            print(json.dumps(score.to_json_dict(), sort_keys=False))
    else:
        print(markdown, end="")


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_scoring_config(args.config)
        if args.pedestrians:
            config["robot"]["pedestrians"] = args.pedestrians
        for option in ("--csv", "--robot-csv", "--summary-csv", "--markdown"):
            check_output_file(getattr(args, option[2:].replace("-", "_")), option)
        check_output_dir(args.plots, "--plots")
        backend = backend_from_args(args, args.jobs if args.jobs > 0 else os.cpu_count() or 1)
    except (ConfigError, OutputPathError) as exc:
        print("score_bags: %s" % exc, file=sys.stderr)
        return 2
    bags = find_bags(args.paths)
    if not bags:
        print("score_bags: no bags found in %s" % ", ".join(args.paths), file=sys.stderr)
        return 1
    mode = "robot" if args.robot else "auto"
    try:
        if backend is not None:
            backend.start()
        began = time.perf_counter()
        if backend is None:
            scores = score_bags(bags, config, jobs=args.jobs, progress=not args.no_progress, mode=mode)
        else:
            scores = score_bags_on(backend, bags, config, jobs=args.jobs, progress=not args.no_progress, mode=mode)
        elapsed = time.perf_counter() - began
    except BackendError as exc:
        print("score_bags: %s" % exc, file=sys.stderr)
        return 2
    finally:
        if backend is not None:
            backend.close()
    for score in scores:
        if isinstance(score, RobotScore) and score.mode.startswith("no "):
            print("score_bags: %s: %s: scored as a robot bag (no ground truth)" % (score.file, score.mode),
                  file=sys.stderr)
    report(scores, config, args)
    failed = [s for s in scores if s.failed]
    for score in failed:
        print("score_bags: error: %s" % score.error, file=sys.stderr)
    print("score_bags: scored %d bag%s, %d failed, in %.1f s"
          % (len(scores) - len(failed), "" if len(scores) - len(failed) == 1 else "s", len(failed), elapsed),
          file=sys.stderr)
    return 1 if failed else 0

