"""Results: the plugin's internal record, Gradescope's results.json, feedback text (the gradebook CSV is
``cli_grade.gradebook_csv``'s).

Internal record (written by the plugin, read by check/grade)::

    {"version": 1, "final": bool, "seed": int, "execution_time": s, "isolation": str,
     "timeouts": n, "crashes": n, "grader_errors": n, "collection_errors": [str],
     "interrupted": bool, "internal_errors": [str], "import_notes": [str],
     "tests": [{"nodeid", "module", "name", "score", "max_score", "status": "passed"|"failed",
                "kind", "output", "visibility", "seconds"}]}

(``run.run_session`` adds ``pytest_exit_code``.)  ``kind`` is "passed" for a
passed test and refines a failure: failed (wrong answer), not_implemented,
timeout, crash, exception, import, missing, bad_output (the
``StudentFailure`` kinds), test_error, grader_error, skipped, not_run,
not_finished (set up, then the run stopped: Ctrl-C, SIGTERM, a grader
crash).  ``interrupted`` (bool) says the run was stopped
by Ctrl-C/SIGTERM/SIGHUP; ``internal_errors`` holds pytest INTERNALERROR
tracebacks (a grader bug: the tests it left unfinished are grader errors);
``import_notes`` one line per notebook cell whose top-level code raised while
its module was imported (the module loaded; the rest of that cell was skipped).

Gradescope's schema (https://gradescope-autograders.readthedocs.io/en/latest/specs/)::

    {"score", "max_score", "execution_time", "output", "visibility",
     "tests": [{"name", "score", "max_score", "status", "output", "visibility"}]}
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from autograder.harness.failures import printable
from course_rl import registry

MODULES = registry.MODULES  # the exercise modules, in teaching order
STATUSES = ("passed", "failed")
VISIBILITIES = ("visible", "hidden", "after_due_date", "after_published")
#: Tests Gradescope shows students only later: the top text (visible at once) does not count them.
SHOWN_LATER = ("after_due_date", "after_published")
#: Characters kept of one test's output, and of the notes at the top of a results file.
MAX_TEST_OUTPUT = 8000
MAX_TOP_OUTPUT = 64 * 1024
#: Characters of all the tests' outputs of one results file together: beyond it each is cut further.
MAX_RESULTS_OUTPUT = 2 * 2**20


def capped(text: str, limit: int) -> str:
    """``text`` with control characters escaped (``failures.printable``), cut to ``limit`` characters."""
    text = str(text)
    cut = len(text) - limit
    text = printable(text[:limit])[:limit]  # (escaping may lengthen it: cut again)
    return text + f"\n[... {cut} characters cut ...]" if cut > 0 else text


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON via a fresh temp file and rename: never a half-written or planted file (mode 0600)."""
    write_text_atomic(path, json.dumps(data, indent=1, allow_nan=False, default=_default))


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` via a fresh temp file and rename, readable by its owner only (0600): results,
    feedback and gradebooks are about students, and a student's code runs as another user."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.chmod(temp, 0o600)
        os.replace(temp, path)  # replaces a planted file or symlink itself, never writes through it
    except BaseException:
        try:
            os.unlink(temp)
        except OSError:
            pass
        raise


def _default(value):
    if hasattr(value, "item"):
        return value.item()
    return str(value)


def module_scores(tests: list[dict]) -> dict[str, tuple[float, float]]:
    scores: dict[str, list[float]] = {}
    for test in tests:
        entry = scores.setdefault(test["module"], [0.0, 0.0])
        entry[0] += test["score"]
        entry[1] += test["max_score"]
    ordered = {m: (scores[m][0], scores[m][1]) for m in MODULES if m in scores}
    ordered.update({m: (v[0], v[1]) for m, v in scores.items() if m not in ordered})
    return ordered


def to_gradescope(internal: dict, notes: list[str] | tuple = ()) -> dict:
    """Gradescope's results.json from the plugin's record (plus notes for the top output).

    Every text is shown with its control characters escaped and capped (``MAX_TEST_OUTPUT`` per test,
    ``MAX_RESULTS_OUTPUT`` for all of them, ``MAX_TOP_OUTPUT`` for the notes): whatever a submission
    prints or is named, its results file stays small and plain."""
    tests = []
    records = internal.get("tests", [])
    per_test = max(200, min(MAX_TEST_OUTPUT, MAX_RESULTS_OUTPUT // max(1, len(records))))
    for test in records:
        tests.append({
            "name": capped(test["name"], 300),
            "score": float(test["score"]),
            "max_score": float(test["max_score"]),
            "status": "passed" if test["status"] == "passed" else "failed",
            "output": capped(test.get("output") or "", per_test),
            "visibility": test.get("visibility", "visible"),
        })
    score = sum(t["score"] for t in tests)
    max_score = sum(t["max_score"] for t in tests)
    lines = [line for line in notes if line]
    lines.extend(f"Note: {line}" for line in internal.get("import_notes", []) if isinstance(line, str))
    # The top text is visible at once: it counts no test that Gradescope shows only later (after the due date,
    # once published), as Gradescope itself hides the total score until then; hidden tests count (their points,
    # not their names: docs/INSTRUCTORS.md, "What students see").
    now = [t for t in records if t.get("visibility", "visible") not in SHOWN_LATER]
    later = sum(float(t["max_score"]) for t in records if t.get("visibility", "visible") in SHOWN_LATER)
    per_module = module_scores(now)
    if per_module:
        lines.append("Points per module: "
                     + ", ".join(f"{m} {points_text(s)}/{points_text(t)}" for m, (s, t) in per_module.items()))
    counted = (points_text(sum(float(t["score"]) for t in now)), points_text(sum(float(t["max_score"]) for t in now)))
    lines.append(f"Total: {counted[0]}/{counted[1]}" + (
        f" (not counted here: tests worth {points_text(later)} more points, which Gradescope shows after the due "
        "date or once the grades are published)" if later else ""))
    broken = sum(1 for t in internal.get("tests", []) if t.get("kind") == "grader_error")
    if broken:
        lines.append(f"{broken} test(s) could not be graded because of a grader error (not your fault; "
                     "they score 0 until your instructor fixes the grader and regrades)")
    for error in internal.get("collection_errors", []):
        lines.append(f"Grader configuration error: {error}")
    if internal.get("interrupted"):
        lines.append("Grading was interrupted: tests not finished score 0 (regrade to complete it)")
    for trace in internal.get("internal_errors", []):
        lines.append("Grader error (pytest INTERNALERROR; not your fault, for the instructor):")
        lines.extend("    " + line for line in str(trace).splitlines())
    return {
        "score": round(score, 6),
        "max_score": round(max_score, 6),
        "execution_time": round(float(internal.get("execution_time", 0.0)), 3),
        "output": capped("\n".join(lines), MAX_TOP_OUTPUT),
        "visibility": "visible",
        "tests": tests,
    }


def validate_gradescope(data: Any) -> list[str]:
    """Problems with a results.json (empty when it follows the schema)."""
    problems = []
    if not isinstance(data, dict):
        return ["results must be a JSON object"]
    for key in ("score", "max_score", "execution_time"):
        value = data.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append(f"{key} must be a finite number")
    if not isinstance(data.get("output", ""), str):
        problems.append("output must be a string")
    tests = data.get("tests")
    if not isinstance(tests, list):
        return problems + ["tests must be a list"]
    for index, test in enumerate(tests):
        if not isinstance(test, dict):
            problems.append(f"tests[{index}] must be an object")
            continue
        name = test.get("name")
        if not isinstance(name, str) or ":" not in name or name.split(":", 1)[0] not in MODULES + ("other",):
            problems.append(f"tests[{index}].name must begin with its module and a colon; got {name!r}")
        for key in ("score", "max_score"):
            value = test.get(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                problems.append(f"tests[{index}].{key} must be a finite number")
        if test.get("status") not in STATUSES:
            problems.append(f"tests[{index}].status must be passed or failed")
        if not isinstance(test.get("output", ""), str):
            problems.append(f"tests[{index}].output must be a string")
        if test.get("visibility", "visible") not in VISIBILITIES:
            problems.append(f"tests[{index}].visibility is not one of {VISIBILITIES}")
    if not problems and abs(sum(t["score"] for t in tests) - data["score"]) > 1e-6:
        problems.append("score is not the sum of the tests' scores")
    return problems


def same_feedback(test: dict, previous: dict | None) -> bool:
    """Whether ``test`` failed with the very feedback of ``previous``, a test of the same module, about
    the module's file as a whole (an import failure, a missing file): said once, not once per test.
    Feedback about one function ("td.td0_update is not implemented yet") is always repeated."""
    module = str(test.get("name", "")).split(":")[0]
    output = str(test.get("output") or "")
    return (previous is not None and previous.get("status") != "passed" and test.get("status") != "passed"
            and module == str(previous.get("name", "")).split(":")[0]
            and f"{module}.py" in output and output == previous.get("output"))


def feedback_text(gradescope: dict, title: str = "") -> str:
    """A plain-text report for the student (what --out writes next to the JSON); control characters escaped."""
    lines = [printable(title)] if title else []
    if gradescope.get("output"):  # what was graded, and the totals, first
        lines.extend([gradescope["output"], ""])
    previous = None
    for test in gradescope["tests"]:
        mark = "PASS" if test["status"] == "passed" else "FAIL"
        lines.append(f"{mark}  {points_text(test['score'])}/{points_text(test['max_score'])}  {test['name']}")
        if test["status"] != "passed" and test["output"]:
            if same_feedback(test, previous):
                lines.append("      (the same as above)")
            else:
                lines.extend("      " + line for line in test["output"].splitlines())
        previous = test
    return printable("\n".join(lines)) + "\n"


def read_record(path: Path) -> tuple[dict | None, dict | None]:
    """A grading process's ``--grading-results`` file: (the final record or None, whatever record it holds or None).

    The file is written once the tests are collected (not final) and again at
    the end (final); a process killed or crashed mid-way leaves the first.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None, None
    if not isinstance(data, dict):
        return None, None
    final = data if data.get("final") and isinstance(data.get("tests"), list) else None
    return final, data


def failed_grading(tests: list[dict], reason: str, execution_time: float = 0.0) -> dict:
    """The internal record when grading itself did not finish: every test not run fails with ``reason``."""
    fixed = []
    for test in tests:
        test = dict(test)
        if test.get("kind") == "not_run" or not test.get("kind"):
            test.update(status="failed", score=0.0, kind="not_run", output=reason)
        fixed.append(test)
    return {"version": 1, "final": True, "tests": fixed, "collection_errors": [], "execution_time": execution_time,
            "isolation": "", "timeouts": 0, "crashes": 0, "seed": None}


def points_text(value: float) -> str:
    return f"{value:g}"
