"""Calibrated forecast uncertainty: per-horizon-step covariances learnt online from the predictor's own errors.

Why. The paper's noise model (:mod:`.noise_model`) gives step i the covariance ``(i + 1) dt^2 s^2 I``; with
``s = 0.3`` m/s that is a standard deviation of 0.06 m one step (0.2 s) ahead. Pedestrians of the simulator
(social force) and real ones deviate much more: the one-step forecast of the pedestrians that collided with the
robot missed them by 0.1-0.3 m (external measurement), and the scorer's coverage of the paper model's 95 % region on
the 12-pedestrian corridor (tracker on) is about 80 % at step 1 and 36 % at step 20 (``scripts/score_bags``,
forecast calibration table). A CP computed from such forecasts is not evidence of safety.

What (``uncertainty: calibrated``). A predictor sees every agent's track over time, so it can check each of its
own forecasts once the agent got there, and learn the error distribution per horizon step -- the approach of
conformal prediction for motion planning (Lindemann et al., "Safe Planning in Dynamic Environments using
Conformal Prediction", RA-L 2023: per-step nonconformity scores of the prediction errors; Dixit et al.,
"Adaptive Conformal Prediction for Motion Planning among Dynamic Agents", L4DC 2023: the same online, so
that it follows a distribution shift; Gibbs & Candes, "Adaptive Conformal Inference Under Distribution
Shift", NeurIPS 2021). The planner's risk estimators need Gaussian mixtures, so the region keeps the
Gaussian shape and only its covariance is learnt:

1. **Residuals.** Each forecast made at ``s`` is stored; when the agent's track covers ``s + (k+1) dt`` (its
   tracked positions linearly interpolated, gaps up to ``max_gap``), the residual of step k is the tracked
   position minus the forecast mean (for a mixture: the mean of the mode nearest to the path so far, i.e. with
   the least squared error summed over the steps checked up to k -- the modes model the switch, the residual
   what is left; the nearest mode at step k alone would often be another mode than the one followed).
   Residuals are rotated into the agent's heading frame at forecast time (along-track
   errors, from speed changes, differ from cross-track ones, from steering); agents slower than ``min_speed``
   use the world frame. Residuals beyond ``max_residual_speed * elapsed + 0.5 m`` are tracking errors (an id
   swap), not motion, and are dropped.
2. **Covariance.** Per step, the second moment ``S_k`` (about zero: a bias widens the region) of the last
   ``window`` residuals, shrunk towards a prior with ``prior_weight`` pseudo-residuals:
   ``S_k = (n0 P_k + sum r r^T) / (n0 + n)``. Before any data the prior ``P_k`` is the paper's model
   (``noise_std``), so a new predictor starts as the paper's. As soon as two steps have ``min_samples``
   residuals, ``P_k`` is the error growth fitted to the steps that have data, per heading-frame axis
   ``alpha t + beta t^2`` (``t = (k + 1) dt``: a random walk plus a velocity error, the error model of a
   constant-velocity forecast, both terms >= 0): the far steps, checked only ``(k + 1) dt`` after their
   forecast, borrow the shape learnt at the near ones instead of the paper's.
   The residuals are taken against tracked, not true, positions, and a tracker smooths the white jitter of the
   motion out of them (a Kalman filter's estimate follows its own constant-velocity prediction): with the
   learnt covariance alone the 95 % region held 64 % of the true positions one step ahead (12-pedestrian
   corridor, tuning seeds 7000-7003), with the tracker's reported position covariance added 72 %. So the
   predictor adds both the tracker's position covariance and (``add_noise_model``, default on) the paper's
   noise model ``(i + 1) dt^2 s^2 I`` -- the motion noise that tracked data cannot show; it matters at the first
   steps only, where the learnt part is small.
3. **Conformal scale.** With ``n >= min_samples`` residuals, ``S_k`` is scaled by ``c_k = q / chi2_2(a)`` where
   ``q`` is the finite-sample conformal quantile (rank ``ceil((n + 1) a)``) of the residuals' squared Mahalanobis
   distances under ``S_k`` and ``a = coverage``: the level-``a`` ellipse then holds a fraction ``a`` of the recent
   residuals (split conformal on a sliding window; heavy tails give ``c_k > 1``). ``c_k`` is shrunk like ``S_k``,
   towards the count-weighted mean scale of the steps that have data.
4. **Interaction context** (Mondrian conformal prediction: calibrated per category, Vovk et al. 2005).
   Pedestrians close to another pedestrian deviate more (social forces act within 1-2 m, Helbing & Molnar
   1995): with ``interaction_distance > 0`` each forecast is labelled *close* or *free* by its agent's nearest
   neighbour at forecast time, each context has its own residuals, and its estimate is shrunk towards the
   pooled one (the pooled estimate is its prior). The robot is not in the predictor's input, so the context
   counts pedestrians only.

5. **Offline residuals** (``offline``: split conformal with a calibration set, Lindemann et al. 2023, beside the
   online window). A residual set recorded from earlier runs of the same crowd (:func:`write_residual_set`, made
   by ``scripts/calibrate_predictor`` from bags, robot or simulated) joins every estimate of steps 2-3 with a
   total weight of ``offline_weight`` windows per step and context: weighted second moments, a weighted
   conformal quantile. Why: the online window learns an error only after it happened, and a step-k error
   ``(k + 1) dt`` after its forecast; rare, synchronised events (every pedestrian of a circle crossing turning
   round at its goal at about the same time) are then always missing from the window when they matter (the
   circle crossings' 95 % regions held 76-87 % at steps 10 / 20 online only). The offline set holds them at the
   rate they occur, and a new run starts calibrated instead of with the paper's model. Measured (sweep.md,
   round 6): +4-5 points there, not the whole gap: a forecast whose track breaks is never checked, online or
   offline, and tracks broke where pedestrians turn (the tracker's gate was widened for that). Off by default.

The state is per predictor instance: the headless runner makes one predictor per run (each run learns from
its own start), the ROS predictor node one per process (it keeps learning over its sliding window; a clock
that jumps back clears the tracks and pending forecasts, not the learnt residuals). The predictor's
``predict`` is the only entry; it is called once per control step in both.
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, Mapping, NamedTuple, Optional, Tuple

import numpy as np

from dra_mppi_ros.configuration import ConfigError, config_path

#: Seconds (of snapshot stamps) between re-estimates of the covariances while forecasting (they change slowly: a
#: window holds seconds of residuals); :meth:`ResidualCalibrator.step_covariances` always re-estimates.
REFRESH_PERIOD = 0.5

#: Contexts of a forecast: index 0 free (no neighbour within ``interaction_distance``), 1 close.
FREE, CLOSE = 0, 1

#: The ``format`` entry of a residual set file (:func:`write_residual_set`).
RESIDUAL_SET_FORMAT = "dra_mppi_ros residual set 1"


def write_residual_set(path: str, *, predictor: str, horizon: int, dt: float, interaction_distance: float,
                       min_speed: float, contexts: np.ndarray, steps: np.ndarray, residuals: np.ndarray,
                       source: str = "") -> None:
    """Write residuals [Q, 2] (heading frame) of horizon ``steps`` [Q] (0-based) in ``contexts`` [Q] to ``path``
    (.npz), with what they depend on: the predictor whose forecast means they are taken against, ``horizon``,
    ``dt`` and the context / frame rules (``interaction_distance``, ``min_speed``); ``source``: free text."""
    contexts, steps = np.asarray(contexts, dtype=np.int8).reshape(-1), np.asarray(steps, dtype=np.int16).reshape(-1)
    residuals = np.asarray(residuals, dtype=np.float32).reshape(-1, 2)
    if not contexts.shape[0] == steps.shape[0] == residuals.shape[0]:
        raise ValueError("contexts, steps and residuals differ in length")
    with open(path, "wb") as stream:
        np.savez_compressed(stream, format=RESIDUAL_SET_FORMAT, predictor=str(predictor), horizon=int(horizon),
                            dt=float(dt), interaction_distance=float(interaction_distance),
                            min_speed=float(min_speed), contexts=contexts, steps=steps, residuals=residuals,
                            source=str(source))


def read_residual_set(path: str, *, predictor: Optional[str], horizon: int, dt: float,
                      interaction_distance: float, min_speed: float, key: str = "calibration.offline") -> Dict:
    """The residual set at ``path`` (as given, else ``config/<path>``) as ``{contexts, steps, residuals, source}``,
    checked against the predictor that is to use it; anything else raises ConfigError naming ``key`` and the
    file."""
    found = path if os.path.isfile(path) else None
    if found is None:
        try:
            found = config_path(path)
        except FileNotFoundError as exc:
            raise ConfigError("%s: %s" % (key, exc)) from None
    try:
        with np.load(found, allow_pickle=False) as data:
            values = {name: data[name] for name in data.files}
    except Exception as exc:  # not an npz, truncated, ...
        raise ConfigError("%s: %s is not a residual set (%s: %s)" % (key, found, type(exc).__name__, exc)) from None
    if str(values.get("format", "")) != RESIDUAL_SET_FORMAT:
        raise ConfigError("%s: %s is not a residual set (format %r, expected %r)"
                          % (key, found, str(values.get("format", "")), RESIDUAL_SET_FORMAT))
    expected = dict(horizon=int(horizon), dt=float(dt), interaction_distance=float(interaction_distance),
                    min_speed=float(min_speed))
    if predictor is not None:
        expected["predictor"] = str(predictor)
    for name, want in expected.items():
        have = values[name].item() if values[name].shape == () else values[name]
        same = abs(float(have) - want) <= 1e-9 if isinstance(want, float) else str(have) == str(want)
        if not same:
            raise ConfigError("%s: %s was made with %s = %r; this predictor has %r (run scripts/calibrate_predictor "
                              "again for this configuration)" % (key, found, name, have, want))
    contexts, steps = values["contexts"].astype(np.int64), values["steps"].astype(np.int64)
    residuals = values["residuals"].astype(float)
    contexts_allowed = 2 if interaction_distance > 0 else 1
    if (residuals.ndim != 2 or residuals.shape[1] != 2 or not contexts.shape[0] == steps.shape[0] == residuals.shape[0]
            or np.any((contexts < 0) | (contexts >= contexts_allowed)) or np.any((steps < 0) | (steps >= horizon))
            or not np.all(np.isfinite(residuals))):
        raise ConfigError("%s: %s: malformed residuals (shapes, context or step out of range, or non-finite values)"
                          % (key, found))
    return dict(contexts=contexts, steps=steps, residuals=residuals, source=str(values.get("source", "")),
                path=found)


class _Quantile(NamedTuple):
    """Per step [T]: the residuals' conformal quantile / chi2 (``empirical``), their (weighted) count ``n``, and
    whether the step has ``min_samples`` residuals (``enough``)."""

    empirical: np.ndarray
    n: np.ndarray
    enough: np.ndarray


class ResidualCalibrator:
    """Online per-step forecast covariances (module docstring). ``config``: the ``calibration`` section of
    :data:`~dra_mppi_ros.prediction.PREDICTOR_SCHEMA`; ``horizon`` T, ``dt`` s, ``noise_std`` the prior's s."""

    def __init__(self, horizon: int, dt: float, noise_std: float, config: Mapping[str, Any],
                 predictor: Optional[str] = None) -> None:
        self.horizon, self.dt = int(horizon), float(dt)
        self.window = int(config["window"])
        self.prior_weight = float(config["prior_weight"])
        self.min_samples = int(config["min_samples"])
        self.coverage = float(config["coverage"])
        self.interaction_distance = float(config["interaction_distance"])
        self.max_gap = float(config["max_gap"])
        self.max_residual_speed = float(config["max_residual_speed"])
        self.min_speed = float(config["min_speed"])
        self.contexts = 2 if self.interaction_distance > 0 else 1
        steps = np.arange(1, self.horizon + 1, dtype=float)
        #: The paper's model, the prior [T, 2, 2].
        self.prior = steps[:, None, None] * (self.dt * float(noise_std)) ** 2 * np.eye(2)
        self._chi2 = -2.0 * math.log(1.0 - self.coverage)  # chi-square(2) quantile of the coverage level
        # ring buffers of local-frame residuals per context and step
        self._residuals = np.zeros((self.contexts, self.horizon, self.window, 2))
        self._count = np.zeros((self.contexts, self.horizon), dtype=np.int64)
        self._head = np.zeros((self.contexts, self.horizon), dtype=np.int64)
        # the tracks: one row per observed stamp, one column per agent id (NaN where absent)
        self._stamps = np.zeros(0)
        self._positions = np.zeros((0, 0, 2))
        self._columns: Dict[int, int] = {}
        # pending forecasts, one row per (record call, agent): made at ``_f_stamp`` [R] for track column
        # ``_f_column`` [R]; ``_f_means`` [R, M, T, 2], ``_f_modes`` [R, M] (weight > 0), heading frames
        # ``_f_rotation`` [R, 2, 2] (columns along, across), ``_f_context`` [R], first unchecked step ``_f_next`` [R]
        self._f_stamp = np.zeros(0)
        self._f_column = np.zeros(0, dtype=np.int64)
        self._f_means: Optional[np.ndarray] = None
        self._f_modes: Optional[np.ndarray] = None
        self._f_rotation = np.zeros((0, 2, 2))
        self._f_context = np.zeros(0, dtype=np.int64)
        self._f_next = np.zeros(0, dtype=np.int64)
        self._f_sse = np.zeros((0, 0))  # [R, M] squared errors of each mode summed over the checked steps
        self._latest = -math.inf
        self._refreshed = -math.inf
        self._dirty = True
        self._covariances = np.broadcast_to(self.prior, (self.contexts,) + self.prior.shape).copy()
        self._scales = np.ones((self.contexts, self.horizon))
        self._context_of: Optional[np.ndarray] = None
        self._rotation_of: Optional[np.ndarray] = None
        #: Every residual pushed, when set to a list (``scripts/calibrate_predictor``): (contexts, steps, residuals).
        self.log: Optional[list] = None
        # the offline residual set (module docstring, step 5): [C, T, N, 2], valid [C, T, N], weight of each [C, T]
        self._offline = np.zeros((self.contexts, self.horizon, 0, 2))
        self._offline_valid = np.zeros((self.contexts, self.horizon, 0), dtype=bool)
        self._offline_weight = np.zeros((self.contexts, self.horizon))
        if config.get("offline") and float(config.get("offline_weight", 1.0)) > 0.0:  # weight 0: online only
            self._load_offline(read_residual_set(
                str(config["offline"]), predictor=predictor, horizon=self.horizon, dt=self.dt,
                interaction_distance=self.interaction_distance, min_speed=self.min_speed),
                float(config.get("offline_weight", 1.0)))

    def _load_offline(self, data: Mapping[str, Any], weight: float) -> None:
        contexts, steps, residuals = data["contexts"], data["steps"], data["residuals"]
        counts = np.zeros((self.contexts, self.horizon), dtype=np.int64)
        np.add.at(counts, (contexts, steps), 1)
        size = int(counts.max()) if counts.size else 0
        self._offline = np.zeros((self.contexts, self.horizon, size, 2))
        self._offline_valid = np.arange(size)[None, None, :] < counts[:, :, None]
        order = np.lexsort((steps, contexts))
        contexts, steps, residuals = contexts[order], steps[order], residuals[order]
        group = contexts * self.horizon + steps
        rank = np.arange(group.shape[0]) - np.searchsorted(group, group, side="left")
        self._offline[contexts, steps, rank] = residuals
        # each residual weighs weight * window / count: the set's total weight is weight windows per cell
        self._offline_weight = np.where(counts > 0, weight * self.window / np.maximum(counts, 1), 0.0)
        self._dirty = True
        self._refresh()

    # ---- state --------------------------------------------------------------------------------------------

    def residual_counts(self) -> np.ndarray:
        """Residuals held per context and step [C, T]."""
        return self._count.copy()

    def step_covariances(self) -> np.ndarray:
        """The calibrated covariances per context and step in the heading frame [C, T, 2, 2]."""
        self._refresh()
        return self._covariances.copy()

    def scales(self) -> np.ndarray:
        """The conformal scale ``c_k`` per context and step [C, T]."""
        self._refresh()
        return self._scales.copy()

    # ---- the predictor's calls ----------------------------------------------------------------------------

    def observe(self, stamp: float, ids: np.ndarray, positions: np.ndarray) -> None:
        """Add the tracked positions [N, 2] of ``ids`` at ``stamp`` and check every forecast step now covered."""
        stamp = float(stamp)
        if stamp < self._latest - 1e-9:  # the clock went back: tracks and pending forecasts belong to another time
            self._stamps, self._positions, self._columns = np.zeros(0), np.zeros((0, 0, 2)), {}
            self._keep_forecasts(np.zeros(self._f_stamp.shape[0], dtype=bool))
        if self._stamps.shape[0] and stamp <= self._stamps[-1] + 1e-9:
            return  # the same snapshot again
        self._latest = stamp
        for agent_id in ids.tolist():
            if agent_id not in self._columns:
                self._columns[agent_id] = len(self._columns)
        width = len(self._columns)
        if width > self._positions.shape[1]:
            grown = np.full((self._positions.shape[0], width, 2), np.nan)
            grown[:, :self._positions.shape[1]] = self._positions
            self._positions = grown
        row = np.full((1, width, 2), np.nan)
        if ids.shape[0]:
            row[0, [self._columns[i] for i in ids.tolist()]] = positions
        self._stamps = np.append(self._stamps, stamp)
        self._positions = np.concatenate([self._positions, row])
        self._check()
        self._keep_forecasts((self._f_next < self.horizon)
                             & (self._f_stamp + self.horizon * self.dt > stamp - self.max_gap))
        keep = self._stamps >= stamp - (self.horizon + 1) * self.dt - self.max_gap
        if not np.all(keep):
            self._stamps, self._positions = self._stamps[keep], self._positions[keep]
            self._compact()

    def _compact(self) -> None:
        """Drop the columns of agents neither in the kept rows nor in a pending forecast."""
        used = np.any(np.isfinite(self._positions[..., 0]), axis=0)
        used[self._f_column] = True
        if np.all(used):
            return
        new_index = np.cumsum(used) - 1
        self._positions = self._positions[:, used]
        self._columns = {i: int(new_index[c]) for i, c in self._columns.items() if used[c]}
        self._f_column = new_index[self._f_column]

    def _keep_forecasts(self, keep: np.ndarray) -> None:
        if np.all(keep):
            return
        self._f_stamp, self._f_column, self._f_rotation = self._f_stamp[keep], self._f_column[keep], \
            self._f_rotation[keep]
        self._f_context, self._f_next, self._f_sse = self._f_context[keep], self._f_next[keep], self._f_sse[keep]
        if self._f_means is not None:
            self._f_means, self._f_modes = self._f_means[keep], self._f_modes[keep]

    def covariances(self, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """World-frame covariances [N, T, 2, 2] for agents at ``positions`` / ``velocities`` [N, 2] (their context
        and heading are kept for :meth:`record`); re-estimated at most every :data:`REFRESH_PERIOD`."""
        if self._latest - self._refreshed >= REFRESH_PERIOD - 1e-9 or self._latest < self._refreshed:
            self._refresh()
        n = positions.shape[0]
        context = np.zeros(n, dtype=np.int64)
        if self.contexts > 1 and n > 1:
            distance = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
            np.fill_diagonal(distance, np.inf)
            context = (np.min(distance, axis=1) < self.interaction_distance).astype(np.int64)
        rotation = self._rotations(velocities)
        self._context_of, self._rotation_of = context, rotation
        local = self._covariances[context]  # [N, T, 2, 2]
        return np.einsum("nij,ntjk,nlk->ntil", rotation, local, rotation)

    def record(self, stamp: float, ids: np.ndarray, means: np.ndarray, weights: np.ndarray) -> None:
        """Store the forecast (``means`` [N, M, T, 2], ``weights`` [N, M]) made at ``stamp`` for later checking;
        call after :meth:`observe` and :meth:`covariances` on the same agents."""
        context, rotation = self._context_of, self._rotation_of
        self._context_of = self._rotation_of = None
        if context is None or context.shape[0] != ids.shape[0] or ids.shape[0] == 0:
            return
        if self._f_stamp.shape[0] and abs(self._f_stamp[-1] - stamp) <= 1e-9:
            return  # this snapshot was forecast already
        if any(i not in self._columns for i in ids.tolist()):
            return  # not observed first
        n = ids.shape[0]
        columns = np.array([self._columns[i] for i in ids.tolist()], dtype=np.int64)
        means = np.asarray(means, dtype=float)
        if self._f_means is None or self._f_means.shape[1:] != means.shape[1:]:
            self._f_means, self._f_modes = np.zeros((0,) + means.shape[1:]), np.zeros((0, means.shape[1]), bool)
            self._keep_forecasts(np.zeros(self._f_stamp.shape[0], dtype=bool))
        self._f_stamp = np.append(self._f_stamp, np.full(n, float(stamp)))
        self._f_column = np.append(self._f_column, columns)
        self._f_means = np.concatenate([self._f_means, means])
        self._f_modes = np.concatenate([self._f_modes, weights > 0])
        self._f_rotation = np.concatenate([self._f_rotation, rotation])
        self._f_context = np.append(self._f_context, context)
        self._f_next = np.append(self._f_next, np.zeros(n, dtype=np.int64))
        if self._f_sse.shape[1] != means.shape[1]:
            self._f_sse = np.zeros((self._f_sse.shape[0], means.shape[1]))
        self._f_sse = np.concatenate([self._f_sse, np.zeros((n, means.shape[1]))])

    # ---- internals ----------------------------------------------------------------------------------------

    def _rotations(self, velocities: np.ndarray) -> np.ndarray:
        """Heading frames [N, 2, 2] (columns along / across the velocity; identity below ``min_speed``)."""
        speed = np.linalg.norm(velocities, axis=1)
        moving = speed >= self.min_speed
        c = np.where(moving, velocities[:, 0] / np.where(moving, speed, 1.0), 1.0)
        s = np.where(moving, velocities[:, 1] / np.where(moving, speed, 1.0), 0.0)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)

    def _check(self) -> None:
        """Residuals of every pending forecast step the tracks now cover (all forecasts at once)."""
        if self._f_stamp.shape[0] == 0 or self._f_means is None:
            return
        steps = np.arange(self.horizon)
        t = self._f_stamp[:, None] + (steps[None, :] + 1) * self.dt  # [R, T]
        due = (steps[None, :] >= self._f_next[:, None]) & (t <= self._stamps[-1] + 1e-9)
        rows, k = np.nonzero(due)
        if rows.size == 0:
            return
        self._f_next[rows] = np.maximum(self._f_next[rows], k + 1)
        t = t[rows, k]
        stamps = self._stamps
        hi = np.clip(np.searchsorted(stamps, t - 1e-9), 0, stamps.shape[0] - 1)
        exact = np.abs(stamps[hi] - t) <= 1e-9
        lo = np.where(exact, hi, np.maximum(hi - 1, 0))
        span = stamps[hi] - stamps[lo]
        ok = (t >= stamps[0] - 1e-9) & (exact | ((span > 0) & (span <= self.max_gap)))
        rows, k, t, lo, hi, span = rows[ok], k[ok], t[ok], lo[ok], hi[ok], span[ok]
        if rows.size == 0:
            return
        frac = np.where(span > 0, (t - stamps[lo]) / np.where(span > 0, span, 1.0), 0.0)
        column = self._f_column[rows]
        a, b = self._positions[lo, column], self._positions[hi, column]  # [Q, 2]
        actual = a + frac[:, None] * (b - a)
        errors = actual[:, None, :] - self._f_means[rows, :, k]  # [Q, M, 2]
        squared = np.sum(errors * errors, axis=2)  # [Q, M]
        squared = np.where(np.isfinite(squared), squared, 0.0)
        # the mode nearest to the path so far (squared errors summed over the steps checked up to k), not to the
        # point at k alone: a far step's point is often nearer to another mode than to the one it followed
        total = np.cumsum(squared, axis=0)  # entries are ordered by row, then k
        first = np.searchsorted(rows, rows, side="left")
        before = np.where(first[:, None] > 0, total[np.maximum(first - 1, 0)], 0.0)
        path = self._f_sse[rows] + total - before  # [Q, M]
        last = np.append(rows[1:] != rows[:-1], True)
        self._f_sse[rows[last]] = path[last]
        distance = np.where(self._f_modes[rows] & np.isfinite(np.sum(errors, axis=2)), path, np.inf)
        nearest = np.argmin(distance, axis=1)
        chosen = errors[np.arange(rows.size), nearest]  # [Q, 2]
        rotation = self._f_rotation[rows]
        residual = np.stack([np.sum(chosen * rotation[:, :, 0], axis=1), np.sum(chosen * rotation[:, :, 1], axis=1)],
                            axis=1)  # R^T r: along, across
        size = np.hypot(residual[:, 0], residual[:, 1])
        plausible = np.isfinite(size) & (size <= self.max_residual_speed * (k + 1) * self.dt + 0.5)
        self._push(self._f_context[rows[plausible]], k[plausible], residual[plausible])

    def _push(self, contexts: np.ndarray, steps: np.ndarray, residuals: np.ndarray) -> None:
        """Add ``residuals`` [Q, 2] to the ring buffers of their ``contexts`` [Q] and ``steps`` [Q]."""
        if residuals.shape[0] == 0:
            return
        if self.log is not None:
            self.log.append((contexts.copy(), steps.copy(), residuals.copy()))
        group = contexts * self.horizon + steps
        order = np.argsort(group, kind="stable")
        group, residuals = group[order], residuals[order]
        first = np.searchsorted(group, group, side="left")
        rank = np.arange(group.shape[0]) - first  # position within its (context, step) group
        sizes = np.bincount(group, minlength=self.contexts * self.horizon)
        keep = rank >= sizes[group] - self.window  # more than a window at once: the newest window
        group, rank, residuals = group[keep], rank[keep] - np.maximum(sizes[group[keep]] - self.window, 0), \
            residuals[keep]
        c, k = np.divmod(group, self.horizon)
        head = self._head[c, k]
        self._residuals[c, k, (head + rank) % self.window] = residuals
        added = np.minimum(sizes, self.window).reshape(self.contexts, self.horizon)
        self._head = (self._head + added) % self.window
        self._count = np.minimum(self._count + added, self.window)
        self._dirty = True

    def _estimate(self, residuals: np.ndarray, valid: np.ndarray, prior: np.ndarray,
                  prior_scale: Optional[np.ndarray] = None, weights: Optional[np.ndarray] = None):
        """Covariances [T, 2, 2] and scales [T] from ``residuals`` [T, W, 2] where ``valid`` [T, W], shrunk
        towards ``prior`` [T, 2, 2] and ``prior_scale`` [T] (default 1) (module docstring, steps 2 and 3);
        ``weights`` [T, W]: each residual's weight (None: 1 each; the offline set's, step 5)."""
        second, quantile = self._moments(residuals, valid, prior, weights)
        return second, self._scale(quantile, prior_scale)

    def _scale(self, quantile: _Quantile, prior_scale: Optional[np.ndarray] = None) -> np.ndarray:
        """The conformal scales [T] of :meth:`_moments`' ``quantile``, shrunk towards ``prior_scale`` [T]
        (default 1)."""
        empirical, n, enough = quantile
        prior_scale = np.ones(self.horizon) if prior_scale is None else prior_scale
        return np.where(enough, (self.prior_weight * prior_scale + n * np.where(enough, empirical, 1.0))
                        / (self.prior_weight + n), prior_scale)

    def _moments(self, residuals: np.ndarray, valid: np.ndarray, prior: np.ndarray,
                 weights: Optional[np.ndarray] = None) -> Tuple[np.ndarray, _Quantile]:
        """The shrunk second moments [T, 2, 2] of :meth:`_estimate` and the residuals' :class:`_Quantile` under
        them -- the sorting, done once however many prior scales are tried."""
        count = np.count_nonzero(valid, axis=1)
        w = valid.astype(float) if weights is None else np.where(valid, weights, 0.0)
        x = np.where(valid, residuals[..., 0], 0.0)
        y = np.where(valid, residuals[..., 1], 0.0)
        n = np.sum(w, axis=1)  # the count without weights (sums of ones are exact)
        total = self.prior_weight + n
        a = (self.prior_weight * prior[:, 0, 0] + np.sum(w * x * x, axis=1)) / total
        b = (self.prior_weight * prior[:, 0, 1] + np.sum(w * x * y, axis=1)) / total
        d = (self.prior_weight * prior[:, 1, 1] + np.sum(w * y * y, axis=1)) / total
        second = np.stack([np.stack([a, b], -1), np.stack([b, d], -1)], -2)
        a, d = a + 1e-12, d + 1e-12
        det = np.maximum(a * d - b * b, 1e-24)
        d2 = (d[:, None] * x * x - 2.0 * b[:, None] * x * y + a[:, None] * y * y) / det[:, None]
        d2 = np.where(valid, d2, np.inf)
        if weights is None:  # rank ceil((n + 1) a) of the sorted distances
            d2 = np.sort(d2, axis=1)
            rank = np.clip(np.ceil((n + 1) * self.coverage).astype(np.int64), 1, np.maximum(count, 1))
            empirical = np.take_along_axis(d2, (rank - 1)[:, None], axis=1)[:, 0] / self._chi2
        else:  # the weighted quantile: the first distance whose cumulative weight reaches a (n + 1)
            order = np.argsort(d2, axis=1)
            d2, cumulative = np.take_along_axis(d2, order, axis=1), np.cumsum(np.take_along_axis(w, order, axis=1), 1)
            index = np.argmax(cumulative >= (self.coverage * (n + 1.0) - 1e-9)[:, None], axis=1)
            reached = cumulative[np.arange(self.horizon), index] >= self.coverage * (n + 1.0) - 1e-9
            index = np.clip(np.where(reached, index, count - 1), 0, None)
            empirical = d2[np.arange(self.horizon), index] / self._chi2
        return second, _Quantile(empirical, n, count >= self.min_samples)

    def _growth_prior(self, residuals: np.ndarray, valid: np.ndarray,
                      weights: Optional[np.ndarray] = None) -> Optional[np.ndarray]:
        """The prior fitted to the steps that have data (module docstring, step 2): per heading-frame axis the
        variance ``alpha t + beta t^2`` (``t = (k + 1) dt``; random-walk and velocity-error terms, both >= 0),
        weighted least squares on ``variance / t`` over the steps with ``min_samples`` residuals or more; None
        with fewer than two such steps. ``weights``: as in :meth:`_estimate`."""
        entries = np.count_nonzero(valid, axis=1)
        enough = entries >= self.min_samples
        if np.count_nonzero(enough) < 2:
            return None
        rw = valid.astype(float) if weights is None else np.where(valid, weights, 0.0)
        count = np.sum(rw, axis=1)
        t = (np.arange(self.horizon) + 1.0) * self.dt
        prior = np.zeros((self.horizon, 2, 2))
        for axis in range(2):
            r = np.where(valid, residuals[..., axis], 0.0)
            variance = np.sum(rw * r * r, axis=1) / np.maximum(count, 1.0)
            y, x, w = variance[enough] / t[enough], t[enough], count[enough]
            sw, sx, sy = np.sum(w), np.sum(w * x), np.sum(w * y)
            sxx, sxy = np.sum(w * x * x), np.sum(w * x * y)
            denominator = sw * sxx - sx * sx
            beta = (sw * sxy - sx * sy) / denominator if denominator > 0 else 0.0
            alpha = (sy - beta * sx) / sw
            if beta < 0:  # no velocity-error term: a pure random walk
                alpha, beta = sy / sw, 0.0
            if alpha < 0:  # no random-walk term
                alpha, beta = 0.0, max(0.0, sxy / sxx)
            prior[:, axis, axis] = alpha * t + beta * t * t
        return np.maximum(prior, self.prior * 1e-6)

    def _refresh(self) -> None:
        if not self._dirty:
            return
        self._refreshed = self._latest
        # a context's valid residuals are the first count of its ring (it wraps only when full)
        valid = np.arange(self.window)[None, None, :] < self._count[:, :, None]  # [C, T, W]
        residuals, weights = self._residuals, None
        if self._offline.shape[2]:  # the offline set beside the window (module docstring, step 5)
            residuals = np.concatenate([residuals, self._offline], axis=2)
            valid = np.concatenate([valid, self._offline_valid], axis=2)
            weights = np.concatenate([np.ones(valid.shape[:2] + (self.window,)),
                                      np.broadcast_to(self._offline_weight[:, :, None], self._offline_valid.shape)],
                                     axis=2)
        pooled = np.concatenate(list(residuals), axis=1)  # [T, C * W, 2]
        pooled_valid = np.concatenate(list(valid), axis=1)
        pooled_weights = None if weights is None else np.concatenate(list(weights), axis=1)
        prior = self._growth_prior(pooled, pooled_valid, pooled_weights)
        prior = self.prior if prior is None else prior
        second, quantile = self._moments(pooled, pooled_valid, prior, pooled_weights)
        scale = self._scale(quantile)
        n, enough = quantile.n, quantile.enough
        if np.any(enough):  # steps without data take the scale of those with data
            typical = float(np.sum(n[enough] * scale[enough]) / np.sum(n[enough]))
            scale = self._scale(quantile, np.full(self.horizon, typical))
        if self.contexts == 1:
            self._covariances[0], self._scales[0] = scale[:, None, None] * second, scale
        else:
            pooled_cov = scale[:, None, None] * second
            for c in range(self.contexts):
                second, scale = self._estimate(residuals[c], valid[c], pooled_cov,
                                               weights=None if weights is None else weights[c])
                self._covariances[c], self._scales[c] = scale[:, None, None] * second, scale
        self._dirty = False
