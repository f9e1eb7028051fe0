"""Validation of one detection message: shapes, non-finite positions, duplicate ids.

Wrong shapes or types are programming errors and raise ``ValueError``; bad values that real sensors
produce (NaN/inf positions, an id twice in one message) are removed and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass
class CleanDetections:
    """Usable detections of one message.

    ``positions`` [N, 2] m (finite); ``ids`` [N] int or None for unlabelled input;
    ``nonfinite`` and ``duplicates`` count what was dropped.
    """

    positions: np.ndarray
    ids: Optional[np.ndarray]
    nonfinite: int = 0
    duplicates: int = 0


def as_positions(positions) -> np.ndarray:
    """``positions`` as a float array [N, 2]; an empty sequence gives [0, 2]."""
    try:
        array = np.asarray(positions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError("positions must be a numeric array [N, 2]: %s" % exc) from None
    if array.size == 0:
        return np.zeros((0, 2))
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError("positions must be [N, 2], got shape %s" % (array.shape,))
    return array


def as_ids(ids, count: int) -> np.ndarray:
    """``ids`` as an int64 array [count]; integer-valued floats are accepted."""
    try:
        array = np.asarray(ids)
    except (TypeError, ValueError) as exc:  # pragma: no cover - numpy accepts almost anything
        raise ValueError("ids must be an integer array [N]: %s" % exc) from None
    if array.size == 0:
        array = np.zeros(0, dtype=np.int64)
    if array.ndim != 1 or array.shape[0] != count:
        raise ValueError("ids must be [N] with N=%d like positions, got shape %s" % (count, array.shape))
    if array.dtype.kind in "iu":
        return array.astype(np.int64)
    if array.dtype.kind == "f" and np.all(np.isfinite(array)) and np.all(array == np.round(array)):
        return array.astype(np.int64)
    raise ValueError("ids must be integers, got %r" % (array.tolist(),))


def clean(positions, ids=None) -> CleanDetections:
    """Validate one message; drop non-finite positions, then keep the first of repeated ids."""
    positions = as_positions(positions)
    labels = None if ids is None else as_ids(ids, positions.shape[0])
    finite = np.all(np.isfinite(positions), axis=1)
    nonfinite = int(np.count_nonzero(~finite))
    positions = positions[finite]
    duplicates = 0
    if labels is not None:
        labels = labels[finite]
        _, first = np.unique(labels, return_index=True)
        first = np.sort(first)
        duplicates = int(labels.shape[0] - first.shape[0])
        labels = labels[first]
        positions = positions[first]
    return CleanDetections(positions=positions, ids=labels, nonfinite=nonfinite, duplicates=duplicates)
