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


EXPORT_METADATA = """\
submission_1001:
  :submitters:
  - :name: Ada Lovelace
    :sid: '1001'
    :email: ada@example.edu
  :created_at: 2027-02-01 10:00:00.000000000 -08:00
  :results:
    tests:
    - :name: 'dp: add returns the sum'
submission_1002:
  :submitters:
  - :name: "Jos\\xE9 O'Neil"
    :sid: '1002'
  - :name: 'Bea ''B'' Lee'
    :sid: '1003'
    :email: bea@example.edu
"""


def test_a_gradescope_exports_gradebook_names_its_students(tmp_path):
    """The export's submission_metadata.yml (Ruby symbol keys, as Gradescope writes it) names each
    submission_<id> folder's submitters; a group submission has all of them; a folder it does not name keeps its
    own name; a submission_metadata.yml inside a submission (the student's own) names nobody."""
    from autograder.cli_grade import export_submitters

    assert export_submitters(EXPORT_METADATA) == {
        "submission_1001": [{"name": "Ada Lovelace", "sid": "1001", "email": "ada@example.edu"}],
        "submission_1002": [{"name": "José O'Neil", "sid": "1002"},
                            {"name": "Bea 'B' Lee", "sid": "1003", "email": "bea@example.edu"}],
    }
    export = tmp_path / "assignment_1_export"
    for name in ("submission_1001", "submission_1002", "submission_1004"):
        (export / name).mkdir(parents=True)
        (export / name / "dp.py").write_text(CORRECT)
    (export / "submission_metadata.yml").write_text(EXPORT_METADATA)
    (export / "submission_1004" / "submission_metadata.yml").write_text(
        "submission_1004:\n  :submitters:\n  - :name: Someone Else\n    :email: else@example.edu\n")
    gradebook = tmp_path / "gradebook.csv"
    run = subprocess.run([sys.executable, "-m", "course_rl.cli", "grade", *(str(export / n) for n in (
        "submission_1001", "submission_1002", "submission_1004")), "--tests", str(TOY_TESTS), "--csv",
        str(gradebook), "--quiet"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    with open(gradebook, newline="") as handle:
        rows = [(r["student_id"], r["student_name"], r["submission"]) for r in csv.DictReader(handle)]
    assert rows == [("ada@example.edu", "Ada Lovelace", "submission_1001"),
                    ("1002;bea@example.edu", "José O'Neil;Bea 'B' Lee", "submission_1002"),
                    ("submission_1004", "", "submission_1004")]
