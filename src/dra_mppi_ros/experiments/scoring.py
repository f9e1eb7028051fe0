"""Scoring bags on a backend (``score_bags --backend ray``): one task per bag, the same rows as the local pool.

Without a shared file system each bag's bytes go to the worker (chunked through the object store when large),
which scores a copy under the bag's own name in a temporary folder; every path in the row is then the
driver's path again, so the CSV and the tables are those of :func:`dra_mppi_ros.evaluation.scoring.score_bags`.
Paths that are not regular files (missing, a ROS 2 bag folder) are scored here, on the driver.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys
import tempfile
from typing import Any, Dict, List, Optional, Sequence

from dra_mppi_ros.evaluation.errors import ScoringFailure
from dra_mppi_ros.evaluation.scoring import score_bag, score_bags
from dra_mppi_ros.experiments.backends import FileData, drive


def _relocated(score, local: str, original: str):
    """``score`` with ``local`` replaced by ``original`` in every text field (the file, the error message)."""
    changes = {}
    for field in dataclasses.fields(score):
        value = getattr(score, field.name)
        if isinstance(value, str) and local in value:
            changes[field.name] = value.replace(local, original)
    return dataclasses.replace(score, **changes) if changes else score


class ScoreWork:
    """One bag's scoring as a backend task (:mod:`.backends`); the task is the bag's path on the driver."""

    def __init__(self, config: Dict[str, Any], mode: str = "sim") -> None:
        self.config = config
        self.mode = mode

    def run(self, path: str):
        return score_bag(path, self.config, self.mode)

    def prepare(self, path: str) -> Dict[str, Any]:
        return dict(path=path, bag=FileData.read(path))

    def run_remote(self, payload: Dict[str, Any]):
        directory = tempfile.mkdtemp(prefix="dra_mppi_score_")
        try:
            local = os.path.join(directory, os.path.basename(payload["path"]))  # the name tells .bag.active
            payload["bag"].write(local)
            return _relocated(score_bag(local, self.config, self.mode), local, payload["path"])
        finally:
            shutil.rmtree(directory, ignore_errors=True)

    def receive(self, path: str, score):
        return score

    def failed(self, path: str, error: str, trace: Optional[str]):
        failure = ScoringFailure(path, "scoring task lost: %s" % error)
        if self.mode == "robot":
            from dra_mppi_ros.evaluation.robot import RobotScore

            return RobotScore.from_error(path, failure.kind, str(failure), "--robot")
        from dra_mppi_ros.evaluation.metrics import RunScore

        return RunScore.from_error(path, failure.kind, str(failure))

    def is_failure(self, score) -> bool:
        return False  # an error row is the scorer's verdict on the bag: scoring it again gives the same row


def score_bags_on(backend, paths: Sequence[str], config: Dict[str, Any], jobs: int = 0, progress: bool = True,
                  mode: str = "sim") -> List[Any]:
    """Scores of ``paths`` in their order, computed on ``backend`` (None: the local pool of
    :func:`~dra_mppi_ros.evaluation.scoring.score_bags` with ``jobs`` processes). A task whose worker dies is
    tried once more, then becomes an error row (``scoring_failure``). Ctrl-C cancels the outstanding tasks."""
    if backend is None:
        return score_bags(paths, config, jobs=jobs, progress=progress, mode=mode)
    from tqdm import tqdm

    paths = list(paths)
    results: List[Any] = [None] * len(paths)
    remote = [i for i, path in enumerate(paths) if os.path.isfile(path)]
    bar = tqdm(total=len(paths), desc="scoring", unit="bag", disable=not progress or not paths, file=sys.stderr)
    try:
        for i, path in enumerate(paths):
            if not os.path.isfile(path):
                results[i] = score_bag(path, config, mode)
                bar.update()
        for k, score in drive(backend, ScoreWork(config, mode), [paths[i] for i in remote]):
            results[remote[k]] = score
            bar.update()
            bar.set_postfix(running=backend.running(), refresh=False)
    except BaseException:
        backend.cancel()
        raise
    finally:
        bar.close()
    return results
