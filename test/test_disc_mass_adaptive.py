"""The adaptive anisotropic disc-mass kernel (:func:`disc_mass.anisotropic_mass`) against a high-accuracy reference.

The reference integrates the same 1-D form (u over the minor axis, θ with u = r sin θ) with composite Gauss–Legendre
rules split at the mean and at the chord transitions (2816 nodes per entry, window ±8.5σ), itself checked against
``scipy.integrate.quad``. Entries cover the planner's range — r 0.45–0.9 m, σ₁ 1e-4–1.5 m, σ₂/σ₁ 1–10, offsets in
the cull box |m_i| < r + 6.8σ_i — with its hard corners: narrow windows inside the disc, windows straddling the edge
u = ±r, means on the disc's boundary circle, far entries at the cull boundary, axis ratio 10, and entries close to
the bin edges of the kernel's tables (where a cell's node count is tightest).
"""

from __future__ import annotations

import math
from typing import Dict, List, Tuple

import numpy as np
import pytest
import torch

from dra_mppi_ros.risk import disc_mass

TOLERANCE = 1e-7
Entries = Tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


def reference(m1: torch.Tensor, m2: torch.Tensor, s1: torch.Tensor, s2: torch.Tensor, r: torch.Tensor,
              parts: int = 8, nodes: int = 32, chunk: int = 2048) -> torch.Tensor:
    """Disc mass (float64) by composite Gauss–Legendre in θ over m₁ ± 8.5σ₁, split at the mean (±2σ₁) and where
    the chord crosses |m₂| (±7σ₂), each piece into ``parts`` with ``nodes`` nodes."""
    m1, m2, s1, s2, r = (t.to(torch.float64) for t in (m1, m2, s1, s2, r))
    x, w = (torch.as_tensor(v) for v in np.polynomial.legendre.leggauss(nodes))
    frac = torch.linspace(0.0, 1.0, parts + 1, dtype=torch.float64)
    out = torch.empty_like(m1)
    for a in range(0, m1.numel(), chunk):
        M1, M2, S1, S2, R = (t[a:a + chunk] for t in (m1, m2, s1, s2, r))
        lo, hi = _angle(torch.asin, M1 - 8.5 * S1, R), _angle(torch.asin, M1 + 8.5 * S1, R)
        b = M2.abs()
        cuts = [lo, hi] + [_angle(torch.asin, M1 + d * S1, R) for d in (-2, 0, 2)]
        for v in (b, b - 7 * S2, b + 7 * S2):
            cuts += [_angle(torch.acos, v, R), -_angle(torch.acos, v, R)]
        bps = torch.sort(torch.minimum(torch.maximum(torch.stack(cuts, 1), lo[:, None]), hi[:, None]), 1)[0]
        a0 = (bps[:, :-1, None] + (bps[:, 1:, None] - bps[:, :-1, None]) * frac[None, None, :-1]).flatten(1)
        a1 = (bps[:, :-1, None] + (bps[:, 1:, None] - bps[:, :-1, None]) * frac[None, None, 1:]).flatten(1)
        half, mid = 0.5 * (a1 - a0), 0.5 * (a1 + a0)
        th = mid[:, :, None] + half[:, :, None] * x
        u, h = R[:, None, None] * torch.sin(th), R[:, None, None] * torch.cos(th)
        z = (u - M1[:, None, None]) / S1[:, None, None]
        k = 1.0 / (math.sqrt(2.0) * S2[:, None, None])
        f = torch.exp(-0.5 * z * z) / (S1[:, None, None] * math.sqrt(2.0 * math.pi)) * h * 0.5 * (
            torch.erf((h - M2[:, None, None]) * k) + torch.erf((h + M2[:, None, None]) * k))
        out[a:a + chunk] = ((f * w).sum(-1) * half).sum(-1)
    return out


def _angle(fn, value: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    return fn((value / radius).clamp(-1.0, 1.0))


def _quad_mass(m1: float, m2: float, s1: float, s2: float, r: float) -> float:
    """The mass by ``scipy.integrate.quad`` over u, with breakpoints at the mean and the chord transitions."""
    from scipy import integrate

    def f(u: float) -> float:
        h = math.sqrt(max(r * r - u * u, 0.0))
        chord = 0.5 * (math.erf((h - m2) / (math.sqrt(2) * s2)) + math.erf((h + m2) / (math.sqrt(2) * s2)))
        return math.exp(-0.5 * ((u - m1) / s1) ** 2) / (s1 * math.sqrt(2 * math.pi)) * chord

    lo, hi = max(-r, m1 - 9 * s1), min(r, m1 + 9 * s1)
    if lo >= hi:
        return 0.0
    points = [m1 - 2 * s1, m1, m1 + 2 * s1]
    for d in (-6 * s2, -3 * s2, 0.0, 3 * s2, 6 * s2):
        if 0 <= abs(m2) + d < r:
            points += [math.sqrt(r * r - (abs(m2) + d) ** 2) * sg for sg in (-1, 1)]
    points = sorted(p for p in set(points) if lo < p < hi)
    value, _ = integrate.quad(f, lo, hi, points=points or None, epsabs=1e-14, epsrel=1e-12, limit=500)
    return value


def _uniform(n: int, g: torch.Generator) -> torch.Tensor:
    return torch.rand(n, generator=g, dtype=torch.float64)


def _scales(n: int, g: torch.Generator, ratio: float = 10.0) -> Tuple[torch.Tensor, ...]:
    r = 0.45 + 0.45 * _uniform(n, g)
    s1 = 10 ** (-4 + math.log10(1.5e4) * _uniform(n, g))
    s2 = s1 * (1 + 1e-5) * ratio ** _uniform(n, g)
    return r, s1, s2


def regimes(n: int, seed: int) -> Dict[str, Entries]:
    """Entries (m₁, m₂, σ₁, σ₂, r), float64, per regime."""
    g = torch.Generator().manual_seed(seed)
    u = lambda: _uniform(n, g)  # noqa: E731
    sign = lambda: torch.where(u() < 0.5, -1.0, 1.0)  # noqa: E731
    out: Dict[str, Entries] = {}
    r, s1, s2 = _scales(n, g)
    out["uniform"] = ((2 * u() - 1) * (r + 6.8 * s1), (2 * u() - 1) * (r + 6.8 * s2), s1, s2, r)
    r, s1, s2 = _scales(n, g)
    out["edge"] = (sign() * (r + (12 * u() - 6) * s1), (2 * u() - 1) * (r + 6.8 * s2), s1, s2, r)
    r, s1, s2 = _scales(n, g)
    phi, rho = 2 * math.pi * u(), r + (12 * u() - 6) * torch.sqrt(s1 * s2)
    out["boundary"] = (rho * torch.cos(phi), rho * torch.sin(phi), s1, s2, r)
    r, s1, s2 = _scales(n, g)
    pick = u() < 0.5
    m1 = torch.where(pick, sign() * (r + 6.8 * s1) * (1 - 1e-3 * u()), (2 * u() - 1) * (r + 6.8 * s1))
    m2 = torch.where(~pick, sign() * (r + 6.8 * s2) * (1 - 1e-3 * u()), (2 * u() - 1) * (r + 6.8 * s2))
    out["cull boundary"] = (m1, m2, s1, s2, r)
    r, s1, _ = _scales(n, g)
    s2 = 10 * s1 * (1 + 1e-3 * u())
    out["axis ratio 10"] = ((2 * u() - 1) * (r + 6.8 * s1), (2 * u() - 1) * (r + 6.8 * s2), s1, s2, r)
    r = 0.45 + 0.45 * u()
    s1 = r * 10 ** (-4 + 3 * u())
    s2 = s1 * 10 ** u()
    out["narrow inside"] = ((2 * u() - 1) * (r - 6 * s1), (2 * u() - 1) * (r + 6.8 * s2), s1, s2, r)
    r = 0.45 + 0.45 * u()  # crowd-like: prediction uncertainty 0.06-0.3 m, stretched up to 3 along the walk
    s1 = 0.06 + 0.24 * u()
    s2 = s1 * (1 + 2 * u())
    out["crowd"] = ((2 * u() - 1) * (r + 6.8 * s1), (2 * u() - 1) * (r + 6.8 * s2), s1, s2, r)
    return out


def near_bin_edges(count: int, seed: int) -> Entries:
    """Entries whose table cell changes when σ or the offsets move by 2 % (close to a bin edge, where the cell's
    node count is the tightest), drawn from the regimes."""
    pool = [torch.cat(parts) for parts in zip(*regimes(40000, seed).values())]
    m1, m2, s1, s2, r = pool
    a1, a2 = m1.abs(), m2.abs()

    def cells(a: torch.Tensor, b: torch.Tensor, sa: torch.Tensor, sb: torch.Tensor) -> torch.Tensor:
        i_b = disc_mass.bound_decade(a1, a2, s1, s2, r)
        return disc_mass.plan_cells(a, b, sa, sb, r, i_b)[0].clone()

    base = cells(a1, a2, s1, s2)
    near = torch.zeros_like(base, dtype=torch.bool)
    for f1, f2, d1, d2 in ((1.02, 1.0, 0, 0), (0.98, 1.0, 0, 0), (1.0, 1.02, 0, 0), (1.0, 0.98, 0, 0),
                           (1.0, 1.0, 0.02, 0), (1.0, 1.0, -0.02, 0), (1.0, 1.0, 0, 0.02), (1.0, 1.0, 0, -0.02)):
        near |= cells((a1 + d1 * s1).abs(), (a2 + d2 * s2).abs(), s1 * f1, s2 * f2) != base
    idx = torch.nonzero(near).view(-1)
    idx = idx[torch.randperm(idx.numel(), generator=torch.Generator().manual_seed(seed))[:count]]
    return tuple(t[idx] for t in pool)  # type: ignore[return-value]


@pytest.fixture(scope="module")
def cases() -> Dict[str, Tuple[Entries, torch.Tensor]]:
    out = {name: (entries, reference(*entries)) for name, entries in regimes(900, seed=1).items()}
    edges = near_bin_edges(3000, seed=2)
    out["bin edges"] = (edges, reference(*edges))
    return out


def test_reference_against_scipy() -> None:
    pytest.importorskip("scipy.integrate")
    entries = regimes(4, seed=3)
    rows = [tuple(float(t[i]) for t in e) for e in entries.values() for i in range(2)]
    rows = [row for row in rows if row[2] >= 1e-3][:10]
    got = reference(*(torch.tensor(c, dtype=torch.float64) for c in zip(*rows)))
    for row, value in zip(rows, got.tolist()):
        assert value == pytest.approx(_quad_mass(*row), abs=1e-11)


def test_accuracy_per_regime(cases: Dict[str, Tuple[Entries, torch.Tensor]]) -> None:
    errors = {}
    for name, (entries, ref) in cases.items():
        errors[name] = float((disc_mass.anisotropic_mass(*entries) - ref).abs().max())
    assert max(errors.values()) <= TOLERANCE, errors


def by_rule(entries: Entries) -> Tuple[torch.Tensor, Dict[Tuple[int, int], torch.Tensor]]:
    """Each entry evaluated with the rule and node count its cell prescribes (no merging into larger node
    counts): the masses and, per (rule, nodes), the indices of its entries."""
    m1, m2, s1, s2, r = entries
    rules = disc_mass.anisotropic_rules()
    out = torch.zeros_like(m1)
    groups: Dict[Tuple[int, int], List[torch.Tensor]] = {}
    for start in range(0, m1.numel(), disc_mass.PLAN_CHUNK):
        part = slice(start, start + disc_mass.PLAN_CHUNK)
        codes, params, _ = disc_mass.anisotropic_plan(m1[part].abs(), m2[part].abs(), s1[part], s2[part], r[part])
        for code in torch.unique(codes).tolist():
            kind, nodes = rules[code]
            idx = torch.nonzero(codes == code).view(-1)
            if kind != disc_mass.KIND_ZERO:
                out[start + idx] = disc_mass._RULES[kind](params.index_select(1, idx), nodes)
            groups.setdefault((kind, nodes), []).append(start + idx)
    return out, {key: torch.cat(parts) for key, parts in groups.items()}


def test_every_rule_is_exercised_and_accurate(cases: Dict[str, Tuple[Entries, torch.Tensor]]) -> None:
    """Each (rule, node count) group of the plan at its own node count, against the reference."""
    entries = tuple(torch.cat(parts) for parts in zip(*(e for e, _ in cases.values())))
    ref = torch.cat([ref for _, ref in cases.values()])
    mass, groups = by_rule(entries)  # type: ignore[arg-type]
    assert {kind for kind, _ in groups} == {disc_mass.KIND_ZERO, disc_mass.KIND_FULL, disc_mass.KIND_HERMITE,
                                           disc_mass.KIND_THETA, disc_mass.KIND_TRAPEZOID}
    worst = {key: float((mass[idx] - ref[idx]).abs().max()) for key, idx in groups.items()}
    assert max(worst.values()) <= TOLERANCE, {k: v for k, v in worst.items() if v > TOLERANCE}


def _lowered(table: Tuple[str, ...]) -> Tuple[str, ...]:
    """The table with every node count one step down its own ladder (the smallest stays)."""
    ladder = sorted({int(v) for row in table for v in row.split()} - {0})
    down = {n: ladder[max(i - 1, 0)] for i, n in enumerate(ladder)}
    down[0] = 0
    return tuple(" ".join(str(down[int(v)]) for v in row.split()) for row in table)


def test_bin_edge_entries_catch_too_few_nodes(cases: Dict[str, Tuple[Entries, torch.Tensor]],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """With every table entry one node step lower, the bin-edge entries evaluated at their cells' node counts are
    no longer within the tolerance: they probe the cells where the counts are tight, so the accuracy tests fail
    when a cell gets too few nodes."""
    entries, ref = cases["bin edges"]
    assert float((by_rule(entries)[0] - ref).abs().max()) <= TOLERANCE
    for name in ("HERMITE_TABLE", "THETA_TABLE", "TRAPEZOID_TABLE"):
        monkeypatch.setattr(disc_mass, name, _lowered(getattr(disc_mass, name)))
    for name in ("_SCORE_CACHE", "_DECODE"):  # derived from the tables
        monkeypatch.setattr(disc_mass, name, type(getattr(disc_mass, name))())
    err = (by_rule(entries)[0] - ref).abs()
    assert float(err.max()) > 5 * TOLERANCE
    assert int((err > TOLERANCE).sum()) >= 10


def test_float32_matches_float64() -> None:
    """float32 against float64 on the same (float32-rounded) inputs, for σ₁ ≥ 0.02 m: below that the float32
    rounding of r − u (~1e-7 r) is no longer small against σ, for any float32 kernel."""
    entries = [torch.cat(parts) for parts in zip(*regimes(1500, seed=4).values())]
    keep = entries[2] >= 0.02
    single = [t[keep].to(torch.float32) for t in entries]
    got = disc_mass.anisotropic_mass(*single)
    assert got.dtype == torch.float32
    expected = disc_mass.anisotropic_mass(*(t.to(torch.float64) for t in single))
    assert float((got.to(torch.float64) - expected).abs().max()) <= 2e-6


def test_skipped_entries_have_negligible_mass(cases: Dict[str, Tuple[Entries, torch.Tensor]]) -> None:
    """Entries whose bound is below 1e-9 come out as 0 and their mass is indeed below 1e-9."""
    for entries, ref in cases.values():
        m1, m2, s1, s2, r = entries
        skipped = disc_mass.bound_decade(m1.abs(), m2.abs(), s1, s2, r) < disc_mass.SKIP_BINS
        assert bool((disc_mass.anisotropic_mass(*entries)[skipped] == 0).all())
        assert bool((ref[skipped] < 1e-9).all())


def test_symmetry_independence_and_empty_input() -> None:
    m1, m2, s1, s2, r = (torch.cat(parts) for parts in zip(*regimes(3000, seed=5).values()))
    assert m1.numel() > disc_mass.PLAN_CHUNK
    whole = disc_mass.anisotropic_mass(m1, m2, s1, s2, r)
    assert torch.equal(whole, disc_mass.anisotropic_mass(-m1, -m2, s1, s2, r))
    for part in (slice(100, 2100), slice(7, 8), torch.randperm(m1.numel(), generator=torch.Generator().manual_seed(0))):
        # an entry's rule depends on that entry alone: the same masses whatever else is in the call
        alone = disc_mass.anisotropic_mass(m1[part], m2[part], s1[part], s2[part], r[part])
        assert torch.allclose(alone, whole[part], rtol=1e-13, atol=1e-15)
    empty = torch.zeros(0, dtype=torch.float64)
    assert disc_mass.anisotropic_mass(empty, empty, empty, empty, empty).shape == (0,)


def test_fixed_node_count_is_the_plain_theta_rule() -> None:
    """``nodes=n``: n-node Gauss–Legendre in θ over m₁ ± 6σ₁ (the kernel before the adaptive rules)."""
    m1, m2, s1, s2, r = regimes(200, seed=6)["uniform"]
    x, w = (torch.as_tensor(v) for v in np.polynomial.legendre.leggauss(24))
    lo = torch.asin(((m1.abs() - 6 * s1) / r).clamp(-1, 1))
    hi = torch.asin(((m1.abs() + 6 * s1) / r).clamp(-1, 1))
    th = 0.5 * (hi + lo)[:, None] + 0.5 * (hi - lo)[:, None] * x
    u, h = r[:, None] * torch.sin(th), r[:, None] * torch.cos(th)
    z = (u - m1.abs()[:, None]) / s1[:, None]
    k = 1 / (math.sqrt(2) * s2[:, None])
    f = torch.exp(-0.5 * z * z) * h * (torch.erf((h - m2[:, None]) * k) + torch.erf((h + m2[:, None]) * k))
    expected = (f * w).sum(1) * 0.5 * (hi - lo) / (2 * s1 * math.sqrt(2 * math.pi))
    got = disc_mass.anisotropic_mass(m1, m2, s1, s2, r, nodes=24)
    assert torch.allclose(got, expected, rtol=1e-10, atol=1e-13)


def test_tables_have_the_plan_shape() -> None:
    shapes: List[Tuple[Tuple[str, ...], int]] = [(disc_mass.HERMITE_TABLE, disc_mass.SLOPE_BINS),
                                                 (disc_mass.THETA_TABLE,
                                                  disc_mass.SPREAD_BINS * disc_mass.SHARPNESS_BINS),
                                                 (disc_mass.TRAPEZOID_TABLE,
                                                  disc_mass.SPREAD_BINS * disc_mass.SHARPNESS_BINS)]
    for table, rows in shapes:
        assert len(table) == rows
        assert all(len(row.split()) == disc_mass.BOUND_BINS for row in table)
    assert set(disc_mass.HERMITE_TABLE[-1].split()) == {"0"}  # slope ≥ 1: no Hermite rule
