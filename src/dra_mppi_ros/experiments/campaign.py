"""``run_paper_experiments`` (``make experiments``): one campaign, one report: the paper's comparison (Tables I
and II), the stress suite and open space, with the statistics, the forecast calibration and the targets.

The campaign has two parts and the free runs (:class:`Part`, :func:`campaign_parts`): the paper's part
(``scenarios`` x ``planners`` x ``runs``), the stress part (``stress_scenarios`` x ``stress_planners`` x
``stress_runs``) and, with ``free_runs``, one DRA-MPPI run of each of their scenarios without pedestrians
(:meth:`dra_mppi_ros.task.Scenario.without_pedestrians`, named ``<scenario>_free``): the references of the
duration targets (:mod:`dra_mppi_ros.evaluation.targets`). ``--runs`` and ``--planners`` set both parts,
``--scenarios`` replaces both lists (a scenario of ``stress_scenarios`` stays in the stress part),
``--no-stress`` / ``--stress-only`` drop a part, ``--quick`` is 20 runs per cell of both.

1. Runs every run through the runner (:func:`dra_mppi_ros.experiments.runner.run_task`, one bag per run), all
   parts in one pool of ``jobs`` processes, interleaved by run index so that a partial set covers every cell
   evenly. It prints a time estimate first (``seconds_per_run`` by planner, ``seconds_per_score``) and shows a
   progress bar. ``--backend ray`` (``--address``, ``--shared-out``)
   runs them, and the scoring of step 2, as Ray tasks (:mod:`dra_mppi_ros.experiments.backends`). Each outcome
   is appended to ``OUT/<scenario>/outcomes.jsonl`` as its run finishes
   (:class:`~dra_mppi_ros.experiments.runner.OutcomeLog`); Ctrl-C stops with ``interrupted: N of M runs
   finished, ...`` (exit status 130). ``--skip-existing`` resumes: every bag already there is scored first, a
   bag the scorer accepts is reused (its score is the one reported), any other (truncated, unfinished, a time
   reset, ...) is renamed ``*.bag.rejected`` and its run is run again.
2. Scores every bag (:mod:`dra_mppi_ros.evaluation.scoring`) and writes the report (``RESULTS.md``): the
   tables in the paper's layout for the paper's part, box plots and CSV tables (``docs/results/``), the
   paper's figures for comparison, checks of the expected shape; the details, statistics and calibration
   tables of both parts; the free runs; the targets (PASS / MISS / NO DATA per scenario); runner-vs-scorer
   agreement, and the commit, machine, date and wall time.

``--score-only`` skips step 1 (re-score existing bags). Parameters: ``config/experiments.yaml``.
Output paths (``out``, ``results``, ``plots``) are checked before anything runs. Exit status: 0 when every run
finished and every bag was scored, 1 otherwise, 2 for bad arguments or an output path that cannot be
written, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

from dra_mppi_ros.configuration import ConfigError, Field, Schema, config_path, load_validated
from dra_mppi_ros.evaluation.aggregate import GroupSummary, summarize
from dra_mppi_ros.evaluation.config import load_scoring_config
from dra_mppi_ros.evaluation.metrics import RunScore
from dra_mppi_ros.evaluation.paper_reference import PAPER_TABLES, paper_cells
from dra_mppi_ros.evaluation.plots import box_plots
from dra_mppi_ros.evaluation.provenance import git_commit, machine_description
from dra_mppi_ros.evaluation.scoring import score_bag
from dra_mppi_ros.evaluation.tables import (
    FREE_RUN_COLUMNS,
    MODEL_TITLES,
    PAPER_COLUMNS,
    free_run_rows,
    markdown_report,
    markdown_table,
    method_label,
    paper_rows,
    runs_csv,
    summary_csv,
)
from dra_mppi_ros.evaluation.targets import TARGET_PLANNER, target_rows, targets_markdown, targets_note
from dra_mppi_ros.experiments.backends import BackendError, add_backend_arguments, backend_from_args
from dra_mppi_ros.experiments.runner import (
    INTERRUPTED_STATUS,
    Interrupted,
    OutcomeLog,
    read_outcome_log,
    run_tasks,
    task_configs,
)
from dra_mppi_ros.experiments.scoring import score_bags_on
from dra_mppi_ros.output_paths import (
    MEGABYTES_PER_BAG,
    OutputPathError,
    add_disk_space_argument,
    check_bag_space,
    check_output_dir,
    check_output_file,
)
from dra_mppi_ros.simulation.checks import load_scenario
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.task.scenario import FREE_RUN_SUFFIX

#: The stress suite and the open-space scenarios (the stress part's default scenarios).
STRESS_SCENARIOS = [
    "scenarios/stress_headon_12.yaml",           # 12 pedestrians, all oncoming
    "scenarios/stress_dense_16.yaml",
    "scenarios/stress_dense_20.yaml",
    "scenarios/stress_fast_12.yaml",             # 1.6 m/s mean preferred speed
    "scenarios/stress_oblivious_12.yaml",        # simulator.robot_force_factor 0: pedestrians ignore the robot
    "scenarios/stress_narrow_8.yaml",            # 4 m corridor
    "scenarios/stress_multimodal_12.yaml",       # Markov-chain walkers, mixture predictions
    "scenarios/open_circle_crossing_5.yaml",     # open space, CrowdNav circle crossing
    "scenarios/open_circle_crossing_15.yaml",
    "scenarios/open_parallel_traffic_10.yaml",   # open space, parallel traffic
]

EXPERIMENTS_SCHEMA = Schema(
    {
        "runs": Field("int", 100, "the paper's part: runs per scenario x planner (paper: 100)", minimum=1),
        "seed": Field("int", 20000, "base seed of both parts, run i uses seed + i; null: each scenario's seed. 20000: "
                      "seeds no tuning or validation run of this project used (the first wave tuned on 0-99, the "
                      "sweeps on 1000+ and 30000+, their checks used 5000+ and 40000+; docs/results/sweep.md)",
                      minimum=0, nullable=True),
        "jobs": Field("int", 2, "parallel run processes (0: one per CPU)", minimum=0),
        "planners": Field("list", ["dra_mppi", "vanilla_mppi", "sh_mpc", "frenet"],
                          "the paper's part: registered planners (default: the paper's four, Tables I and II)",
                          item="str"),
        "scenarios": Field("list", [
            "scenarios/corridor_4_unimodal.yaml", "scenarios/corridor_8_unimodal.yaml",
            "scenarios/corridor_12_unimodal.yaml", "scenarios/corridor_8_multimodal.yaml",
        ], "the paper's part: scenario YAML files (relative to the working directory or config/); Table I: 4, 8, "
           "12 pedestrians uni-modal; Table II: 8 pedestrians multi-modal", item="str"),
        "stress_runs": Field("int", 100, "the stress part: runs per scenario x planner (the targets' 100)", minimum=1),
        "stress_planners": Field("list", ["dra_mppi", "vanilla_mppi"],
                                 "the stress part: planners (the targets are DRA-MPPI's, their Fisher test is against "
                                 "Vanilla MPPI; sh_mpc and frenet take ~2x longer per run)", item="str"),
        "stress_scenarios": Field("list", list(STRESS_SCENARIOS),
                                  "the stress part: the stress suite (stress_*: head-on, dense, fast, oblivious, "
                                  "narrow, multi-modal) and open space (open_*: the no-freezing targets)", item="str"),
        "free_runs": Field("bool", True, "one DRA-MPPI run per scenario without pedestrians (<scenario>_free), the "
                           "reference of the duration targets (only when a part runs dra_mppi)"),
        "planner_config": Field("str", None, "planner YAML; null: config/planner.yaml", nullable=True),
        "out": Field("str", "results/bags",
                     "bag folder: OUT/<scenario>/<scenario>_<planner>_<i>.bag (not committed)"),
        "results": Field("str", "RESULTS.md", "the report (tables, targets, figures, commit, machine, date)"),
        "plots": Field("str", "docs/results", "box plots and CSV tables referenced from the report (committed)"),
        "seconds_per_run": Field("dict", {"dra_mppi": 1.6, "vanilla_mppi": 1.3, "sh_mpc": 3.7, "frenet": 2.2},
                                 "one run's wall time in one of 2 processes by planner (s), for the first estimate "
                                 "(measured here: the means of the outcomes' wall_time over the full campaign of "
                                 "d4a4ed4, K = 1000); a planner not listed: the largest"),
        "seconds_per_score": Field("float", 0.16, "one bag's scoring time in one process (s), for the estimate "
                                   "(measured here: 3614 bags in 4 min 43 s, 2 processes)", minimum=0.0),
        "megabytes_per_bag": Field("float", MEGABYTES_PER_BAG, "one bag's size on disk (MB), for the free-space "
                                   "check before the runs (measured here: 3614 bags of the full campaign, 15.3 GB, "
                                   "4.2 MB each on average)", minimum=0.0),
        "clear_margin": Field("float", 10.0, "'clearly higher' success rate in the report's checks: at least this many "
                              "points", minimum=0.0),
    }
)


def load_experiments_config(path: Optional[str] = None) -> Dict[str, Any]:
    """``path``, else ``config/experiments.yaml``, validated; defaults when neither exists."""
    if path is None:
        try:
            path = config_path("experiments.yaml")
        except FileNotFoundError:
            return EXPERIMENTS_SCHEMA.defaults()
    return load_validated(path, EXPERIMENTS_SCHEMA)


def resolve_config_file(name: str) -> str:
    """``name`` as given when it exists, else ``config/<name>``, else ``config/scenarios/<name>[.yaml]``."""
    candidates = [name, name + ".yaml"]
    for candidate in candidates:
        if os.path.isfile(candidate):
            return candidate
    for candidate in candidates + [os.path.join("scenarios", c) for c in candidates]:
        try:
            return config_path(candidate)
        except FileNotFoundError:
            continue
    raise FileNotFoundError("scenario %r: no such file, nor in config/ or config/scenarios/" % name)


def bag_is_complete(path: str, scoring_config: Optional[Dict[str, Any]] = None) -> bool:
    """True when ``path`` is a bag the scorer scores (no error row): what ``--skip-existing`` reuses."""
    if not os.path.isfile(path):
        return False
    return not score_bag(path, scoring_config or load_scoring_config()).failed


def check_existing(paths: Sequence[str], scoring_config: Dict[str, Any], jobs: int = 1,
                   progress: bool = False, backend=None) -> Dict[str, RunScore]:
    """The scorer's row for each of ``paths`` that is a file, by path (the resume check), scored on ``backend``
    (None: the local pool of ``jobs`` processes)."""
    existing = [p for p in paths if os.path.isfile(p)]
    return dict(zip(existing, score_bags_on(backend, existing, scoring_config, jobs=jobs, progress=progress)))


def bag_path(out: str, scenario: str, planner: str, index: int) -> str:
    from dra_mppi_ros.experiments.runner import bag_name

    return os.path.join(out, scenario, bag_name(scenario, planner, index))


#: Suffix a resume gives a bag the scorer rejects before its run is repeated.
REJECTED_SUFFIX = ".rejected"


@dataclass(frozen=True)
class Part:
    """One part of the campaign: every planner of ``planners`` on every scenario of ``scenarios`` (``(file,
    Scenario)``), ``runs`` runs each. ``name``: ``paper``, ``stress`` or ``free`` (the free runs)."""

    name: str
    scenarios: Sequence[Tuple[str, Scenario]]
    planners: Sequence[str]
    runs: int

    @property
    def cells(self) -> int:
        return len(self.scenarios) * len(self.planners)


def free_part(parts: Sequence[Part]) -> Optional[Part]:
    """The free runs of ``parts``: one DRA-MPPI run (the targets' planner) without pedestrians of every scenario
    of a part that runs DRA-MPPI (None when there is none)."""
    scenarios = [(path, load_scenario(scenario.without_pedestrians()))
                 for part in parts if TARGET_PLANNER in part.planners for path, scenario in part.scenarios]
    return Part("free", scenarios, [TARGET_PLANNER], 1) if scenarios else None


def campaign_parts(config: Dict[str, Any], paper: Sequence[Tuple[str, Scenario]],
                   stress: Sequence[Tuple[str, Scenario]]) -> List[Part]:
    """The free runs (when ``free_runs``), the paper's part and the stress part of a validated ``config``, those
    with scenarios and planners, in that order."""
    parts = [Part("paper", list(paper), list(config["planners"]), config["runs"]),
             Part("stress", list(stress), list(config["stress_planners"]), config["stress_runs"])]
    parts = [p for p in parts if p.cells]
    free = free_part(parts) if config["free_runs"] else None
    return ([free] if free is not None else []) + parts


def campaign_tasks(parts: Sequence[Part], out: str, seed: Optional[int], planner_config: str) -> List[Dict[str, Any]]:
    """Every run of the campaign as a :func:`dra_mppi_ros.experiments.runner.run_task` dict, ordered by run
    index, then part (in ``parts`` order), scenario and planner, so that a stopped campaign covers every cell
    evenly. Every configuration travels with the task as data."""
    tasks = []
    configs = task_configs(planner_config)
    for index in range(max((p.runs for p in parts), default=0)):
        for part in parts:
            if index >= part.runs:
                continue
            for _, scenario in part.scenarios:
                name = scenario.name
                base = scenario.seed if seed is None else seed
                for planner in part.planners:
                    tasks.append(dict(scenario=scenario.data, planner=planner, estimator=None, seed=base + index,
                                      index=index, bag_path=bag_path(out, name, planner, index), **configs))
    return tasks


def plan_tasks(
    parts: Sequence[Part],
    out: str,
    seed: Optional[int],
    planner_config: str,
    skip_existing: bool,
    existing: Optional[Dict[str, RunScore]] = None,
) -> Tuple[List[Dict[str, Any]], List[str], int]:
    """(tasks to run, every expected bag path, number skipped). Tasks are ordered as :func:`campaign_tasks`;
    their fields are those of :func:`dra_mppi_ros.experiments.runner.run_task`.

    With ``skip_existing`` a run is skipped when its bag scores: ``existing`` holds the scorer's rows of the
    bags there (:func:`check_existing`; computed here in this process when None). A bag the scorer rejects is
    renamed ``*.bag.rejected`` (kept for inspection) and its run planned again."""
    planned = campaign_tasks(parts, out, seed, planner_config)
    expected = [task["bag_path"] for task in planned]
    if skip_existing and existing is None:
        existing = check_existing(expected, load_scoring_config())
    tasks, skipped = [], 0
    for task in planned:
        path = task["bag_path"]
        if skip_existing and path in existing:
            if not existing[path].failed:
                skipped += 1
                continue
            if os.path.isfile(path):
                os.replace(path, path + REJECTED_SUFFIX)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tasks.append(task)
    return tasks, expected, skipped


def planner_seconds(config: Dict[str, Any], planner: str) -> float:
    """``seconds_per_run`` of ``planner``; a planner not listed: the largest listed (0 when none is)."""
    table = config["seconds_per_run"]
    return float(table[planner]) if planner in table else max((float(v) for v in table.values()), default=0.0)


def estimate_seconds(config: Dict[str, Any], tasks: Sequence[Dict[str, Any]], bags_to_score: int,
                     jobs: int) -> Tuple[float, float]:
    """(runs, scoring) wall time estimates (s) of ``tasks`` and ``bags_to_score`` in ``jobs`` processes."""
    runs = sum(planner_seconds(config, t["planner"]) for t in tasks) / max(1, min(jobs, len(tasks) or 1))
    scoring = bags_to_score * config["seconds_per_score"] / max(1, min(jobs, bags_to_score or 1))
    return runs, scoring


def parts_text(parts: Sequence[Part]) -> str:
    """``4 scenarios x 4 planners x 100`` per part; named (``paper: ...``) when there are several parts."""
    texts = []
    for part in parts:
        if part.name == "free":
            texts.append("%d free runs" % len(part.scenarios))
            continue
        text = "%d scenarios x %d planners x %d" % (len(part.scenarios), len(part.planners), part.runs)
        texts.append(text if len(parts) == 1 else "%s: %s" % (part.name, text))
    return " + ".join(texts)


def format_duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 90:
        return "%.0f s" % seconds
    if seconds < 5400:
        return "%.0f min" % (seconds / 60.0)
    return "%.1f h" % (seconds / 3600.0)


OUTCOME_LOG = "outcomes.jsonl"


def outcome_log(out: str) -> OutcomeLog:
    """Outcomes go to ``OUT/<scenario>/outcomes.jsonl`` (one line per planner and run once compacted), failures
    with their tracebacks to ``OUT/failures.log``, as each run finishes."""
    return OutcomeLog(lambda outcome: os.path.join(out, outcome["scenario"], OUTCOME_LOG),
                      os.path.join(out, "failures.log"), os.path.join(out, "*", OUTCOME_LOG))


def read_outcomes(path: str) -> List[Dict[str, Any]]:
    return read_outcome_log(path)


# ---- report ----------------------------------------------------------------------------------------------

def paper_comparison(summaries: Sequence[GroupSummary]) -> str:
    """Our rows next to the paper's, per model, in the tables' columns."""
    blocks = []
    for model in ("unimodal", "multimodal"):
        rows, previous = [], None
        for s in (s for s in summaries if s.model == model):
            ours = paper_rows([s])[0]
            rows.append([str(s.pedestrians) if s.pedestrians != previous else "",
                         method_label(s.planner) + " (this run)"] + ours[2:])
            previous = s.pedestrians
            reference = PAPER_TABLES.get((model, s.pedestrians, s.planner))
            if reference is not None:
                rows.append(["", method_label(s.planner) + " (paper)"] + list(paper_cells(reference)))
        if rows:
            blocks.append("**%s**\n\n%s" % (MODEL_TITLES.get(model, model), markdown_table(PAPER_COLUMNS, rows)))
    return "\n\n".join(blocks)


def shape_checks(summaries: Sequence[GroupSummary], margin: float) -> List[str]:
    """The expected shape of the comparison (the paper's findings), one line per check with its measured values."""
    lines = []
    dra = [s for s in summaries if s.planner == "dra_mppi"]
    if dra:
        for s in dra:
            ok_sr = s.success_rate >= 98.0
            ok_cp = not math.isnan(s.max_cp.mean) and s.max_cp.mean <= 0.05
            lines.append("- %s, %d pedestrians: DRA-MPPI SR %.0f %% (expected >= 98 %%) %s; mean max CP %.3f "
                         "(expected <= 0.05) %s" % (s.model, s.pedestrians, s.success_rate,
                                                    "PASS" if ok_sr else "MISS", s.max_cp.mean,
                                                    "PASS" if ok_cp else "MISS"))
    for s in dra:
        if s.model != "unimodal" or s.pedestrians not in (8, 12):
            continue
        vanilla = [v for v in summaries if v.planner == "vanilla_mppi" and v.model == s.model
                   and v.pedestrians == s.pedestrians]
        if vanilla:
            gap = s.success_rate - vanilla[0].success_rate
            lines.append("- %s, %d pedestrians: DRA-MPPI SR %.0f %% vs Vanilla MPPI %.0f %%: %+.0f points "
                         "(expected clearly higher, >= %g) %s" % (s.model, s.pedestrians, s.success_rate,
                                                                   vanilla[0].success_rate, gap, margin,
                                                                   "PASS" if gap >= margin else "MISS"))
    return lines


def runner_agreement(scores: Sequence[RunScore], out: str) -> Tuple[int, List[str]]:
    """Compare the scorer's outcome with the runner's own (``outcomes.jsonl``): (runs compared, mismatches)."""
    runner: Dict[str, Dict[str, Any]] = {}
    for scenario in {s.scenario for s in scores if not s.failed}:
        for row in read_outcomes(os.path.join(out, scenario, OUTCOME_LOG)):
            runner[os.path.abspath(row.get("bag_path", ""))] = row
    compared, mismatches = 0, []
    for s in scores:
        row = runner.get(os.path.abspath(s.file))
        if s.failed or row is None:
            continue
        compared += 1
        problems = []
        if row["outcome"] != s.outcome:
            problems.append("outcome %s vs %s" % (row["outcome"], s.outcome))
        if row.get("goal_time") is not None and s.reached_goal and abs(row["goal_time"] - s.task_duration) > 1e-6:
            problems.append("goal time %.3f vs %.3f s" % (row["goal_time"], s.task_duration))
        if row.get("first_collision_id") is not None and row["first_collision_id"] != s.collision_pedestrian:
            problems.append("first collision with %s vs %s" % (row["first_collision_id"], s.collision_pedestrian))
        if problems:
            mismatches.append("- %s: runner vs scorer: %s" % (s.file, "; ".join(problems)))
    return compared, mismatches


#: Hand-written analysis kept beside the plots; regenerating the report keeps it (see write_report).
ANALYSIS_FILE = "analysis.md"


def analysis_section(plots_dir: str) -> str:
    """``## Analysis`` from ``<plots_dir>/analysis.md`` (written by a person, survives regeneration), or ""."""
    path = os.path.join(plots_dir, ANALYSIS_FILE)
    if not os.path.isfile(path):
        return ""
    with open(path) as stream:
        text = stream.read().strip()
    return "## Analysis\n\n%s\n" % text if text else ""


def report_groups(summaries: Sequence[GroupSummary], settings: Dict[str, Any]) -> Dict[str, Any]:
    """Split ``summaries`` by part (``settings["parts"]``: ``[{name, scenarios, planners, runs}]``; without it
    every group is the paper's): ``paper`` and ``stress`` groups (stress in its scenarios' order), ``free``
    (scenario name -> its free run's group), ``scenarios`` (``(name, in the stress part)`` in campaign order)."""
    parts = settings.get("parts") or []
    stress_names = [n for p in parts if p["name"] == "stress" for n in p["scenarios"]]
    paper_names = [n for p in parts if p["name"] == "paper" for n in p["scenarios"]]
    free_names = {n + FREE_RUN_SUFFIX: n for n in paper_names + stress_names}
    crowd = [s for s in summaries if s.scenario not in free_names]
    paper = [s for s in crowd if s.scenario not in stress_names]  # not in the stress part: the paper's
    stress = [s for name in stress_names for s in crowd if s.scenario == name]
    free = {free_names[s.scenario]: s for s in summaries if s.scenario in free_names}
    if not parts:
        paper_names = list(dict.fromkeys(s.scenario for s in paper))
    return dict(paper=paper, stress=stress, free=free,
                scenarios=[(n, False) for n in paper_names] + [(n, True) for n in stress_names],
                free_expected=[n for p in parts if p["name"] == "free" for n in p["scenarios"]])


def runs_line(settings: Dict[str, Any]) -> str:
    """The report header's runs: each part's cells and runs, the free runs, seeds, processes, executed / reused."""
    parts = settings.get("parts") or [dict(name="paper", scenarios=[], planners=[], runs=settings["runs"])]
    parts = sorted(parts, key=lambda part: part["name"] == "free")  # the paper's, the stress part, the free runs
    texts = []
    for part in parts:
        if part["name"] == "free":
            texts.append("%d free runs (%s, no pedestrians)" % (len(part["scenarios"]), method_label(TARGET_PLANNER)))
        elif part["scenarios"]:
            texts.append("%s part %d per scenario x planner (%d scenarios x %d planners: %s)"
                         % ("the paper's" if part["name"] == "paper" else "the stress", part["runs"],
                            len(part["scenarios"]), len(part["planners"]),
                            ", ".join(method_label(p) for p in part["planners"])))
        else:
            texts.append("%d per scenario x planner" % part["runs"])
    return ("- Runs: %s; base seed %s (run i uses seed + i), %d processes; %d runs executed now, %d reused "
            "(`--skip-existing`)" % ("; ".join(texts), settings["seed"], settings["jobs"], settings["executed"],
                                     settings["skipped"]))


def free_runs_section(groups: Dict[str, Any]) -> str:
    names = list(dict.fromkeys(groups["free_expected"] + list(groups["free"])))
    if not names:
        return ("No free runs in this campaign (`free_runs: false`, or no part runs %s): the duration targets have "
                "no reference." % method_label(TARGET_PLANNER))
    return ("Each scenario without pedestrians (`<scenario>%s`, one %s run, scored like the others, in no other "
            "table): the reference of the duration targets.\n\n%s" % (
                FREE_RUN_SUFFIX, method_label(TARGET_PLANNER),
                markdown_table(FREE_RUN_COLUMNS, free_run_rows([(n, groups["free"].get(n)) for n in names]))))


def free_durations(groups: Dict[str, Any]) -> Dict[str, float]:
    return {name: s.task_duration.mean for name, s in groups["free"].items()}


def write_report(
    path: str,
    plots_dir: str,
    scores: Sequence[RunScore],
    summaries: Sequence[GroupSummary],
    scoring_config: Dict[str, Any],
    settings: Dict[str, Any],
) -> List[str]:
    """Write the markdown report to ``path``, plots and CSV tables under ``plots_dir``; returns files written.

    Tables I/II, their figures, the comparison with the paper and the expected shape cover the paper's part;
    the details, statistics and calibration tables cover both parts; the free runs have their own table and
    give the Targets section its duration references (:func:`report_groups`)."""
    os.makedirs(plots_dir, exist_ok=True)
    report_dir = os.path.dirname(os.path.abspath(path))
    groups = report_groups(summaries, settings)
    paper, stress = groups["paper"], groups["stress"]
    written = box_plots(paper, plots_dir, float(scoring_config["cp_threshold"]))
    for name, text in (("summary.csv", summary_csv(summaries)), ("runs.csv", runs_csv(scores))):
        csv_path = os.path.join(plots_dir, name)
        with open(csv_path, "w") as stream:
            stream.write(text)
        written.append(csv_path)
    errors = [s for s in scores if s.failed]
    compared, mismatches = runner_agreement(scores, settings["out"])
    relative = [os.path.relpath(p, report_dir) for p in written]
    figures = "\n\n".join("![%s](%s)" % (os.path.splitext(os.path.basename(p))[0].replace("_", " "), p)
                          for p in relative if p.endswith(".png"))
    wall = "- Wall time: runs %s, scoring %s" % (format_duration(settings["run_seconds"]),
                                                format_duration(settings["score_seconds"]))
    if "total_seconds" in settings:
        wall += "; %s in all%s" % (format_duration(settings["total_seconds"]),
                                   " (this invocation: the runs reused were timed by an earlier one)"
                                   if settings["skipped"] else "")
    lines = [
        "# Results: the paper's comparison to baselines (Tables I and II)%s"
        % (", the stress suite and open space" if stress else ""),
        "",
        "Generated by `scripts/run_paper_experiments` (`make experiments`); every number below is measured "
        "from the recorded bags by the offline scorer (`scripts/score_bags`).",
        "",
        "- Date: %s" % settings["date"],
        "- Commit: %s" % settings["commit"],
        "- Machine: %s" % settings["machine"],
        runs_line(settings),
        wall,
        "- Command: `%s`" % settings["command"],
        "- Tables as CSV: %s" % ", ".join("[%s](%s)" % (os.path.basename(p), p) for p in relative
                                          if p.endswith(".csv")),
        "",
        markdown_report(paper + stress, errors, float(scoring_config["personal_space"]), table_summaries=paper,
                        scenario_column=True).rstrip(),
        "",
        "## Free runs",
        "",
        free_runs_section(groups),
        "",
        "## Targets",
        "",
        targets_note(),
        "",
        targets_markdown(target_rows(groups["scenarios"], paper + stress, free_durations(groups))),
        "",
        "## Figures",
        "",
        figures or "No figures (no scored runs).",
        "",
        "## Compared with the paper",
        "",
        "The paper's runtimes are on an RTX 2080 GPU; its Vanilla MPPI CP is not reported. Here the CP of "
        "every planner is computed a posteriori from its bags with the same definition.",
        "",
        paper_comparison(paper) or "No rows.",
        "",
        "## Expected shape",
        "",
        "\n".join(shape_checks(paper, float(settings["clear_margin"]))) or "No DRA-MPPI runs.",
        "",
        analysis_section(plots_dir),
        "## Runner and scorer agree",
        "",
        "%d runs compared (outcome, goal time, first collided pedestrian): %s" % (
            compared, "all agree." if not mismatches else "%d disagree:\n\n%s" % (len(mismatches),
                                                                               "\n".join(mismatches))),
        "",
        "## Definitions",
        "",
        "- Task duration: first `/odom` stamp to the first sample at the end of the corridor "
        "(`Scenario.goal_reached`), over the runs that reached it (with or without collision).",
        "- Velocity: path length / task duration, same runs.",
        "- CP: per run, the maximum over control steps of the exact joint collision probability of the robot's "
        "actual position one prediction step later against the forecast published at that step; mean (std) "
        "over all runs.",
        "- SR: runs that reached the goal within the timeout without any collision (centre distance below "
        "r_robot + r_ped at a simulator step), in %.",
        "- Runtime: `PlannerStatus.compute_time`, pooled over all planner steps of all runs; the statistics "
        "table gives its p50 / p99 / max (closed-loop latency).",
        "- SR interval: 95 % Wilson score interval; Fisher p: two-sided Fisher exact test of a planner's SR "
        "against the first planner of the same scenario (`dra_mppi_ros.evaluation.statistics`).",
        "- Task duration median: of the runs that reached the goal, beside their mean (std).",
        "- Colliding steps / expected: control steps at which the robot's actual next position overlapped a "
        "pedestrian, and the sum over all control steps of the a-posteriori CP (what the forecasts expected).",
        "- Coverage: fraction of the ground-truth positions inside the forecasts' 50 / 90 / 95 % highest-density "
        "regions at horizon steps 1, 5, 10, 20, forecast agents matched to pedestrians at the forecast's stamp "
        "(`dra_mppi_ros.evaluation.calibration`).",
        "- Free run: the scenario with `pedestrians.count` 0 (`<scenario>%s`, same seed rule), one %s run; its "
        "task duration is the reference of the targets' duration ratios." % (FREE_RUN_SUFFIX,
                                                                             method_label(TARGET_PLANNER)),
        "- Targets: thresholds in `dra_mppi_ros.evaluation.targets` (one table); NO DATA where an input is "
        "missing (no runs, no free run, no forecast pairs, no Vanilla MPPI cell).",
        "- Details: see `dra_mppi_ros.evaluation.metrics` and `dra_mppi_ros.evaluation.aggregate`.",
        "",
    ]
    with open(path, "w") as stream:
        stream.write("\n".join(lines))
    return [path] + written


# ---- command line ------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="run_paper_experiments",
        description="Run one campaign of two parts and its free runs: the paper's comparison (100 runs each of "
                    "4/8/12 pedestrians uni-modal and 8 multi-modal, the four planners dra_mppi, vanilla_mppi, "
                    "sh_mpc, frenet), the stress suite and open space (10 scenarios, 100 runs each of dra_mppi and "
                    "vanilla_mppi) and one DRA-MPPI run without pedestrians per scenario (seeds 20000 + i); score "
                    "the bags and write RESULTS.md with the paper's tables, the statistics, calibration and the "
                    "targets (default config/experiments.yaml; resumable with --skip-existing).",
    )
    parser.add_argument("--config", help="experiments YAML (default config/experiments.yaml)")
    parser.add_argument("--runs", type=int, help="runs per scenario x planner of both parts (default: config, "
                                                 "runs and stress_runs, 100)")
    parser.add_argument("--quick", action="store_true",
                        help="development mode: %d runs per cell of both parts (unless --runs), bags and report in "
                             "build/quick/CONFIG/ (unless --results / --plots / --out), so the committed report "
                             "stays the full one"
                             % QUICK_RUNS)
    parser.add_argument("--jobs", type=int, help="parallel processes (default: config, 2; 0: one per CPU)")
    parser.add_argument("--out", help="bag folder (default: config, results/bags)")
    parser.add_argument("--results", help="report file (default: config, RESULTS.md)")
    parser.add_argument("--plots", help="folder for plots and CSV tables (default: config, docs/results)")
    parser.add_argument("--seed", type=int, help="base seed (default: config; null: each scenario's seed)")
    parser.add_argument("--planners", help="comma-separated planners of both parts (default: config, planners and "
                                           "stress_planners)")
    parser.add_argument("--scenarios", help="comma-separated scenario names or files, instead of both parts' "
                                            "lists: one of the config's stress_scenarios (same file name) goes to "
                                            "the stress part, any other to the paper's (default: config)")
    parts = parser.add_mutually_exclusive_group()
    parts.add_argument("--no-stress", action="store_true", help="the paper's part only (and its free runs)")
    parts.add_argument("--stress-only", action="store_true", help="the stress part only (and its free runs)")
    parser.add_argument("--no-free-runs", action="store_true",
                        help="no free runs (the duration targets then have no reference: NO DATA)")
    parser.add_argument("--skip-existing", action="store_true", help="do not rerun runs whose bag is complete")
    parser.add_argument("--score-only", action="store_true", help="do not run; score the existing bags")
    add_disk_space_argument(parser, "megabytes_per_bag")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_backend_arguments(parser)
    return parser


#: ``--quick``: runs per cell and where its bags and report go.
QUICK_RUNS = 20
QUICK_FOLDER = os.path.join("build", "quick")


def _split(text: Optional[str]) -> Optional[List[str]]:
    return None if text is None else [t.strip() for t in text.split(",") if t.strip()]


def _stem(name: str) -> str:
    """``stress_dense_16`` for ``stress_dense_16``, ``scenarios/stress_dense_16.yaml`` and the like."""
    base = os.path.basename(name)
    return base[: -len(".yaml")] if base.endswith(".yaml") else base


def campaign_config(args: argparse.Namespace) -> Dict[str, Any]:
    """The validated campaign config: the experiments YAML, then ``--quick``, then the other options
    (``--runs`` and ``--planners`` set both parts, ``--scenarios`` replaces both parts' lists, then
    ``--no-stress`` / ``--stress-only`` empty one of them)."""
    config = load_experiments_config(args.config)
    if args.quick:  # build/quick/<config's name>/: quick runs of another config stay apart
        folder = os.path.join(QUICK_FOLDER, os.path.splitext(os.path.basename(args.config or "experiments.yaml"))[0])
        config.update(runs=QUICK_RUNS, stress_runs=QUICK_RUNS, out=os.path.join(folder, "bags"),
                      results=os.path.join(folder, "RESULTS.md"), plots=os.path.join(folder, "plots"))
    for key in ("jobs", "out", "results", "plots", "seed"):
        if getattr(args, key) is not None:
            config[key] = getattr(args, key)
    if args.runs is not None:
        config["runs"] = config["stress_runs"] = args.runs
    planners = _split(args.planners)
    if planners:
        config["planners"] = config["stress_planners"] = planners
    scenarios = _split(args.scenarios)
    if scenarios:
        stress = {_stem(s) for s in config["stress_scenarios"]}
        config["scenarios"] = [s for s in scenarios if _stem(s) not in stress]
        config["stress_scenarios"] = [s for s in scenarios if _stem(s) in stress]
    if args.no_stress:
        config["stress_scenarios"] = []
    if args.stress_only:
        config["scenarios"] = []
    if args.no_free_runs:
        config["free_runs"] = False
    config = EXPERIMENTS_SCHEMA.validate(config, source="run_paper_experiments")
    for planner, seconds in config["seconds_per_run"].items():
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not seconds >= 0:
            raise ConfigError("run_paper_experiments: seconds_per_run.%s: expected a number >= 0, got %r"
                              % (planner, seconds))
    if not (config["scenarios"] and config["planners"]) and not (config["stress_scenarios"]
                                                                 and config["stress_planners"]):
        raise ConfigError("run_paper_experiments: no scenario x planner to run (scenarios, planners, "
                          "stress_scenarios, stress_planners; --scenarios, --no-stress, --stress-only)")
    return config


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        config = campaign_config(args)
        jobs = config["jobs"] or os.cpu_count() or 1
        backend = backend_from_args(args, jobs)
        if args.shared_out:  # the workers write the bags themselves: a path valid whatever their folder
            config["out"] = os.path.abspath(config["out"])
        parts = campaign_parts(config, *[
            [(p, load_scenario(p)) for p in (resolve_config_file(s) for s in config[key])]
            for key in ("scenarios", "stress_scenarios")])
        names = [s.name for part in parts for _, s in part.scenarios]
        if len(set(names)) != len(names):
            raise ConfigError("scenarios, stress_scenarios: two scenarios (or a scenario and a free run, "
                              "<name>%s) share a name (%s); bags would collide" % (FREE_RUN_SUFFIX, ", ".join(names)))
        planner_config = config["planner_config"] or config_path("planner.yaml")
        scoring_config = load_scoring_config()
        if not args.score_only:
            from dra_mppi_ros.planning import planner_names
            from dra_mppi_ros.task import planner_config_for

            for part in parts:
                for planner in part.planners:
                    if planner not in planner_names():
                        raise ConfigError("%splanners: %r is not one of %s" % (
                            "stress_" if part.name == "stress" else "", planner, ", ".join(planner_names())))
                    for _, scenario in part.scenarios:  # fail fast on a bad planner config, before any process
                        planner_config_for(scenario, planner_config, planner, None)
            check_output_dir(config["out"], "--out")
        check_output_file(config["results"], "--results")
        check_output_dir(config["plots"], "--plots")
    except (ConfigError, FileNotFoundError, OutputPathError) as exc:
        print("run_paper_experiments: error: %s" % exc, file=sys.stderr)
        return 2
    try:
        if backend is not None:
            backend.start()  # a missing Ray or an unreachable cluster stops here, before any run
            jobs = backend.slots()
        return campaign(args, argv, config, parts, planner_config, scoring_config, jobs, backend)
    except BackendError as exc:
        print("run_paper_experiments: error: %s" % exc, file=sys.stderr)
        return 2
    except Interrupted as exc:
        print("run_paper_experiments: %s (--skip-existing resumes)" % exc.message(os.path.join(
            config["out"], "*", OUTCOME_LOG)), file=sys.stderr)
        return INTERRUPTED_STATUS
    except KeyboardInterrupt:
        print("run_paper_experiments: interrupted (finished runs are in %s; --skip-existing resumes)"
              % os.path.join(config["out"], "*", OUTCOME_LOG), file=sys.stderr)
        return INTERRUPTED_STATUS
    finally:
        if backend is not None:
            backend.close()


def campaign(args: argparse.Namespace, argv: Sequence[str], config: Dict[str, Any], parts: Sequence[Part],
             planner_config: str, scoring_config: Dict[str, Any], jobs: int, backend=None) -> int:
    """Steps 1 and 2 of the module docstring for validated settings and the campaign's ``parts``
    (:func:`campaign_parts`), on ``backend`` (None: local processes); returns the exit status."""
    started = time.perf_counter()
    resume = args.skip_existing and not args.score_only
    existing: Dict[str, RunScore] = {}
    if resume:  # every bag a resume would reuse is checked by the scorer first
        every = [t["bag_path"] for t in campaign_tasks(parts, config["out"], config["seed"], planner_config)]
        existing = check_existing(every, scoring_config, jobs=jobs, progress=not args.no_progress,
                                  backend=backend)
        for path, score in existing.items():
            if score.failed:
                print("run_paper_experiments: run again, the scorer rejects the bag there [%s]: %s (kept as %s)"
                      % (score.error_kind, score.error, os.path.basename(path) + REJECTED_SUFFIX), file=sys.stderr)
    tasks, expected, skipped = plan_tasks(parts, config["out"], config["seed"], planner_config, resume, existing)
    reused = {path: score for path, score in existing.items() if not score.failed}
    if not args.score_only and not args.ignore_disk_space:
        try:
            check_bag_space(config["out"], len(tasks), config["megabytes_per_bag"], "megabytes_per_bag")
        except OutputPathError as exc:
            print("run_paper_experiments: error: %s" % exc, file=sys.stderr)
            return 2
    run_seconds = 0.0
    outcomes: List[Dict[str, Any]] = []
    if not args.score_only:
        run_estimate, score_estimate = estimate_seconds(config, tasks, len(expected) - len(reused), jobs)
        planners = list(dict.fromkeys(p for part in parts for p in part.planners))
        print("run_paper_experiments: %d runs (%s), %d already there; %d to run in %d processes%s: about %s, then "
              "about %s of scoring (at %s per run and process, %.1f s per bag; the progress bar refines it)"
              % (len(expected), parts_text(parts), skipped, len(tasks), jobs,
                 " on %s" % backend.describe() if backend is not None else "", format_duration(run_estimate),
                 format_duration(score_estimate),
                 ", ".join("%s %.1f s" % (p, planner_seconds(config, p)) for p in planners),
                 config["seconds_per_score"]), file=sys.stderr)
        began = time.perf_counter()
        outcomes = run_tasks(tasks, jobs, progress=not args.no_progress, log=outcome_log(config["out"]),
                             backend=backend)
        run_seconds = time.perf_counter() - began
    failed_runs = [o for o in outcomes if o["outcome"] == "failed"]

    began = time.perf_counter()
    fresh = [p for p in expected if p not in reused]  # the reused bags were scored by the resume check
    scored = dict(zip(fresh, score_bags_on(backend, fresh, scoring_config, jobs=jobs,
                                           progress=not args.no_progress)))
    scores = [reused[p] if p in reused else scored[p] for p in expected]
    score_seconds = time.perf_counter() - began
    summaries = summarize(scores, list(dict.fromkeys(p for part in parts for p in part.planners)))
    settings = dict(
        date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        commit=git_commit(), machine=machine_description(), runs=config["runs"],
        seed=config["seed"] if config["seed"] is not None else "of each scenario", jobs=jobs,
        executed=len(outcomes), skipped=skipped, run_seconds=run_seconds, score_seconds=score_seconds,
        total_seconds=time.perf_counter() - started,
        command="run_paper_experiments " + " ".join(argv), out=config["out"], clear_margin=config["clear_margin"],
        parts=[dict(name=part.name, scenarios=[s.name for _, s in part.scenarios] if part.name != "free" else
                    [s.name[: -len(FREE_RUN_SUFFIX)] for _, s in part.scenarios],
                    planners=list(part.planners), runs=part.runs) for part in parts],
    )
    written = write_report(config["results"], config["plots"], scores, summaries, scoring_config, settings)
    errors = [s for s in scores if s.failed]
    print("run_paper_experiments: %d runs executed (%d failed) in %s, %d bags scored (%d errors) in %s; wrote %s"
          % (len(outcomes), len(failed_runs), format_duration(run_seconds), len(scores) - len(errors), len(errors),
             format_duration(score_seconds), ", ".join(written)), file=sys.stderr)
    if failed_runs:
        print("run_paper_experiments: failed runs' tracebacks are in %s"
              % os.path.join(config["out"], "failures.log"), file=sys.stderr)
    return 1 if failed_runs or errors else 0
