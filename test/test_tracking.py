"""Tracker behaviour on synthetic pedestrians: accuracy, association, life cycle, configuration."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.tracking import TRACKER_SCHEMA, MultiTargetTracker, chi2_gate
from dra_mppi_ros.tracking.association import assign, squared_mahalanobis

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RATE = 20.0
DT = 1.0 / RATE
NOISE = 0.05


def walkers(rng, count, spacing=6.0, max_speed=1.8):
    """Start positions on a grid ``spacing`` m apart and random velocities [count, 2]."""
    side = int(np.ceil(np.sqrt(count)))
    grid = np.array([(i % side, i // side) for i in range(count)], dtype=float) * spacing
    heading = rng.uniform(-np.pi, np.pi, count)
    speed = rng.uniform(0.3, max_speed, count)
    return grid, np.stack([np.cos(heading), np.sin(heading)], axis=1) * speed[:, None]


def nearest(snapshot, point):
    agents = snapshot.agents
    distances = [np.linalg.norm(a.position - point) for a in agents]
    return agents[int(np.argmin(distances))]


@pytest.mark.parametrize("labelled", [True, False])
def test_velocity_rmse_after_one_second_of_noisy_positions(labelled):
    rng = np.random.default_rng(7)
    count = 60
    start, velocity = walkers(rng, count)
    tracker = MultiTargetTracker()
    ids = np.arange(count)
    for k in range(int(RATE) + 1):  # t = 0 .. 1 s
        truth = start + velocity * k * DT
        measured = truth + rng.normal(0.0, NOISE, truth.shape)
        if labelled:
            snapshot = tracker.update_labelled(k * DT, ids, measured)
        else:
            snapshot = tracker.update_unlabelled(k * DT, measured)
    assert len(snapshot.agents) == count
    errors = np.array([nearest(snapshot, truth[i]).velocity - velocity[i] for i in range(count)])
    rmse = np.sqrt(np.mean(np.sum(errors ** 2, axis=1)))
    assert rmse < 0.1, rmse
    if labelled:
        assert [a.id for a in snapshot.agents] == list(range(count))


def _crossing_pair(kind, speed):
    """Two pedestrians whose closest approach is 0.8 m, as functions of time -> [2, 2]."""
    if kind == "head_on":
        def positions(t):
            return np.array([[-4.0 + speed * t, 0.0], [4.0 - speed * t, 0.8]])
    else:  # perpendicular: the second reaches the crossing point 0.8*sqrt(2)/speed s later
        lag = 0.8 * np.sqrt(2.0)

        def positions(t):
            return np.array([[-4.0 + speed * t, 0.0], [0.0, -4.0 - lag + speed * t]])
    return positions


@pytest.mark.parametrize("kind", ["head_on", "perpendicular"])
def test_no_id_switch_when_two_pedestrians_cross_at_0_8_m(kind):
    switches = 0
    for seed in range(15):
        rng = np.random.default_rng(seed)
        speed = rng.uniform(0.8, 1.8)
        positions = _crossing_pair(kind, speed)
        times = np.arange(0.0, 9.0 / speed, DT)
        closest = min(np.linalg.norm(np.subtract(*positions(t))) for t in times)
        assert 0.79 <= closest <= 0.81
        tracker = MultiTargetTracker()
        first_ids = None
        for t in times:
            truth = positions(t)
            measured = truth + rng.normal(0.0, NOISE, truth.shape)
            order = rng.permutation(2)  # detections arrive in no particular order
            snapshot = tracker.update_unlabelled(t, measured[order])
            if len(snapshot.agents) < 2:
                continue
            assert len(snapshot.agents) == 2
            ids = [nearest(snapshot, truth[i]).id for i in range(2)]
            if first_ids is None:
                first_ids = ids
            switches += ids != first_ids
        assert first_ids is not None and first_ids[0] != first_ids[1]
        assert tracker.diagnostics["births"] == 2
    assert switches == 0


def test_long_run_in_a_crowd_gives_one_stable_track_per_pedestrian():
    """20 pedestrians in lanes 0.8 m apart (alternate lanes opposite) for 25 s: rare gate misses must
    not grow into duplicate tracks, and no id changes hands."""
    rng = np.random.default_rng(4)
    count, lanes = 20, 8
    lane = np.arange(count) % lanes
    start = np.stack([(np.arange(count) // lanes) * 4.0 + rng.uniform(0, 2, lanes)[lane], -2.8 + 0.8 * lane], axis=1)
    velocity = np.stack([rng.uniform(0.8, 1.8, lanes)[lane] * np.where(lane % 2 == 0, 1.0, -1.0),
                         np.zeros(count)], axis=1)
    tracker = MultiTargetTracker()
    owners = {}
    for k in range(500):
        truth = start + velocity * k * DT
        measured = truth + rng.normal(0.0, NOISE, truth.shape)
        snapshot = tracker.update_unlabelled(k * DT, measured[rng.permutation(count)])
        if k >= 3:
            assert len(snapshot.agents) == count
            for i in range(count):
                assert owners.setdefault(i, nearest(snapshot, truth[i]).id) == nearest(snapshot, truth[i]).id
    assert tracker.diagnostics["births"] == count and tracker.diagnostics["deletions"] == 0


def test_newborn_track_does_not_steal_the_detections_of_a_confirmed_one():
    """An outlier outside the gate starts a tentative track; the next detections lie inside the
    confirmed track's gate but nearer (in Mahalanobis terms) to the wide newborn. They belong to the
    confirmed track: no duplicate is born and the confirmed track follows them."""
    tracker = MultiTargetTracker()
    for k in range(40):
        tracker.update_unlabelled(k * DT, [[0.0, 0.0]])
    tracker.update_unlabelled(40 * DT, [[0.4, 0.0]])  # d² ≈ 49 > 13.8: a new tentative track
    assert tracker.diagnostics["tentative_tracks"] == 1
    for k in range(41, 45):
        snapshot = tracker.update_unlabelled(k * DT, [[0.2, 0.0]])  # d² ≈ 12 to the confirmed track
    assert tracker.diagnostics["births"] == 1 and tracker.diagnostics["tentative_discarded"] == 1
    (agent,) = snapshot.agents
    assert agent.id == 0 and agent.position[0] > 0.1


def test_track_deleted_after_timeout_and_returning_pedestrian_gets_new_id():
    config = {"deletion_timeout": 0.5, "confirmation_hits": 3}
    tracker = MultiTargetTracker(config)
    for k in range(10):
        snapshot = tracker.update_unlabelled(k * DT, [[1.0 + k * DT, 2.0]])
    (first,) = snapshot.agents
    # Gone after k = 9: empty messages age the track; it coasts until the timeout, then disappears.
    for k in range(10, 19):  # up to 0.45 s without an update
        snapshot = tracker.update_unlabelled(k * DT, np.zeros((0, 2)))
        assert [a.id for a in snapshot.agents] == [first.id]
        assert snapshot.agents[0].position[0] == pytest.approx(1.0 + k * DT, abs=0.05)  # coasting forward
    snapshot = tracker.update_unlabelled(21 * DT, [])  # 0.6 s without an update
    assert snapshot.agents == []
    assert tracker.diagnostics["deletions"] == 1
    # Back at the same place: tentative for two messages, then a new id.
    back = [tracker.update_unlabelled(k * DT, [[1.0 + k * DT, 2.0]]) for k in range(22, 25)]
    assert [len(s.agents) for s in back] == [0, 0, 1]
    assert back[-1].agents[0].id > first.id
    assert tracker.diagnostics["births"] == 2


def test_tentative_track_confirmed_after_m_hits_and_discarded_at_a_miss():
    tracker = MultiTargetTracker({"confirmation_hits": 4})
    published = [len(tracker.update_unlabelled(0.1 * k, [[0.0, 0.0]]).agents) for k in range(5)]
    assert published == [0, 0, 0, 1, 1]
    # A lone detection far away starts a tentative track that dies with its first miss.
    tracker.update_unlabelled(0.5, [[0.0, 0.0], [10.0, 10.0]])
    assert tracker.diagnostics["tentative_tracks"] == 1
    tracker.update_unlabelled(0.6, [[0.0, 0.0]])
    assert tracker.diagnostics["tentative_tracks"] == 0
    assert tracker.diagnostics["tentative_discarded"] == 1
    assert tracker.diagnostics["births"] == 1


def test_ids_are_never_reused_and_increase():
    tracker = MultiTargetTracker({"confirmation_hits": 1, "deletion_timeout": 0.1})
    seen = []
    t = 0.0
    for episode in range(4):
        seen.append(tracker.update_unlabelled(t, [[episode * 1.0, 0.0]]).agents[0].id)
        t += 1.0
        assert tracker.update_unlabelled(t, []).agents == []
        t += 1.0
    assert seen == sorted(seen) and len(set(seen)) == 4


def test_labelled_tracks_keep_their_labels_and_match_a_reference_kalman_filter():
    """Variable dt, labelled input: the state equals a textbook constant-velocity KF run by hand."""
    config = TRACKER_SCHEMA.validate({"confirmation_hits": 1})
    tracker = MultiTargetTracker(config)
    rng = np.random.default_rng(3)
    stamps = np.cumsum(rng.uniform(0.02, 0.1, 15))
    zs = np.stack([0.5 + 1.2 * stamps, -1.0 + 0.3 * stamps], axis=1) + rng.normal(0, NOISE, (15, 2))
    sa, sm, sv = config["process_noise_std"], config["measurement_noise_std"], config["initial_velocity_std"]
    x = np.array([zs[0, 0], zs[0, 1], 0.0, 0.0])
    p = np.diag([sm ** 2, sm ** 2, sv ** 2, sv ** 2])
    h = np.hstack([np.eye(2), np.zeros((2, 2))])
    for k, (stamp, z) in enumerate(zip(stamps, zs)):
        snapshot = tracker.update_labelled(stamp, [42], [z])
        if k > 0:
            dt = stamp - stamps[k - 1]
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            g = np.array([0.5 * dt ** 2, dt])
            q1 = np.outer(g, g) * sa ** 2  # per axis, [pos, vel]
            q = np.zeros((4, 4))
            q[np.ix_([0, 2], [0, 2])] = q1
            q[np.ix_([1, 3], [1, 3])] = q1
            x = f @ x
            p = f @ p @ f.T + q
            s = h @ p @ h.T + sm ** 2 * np.eye(2)
            gain = p @ h.T @ np.linalg.inv(s)
            x = x + gain @ (z - h @ x)
            p = (np.eye(4) - gain @ h) @ p
        (agent,) = snapshot.agents
        assert agent.id == 42
        np.testing.assert_allclose(agent.position, x[:2], atol=1e-9)
        np.testing.assert_allclose(agent.velocity, x[2:], atol=1e-9)
        np.testing.assert_allclose(agent.position_covariance, p[:2, :2], atol=1e-9)
        np.testing.assert_allclose(agent.velocity_covariance, p[2:, 2:], atol=1e-9)
    assert agent.radius == config["agent_radius"]


def test_labelled_tracks_are_sorted_and_confirmed_per_label():
    tracker = MultiTargetTracker({"confirmation_hits": 2})
    tracker.update_labelled(0.0, [7, 3], [[0, 0], [5, 5]])
    snapshot = tracker.update_labelled(0.05, [3, 7, 9], [[5, 5], [0, 0], [9, 9]])
    assert [a.id for a in snapshot.agents] == [3, 7]
    snapshot = tracker.update_labelled(0.1, [9, 3], [[9, 9], [5, 5]])
    assert [a.id for a in snapshot.agents] == [3, 7, 9]  # 7 coasts


def test_association_prefers_the_globally_cheapest_matching():
    costs = np.array([[1.0, 2.0], [1.5, 50.0]])
    pairs, rows, cols = assign(costs, gate=10.0)
    assert sorted(pairs) == [(0, 1), (1, 0)] and rows == [] and cols == []  # greedy would pick (0, 0)
    pairs, rows, cols = assign(np.array([[1.0, 20.0], [30.0, 40.0]]), gate=10.0)
    assert pairs == [(0, 0)] and rows == [1] and cols == [1]
    pairs, rows, cols = assign(np.zeros((0, 3)), gate=1.0)
    assert pairs == [] and cols == [0, 1, 2]


def test_squared_mahalanobis_matches_direct_formula():
    rng = np.random.default_rng(0)
    predicted = rng.normal(size=(3, 2))
    root = rng.normal(size=(3, 2, 2))
    covariances = root @ root.transpose(0, 2, 1) + 0.1 * np.eye(2)
    detections = rng.normal(size=(4, 2))
    costs = squared_mahalanobis(predicted, covariances, detections)
    for t in range(3):
        for d in range(4):
            y = detections[d] - predicted[t]
            assert costs[t, d] == pytest.approx(y @ np.linalg.solve(covariances[t], y))
    assert chi2_gate(0.999) == pytest.approx(13.8155, abs=1e-3)


def test_gate_rejects_far_detection_as_a_new_track():
    tracker = MultiTargetTracker({"confirmation_hits": 1})
    for k in range(10):
        tracker.update_unlabelled(k * DT, [[k * DT, 0.0]])
    snapshot = tracker.update_unlabelled(10 * DT, [[10 * DT, 1.5]])  # 1.5 m off: outside the gate
    assert len(snapshot.agents) == 2
    assert snapshot.agents[0].position[1] == pytest.approx(0.0, abs=0.02)


def test_config_file_loads_and_unknown_keys_are_rejected():
    path = os.path.join(ROOT, "config", "tracker.yaml")  # the schema's rendering (test_config_render)
    assert MultiTargetTracker.from_yaml(path).config == TRACKER_SCHEMA.defaults()
    with pytest.raises(ConfigError, match="gate_probabilty"):
        MultiTargetTracker({"gate_probabilty": 0.99})
    with pytest.raises(ConfigError, match="confirmation_hits"):
        MultiTargetTracker({"confirmation_hits": 0})


def test_a_pedestrian_turning_round_keeps_its_track():
    """A pedestrian who turns round (1 m/s -> -1 m/s within 1 s, the simulator's relaxation time of 0.5 s at a
    goal) and one who turns onto the diagonal keep their tracks: with the old gate (0.999, chi^2 13.8) the
    constant-velocity filter's lag left the gate and the pedestrian was tracked anew, and a new track's forecast
    starts from velocity 0 (docs/results/sweep.md, round 6: 38 tracks for 15 pedestrians in the circle
    crossing)."""
    rng = np.random.default_rng(11)
    for turned in (np.array([-1.0, 0.0]), np.array([1.0, 1.0]) / math.sqrt(2.0)):
        tracker = MultiTargetTracker()
        position, velocity = np.array([0.0, 0.0]), np.array([1.0, 0.0])
        for k in range(200):
            target = velocity if k < 60 else turned
            velocity = velocity + (target - velocity) * DT / 0.5  # relaxation towards the new direction
            position = position + velocity * DT
            snapshot = tracker.update_unlabelled(k * DT, [position + rng.normal(0.0, NOISE, 2)])
        assert tracker.diagnostics["births"] == 1
        (agent,) = snapshot.agents
        np.testing.assert_allclose(agent.velocity, turned, atol=0.3)
