"""The gradebook CSV and the feedback files an instructor gets from ``course-rl grade``."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
TOY_TESTS = HERE / "hostile" / "grader_tests"
CORRECT = (HERE / "hostile" / "correct" / "dp.py").read_text()


def test_gradebook_identifies_each_row_and_says_what_happened(tmp_path):
    first = tmp_path / "section1" / "alice"
    second = tmp_path / "section2" / "alice"  # the same folder name: two students
    for folder in (first, second):
        folder.mkdir(parents=True)
    (first / "dp.py").write_text(CORRECT)
    (second / "dp.py").write_text("def add(a, b:\n")  # a syntax error: import failed
    (tmp_path / "section1" / "submission_metadata.json").write_text(json.dumps(
        {"id": 123, "users": [{"email": "alice@example.edu", "name": "Alice A.", "id": 7}]}))
    gradebook = tmp_path / "gradebook.csv"
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "course_rl.cli", "grade", str(first), str(second), "--tests",
                          str(TOY_TESTS), "--csv", str(gradebook), "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    with open(gradebook, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0])[:5] == ["student_id", "student_name", "submission", "path", "status"]
    assert [(r["student_id"], r["student_name"], r["submission"], r["path"], r["status"]) for r in rows] == [
        ("alice@example.edu", "Alice A.", "alice", str(first), "graded"),
        ("alice-2", "", "alice-2", str(second), "import failed"),
    ]
    assert [r["total"] for r in rows] == ["6", "0"] and rows[0]["dp"] == "6"
    # The summary names who failed to import; the feedback file says what was graded before the tests.
    assert "a module failed to import: 1 submission(s): alice-2" in run.stderr
    feedback = (out / "alice-2.txt").read_text()
    assert feedback.index("Total: 0/6") < feedback.index("FAIL")
    assert feedback.count("syntax error") == 1 and "(the same as above)" in feedback


def test_tests_come_in_the_courses_order(tmp_path):
    """The registry's teaching order (dp, mc, td, ...): not the test files' alphabetical order (td last)."""
    from autograder.harness.results import MODULES

    results = tmp_path / "r.json"
    run = subprocess.run([sys.executable, "-m", "course_rl.cli", "grade", str(HERE.parent / "exercises"), "--json",
                          str(results)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    seen = []
    for test in json.loads(results.read_text())["tests"]:
        module = test["name"].split(":")[0]
        if module not in seen:
            seen.append(module)
    assert seen == list(MODULES)
