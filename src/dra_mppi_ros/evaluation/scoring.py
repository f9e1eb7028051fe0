"""Score many bags: find them, score each in a worker process, turn failures into error rows."""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Dict, Iterable, List, Optional, Sequence

from dra_mppi_ros.evaluation.bag_reader import ACTIVE_SUFFIX, read_run
from dra_mppi_ros.evaluation.errors import BagError, ScoringFailure
from dra_mppi_ros.evaluation.metrics import RunScore, score_recording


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


def score_bag(path: str, config: Dict[str, Any]) -> RunScore:
    """One bag's :class:`RunScore`; a :class:`BagError` (or any unexpected exception) gives an error row."""
    try:
        return score_recording(read_run(path, config["topics"]), config)
    except BagError as exc:
        return RunScore.from_error(path, exc.kind, str(exc))
    except Exception as exc:  # a scorer bug must not stop the other bags; the row says what happened
        failure = ScoringFailure(path, "%s: %s" % (type(exc).__name__, exc))
        return RunScore.from_error(path, failure.kind, str(failure))


def _init_worker() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a hard dependency of the risk estimators
        pass


def _score_job(job):
    path, config = job
    return score_bag(path, config)


def score_bags(
    paths: Sequence[str],
    config: Dict[str, Any],
    jobs: int = 0,
    progress: bool = True,
) -> List[RunScore]:
    """Scores of ``paths`` in their order. ``jobs``: worker processes (0: one per CPU, at most one per bag;
    1: in this process). ``progress``: a tqdm bar on stderr."""
    from tqdm import tqdm

    paths = list(paths)
    if jobs <= 0:
        jobs = os.cpu_count() or 1
    jobs = max(1, min(jobs, len(paths)))
    bar = tqdm(total=len(paths), desc="scoring", unit="bag", disable=not progress or not paths, file=sys.stderr)
    results: List[Optional[RunScore]] = [None] * len(paths)
    try:
        if jobs == 1:
            _init_worker()
            for i, path in enumerate(paths):
                results[i] = score_bag(path, config)
                bar.update()
        else:
            import dra_mppi_ros.risk  # noqa: F401 - imported once here, shared by the forked workers

            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if "fork" in methods else None)
            with ProcessPoolExecutor(jobs, mp_context=context, initializer=_init_worker) as pool:
                chunk = max(1, min(8, len(paths) // (4 * jobs)))
                for i, score in enumerate(pool.map(_score_job, [(p, config) for p in paths], chunksize=chunk)):
                    results[i] = score
                    bar.update()
    finally:
        bar.close()
    return [r for r in results if r is not None]
