"""The seed check (autograder/seed_check.py): a chosen grading seed is graded with correct code first.

A tests folder with one deliberately fragile statistical test (a band far
too tight) forces a refused seed: the seed at which the reference itself
fails it is found in-process from the reference's own draws, then
``course-rl grade --seed K`` must refuse K in one line naming the test, and
``--force`` must grade anyway.  The accepting path runs on the real tests
(one module, to stay quick); the check at the default seed over all modules
is tests/test_grading_content.py::test_correct_variants_get_full_marks.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autograder import seed_check

ROOT = Path(__file__).resolve().parents[1]
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))

FRAGILE_TEST = '''
"""A deliberately fragile grading test (written by tests/test_seed_check.py): its band is far too tight."""
import numpy as np
import pytest

from autograder.harness import EnvSpec
from autograder.stats import binomial_band
from autograder.tests.grading_cases import action_independent_mdp, case_rng

POLICY = np.full((4, 2), 0.5)
LEVEL = 0.8  # "false-failure probability" 0.8: most seeds fail a correct sampler


def fragile_mdp():
    return action_independent_mdp(case_rng(0, 1), 4, 2, stop=0.01)


def judge(actions):
    n, count = len(actions), int(np.sum(np.asarray(actions) == 0))
    lo, hi = binomial_band(n, 0.5, LEVEL, record=False)
    return lo <= count <= hi, f"action 0 taken {count} times in {n} steps; a count in [{lo}, {hi}] was expected"


@pytest.mark.visibility("hidden")
def test_fragile_band(mc, grading_seed):
    """generate_episode takes action 0 about half the time (fragile: band far too tight)"""
    _, actions, _ = mc.generate_episode(EnvSpec(fragile_mdp(), 1), POLICY, np.random.default_rng(grading_seed), 100)
    ok, message = judge(actions)
    assert ok, message
'''


@pytest.fixture(scope="module")
def fragile(tmp_path_factory):
    """(tests folder, the first seed at which the reference fails there), derived from the reference's own draws."""
    folder = tmp_path_factory.mktemp("fragile_tests")
    (folder / "test_mc.py").write_text(FRAGILE_TEST)
    namespace: dict = {}
    exec(compile(FRAGILE_TEST, "fragile", "exec"), namespace)  # the same MDP, policy and judge as the test
    from autograder.tests.grading_cases import replica_env
    from course_rl.impl import load_module

    mc = load_module("solutions", "mc")
    verdicts = {}
    for seed in range(1, 60):
        _, actions, _ = mc.generate_episode(replica_env(namespace["fragile_mdp"](), 1), namespace["POLICY"],
                                            np.random.default_rng(seed), 100)
        verdicts[seed] = namespace["judge"](actions)[0]
    bad = [s for s, ok in verdicts.items() if not ok]
    assert bad and len(bad) < len(verdicts), verdicts  # fragile, not always failing
    return folder, bad[0]


def grade(*args) -> subprocess.CompletedProcess:
    return subprocess.run([COURSE_RL, "grade", *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=600)


def test_refused_seed_names_the_test_and_grades_nothing(fragile, tmp_path):
    tests, bad = fragile
    out = tmp_path / "results.json"
    proc = grade("solutions", "--seed", bad, "--tests", tests, "--modules", "mc", "--json", out)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith(f"course-rl grade: error: seed {bad} refused: the correct implementation 'reference' "
                           f"loses 1 point(s) at it in 'mc: generate_episode takes action 0 about half the time"), line
    assert "action 0 taken" in line and "--force" in line and " s" in line, line
    assert not out.exists() and proc.stdout == ""


def test_force_grades_with_a_refused_seed(fragile, tmp_path):
    tests, bad = fragile
    out = tmp_path / "results.json"
    proc = grade("solutions", "--seed", bad, "--tests", tests, "--modules", "mc", "--json", out, "--force", "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"seed {bad} not checked (--force)" in proc.stderr
    result = json.loads(out.read_text())
    (test,) = result["tests"]
    assert test["score"] == 0 and "action 0 taken" in test["output"], test  # graded at K: the fragile test fails


def test_a_seed_every_correct_implementation_passes_is_accepted(tmp_path):
    """The real tests (td only, to stay quick): the check grades the reference and the variants, then the class."""
    proc = grade("solutions", "--seed", 987654321, "--modules", "td", "--json", tmp_path / "r.json", "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = next(x for x in proc.stderr.splitlines() if "seed 987654321" in x)
    names = ", ".join(["reference", *seed_check_variant_names()])
    assert line.startswith(f"course-rl grade: seed 987654321 checked: {len(names.split(', '))} correct "
                           f"implementation(s) ({names}) graded at it in "), line
    assert line.endswith(" s, all full marks"), line
    assert json.loads((tmp_path / "r.json").read_text())["score"] == 20


def seed_check_variant_names() -> list[str]:
    sys.path.insert(0, str(ROOT / "tests" / "correct_variants"))
    try:
        import make_correct
    finally:
        sys.path.pop(0)
    return [name for name, (_, edits) in make_correct.VARIANTS.items() if "td" in edits]


def test_without_references_the_check_says_it_cannot_run(tmp_path, monkeypatch):
    with pytest.raises(seed_check.SeedCheckUnavailable, match="no reference solutions here"):
        seed_check.implementations(tmp_path / "work", project_root=tmp_path)
    monkeypatch.setattr(seed_check, "PROJECT_ROOT", tmp_path)  # a copy without solutions/ (a bundle)
    monkeypatch.setattr(seed_check, "check_seed", lambda seed, **kw: seed_check.implementations(
        tmp_path / "w", project_root=tmp_path))
    out = io.StringIO()
    assert seed_check.gate("grade", 5, force=False, out=out) is None  # grading goes on
    assert out.getvalue().startswith("course-rl grade: seed 5 not checked: no reference solutions here"), out.getvalue()
    assert out.getvalue().count("\n") == 1


def test_no_chosen_seed_no_check_and_force_skips_it(monkeypatch):
    calls = []
    monkeypatch.setattr(seed_check, "check_seed", lambda *a, **k: calls.append(a))
    monkeypatch.delenv("COURSE_RL_GRADING_SEED", raising=False)
    out = io.StringIO()
    assert seed_check.gate("grade", None, force=False, out=out) is None and out.getvalue() == ""
    assert seed_check.gate("grade", 7, force=True, out=out) is None
    assert out.getvalue() == "course-rl grade: seed 7 not checked (--force)\n" and not calls
    monkeypatch.setenv("COURSE_RL_GRADING_SEED", "11")  # a seed chosen through the environment is checked too
    assert seed_check.chosen_seed(None) == 11


def test_bundle_refuses_a_refused_seed(tmp_path, monkeypatch):
    refused = seed_check.SeedCheckResult(
        13, ["reference", "gumbel"], [seed_check.Loss("gumbel", "td: a test", 2.0, 4.0, "state 1: got 0.5")], 9.5)
    monkeypatch.setattr(seed_check, "check_seed", lambda seed, **kw: refused)
    from course_rl.cli import main

    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    out = tmp_path / "bundle.zip"
    assert main(["gradescope-bundle", str(out), "--seed", "13"]) == 2
    assert not out.exists()
    assert err.getvalue() == (
        "course-rl gradescope-bundle: error: seed 13 refused: the correct implementation 'gumbel' loses 2 point(s) "
        "at it in 'td: a test': state 1: got 0.5; choose another seed, or add --force to use it anyway "
        "(2 correct implementation(s) (reference, gumbel) graded at it in 9.5 s)\n")


def test_the_variants_are_the_courses_own_and_nothing_of_tests_is_imported(tmp_path):
    """A course repository without the project's tests/ still has its correct variants (its modules declare them)."""
    import shutil

    course = tmp_path / "course"
    shutil.copytree(ROOT / "solutions", course / "solutions")
    shutil.copytree(ROOT / "autograder" / "tests", course / "autograder" / "tests",
                    ignore=shutil.ignore_patterns("__pycache__"))
    script = ("import sys; from pathlib import Path; from autograder import seed_check; "
              f"found, note = seed_check.implementations(Path({str(tmp_path / 'work')!r}), "
              f"project_root=Path({str(course)!r})); "
              "print(*found); print(repr(note)); "
              "print([m for m, v in sys.modules.items() if 'make_correct' in m or "
              "str(getattr(v, '__file__', '') or '').startswith(" + repr(str(ROOT / "tests")) + ")])")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stderr
    names, note, imported = run.stdout.splitlines()
    sys.path.insert(0, str(ROOT / "tests" / "correct_variants"))
    try:
        import make_correct
    finally:
        sys.path.pop(0)
    assert names.split() == ["reference", *make_correct.VARIANTS] and note == "''"
    assert imported == "[]"
    written = sorted(p.relative_to(tmp_path / "work").as_posix() for p in (tmp_path / "work").rglob("*.py"))
    assert "variants/gumbel/td.py" in written and "reference/td.py" in written
    assert not (course / "tests").exists()


def test_a_declaration_is_checked_where_and_how_it_is_written(tmp_path):
    from autograder.correct_variants import StaleEdit, declared, variant_sources

    test_file = tmp_path / "test_m.py"
    entry = '{"v": ("draws another way", [("a = 1", "a = 2")])}'
    test_file.write_text(f"### BEGIN ORACLE\nCORRECT_VARIANTS = {entry}\n### END ORACLE\n")
    assert declared(test_file) == {"v": ("draws another way", [("a = 1", "a = 2")])}
    test_file.write_text(f"CORRECT_VARIANTS = {entry}\n")  # public: it would ship the solution's lines
    with pytest.raises(StaleEdit, match="inside an ORACLE region"):
        declared(test_file)
    test_file.write_text('### BEGIN ORACLE\nCORRECT_VARIANTS = {"v": "inverse"}\n### END ORACLE\n')
    with pytest.raises(StaleEdit, match=r'must be \{"variant": \("what it does"'):
        declared(test_file)
    (tmp_path / "solutions").mkdir()
    (tmp_path / "solutions" / "m.py").write_text("a = 3\n")
    with pytest.raises(StaleEdit, match=r"correct variant v/m: an edit matches 0 places in solutions/m\.py"):
        variant_sources(tmp_path / "out", tmp_path, {"v": ("x", {"m": [("a = 1", "a = 2")]})})
