"""The false-failure budget per submission (autograder/stats.py) and the bounds it rests on.

* the statistical grading tests declare deltas that add up to at most
  SUBMISSION_BUDGET, and each says its figure in its docstring;
* run in-process on the reference (benchmarks/bench_false_failure_budget.py's
  runner, one seed), no test builds acceptance regions without declaring a
  delta, none spends more than it declares, and none declares a delta it
  spends nothing of (its judgement went around the recorded path);
* one recorded path: no grading code outside autograder/stats.py turns a
  false-failure level into a threshold of its own (a log, exp or sqrt of a
  delta, a scipy test, a level as a module constant), with a control: the
  likelihood-ratio test as it was before it moved into stats.py is caught;
* the first five modules (the board's rebalance) spend at most 5e-6 together;
* the bounds: binomial regions hold their level, the exact-MGF Chernoff bound
  lies between the exact tail (enumerated) and Hoeffding's, and Freedman's
  radius with its variance grid keeps its level on simulated martingales whose
  variance is random.
"""

from __future__ import annotations

import ast
import itertools
import math
import re
import sys
from pathlib import Path

import numpy as np

from autograder import stats
from course_rl import registry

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


#: The first five modules (EXERCISE order <= 50) share 5e-6 of the budget (the coordination board: the later
#: modules, order 60 on, get 8e-7 each, declared by their own authors).
FIRST_ORDER, FIRST_MODULES_BUDGET = 50, 5e-6


def test_the_first_five_modules_keep_to_their_share():
    per_module: dict[str, float] = {}
    for test_id, _, delta in declared_tests():
        module = test_id.split("::")[0].removeprefix("test_")
        per_module[module] = per_module.get(module, 0.0) + delta
    first_modules = [e.name for e in registry.EXERCISES if e.order <= FIRST_ORDER]
    assert len(first_modules) == 5, first_modules
    first = sum(per_module.get(m, 0.0) for m in first_modules)
    assert 0 < first <= FIRST_MODULES_BUDGET * (1 + 1e-9), per_module


# --------------------------------------------------------------------------- one recorded path

#: Calls that turn a probability into a threshold (a tail bound, a quantile).
TAIL_CALLS = {"log", "log1p", "log2", "log10", "exp", "expm1", "sqrt", "erf", "erfc", "erfinv", "ppf", "isf",
              "sf", "cdf", "logsf", "logcdf"}
#: Names that hold a false-failure level in grading code.
LEVEL_NAME = re.compile(r"(?i)^(?:\w*_)?(?:delta|level|p_?value|confidence)(?:_\w*)?$")
#: Packages whose tests would judge outside the recorded path.
STATISTICS_PACKAGES = ("scipy", "statsmodels", "pingouin")


def unrecorded_judgements(source: str, filename: str) -> list[str]:
    """Places in grading code where a false-failure level becomes a threshold outside autograder/stats.py.

    * a call of ``TAIL_CALLS`` (log, exp, sqrt, a quantile ...) with a level
      name (``delta``, ``level``, ``ACTING_DELTA`` ...) among its arguments:
      a bound computed by hand, which ``stats.recording`` never sees;
    * a module-level constant with a level name (a delta must come from the
      test's ``false_failure`` marker, through ``stats.declared_delta``);
    * an import of a statistics package (its tests record nothing).
    TD errors are called ``delta`` too: they are never the argument of a log,
    exp or sqrt in these files, so the rule does not need to tell them apart.
    """
    found = []
    tree = ast.parse(source, filename)
    for node in tree.body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        for target in targets:
            if isinstance(target, ast.Name) and LEVEL_NAME.match(target.id):
                found.append(f"{filename}:{node.lineno}: module-level false-failure level {target.id}")
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            modules = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            if any(m.split(".")[0] in STATISTICS_PACKAGES for m in modules):
                found.append(f"{filename}:{node.lineno}: imports {', '.join(modules)}")
        if isinstance(node, ast.Call):
            called = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if called not in TAIL_CALLS:
                continue
            names = {n.id for arg in [*node.args, *(k.value for k in node.keywords)] for n in ast.walk(arg)
                     if isinstance(n, ast.Name)}
            names |= {n.attr for arg in node.args for n in ast.walk(arg) if isinstance(n, ast.Attribute)}
            if any(LEVEL_NAME.match(name) for name in names):
                found.append(f"{filename}:{node.lineno}: {called}() of a false-failure level: "
                             f"{ast.unparse(node)[:80]}")
    return found


def test_no_grading_code_judges_outside_the_recorded_path():
    files = sorted((ROOT / "autograder" / "tests").glob("*.py"))
    assert len(files) >= 6
    found = [problem for path in files
             for problem in unrecorded_judgements(path.read_text(encoding="utf-8"), path.name)]
    assert not found, "statistical judgements outside autograder/stats.py:\n" + "\n".join(found)


#: The control: grading_cases.likelihood_ratio_test and its caller's constant as they were before issue 20.
UNRECORDED_BEFORE = '''
ACTING_DELTA = 1e-5


def likelihood_ratio_test(steps, delta: float):
    names = list(steps[0][1]) if steps else []
    log_m = sum(float(np.log(q[names[0]]) - np.log(p)) for p, q in steps)
    rejected = bool(log_m >= np.log(1.0 / delta))
    named = [k for k in names if log_m >= np.log(len(names) / delta)] if rejected else []
    return rejected, named
'''


def test_the_path_check_catches_the_likelihood_ratio_test_as_it_was():
    found = unrecorded_judgements(UNRECORDED_BEFORE, "grading_cases.py")
    assert len(found) == 3, found
    assert "ACTING_DELTA" in found[0] and all("log()" in f for f in found[1:]), found
    assert unrecorded_judgements("from scipy import stats\n", "x.py")
    assert not unrecorded_judgements("def step(V, s, target, alpha):\n    delta = target - V[s]\n"
                                     "    V[s] += alpha * delta\n    return delta\n", "x.py")  # a TD error


def test_a_declared_delta_spent_outside_the_recorded_path_is_caught():
    """The runtime control: a test declaring a delta and judging by hand records nothing, and the table shows it."""
    import pytest

    @pytest.mark.false_failure(1e-7)
    def test_by_hand(request):
        delta = stats.declared_delta(request)
        assert 0.5 < math.sqrt(math.log(2 / delta) / 2)  # a Hoeffding radius computed here: recorded by nobody

    marks = test_by_hand.pytestmark
    outcome, regions = budget.run_test(test_by_hand, marks, {}, {}, 1, "control::test_by_hand")
    assert outcome == "passed" and regions == []
    row = {"declared": budget.declared(marks), "kinds": sorted({r.kind for r in regions})}
    assert silent_declarations({"control::test_by_hand": row}) == ["control::test_by_hand"]
    assert unrecorded_judgements("x = math.sqrt(math.log(2 / delta) / 2)\n", "x.py")


def silent_declarations(table: dict) -> list[str]:
    """Tests that declare a delta but built no recorded region: their judgement went around stats.py."""
    return [t for t, row in table.items() if row["declared"] is not None and not row["kinds"]]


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
    silent = silent_declarations(table)
    assert not silent, f"tests declaring a delta but building no recorded region (judged by hand?): {silent}"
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
