"""What the grader's tests catch: reference full marks, stubs zero, every buggy variant loses points and is named.

Runs the real ``course-rl check`` (child workers and all) on solutions/,
exercises/, tests/correct_variants/ (correct code that samples differently)
and each one-mistake variant, generated into a temp folder from today's
references by tests/buggy/make_buggy.py (which records the catalog name each
variant's feedback should give).  A few grading seeds only: the 200-seed calibration is
benchmarks/calibrate_grader.py.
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
            found = list(out.glob(f"*{variant}*.json"))
            assert len(found) == 1, (variant, sorted(p.name for p in out.iterdir()))
            results[variant] = json.loads(found[0].read_text())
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

