"""The false-failure budget per submission (autograder/stats.py) and the bounds it rests on.

* the statistical grading tests declare deltas that add up to at most
  SUBMISSION_BUDGET, and each says its figure in its docstring;
* run in-process on the reference (benchmarks/bench_false_failure_budget.py's
  runner, one seed), no test builds acceptance regions without declaring a
  delta, and none spends more than it declares;
* the bounds: binomial regions hold their level, the exact-MGF Chernoff bound
  lies between the exact tail (enumerated) and Hoeffding's, and Freedman's
  radius with its variance grid keeps its level on simulated martingales whose
  variance is random.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np

from autograder import stats

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_false_failure_budget as budget  # noqa: E402


def declared_tests():
    return [(test_id, function, budget.declared(marks)) for test_id, _, function, marks, _ in budget.grading_tests()
            if budget.declared(marks) is not None]


def test_declared_deltas_fit_the_submission_budget():
    tests = declared_tests()
    assert len(tests) >= 10, [t for t, _, _ in tests]
    for test_id, function, delta in tests:
        assert 0 < delta <= stats.SUBMISSION_BUDGET, (test_id, delta)
        assert stats.fmt_delta(delta) in (function.__doc__ or ""), f"{test_id}: its docstring does not state {delta}"
    assert sum(delta for _, _, delta in tests) <= stats.SUBMISSION_BUDGET * (1 + 1e-9)


def test_every_statistical_test_declares_and_keeps_its_delta():
    table = budget.budget_table([1])
    built = {t: row for t, row in table.items() if row["kinds"]}
    assert built, "no test built an acceptance region: the recording hooks are gone"
    undeclared = [t for t, row in built.items() if row["declared"] is None]
    assert not undeclared, f"statistical tests without @pytest.mark.false_failure(delta): {undeclared}"
    over = [(t, row["spent_max"], row["declared"]) for t, row in built.items()
            if row["spent_max"] > row["declared"] * (1 + 1e-9)]
    assert not over, over
    assert all(row["real"] <= row["spent_max"] * (1 + 1e-9) for row in built.values()), built
    failed = {t: row["outcomes"] for t, row in table.items() if row["outcomes"] != ["passed"]}
    assert not failed, failed


def test_binomial_band_keeps_its_level_and_records_its_exact_mass():
    with stats.recording() as regions:
        for n, p, delta in ((50, 0.3, 1e-2), (400, 0.5, 1e-6), (7, 0.9, 0.2)):
            lo, hi = stats.binomial_band(n, p, delta)
            pmf = np.array([math.comb(n, k) * p ** k * (1 - p) ** (n - k) for k in range(n + 1)])
            outside = pmf[:lo].sum() + pmf[hi + 1:].sum()
            assert pmf[:lo].sum() <= delta / 2 and pmf[hi + 1:].sum() <= delta / 2
            assert abs(regions[-1].real - outside) < 1e-12 and regions[-1].level == delta
        stats.binomial_band(10, 0.5, 0.1, record=False)
    assert len(regions) == 3
    assert stats.binomial_band(5, 0.5, 0.1) and not stats.recording_active()  # nothing kept outside recording()


def test_chernoff_bound_lies_between_the_exact_tail_and_hoeffding():
    rng = np.random.default_rng(3)
    T = 9
    coef = rng.uniform(0, 1, T)
    values = np.round(rng.uniform(-1, 1, (T, 3)), 1)
    probs = rng.dirichlet(np.ones(3), T)
    probs[0] = [1.0, 0.0, 0.0]  # a certain reward: no contribution
    mean = np.sum(values * probs, axis=1)
    outcomes, weights = [], []
    for ks in itertools.product(range(3), repeat=T):
        w = np.prod(probs[np.arange(T), ks])
        if w > 0:
            outcomes.append(np.sum(coef * (values[np.arange(T), ks] - mean)))
            weights.append(w)
    outcomes, weights = np.array(outcomes), np.array(weights)
    ranges = coef * (values.max(axis=1) - values.min(axis=1))
    ranges[0] = 0.0
    for x in (0.8, 1.2, 1.6, 2.0):
        exact = weights[np.abs(outcomes) >= x].sum()
        chernoff = stats.linear_tail_bound(coef, values, probs, x)
        hoeffding = 2 * math.exp(-2 * x * x / np.sum(ranges ** 2))
        assert exact <= chernoff <= hoeffding, (x, exact, chernoff, hoeffding)
    assert stats.linear_tail_bound(coef[:1], values[:1], probs[:1], 0.1) == 0.0


def test_freedman_radius_keeps_its_level_with_a_random_variance():
    """Indicator martingales whose probabilities depend on the past (so V is random), at level 0.05."""
    rng = np.random.default_rng(7)
    n, runs, delta = 200, 4000, 0.05
    exceed = 0
    for _ in range(runs):
        M = V = 0.0
        p = 0.5
        for _ in range(n):
            x = float(rng.random() < p)
            M += x - p
            V += p * (1 - p)
            p = min(0.98, max(0.02, p + (0.05 if x else -0.03)))  # drifts with the outcomes
        exceed += abs(M) > stats.freedman_radius(V, delta, max_variance=n / 4)
    assert exceed / runs <= delta, exceed / runs
    # a small variance gives a narrower band than Hoeffding's, the full one a wider (the price of adapting)
    assert stats.freedman_radius(5.0, 1e-6, max_variance=150) < stats.hoeffding_radius(600, 1e-6, record=False)


def test_bennett_radius_solves_freedmans_exponent():
    """x solves v h(x / v) = L (h(u) = (1+u) log(1+u) - u), between the Gaussian sqrt(2 v L) and Bernstein's form."""
    for v, L in ((1.0, 20.0), (37.5, 16.0), (150.0, 18.2)):
        x = stats.bennett_radius(v, L)
        u = x / v
        assert abs(v * ((1 + u) * math.log1p(u) - u) - L) < 1e-6 * L
        assert math.sqrt(2 * v * L) <= x <= math.sqrt(2 * v * L) + L / 3 + 1e-9
    # the grid: the realised variance is rounded up to the next level, at delta / (2 levels) per tail
    levels = 1 + math.ceil(math.log(150.0) / math.log(1.3) - 1e-12)
    assert stats.freedman_radius(10.0, 1e-6, max_variance=150.0) == stats.bennett_radius(
        1.3 ** math.ceil(math.log(10.0) / math.log(1.3) - 1e-12), math.log(2 * levels / 1e-6))
