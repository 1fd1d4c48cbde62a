"""``course-rl check`` grading its modules in two sessions at once (cli_check.split_modules, SideSession).

The verdicts must not depend on the split (``--jobs 1`` and ``--jobs 2`` print the same lines), come in
teaching order, and show the second session's running test at a terminal; a second session that dies is a
grader error, never the student's failure.  Interruptions of both sessions: tests/test_interruptions.py.
The toy suite is tests/hostile/grader_tests' dp file, copied as a second module's (td) file.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autograder import cli_check

HERE = Path(__file__).resolve().parent
TOY_DP = HERE / "hostile" / "grader_tests" / "test_dp.py"
CORRECT = HERE / "hostile" / "correct"


def two_module_suite(folder: Path, td_time_limit: float | None = None) -> Path:
    """A tests folder with the toy dp file and a copy of it as td's (its test names end "(td copy)")."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(TOY_DP, folder / "test_dp.py")
    text = re.sub(r'^(    """.*)"""$', r'\1 (td copy)"""', TOY_DP.read_text(), flags=re.MULTILINE)
    if td_time_limit is not None:
        text = text.replace("@pytest.mark.time_limit(3)", f"@pytest.mark.time_limit({td_time_limit})")
    assert text.count("(td copy)") == 5
    (folder / "test_td.py").write_text(text)
    return folder


def read_terminal(leader: int, seconds: float, watch=None) -> str:
    """What a command wrote to the pty whose ``leader`` end this is, until it closed it (or ``seconds``); closes
    ``leader``.  ``watch(text so far)`` is called after each chunk (to act on what is shown)."""
    seen = b""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # EIO: the command ended and closed the terminal
            break
        if not chunk:
            break
        seen += chunk
        if watch is not None:
            watch(seen.decode("utf-8", "replace"))
    os.close(leader)
    return seen.decode("utf-8", "replace")


def _check(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "course_rl.cli", "check", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def _without_times(text: str) -> str:
    return re.sub(r"passed \([0-9.]+ s\)", "passed (T s)", text)


@pytest.mark.parametrize("weights, parts, expected", [
    ({"a": 1, "b": 1, "c": 1, "d": 1}, 2, [["a", "b"], ["c", "d"]]),
    ({"a": 10, "b": 1, "c": 1, "d": 1}, 2, [["a"], ["b", "c", "d"]]),
    ({"a": 1, "b": 1, "c": 1, "d": 10}, 2, [["a", "b", "c"], ["d"]]),  # a heavy last module: a part of its own
    ({"a": 3, "b": 3, "c": 3}, 2, [["a", "b"], ["c"]]),  # the first part (this process, live) is the heavier
    ({"a": 1, "b": 1, "c": 1}, 3, [["a"], ["b"], ["c"]]),
    ({"a": 1, "b": 1}, 5, [["a"], ["b"]]),  # never an empty part
    ({"a": 1, "b": 1, "c": 1}, 1, [["a", "b", "c"]]),
    ({"a": 1}, 2, [["a"]]),
    ({}, 2, [["a", "b"], ["c"]]),  # no weights: each module weighs 1
])
def test_split_modules_cuts_the_teaching_order_into_consecutive_parts_of_about_equal_weight(weights, parts,
                                                                                           expected):
    modules = sorted(weights) or ["a", "b", "c"]
    assert cli_check.split_modules(modules, weights, parts) == expected


def test_split_modules_of_nothing_is_one_empty_part():
    assert cli_check.split_modules([], {}, 2) == [[]]


def test_the_course_splits_near_half_of_its_tests():
    from autograder.harness.run import default_tests_dir

    tests_dir = default_tests_dir()
    counts = cli_check._test_counts(tests_dir)
    modules = cli_check._tested_modules(tests_dir, [])
    first, second = cli_check.split_modules(modules, counts, 2)
    assert first + second == modules and first and second
    total = sum(counts.values())
    assert sum(counts[m] for m in first) >= total / 2 > sum(counts[m] for m in first[:-1])


def test_one_or_two_sessions_print_the_same_verdicts_in_teaching_order(tmp_path):
    suite = two_module_suite(tmp_path / "tests")
    one = _check("--path", str(CORRECT), "--tests", str(suite), "--jobs", "1")
    two = _check("--path", str(CORRECT), "--tests", str(suite), "--jobs", "2")
    assert one.returncode == two.returncode == 0, (one.stdout, one.stderr, two.stdout, two.stderr)
    assert _without_times(one.stdout) == _without_times(two.stdout)
    assert two.stdout.index("\ndp  (") < two.stdout.index("\ntd  (") and "Total: 12/12 points" in two.stdout
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    (wrong / "dp.py").write_text((CORRECT / "dp.py").read_text().replace("def add(", "def _add_unused(", 1))
    one = _check("--path", str(wrong), "--tests", str(suite), "--jobs", "1")
    two = _check("--path", str(wrong), "--tests", str(suite), "--jobs", "2")
    assert one.returncode == two.returncode == 1
    assert _without_times(one.stdout) == _without_times(two.stdout)
    assert two.stdout.count("FAIL  0/1") == 2, two.stdout  # add is missing: once per module


def test_bad_jobs_is_one_line_exit_2():
    refused = _check("--jobs", "0")
    assert refused.returncode == 2 and refused.stderr.strip() == "course-rl check: error: --jobs must be 1 or more"


def _hanging_dp(folder: Path) -> Path:
    """The correct toy dp.py whose ``values`` loops forever."""
    folder.mkdir()
    source = (CORRECT / "dp.py").read_text()
    hanging = source.replace("def values(mdp):", "def values(mdp):\n    while True:\n        pass\n\n\n"
                                                  "def _values_unused(mdp):", 1)
    assert hanging != source
    (folder / "dp.py").write_text(hanging)
    return folder


def test_a_second_session_that_dies_leaves_its_tests_as_grader_errors(tmp_path):
    """SideSession._record of a grading process killed mid-way (its values test hangs for 3 s): what it left."""
    suite = two_module_suite(tmp_path / "tests")
    side = cli_check.SideSession(suite, _hanging_dp(tmp_path / "sub"), ["td"], seed=None, time_limit=None)
    try:
        deadline = time.monotonic() + 60
        while not side.results.exists() and time.monotonic() < deadline:  # written once collection is done
            time.sleep(0.01)
        os.killpg(side.process.pid, 9)
        side.process.wait()
        record = side._record()
    finally:
        side.cleanup()
    assert not side.folder.exists()
    unfinished = [t for t in record["tests"] if t["status"] != "passed"]
    assert record["final"] and unfinished
    assert all(t["kind"] == "grader_error" and t["output"].startswith("grader error (not your fault)")
               for t in unfinished)


@pytest.mark.slow
def test_at_a_terminal_the_second_sessions_running_test_ticks_and_ctrl_c_ends_both(tmp_path):
    """dp's part ends first (its hanging test stops at its 3 s limit); td's hangs (a 120 s limit): once its status
    line has ticked, Ctrl-C (SIGINT to check alone: the second session is in a process session of its own, so
    check must pass it on) ends both, td's test "not finished", exit 130."""
    import pty
    import signal

    suite = two_module_suite(tmp_path / "tests", td_time_limit=120)
    folder = _hanging_dp(tmp_path / "sub")
    leader, follower = pty.openpty()
    process = subprocess.Popen([sys.executable, "-m", "course_rl.cli", "check", "--path", str(folder), "--tests",
                                str(suite), "--jobs", "2"], stdin=follower, stdout=follower, stderr=follower,
                               close_fds=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    os.close(follower)
    ticking = re.compile(r"td: values sums the rewards of each state \(td copy\)\s+\(running [1-9][0-9]* s\)")
    interrupted = []

    def ctrl_c_once_ticking(seen: str) -> None:
        if not interrupted and ticking.search(seen):
            process.send_signal(signal.SIGINT)
            interrupted.append(True)

    text = read_terminal(leader, 240, watch=ctrl_c_once_ticking)
    process.wait(timeout=60)
    assert interrupted and process.returncode == 130, text
    dp_verdict = text.index("FAIL  0/2  dp: values")
    td_running = text.index("....  td: values sums the rewards of each state (td copy)")
    assert dp_verdict < td_running < text.index("Interrupted:")
    assert "FAIL  0/2  td: values sums the rewards of each state (td copy)" in text
    assert "not finished: grading stopped during this test" in text[td_running:]


def test_the_second_session_imports_the_grader_this_process_runs_even_from_a_handout_folder(tmp_path):
    """``course-rl check`` (the installed command) run inside a student handout: this process imports the installed
    autograder, and so must the second session (``-m`` puts its working directory first on its path: from the
    handout folder it imported the handout's copies and collected nothing it could match, pytest's "import file
    mismatch"; .ci/release-check found it)."""
    handout = tmp_path / "handout"
    made = subprocess.run([str(Path(sys.executable).with_name("course-rl")), "handout", str(handout), "--modules",
                           "dp,td"], capture_output=True, text=True, timeout=300, cwd=HERE.parent)
    assert made.returncode == 0, made.stderr
    solutions = tmp_path / "mine"
    solutions.mkdir()
    for module in ("dp", "td"):
        shutil.copy(HERE.parent / "solutions" / f"{module}.py", solutions / f"{module}.py")
    run = subprocess.run([str(Path(sys.executable).with_name("course-rl")), "check", "dp", "td", "--path",
                          str(solutions), "--jobs", "2", "-q"], capture_output=True, text=True, timeout=300,
                         cwd=handout)
    assert run.returncode == 0, (run.stdout, run.stderr)
    assert "dp: 20/20 points" in run.stdout and "td: 20/20 points" in run.stdout  # the installed (course) tests
