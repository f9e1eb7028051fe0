"""``exact``: the true joint CP under independence, 1 − Π_o (1 − P^o), P^o = Σ_i φ_i Pr(‖δ_i − q‖ ≤ r).

Culling first (:func:`cull_sigmas` proves the bound): a (step, mode) pair whose mean is r + k σ_major or
more from the bounding box of its step's rollouts is dropped whole, and of the rest only the (rollout,
step, mode) entries that can hold more than Φ̄(k) of the mode are evaluated (k ≈ 6–6.8, chosen so that
the joint CP of every (rollout, step) changes by at most :data:`CULL_TOLERANCE` = 1e-9). In a crowd
most entries are farther apart than that and contribute nothing (``stats`` counts what survives: 6–12 %
of the K · T · Q entries with 48 pedestrians × 4 modes around the robot).

On CPU tensors with numba the compiled path runs (:mod:`.exact_kernel`, float64 inside): rollouts binned
by x per step, each pair visits only the rollouts within its reach, every entry of a mode that is not sharp
is evaluated in the loop by a series — the Poisson series of the noncentral χ² for isotropic modes, Ruben's
series (a mixture of central χ² CDFs) for anisotropic ones, both in P(k+1, y) with y = r²/2σ_min² ≤ 100 and
truncated where the bound P(N+2, y) < 1e-10 — and the joint accumulated per step, no [pairs, K] temporaries.
Sharper modes take Gauss–Hermite (isotropic) or the listed entries go to :func:`.disc_mass.anisotropic_mass`.
Otherwise (CUDA, no numba) the torch path: isotropic pairs reached by some rollout are evaluated densely
over K (a dense SIMD pass is cheaper than gathering there), anisotropic ones only at their surviving
entries. Torch-path kernels:

- isotropic (Σ = s² I to 1e-6 relative) → the Poisson series (y = r²/2s² < 16) bucketed by the
  Horner degree its y needs, or Gauss–Hermite for sharper modes (see :mod:`.disc_mass`);
- anisotropic → :func:`.disc_mass.anisotropic_mass` (a rule and node count per entry), evaluated only
  for the entries with |m₁| < r + kσ₁ and |m₂| < r + kσ₂ in the mode's eigenbasis, in chunks.

``cull=False`` evaluates every entry (the reference of the culling tests; in float32 far entries then
carry the kernels' rounding noise, ~1e-8, which culling removes).

Error: torch path < 1e-6 absolute per agent in float32 (~1e-7 in float64); compiled path ~1e-10 per entry
for modes with y ≤ 100 (isotropic: against a 30-digit reference; anisotropic: against adaptive quadrature),
as the torch path's kernels for sharper ones; plus the float32 rounding of the inputs' differences. Cost on
one CPU thread, K = 400, T = 20: see ``scripts/benchmark_risk``.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple, Union

import numpy as np
import torch

from dra_mppi_ros.jit import optional_kernel
from dra_mppi_ros.risk import disc_mass
from dra_mppi_ros.risk.estimator import RiskEstimator
from dra_mppi_ros.risk.inputs import MIN_STD, MixtureInputs

if TYPE_CHECKING:  # numba is optional: the kernel module is imported when it compiles
    from dra_mppi_ros.risk.exact_kernel import Kernels

#: Relative tolerance under which a covariance counts as isotropic.
ISOTROPY_TOLERANCE = 1e-6
#: Batch of the anisotropic entries the compiled path hands to the vectorised anisotropic kernel.
KERNEL_CHUNK = 16384
#: Largest change of the joint CP of any (rollout, step) that culling may cause (see :func:`cull_sigmas`).
CULL_TOLERANCE = 1e-9
#: The compiled path (float64) uses the Poisson series for isotropic modes up to this y = r²/2s² (Gauss–Hermite
#: above), each pair truncated at the degree whose bound Pr(Pois(y) ≥ N + 2) is below the tolerance (169 terms at
#: y = 100), at most COMPILED_MAX_DEGREE; μ is clamped at COMPILED_MAX_MU (culled entries have μ ≤ 220 at y = 100).
COMPILED_SERIES_MAX_Y = 100.0
COMPILED_SERIES_TOLERANCE = 1e-10
COMPILED_MAX_DEGREE = 192
COMPILED_MAX_MU = 500.0

_LOG = logging.getLogger(__name__)

_CULL_SIGMAS: Dict[int, float] = {}


def normal_tail(x: float) -> float:
    """Φ̄(x) = Pr(Z ≥ x) for a standard normal Z (float64)."""
    return 0.5 * math.erfc(x / math.sqrt(2.0))


def cull_sigmas(num_agents: int, tolerance: float = CULL_TOLERANCE) -> float:
    """The k of the culling test: the smallest k (to 1e-6) with ``num_agents`` · Φ̄(k) ≤ ``tolerance``.

    The bound. For a mode N(μ, Σ) and the disc of radius r centred at q with d = ‖q − μ‖ > r, every
    point z of the disc has u·(z − μ) ≥ d − r for the unit vector u = (q − μ)/d, so the disc lies in a
    half-plane and its mass is at most Pr(uᵀ(δ − μ) ≥ d − r) = Φ̄((d − r)/σ_u), σ_u² = uᵀΣu ≤ λ_max(Σ).
    Likewise, if the disc lies beyond r + k σ_i from μ along a principal axis i (|m_i| ≥ r + k σ_i), its
    mass is at most Φ̄(k). So a (rollout, step, mode) entry is skipped only when d ≥ r + k σ_major
    (isotropic modes, and whole (step, mode) pairs against the rollouts' bounding box, whose distance
    bounds every rollout's from below) or |m_i| ≥ r + k σ_i on a principal axis (anisotropic modes):
    its mass is ≤ Φ̄(k), its weighted contribution to its agent's P^o ≤ φ_i Φ̄(k) with Σ_i φ_i = 1, so
    each P^o drops by at most Φ̄(k), and the joint CP 1 − Π_o (1 − P^o), 1-Lipschitz in each P^o,
    by at most N_o Φ̄(k) ≤ ``tolerance``. E.g. k = 6.0 for one agent, 6.65 for 48, 6.76 for 96.
    """
    n = max(int(num_agents), 1)
    if n not in _CULL_SIGMAS:
        lo, hi = 0.0, 40.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if n * normal_tail(mid) <= tolerance:
                hi = mid
            else:
                lo = mid
        _CULL_SIGMAS[n] = hi
    return _CULL_SIGMAS[n]


_KERNEL_STATE: Dict[str, Any] = {}
#: The smallest y of each Gauss–Hermite row of the compiled path (the rows of :data:`.disc_mass.HERMITE_NODES`).
_HERMITE_MIN_Y = np.array([min_y for min_y, _ in disc_mass.HERMITE_NODES], dtype=np.float64)


def _cpu_array(tensor: torch.Tensor) -> np.ndarray:
    """A CPU tensor's values as a contiguous float32 / float64 numpy array for the kernels."""
    tensor = tensor.detach()
    if tensor.dtype not in (torch.float32, torch.float64):
        tensor = tensor.to(torch.float64)
    return np.ascontiguousarray(tensor.numpy())


def cpu_kernel() -> Optional[Kernels]:
    """The compiled CPU kernel of :mod:`.exact_kernel` (compiled once per process, at the first estimator's
    construction), or None when numba is not importable or cannot compile here (then the torch path runs)."""
    return optional_kernel(_KERNEL_STATE, _compile_exact, "exact", "torch", _LOG)


def _compile_exact() -> Kernels:
    from dra_mppi_ros.risk.exact_kernel import compile_kernel

    return compile_kernel()


def _tables() -> Tuple[np.ndarray, ...]:
    """Gauss–Hermite tables of the kernel: nodes and weights [rows, n] and the node count of each row."""
    if "tables" not in _KERNEL_STATE:
        rows = [disc_mass._half_hermite(nodes) for _, nodes in disc_mass.HERMITE_NODES]
        width = max(len(x) for x, _ in rows)
        h_node = np.zeros((len(rows), width))
        h_weight = np.zeros((len(rows), width))
        for i, (x, w) in enumerate(rows):
            h_node[i, :len(x)], h_weight[i, :len(w)] = x, w
        counts = np.array([len(x) for x, _ in rows], dtype=np.int64)
        _KERNEL_STATE["tables"] = (h_node, h_weight, counts)
    return _KERNEL_STATE["tables"]


class ExactEstimator(RiskEstimator):
    """Exact joint CP (see module docstring). ``chunk`` bounds the anisotropic kernel's batch; ``cull=False``
    evaluates every (rollout, step, mode) entry (the reference culling is tested against).

    After each call ``stats`` holds ``candidates`` (K · T · Q entries), ``pairs_near`` ((step, mode)
    pairs within reach of the rollouts' bounding box) and ``evaluated`` (entries the kernels ran on).
    """

    name = "exact"

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32, chunk: int = KERNEL_CHUNK, cull: bool = True) -> None:
        super().__init__(device, dtype)
        if chunk < 1:
            raise ValueError("chunk must be positive")
        self.chunk = int(chunk)
        self.stats: Dict[str, int] = {"candidates": 0, "pairs_near": 0, "evaluated": 0}
        self.cull = cull
        #: The compiled path's culling k; None: :func:`cull_sigmas`. math.inf evaluates every entry there (the
        #: reference of the compiled path's culling tests; its kernels differ from the torch path's, see
        #: :mod:`.exact_kernel`).
        self.kernel_sigmas: Optional[float] = None

    @property
    def cull(self) -> bool:
        """Whether entries below the bound are culled; False evaluates every entry on the torch path."""
        return self._cull

    @cull.setter
    def cull(self, value: bool) -> None:
        self._cull = bool(value)
        on_cpu = self.device is None or self.device.type == "cpu"
        self._kernel = cpu_kernel() if on_cpu and self._cull else None  # the compiled path culls

    def agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability P^o [K, T, N_o]."""
        return self.step_agent_probabilities(inputs).permute(2, 0, 1)

    def step_agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability laid out [T, N_o, K] (the kernels' layout)."""
        if self._kernel is not None and inputs.positions.device.type == "cpu":
            return self._kernel_path(inputs, per_agent=True)
        q, mu, cov = inputs.positions, inputs.means, inputs.covariances
        k, steps, n_q, n_o = inputs.num_rollouts, inputs.horizon, inputs.num_modes, inputs.num_agents
        sigmas = cull_sigmas(n_o) if self.cull else math.inf
        # Pairs g = t * Q + i (step t, active mode i); every kernel works on [pairs, K].
        mean_tq = mu.transpose(0, 1)  # [T, Q, 2]
        cov_tq = cov.transpose(0, 1).reshape(steps * n_q, 2, 2)
        a, b, c = cov_tq[:, 0, 0], cov_tq[:, 0, 1], cov_tq[:, 1, 1]
        trace = a + c
        isotropic = ((a - c).abs() <= ISOTROPY_TOLERANCE * trace) & (b.abs() <= ISOTROPY_TOLERANCE * trace)
        radius = inputs.radius.repeat(steps)
        weight = inputs.weights.repeat(steps)
        step_index = torch.arange(steps, device=q.device).repeat_interleave(n_q)
        target = step_index * n_o + inputs.agent.repeat(steps)
        result = torch.zeros(steps * n_o, k, dtype=q.dtype, device=q.device)
        q_tk = q.permute(2, 1, 0)  # [2, T, K]
        flat_mean = mean_tq.reshape(-1, 2)
        stats = {"candidates": k * steps * n_q, "pairs_near": steps * n_q, "evaluated": 0}

        if self.cull:
            # (step, mode) pairs that no rollout of their step can reach: the mean is r + k σ_major or more
            # from the rollouts' bounding box, hence from every disc (see cull_sigmas).
            low, high = q.amin(dim=0), q.amax(dim=0)  # [T, 2]
            gap = (torch.maximum(low[step_index] - flat_mean, flat_mean - high[step_index])
                   .clamp_min(0.0).pow(2).sum(-1))
            major_var = 0.5 * trace + torch.sqrt((0.5 * (a - c)) ** 2 + b * b)
            reach = radius + sigmas * major_var.clamp_min(MIN_STD**2).sqrt()
            near = gap < reach * reach
            stats["pairs_near"] = int(near.sum())
        else:
            near = torch.ones_like(isotropic)
        iso_idx = torch.nonzero(near & isotropic).reshape(-1)
        if iso_idx.numel():
            stats["evaluated"] += self._isotropic(result, q_tk, flat_mean, 0.5 * trace, step_index, radius, weight,
                                                  target, iso_idx, sigmas)
        aniso = near & ~isotropic
        if bool(aniso.any()):
            stats["evaluated"] += self._anisotropic(result, q_tk, flat_mean, cov_tq, step_index, radius, weight,
                                                    target, aniso, sigmas)
        self.stats = stats
        return result.reshape(steps, n_o, k)

    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        if self._kernel is not None and inputs.positions.device.type == "cpu":
            return self._kernel_path(inputs, per_agent=False)
        per_agent = self.step_agent_probabilities(inputs).clamp_(0.0, 1.0)
        survival = (1.0 - per_agent).prod(dim=1)  # [T, K]
        return (1.0 - survival).clamp_(0.0, 1.0).t().contiguous()

    def _pair_table(self, inputs: MixtureInputs) -> Dict[str, np.ndarray]:
        """What the compiled path needs of every (step, mode) pair g = t * Q + i that does not depend on the
        rollouts or the origin (kernel kind, series degree and coefficients, variances, axes, reach), float64.

        Kept for the next call while ``inputs`` carries the very covariance tensor of this one (the input
        cache of :func:`.inputs.prepare_inputs` hands the same objects to the samples' and the plan's call
        of one step), so the plan's CP pays only its own culling and loop."""
        cached = self.__dict__.get("_pairs")
        key = (inputs.covariances, inputs.covariances._version, inputs.weights, inputs.weights._version,
               inputs.num_agents)
        if (cached is not None and all(a is b if isinstance(a, torch.Tensor) else a == b
                                       for a, b in zip(cached[0], key))
                and torch.equal(cached[1], inputs.radius) and torch.equal(cached[2], inputs.agent)):
            return cached[3]
        n_o = inputs.num_agents
        sigmas = cull_sigmas(n_o) if self.kernel_sigmas is None else self.kernel_sigmas
        agent_of = inputs.agent.numpy()
        # The kernel folds an agent when its last pair of a step is done: its modes must be contiguous.
        perm = None if bool(np.all(agent_of[1:] >= agent_of[:-1])) else np.argsort(agent_of, kind="stable")
        pick = slice(None) if perm is None else torch.from_numpy(perm)
        limits = _KERNEL_STATE.get("series_limits")
        if limits is None:
            limits = _KERNEL_STATE["series_limits"] = self._kernel.series_limits(COMPILED_SERIES_TOLERANCE,
                                                                                   COMPILED_MAX_DEGREE)
        (r, var, y, inv_y, reach, minor_std, major_std, ex, ey, kind, degree, offset, weight, agent, total,
         listed) = self._kernel.pair_table(
            _cpu_array(inputs.covariances[pick]), _cpu_array(inputs.radius[pick]), _cpu_array(inputs.weights[pick]),
            np.ascontiguousarray(agent_of if perm is None else agent_of[perm], dtype=np.int64), float(sigmas),
            ISOTROPY_TOLERANCE, MIN_STD**2, COMPILED_SERIES_MAX_Y, limits, COMPILED_MAX_DEGREE, _HERMITE_MIN_Y)
        if bool((degree < 0).any()):
            raise RuntimeError("isotropic pairs left without a kernel (bucket table inconsistent)")
        # Series coefficients (isotropic: P(n+1, y) yⁿ / n!; anisotropic: P(n+1, y₁)) up to each pair's own degree,
        # in one flat array filled by the kernel when a rollout first comes within a pair's reach.
        table = {
            "r": r, "var": var, "y": y, "inv_y": inv_y, "reach": reach, "major_std": major_std, "minor_std": minor_std,
            "ex": ex, "ey": ey, "kind": kind, "degree": degree, "offset": offset, "coef": np.empty(int(total)),
            "filled": np.zeros(kind.size, dtype=np.bool_), "perm": perm, "anisotropic": int(listed),
            "weight": weight, "agent": agent,
        }
        self._pairs = (key, inputs.radius.clone(), inputs.agent.clone(), table)
        return table

    def _kernel_path(self, inputs: MixtureInputs, per_agent: bool) -> torch.Tensor:
        """The compiled path (:mod:`.exact_kernel`, float64 inside): the joint CP [K, T] or, with
        ``per_agent``, P^o laid out [T, N_o, K]."""
        kernel = self._kernel
        k, steps, n_q, n_o = inputs.num_rollouts, inputs.horizon, inputs.num_modes, inputs.num_agents
        sigmas = cull_sigmas(n_o) if self.kernel_sigmas is None else self.kernel_sigmas
        pairs = self._pair_table(inputs)
        q64 = np.ascontiguousarray(inputs.positions.detach().to(torch.float64).numpy())  # [K, T, 2]
        means = inputs.means if pairs["perm"] is None else inputs.means[torch.from_numpy(pairs["perm"])]
        mu = np.ascontiguousarray(means.detach().to(torch.float64).numpy())  # [Q, T, 2]; pair g = t * Q + i
        bins = max(16, min(k, 1024))
        order = np.empty((steps, k), dtype=np.int64)
        xs, ys = np.empty((steps, k)), np.empty((steps, k))
        starts = np.empty((steps, bins + 1), dtype=np.int64)
        low, scale, box = np.empty(steps), np.empty(steps), np.empty((steps, 4))
        joint = np.zeros((steps, k))
        agents_out = np.zeros((steps, n_o, k)) if per_agent else np.zeros((0, 0, 0))
        n_near = 0
        n_iso = n_a = 0
        if k and steps and n_q:
            kernel.bin_rows(q64, order, xs, ys, starts, low, scale, box)
            # (step, mode) pairs that no rollout of their step can reach: the mean is r + k σ_major or more from
            # the rollouts' bounding box, hence from every disc (see cull_sigmas).
            near = np.empty(steps * n_q, dtype=np.int64)
            n_near = kernel.near_pairs(box, mu, pairs["reach"], near)
        if n_near:
            kind, r = pairs["kind"], pairs["r"]
            capacity = pairs["anisotropic"] * k
            a_m1, a_m2 = np.empty(capacity), np.empty(capacity)
            a_pair, a_col = np.empty(capacity, dtype=np.int64), np.empty(capacity, dtype=np.int64)
            if capacity:
                n_a = kernel.list_anisotropic(xs, order, ys, starts, low, scale, near, n_near, mu, pairs["reach"],
                                              kind, r, pairs["ex"], pairs["ey"], pairs["minor_std"],
                                              pairs["major_std"], float(sigmas), a_m1, a_m2, a_pair, a_col)
            a_mass = np.zeros(n_a)
            if n_a:
                dtype = self.dtype
                std1 = torch.from_numpy(pairs["minor_std"]).to(dtype)
                std2 = torch.from_numpy(pairs["major_std"]).to(dtype)
                r_t = torch.from_numpy(r).to(dtype)
                chunk = max(self.chunk, KERNEL_CHUNK)
                for start in range(0, n_a, chunk):
                    stop = min(start + chunk, n_a)
                    pair = torch.from_numpy(a_pair[start:stop])
                    mass = disc_mass.anisotropic_mass(torch.from_numpy(a_m1[start:stop]).to(dtype),
                                                      torch.from_numpy(a_m2[start:stop]).to(dtype),
                                                      std1[pair], std2[pair], r_t[pair])
                    a_mass[start:stop] = mass.to(torch.float64).numpy()
            h_node, h_weight, h_count = _tables()
            n_iso = kernel.accumulate(xs, order, ys, starts, low, scale, near, n_near, mu, pairs["reach"], kind,
                                      pairs["degree"], pairs["offset"], pairs["coef"], pairs["filled"], pairs["y"],
                                      pairs["var"], pairs["inv_y"], r, pairs["ex"], pairs["ey"], pairs["minor_std"],
                                      pairs["major_std"], float(sigmas), COMPILED_MAX_MU, h_node, h_weight, h_count,
                                      pairs["weight"], pairs["agent"], a_mass, a_pair, a_col, n_a, joint, agents_out)
        self.stats = {"candidates": k * steps * n_q, "pairs_near": int(n_near), "evaluated": int(n_iso) + int(n_a)}
        if per_agent:
            return torch.from_numpy(agents_out).to(self.dtype)
        return torch.from_numpy(np.ascontiguousarray(joint.T)).to(self.dtype)

    @staticmethod
    def _isotropic(result: torch.Tensor, q_tk: torch.Tensor, means: torch.Tensor, half_trace: torch.Tensor,
                   step_index: torch.Tensor, radius: torch.Tensor, weight: torch.Tensor, target: torch.Tensor,
                   idx: torch.Tensor, sigmas: float) -> int:
        """Add the isotropic pairs ``idx``' weighted masses to ``result`` [T * N_o, K], densely over the K
        rollouts (SIMD-friendly: on CPUs and GPUs a dense pass beats gathering the surviving entries) for
        the pairs that some rollout reaches within r + ``sigmas`` s; returns the entries evaluated. The
        other arguments are [G] per pair (``q_tk`` [2, T, K])."""
        k = q_tk.shape[2]
        step = step_index[idx]
        dx = q_tk[0].index_select(0, step).sub_(means[idx, 0, None])
        dy = q_tk[1].index_select(0, step).sub_(means[idx, 1, None])
        d2 = torch.addcmul(dx.mul_(dx), dy, dy)  # [G_iso, K]
        variance = half_trace[idx].clamp_min(MIN_STD**2)
        if not math.isinf(sigmas):
            reach = radius[idx] + sigmas * variance.sqrt()
            keep = d2.amin(dim=1) < reach * reach
            if not bool(keep.all()):
                d2, idx, variance = d2[keep], idx[keep], variance[keep]
        r_iso = radius[idx]
        y = r_iso * r_iso / (2.0 * variance)
        weight, target = weight[idx], target[idx]
        remaining = torch.ones_like(y, dtype=torch.bool)
        for degree, max_y in disc_mass.SERIES_BUCKETS:
            band = remaining & (y <= min(max_y, disc_mass.SERIES_MAX_Y))
            remaining &= ~band
            sel = torch.nonzero(band).reshape(-1)
            if sel.numel() == 0:
                continue
            coefficients = disc_mass.series_coefficients(y[sel], degree)
            mu = d2.index_select(0, sel).mul_((0.5 / variance[sel])[:, None]).clamp_max_(disc_mass.SERIES_MAX_MU)
            mass = disc_mass.isotropic_mass_series(mu, coefficients)
            result.index_add_(0, target[sel], mass.mul_(weight[sel, None]))
        for min_y, nodes in disc_mass.HERMITE_NODES:
            band = remaining & (y >= min_y)
            remaining &= ~band
            sel = torch.nonzero(band).reshape(-1)
            if sel.numel() == 0:
                continue
            distance = d2.index_select(0, sel).sqrt_()
            mass = disc_mass.isotropic_mass_hermite(distance, variance[sel, None].sqrt(), r_iso[sel, None], nodes)
            result.index_add_(0, target[sel], mass.mul_(weight[sel, None]))
        if bool(remaining.any()):
            raise RuntimeError("isotropic pairs left without a kernel (bucket table inconsistent)")
        return int(idx.numel()) * k

    def _anisotropic(self, result: torch.Tensor, q_tk: torch.Tensor, means: torch.Tensor,
                     covariances: torch.Tensor, step_index: torch.Tensor, radius: torch.Tensor,
                     weight: torch.Tensor, target: torch.Tensor, selected: torch.Tensor, sigmas: float) -> int:
        k = q_tk.shape[2]
        idx = torch.nonzero(selected).reshape(-1)
        minor_axis, minor_std, major_std = disc_mass.principal_axes(covariances[idx], MIN_STD)
        step = step_index[idx]
        # Mean relative to each rollout's disc, on the minor / major axis: [G_a, K].
        ox = means[idx, 0, None] - q_tk[0, step]
        oy = means[idx, 1, None] - q_tk[1, step]
        ex, ey = minor_axis[:, 0, None], minor_axis[:, 1, None]
        m1 = ox * ex + oy * ey
        m2 = oy * ex - ox * ey
        r = radius[idx]
        if math.isinf(sigmas):
            pairs = torch.nonzero(torch.ones_like(m1, dtype=torch.bool))
        else:
            # The disc lies beyond r + k σ on one principal axis: mass <= Φ̄(k) (see cull_sigmas).
            reach1 = (r + sigmas * minor_std)[:, None]
            reach2 = (r + sigmas * major_std)[:, None]
            pairs = torch.nonzero((m1.abs() < reach1) & (m2.abs() < reach2))
        flat = result.view(-1)
        for start in range(0, pairs.shape[0], self.chunk):
            rows, cols = pairs[start:start + self.chunk].unbind(1)
            mass = disc_mass.anisotropic_mass(m1[rows, cols], m2[rows, cols], minor_std[rows],
                                              major_std[rows], r[rows])
            group = idx[rows]
            flat.index_add_(0, target[group] * k + cols, mass * weight[group])
        return int(pairs.shape[0])
