"""The tracker survives bad input: dropped and counted, ignored with a warning, or a clear ValueError."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from dra_mppi_ros.tracking import MultiTargetTracker

DT = 0.05


def confirmed_tracker(kind="unlabelled"):
    tracker = MultiTargetTracker({"confirmation_hits": 2, "deletion_timeout": 0.3})
    for k in range(5):
        if kind == "labelled":
            tracker.update_labelled(k * DT, [1, 2], [[k * DT, 0.0], [0.0, 3.0]])
        else:
            tracker.update_unlabelled(k * DT, [[k * DT, 0.0], [0.0, 3.0]])
    return tracker


def states(snapshot):
    return [(a.id, a.position.tolist(), a.velocity.tolist()) for a in snapshot.agents]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_positions_are_dropped_and_counted(bad):
    tracker = confirmed_tracker()
    snapshot = tracker.update_unlabelled(5 * DT, [[5 * DT, bad], [0.0, 3.0], [bad, bad]])
    assert tracker.diagnostics["dropped_nonfinite"] == 2
    assert len(snapshot.agents) == 2
    for agent in snapshot.agents:
        assert np.all(np.isfinite(agent.position)) and np.all(np.isfinite(agent.velocity))
        assert np.all(np.isfinite(agent.position_covariance))
    assert tracker.diagnostics["tentative_tracks"] == 0  # nothing was born from the NaNs


def test_nonfinite_labelled_position_is_dropped():
    tracker = confirmed_tracker("labelled")
    snapshot = tracker.update_labelled(5 * DT, [1, 2], [[np.nan, 0.0], [0.0, 3.0]])
    assert tracker.diagnostics["dropped_nonfinite"] == 1
    assert [a.id for a in snapshot.agents] == [1, 2]
    assert np.all(np.isfinite(snapshot.agents[0].position))


@pytest.mark.parametrize("stamp", [4 * DT, 2 * DT])
def test_out_of_order_or_repeated_stamp_is_ignored_with_a_warning(stamp, caplog):
    tracker = confirmed_tracker()
    before = states(tracker.snapshot())
    with caplog.at_level(logging.WARNING, logger="dra_mppi_ros.tracking"):
        snapshot = tracker.update_unlabelled(stamp, [[9.0, 9.0]])
    assert "not newer" in caplog.text
    assert tracker.diagnostics["out_of_order"] == 1
    assert states(snapshot) == before and snapshot.stamp == pytest.approx(4 * DT)
    assert tracker.diagnostics["tentative_tracks"] == 0
    # The next message in order is processed as usual.
    assert len(tracker.update_unlabelled(5 * DT, [[5 * DT, 0.0], [0.0, 3.0]]).agents) == 2


def test_nonfinite_stamp_is_ignored_with_a_warning(caplog):
    tracker = confirmed_tracker()
    with caplog.at_level(logging.WARNING, logger="dra_mppi_ros.tracking"):
        snapshot = tracker.update_unlabelled(float("nan"), [[0.0, 0.0]])
    assert tracker.diagnostics["invalid_stamps"] == 1 and len(snapshot.agents) == 2
    assert "non-finite stamp" in caplog.text


def test_empty_messages_age_tracks_until_deleted():
    tracker = confirmed_tracker()
    assert len(tracker.update_unlabelled(6 * DT, np.empty((0, 2))).agents) == 2  # 0.1 s: coasting
    assert len(tracker.update_unlabelled(8 * DT, []).agents) == 2  # 0.2 s
    assert tracker.update_unlabelled(12 * DT, []).agents == []  # 0.4 s > timeout 0.3 s
    assert tracker.diagnostics["deletions"] == 2
    labelled = confirmed_tracker("labelled")
    assert labelled.update_labelled(12 * DT, [], []).agents == []


def test_duplicate_id_keeps_the_first_detection_and_warns(caplog):
    tracker = confirmed_tracker("labelled")
    with caplog.at_level(logging.WARNING, logger="dra_mppi_ros.tracking"):
        snapshot = tracker.update_labelled(5 * DT, [1, 1, 2], [[5 * DT, 0.0], [50.0, 50.0], [0.0, 3.0]])
    assert "repeated id" in caplog.text
    assert tracker.diagnostics["duplicates"] == 1
    assert [a.id for a in snapshot.agents] == [1, 2]
    assert snapshot.agents[0].position[0] == pytest.approx(5 * DT, abs=0.05)


@pytest.mark.parametrize(
    "positions",
    [[[1.0, 2.0, 3.0]], [1.0, 2.0], [[[1.0, 2.0]]], [["a", "b"]], "nonsense"],
)
def test_wrong_position_shapes_raise_value_error_and_change_nothing(positions):
    tracker = confirmed_tracker()
    before = states(tracker.snapshot()), tracker.diagnostics
    with pytest.raises(ValueError, match="positions"):
        tracker.update_unlabelled(5 * DT, positions)
    assert (states(tracker.snapshot()), tracker.diagnostics) == before


@pytest.mark.parametrize("ids", [[1], [1, 2, 3], [[1, 2]], [1.5, 2.0], ["a", "b"]])
def test_bad_ids_raise_value_error(ids):
    tracker = confirmed_tracker("labelled")
    with pytest.raises(ValueError, match="ids"):
        tracker.update_labelled(5 * DT, ids, [[0.0, 0.0], [0.0, 3.0]])
    assert len(tracker.update_labelled(5 * DT, [1.0, 2.0], [[5 * DT, 0.0], [0.0, 3.0]]).agents) == 2


def test_bad_stamp_type_and_mixed_input_kinds_raise_value_error():
    tracker = confirmed_tracker()
    with pytest.raises(ValueError, match="stamp"):
        tracker.update_unlabelled("soon", [[0.0, 0.0]])
    with pytest.raises(ValueError, match="unlabelled"):
        tracker.update_labelled(1.0, [1], [[0.0, 0.0]])
    tracker.reset()
    assert tracker.update_labelled(1.0, [1], [[0.0, 0.0]]).agents == []


def test_large_time_gap_and_many_detections_stay_finite():
    tracker = MultiTargetTracker({"confirmation_hits": 1, "deletion_timeout": 1e6})
    rng = np.random.default_rng(0)
    tracker.update_unlabelled(0.0, rng.uniform(-5, 5, (30, 2)))
    snapshot = tracker.update_unlabelled(1e4, rng.uniform(-5, 5, (30, 2)))
    assert len(snapshot.agents) == 30 and tracker.diagnostics["births"] == 30  # all re-associated
    for agent in snapshot.agents:
        assert np.all(np.isfinite(agent.position)) and np.all(np.isfinite(agent.velocity_covariance))
