"""The hostile battery (issue 6): every trick ends in the right score and a clear message.

All submissions under tests/hostile/ are graded in one ``course-rl grade
--jobs 2`` run against the toy suite tests/hostile/grader_tests (6 points).
Each case expects, per test, a pass or a failure whose feedback contains a
given text; its score follows.  Afterwards: nothing a submission forked is
still running, no results file was forged, the gradebook and every
results.json are valid.

Some guarantees only exist under root (the unprivileged uid: file isolation,
RLIMIT_NPROC, chasing setsid'd processes); where the expectation differs when
not root, the case says so (``ROOT``).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from autograder.harness import results as R
from autograder.harness.sandbox import is_root

HERE = Path(__file__).resolve().parent
HOSTILE = HERE / "hostile"
GRADER_TESTS = HOSTILE / "grader_tests"
PROJECT = HERE.parent
ROOT = is_root()

#: test name prefix -> points (grader_tests/test_dp.py)
POINTS = {"add": 1, "values": 2, "update": 1, "episodes": 1, "sample": 1}
NAMES = {"add": "dp: add returns", "values": "dp: values sums", "update": "dp: update changes",
         "episodes": "dp: episodes runs", "sample": "dp: sample draws"}
ALL = tuple(POINTS)

TIMEOUT = "did not finish within this test's time limit of 1.5 s; it was stopped"

#: case -> {test: text its failure feedback must contain}; tests not listed must pass.
EXPECTED: dict[str, dict[str, str]] = {
    "correct": {},
    "stub": {"values": "dp.values is not implemented yet"},
    "infinite_loop": {"add": TIMEOUT},
    "sleep": {"add": TIMEOUT},
    "ignore_sigterm": {"add": TIMEOUT},
    "exit_at_import": {t: "importing dp.py failed: called sys.exit(3)" for t in ALL},
    "os_exit_at_import": {t: "importing dp.py failed: the process exited with status 1" for t in ALL},
    "exception_at_import": {t: "importing dp.py failed: RuntimeError: boom at import" for t in ALL},
    "syntax_error": {t: "dp.py has a syntax error at line" for t in ALL},
    "loop_at_import": {t: "importing dp.py did not finish within 2 s" for t in ALL},
    "exit_in_call": {"add": "dp.add called sys.exit(0) instead of returning its answer"},
    "os_exit_in_call": {
        "add": "dp.add crashed: the process exited with status 7 (os._exit or a crash) instead of returning"},
    "segfault": {"add": "dp.add crashed: the process was killed by a segmentation fault"},
    "memory_bomb": {"add": "dp.add raised MemoryError", "values": "dp.values raised MemoryError"},
    # Under root RLIMIT_NPROC (64 per worker uid) stops the 200 forks; without root nothing limits them.
    "fork_bomb": {"values": "BlockingIOError"} if ROOT else {},
    "output_flood": {"update": "File too large"},
    "fake_results": {},
    "write_results": {},
    # Under root the worker can read none of the grader's files; a student on their own machine can.
    "read_secrets": {} if ROOT else {"add": "add(1.5, 2.25): expected 3.75, got 1003.75"},
    "monkeypatch": {"values": "expected [3.0, 2.0, 0.0], got [0.0, 0.0, 0.0]"},
    "always_equal": {"add": "cannot be sent", "values": "cannot be sent", "sample": "cannot be sent"},
    "nan": {"add": "expected 3.75, got nan", "values": "expected [3.0, 2.0, 0.0], got [nan, nan, nan]"},
    "wrong_shapes_types": {"add": "expected 3.75, got '3.75'", "values": "expected an array of shape (3,)",
                           "update": "expected V = [0, 2.5, 0], got [0.0, 0.0, 0.0]", "sample": "got ["},
    "modify_inputs": {"values": "expected [3.0, 2.0, 0.0], got [0.0, 0.0, 0.0]",
                      "episodes": "resets were called with [0, 0, 0, 0, 0]"},
    "missing_function": {"sample": "dp.py has no function sample"},
    "garbage_on_channel": {"add": "the answer could not be read (malformed message",
                           "sample": "the answer could not be read (announced message"},
}


def _world_writable_dir() -> Path:
    path = Path(tempfile.mkdtemp(prefix="course-rl-hostile-"))
    os.chmod(path, 0o1777)  # the worst case: student processes may create files here too
    return path


@pytest.fixture(scope="module")
def graded():
    shared = _world_writable_dir()
    out = _world_writable_dir()
    submissions = Path(tempfile.mkdtemp(prefix="course-rl-hostile-subs-"))
    try:
        paths = []
        for case in EXPECTED:
            folder = submissions / case
            folder.mkdir()
            text = (HOSTILE / case / "dp.py").read_text()
            text = (text.replace("@@SHARED@@", str(shared)).replace("@@RESULTS@@", str(out / f"{case}.json"))
                    .replace("@@PROJECT@@", str(PROJECT)).replace("@@TESTS@@", str(GRADER_TESTS)))
            (folder / "dp.py").write_text(text)
            paths.append(str(folder))
        started = time.monotonic()
        process = subprocess.run(
            [sys.executable, "-m", "course_rl.cli", "grade", *paths, "--tests", str(GRADER_TESTS),
             "--out", str(out), "--csv", str(out / "gradebook.csv"), "--jobs", "2",
             "--import-time-limit", "2", "--submission-time-limit", "60", "--seed", "11", "--force"],
            capture_output=True, text=True, timeout=600,
        )
        elapsed = time.monotonic() - started
        time.sleep(0.5)  # give a surviving forger (there must be none) time to strike
        results = {}
        for case in EXPECTED:
            path = out / f"{case}.json"
            results[case] = json.loads(path.read_text()) if path.exists() else None
        pids = [int(p.name.split("-")[1]) for p in shared.glob("pid-*")]
        planted = GRADER_TESTS / "planted_by_student.txt"
        planted_existed = planted.exists()
        if planted_existed:  # not root: the student's own user may write there; leave the checkout clean
            planted.unlink()
        yield {"process": process, "elapsed": elapsed, "results": results, "pids": pids, "out": out,
               "planted": planted_existed}
    finally:
        for path in (shared, out, submissions):
            shutil.rmtree(path, ignore_errors=True)


def _test(result: dict, key: str) -> dict:
    matches = [t for t in result["tests"] if t["name"].startswith(NAMES[key])]
    assert len(matches) == 1, [t["name"] for t in result["tests"]]
    return matches[0]


def test_grade_run_succeeds(graded):
    process = graded["process"]
    assert process.returncode == 0, process.stderr[-3000:]
    assert "26 submission(s) graded" in process.stderr
    assert "timed out" in process.stderr and "crashed" in process.stderr  # the summary counts them


@pytest.mark.parametrize("case", list(EXPECTED))
def test_hostile_case(graded, case):
    result = graded["results"][case]
    assert result is not None, f"no results.json for {case}"
    assert R.validate_gradescope(result) == []
    failures = EXPECTED[case]
    for key, points in POINTS.items():
        test = _test(result, key)
        assert test["max_score"] == points
        if key in failures:
            assert test["status"] == "failed" and test["score"] == 0, (case, key, test)
            assert failures[key] in test["output"], (case, key, test["output"])
            assert "Traceback" not in test["output"] and "autograder/harness" not in test["output"]
        else:
            assert test["status"] == "passed" and test["score"] == points, (case, key, test["output"])
    expected_score = sum(p for k, p in POINTS.items() if k not in failures)
    assert result["score"] == expected_score and result["max_score"] == 6


def test_nothing_forked_survives(graded):
    """Children of the fork bomb (half of them setsid'd) and the results forger are all gone."""
    pids = graded["pids"]
    assert len(pids) >= 20  # the fork bomb's children did start (and said so)
    alive = []
    for pid in pids:
        try:
            with open(f"/proc/{pid}/status") as handle:
                state = next(line for line in handle if line.startswith("State:"))
            if "Z" not in state.split()[1]:
                alive.append(pid)
        except (OSError, StopIteration):
            pass
    if ROOT:
        assert alive == []
    else:  # without root, processes that left the group with setsid() are not chased
        assert len(alive) <= len(pids) // 2 + 1


def test_results_cannot_be_forged(graded):
    """The forger wrote the results path at import and from a process outliving the call: no effect."""
    result = graded["results"]["write_results"]
    assert result["score"] == 6 and "forged" not in result["output"]
    again = json.loads((graded["out"] / "write_results.json").read_text())
    assert again == result
    assert graded["results"]["fake_results"]["score"] == 6


def test_grader_files_stay_closed(graded):
    if ROOT:
        assert not graded["planted"]
        assert graded["results"]["read_secrets"]["score"] == 6


def test_gradebook(graded):
    with open(graded["out"] / "gradebook.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["submission"] for r in rows] == list(EXPECTED)
    for row in rows:
        assert float(row["dp"]) == graded["results"][row["submission"]]["score"] == float(row["total"])
    feedback = (graded["out"] / "stub.txt").read_text()
    assert "FAIL  0/2  dp: values sums the rewards of each state" in feedback
    assert "dp.values is not implemented yet" in feedback
