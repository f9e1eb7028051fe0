"""The stacked Kalman equations of :mod:`dra_mppi_ros.tracking.kalman` give filterpy's results bit for bit."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from dra_mppi_ros.tracking import kalman

MEASUREMENT_STD, VELOCITY_STD, ACCELERATION_STD = 0.05, 1.5, 0.5


def filterpy_filter(position) -> KalmanFilter:
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x, kf.P = kalman.initial_state(position, MEASUREMENT_STD, VELOCITY_STD)
    kf.H = kalman.MEASUREMENT_MATRIX.copy()
    kf.R = kalman.measurement_noise(MEASUREMENT_STD)
    return kf


def test_stacked_predict_and_update_equal_filterpy_bit_for_bit():
    rng = np.random.default_rng(11)
    noise = kalman.measurement_noise(MEASUREMENT_STD)
    for _ in range(20):
        count = int(rng.integers(1, 16))
        positions = rng.normal(0.0, 5.0, (count, 2))
        filters = [filterpy_filter(p) for p in positions]
        states = [kalman.initial_state(p, MEASUREMENT_STD, VELOCITY_STD) for p in positions]
        x, p = np.stack([s[0] for s in states]), np.stack([s[1] for s in states])
        for _ in range(15):
            dt = float(rng.uniform(0.01, 0.2))
            transition, process = kalman.transition(dt), kalman.process_noise(dt, ACCELERATION_STD)
            for kf in filters:
                kf.predict(F=transition, Q=process)
            x, p = kalman.predict(x, p, transition, process)
            updated = np.flatnonzero(rng.random(count) < 0.8)  # some tracks miss their detection
            z = positions + rng.normal(0.0, 0.5, (count, 2))
            for i in updated:
                filters[i].update(z[i])
            if updated.size:
                x[updated], p[updated] = kalman.update(x[updated], p[updated], z[updated], noise)
            for i, kf in enumerate(filters):
                assert np.array_equal(kf.x, x[i]) and np.array_equal(kf.P, p[i])
