"""Tail bounds for the statistical tests (no scipy needed).

Every statistical test in ``autograder/tests`` allots itself a false-failure
probability ``delta`` (at most 1e-4 per test; we use 1e-5 and split it over
the quantities a test checks, Bonferroni) and derives its acceptance region
from one of these:

* ``binomial_band(n, p, delta)``: the exact central region of Binomial(n, p),
  computed from the pmf in log space: P(X < lo) <= delta/2 and
  P(X > hi) <= delta/2.
* ``hoeffding_radius(sum_sq_ranges, delta)``: for a sum of independent terms,
  term i lying in an interval of length c_i,
  P(|S - E S| >= x) <= 2 exp(-2 x^2 / sum c_i^2) (Hoeffding 1963); returns x.
  The same bound holds for a martingale whose increments lie in predictable
  intervals of length c_i (Azuma-Hoeffding).
"""

from __future__ import annotations

import math

import numpy as np


def _log_pmf(n: int, p: float) -> np.ndarray:
    k = np.arange(n + 1)
    log_binom = np.array([math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) for i in k])
    with np.errstate(divide="ignore"):
        return log_binom + k * np.log(p) + (n - k) * np.log1p(-p)


def binomial_band(n: int, p: float, delta: float) -> tuple[int, int]:
    """Smallest-ish [lo, hi] with P(X < lo) <= delta/2 and P(X > hi) <= delta/2, X ~ Bin(n, p)."""
    n = int(n)
    if p <= 0.0:
        return 0, 0
    if p >= 1.0:
        return n, n
    pmf = np.exp(_log_pmf(n, p))
    cdf = np.cumsum(pmf)
    sf = np.cumsum(pmf[::-1])[::-1]  # sf[k] = P(X >= k)
    lo = int(np.searchsorted(cdf, delta / 2, side="right"))  # P(X <= lo-1) <= delta/2
    above = np.flatnonzero(sf <= delta / 2)  # P(X >= k) <= delta/2
    hi = int(above[0]) - 1 if len(above) else n
    return lo, hi


def hoeffding_radius(sum_sq_ranges: float, delta: float) -> float:
    """x with 2 exp(-2 x^2 / sum c_i^2) = delta."""
    return math.sqrt(max(sum_sq_ranges, 0.0) * math.log(2.0 / delta) / 2.0)
