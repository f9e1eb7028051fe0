"""``sweep``: a grid over planner-config keys, run on given scenarios and seeds, scored, with a Pareto front.

Usage::

    sweep --scenario stress_headon_12 --scenario corridor_12_unimodal \\
          --param cost.risk_soft=20,200 --param robot.v_max=2.0,2.5 \\
          --runs 20 --seed 1000 --out results/sweep --jobs 2 [--planner dra_mppi] [--planner-config FILE]

Each ``--param KEY=V1,V2,...`` is a dotted planner-config key (``cost.risk_soft``, ``robot.v_max``,
``num_samples``, ``mppi.beta_updates_per_step``) with the values to try (YAML scalars: ``2.0``, ``true``,
``null``); the grid is their Cartesian product (``--param`` given several times). Every configuration is the
base planner config (``--planner-config``, default ``config/planner.yaml``) with its values set, validated
before anything runs (an unknown key is an error naming it). A scenario's own ``planner_overrides`` still apply
on top (the open-space scenarios fix ``robot.v_max``).

Runs: configuration ``c`` x scenario ``s`` x run ``i`` uses seed ``--seed + i`` (the same seeds for every
configuration: paired comparisons) and writes ``OUT/<c>/<s>/<s>_<planner>_<i>.bag``, where ``<c>`` spells the
values (``cost.risk_soft=20__robot.v_max=2.0``). Every run of the sweep goes to one campaign backend
(:mod:`dra_mppi_ros.experiments.backends`: the local pool of ``--jobs`` processes, or ``--backend ray``) through
:func:`dra_mppi_ros.experiments.runner.run_tasks` (tqdm progress, outcome logs, one retry); a bag already there
under its final name is not run again, so an interrupted sweep resumes. The bags are then scored by the
project's scorer (:func:`dra_mppi_ros.experiments.scoring.score_bags_on`, the same backend).

Outputs: ``OUT/sweep.csv`` (one row per configuration and scenario, plus an ``all`` row per configuration
pooling its scenarios: runs, successes, collisions, timeouts, SR with its 95 % Wilson interval, task duration
mean / std / median over the runs that reached the goal, and whether the ``all`` row is on the Pareto front;
every configuration but the first is also compared run by run with the first, on the same scenario and seed:
the runs that succeed / collide only here or only in the first, McNemar's exact p of each, and the mean
duration difference over the pairs that both reach the goal: put the reference value first in ``--param``),
``OUT/scores.csv`` (every bag's row) and ``OUT/pareto.png`` (SR against mean task duration per configuration,
the front highlighted). A configuration is on the front when no other has an SR at least as high and a mean
duration at most as long, one of them strictly.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import os
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import yaml

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.evaluation.statistics import mcnemar_exact_p, wilson_interval
from dra_mppi_ros.experiments.backends import BackendError, LocalBackend, add_backend_arguments, backend_from_args
from dra_mppi_ros.output_paths import OutputPathError, add_disk_space_argument, check_bag_space, check_output_dir

#: Outcome columns counted per group.
COUNTED = ("success", "collision", "timeout")


# ---------------------------------------------------------------------------------------- statistics
def pareto_front(points: Sequence[Tuple[float, float]]) -> List[bool]:
    """For points ``(sr, duration)``: True where no other point has ``sr' >= sr`` and ``duration' <= duration``
    with one strict (higher SR is better, shorter duration is better). NaN durations are never on the front."""
    flags = []
    for i, (sr, duration) in enumerate(points):
        if math.isnan(duration):
            flags.append(False)
            continue
        dominated = any(
            j != i and not math.isnan(d) and s >= sr and d <= duration and (s > sr or d < duration)
            for j, (s, d) in enumerate(points)
        )
        flags.append(not dominated)
    return flags


# ---------------------------------------------------------------------------------------- the grid
def parse_param(text: str) -> Tuple[str, List[Any]]:
    """``"cost.risk_soft=20,200"`` -> ``("cost.risk_soft", [20, 200])`` (values parsed as YAML scalars)."""
    if "=" not in text:
        raise ConfigError("--param %r: expected KEY=V1,V2,..." % text)
    key, values = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError("--param %r: empty key" % text)
    parsed = [yaml.safe_load(v.strip()) for v in values.split(",") if v.strip()]
    if not parsed:
        raise ConfigError("--param %s: no values" % key)
    return key, parsed


def grid(params: Sequence[Tuple[str, List[Any]]]) -> List[Dict[str, Any]]:
    """The Cartesian product of ``params`` as ``{dotted key: value}`` dicts (one empty dict without params)."""
    keys = [k for k, _ in params]
    if len(set(keys)) != len(keys):
        raise ConfigError("--param: a key is given twice")
    return [dict(zip(keys, combo)) for combo in itertools.product(*[v for _, v in params])]


def config_slug(values: Dict[str, Any]) -> str:
    """A folder name spelling ``values`` (``base`` for none)."""
    if not values:
        return "base"
    parts = ["%s=%s" % (k, "null" if v is None else v) for k, v in values.items()]
    return "__".join(parts).replace("/", "_").replace(" ", "")


def with_values(base: Dict[str, Any], values: Dict[str, Any]) -> Dict[str, Any]:
    """``base`` (a planner config mapping) with each dotted key of ``values`` set (sections created)."""
    import copy

    config = copy.deepcopy(base)
    for key, value in values.items():
        node = config
        parts = key.split(".")
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ConfigError("--param %s: %s is not a section" % (key, part))
            node = child
        node[parts[-1]] = value
    return config


# ---------------------------------------------------------------------------------------- aggregation
def summarize(rows: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Counts, SR with its Wilson interval and the task-duration statistics of score rows (dicts)."""
    n = len(rows)
    counts = {k: sum(1 for r in rows if r["outcome"] == k) for k in COUNTED}
    durations = sorted(float(r["task_duration"]) for r in rows
                       if r.get("reached_goal") and not math.isnan(float(r["task_duration"])))
    low, high = wilson_interval(counts["success"], n)
    mean = sum(durations) / len(durations) if durations else math.nan
    std = (math.sqrt(sum((d - mean) ** 2 for d in durations) / (len(durations) - 1))
           if len(durations) > 1 else math.nan)
    if durations:
        mid = len(durations) // 2
        median = durations[mid] if len(durations) % 2 else 0.5 * (durations[mid - 1] + durations[mid])
    else:
        median = math.nan
    return dict(runs=n, successes=counts["success"], collisions=counts["collision"], timeouts=counts["timeout"],
                other=n - sum(counts.values()), sr=counts["success"] / n if n else math.nan, sr_low=low,
                sr_high=high, duration_mean=mean, duration_std=std, duration_median=median)


#: The paired columns of every configuration but the first (blank for the first, the reference).
PAIRED_FIELDS = ("paired_runs", "success_only_here", "success_only_first", "success_paired_p", "collision_only_here",
                 "collision_only_first", "collision_paired_p", "duration_paired_delta")


def paired_with(rows: Sequence[Dict[str, Any]], reference: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """``rows`` against the ``reference`` configuration's rows on the same scenario and seed: the discordant
    pairs of success and of collision with McNemar's exact p (:func:`~dra_mppi_ros.evaluation.statistics.
    mcnemar_exact_p`), and the mean task-duration difference (here minus reference) over the pairs that both
    reached the goal. Rows without a seed (missing bags) are not paired."""
    def key(row: Dict[str, Any]) -> Tuple[str, int]:
        return row["scenario"], int(row["seed"])

    by_key = {key(r): r for r in reference if int(r["seed"]) >= 0}
    pairs = [(r, by_key[key(r)]) for r in rows if key(r) in by_key]
    result: Dict[str, Any] = dict(paired_runs=len(pairs))
    for outcome in ("success", "collision"):
        here = sum(1 for r, f in pairs if r["outcome"] == outcome and f["outcome"] != outcome)
        first = sum(1 for r, f in pairs if f["outcome"] == outcome and r["outcome"] != outcome)
        result.update({"%s_only_here" % outcome: here, "%s_only_first" % outcome: first,
                       "%s_paired_p" % outcome: mcnemar_exact_p(here, first)})
    deltas = [float(r["task_duration"]) - float(f["task_duration"]) for r, f in pairs
              if r.get("reached_goal") and f.get("reached_goal")]
    result["duration_paired_delta"] = sum(deltas) / len(deltas) if deltas else math.nan
    return result


def sweep_table(configs: Sequence[Dict[str, Any]], scenarios: Sequence[str],
                rows_by: Dict[Tuple[str, str], List[Dict[str, Any]]]) -> List[Dict[str, Any]]:
    """One row per configuration and scenario and an ``all`` row per configuration (with ``pareto``); every
    configuration but the first is compared, seed by seed, with the first (:data:`PAIRED_FIELDS`)."""
    table = []
    overall = []
    reference: Dict[str, List[Dict[str, Any]]] = {}
    for number, values in enumerate(configs):
        slug = config_slug(values)
        groups = [(scenario, rows_by.get((slug, scenario), [])) for scenario in scenarios]
        groups.append(("all", [row for _, rows in groups for row in rows]))
        for scenario, rows in groups:
            if number == 0:
                reference[scenario] = rows
                paired: Dict[str, Any] = {k: "" for k in PAIRED_FIELDS}
            else:
                paired = paired_with(rows, reference[scenario])
            row = dict(config=slug, scenario=scenario, **values, **summarize(rows), **paired)
            (overall if scenario == "all" else table).append(row)
    for row, on_front in zip(overall, pareto_front([(r["sr"], r["duration_mean"]) for r in overall])):
        row["pareto"] = on_front
    return table + overall


def write_csv(path: str, rows: Sequence[Dict[str, Any]]) -> None:
    fields: List[str] = []
    for row in rows:
        fields.extend(k for k in row if k not in fields)
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("%.6g" % v if isinstance(v, float) else v) for k, v in row.items()})


def pareto_plot(path: str, overall: Sequence[Dict[str, Any]], title: str = "") -> None:
    """SR (with its Wilson interval) against mean task duration per configuration; the front joined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    for row in overall:
        if math.isnan(row["duration_mean"]):
            continue
        colour = "tab:red" if row.get("pareto") else "tab:gray"
        ax.errorbar(row["duration_mean"], 100 * row["sr"],
                    yerr=[[100 * (row["sr"] - row["sr_low"])], [100 * (row["sr_high"] - row["sr"])]],
                    fmt="o", color=colour, ecolor=colour, alpha=0.8, capsize=2)
        ax.annotate(row["config"].replace("__", "\n"), (row["duration_mean"], 100 * row["sr"]), fontsize=6,
                    xytext=(4, 2), textcoords="offset points")
    front = sorted((r for r in overall if r.get("pareto")), key=lambda r: r["duration_mean"])
    if front:
        ax.plot([r["duration_mean"] for r in front], [100 * r["sr"] for r in front], "-", color="tab:red",
                label="Pareto front")
        ax.legend(loc="lower right")
    ax.set_xlabel("mean task duration of the runs that reached the goal [s]")
    ax.set_ylabel("success rate [%] (95 % Wilson interval)")
    ax.set_title(title or "sweep: SR vs mean task duration per configuration", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------------------- the command
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sweep", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", action="append", required=True,
                        help="scenario YAML or config/scenarios NAME (repeat for several)")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=V1,V2",
                        help="a dotted planner-config key and its values (repeat: the grid is the product)")
    parser.add_argument("--planner", default="dra_mppi", help="registered planner (default dra_mppi)")
    parser.add_argument("--planner-config", default=None, help="base planner YAML (default config/planner.yaml)")
    parser.add_argument("--runs", type=int, default=20, help="runs per configuration and scenario (default 20)")
    parser.add_argument("--seed", type=int, default=1000, help="base seed: run i uses seed + i (default 1000)")
    parser.add_argument("--out", required=True, help="output folder (bags, sweep.csv, scores.csv, pareto.png)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    add_disk_space_argument(parser)
    add_backend_arguments(parser)
    return parser


def scenario_file(name: str) -> str:
    from dra_mppi_ros.configuration import config_path

    if os.path.isfile(name):
        return name
    for candidate in (name, os.path.join("scenarios", name), os.path.join("scenarios", name + ".yaml")):
        try:
            return config_path(candidate)
        except FileNotFoundError:
            continue
    raise ConfigError("--scenario %s: no such file (nor config/scenarios/%s.yaml)" % (name, name))


def run_sweep(args: argparse.Namespace) -> int:
    from dra_mppi_ros.evaluation.config import load_scoring_config
    from dra_mppi_ros.experiments.runner import (
        Interrupted,
        OutcomeLog,
        bag_name,
        outcome_log_name,
        run_tasks,
        task_configs,
    )
    from dra_mppi_ros.experiments.scoring import score_bags_on
    from dra_mppi_ros.planning import planner_names
    from dra_mppi_ros.simulation.checks import load_scenario
    from dra_mppi_ros.task import planner_config_for

    if args.runs < 1 or args.jobs < 1 or args.seed < 0:
        raise ConfigError("--runs and --jobs must be >= 1, --seed >= 0")
    if args.planner not in planner_names():
        raise ConfigError("--planner: %r is not one of %s" % (args.planner, ", ".join(planner_names())))
    scenarios = [load_scenario(scenario_file(s)) for s in args.scenario]
    names = [s.name for s in scenarios]
    if len(set(names)) != len(names):
        raise ConfigError("--scenario: a scenario is given twice")
    configs = grid([parse_param(p) for p in args.param])
    base = task_configs(args.planner_config)
    planner_configs = {}
    for values in configs:  # validate every configuration on every scenario before anything runs
        config = with_values(base["planner_config"], values)
        for scenario in scenarios:
            try:
                planner_config_for(scenario, config, args.planner)
            except ConfigError as exc:
                raise ConfigError("--param %s: %s" % (config_slug(values), exc)) from None
        planner_configs[config_slug(values)] = config
    backend = backend_from_args(args, args.jobs)
    check_output_dir(args.out, "--out")
    os.makedirs(args.out, exist_ok=True)
    tasks, bags = [], []
    for values in configs:
        slug = config_slug(values)
        for scenario in scenarios:
            folder = os.path.join(args.out, slug, scenario.name)
            os.makedirs(folder, exist_ok=True)
            for i in range(args.runs):
                bag = os.path.join(folder, bag_name(scenario.name, args.planner, i))
                bags.append((slug, scenario.name, bag))
                if os.path.isfile(bag):
                    continue  # done by an earlier, interrupted sweep
                tasks.append(dict(base, planner_config=planner_configs[slug], scenario=scenario.data,
                                  planner=args.planner, estimator=None, seed=args.seed + i, index=i,
                                  bag_path=os.path.abspath(bag) if args.shared_out else bag))
    log = OutcomeLog(lambda o: os.path.join(os.path.dirname(o["bag_path"]),
                                            outcome_log_name(o["scenario"], o["planner"])),
                     os.path.join(args.out, "failures.log"), os.path.join(args.out, "*", "*", "*_outcomes.jsonl"))
    if not args.ignore_disk_space:
        check_bag_space(args.out, len(tasks))
    owned = backend if backend is not None else LocalBackend(args.jobs)
    print("sweep: %d configurations x %d scenarios x %d runs = %d runs (%d to run), %d jobs"
          % (len(configs), len(scenarios), args.runs, len(bags), len(tasks), args.jobs), file=sys.stderr)
    try:
        owned.start()
        try:
            run_tasks(tasks, args.jobs, progress=not args.quiet, desc="sweep runs", log=log, backend=owned)
        except Interrupted as exc:
            print("sweep: %s" % exc.message(log.where), file=sys.stderr)
            return 130
        paths = [b for _, _, b in bags if os.path.isfile(b)]
        scores = score_bags_on(owned, paths, load_scoring_config(), jobs=args.jobs, progress=not args.quiet)
    finally:
        owned.close()
    by_path = {os.path.abspath(s.file): s for s in scores}
    rows_by: Dict[Tuple[str, str], List[Dict[str, Any]]] = {}
    score_rows = []
    for slug, scenario, bag in bags:
        score = by_path.get(os.path.abspath(bag))
        row = dict(config=slug, scenario=scenario, file=bag, outcome="missing", reached_goal=False,
                   task_duration=math.nan, seed=-1)
        if score is not None:
            row.update(outcome=score.outcome, reached_goal=bool(score.reached_goal),
                       task_duration=float(score.task_duration), seed=score.seed,
                       min_clearance=float(score.min_clearance), collision_count=score.collision_count)
        score_rows.append(row)
        rows_by.setdefault((slug, scenario), []).append(row)
    table = sweep_table(configs, names, rows_by)
    write_csv(os.path.join(args.out, "scores.csv"), score_rows)
    write_csv(os.path.join(args.out, "sweep.csv"), table)
    overall = [r for r in table if r["scenario"] == "all"]
    pareto_plot(os.path.join(args.out, "pareto.png"), overall,
                "%s on %s, %d runs each, seeds %d-%d" % (args.planner, ", ".join(names), args.runs, args.seed,
                                                         args.seed + args.runs - 1))
    for row in sorted(overall, key=lambda r: (-r["sr"], r["duration_mean"])):
        paired = ""
        if row["paired_runs"] != "":
            paired = ("  vs %s, %d paired runs: successes +%d / -%d (McNemar p %.2g), collisions +%d / -%d (p %.2g), "
                      "duration %+.2f s" % (overall[0]["config"], row["paired_runs"], row["success_only_here"],
                                            row["success_only_first"], row["success_paired_p"],
                                            row["collision_only_here"], row["collision_only_first"],
                                            row["collision_paired_p"], row["duration_paired_delta"]))
        print("%s%-60s SR %5.1f %% [%4.1f, %5.1f]  coll %3d  timeout %3d  duration %.2f s (median %.2f)%s"
              % ("*" if row["pareto"] else " ", row["config"], 100 * row["sr"], 100 * row["sr_low"],
                 100 * row["sr_high"], row["collisions"], row["timeouts"], row["duration_mean"],
                 row["duration_median"], paired))
    print("sweep: %s, %s, %s" % tuple(os.path.join(args.out, f) for f in ("sweep.csv", "scores.csv", "pareto.png")))
    missing = sum(1 for r in score_rows if r["outcome"] in ("missing", "error"))
    return 1 if missing else 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run_sweep(args)
    except (BackendError, ConfigError, FileNotFoundError, OutputPathError) as exc:
        print("sweep: error: %s" % exc, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        from dra_mppi_ros.experiments.runner import INTERRUPTED_STATUS

        print("sweep: interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS
