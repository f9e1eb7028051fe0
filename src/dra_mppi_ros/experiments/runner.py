"""``run_experiments``: N headless closed-loop runs of one scenario and planner, one bag per run, in parallel.

Usage::

    run_experiments --scenario config/scenarios/corridor_8_unimodal.yaml --planner dra_mppi \\
                    --runs 100 --seed 0 --out results/bags --jobs 2 [--backend ray --address HOST:6379]

Run ``i`` (``first_run <= i < first_run + runs``) uses seed ``seed + i`` and writes
``OUT/<scenario>_<planner>_<i:03d>.bag``, named ``*.bag.active`` until the run ends (a bag under the final
name is always complete). Runs go to a backend (:mod:`dra_mppi_ros.experiments.backends`): by default a pool of
``jobs`` processes (``spawn``, one torch thread each); with ``--backend ray`` one Ray task per run, each bag
sent back to this process, which writes it under ``OUT`` the same way (``--shared-out``: the workers write it
there themselves). A task carries the scenario and every configuration as data, so a worker needs only the
installed package. A tqdm bar shows progress (done, running, failed, ETA). A run that raises, or whose worker
dies, is tried once more; if that fails too, it is recorded as failed: its error and traceback are appended to
``OUT/failures.log`` (each failed attempt is), its partial bag is renamed ``*.bag.failed``, and the other runs
go on. Each run's outcome (see :class:`~dra_mppi_ros.simulation.closed_loop.EpisodeOutcome`) is appended to
``OUT/<scenario>_<planner>_outcomes.jsonl`` as the run finishes, flushed and fsync'ed, so a killed campaign
loses no finished run; at the end the file holds one line per run index, sorted. One summary line is printed at
the end. Ctrl-C stops the workers (Ray: cancels the outstanding tasks) and prints
``interrupted: N of M runs finished, outcomes in ...``. Exit status: 0 when every run finished, 1 when any
failed, 2 for a bad command line, configuration, output folder or backend, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shutil
import sys
import tempfile
import traceback
from typing import Any, Callable, Dict, List, Optional, Sequence

from dra_mppi_ros.configuration import ConfigError, config_path, load_yaml
from dra_mppi_ros.experiments.backends import (
    RETRIES,
    BackendError,
    FileData,
    LocalBackend,
    add_backend_arguments,
    backend_from_args,
    drive,
    init_worker,
)
from dra_mppi_ros.output_paths import OutputPathError, add_disk_space_argument, check_bag_space, check_output_dir
from dra_mppi_ros.planning import planner_names
from dra_mppi_ros.recording.writer import ACTIVE_SUFFIX
from dra_mppi_ros.simulation.checks import load_scenario
from dra_mppi_ros.simulation.closed_loop import EpisodeOutcome, run_episode
from dra_mppi_ros.task import Scenario, planner_config_for

#: A failed run's partial bag.
FAILED_SUFFIX = ".failed"


#: Exit status after Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED_STATUS = 130


def bag_name(scenario: str, planner: str, index: int) -> str:
    return "%s_%s_%03d.bag" % (scenario, planner, index)


def outcome_log_name(scenario: str, planner: str) -> str:
    return "%s_%s_outcomes.jsonl" % (scenario, planner)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="run_experiments", description="Headless closed-loop runs of a scenario, recorded as ROS 1 bags."
    )
    parser.add_argument("--scenario", required=True, help="scenario YAML (config/scenarios/*.yaml)")
    parser.add_argument("--planner", required=True, choices=planner_names(),
                        help="a registered planner (dra_mppi_ros.planning.registry)")
    parser.add_argument("--runs", type=int, default=1, help="number of runs (default 1)")
    parser.add_argument("--seed", type=int, default=None, help="base seed; run i uses seed + i (default: scenario's)")
    parser.add_argument("--out", required=True, help="output folder for the bags and logs")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    parser.add_argument("--planner-config", default=None, help="planner YAML (default config/planner.yaml)")
    parser.add_argument("--estimator", default=None, help="risk estimator of dra_mppi (default: planner config's)")
    parser.add_argument("--first-run", type=int, default=0, help="index of the first run (to extend a set)")
    parser.add_argument("--no-compute-time", action="store_true",
                        help="record 0 as the planner's compute time, the only wall-clock value in a bag: each bag "
                             "is then a function of the scenario, the configurations and the seed alone, "
                             "byte-identical whichever machine or backend ran it")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_disk_space_argument(parser)
    add_backend_arguments(parser)
    return parser


#: One torch thread in this process (the runs are single-threaded by design).
_init_worker = init_worker


def _planner_file(path: Optional[str]) -> str:
    """``path`` as given when it exists, else ``config/<path>`` (default ``config/planner.yaml``)."""
    if path is None:
        return config_path("planner.yaml")
    if os.path.isfile(path):
        return path
    try:
        return config_path(path)
    except FileNotFoundError:
        return path  # load_yaml's error names it


def task_configs(planner_config: Optional[str] = None) -> Dict[str, Any]:
    """The planner, simulator, tracker and predictor configurations of a task, as data read here (``None``: the
    package's ``config/*.yaml``; a planner file not found as given is looked up in ``config/``), so that a
    worker elsewhere needs no configuration file."""
    return dict(planner_config=load_yaml(_planner_file(planner_config)),
                simulator_config=load_yaml(config_path("simulator.yaml")),
                tracker_config=load_yaml(config_path("tracker.yaml")),
                predictor_config=load_yaml(config_path("predictor.yaml")))


def _keep_partial_bag(bag_path: str) -> str:
    """A failed run's partial bag (the recorder's ``.active``, or a file the run left under the final name),
    renamed ``*.bag.failed``; returns where the run's bag is now."""
    for partial in (bag_path + ACTIVE_SUFFIX, bag_path):
        if os.path.exists(partial):
            os.replace(partial, bag_path + FAILED_SUFFIX)
            return bag_path + FAILED_SUFFIX
    return bag_path


def failed_outcome(task: Dict[str, Any], error: str, trace: str) -> Dict[str, Any]:
    """The outcome row of a run that failed with ``error`` (``"Type: message"``) and traceback ``trace``."""
    failed = EpisodeOutcome(scenario=task["scenario"]["name"], planner=task["planner"], seed=task["seed"],
                            index=task["index"], bag_path=task["bag_path"], outcome="failed", error=error,
                            traceback=trace)
    failed.bag_path = _keep_partial_bag(task["bag_path"])
    return failed.as_dict()


def run_task(task: Dict[str, Any]) -> Dict[str, Any]:
    """Run one episode described by ``task``; never raises (a failure is returned as ``outcome: failed``).

    ``task``: ``scenario`` (the scenario's data), ``planner_config`` (a mapping or a path), ``planner``,
    ``estimator``, ``seed``, ``index``, ``bag_path``; optional ``simulator_config``, ``tracker_config``,
    ``predictor_config`` (mappings or paths; default the package's files) and ``record_compute_time``
    (default True)."""
    try:
        outcome = run_episode(
            Scenario(task["scenario"]), task["planner_config"], task["seed"], task["bag_path"],
            planner=task["planner"], estimator=task["estimator"], index=task["index"],
            simulator_config=task.get("simulator_config"), tracker_config=task.get("tracker_config"),
            predictor_config=task.get("predictor_config"),
            record_compute_time=task.get("record_compute_time", True),
        )
        return outcome.as_dict()
    except Exception as exc:  # noqa: BLE001 - every failure of one run is recorded, the others go on
        return failed_outcome(task, "%s: %s" % (type(exc).__name__, exc), traceback.format_exc())


def _store_bag(data: FileData, bag_path: str, final: str) -> None:
    """Write a bag that came back from a worker as the recorder would: ``bag_path + .active``, renamed to
    ``final`` once complete."""
    active = bag_path + ACTIVE_SUFFIX
    data.write(active)
    os.replace(active, final)


class RunWork:
    """A run as a backend task (:mod:`dra_mppi_ros.experiments.backends`); the task is a :func:`run_task` dict.

    On a worker without the driver's files (:meth:`run_remote`) the run records its bag to a temporary folder
    and returns the bag's bytes with its outcome; :meth:`receive` writes the bag at the task's ``bag_path``
    (``.bag.active``, then renamed; a failed run's partial bag as ``.bag.failed``) and returns the outcome with
    that path, exactly what :func:`run_task` returns where the bag is written directly."""

    def run(self, task: Dict[str, Any]) -> Dict[str, Any]:
        return run_task(task)

    def prepare(self, task: Dict[str, Any]) -> Dict[str, Any]:
        return task

    def run_remote(self, task: Dict[str, Any]) -> Dict[str, Any]:
        directory = tempfile.mkdtemp(prefix="dra_mppi_run_")
        try:
            outcome = run_task(dict(task, bag_path=os.path.join(directory, os.path.basename(task["bag_path"]))))
            produced = outcome.get("bag_path") or ""
            bag = FileData.read(produced) if produced and os.path.isfile(produced) else None
            return dict(outcome=outcome, bag=bag)
        finally:
            shutil.rmtree(directory, ignore_errors=True)

    def receive(self, task: Dict[str, Any], result: Dict[str, Any]) -> Dict[str, Any]:
        outcome = dict(result["outcome"])
        bag: Optional[FileData] = result["bag"]
        final = task["bag_path"]
        outcome["bag_path"] = final
        if outcome["outcome"] == "failed":
            if bag is not None:
                _store_bag(bag, final, final + FAILED_SUFFIX)
                outcome["bag_path"] = final + FAILED_SUFFIX
            return outcome
        if bag is None:
            raise RuntimeError("run %03d: the worker sent back no bag" % task["index"])
        _store_bag(bag, final, final)
        return outcome

    def failed(self, task: Dict[str, Any], error: str, trace: Optional[str]) -> Dict[str, Any]:
        return failed_outcome(task, error, trace or "")

    def is_failure(self, outcome: Dict[str, Any]) -> bool:
        return outcome["outcome"] == "failed"


def failure_entry(outcome: Dict[str, Any], note: str = "") -> str:
    """A failed run's block in ``failures.log``: a ``===`` line (time, scenario, planner, run, seed, error, and
    ``note``, e.g. which attempt), then its traceback."""
    now = datetime.datetime.now().isoformat(timespec="seconds")
    return "=== %s %s %s run %03d seed %d: %s%s\n%s\n" % (now, outcome["scenario"], outcome["planner"],
                                                          outcome["index"], outcome["seed"], outcome["error"],
                                                          " (%s)" % note if note else "",
                                                          outcome.get("traceback", ""))


def _fsync_directory(directory: str) -> None:
    try:
        handle = os.open(directory, os.O_RDONLY)
    except OSError:  # not supported here (e.g. some network file systems): the file's own fsync stands
        return
    try:
        os.fsync(handle)
    except OSError:
        pass
    finally:
        os.close(handle)


def append_durably(path: str, text: str) -> None:
    """Append ``text`` to ``path`` in one write, flushed and fsync'ed (a killed process loses nothing written
    before). A last line left without its newline by an earlier kill is terminated first, so the new text
    starts on a line of its own."""
    directory = os.path.dirname(os.path.abspath(path))
    created = not os.path.exists(path)
    with open(path, "ab") as stream:
        data = text.encode("utf-8")
        if not created and stream.tell() > 0:
            with open(path, "rb") as previous:
                previous.seek(-1, os.SEEK_END)
                if previous.read(1) != b"\n":
                    data = b"\n" + data
        stream.write(data)
        stream.flush()
        os.fsync(stream.fileno())
    if created:
        _fsync_directory(directory)


def read_outcome_log(path: str) -> List[Dict[str, Any]]:
    """The outcome rows of a JSON-lines log in file order (several rows of one run: the last is the latest).
    Lines that are not complete JSON objects (a write torn by a kill) are left out; a missing file is empty."""
    rows: List[Dict[str, Any]] = []
    if not os.path.isfile(path):
        return rows
    with open(path, "rb") as stream:
        for line in stream:
            if not line.endswith(b"\n"):
                continue  # torn last line
            try:
                row = json.loads(line.decode("utf-8"))
            except ValueError:
                continue
            if isinstance(row, dict) and "index" in row:
                rows.append(row)
    return rows


def _run_key(row: Dict[str, Any]):
    return (str(row.get("scenario", "")), str(row.get("planner", "")), int(row["index"]))


def compact_outcome_log(path: str) -> None:
    """Rewrite the log with the latest row of each run (scenario, planner, index), sorted; atomically (a
    temporary file, fsync'ed, then renamed over the log)."""
    latest = {_run_key(row): row for row in read_outcome_log(path)}
    temporary = path + ".tmp"
    with open(temporary, "w") as stream:
        for key in sorted(latest):
            stream.write(json.dumps(latest[key], sort_keys=True) + "\n")
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, path)
    _fsync_directory(os.path.dirname(os.path.abspath(path)))


class OutcomeLog:
    """Where finished runs go as they finish: each outcome is appended to ``path_of(outcome)`` (JSON lines,
    :func:`append_durably`) and a failed run's traceback to ``failures``; :meth:`compact` leaves one line per
    run, sorted. ``where`` names the log(s) in messages."""

    def __init__(self, path_of: Callable[[Dict[str, Any]], str], failures: str, where: str) -> None:
        self.path_of = path_of
        self.failures = failures
        self.where = where
        self.paths: List[str] = []

    def append(self, outcome: Dict[str, Any], note: str = "") -> None:
        path = self.path_of(outcome)
        if path not in self.paths:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            self.paths.append(path)
        append_durably(path, json.dumps(outcome, sort_keys=True) + "\n")
        if outcome["outcome"] == "failed":
            append_durably(self.failures, failure_entry(outcome, note))

    def retried(self, outcome: Dict[str, Any], note: str) -> None:
        """A failed attempt that is tried again: its traceback goes to ``failures`` (not to the outcome log)."""
        append_durably(self.failures, failure_entry(outcome, note))

    def compact(self) -> None:
        for path in self.paths:
            compact_outcome_log(path)


class Interrupted(Exception):
    """Ctrl-C stopped :func:`run_tasks`; ``outcomes`` are the runs that had finished (all logged)."""

    def __init__(self, outcomes: List[Dict[str, Any]], total: int) -> None:
        super().__init__("interrupted: %d of %d runs finished" % (len(outcomes), total))
        self.outcomes = outcomes
        self.total = total

    def message(self, where: str) -> str:
        return "%s, outcomes in %s" % (self, where)


def run_tasks(tasks: List[Dict[str, Any]], jobs: int, progress: bool = True, desc: str = "runs",
              log: Optional[OutcomeLog] = None, backend=None, retries: int = RETRIES) -> List[Dict[str, Any]]:
    """Run ``tasks`` (:func:`run_task` dicts) on ``backend`` (default: a :class:`LocalBackend` of ``jobs``
    processes, one torch thread each) with one progress bar (done, running, failed, ETA); returns the outcome
    dicts in completion order. A failed attempt (the run raised, its worker died) is tried ``retries`` more
    times, each failed attempt's traceback appended to ``log.failures``. Each final outcome is appended to
    ``log`` as it arrives; the log is compacted at the end. Ctrl-C (KeyboardInterrupt) cancels the outstanding
    tasks (stops the workers), compacts the log and raises :class:`Interrupted`. A backend passed in is left
    open (its owner closes it)."""
    from tqdm import tqdm

    outcomes: List[Dict[str, Any]] = []
    if not tasks:
        return outcomes
    owned = backend is None
    if owned:
        backend = LocalBackend(max(1, min(jobs, len(tasks))))
    bar = tqdm(total=len(tasks), desc=desc, unit="run", disable=not progress, file=sys.stderr)
    retried = [0]

    def show() -> None:
        counts = {k: sum(1 for o in outcomes if o["outcome"] == k) for k in ("success", "collision", "timeout",
                                                                               "failed")}
        bar.set_postfix(dict(running=backend.running(), **counts, retried=retried[0]), refresh=False)

    def retry(index: int, outcome: Dict[str, Any], attempt: int) -> None:
        retried[0] += 1
        if log is not None:
            log.retried(outcome, "attempt %d of %d, tried again" % (attempt, retries + 1))
        stale = outcome.get("bag_path", "")
        if stale.endswith(FAILED_SUFFIX) and os.path.isfile(stale):
            os.remove(stale)  # the next attempt leaves its own bag (or partial bag)
        show()

    try:
        for _, outcome in drive(backend, RunWork(), tasks, retries, retry):
            outcomes.append(outcome)
            if log is not None:
                log.append(outcome, "attempt %d of %d" % (retries + 1, retries + 1) if retries else "")
            show()
            bar.update(1)
    except KeyboardInterrupt:
        backend.cancel()
        bar.close()
        if log is not None:
            log.compact()
        raise Interrupted(outcomes, len(tasks)) from None
    except BaseException:
        backend.cancel()
        raise
    finally:
        bar.close()
        if owned:
            backend.close()
    if log is not None:
        log.compact()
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
    scenario = load_scenario(args.scenario)  # the crowd sections too: fail before any process starts
    planner_config = args.planner_config or config_path("planner.yaml")
    # Fail fast on a bad planner config or estimator, before any process starts.
    planner_config_for(scenario, planner_config, args.planner, args.estimator)
    if args.estimator is not None and args.planner == "dra_mppi":
        from dra_mppi_ros import risk

        if args.estimator not in risk.METHODS:
            raise ConfigError("--estimator: %r is not one of %s" % (args.estimator, ", ".join(risk.METHODS)))
    if args.runs < 1 or args.jobs < 1 or args.first_run < 0:
        raise ConfigError("--runs and --jobs must be >= 1 and --first-run >= 0")
    base_seed = scenario.seed if args.seed is None else args.seed
    if base_seed < 0:
        raise ConfigError("--seed: must be >= 0, got %d" % base_seed)
    backend = backend_from_args(args, args.jobs)
    check_output_dir(args.out, "--out")
    if not args.ignore_disk_space:
        check_bag_space(args.out, args.runs)
    os.makedirs(args.out, exist_ok=True)
    name = scenario.name
    configs = task_configs(planner_config)
    out = os.path.abspath(args.out) if args.shared_out else args.out  # the workers' working folders differ
    tasks = [
        dict(scenario=scenario.data, planner=args.planner, estimator=args.estimator, seed=base_seed + i, index=i,
             bag_path=os.path.join(out, bag_name(name, args.planner, i)),
             record_compute_time=not args.no_compute_time, **configs)
        for i in range(args.first_run, args.first_run + args.runs)
    ]
    outcome_path = os.path.join(args.out, outcome_log_name(name, args.planner))
    failures_path = os.path.join(args.out, "failures.log")
    log = OutcomeLog(lambda outcome: outcome_path, failures_path, outcome_path)
    try:
        if backend is not None:
            backend.start()  # a missing Ray or an unreachable cluster stops here, before any run
        outcomes = run_tasks(tasks, args.jobs, progress=not args.quiet, desc="%s %s" % (name, args.planner),
                             log=log, backend=backend)
    except Interrupted as exc:
        print("run_experiments: %s" % exc.message(log.where), file=sys.stderr)
        return INTERRUPTED_STATUS
    finally:
        if backend is not None:
            backend.close()
    outcomes.sort(key=lambda o: o["index"])
    failures = [o for o in outcomes if o["outcome"] == "failed"]
    print(summary_line(name, args.planner, outcomes))
    if failures:
        print("%d of %d runs failed (first: run %03d, %s); tracebacks in %s"
              % (len(failures), len(outcomes), failures[0]["index"], failures[0]["error"], failures_path),
              file=sys.stderr)
        return 1
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run_experiments(args)
    except (BackendError, ConfigError, FileNotFoundError, OutputPathError) as exc:
        print("run_experiments: error: %s" % exc, file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the runs started
        print("run_experiments: interrupted: no run started", file=sys.stderr)
        return INTERRUPTED_STATUS
