"""``score_bags``: score run bags offline (rosbags only, no ROS) into tables, CSV, JSON and box plots.

Exit status: 0 when every bag was scored, 1 when any bag became an error row (or none was found),
2 for bad arguments, configuration or an output path that cannot be written (checked before scoring).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import List, Optional, Sequence

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.evaluation.aggregate import summarize
from dra_mppi_ros.evaluation.config import load_scoring_config
from dra_mppi_ros.evaluation.metrics import RunScore
from dra_mppi_ros.evaluation.plots import box_plots
from dra_mppi_ros.evaluation.scoring import find_bags, score_bags
from dra_mppi_ros.evaluation.tables import markdown_report, runs_csv, summary_csv, write_text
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
    parser.add_argument("--csv", metavar="FILE", help="per-run rows (error rows included) as CSV")
    parser.add_argument("--summary-csv", metavar="FILE", help="the aggregated tables as CSV (mean, std columns)")
    parser.add_argument("--markdown", metavar="FILE", help="the aggregated tables and error rows as markdown")
    parser.add_argument("--plots", metavar="DIR", help="write box plots of task duration and max CP (PNG)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per bag instead of the tables")
    parser.add_argument("--jobs", type=int, default=0, help="worker processes (default: one per CPU)")
    parser.add_argument("--config", metavar="FILE", help="scorer configuration (default: config/scoring.yaml)")
    parser.add_argument("--planner-order", default="dra_mppi,vanilla_mppi",
                        help="comma-separated order of planners in the tables (others follow, sorted)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def report(scores: Sequence[RunScore], config, args) -> None:
    """Write the outputs ``args`` asks for."""
    order = [p for p in args.planner_order.split(",") if p]
    summaries = summarize(scores, order)
    errors = [s for s in scores if s.failed]
    markdown = markdown_report(summaries, errors, float(config["personal_space"]))
    write_text(args.csv, runs_csv(scores))
    write_text(args.summary_csv, summary_csv(summaries))
    write_text(args.markdown, markdown)
    if args.plots:
        box_plots(summaries, args.plots, float(config["cp_threshold"]))
    if args.json:
        for score in scores:
            print(json.dumps(score.to_json_dict(), sort_keys=False))
    else:
        print(markdown, end="")


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_scoring_config(args.config)
        for option in ("--csv", "--summary-csv", "--markdown"):
            check_output_file(getattr(args, option[2:].replace("-", "_")), option)
        check_output_dir(args.plots, "--plots")
    except (ConfigError, OutputPathError) as exc:
        print("score_bags: %s" % exc, file=sys.stderr)
        return 2
    bags = find_bags(args.paths)
    if not bags:
        print("score_bags: no bags found in %s" % ", ".join(args.paths), file=sys.stderr)
        return 1
    began = time.perf_counter()
    scores = score_bags(bags, config, jobs=args.jobs, progress=not args.no_progress)
    elapsed = time.perf_counter() - began
    report(scores, config, args)
    failed = [s for s in scores if s.failed]
    for score in failed:
        print("score_bags: error: %s" % score.error, file=sys.stderr)
    print("score_bags: scored %d bag%s, %d failed, in %.1f s"
          % (len(scores) - len(failed), "" if len(scores) - len(failed) == 1 else "s", len(failed), elapsed),
          file=sys.stderr)
    return 1 if failed else 0


def run() -> None:
    """Entry point of ``scripts/score_bags``."""
    sys.exit(main())
