"""Stopped runs: Ctrl-C, SIGTERM and SIGHUP of ``check``/``grade``, and a crash of the grader itself.

An interrupted test is "not finished" (0 points), never passed; every exit path kills its workers and
removes its scratch; an INTERNALERROR of pytest is a grader error whose traceback the instructor sees.
Each case runs the real command in a subprocess on the toy suite of tests/hostile/grader_tests, with a
private TMPDIR so that a left-over ``course-rl-grading-*`` folder can be seen.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
TOY_TESTS = HERE / "hostile" / "grader_tests"
CORRECT = (HERE / "hostile" / "correct" / "dp.py").read_text()


def _hanging_module(folder: Path, marker: Path) -> Path:
    """The correct toy dp.py whose ``values`` writes its pid to ``marker``, then loops forever."""
    folder.mkdir(parents=True)
    hang = (f"def values(mdp):\n    import os\n    with open({str(marker)!r}, 'w') as f:\n"
            "        f.write(str(os.getpid()))\n    while True:\n        pass\n\n\ndef _values_unused(mdp):")
    source = CORRECT.replace("def values(mdp):", hang, 1)
    assert source != CORRECT
    (folder / "dp.py").write_text(source)
    return folder


def _shared_folder() -> Path:
    """A folder anyone may write and this test can read, outside /tmp, /var/tmp and /dev/shm: workers get
    private copies of those where namespaces work (sandbox.PRIVATE_TEMP_DIRS), so a marker there is unseen."""
    from autograder.harness import sandbox

    for parent in ("/var/lib", "/srv", "/opt", "/mnt", "/tmp"):
        try:
            folder = Path(tempfile.mkdtemp(prefix="course-rl-test-marker-", dir=parent))
        except OSError:
            continue
        os.chmod(folder, 0o1777)
        if parent == "/tmp" or not sandbox.impassable_ancestors([folder / "x"]):
            return folder
        shutil.rmtree(folder, ignore_errors=True)
    raise RuntimeError("no folder for the marker")


@pytest.fixture
def marker():
    """A file the hanging code can write whatever uid it runs as (tmp_path lies under a root-only folder)."""
    folder = _shared_folder()
    yield folder / "pid"
    shutil.rmtree(folder, ignore_errors=True)


def _start(args, tmp: Path) -> subprocess.Popen:
    env = {**os.environ, "TMPDIR": str(tmp)}
    # Ctrl-C's default action back on (a background job of a non-interactive shell ignores SIGINT).
    return subprocess.Popen([sys.executable, "-m", "course_rl.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(marker: Path, process: subprocess.Popen, seconds: float = 60.0) -> int:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if marker.exists() and marker.read_text().strip():
            return int(marker.read_text())
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    process.kill()
    raise AssertionError(f"the hanging test never started: {process.communicate()}")


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(") ")[-1][0] != "Z"
    except OSError:
        return False


def _assert_nothing_left(worker_pid: int, scratch: Path) -> None:
    deadline = time.monotonic() + 10
    while _alive(worker_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker_pid), f"worker {worker_pid} still running after the command ended"
    left = [p.name for p in scratch.iterdir() if p.name.startswith("course-rl-")]
    assert left == [], f"scratch left behind: {left}"


def _stopped_mid_test(command, extra, tmp_path, marker, signum):
    """Run ``course-rl COMMAND <hanging submission> ...EXTRA``, send ``signum`` once the hanging test runs;
    (stdout, stderr, the worker's pid, the private TMPDIR) after it exited 130."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    folder = _hanging_module(tmp_path / "sub", marker)
    process = _start([*command, str(folder), "--tests", str(TOY_TESTS), "--time-limit", "120", *extra], scratch)
    worker = _wait_for(marker, process)
    process.send_signal(signum)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, (out, err)
    return out, err, worker, scratch


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["ctrl-c", "sigterm", "sighup"])
def test_check_stopped_mid_test_shows_it_not_finished_and_leaves_nothing(tmp_path, signum, marker):
    out, err, worker, scratch = _stopped_mid_test(["check", "--path"], [], tmp_path, marker, signum)
    line = next(line for line in out.splitlines() if "values sums the rewards" in line)
    assert line.strip().startswith("FAIL  0/2"), out  # the interrupted test: never PASS
    assert "not finished: grading stopped during this test" in out
    assert "PASS  1/1  dp: add returns the sum" in out  # what finished before keeps its verdict
    assert "Interrupted:" in out
    _assert_nothing_left(worker, scratch)


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["ctrl-c", "sigterm", "sighup"])
def test_grade_stopped_stops_every_grading_process_and_writes_nothing(tmp_path, signum, marker):
    gradebook = tmp_path / "gradebook.csv"
    out, err, worker, scratch = _stopped_mid_test(["grade"], ["--csv", str(gradebook)], tmp_path, marker, signum)
    assert "interrupted after 0 of 1 submission(s)" in err
    assert not gradebook.exists()  # no half gradebook that looks complete
    _assert_nothing_left(worker, scratch)


CRASHING_CONFTEST = '''
import pytest

@pytest.hookimpl(tryfirst=True)
def pytest_runtest_makereport(item, call):
    if call.when == "call" and item.name == "test_values":
        raise RuntimeError("a bug in the grader's own hook")
'''


@pytest.fixture(scope="module")
def crashing_suite(tmp_path_factory) -> Path:
    """The toy suite plus a conftest whose hook raises: pytest's INTERNALERROR in the middle of a run."""
    suite = tmp_path_factory.mktemp("crashing") / "tests"
    suite.mkdir()
    (suite / "test_dp.py").write_text((TOY_TESTS / "test_dp.py").read_text())
    (suite / "conftest.py").write_text(CRASHING_CONFTEST)
    return suite


def test_internal_error_is_a_grader_error_never_a_pass(tmp_path, crashing_suite):
    correct = tmp_path / "correct"
    correct.mkdir()
    (correct / "dp.py").write_text(CORRECT)
    results = tmp_path / "results.json"
    run = subprocess.run([sys.executable, "-m", "course_rl.cli", "grade", str(correct), "--tests", str(crashing_suite),
                          "--json", str(results)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 3, (run.stdout, run.stderr)
    assert "INTERNALERROR" in run.stderr and "a bug in the grader's own hook" in run.stderr
    data = json.loads(results.read_text())
    by_name = {t["name"]: t for t in data["tests"]}
    crashed = by_name["dp: values sums the rewards of each state"]
    assert crashed["status"] == "failed" and crashed["score"] == 0
    assert crashed["output"].startswith("grader error (not your fault)")
    later = [t for t in data["tests"] if t["name"] != "dp: add returns the sum" and t is not crashed]
    assert later and all(t["output"].startswith("grader error (not your fault)") for t in later)
    assert by_name["dp: add returns the sum"]["status"] == "passed"  # finished before the crash
    assert "a bug in the grader's own hook" in data["output"]  # the instructor sees the traceback

    check = subprocess.run([sys.executable, "-m", "course_rl.cli", "check", "--path", str(correct), "--tests",
                            str(crashing_suite)], capture_output=True, text=True, timeout=300)
    assert check.returncode == 2, (check.stdout, check.stderr)
    assert "INTERNALERROR" in check.stderr and "a bug in the grader's own hook" in check.stderr
    assert "PASS  2/2  dp: values" not in check.stdout


def test_a_time_out_says_where_the_students_code_was(tmp_path, marker):
    folder = _hanging_module(tmp_path / "sub", marker)
    run = subprocess.run([sys.executable, "-m", "course_rl.cli", "check", "--path", str(folder), "--tests",
                          str(TOY_TESTS), "--time-limit", "1"], capture_output=True, text=True, timeout=300)
    line_no = next(i for i, line in enumerate((folder / "dp.py").read_text().splitlines(), 1)
                   if line.strip() == "pass")
    assert run.returncode == 1, run.stderr
    # CPython attributes the loop to its 'while True:' line or to its body's 'pass', by version.
    assert any(f"it was stopped while running dp.py line {n}, in values" in run.stdout
               for n in (line_no - 1, line_no)), run.stdout


@pytest.mark.slow
def test_check_at_a_terminal_shows_the_running_test_while_it_runs(tmp_path, marker):
    """At a terminal (a pty here) verdicts come as tests finish and the running test ticks its seconds."""
    import pty

    folder = _hanging_module(tmp_path / "sub", marker)
    leader, follower = pty.openpty()
    process = subprocess.Popen([sys.executable, "-m", "course_rl.cli", "check", "--path", str(folder), "--tests",
                                str(TOY_TESTS), "--time-limit", "4"], stdin=follower, stdout=follower,
                               stderr=follower, close_fds=True)
    os.close(follower)
    from test_check_parts import read_terminal

    text = read_terminal(leader, 120)
    process.wait(timeout=60)
    assert "PASS  1/1  dp: add returns the sum" in text
    assert "....  dp: values sums the rewards of each state" in text
    assert "(running 2 s)" in text  # refreshed while the student's code hangs, not silence
    assert text.index("PASS  1/1  dp: add returns the sum") < text.index("(running 2 s)")


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["ctrl-c", "sigterm", "sighup"])
def test_check_in_two_sessions_stopped_mid_test_stops_both_and_leaves_nothing(tmp_path, signum, marker):
    """check --jobs 2 on two modules (the toy dp file and its copy as td's, tests/test_check_parts.py): both
    sessions hang in a student's loop; one signal to check ends both (the second runs in a process session of its
    own: check passes it on), both tests in progress "not finished", exit 130, no worker and no scratch left."""
    from test_check_parts import two_module_suite

    suite = two_module_suite(tmp_path / "tests", td_time_limit=120)
    folder = tmp_path / "sub"
    folder.mkdir()
    hang = (f"def values(mdp):\n    import os\n    with open({str(marker.parent)!r} + '/pid-' + str(os.getpid()), "
            "'w') as f:\n        f.write(str(os.getpid()))\n    while True:\n        pass\n\n\n"
            "def _values_unused(mdp):")
    source = CORRECT.replace("def values(mdp):", hang, 1)
    (folder / "dp.py").write_text(source)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    process = _start(["check", "--path", str(folder), "--tests", str(suite), "--time-limit", "120", "--jobs", "2"],
                     scratch)
    deadline = time.monotonic() + 120
    while len(list(marker.parent.glob("pid-*"))) < 2 and time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    workers = [int(path.read_text() or 0) for path in marker.parent.glob("pid-*")]
    assert len(workers) == 2, "the two sessions' hanging tests never both started"
    process.send_signal(signum)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, (out, err)
    assert out.count("not finished: grading stopped during this test") == 2, out
    assert "FAIL  0/2  dp: values" in out and "FAIL  0/2  td: values" in out and "Interrupted:" in out
    for worker in workers:
        _assert_nothing_left(worker, scratch)
