"""What the grader's tests catch: reference full marks, stubs zero, every buggy variant loses points and is named.

Runs the real ``course-rl check`` (child workers and all) on solutions/,
exercises/, tests/correct_variants/ (correct code that samples differently)
and each one-mistake variant, generated into a temp folder from today's
references by tests/buggy/make_buggy.py (which records the catalog name each
variant's feedback should give).  A few grading seeds only: the 200-seed calibration is
benchmarks/calibrate_grader.py.  It also prints (``pytest -s``) the share of the variants that
get full visible marks but lose hidden points (issue 9 §5: below 10%).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "buggy"))
from make_buggy import VARIANTS, variant_sources  # noqa: E402  (variants generated from today's references)

MODULES = ("dp", "mc", "td", "q_learning", "reinforce")
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))


def check(path, *modules, seed=None) -> tuple[int, str]:
    cmd = [COURSE_RL, "check", *modules, "--path", str(path)]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    return proc.returncode, proc.stdout + proc.stderr


def points(output: str) -> dict[str, tuple[int, int]]:
    return {m: (int(a), int(b)) for m, a, b in re.findall(r"^[ \t]+(\w+): (\d+)/(\d+) points", output, re.M)}


@pytest.mark.parametrize("seed", [None, 987654321])
def test_reference_gets_full_marks(seed):
    code, out = check("solutions", seed=seed)
    got = points(out)
    assert set(got) == set(MODULES), out
    assert all(a == b for a, b in got.values()), out
    assert code == 0, out


def test_correct_variants_get_full_marks():
    """Correct code that draws its random numbers differently (inverse CDF, Gumbel-max, other call order)."""
    code, out = check(ROOT / "tests" / "correct_variants")
    assert all(a == b for a, b in points(out).values()) and len(points(out)) == 5, out
    assert code == 0, out


def test_stubs_get_zero_and_say_not_implemented():
    code, out = check("exercises")
    assert all(a == 0 for a, _ in points(out).values()) and len(points(out)) == 5, out
    fails = re.findall(r"^\s+FAIL\s+0/\d+\s+\w+: .*\n\s+(.*)$", out, re.M)
    assert fails and all("not implemented" in line for line in fails), out
    assert not re.search(r"^\s+PASS", out, re.M), out
    assert code == 1


CASES = [(m, v, name) for m, variants in VARIANTS.items() for v, (_, _, name) in variants.items()]
_GRADED: dict[str, dict] = {}


def graded_variants(module: str, tmp_root: Path) -> dict:
    """All buggy variants of ``module`` graded by one ``course-rl grade --jobs 2`` call: {variant: results.json}."""
    if module not in _GRADED:
        folders = []
        sources = variant_sources(tmp_root / "sources")
        for variant in VARIANTS[module]:
            folder = tmp_root / module / variant
            folder.mkdir(parents=True)
            (folder / f"{module}.py").write_text(sources[tmp_root / "sources" / module / f"{variant}.py"])
            folders.append(str(folder))
        out = tmp_root / f"out-{module}"
        proc = subprocess.run([COURSE_RL, "grade", *folders, "--modules", module, "--jobs", "2", "--out", str(out),
                               "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=600)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        results = {}
        for variant in VARIANTS[module]:
            found = out / f"{variant}.json"  # grade names each result after its folder
            assert found.is_file(), (variant, sorted(p.name for p in out.iterdir()))
            results[variant] = json.loads(found.read_text())
        _GRADED[module] = results
    return _GRADED[module]


@pytest.mark.parametrize("module,variant,mistake", CASES, ids=[f"{m}/{v}" for m, v, _ in CASES])
def test_buggy_variant_loses_points_and_is_named(module, variant, mistake, tmp_path_factory):
    """Each one-mistake variant loses points; its feedback shows a failing case and names the mistake."""
    result = graded_variants(module, tmp_path_factory.getbasetemp() / "buggy")[variant]
    ours = [t for t in result["tests"] if t["name"].startswith(f"{module}:")]
    assert ours, result
    failed = [t for t in ours if t["score"] < t["max_score"]]
    assert failed, f"{module}/{variant} was not caught: {[t['name'] for t in ours]}"
    feedback = "\n".join(t["output"] for t in failed)
    assert any(word in feedback for word in ("case ", "episode", "expected")), f"no failing case shown:\n{feedback}"
    assert f"[{mistake}]" in feedback, f"{module}/{variant}: feedback does not name [{mistake}]:\n{feedback}"


def test_committed_expected_data_is_current():
    """autograder/data/expected.json (what the handout's visible tests read) matches the oracle."""
    import json

    import numpy as np

    from autograder.data.make_expected import compute
    from autograder.feedback import DATA_FILE, decode

    committed = json.loads(Path(DATA_FILE).read_text())
    live = compute()
    assert sorted(committed) == sorted(live), "run python autograder/data/make_expected.py"

    def same(a, b):
        if isinstance(a, dict) and isinstance(b, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, list) and isinstance(b, list):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=1e-12, equal_nan=True)
        return a == b

    for key in live:
        assert same(decode(committed[key]), decode(live[key])), \
            f"{key} is stale: run python autograder/data/make_expected.py"



def test_last_reward_off_by_one_is_named_as_itself(tmp_path_factory):
    """The off-by-one that drops an episode's LAST reward coincides with "reward of step t left out of G_t"
    on a one-step episode; the feedback names only the mistake that explains every failing case."""
    result = graded_variants("mc", tmp_path_factory.getbasetemp() / "buggy")["last_reward_dropped"]
    feedback = "\n".join(t["output"] for t in result["tests"] if t["score"] < t["max_score"])
    assert "[last_reward_dropped]" in feedback, feedback
    assert "[return_excludes_current_reward]" not in feedback, feedback


def test_a_mistake_is_named_only_when_it_explains_every_failing_case():
    """feedback.Checker: a case where two mistakes coincide names both; a case that separates them decides."""
    import numpy as np

    from autograder import mistakes, oracle
    from autograder.feedback import Checker

    def drop_last(r, g):  # the student's off-by-one: the backward loop over range(T - 1)
        G, future = np.zeros(len(r)), 0.0
        for t in reversed(range(len(r) - 1)):
            future = r[t] + g * future
            G[t] = future
        return G

    cases = [([1.0], 0.9), ([0.0, 0.0, 1.0], 0.5), ([1.0, -1.0, 2.0, 0.5], 0.9)]
    report = {}
    for n in (1, 3):
        check = Checker("discounted_returns")
        for r, g in cases[:n]:
            check.compare(f"rewards={r}", drop_last(r, g), oracle.discounted_returns(r, g), size=len(r),
                          candidates=mistakes.returns_candidates(r, g))
        report[n] = check.report()
    # one one-step case: both mistakes give [0] there, so both are possible
    assert "[last_reward_dropped]" in report[1] and "[return_excludes_current_reward]" in report[1], report[1]
    # longer cases separate them: only the off-by-one explains all, and a separating case is shown
    assert "[last_reward_dropped]" in report[3] and "[return_excludes_current_reward]" not in report[3], report[3]
    assert "tells the known mistakes apart" in report[3] and "rewards=[0.0, 0.0, 1.0]" in report[3], report[3]


def test_share_of_variants_with_full_visible_marks_that_lose_hidden_points(tmp_path_factory):
    """Issue 9 §5: a student who passes every visible test should rarely lose hidden points on a documented rule.

    Of the buggy variants, the share that get full VISIBLE marks but lose hidden points; target < 10%.
    Printed (pytest -s, or in the captured output of a failure).
    """
    root = tmp_path_factory.getbasetemp() / "buggy"
    total, slipped, uncaught = 0, [], []
    for module in VARIANTS:
        for variant, result in graded_variants(module, root).items():
            ours = [t for t in result["tests"] if t["name"].startswith(f"{module}:")]
            visible_full = all(t["score"] == t["max_score"] for t in ours if t["visibility"] == "visible")
            hidden_lost = any(t["score"] < t["max_score"] for t in ours if t["visibility"] != "visible")
            total += 1
            if visible_full and hidden_lost:
                slipped.append(f"{module}/{variant}")
            elif visible_full:
                uncaught.append(f"{module}/{variant}")
    share = len(slipped) / total
    line = (f"buggy variants with full visible marks that lose hidden points: {len(slipped)}/{total} = {share:.1%} "
            f"(target < 10%): {', '.join(slipped) or 'none'}; caught by no test: {', '.join(uncaught) or 'none'}")
    print(line)
    assert share < 0.10 and not uncaught, line
