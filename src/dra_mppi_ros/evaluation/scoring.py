"""Score many bags: find them, score each in a worker process, turn failures into error rows.

``mode`` (:func:`~dra_mppi_ros.evaluation.bag_reader.read_recording`): ``sim`` (default: every bag must be a
self-describing simulated run), ``robot`` (every bag scored as a robot bag, :mod:`.robot`) or ``auto`` (a bag
without ``/scenario`` is a robot bag). Scores are :class:`RunScore` for simulated runs and :class:`RobotScore`
for robot bags (error rows likewise, by the kind the bag was read as).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Dict, Iterable, List, Optional, Sequence, Union

from dra_mppi_ros.evaluation.bag_reader import ACTIVE_SUFFIX, RobotRecording, read_recording
from dra_mppi_ros.evaluation.errors import BagError, ScoringFailure
from dra_mppi_ros.evaluation.metrics import RunScore, score_recording
from dra_mppi_ros.evaluation.robot import RobotScore, score_robot_recording

#: A bag's score: a simulated run's or a robot bag's.
Score = Union[RunScore, RobotScore]


def find_bags(paths: Iterable[str]) -> List[str]:
    """Bag files named in ``paths``: files as given, directories searched recursively for ``*.bag`` and
    ``*.bag.active`` (sorted; a directory holding ``metadata.yaml`` is one ROS 2 bag). A path that does not exist
    and an unfinished recording (``.bag.active``) are kept, so that they become error rows."""
    bags: List[str] = []
    for path in paths:
        path = os.fspath(path)
        if os.path.isdir(path) and not os.path.isfile(os.path.join(path, "metadata.yaml")):
            found = []
            for root, dirs, files in os.walk(path):
                dirs.sort()
                found.extend(os.path.join(root, f) for f in files if f.endswith((".bag", ACTIVE_SUFFIX)))
                for d in list(dirs):
                    if os.path.isfile(os.path.join(root, d, "metadata.yaml")):
                        found.append(os.path.join(root, d))
                        dirs.remove(d)
            bags.extend(sorted(found))
        else:
            bags.append(path)
    return bags


def score_bag(path: str, config: Dict[str, Any], mode: str = "sim") -> Score:
    """One bag's score; a :class:`BagError` (or any unexpected exception) gives an error row."""
    kind, reason = ("robot", "--robot") if mode == "robot" else ("sim", "")
    try:
        recording = read_recording(path, config, mode)
        if isinstance(recording, RobotRecording):
            kind, reason = "robot", recording.mode_reason
            return score_robot_recording(recording, config)
        return score_recording(recording, config)
    except BagError as exc:
        kind = getattr(exc, "recording_kind", kind)
        reason = getattr(exc, "recording_reason", reason)
        return _error_row(path, kind, reason, exc.kind, str(exc))
    except Exception as exc:  # a scorer bug must not stop the other bags; the row says what happened
        failure = ScoringFailure(path, "%s: %s" % (type(exc).__name__, exc))
        return _error_row(path, kind, reason, failure.kind, str(failure))


def _error_row(path: str, kind: str, reason: str, error_kind: str, message: str) -> Score:
    if kind == "robot":
        return RobotScore.from_error(path, error_kind, message, reason)
    return RunScore.from_error(path, error_kind, message)


def _init_worker() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a hard dependency of the risk estimators
        pass


def _score_job(job):
    path, config, mode = job
    return score_bag(path, config, mode)


def score_bags(
    paths: Sequence[str],
    config: Dict[str, Any],
    jobs: int = 0,
    progress: bool = True,
    mode: str = "sim",
) -> List[Score]:
    """Scores of ``paths`` in their order. ``jobs``: worker processes (0: one per CPU, at most one per bag;
    1: in this process). ``progress``: a tqdm bar on stderr. ``mode``: see the module docstring."""
    from tqdm import tqdm

    paths = list(paths)
    if jobs <= 0:
        jobs = os.cpu_count() or 1
    jobs = max(1, min(jobs, len(paths)))
    bar = tqdm(total=len(paths), desc="scoring", unit="bag", disable=not progress or not paths, file=sys.stderr)
    results: List[Optional[Score]] = [None] * len(paths)
    try:
        if jobs == 1:
            _init_worker()
            for i, path in enumerate(paths):
                results[i] = score_bag(path, config, mode)
                bar.update()
        else:
            import dra_mppi_ros.risk  # noqa: F401 - imported once here, shared by the forked workers

            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if "fork" in methods else None)
            with ProcessPoolExecutor(jobs, mp_context=context, initializer=_init_worker) as pool:
                chunk = max(1, min(8, len(paths) // (4 * jobs)))
                for i, score in enumerate(pool.map(_score_job, [(p, config, mode) for p in paths], chunksize=chunk)):
                    results[i] = score
                    bar.update()
    finally:
        bar.close()
    return [r for r in results if r is not None]
