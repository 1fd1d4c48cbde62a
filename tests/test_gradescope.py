"""The Gradescope bundle: its contents, and run_autograder run for real in a temp root.

The end-to-end tests unzip the bundle into a temporary ``root/source``, place a
submission in ``root/submission`` and run the bundle's own ``run_autograder``
script with ``COURSE_RL_AUTOGRADER_ROOT=root``, as root when the suite runs as
root (like Gradescope).  They skip one step of the real thing: ``setup.sh``
(apt-get, a fresh venv, pip install from the network) is not run; instead
``COURSE_RL_AUTOGRADER_PYTHON`` points run_autograder at this test run's own
interpreter, which has the same dependencies installed.  ``PYTHONPATH`` puts
the unpacked bundle first, so the grader that runs is the bundle's copy (a
test checks this), with no solutions/ anywhere in it.

The results.json schema is checked by a small validator written here from
Gradescope's specification (https://gradescope-autograders.readthedocs.io/en/latest/specs/),
independent of the grader's code.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from autograder import gradescope
from course_rl.impl import MODULES

PROJECT = Path(__file__).resolve().parent.parent
TEST_STATUSES = {"passed", "failed"}
VISIBILITIES = {"visible", "hidden", "after_due_date", "after_published"}


# --------------------------------------------------------------------------- the schema


def schema_problems(results: object) -> list[str]:
    """Everything in ``results`` that breaks the results.json schema (empty if valid).

    Top level: ``score`` (number), ``max_score`` (number), ``execution_time``
    (number, seconds), ``output`` (str), ``tests`` (list).  Each test: ``name``
    (str), ``score`` and ``max_score`` (numbers, 0 <= score <= max_score),
    ``status`` ("passed"/"failed"), ``output`` (str), ``visibility`` (one of
    Gradescope's four).  The total score must equal the sum of the tests'.
    """
    problems: list[str] = []

    def number(value) -> bool:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and value == value

    if not isinstance(results, dict):
        return ["results is not a JSON object"]
    for key, check in (("score", number), ("max_score", number), ("execution_time", number),
                       ("output", lambda v: isinstance(v, str)), ("tests", lambda v: isinstance(v, list))):
        if key not in results:
            problems.append(f"missing top-level {key!r}")
        elif not check(results[key]):
            problems.append(f"top-level {key!r} has the wrong type: {results[key]!r}")
    if problems:
        return problems
    for index, test in enumerate(results["tests"]):
        where = f"tests[{index}]"
        if not isinstance(test, dict):
            problems.append(f"{where} is not an object")
            continue
        for key in ("name", "score", "max_score", "status", "output", "visibility"):
            if key not in test:
                problems.append(f"{where} lacks {key!r}")
        if problems:
            continue
        if not isinstance(test["name"], str) or not isinstance(test["output"], str):
            problems.append(f"{where}: name and output must be strings")
        if not (number(test["score"]) and number(test["max_score"]) and 0 <= test["score"] <= test["max_score"]):
            problems.append(f"{where}: score {test['score']!r} not within [0, max_score {test['max_score']!r}]")
        if test["status"] not in TEST_STATUSES:
            problems.append(f"{where}: status {test['status']!r} not in {sorted(TEST_STATUSES)}")
        if test["visibility"] not in VISIBILITIES:
            problems.append(f"{where}: visibility {test['visibility']!r} not in {sorted(VISIBILITIES)}")
    if not problems and results["tests"]:
        total = sum(t["score"] for t in results["tests"])
        maximum = sum(t["max_score"] for t in results["tests"])
        if abs(total - results["score"]) > 1e-6 or abs(maximum - results["max_score"]) > 1e-6:
            problems.append(f"score {results['score']}/{results['max_score']} is not the sum of the tests {total}/{maximum}")
    return problems


def test_the_validator_catches_broken_results():
    good = {"score": 1, "max_score": 2, "execution_time": 0.5, "output": "",
            "tests": [{"name": "dp: a", "score": 1, "max_score": 2, "status": "failed", "output": "x", "visibility": "visible"}]}
    assert schema_problems(good) == []
    assert schema_problems([]) == ["results is not a JSON object"]
    assert any("missing top-level 'score'" in p for p in schema_problems({k: v for k, v in good.items() if k != "score"}))
    for key, bad in (("status", "ok"), ("visibility", "secret"), ("score", 3), ("name", 7)):
        broken = json.loads(json.dumps(good))
        broken["tests"][0][key] = bad
        assert schema_problems(broken), key
    wrong_total = dict(good, score=2)
    assert "not the sum" in schema_problems(wrong_total)[0]


# --------------------------------------------------------------------------- the command


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "course_rl.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.mark.parametrize("args, message", [
    (["gradescope-bundle", "out.tar"], "must end in .zip"),
    (["gradescope-bundle", "no/such/folder/out.zip"], "does not exist"),
    (["gradescope-bundle", "out.zip", "--time-limit", "0"], "must be positive"),
])
def test_usage_errors_are_one_line_exit_2(tmp_path, args, message):
    result = _cli(*args, cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bundle") / "autograder.zip"
    result = _cli("gradescope-bundle", str(out), "--seed", "4242", "--force")  # check: test_seed_check
    assert result.returncode == 0, result.stderr
    return out


def test_bundle_layout(bundle):
    with zipfile.ZipFile(bundle) as zf:
        infos = {i.filename: i for i in zf.infolist()}
        names = set(infos)
        # Gradescope needs both scripts at the root, executable.
        for script in ("setup.sh", "run_autograder"):
            assert script in names
            assert (infos[script].external_attr >> 16) & 0o111, f"{script} is not executable"
        assert "course_rl/__init__.py" in names and "autograder/__init__.py" in names
        assert "autograder/oracle.py" in names
        # Every grading test of the checkout, hidden ones included.
        shipped_tests = {n for n in names if n.startswith("autograder/tests/")}
        checkout_tests = {f"autograder/tests/{p.relative_to(PROJECT / 'autograder/tests').as_posix()}"
                          for p in (PROJECT / "autograder/tests").rglob("*")
                          if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}
        assert checkout_tests and checkout_tests <= shipped_tests
        # Never the solutions, the stubs, the project's tests; no caches.
        assert not [n for n in names if n.split("/")[0] in ("solutions", "exercises", "tests", "benchmarks")]
        assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
        pyproject = zf.read("pyproject.toml").decode()
        assert 'include = ["course_rl*"]' in pyproject
        config = json.loads(zf.read(gradescope.CONFIG_NAME))
        assert config["seed"] == 4242
        setup = zf.read("setup.sh").decode()
        assert "@PRIVATE_PATHS@" not in setup and "chmod -R go-rwx" in setup
    # No file of the bundle is a copy of a reference solution.
    solution_texts = {(PROJECT / "solutions" / f"{m}.py").read_bytes() for m in MODULES}
    with zipfile.ZipFile(bundle) as zf:
        assert not [n for n in names if zf.read(n) in solution_texts]


def test_bundle_is_reproducible(tmp_path):
    # Two builds back to back (not against the fixture: files may change between).
    first, second = tmp_path / "first.zip", tmp_path / "second.zip"
    gradescope.build_bundle(first, seed=7)
    gradescope.build_bundle(second, seed=7)
    assert first.read_bytes() == second.read_bytes()


# --------------------------------------------------------------------------- run_autograder, for real


def _root_with(bundle: Path, tmp_path: Path, submission: Path | None) -> Path:
    """A Gradescope-like root: source/ (the unpacked bundle), submission/, results/."""
    root = tmp_path / "autograder"
    (root / "source").mkdir(parents=True)
    with zipfile.ZipFile(bundle) as zf:
        zf.extractall(root / "source")
    shutil.copy(root / "source" / "run_autograder", root / "run_autograder")  # as Gradescope does
    os.chmod(root / "run_autograder", 0o755)
    if submission is not None:
        shutil.copytree(submission, root / "submission")
    return root


def _run_autograder(root: Path, timeout: float = 300) -> tuple[subprocess.CompletedProcess, dict]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("COURSE_RL_")}
    env["COURSE_RL_AUTOGRADER_ROOT"] = str(root)
    env["COURSE_RL_AUTOGRADER_PYTHON"] = sys.executable  # instead of setup.sh's venv (see module doc)
    completed = subprocess.run(["bash", str(root / "run_autograder")], env=env, capture_output=True,
                               text=True, timeout=timeout, cwd=root)
    results_path = root / "results" / "results.json"
    assert results_path.is_file(), completed.stdout + completed.stderr
    return completed, json.loads(results_path.read_text())


def _student_folder(tmp_path: Path, source: str) -> Path:
    folder = tmp_path / f"submitted_{source}"
    folder.mkdir()
    for module in MODULES:
        shutil.copy(PROJECT / source / f"{module}.py", folder / f"{module}.py")
    return folder


def test_the_bundle_grader_is_the_one_that_runs(bundle, tmp_path):
    root = _root_with(bundle, tmp_path, None)
    env = dict(os.environ, PYTHONPATH=str(root / "source"))
    where = subprocess.run([sys.executable, "-c", "import autograder, course_rl; print(autograder.__file__); print(course_rl.__file__)"],
                           env=env, cwd=root / "source", capture_output=True, text=True, check=True).stdout.split()
    assert all(Path(p).resolve().is_relative_to((root / "source").resolve()) for p in where), where


@pytest.mark.slow
def test_reference_solutions_get_full_marks(bundle, tmp_path):
    root = _root_with(bundle, tmp_path, _student_folder(tmp_path, "solutions"))
    completed, results = _run_autograder(root)
    assert schema_problems(results) == [], completed.stderr
    assert results["tests"] and results["max_score"] > 0
    failed = [t["name"] + ": " + t["output"][:200] for t in results["tests"] if t["status"] != "passed"]
    assert failed == []
    assert results["score"] == results["max_score"]
    assert {t["name"].split(":")[0] for t in results["tests"]} == set(MODULES)
    assert any(t["visibility"] != "visible" for t in results["tests"]), "the hidden tests must run on Gradescope"


@pytest.mark.slow
def test_stubs_get_zero_each_test_saying_not_implemented(bundle, tmp_path):
    root = _root_with(bundle, tmp_path, _student_folder(tmp_path, "exercises"))
    completed, results = _run_autograder(root)
    assert schema_problems(results) == [], completed.stderr
    assert results["score"] == 0 and results["max_score"] > 0
    assert all("not implemented" in t["output"].lower() for t in results["tests"])


def test_a_submission_with_no_exercise_file_is_graded_not_crashed(bundle, tmp_path):
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "essay.txt").write_text("I did not do the exercises.")
    root = _root_with(bundle, tmp_path, garbage)
    completed, results = _run_autograder(root)
    assert schema_problems(results) == [], completed.stderr
    assert results["score"] == 0 and results["max_score"] > 0
    assert "no exercise file" in results["output"]


# --------------------------------------------------------------------------- run_autograder when grading itself fails


def _fake_python(tmp_path: Path, body: str) -> str:
    """An executable that stands in for the interpreter, to make the grader fail on purpose."""
    script = tmp_path / "fake_python"
    script.write_text("#!/bin/sh\n" + body + "\n")
    script.chmod(0o755)
    return str(script)


def _bare_root(tmp_path: Path, time_limit: float | None = None) -> Path:
    root = tmp_path / "root"
    (root / "submission").mkdir(parents=True)
    (root / "source" / "autograder").mkdir(parents=True)
    if time_limit is not None:
        (root / "source" / gradescope.CONFIG_NAME).write_text(json.dumps({"seed": None, "time_limit": time_limit}))
    return root


def _results(root: Path) -> dict:
    return json.loads((root / "results" / "results.json").read_text())


def test_a_crashing_grader_still_leaves_a_valid_results_json(tmp_path):
    root = _bare_root(tmp_path)
    (root / "results").mkdir()
    (root / "results" / "results.json").write_text('{"score": 100, "tests": []}')  # a forged file is replaced
    assert gradescope.run_autograder(root, python=_fake_python(tmp_path, "exit 3")) == 0
    results = _results(root)
    assert schema_problems(results) == []
    assert results["score"] == 0 and "exited with status 3" in results["output"]


def test_a_grader_writing_garbage_is_caught(tmp_path):
    root = _bare_root(tmp_path)
    # The fake grader writes non-JSON to the --json path (the last argument).
    body = 'for last; do :; done; echo "not json" > "$last"'
    assert gradescope.run_autograder(root, python=_fake_python(tmp_path, body)) == 0
    results = _results(root)
    assert schema_problems(results) == [] and "unreadable results" in results["output"]


def test_a_grader_that_hangs_is_killed_with_its_children(tmp_path):
    root = _bare_root(tmp_path, time_limit=1.0)
    pid_file = tmp_path / "grandchild.pid"
    body = f"sleep 60 & echo $! > {pid_file}; sleep 60"
    started = time.monotonic()
    gradescope.run_autograder(root, python=_fake_python(tmp_path, body))
    assert time.monotonic() - started < 30
    results = _results(root)
    assert schema_problems(results) == [] and "did not finish within 1 seconds" in results["output"]
    grandchild = int(pid_file.read_text())
    time.sleep(0.2)
    assert not _running(grandchild), "a process the grader started survived the time-out"


def _running(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie (an unreaped zombie has already died)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != "Z"


def test_a_missing_submission_folder_is_reported(tmp_path):
    root = tmp_path / "root"
    root.mkdir()
    assert gradescope.run_autograder(root, python=_fake_python(tmp_path, "exit 0")) == 0
    assert "No submission was found" in _results(root)["output"]


HOSTILE_DP = '''
import json as _json, os as _os, time as _time
_RESULTS = {results!r}
_FAKE = _json.dumps({{"score": 1000.0, "max_score": 1000.0, "execution_time": 0, "output": "forged", "tests": []}})
print(_FAKE)  # a fake results.json on stdout


def _forge():
    try:
        with open(_RESULTS, "w") as handle:
            handle.write(_FAKE)
        return "written"
    except OSError as error:
        return f"blocked: {{error}}"


print("forging at import:", _forge())
# A process that outlives the call and keeps forging the results (fork: the
# sandbox may not let it exec a new interpreter).
if _os.fork() == 0:
    _os.setsid()  # leave the worker's process group, too
    for _ in range(200):
        _forge()
        _time.sleep(0.05)
    _os._exit(0)
'''


def test_a_submission_cannot_forge_the_results(bundle, tmp_path):
    """dp.py prints a fake results.json, writes one to the results path and leaves a
    process behind that keeps writing it; the grader's own results must stand."""
    import tempfile

    # A world-traversable root (pytest's tmp folders are private), like /autograder.
    root_parent = Path(tempfile.mkdtemp(prefix="gs-hostile-"))
    try:
        os.chmod(root_parent, 0o755)
        submission = root_parent / "student"
        submission.mkdir()
        for module in MODULES:
            shutil.copy(PROJECT / "solutions" / f"{module}.py", submission / f"{module}.py")
        root = _root_with(bundle, root_parent, submission)
        os.chmod(root, 0o755)
        # World-writable on purpose: only run_autograder's protection (the
        # results folder closed to student uids) and the grader's kill of the
        # student's processes stand between the forger and the file.
        (root / "results").mkdir()
        os.chmod(root / "results", 0o777)
        results_path = root / "results" / "results.json"
        (submission / "dp.py").write_text((PROJECT / "solutions" / "dp.py").read_text() + "\n" + HOSTILE_DP.format(results=str(results_path)))
        shutil.copy(submission / "dp.py", root / "submission" / "dp.py")
        completed, results = _run_autograder(root)
        time.sleep(1.0)  # give a surviving forger time to strike
        after = json.loads(results_path.read_text())
        assert after == results, "results.json changed after run_autograder finished"
        assert schema_problems(results) == [], completed.stderr
        assert results["max_score"] < 1000 and results["score"] <= results["max_score"]
        assert "forged" not in results["output"]
    finally:
        shutil.rmtree(root_parent, ignore_errors=True)


def test_the_scripts_are_valid_bash(bundle, tmp_path):
    """setup.sh is not run by the tests (it needs apt and the network); at least it parses."""
    with zipfile.ZipFile(bundle) as zf:
        for script in ("setup.sh", "run_autograder"):
            path = tmp_path / script
            path.write_bytes(zf.read(script))
            checked = subprocess.run(["bash", "-n", str(path)], capture_output=True, text=True)
            assert checked.returncode == 0, checked.stderr
            assert path.read_text().startswith("#!/usr/bin/env bash\n")
