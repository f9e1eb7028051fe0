"""Second-order unicycle: state ``[x, y, psi, v, omega]``, control ``[a, alpha]``.

The same model serves the planner (batched torch rollouts over K samples) and the simulator
(a numpy ``[5]`` state integrated at 20 Hz). One step of length ``dt``:

- the accelerations are clipped to ``[a_min, a_max]`` and ``[-alpha_max, alpha_max]`` and further
  limited so that ``v`` stays in ``[v_min, v_max]`` and ``omega`` in ``[-omega_max, omega_max]``
  (a state already outside those bounds returns towards them at the largest allowed acceleration);
- ``v`` and ``omega`` change linearly over the step (constant acceleration);
- heading and position use the trapezoid / mid-point rule:
  ``psi' = psi + (omega + omega') / 2 * dt``,
  ``x' = x + (v + v') / 2 * cos((psi + psi') / 2) * dt`` (likewise ``y`` with ``sin``),
  second-order accurate in ``dt`` (exact heading for piecewise-constant accelerations, exact
  position for straight motion).

The command sent to a robot is the velocity set-point ``(v, omega)`` reached after one step;
:meth:`UnicycleModel.track_velocity_command` is how a plant follows such a set-point.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Tuple, Union

import numpy as np
import torch

from dra_mppi_ros.configuration import Field, Schema, schema_dataclass
from dra_mppi_ros.dynamics.rollout_kernel import compiled_rollout
from dra_mppi_ros.types import CONTROL_A, CONTROL_ALPHA, STATE_OMEGA, STATE_PSI, STATE_V, STATE_X, STATE_Y

ArrayLike = Union[np.ndarray, torch.Tensor]

#: Velocity and acceleration bounds (Clearpath Jackal-like defaults, raised to the paper's 2 m/s cruise).
UNICYCLE_SCHEMA = Schema(
    {
        "v_min": Field("float", 0.0, "lowest forward speed [m/s] (negative allows reversing)", maximum=0.0),
        "v_max": Field("float", 2.5, "highest forward speed [m/s]", minimum=0.0),
        "omega_max": Field("float", 2.0, "highest yaw rate magnitude [rad/s]", minimum=0.0),
        "a_min": Field("float", -3.0, "strongest braking acceleration [m/s^2] (negative)", maximum=0.0),
        "a_max": Field("float", 3.0, "strongest forward acceleration [m/s^2]", minimum=0.0),
        "alpha_max": Field("float", 4.0, "highest yaw acceleration magnitude [rad/s^2]", minimum=0.0),
    },
    doc="Second-order unicycle bounds.",
)


@schema_dataclass(UNICYCLE_SCHEMA)
class UnicycleLimits:
    """Bounds of the second-order unicycle (SI units; defaults and docs: :data:`UNICYCLE_SCHEMA`)."""

    v_min: float
    v_max: float
    omega_max: float
    a_min: float
    a_max: float
    alpha_max: float

    def __post_init__(self) -> None:
        if not (self.v_min <= 0.0 <= self.v_max):
            raise ValueError("unicycle limits: need v_min <= 0 <= v_max, got %r, %r" % (self.v_min, self.v_max))
        if not (self.a_min <= 0.0 <= self.a_max):
            raise ValueError("unicycle limits: need a_min <= 0 <= a_max, got %r, %r" % (self.a_min, self.a_max))
        if self.omega_max < 0.0 or self.alpha_max < 0.0:
            raise ValueError("unicycle limits: omega_max and alpha_max must be >= 0")

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> UnicycleLimits:
        """Build from a mapping validated by :data:`UNICYCLE_SCHEMA` (missing keys take defaults)."""
        values = UNICYCLE_SCHEMA.validate(dict(config))
        return cls(**values)


class Trajectories:
    """K state trajectories as separate components ``x, y, psi, v, omega``, each [K, T+1] (column 0: start)."""

    __slots__ = ("x", "y", "psi", "v", "omega")

    def __init__(self, x: torch.Tensor, y: torch.Tensor, psi: torch.Tensor, v: torch.Tensor,
                 omega: torch.Tensor) -> None:
        self.x, self.y, self.psi, self.v, self.omega = x, y, psi, v, omega

    def stacked(self) -> torch.Tensor:
        """States [K, T+1, 5] ordered as :data:`~dra_mppi_ros.types.STATE_X` ... ``STATE_OMEGA``."""
        return torch.stack((self.x, self.y, self.psi, self.v, self.omega), dim=-1)

    def positions(self) -> torch.Tensor:
        """Positions [K, T, 2] of steps 1..T (contiguous)."""
        return torch.stack((self.x[:, 1:], self.y[:, 1:]), dim=-1)

    def take(self, index: torch.Tensor) -> Trajectories:
        """The trajectories at ``index`` (long tensor [n])."""
        return Trajectories(self.x[index], self.y[index], self.psi[index], self.v[index], self.omega[index])


class UnicycleModel:
    """Second-order unicycle with bounded velocities and accelerations.

    Works on torch tensors (any leading batch shape, e.g. ``[K, 5]``) and on numpy arrays
    (``[5]`` or ``[..., 5]``); the result has the input's type, dtype and device.
    """

    def __init__(self, limits: Optional[UnicycleLimits] = None, compiled: bool = True) -> None:
        self.limits = UnicycleLimits() if limits is None else limits
        #: The compiled CPU rollout (:mod:`.rollout_kernel`): None until first needed, False when off or unavailable.
        self._compiled: Any = None if compiled else False

    # ------------------------------------------------------------------ single step
    def step(self, state: ArrayLike, control: ArrayLike, dt: float) -> ArrayLike:
        """Integrate one step. ``state`` [..., 5], ``control`` [..., 2] -> next state [..., 5]."""
        if dt <= 0.0:
            raise ValueError("step: dt must be positive, got %r" % (dt,))
        if isinstance(state, torch.Tensor):
            return self._step_torch(state, torch.as_tensor(control, dtype=state.dtype, device=state.device), dt)
        state_np = np.asarray(state, dtype=float)
        control_np = np.asarray(control, dtype=float)
        if state_np.shape[-1:] != (5,) or control_np.shape[-1:] != (2,):
            raise ValueError(
                "step: state must be [..., 5] and control [..., 2], got %s and %s" % (state_np.shape, control_np.shape)
            )
        return self._step_numpy(state_np, control_np, dt)

    def _bounded_rates(self, v, omega, a, alpha, dt, lib, v_max=None):
        """Next ``(v, omega)`` after applying ``(a, alpha)`` within all bounds (numpy or torch ``lib``)."""
        lim = self.limits
        v_max = lim.v_max if v_max is None else v_max
        # Range of v' reachable within the acceleration bounds, then intersected with the speed bounds
        # (projected into the reachable range when the state is already outside them).
        v_lo, v_hi = v + lim.a_min * dt, v + lim.a_max * dt
        w_lo, w_hi = omega - lim.alpha_max * dt, omega + lim.alpha_max * dt
        v_next = v + a * dt
        omega_next = omega + alpha * dt
        if lib is torch:
            v_next = torch.minimum(torch.maximum(v_next, v_lo), v_hi)
            omega_next = torch.minimum(torch.maximum(omega_next, w_lo), w_hi)
            v_cap_lo = torch.minimum(torch.clamp(v_lo, min=lim.v_min), v_hi)
            v_cap_hi = torch.maximum(torch.clamp(v_hi, max=v_max), v_lo)
            w_cap_lo = torch.minimum(torch.clamp(w_lo, min=-lim.omega_max), w_hi)
            w_cap_hi = torch.maximum(torch.clamp(w_hi, max=lim.omega_max), w_lo)
            v_next = torch.minimum(torch.maximum(v_next, v_cap_lo), v_cap_hi)
            omega_next = torch.minimum(torch.maximum(omega_next, w_cap_lo), w_cap_hi)
        else:
            v_next = np.clip(v_next, v_lo, v_hi)
            omega_next = np.clip(omega_next, w_lo, w_hi)
            v_cap_lo = np.minimum(np.maximum(v_lo, lim.v_min), v_hi)
            v_cap_hi = np.maximum(np.minimum(v_hi, v_max), v_lo)
            w_cap_lo = np.minimum(np.maximum(w_lo, -lim.omega_max), w_hi)
            w_cap_hi = np.maximum(np.minimum(w_hi, lim.omega_max), w_lo)
            v_next = np.minimum(np.maximum(v_next, v_cap_lo), v_cap_hi)
            omega_next = np.minimum(np.maximum(omega_next, w_cap_lo), w_cap_hi)
        return v_next, omega_next

    def _step_numpy(self, state: np.ndarray, control: np.ndarray, dt: float) -> np.ndarray:
        x, y, psi = state[..., STATE_X], state[..., STATE_Y], state[..., STATE_PSI]
        v, omega = state[..., STATE_V], state[..., STATE_OMEGA]
        v_next, omega_next = self._bounded_rates(v, omega, control[..., CONTROL_A], control[..., CONTROL_ALPHA], dt, np)
        psi_next = psi + 0.5 * (omega + omega_next) * dt
        psi_mid = 0.5 * (psi + psi_next)
        v_mid = 0.5 * (v + v_next)
        out = np.empty(np.broadcast(state, np.empty(control.shape[:-1] + (5,))).shape)
        out[..., STATE_X] = x + v_mid * np.cos(psi_mid) * dt
        out[..., STATE_Y] = y + v_mid * np.sin(psi_mid) * dt
        out[..., STATE_PSI] = psi_next
        out[..., STATE_V] = v_next
        out[..., STATE_OMEGA] = omega_next
        return out

    def _step_torch(self, state: torch.Tensor, control: torch.Tensor, dt: float) -> torch.Tensor:
        v, omega = state[..., STATE_V], state[..., STATE_OMEGA]
        v_next, omega_next = self._bounded_rates(
            v, omega, control[..., CONTROL_A], control[..., CONTROL_ALPHA], dt, torch
        )
        psi = state[..., STATE_PSI]
        psi_next = psi + 0.5 * (omega + omega_next) * dt
        psi_mid = 0.5 * (psi + psi_next)
        v_mid = 0.5 * (v + v_next)
        return torch.stack(
            (
                state[..., STATE_X] + v_mid * torch.cos(psi_mid) * dt,
                state[..., STATE_Y] + v_mid * torch.sin(psi_mid) * dt,
                psi_next,
                v_next,
                omega_next,
            ),
            dim=-1,
        )

    # ------------------------------------------------------------------ batched rollout
    def rollout(
        self, state: torch.Tensor, controls: torch.Tensor, dt: float, speed_limit: Optional[float] = None
    ) -> Tuple[torch.Tensor, torch.Tensor]:
        """Roll K control sequences out from one (or K) initial states.

        ``state`` [5] or [K, 5]; ``controls`` [K, T, 2] (requested accelerations); ``speed_limit``
        replaces ``v_max`` for this rollout (the planner's samples use a soft limit, see planning).
        Returns ``(states [K, T+1, 5], applied [K, T, 2])``: ``states[:, 0]`` is the initial state,
        ``applied`` the accelerations actually realised after all bounds (what the states follow).
        """
        trajectories, applied = self.rollout_components(state, controls, dt, speed_limit)
        return trajectories.stacked(), applied

    def rollout_components(
        self, state: torch.Tensor, controls: torch.Tensor, dt: float, speed_limit: Optional[float] = None
    ) -> Tuple[Trajectories, torch.Tensor]:
        """:meth:`rollout` with the state components kept apart (:class:`Trajectories`, no interleaving copy).

        Only ``v`` and ``omega`` are integrated step by step (one add and one clamp per step); heading and
        position follow by cumulative sums, so the cost is a handful of kernels per step.
        """
        if controls.dim() != 3 or controls.shape[-1] != 2:
            raise ValueError("rollout: controls must be [K, T, 2], got %s" % (tuple(controls.shape),))
        k, steps = controls.shape[0], controls.shape[1]
        state = state.to(dtype=controls.dtype, device=controls.device)
        if state.dim() == 1:
            state = state.unsqueeze(0).expand(k, 5)
        lim = self.limits
        v_max = lim.v_max if speed_limit is None else float(speed_limit)
        v0, w0 = state[:, STATE_V], state[:, STATE_OMEGA]
        inside = bool((v0 >= lim.v_min).all() and (v0 <= v_max).all() and (w0.abs() <= lim.omega_max).all())
        if inside and controls.device.type == "cpu" and self._compiled is not False:
            kernel = compiled_rollout() if self._compiled is None else self._compiled
            self._compiled = kernel if kernel is not None else False
            if kernel is not None:
                return self._rollout_compiled(kernel, state, controls, dt, v_max)
        options = dict(dtype=controls.dtype, device=controls.device)
        a_lower = torch.tensor([lim.a_min, -lim.alpha_max], **options)
        a_upper = torch.tensor([lim.a_max, lim.alpha_max], **options)
        increments = torch.clamp(controls, a_lower, a_upper) * dt  # [K, T, 2] velocity increments
        if inside:
            # Inductively every (v, omega) stays inside the bounds, so one clamp per step is exact.
            lower = torch.tensor([lim.v_min, -lim.omega_max], **options)
            upper = torch.tensor([v_max, lim.omega_max], **options)
            rates = [torch.stack((v0, w0), dim=-1)]
            for t in range(steps):
                rates.append(torch.clamp(rates[-1] + increments[:, t], lower, upper))
            vw = torch.stack(rates, dim=1)  # [K, T+1, 2]
            v_seq, w_seq = vw[..., 0], vw[..., 1]
        else:
            accel, yaw_accel = increments[..., 0], increments[..., 1]
            v, w = v0, w0
            v_list, w_list = [v0], [w0]
            for t in range(steps):
                v, w = self._bounded_rates(v, w, accel[:, t] / dt, yaw_accel[:, t] / dt, dt, torch, v_max)
                v_list.append(v)
                w_list.append(w)
            v_seq, w_seq = torch.stack(v_list, dim=1), torch.stack(w_list, dim=1)
        psi_inc = 0.5 * (w_seq[:, :-1] + w_seq[:, 1:]) * dt
        psi_seq = _integrate(state[:, STATE_PSI], psi_inc)
        psi_mid = 0.5 * (psi_seq[:, :-1] + psi_seq[:, 1:])
        dist = 0.5 * (v_seq[:, :-1] + v_seq[:, 1:]) * dt
        x_seq = _integrate(state[:, STATE_X], dist * torch.cos(psi_mid))
        y_seq = _integrate(state[:, STATE_Y], dist * torch.sin(psi_mid))
        applied = torch.stack(((v_seq[:, 1:] - v_seq[:, :-1]) / dt, (w_seq[:, 1:] - w_seq[:, :-1]) / dt), dim=-1)
        return Trajectories(x_seq, y_seq, psi_seq, v_seq, w_seq), applied

    def _rollout_compiled(self, kernel: Any, state: torch.Tensor, controls: torch.Tensor, dt: float,
                          v_max: float) -> Tuple[Trajectories, torch.Tensor]:
        """:meth:`rollout_components` by the compiled loop of :mod:`.rollout_kernel` (CPU, start inside bounds)."""
        lim = self.limits
        k, steps = controls.shape[0], controls.shape[1]
        options = dict(dtype=controls.dtype, device=controls.device)
        out = [torch.empty((k, steps + 1), **options) for _ in range(5)]
        applied = torch.empty((k, steps, 2), **options)
        columns = [state[:, i].contiguous().numpy() for i in (STATE_X, STATE_Y, STATE_PSI, STATE_V, STATE_OMEGA)]
        kernel(*columns, controls.detach().contiguous().numpy(), float(dt), float(lim.a_min), float(lim.a_max),
               float(lim.alpha_max), float(lim.v_min), float(v_max), float(lim.omega_max),
               *(o.numpy() for o in out), applied.numpy())
        return Trajectories(*out), applied

    # ------------------------------------------------------------------ helpers
    def clamp_controls(self, controls: torch.Tensor) -> torch.Tensor:
        """Clip ``[..., 2]`` accelerations to the acceleration bounds (speed bounds need the state)."""
        lim = self.limits
        return torch.stack(
            (
                controls[..., CONTROL_A].clamp(lim.a_min, lim.a_max),
                controls[..., CONTROL_ALPHA].clamp(-lim.alpha_max, lim.alpha_max),
            ),
            dim=-1,
        )

    def velocity_tracking_control(self, state: np.ndarray, v_cmd: float, w_cmd: float, dt: float) -> np.ndarray:
        """Accelerations ``[2]`` moving ``(v, omega)`` of ``state`` [5] towards the set-point, within bounds."""
        state = np.asarray(state, dtype=float)
        lim = self.limits
        a = np.clip((float(v_cmd) - state[STATE_V]) / dt, lim.a_min, lim.a_max)
        alpha = np.clip((float(w_cmd) - state[STATE_OMEGA]) / dt, -lim.alpha_max, lim.alpha_max)
        return np.array([a, alpha])

    def track_velocity_command(self, state: ArrayLike, v_cmd: float, w_cmd: float, dt: float) -> np.ndarray:
        """One plant step following the velocity set-point ``(v_cmd, w_cmd)`` within the bounds.

        ``state`` [5] (numpy) -> next state [5]. Non-finite set-points are treated as zero (stop).
        """
        state = np.asarray(state, dtype=float).reshape(5)
        if not np.isfinite(v_cmd):
            v_cmd = 0.0
        if not np.isfinite(w_cmd):
            w_cmd = 0.0
        return self._step_numpy(state, self.velocity_tracking_control(state, v_cmd, w_cmd, dt), dt)

    def brake_controls(self, state: ArrayLike, steps: int, dt: float) -> np.ndarray:
        """Accelerations ``[steps, 2]`` that bring ``v`` and ``omega`` of ``state`` [5] to zero as fast as allowed."""
        state = np.asarray(state, dtype=float).reshape(5)
        lim = self.limits
        t = np.arange(steps + 1, dtype=float) * dt
        v0, w0 = float(state[STATE_V]), float(state[STATE_OMEGA])
        decel_v = -lim.a_min if v0 > 0.0 else lim.a_max
        v = np.sign(v0) * np.maximum(abs(v0) - decel_v * t, 0.0)
        w = np.sign(w0) * np.maximum(abs(w0) - lim.alpha_max * t, 0.0)
        return np.stack((np.diff(v) / dt, np.diff(w) / dt), axis=-1)

    def brake_command(self, state: ArrayLike, dt: float) -> np.ndarray:
        """Velocity set-point ``[v, omega]`` after one step of ``dt`` braking towards zero as fast as allowed."""
        state = np.asarray(state, dtype=float).reshape(5)
        return self.step(state, self.brake_controls(state, 1, dt)[0], dt)[[STATE_V, STATE_OMEGA]]


def _integrate(start: torch.Tensor, increments: torch.Tensor) -> torch.Tensor:
    """``[K]`` start values and ``[K, T]`` increments -> ``[K, T+1]`` running sums beginning at ``start``."""
    return torch.cat((start.unsqueeze(1), start.unsqueeze(1) + torch.cumsum(increments, dim=1)), dim=1)
