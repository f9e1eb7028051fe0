"""Small-sample statistics for the scorer's tables: success rates with Wilson intervals, Fisher's exact test
between planners, order statistics of durations and compute times.

- **Wilson score interval** (Wilson 1927; recommended over the normal "Wald" interval for proportions near 0 or 1
  by Brown, Cai & DasGupta 2001, Statistical Science 16(2)): for ``k`` successes of ``n`` and ``z`` the normal
  quantile of the confidence level (1.96 for 95 %),
  ``centre = (p + z^2 / 2n) / (1 + z^2 / n)``, ``half = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)``.
  At 100 of 100 the 95 % interval is [96.3, 100] %: a table of 100 runs cannot show an SR above 96 % with 95 %
  confidence.
- **Fisher's exact test** (two-sided, ``scipy.stats.fisher_exact``; scipy is a dependency already) on the 2 x 2
  table successes / failures of two planners on the same scenario: the probability, under "both planners have
  the same SR", of a table at least as extreme as the one observed (tables no more likely than it).
- **McNemar's exact test** (McNemar 1947; the exact, binomial form for small counts, Fagerland, Lydersen & Laake
  2013, BMC Med. Res. Methodol. 13:91) for two configurations run on the *same* seeds: of the pairs whose outcomes
  differ, ``b`` favour one and ``c`` the other; under "the same rate" ``b ~ Binomial(b + c, 1/2)``, and the
  two-sided p-value is ``min(1, 2 P(X <= min(b, c)))``. Paired seeds remove the seed-to-seed variance that
  Fisher's test on the two totals carries, so it is the test for sweeps and campaigns that share seeds.
- **Percentiles**: numpy's default (linear interpolation between order statistics).
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

#: Normal quantile of a two-sided 95 % interval.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> Tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of a proportion, in [0, 1]; ``(nan, nan)`` when ``n == 0``."""
    if n <= 0:
        return float("nan"), float("nan")
    if not 0 <= successes <= n:
        raise ValueError("successes must be in [0, n], got %r of %r" % (successes, n))
    p = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    low, high = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:
        low = 0.0
    if successes == n:
        high = 1.0
    return low, high


def fisher_exact_p(successes_a: int, n_a: int, successes_b: int, n_b: int) -> float:
    """Two-sided p-value of Fisher's exact test that two success proportions are equal; NaN if a group is empty."""
    if n_a <= 0 or n_b <= 0:
        return float("nan")
    from scipy.stats import fisher_exact

    table = [[successes_a, n_a - successes_a], [successes_b, n_b - successes_b]]
    return float(min(1.0, fisher_exact(table, alternative="two-sided")[1]))


def mcnemar_exact_p(only_first: int, only_second: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pair counts (``only_first``: pairs where only the
    first of two paired configurations has the outcome, ``only_second`` the reverse); 1.0 when none differ."""
    if only_first < 0 or only_second < 0:
        raise ValueError("discordant counts must be >= 0, got %r and %r" % (only_first, only_second))
    n = only_first + only_second
    if n == 0:
        return 1.0
    from scipy.stats import binom

    return float(min(1.0, 2.0 * binom.cdf(min(only_first, only_second), n, 0.5)))


def percentiles(values: Sequence[float], qs: Sequence[float]) -> Tuple[float, ...]:
    """Percentiles ``qs`` (0..100) of the finite ``values``; NaN each when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return tuple(float("nan") for _ in qs)
    return tuple(float(x) for x in np.percentile(v, list(qs)))
