"""``monte_carlo``: the paper's estimator (Sec. "Monte Carlo Approximation"), exactly, made fast.

Per step t:

1. the sampling rectangle R_t = [min_k x − r, max_k x + r] × [min_k y − r, max_k y + r] over the K
   rollouts;
2. N_mc points uniform in R_t: unit-square samples drawn once at construction (seeded) and scaled;
3. at every point the paper's "joint CP" P_joint(x_j) = 1 − Π_o (1 − p_t^o(x_j)), p_t^o the agent's
   mixture *density*;
4. P̂_{k,t} = π r² / N_in Σ_j P_joint(x_j) 1[‖x_j − q_{k,t}‖ ≤ r], N_in the number of points in the
   disc (P̂ = 0 when N_in = 0), clamped to [0, 1].

**Densities, not probabilities.** For one agent P̂ is an unbiased-in-the-limit MC estimate of its
mass in the disc (π r² · mean of the density over the disc). With several agents, expanding
1 − Π(1 − p) gives Σ_o p_o − Σ_{o<o'} p_o p_o' + …, so as N_mc → ∞ the estimate tends to
Σ_o P^o − Σ_{o<o'} ∫_disc p_o p_o' dA + …, whereas the true joint CP is Σ_o P^o − Σ_{o<o'} P^o P^o' + ….
The bias is therefore ≈ Σ_{o<o'} (P^o P^o' − ∫_disc p_o p_o' dA): zero unless two agents' discs
overlap the same rollout; if both densities are nearly uniform over the disc, ∫ p_o p_o' ≈
P^o P^o' / (π r²) and the bias is P^o P^o' (1 − 1/(π r²)) — *positive* for r > 1/√π = 0.564 m (+11.6 %
of P^o P^o' at r = 0.6 m: at the threshold σ = 0.05 with two agents at 0.025 each, +7e-5) and
negative for smaller discs; when two sharp peaks (s ≲ 0.3 m, densities > 1 m⁻²) coincide inside
the disc, ∫ p p' exceeds P P' and the bias turns negative and can be large (P_joint even becomes
negative between the peaks). The estimate is clamped to [0, 1].

**Statistical error.** With N_in points in the disc the standard error is ≈ π r² · std(P_joint over
the disc) / √N_in; with N_mc = 20000 and the rectangles of a K = 400 fan (N_in ~ 10³–10⁴) the
misclassification of P̂ > σ against ``exact`` is ~0.1–1 % of (k, t) pairs (``scripts/risk_accuracy``).
Densities sharper than the point spacing (s ≲ √(area(R_t)/N_mc) ≈ 1–3 cm) are not resolved.

**Speed.** The K × N_mc disc mask is never formed. The unit-square points are sorted once into B
horizontal bands, by x within a band, with a table of where each of C x-cells starts. Per step the
P_joint values are prefix-summed in that order; per rollout and band the chord of the disc at the
band's far edge gives a run of cells entirely inside the disc (summed from the prefix sums, no
test), and only the points between the inner and the outer chord are tested one by one (their
count ≈ 4 (r/W_t) N_mc / B per disc). Steps whose rectangle is barely larger than a disc may instead
test every point against every disc, chosen per step by a cost model.

On CPU tensors this runs in a compiled numba kernel (:mod:`.monte_carlo_kernel`, float64 inside,
compiled or loaded from numba's cache once per process at construction, ~1–3 s the first time):
densities only over each agent's significance box (exponents ≥ :data:`KERNEL_MIN_EXPONENT`), then
the band/cell sums. Measured on one CPU thread, K = 400, T = 20, N_mc = 20000
(``scripts/benchmark_risk``): ~20–30 ms per call for 4–12 agents, ~30–40 ms for 8 × 4 modes; the
full planner step 22–43 ms. CUDA tensors, or a CPU without numba, use the eager torch path
(densities by one small matmul per step on quadratic features, modes farther than 12 σ from the
rectangle skipped, exponents clamped at −80; disc sums with gathers and matmuls): 70–110 ms per call
on one CPU thread. Both paths agree to float64 rounding (test).

Agents with different radii: the rectangle uses the largest radius; agents are grouped by radius,
each group gets the paper's estimate with its own disc, and the groups are combined by
1 − Π_g (1 − P̂_g) (with one radius, as in the paper, this is exactly the paper's estimator).
"""

from __future__ import annotations

import logging
import math
from typing import Callable, Dict, Optional, Tuple, Union

import numpy as np
import torch

from dra_mppi_ros.jit import optional_kernel
from dra_mppi_ros.risk.disc_mass import principal_axes
from dra_mppi_ros.risk.estimator import RiskEstimator
from dra_mppi_ros.risk.inputs import MIN_STD, MixtureInputs

#: Exponents of the Gaussian densities are clamped here (float32 exp is slow below −88).
MIN_EXPONENT = -80.0
#: Runs of ambiguous points tested per block (keeps the temporaries in cache).
RUN_CHUNK = 32768
#: Modes whose mean is farther than this many major-axis standard deviations from the sampling
#: rectangle are skipped at that step (their density there is below e^{−72}).
SKIP_SIGMAS = 12.0

#: The kernel takes ``exp`` only where a mode's exponent is at least this: each dropped term is
#: < e^{−40} ≈ 4e-18, so P_joint moves by < Q · 4e-18 and P̂ by < π r² Q · 4e-18 (≈ 1.5e-16 for
#: Q = 32, r = 0.6 m), below float64 rounding of the result; halves the exps against −80.
KERNEL_MIN_EXPONENT = -40.0

_LOG = logging.getLogger(__name__)
_KERNEL_STATE: Dict[str, object] = {}


def cpu_kernel() -> Optional[Callable[..., None]]:
    """The compiled CPU kernel of :mod:`.monte_carlo_kernel` (compiled once per process, at the first
    estimator's construction), or None when numba is not importable or cannot compile here (the
    reason is logged once at debug level and the torch path is used)."""
    return optional_kernel(_KERNEL_STATE, _compile_monte_carlo, "monte_carlo", "torch", _LOG)


def _compile_monte_carlo() -> Callable[..., None]:
    from dra_mppi_ros.risk.monte_carlo_kernel import compile_kernel

    return compile_kernel()


class MonteCarloEstimator(RiskEstimator):
    """The paper's MC estimator (see module docstring).

    ``n_mc`` points per step (drawn once, from ``seed``); ``bands`` B and ``cells`` C per band of
    the sorting structure, ``window`` points tested per gathered run, ``dense`` whether a step
    tests every point against every disc instead (``auto``: where a cost model says it is cheaper,
    i.e. small rectangles; ``always``; ``never``) — all for speed only, the result does not depend
    on them (beyond float rounding of the distance test); ``step_chunk`` steps share one density
    matmul.
    """

    name = "monte_carlo"

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32, n_mc: int = 20000, seed: int = 0,
                 bands: int = 96, cells: int = 1024, step_chunk: int = 4, window: int = 4,
                 dense: str = "auto") -> None:
        super().__init__(device, dtype)
        if n_mc < 1 or bands < 1 or cells < 1 or step_chunk < 1 or window < 1:
            raise ValueError("n_mc, bands, cells, step_chunk and window must be positive")
        if dense not in ("auto", "always", "never"):
            raise ValueError("dense must be 'auto', 'always' or 'never', got %r" % (dense,))
        self.window = int(window)
        self.dense = dense
        self.n_mc, self.seed, self.bands, self.cells = int(n_mc), int(seed), int(bands), int(cells)
        self.step_chunk = int(step_chunk)
        generator = torch.Generator().manual_seed(self.seed)
        unit = torch.rand(self.n_mc, 2, generator=generator, dtype=torch.float64)
        band = torch.floor(unit[:, 1] * self.bands).clamp_(0, self.bands - 1)
        key = band + unit[:, 0]
        order = torch.argsort(key)
        key_sorted = key[order]
        edges = (torch.arange(self.bands, dtype=torch.float64)[:, None]
                 + torch.arange(self.cells + 1, dtype=torch.float64)[None, :] / self.cells)
        start = torch.searchsorted(key_sorted, edges.reshape(-1).contiguous())
        #: Unit-square samples [N_mc, 2], sorted by (band, x).
        self.unit_points = unit[order]
        #: Index of the first sorted point of cell (band b, x-cell c), flat [B * (C + 1)].
        self.cell_start = start
        self._device_tables: Dict[Tuple[str, torch.dtype], Tuple[torch.Tensor, torch.Tensor]] = {}
        # CPU inputs go through the compiled kernel (compiled here, not in the first call).
        on_cpu = self.device is None or self.device.type == "cpu"
        self._kernel = cpu_kernel() if on_cpu else None
        if self._kernel is not None:
            self._unit_x = np.ascontiguousarray(unit[order][:, 0].numpy())
            self._unit_y = np.ascontiguousarray(unit[order][:, 1].numpy())
            self._cell_start = np.ascontiguousarray(start.numpy().astype(np.int64))

    def _tables(self, device: torch.device) -> Tuple[torch.Tensor, torch.Tensor]:
        key = (str(device), self.dtype)
        if key not in self._device_tables:
            self._device_tables[key] = (self.unit_points.to(device=device, dtype=self.dtype),
                                        self.cell_start.to(device))
        return self._device_tables[key]

    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        if self._kernel is not None and inputs.positions.device.type == "cpu":
            return self._joint_probability_kernel(inputs)
        return self._joint_probability_torch(inputs)

    #: Cost model (ns) of the kernel's dense choice: per (rollout, band) entry, per tested point, per
    #: (rollout, point) pair of the dense test.
    KERNEL_ENTRY_NS, KERNEL_POINT_NS, KERNEL_PAIR_NS = 15.0, 2.0, 1.2

    def _joint_probability_kernel(self, inputs: MixtureInputs) -> torch.Tensor:
        """The same estimate by the compiled kernel (float64 inside), CPU tensors only."""
        q = inputs.positions.to(torch.float64)
        radii = inputs.agent_radius.to(torch.float64)
        r_max = radii.max()
        low = q.amin(dim=0) - r_max  # [T, 2]
        size = q.amax(dim=0) + r_max - low  # [T, 2]
        centre = low + 0.5 * size
        rel = q - centre[None]
        qx = np.ascontiguousarray(rel[..., 0].numpy())
        qy = np.ascontiguousarray(rel[..., 1].numpy())
        size_np = np.ascontiguousarray(size.numpy())
        k, steps = qx.shape
        survival = None
        for group_radius in torch.unique(radii).tolist():
            modes, agent_start = self._kernel_modes(inputs, radii[inputs.agent] == group_radius, centre)
            cy = (rel[..., 1] / size[None, :, 1] + 0.5) * self.bands
            half_y = group_radius / size[:, 1] * self.bands
            first = torch.floor(cy - half_y).clamp_(0, self.bands - 1)
            last = torch.floor(cy + half_y).clamp_(0, self.bands - 1)
            spans = ((last - first).amax(dim=0) + 1).tolist()
            dense_steps = self._dense_steps(spans, (group_radius / size[:, 0]).tolist(), k, self.n_mc,
                                            (self.KERNEL_ENTRY_NS, self.KERNEL_POINT_NS, self.KERNEL_PAIR_NS))
            dense = np.zeros(steps, dtype=np.bool_)
            dense[sorted(dense_steps)] = True
            out = np.empty((k, steps))
            self._kernel(self._unit_x, self._unit_y, self._cell_start, self.bands, self.cells, qx, qy,
                         size_np, modes, agent_start, float(group_radius), dense, KERNEL_MIN_EXPONENT,
                         out)
            group_survival = 1.0 - torch.from_numpy(out)
            survival = group_survival if survival is None else survival * group_survival
        return (1.0 - survival).clamp_(0.0, 1.0).to(self.dtype)

    @staticmethod
    def _kernel_modes(inputs: MixtureInputs, in_group: torch.Tensor,
                      centre: torch.Tensor) -> Tuple[np.ndarray, np.ndarray]:
        """The kernel's mode table [T, Q, 6] (mean relative to ``centre``, precision a00, a01, a11,
        log(w / (2π σ₁σ₂))), modes grouped by agent, and the agents' first-mode indices [A + 1]."""
        idx = torch.nonzero(in_group).reshape(-1)
        owner = inputs.agent[idx]
        order = torch.argsort(owner, stable=True)
        idx, owner = idx[order], owner[order]
        _, counts = torch.unique_consecutive(owner, return_counts=True)
        agent_start = np.zeros(counts.numel() + 1, dtype=np.int64)
        np.cumsum(counts.numpy(), out=agent_start[1:])
        mean = inputs.means[idx].to(torch.float64).transpose(0, 1) - centre[:, None, :]  # [T, Q, 2]
        axis, minor_std, major_std = principal_axes(
            inputs.covariances[idx].to(torch.float64).transpose(0, 1), MIN_STD)
        ex, ey = axis[..., 0], axis[..., 1]
        p1, p2 = 1.0 / minor_std**2, 1.0 / major_std**2
        log_norm = (torch.log(inputs.weights[idx].to(torch.float64))[None, :]
                    - torch.log(2.0 * math.pi * minor_std * major_std))
        modes = torch.stack((mean[..., 0], mean[..., 1], p1 * ex * ex + p2 * ey * ey, (p1 - p2) * ex * ey,
                             p1 * ey * ey + p2 * ex * ex, log_norm), dim=-1)
        return np.ascontiguousarray(modes.numpy()), agent_start

    def _joint_probability_torch(self, inputs: MixtureInputs) -> torch.Tensor:
        """The eager torch path (CUDA tensors, or CPU without numba)."""
        q = inputs.positions
        unit, cell_start = self._tables(q.device)
        radii = inputs.agent_radius
        r_max = radii.max()
        low = q.amin(dim=0) - r_max  # [T, 2]
        size = q.amax(dim=0) + r_max - low  # [T, 2]
        centre = low + 0.5 * size
        # Sorted MC points in metres relative to each step's rectangle centre: [T, N, 2].
        points = (unit[None, :, :] - 0.5) * size[:, None, :]
        survival = None
        for group_radius in torch.unique(radii).tolist():
            in_group = radii[inputs.agent] == group_radius
            joint_density = self._joint_density(inputs, in_group, points, centre, size)
            estimate = self._disc_average(q - centre[None], points, joint_density, group_radius,
                                          size, unit, cell_start)
            group_survival = 1.0 - estimate
            survival = group_survival if survival is None else survival * group_survival
        return (1.0 - survival).clamp_(0.0, 1.0)

    def _joint_density(self, inputs: MixtureInputs, modes: torch.Tensor, points: torch.Tensor,
                       centre: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
        """P_joint at the sorted MC points of every step: [T, N] (float64)."""
        steps, n = points.shape[0], points.shape[1]
        idx = torch.nonzero(modes).reshape(-1)
        agents, slot = torch.unique(inputs.agent[idx], return_inverse=True)
        n_agents = agents.numel()
        mean = inputs.means[idx].transpose(0, 1) - centre[:, None, :]  # [T, Q, 2]
        axis, minor_std, major_std = principal_axes(inputs.covariances[idx].transpose(0, 1), MIN_STD)
        ex, ey = axis[..., 0], axis[..., 1]
        p1, p2 = 1.0 / minor_std**2, 1.0 / major_std**2
        a00 = p1 * ex * ex + p2 * ey * ey
        a01 = (p1 - p2) * ex * ey
        a11 = p1 * ey * ey + p2 * ex * ex
        mx, my = mean[..., 0], mean[..., 1]
        log_norm = torch.log(inputs.weights[idx])[None, :] - torch.log(2.0 * math.pi * minor_std * major_std)
        coefficients = torch.stack((
            -0.5 * a00, -a01, -0.5 * a11, a00 * mx + a01 * my, a01 * mx + a11 * my,
            log_norm - 0.5 * (a00 * mx * mx + 2.0 * a01 * mx * my + a11 * my * my),
        ), dim=-1)  # [T, Q, 6]
        # Skip (step, mode) pairs far from the rectangle.
        gap = ((mean.abs() - 0.5 * size[:, None, :]).clamp_min(0.0) ** 2).sum(-1).sqrt()
        skip = gap > SKIP_SIGMAS * major_std
        coefficients = torch.where(skip[..., None], torch.zeros_like(coefficients), coefficients)
        coefficients[..., 5] = torch.where(skip, torch.full_like(gap, 2.0 * MIN_EXPONENT),
                                           coefficients[..., 5])
        assign = torch.zeros(n_agents, idx.numel(), dtype=points.dtype, device=points.device)
        assign[slot, torch.arange(idx.numel(), device=points.device)] = 1.0
        x, y = points[..., 0], points[..., 1]
        features = torch.stack((x * x, x * y, y * y, x, y, torch.ones_like(x)), dim=1)  # [T, 6, N]
        joint = torch.empty(steps, n, dtype=torch.float64, device=points.device)
        chunk = self.step_chunk
        exponent = torch.empty(min(chunk, steps), idx.numel(), n, dtype=points.dtype, device=points.device)
        per_agent = torch.empty(min(chunk, steps), n_agents, n, dtype=points.dtype, device=points.device)
        for t0 in range(0, steps, chunk):
            t1 = min(steps, t0 + chunk)
            e, p = exponent[: t1 - t0], per_agent[: t1 - t0]
            torch.bmm(coefficients[t0:t1], features[t0:t1], out=e)  # [t, Q, N]
            torch.matmul(assign, e.clamp_min_(MIN_EXPONENT).exp_(), out=p)  # densities per agent
            joint[t0:t1] = p.neg_().add_(1.0).prod(dim=1).neg_().add_(1.0)
        return joint

    def _disc_average(self, q: torch.Tensor, points: torch.Tensor, joint: torch.Tensor,
                      radius: float, size: torch.Tensor, unit: torch.Tensor,
                      cell_start: torch.Tensor) -> torch.Tensor:
        """π r² · mean of ``joint`` over the MC points in each rollout's disc: [K, T].

        ``q`` [K, T, 2] and ``points`` [T, N, 2] are relative to the rectangle centres. Steps are
        processed in groups that span a similar number of bands. (Masks are kept in floating point:
        boolean tensors are several times slower on CPU.)
        """
        k, steps = q.shape[0], q.shape[1]
        n, bands, cells = points.shape[1], self.bands, self.cells
        device, dtype = q.device, q.dtype
        prefix = torch.zeros(steps, n + 1, dtype=torch.float64, device=device)
        torch.cumsum(joint, dim=1, out=prefix[:, 1:])
        # Disc centre and half-axes in band / cell units.
        cx = (q[..., 0] / size[None, :, 0] + 0.5) * cells  # [K, T]
        cy = (q[..., 1] / size[None, :, 1] + 0.5) * bands
        half_x = radius / size[:, 0] * cells  # [T]
        half_y = radius / size[:, 1] * bands
        first = torch.floor(cy - half_y).clamp_(0, bands - 1)
        last = torch.floor(cy + half_y).clamp_(0, bands - 1)
        spans = ((last - first).amax(dim=0) + 1).tolist()
        total = torch.zeros(k, steps, dtype=torch.float64, device=device)
        count = torch.zeros(k, steps, dtype=torch.float64, device=device)
        dense = self._dense_steps(spans, (radius / size[:, 0]).tolist(), k, n)
        for t in dense:
            total[:, t], count[:, t] = self._dense_sums(q[:, t], points[t], joint[t], radius)
        order = sorted((t for t in range(steps) if t not in dense), key=lambda t: -spans[t])
        window = self.window
        # Sliding windows over the flat sorted arrays: row i holds elements i .. i + window − 1.
        pad = torch.zeros(window, dtype=dtype, device=device)
        windows = [torch.cat((v.reshape(-1), pad)).unfold(0, window, 1)
                   for v in (points[..., 0], points[..., 1], joint.to(dtype))]
        lane = torch.arange(window, dtype=dtype, device=device)
        buffers = [torch.empty(RUN_CHUNK, window, dtype=dtype, device=device) for _ in range(3)]
        ones = torch.ones(window, dtype=dtype, device=device)
        flat_prefix = prefix.reshape(-1)
        qx, qy = q[..., 0].reshape(-1), q[..., 1].reshape(-1)
        rollout_base = torch.arange(k, device=device)[:, None] * steps
        while order:
            width = int(spans[order[0]])
            group = [t for t in order if spans[t] * 1.3 >= width]
            order = [t for t in order if spans[t] * 1.3 < width]
            sel = torch.as_tensor(group, device=device)
            g_total, g_count, starts, lengths = self._group_sums(
                cx.index_select(1, sel), cy.index_select(1, sel), half_x[sel], half_y[sel],
                first.index_select(1, sel), last.index_select(1, sel), width, sel, cell_start,
                flat_prefix, n)
            # Points between the inner and the outer chord, tested one by one in windows.
            keep = torch.nonzero(lengths).reshape(-1)
            if keep.numel():
                owner = torch.div(keep, 2 * width, rounding_mode="floor")  # index into [K, S]
                starts, lengths = starts.index_select(0, keep), lengths.index_select(0, keep)
                pieces = torch.div(lengths + (window - 1), window, rounding_mode="floor")
                if int(pieces.max()) > 1:
                    piece_of = torch.repeat_interleave(torch.arange(keep.numel(), device=device), pieces)
                    first_piece = torch.cumsum(pieces, 0) - pieces
                    rank = torch.arange(piece_of.numel(), device=device) - first_piece.index_select(0, piece_of)
                    starts = starts.index_select(0, piece_of) + rank * window
                    lengths = (lengths.index_select(0, piece_of) - rank * window).clamp_max_(window)
                    owner = owner.index_select(0, piece_of)
                q_index = (rollout_base + sel[None, :]).reshape(-1).index_select(0, owner)
                flat_start = starts + (sel * n)[None, :].expand(k, -1).reshape(-1).index_select(0, owner)
                qx_run = qx.index_select(0, q_index)[:, None]
                qy_run = qy.index_select(0, q_index)[:, None]
                length_run = lengths.to(dtype)[:, None]
                sums = torch.empty(owner.numel(), 2, dtype=dtype, device=device)
                for c0 in range(0, owner.numel(), RUN_CHUNK):  # cache-sized blocks of runs
                    c1 = min(owner.numel(), c0 + RUN_CHUNK)
                    wx, wy, wp = (torch.index_select(w, 0, flat_start[c0:c1], out=b[: c1 - c0])
                                  for w, b in zip(windows, buffers))
                    dx = wx.sub_(qx_run[c0:c1]).square_()
                    dy = wy.sub_(qy_run[c0:c1])
                    inside = torch.le(dx.addcmul_(dy, dy), radius * radius, out=dx)
                    inside.mul_(torch.lt(lane[None, :], length_run[c0:c1], out=dy))
                    torch.mv(wp.mul_(inside), ones, out=sums[c0:c1, 0])
                    torch.mv(inside, ones, out=sums[c0:c1, 1])
                sums = sums.to(torch.float64)
                g_total.view(-1).index_add_(0, owner, sums[:, 0])
                g_count.view(-1).index_add_(0, owner, sums[:, 1])
            total.index_copy_(1, sel, g_total)
            count.index_copy_(1, sel, g_count)
        estimate = total.mul_(math.pi * radius * radius).div_(count.clamp_min(1.0))
        return estimate.to(dtype)  # zero where the disc holds no point (total = 0 there)

    #: Cost model (ns) of :meth:`_dense_steps`: per (rollout, band) entry, per tested point, per
    #: (rollout, point) pair of the dense test.
    ENTRY_NS, POINT_NS, PAIR_NS = 70.0, 45.0, 0.7

    def _dense_steps(self, spans, half_widths, k: int, n: int,
                     costs: Optional[Tuple[float, float, float]] = None) -> set:
        """Steps whose dense K × N test is predicted cheaper than the band structure (``costs``:
        entry, point and pair costs in ns; the torch path's by default)."""
        if self.dense != "auto":
            return set(range(len(spans))) if self.dense == "always" else set()
        entry_ns, point_ns, pair_ns = costs if costs is not None else (self.ENTRY_NS, self.POINT_NS,
                                                                        self.PAIR_NS)
        chosen = set()
        for t, (span, a) in enumerate(zip(spans, half_widths)):
            ambiguous = 4.0 * a * n / self.bands + 2.0 * span * n / (self.bands * self.cells)
            band_cost = k * (span * entry_ns + ambiguous * point_ns)
            if k * n * pair_ns < band_cost:
                chosen.add(t)
        return chosen

    @staticmethod
    def _dense_sums(q: torch.Tensor, points: torch.Tensor, joint: torch.Tensor, radius: float,
                    rows: int = 32) -> Tuple[torch.Tensor, torch.Tensor]:
        """Σ P_joint and the count over each disc by testing every point: ``q`` [K, 2], ``points``
        [N, 2], ``joint`` [N] → two [K] (float64). ‖x − q‖² ≤ r² is evaluated as
        −2 q·x + ‖x‖² ≤ r² − ‖q‖² (one matmul per block of ``rows`` rollouts)."""
        dtype = q.dtype
        features = torch.cat((points.t(), (points * points).sum(-1)[None, :]), dim=0)  # [3, N]
        queries = torch.cat((-2.0 * q, torch.ones_like(q[:, :1])), dim=1)  # [K, 3]
        limit = (radius * radius - (q * q).sum(-1))[:, None]
        values = torch.stack((joint.to(dtype), torch.ones_like(joint, dtype=dtype)), dim=1)  # [N, 2]
        out = torch.empty(q.shape[0], 2, dtype=dtype, device=q.device)
        for start in range(0, q.shape[0], rows):
            block = torch.mm(queries[start:start + rows], features)
            mask = torch.le(block, limit[start:start + rows], out=block)
            torch.mm(mask, values, out=out[start:start + rows])
        out = out.to(torch.float64)
        return out[:, 0], out[:, 1]

    def _group_sums(self, cx: torch.Tensor, cy: torch.Tensor, half_x: torch.Tensor,
                    half_y: torch.Tensor, first: torch.Tensor, last: torch.Tensor, width: int,
                    steps: torch.Tensor, cell_start: torch.Tensor, flat_prefix: torch.Tensor,
                    n: int) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """For the steps ``steps`` (S of them) and ``width`` bands per disc: the sum and the count over
        the cells wholly inside each disc, [K, S] each (float64), and the ambiguous index ranges
        (starts and lengths within a step's sorted points, flat [K * S * width * 2])."""
        cells = self.cells
        j = torch.arange(width, dtype=cx.dtype, device=cx.device)
        band = first[..., None] + j  # [K, S, J]
        valid = torch.le(band, last[..., None], out=torch.empty_like(band))
        band = torch.minimum(band, last[..., None])
        lo = band - cy[..., None]
        inv_half_y = (1.0 / half_y)[None, :, None]
        near = torch.maximum(lo, -1.0 - lo).clamp_min_(0.0).mul_(inv_half_y)
        far = torch.maximum(lo.abs_(), (lo + 1.0).abs_()).mul_(inv_half_y)
        hx = half_x[None, :, None]
        outer = near.mul_(near).neg_().add_(1.0).clamp_min_(0.0).sqrt_().mul_(hx)
        inner = far.mul_(far).neg_().add_(1.0).clamp_min_(0.0).sqrt_().mul_(hx)
        centre = cx[..., None]
        c_a = torch.floor(centre - outer).clamp_(0, cells)
        c_d = torch.ceil(centre + outer).clamp_(0, cells)
        c_b = torch.minimum(torch.maximum(torch.ceil(centre - inner), c_a), c_d)
        c_c = torch.minimum(torch.maximum(torch.floor(centre + inner), c_b), c_d)
        base = band.mul_(cells + 1)
        corners = torch.stack((c_a, c_b, c_c, c_d), dim=-1).add_(base[..., None]).mul_(valid[..., None])
        idx = cell_start.index_select(0, corners.reshape(-1).long()).view(corners.shape)  # [K, S, J, 4]
        i_a, i_b, i_c, i_d = idx.unbind(-1)
        step_offset = (steps * (n + 1))[None, :, None]
        inside_sum = (flat_prefix.index_select(0, (i_c + step_offset).reshape(-1))
                      - flat_prefix.index_select(0, (i_b + step_offset).reshape(-1)))
        ones = torch.ones(width, dtype=torch.float64, device=cx.device)
        inside_sum = torch.matmul(inside_sum.view(i_b.shape), ones)
        inside_count = torch.matmul((i_c - i_b).to(torch.float64), ones)
        starts = torch.stack((i_a, i_c), dim=-1).reshape(-1)
        lengths = torch.stack((i_b - i_a, i_d - i_c), dim=-1).reshape(-1)
        return inside_sum, inside_count, starts, lengths
