"""Tail bounds for the statistical grading tests, and their false-failure budget (no scipy needed).

The budget
----------
A correct submission must not lose a point by bad luck.  Every statistical
test declares the false-failure probability ``delta`` it allows itself with a
marker, ``@pytest.mark.false_failure(delta)``, reads it back with
``declared_delta(request)`` and splits it over the quantities it checks
(Bonferroni).  The declared deltas of all tests add up to at most
``SUBMISSION_BUDGET`` (1e-5): whatever way a correct submission samples, it
loses a point by chance with probability <= 1e-5 (union bound over the tests).
``tests/test_false_failure_budget.py`` checks the sum and that each test
spends no more than it declares; ``benchmarks/bench_false_failure_budget.py``
prints each test's declared delta, the real rate of the regions it built
(exact for binomial regions, a Chernoff bound for Hoeffding bands, the
declared level where nothing tighter is computed) and the totals.

The risk is correlated across a class: the term's grading seed is shared,
and a student who follows the docstrings draws the reference's random stream
bit for bit, so that student's statistics are the reference's.  That is why a
grading seed is checked before it grades (``autograder/seed_check.py``:
``grade --seed K`` and ``gradescope-bundle --seed K`` first grade the
reference and differently-sampling correct implementations at K).  Students
who sample differently see draws of their own: for them the budget is a
per-submission probability.

The bounds
----------
* ``binomial_band(n, p, delta)``: the exact central region of Binomial(n, p),
  computed from the pmf in log space: P(X < lo) <= delta/2 and
  P(X > hi) <= delta/2.
* ``hoeffding_radius(sum_sq_ranges, delta)``: for a sum of independent terms,
  term i lying in an interval of length c_i,
  P(|S - E S| >= x) <= 2 exp(-2 x^2 / sum c_i^2) (Hoeffding 1963); returns x.
  The same bound holds for a martingale whose increments lie in predictable
  intervals of length c_i with sum c_i^2 fixed in advance (Azuma-Hoeffding).
* ``freedman_radius(variance, delta, max_variance=...)``: for a martingale
  whose increments are at most ``bound`` in absolute value, a radius that
  adapts to the realised predictable variance V = sum_t Var(X_t | past)
  (Freedman 1975, Thm 1.6, in Bennett's form, made valid for a random V by a
  union over a geometric grid of variance levels).  Where the variance is
  small (a peaked policy) the band is much narrower than Hoeffding's.
* ``linear_tail_bound(coef, values, probs, x)``: for S = sum_t coef_t r_t with
  independent discrete r_t of known law, the Chernoff bound
  inf_l E exp(l (S - E S) - l x) on each tail, computed from the exact moment
  generating function: the "real rate" of a Hoeffding band, used by the budget
  benchmark.

* ``likelihood_ratio_test(steps, delta)``: does a sequence of choices look
  drawn from the stated policies, against a few named alternatives
  (Ville/Markov on the average likelihood ratio)?

Recording.  Inside ``with recording() as records:`` every region built by
``binomial_band``, ``hoeffding_radius``, ``freedman_radius`` (unless
called with ``record=False``) and ``likelihood_ratio_test``, and every band passed to ``record``, is
appended to ``records`` as ``Region(level, real, kind)``: its nominal level and its real false-failure
probability (None when unknown).
The budget benchmark and test run the grading tests in-process with the
reference and add them up per test.  Outside ``recording()`` nothing is kept.

This module is the one recorded path: a grading test turns a delta into a
verdict only through the functions here (``tests/test_false_failure_budget.py``
fails on grading code that computes a tail threshold of its own, and on a
test whose recorded regions do not add up to the delta it declares).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

#: The false-failure probability allowed for one whole submission (all statistical tests together).
SUBMISSION_BUDGET = 1e-5

#: The marker a statistical grading test declares its delta with: ``@pytest.mark.false_failure(1e-6)``.
MARKER = "false_failure"


def declared_delta(request) -> float:
    """The ``false_failure`` marker's delta of the running test (pytest's ``request`` fixture).

    A statistical test without the marker, or with a bad value, is a bug in
    the grader: it raises (the plugin reports a grader error).
    """
    marker = request.node.get_closest_marker(MARKER)
    if marker is None or len(marker.args) != 1:
        raise ValueError(f"{request.node.name} uses a statistical bound but declares no "
                         f"@pytest.mark.{MARKER}(delta) (see autograder/stats.py)")
    delta = marker.args[0]
    if isinstance(delta, bool) or not isinstance(delta, (int, float)) or not 0 < delta <= SUBMISSION_BUDGET:
        raise ValueError(f"{request.node.name}: @pytest.mark.{MARKER}({delta!r}) must be in (0, {SUBMISSION_BUDGET:g}]")
    return float(delta)


def fmt_delta(delta: float) -> str:
    """1e-06 -> '1e-6', 3.3e-07 -> '3.3e-7' (how docstrings and messages write a probability)."""
    mantissa, exponent = f"{delta:.1e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exponent)}"


# --------------------------------------------------------------------------- recording


@dataclass(frozen=True)
class Region:
    """One acceptance region a test built: its nominal false-failure level and real probability (None: unknown)."""

    level: float
    real: float | None
    kind: str


_RECORDS: list | None = None


@contextlib.contextmanager
def recording():
    """Collect every region built inside the block (a list of ``Region``)."""
    global _RECORDS
    previous, _RECORDS = _RECORDS, []
    try:
        yield _RECORDS
    finally:
        _RECORDS = previous


def recording_active() -> bool:
    """True inside ``recording()`` (lets a caller skip computing a real rate nobody collects)."""
    return _RECORDS is not None


def record(level: float, real: float | None, kind: str) -> None:
    """Note an acceptance region built without the functions here (no-op outside ``recording()``)."""
    _record(level, real, kind)


def _record(level: float, real: float | None, kind: str) -> None:
    if _RECORDS is not None:
        _RECORDS.append(Region(float(level), None if real is None else float(real), kind))


# --------------------------------------------------------------------------- binomial


def _log_pmf(n: int, p: float) -> np.ndarray:
    k = np.arange(n + 1)
    log_binom = np.array([math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) for i in k])
    with np.errstate(divide="ignore"):
        return log_binom + k * np.log(p) + (n - k) * np.log1p(-p)


def binomial_band(n: int, p: float, delta: float, *, record: bool = True) -> tuple[int, int]:
    """Smallest-ish [lo, hi] with P(X < lo) <= delta/2 and P(X > hi) <= delta/2, X ~ Bin(n, p).

    An acceptance region: recorded (see ``recording``) with its exact outside
    mass P(X < lo) + P(X > hi).  ``record=False`` for other uses (the bands of
    known mistakes).
    """
    lo, hi, outside = _binomial_band(n, p, delta)
    if record:
        _record(delta, outside, "binomial (exact)")
    return lo, hi


def _binomial_band(n: int, p: float, delta: float) -> tuple[int, int, float]:
    n = int(n)
    if p <= 0.0:
        return 0, 0, 0.0
    if p >= 1.0:
        return n, n, 0.0
    pmf = np.exp(_log_pmf(n, p))
    cdf = np.cumsum(pmf)
    sf = np.cumsum(pmf[::-1])[::-1]  # sf[k] = P(X >= k)
    lo = int(np.searchsorted(cdf, delta / 2, side="right"))  # P(X <= lo-1) <= delta/2
    above = np.flatnonzero(sf <= delta / 2)  # P(X >= k) <= delta/2
    hi = int(above[0]) - 1 if len(above) else n
    outside = float(pmf[:lo].sum() + pmf[hi + 1:].sum())
    return lo, hi, outside


# --------------------------------------------------------------------------- Hoeffding


def hoeffding_radius(sum_sq_ranges: float, delta: float, *, record: bool = True) -> float:
    """x with 2 exp(-2 x^2 / sum c_i^2) = delta.

    Recorded at level delta with no real rate (``record=False`` when the caller
    records the band itself, with a tighter real rate: linear_tail_bound).
    """
    if record:
        _record(delta, None, "Hoeffding (bound)")
    return math.sqrt(max(sum_sq_ranges, 0.0) * math.log(2.0 / delta) / 2.0)


def linear_tail_bound(coef, values, probs, x: float) -> float:
    """Chernoff bound on P(|S - E S| >= x), S = sum_t coef[t] r_t, r_t independent, P(r_t = values[t][k]) = probs[t][k].

    ``values`` and ``probs`` are (T, K) arrays (pad unused outcomes with
    probability 0).  Each tail is inf_{l > 0} exp(psi(+-l) - l x) with psi the
    exact log moment generating function of S - E S; the minimum over l is
    found on a log grid refined by golden-section search (psi is convex).
    Returns the sum of the two tails (capped at 1).
    """
    coef = np.asarray(coef, dtype=float)
    values = np.asarray(values, dtype=float)
    probs = np.asarray(probs, dtype=float)
    mean = np.sum(values * probs, axis=1)
    dev = coef[:, None] * (values - mean[:, None])  # (T, K) centred contributions
    keep = probs > 0
    spread = float(np.sum((np.where(keep, dev, 0).max(axis=1) - np.where(keep, dev, 0).min(axis=1)) ** 2))
    if spread == 0.0:  # S is constant: it never leaves its expectation
        return 0.0
    if x <= 0:
        return 1.0
    with np.errstate(divide="ignore"):
        log_p = np.where(keep, np.log(np.where(keep, probs, 1.0)), -np.inf)

    def exponent(lam: float) -> float:  # psi(lam) - |lam| x
        z = log_p + lam * dev
        top = z.max(axis=1)
        return float(np.sum(top + np.log(np.sum(np.exp(z - top[:, None]), axis=1)))) - abs(lam) * x

    total = 0.0
    hoeffding_lam = 4.0 * x / spread  # Hoeffding's optimum: the Chernoff optimum lies within a few decades
    for sign in (1.0, -1.0):
        grid = sign * hoeffding_lam * np.logspace(-3, 3, 61)
        values_on_grid = [exponent(lam) for lam in grid]
        i = int(np.argmin(values_on_grid))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        golden = (math.sqrt(5) - 1) / 2
        for _ in range(60):
            a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
            if exponent(a) < exponent(b):
                hi = b
            else:
                lo = a
        best = min(min(values_on_grid), exponent((lo + hi) / 2))
        total += math.exp(min(best, 0.0))
    return min(total, 1.0)


# --------------------------------------------------------------------------- Freedman


def _bennett_h(u: float) -> float:
    return (1.0 + u) * math.log1p(u) - u


def bennett_radius(variance: float, log_inverse_level: float, bound: float = 1.0) -> float:
    """Smallest x with (v / c^2) h(c x / v) >= L, h(u) = (1 + u) log(1 + u) - u.

    v = variance, c = bound, L = log(1 / level).

    Freedman's inequality: for martingale differences X_t <= c,
    P(M >= x and V <= v) <= exp(-(v / c^2) h(c x / v)).
    """
    v, c, target = float(variance), float(bound), float(log_inverse_level)
    lo, hi = 0.0, max(1.0, math.sqrt(2 * v * target) + c * target)
    while (v / c ** 2) * _bennett_h(c * hi / v) < target:
        hi *= 2.0
    for _ in range(100):
        mid = (lo + hi) / 2
        if (v / c ** 2) * _bennett_h(c * mid / v) >= target:
            hi = mid
        else:
            lo = mid
    return hi


def freedman_radius(variance: float, delta: float, *, max_variance: float, bound: float = 1.0,
                    ratio: float = 1.3, min_variance: float = 1.0) -> float:
    """A radius x(V) with P(|M| >= x(V)) <= delta for a martingale M with |increments| <= ``bound``.

    V is the realised predictable variance sum_t Var(X_t | past), known to be
    at most ``max_variance`` whatever happens (e.g. n/4 for n indicator
    increments).  The grid v_k = min_variance * ratio^k, k = 0..K (v_K >=
    max_variance) fixes the levels in advance; the realised V is rounded up to
    the next v_k and Freedman's bound is taken there, at level delta / (2 (K + 1))
    per tail: a union over the grid and the two tails gives <= delta.
    Recorded at level delta (its real rate is not computed: None).
    """
    if variance > max_variance * (1 + 1e-9):
        raise ValueError(f"variance {variance} exceeds its stated maximum {max_variance}")
    levels = 1 + max(0, math.ceil(math.log(max(max_variance, min_variance) / min_variance) / math.log(ratio) - 1e-12))
    k = max(0, math.ceil(math.log(max(variance, min_variance) / min_variance) / math.log(ratio) - 1e-12))
    v_k = min_variance * ratio ** min(k, levels - 1)
    _record(delta, None, "Freedman (bound)")
    return bennett_radius(v_k, math.log(2 * levels / delta), bound)


# --------------------------------------------------------------------------- likelihood ratio (Ville)


def likelihood_ratio_test(steps, delta: float):
    """Does a sequence of choices look drawn from the stated policies?  (Ville/Markov; no false failure beyond delta.)

    ``steps``: (p, alternatives) per choice, with p the probability the
    correct agent gave the action it took and ``alternatives`` a dict
    {mistake name: the probability that mistaken behaviour gave it}, both
    fixed before the choice (functions of the past).  For each alternative k,
    L_k = prod_t q_k / p is a non-negative supermartingale with mean <= 1 when
    the actions really come from p (E[q(a)/p(a)] = sum_a q(a) <= 1), and so is
    their average M = (1/K) sum_k L_k; Markov's inequality gives
    P(M >= 1/delta) <= delta.  Returns (rejected, log10 of each L_k, names):
    ``names`` are the alternatives whose own L_k >= K/delta (each alone makes the
    observed choices far likelier than the correct policy does).
    Recorded at level delta (its real rate is not computed: None).
    """
    _record(delta, None, "likelihood ratio (Ville)")
    names = list(steps[0][1]) if steps else []
    log_l = {k: 0.0 for k in names}
    with np.errstate(divide="ignore"):
        for p, alternatives in steps:
            for k in names:
                log_l[k] += float(np.log(alternatives[k]) - np.log(p)) if alternatives[k] > 0 else -np.inf
    K = max(len(names), 1)
    values = np.array(list(log_l.values()) or [-np.inf])
    top = values.max()
    log_m = (top + np.log(np.mean(np.exp(values - top)))) if np.isfinite(top) else top
    rejected = bool(log_m >= np.log(1.0 / delta))
    named = [k for k in names if log_l[k] >= np.log(K / delta)] if rejected else []
    return rejected, {k: v / np.log(10) for k, v in log_l.items()}, named
