"""Pedestrian tracking: constant-velocity Kalman filters (filterpy) with gated GNN association.

Usage::

    from dra_mppi_ros.tracking import MultiTargetTracker, TRACKER_SCHEMA
    tracker = MultiTargetTracker.from_yaml("config/tracker.yaml")   # or MultiTargetTracker(dict)
    snapshot = tracker.update_unlabelled(stamp, positions)          # positions [N, 2] m
    snapshot = tracker.update_labelled(stamp, ids, positions)       # ids [N] int (motion capture)
    tracker.diagnostics                                             # counts of dropped input, births, ...

Each update returns an :class:`~dra_mppi_ros.types.AgentSnapshot` of the confirmed tracks.
"""

from __future__ import annotations

from dra_mppi_ros.tracking.config import TRACKER_SCHEMA, chi2_gate
from dra_mppi_ros.tracking.tracker import DIAGNOSTIC_KEYS, MultiTargetTracker

__all__ = ["DIAGNOSTIC_KEYS", "MultiTargetTracker", "TRACKER_SCHEMA", "chi2_gate"]
