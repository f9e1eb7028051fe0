"""Multi-target pedestrian tracker: one constant-velocity Kalman filter per pedestrian (filterpy's equations,
all the filters of a message stepped together: :mod:`dra_mppi_ros.tracking.kalman`).

Two input kinds, one per tracker instance:

- labelled (motion capture): ``update_labelled(stamp, ids, positions)``; a detection updates the track
  of its id, the published id is the label;
- unlabelled (a people detector, ``PoseArray``): ``update_unlabelled(stamp, positions)``; detections
  are gated on the squared Mahalanobis distance (chi², 2 dof) and matched by global nearest
  neighbour (:mod:`dra_mppi_ros.tracking.association`), confirmed tracks first, then tentative
  tracks with the detections left; published ids come from a counter that never repeats, drawn
  when a track is confirmed.

Track life cycle: a detection no track takes starts a *tentative* track; it is *confirmed* (born,
published) after ``confirmation_hits`` consecutive hits and discarded at its first miss before that.
A confirmed track without updates for more than ``deletion_timeout`` seconds is deleted; between
updates it coasts on its prediction. A pedestrian who returns after deletion is a new track (a
new id when unlabelled; a fresh filter under the same label when labelled).

Every message predicts all filters to its stamp (variable ``dt``). Bad input never breaks the tracker:
NaN/inf positions are dropped and counted, a message not newer than the last one is ignored with a
warning, an id twice in one message keeps its first detection and warns, an empty message ages the
tracks; wrong shapes or types raise ``ValueError`` and leave the tracker unchanged. Warnings go to
the Python logger of this module, throttled per tracker to one line per kind every
:data:`WARNING_PERIOD` seconds (the next line says how many repeats were suppressed), so a bad
detector at 20 Hz cannot flood the log.
"""

from __future__ import annotations

import logging
import math
import os
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np

from dra_mppi_ros.configuration import load_validated
from dra_mppi_ros.logging_utils import LogThrottle
from dra_mppi_ros.tracking import association, detections, kalman
from dra_mppi_ros.tracking.config import TRACKER_SCHEMA, chi2_gate
from dra_mppi_ros.types import AgentSnapshot, AgentState

LOGGER = logging.getLogger(__name__)

#: At most one warning line per kind per this many seconds (wall clock), per tracker.
WARNING_PERIOD = 5.0

LABELLED = "labelled"
UNLABELLED = "unlabelled"

#: Keys of :attr:`MultiTargetTracker.diagnostics` (counts since construction or :meth:`reset`).
DIAGNOSTIC_KEYS = (
    "messages",  # messages processed (not ignored)
    "detections",  # usable detections processed
    "dropped_nonfinite",  # detections with a NaN/inf coordinate
    "duplicates",  # repeated ids within one labelled message
    "out_of_order",  # messages whose stamp was not newer than the last processed one
    "invalid_stamps",  # messages with a NaN/inf stamp
    "births",  # tracks confirmed
    "deletions",  # confirmed tracks deleted by the timeout
    "tentative_discarded",  # tentative tracks that missed before confirmation
)


class _Tracks:
    """All tracks of a tracker, in the order they were started: their filters stacked (``x`` [N, 4, 1], ``P``
    [N, 4, 4], :mod:`~dra_mppi_ros.tracking.kalman`) and their life-cycle counters, one list entry per track.

    ``ids``: the published id (the label for labelled input, drawn at confirmation for unlabelled input, None
    while tentative). One stack instead of an object per track: every message steps all the filters at once,
    and stacking per-track objects anew at every message took a quarter of the tracker's time.
    """

    def __init__(self) -> None:
        self.x = np.zeros((0, 4, 1))
        self.P = np.zeros((0, 4, 4))
        self.last_update: List[float] = []
        self.hits: List[int] = []
        self.confirmed: List[bool] = []
        self.ids: List[Optional[int]] = []

    def __len__(self) -> int:
        return len(self.ids)

    def add(self, x: np.ndarray, p: np.ndarray, stamp: float, label: Optional[int]) -> int:
        """Append a tentative track (``x`` [4, 1], ``P`` [4, 4]) updated at ``stamp``; returns its index."""
        self.x = np.concatenate([self.x, x[None]])
        self.P = np.concatenate([self.P, p[None]])
        self.last_update.append(stamp)
        self.hits.append(1)
        self.confirmed.append(False)
        self.ids.append(label)
        return len(self.ids) - 1

    def keep(self, keep: List[bool]) -> None:
        """Drop the tracks whose entry of ``keep`` is False (the others keep their order)."""
        mask = np.array(keep, dtype=bool)
        self.x, self.P = self.x[mask], self.P[mask]
        for name in ("last_update", "hits", "confirmed", "ids"):
            setattr(self, name, [value for value, kept in zip(getattr(self, name), keep) if kept])

    def indices(self, confirmed: bool) -> List[int]:
        return [i for i, c in enumerate(self.confirmed) if c == confirmed]

    def states(self, indices: List[int], radius: float) -> List[AgentState]:
        """The :class:`AgentState` of the tracks at ``indices`` (their arrays copied once, all together)."""
        if not indices:
            return []
        x = self.x[indices, :, 0]  # [N, 4]
        p = self.P[indices]  # [N, 4, 4]
        return [
            AgentState(id=int(self.ids[track]), position=x[i, 0:2], velocity=x[i, 2:4], radius=radius,
                       position_covariance=p[i, 0:2, 0:2], velocity_covariance=p[i, 2:4, 2:4])
            for i, track in enumerate(indices)
        ]


class MultiTargetTracker:
    """Constant-velocity Kalman tracker of pedestrians; see the module docstring for the behaviour.

    ``config``: a mapping validated by :data:`TRACKER_SCHEMA` (None: the defaults). Both update methods
    return an :class:`AgentSnapshot` of the confirmed tracks at ``stamp``, sorted by id, each an
    :class:`AgentState` with position [2], velocity [2], their covariances [2, 2] and the configured
    radius.
    """

    def __init__(self, config: Optional[Mapping[str, Any]] = None) -> None:
        self.config = TRACKER_SCHEMA.validate(config, where="tracker")
        self._gate = chi2_gate(self.config["gate_probability"])
        self._measurement_noise = kalman.measurement_noise(self.config["measurement_noise_std"])
        #: Throttle of this tracker's warnings (kept across :meth:`reset`).
        self.warnings = LogThrottle(LOGGER, period=WARNING_PERIOD)
        self.reset()

    @classmethod
    def from_yaml(cls, path: Union[str, os.PathLike]) -> MultiTargetTracker:
        """A tracker configured by a YAML file (``config/tracker.yaml``)."""
        return cls(load_validated(path, TRACKER_SCHEMA))

    def reset(self) -> None:
        """Forget all tracks, the last stamp, the input kind and the counts (ids keep increasing)."""
        self._tracks = _Tracks()
        self._next_id = getattr(self, "_next_id", 0)
        self._last_stamp: Optional[float] = None
        self._mode: Optional[str] = None
        self._frame_id = "odom"
        self._counts = dict.fromkeys(DIAGNOSTIC_KEYS, 0)

    @property
    def diagnostics(self) -> Dict[str, int]:
        """Counts (:data:`DIAGNOSTIC_KEYS`) plus the current ``confirmed_tracks`` and ``tentative_tracks``."""
        counts = dict(self._counts)
        counts["confirmed_tracks"] = sum(self._tracks.confirmed)
        counts["tentative_tracks"] = len(self._tracks) - counts["confirmed_tracks"]
        return counts

    @property
    def last_stamp(self) -> Optional[float]:
        """Stamp of the last processed message (s), None before the first."""
        return self._last_stamp

    def snapshot(self) -> AgentSnapshot:
        """The confirmed tracks at the last processed stamp (an empty snapshot at 0 before any)."""
        radius = self.config["agent_radius"]
        ids = self._tracks.ids
        agents = self._tracks.states(sorted(self._tracks.indices(True), key=lambda i: ids[i]), radius)
        return AgentSnapshot(stamp=self._last_stamp if self._last_stamp is not None else 0.0,
                             agents=agents, frame_id=self._frame_id)

    def update_labelled(self, stamp: float, ids, positions, frame_id: str = "odom") -> AgentSnapshot:
        """Process detections with known identities: ``ids`` [N] int, ``positions`` [N, 2] m at ``stamp`` s."""
        clean = detections.clean(positions, ids)
        return self._process(stamp, clean, LABELLED, frame_id)

    def update_unlabelled(self, stamp: float, positions, frame_id: str = "odom") -> AgentSnapshot:
        """Process anonymous detections ``positions`` [N, 2] m at ``stamp`` s (gating + GNN association)."""
        clean = detections.clean(positions)
        return self._process(stamp, clean, UNLABELLED, frame_id)

    # -- one message ---------------------------------------------------------------------------

    def _process(self, stamp: float, clean: detections.CleanDetections, mode: str, frame_id: str) -> AgentSnapshot:
        if self._mode is not None and mode != self._mode:
            raise ValueError(
                "this tracker has processed %s detections; use another instance for %s ones" % (self._mode, mode)
            )
        try:
            stamp = float(stamp)
        except (TypeError, ValueError):
            raise ValueError("stamp must be a number of seconds, got %r" % (stamp,)) from None
        if not math.isfinite(stamp):
            self._counts["invalid_stamps"] += 1
            self.warnings.warning("invalid_stamp", "tracker: ignoring a message with a non-finite stamp %r", stamp)
            return self.snapshot()
        if self._last_stamp is not None and stamp <= self._last_stamp:
            self._counts["out_of_order"] += 1
            self.warnings.warning(
                "out_of_order", "tracker: ignoring a message stamped %.6f, not newer than the last one (%.6f)",
                stamp, self._last_stamp,
            )
            return self.snapshot()
        self._mode = mode
        self._frame_id = frame_id
        self._counts["messages"] += 1
        self._counts["detections"] += clean.positions.shape[0]
        if clean.nonfinite:
            self._counts["dropped_nonfinite"] += clean.nonfinite
            self.warnings.warning(
                "nonfinite", "tracker: dropped %d detection(s) with a non-finite position", clean.nonfinite
            )
        if clean.duplicates:
            self._counts["duplicates"] += clean.duplicates
            self.warnings.warning(
                "duplicates", "tracker: %d repeated id(s) in one message, kept the first detection of each",
                clean.duplicates,
            )

        self._predict(stamp)
        if mode == LABELLED:
            matched, unmatched_positions, unmatched_labels = self._match_labelled(clean)
        else:
            matched, unmatched_positions = self._match_unlabelled(clean.positions)
            unmatched_labels = [None] * len(unmatched_positions)
        self._correct(matched, stamp)
        self._retire_missed(stamp, {index for index, _ in matched})
        for position, label in zip(unmatched_positions, unmatched_labels):
            self._start_track(position, stamp, label)
        self._last_stamp = stamp
        return self.snapshot()

    def _predict(self, stamp: float) -> None:
        if self._last_stamp is None or not self._tracks:
            return
        dt = stamp - self._last_stamp
        tracks = self._tracks
        tracks.x, tracks.P = kalman.predict(tracks.x, tracks.P, kalman.transition(dt),
                                            kalman.process_noise(dt, self.config["process_noise_std"]))

    def _match_labelled(self, clean: detections.CleanDetections):
        by_label = {label: index for index, label in enumerate(self._tracks.ids)}
        matched, new_positions, new_labels = [], [], []
        for label, position in zip(clean.ids.tolist(), clean.positions):
            index = by_label.get(label)
            if index is None:
                new_positions.append(position)
                new_labels.append(label)
            else:
                matched.append((index, position))
        return matched, new_positions, new_labels

    def _match_unlabelled(self, positions: np.ndarray):
        """Confirmed tracks pick first, tentative tracks share the leftovers: a newborn track's wide
        covariance must not let it steal the detections of an established one (which would coast
        while the newborn grows into a duplicate)."""
        matched = []
        free = np.arange(positions.shape[0])
        for confirmed in (True, False):
            rows = self._tracks.indices(confirmed)
            if not rows or free.size == 0:
                continue
            predicted = self._tracks.x[rows, 0:2, 0]
            innovation = self._tracks.P[rows, 0:2, 0:2] + self._measurement_noise
            costs = association.squared_mahalanobis(predicted, innovation, positions[free])
            pairs, _, unmatched = association.assign(costs, self._gate)
            matched.extend((rows[r], positions[free[c]]) for r, c in pairs)
            free = free[unmatched]
        return matched, [positions[c] for c in free]

    def _correct(self, matched, stamp: float) -> None:
        """Update the tracks of ``matched`` ((index, position [2]) pairs) with their detections at ``stamp``; tracks
        are confirmed in the order of ``matched`` (the order their ids are drawn in)."""
        if not matched:
            return
        tracks = self._tracks
        indices = [index for index, _ in matched]
        x, p = kalman.update(tracks.x[indices], tracks.P[indices],
                             np.array([position for _, position in matched], dtype=float), self._measurement_noise)
        tracks.x[indices], tracks.P[indices] = x, p
        for index in indices:
            tracks.last_update[index] = stamp
            tracks.hits[index] += 1
            if not tracks.confirmed[index] and tracks.hits[index] >= self.config["confirmation_hits"]:
                self._confirm(index)

    def _confirm(self, index: int) -> None:
        tracks = self._tracks
        tracks.confirmed[index] = True
        if tracks.ids[index] is None:
            tracks.ids[index] = self._next_id
            self._next_id += 1
        self._counts["births"] += 1

    def _retire_missed(self, stamp: float, updated) -> None:
        timeout = self.config["deletion_timeout"]
        tracks = self._tracks
        keep = [True] * len(tracks)
        for index in range(len(tracks)):
            if index in updated:
                continue
            if not tracks.confirmed[index]:
                keep[index] = False
                self._counts["tentative_discarded"] += 1
            elif stamp - tracks.last_update[index] > timeout:
                keep[index] = False
                self._counts["deletions"] += 1
        if not all(keep):
            tracks.keep(keep)

    def _start_track(self, position: np.ndarray, stamp: float, label: Optional[int]) -> None:
        x, p = kalman.initial_state(position, self.config["measurement_noise_std"], self.config["initial_velocity_std"])
        index = self._tracks.add(x, p, stamp, label)
        if self.config["confirmation_hits"] <= 1:
            self._confirm(index)

    def __repr__(self) -> str:
        counts = self.diagnostics
        return "MultiTargetTracker(%d confirmed, %d tentative, last stamp %r)" % (
            counts["confirmed_tracks"], counts["tentative_tracks"], self._last_stamp
        )

