"""``course-rl check [MODULE ...] [--path DIR]``: run the tests against your exercises.

Prints, per test, PASS/FAIL, its points and, for a failure, the feedback;
then the points per module and the total.  Exit 0 when every test passes,
1 otherwise, 2 on a usage or configuration error or a grader crash, 130 when
interrupted (Ctrl-C, SIGTERM, SIGHUP: the test in progress is "not finished").  Your code runs in child
processes (one per module), exactly as when it is graded.

On a machine with two or more cores the modules are checked by two grading
sessions at once (``--jobs``, default 2): this process runs the first
modules in teaching order and a second grading process
(``python -m autograder.harness.run``) the rest (``split_modules``: the
shortest first part with at least half of the tests).  The verdicts still
come in teaching order: the second session's are shown as they come (its
``--grading-progress`` stream) once the first's are done.  Each test's
verdict does not depend on the split: every test runs in its own session as
it would alone (the same seed, the same limits, a worker per module).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import TextIO

from autograder.harness import results
from autograder.harness.results import MODULES, module_scores, points_text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("modules", nargs="*", metavar="MODULE",
                        help=f"modules to check (default: all): {', '.join(MODULES)}")
    parser.add_argument("--path", default="exercises", metavar="DIR",
                        help="folder holding your dp.py, mc.py, ... (default: exercises/)")
    parser.add_argument("--tests", default=None, metavar="DIR",
                        help="folder of grading tests (default: the autograder's tests)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the random test cases")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="default time limit per test in seconds (default 10)")
    parser.add_argument("-q", "--quiet", action="store_true", help="only failures and the totals")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="grading sessions run at once, each on a part of the modules (default: 2 where "
                             "there are 2 cores or more, else 1)")


def _error(message: str) -> int:
    sys.stderr.write(f"course-rl check: error: {message}\n")
    return 2


def run(args: argparse.Namespace) -> int:
    from course_rl.impl import ImplementationError, resolve_source

    unknown = [m for m in args.modules if m not in MODULES]
    if unknown:
        return _error(f"unknown module {unknown[0]!r}; choose from {', '.join(MODULES)}")
    try:
        impl_dir = resolve_source(args.path)
    except ImplementationError as error:
        return _error(str(error))
    from autograder.harness.run import default_tests_dir

    tests_dir = Path(args.tests) if args.tests else default_tests_dir()
    if not tests_dir.is_dir():
        return _error(f"tests folder {tests_dir} not found")
    if args.time_limit is not None and args.time_limit <= 0:
        return _error("--time-limit must be positive")
    if args.jobs is not None and args.jobs < 1:
        return _error("--jobs must be 1 or more")
    jobs = args.jobs if args.jobs is not None else min(2, _cores())
    parts = split_modules(_tested_modules(tests_dir, args.modules), _test_counts(tests_dir), jobs)
    live = LiveReport(impl_dir, sys.stdout) if sys.stdout.isatty() and not args.quiet else None
    try:
        data = _run_parts(tests_dir, impl_dir, parts, args, live)
    finally:
        if live is not None:
            live.close()
    return report(data, impl_dir, quiet=args.quiet, out=sys.stdout, already_shown=live.shown if live else ())


def _run_parts(tests_dir: Path, impl_dir: Path, parts: list[list[str]], args, live: LiveReport | None) -> dict:
    """Grade the parts at once (the first in this process, live); their merged results record.

    Ctrl-C, SIGTERM or SIGHUP at any moment ends every part as an
    interruption: each marks its test in progress "not finished" and writes
    what it has.
    """
    from autograder.harness.run import run_session, signals_ignored, stop_signals_interrupt

    others: list[SideSession] = []
    records: list[dict] = []
    started = time.monotonic()
    with stop_signals_interrupt():
        try:
            # The later parts start first, in grading processes of their own; this process grades the first.
            for part in parts[1:]:
                others.append(SideSession(tests_dir, impl_dir, part, seed=args.seed, time_limit=args.time_limit))
            records.append(run_session(tests_dir, impl_dir, modules=parts[0] if others else args.modules or None,
                                       seed=args.seed, time_limit=args.time_limit, plugins=[live] if live else ()))
            for other in others:
                records.append(other.stop() if records[0].get("interrupted") else other.finish(live))
        except KeyboardInterrupt:  # while a later part was starting or still running
            if not records:  # before this process's part began: nothing was graded (cli.main says so)
                raise
            with signals_ignored():  # a second signal must not cut the clean-up short
                records += [other.stop() for other in others[len(records) - 1:]]
            for record in records:
                record["interrupted"] = True
        finally:
            with signals_ignored():
                for other in others:
                    other.cleanup()
    merged = merge_records(records)
    if others:  # the parts ran at once: the time they took together
        merged["execution_time"] = time.monotonic() - started
    return merged


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def _tested_modules(tests_dir: Path, wanted: Sequence[str]) -> list[str]:
    """The modules (teaching order) that have a grading-test file in ``tests_dir``, of ``wanted`` if given."""
    from course_rl.registry import module_of_test_file

    owners = {module_of_test_file(path.name) for path in tests_dir.glob("test_*.py")}
    return [m for m in MODULES if m in owners and (not wanted or m in wanted)]


def _test_counts(tests_dir: Path) -> dict[str, int]:
    """Test functions per module in ``tests_dir`` (a parametrised one counted once): the split's weights."""
    from course_rl.registry import module_of_test_file

    counts: dict[str, int] = {}
    for path in sorted(tests_dir.glob("test_*.py")):
        module = module_of_test_file(path.name)
        if module is not None:
            try:
                text = path.read_text(encoding="utf-8", errors="replace")
            except OSError:
                continue
            counts[module] = counts.get(module, 0) + len(re.findall(r"^(?:    )?def test_", text, re.MULTILINE))
    return counts


def split_modules(modules: Sequence[str], weights: dict[str, int], parts: int) -> list[list[str]]:
    """``modules`` (in order) cut into at most ``parts`` consecutive runs of about equal weight.

    Each part but the last is the shortest run from where the previous one
    ended that reaches its share of the weight left (each module weighs at
    least 1), so the first part, which this process grades live, is the
    heavier one, unless that would leave a later part empty (one heavy module
    at the end is a part of its own).  One module, or ``parts`` 1: one part.
    """
    modules = list(modules)
    groups: list[list[str]] = []
    while modules:
        parts_left = parts - len(groups)
        take = len(modules)
        if parts_left > 1:
            share = sum(max(1, weights.get(m, 1)) for m in modules) / parts_left
            take, weight = 0, 0
            while take < len(modules) and weight < share:
                weight += max(1, weights.get(modules[take], 1))
                take += 1
            take = max(1, min(take, len(modules) - (parts_left - 1)))
        groups.append(modules[:take])
        modules = modules[take:]
    return groups or [[]]


class SideSession:
    """A grading session of some modules in a grading process of its own, beside this process's session.

    Started at once (``python -m autograder.harness.run``, in a new process
    session, its files in a private 0700 folder that the workers cannot see);
    ``finish`` shows its tests live as they end (at a terminal) and returns
    its results record; ``stop`` ends it as an interruption (SIGTERM: it
    marks its test in progress "not finished", kills its workers and writes
    its results) and returns what it wrote.
    """

    def __init__(self, tests_dir: Path, impl_dir: Path, modules: list[str], *, seed: int | None,
                 time_limit: float | None) -> None:
        import autograder

        self.modules = modules
        self.folder = Path(tempfile.mkdtemp(prefix="course-rl-check-"))
        self.results, self.progress = self.folder / "results.json", self.folder / "progress.jsonl"
        self.log = self.folder / "grader.log"
        command = [sys.executable, *(["-S"] if sys.flags.no_site else []), "-m", "autograder.harness.run",
                   "--tests", str(Path(tests_dir).resolve()), "--impl", str(Path(impl_dir).resolve()),
                   "--results", str(self.results),
                   "--progress", str(self.progress), "--modules", ",".join(modules), "--protect", str(self.folder)]
        if seed is not None:
            command += ["--seed", str(seed)]
        if time_limit is not None:
            command += ["--time-limit", str(time_limit)]
        # The same autograder and course_rl as this process, however they were found: ``-m`` puts the child's
        # working directory first on its path, so it runs in the folder holding them (from a handout folder, an
        # installed course-rl would otherwise import the handout's copies and collect the installed tests).
        env = dict(os.environ)
        package_root = str(Path(autograder.__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join([package_root, *filter(None, [env.get("PYTHONPATH")])])
        self.started = time.monotonic()
        with open(self.log, "wb") as log:
            self.process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
                                            cwd=package_root, start_new_session=True)
        self._read = 0

    def finish(self, live: LiveReport | None) -> dict:
        """Wait for it to end (showing its tests at a terminal as they come); its results record."""
        while True:
            ended = self.process.poll() is not None
            if live is not None:
                for event, record in self._new_events():
                    live.started(record) if event == "start" else live.finished(record)
            if ended:
                break
            time.sleep(0.05)
        return self._record()

    def stop(self) -> dict:
        """End it as an interruption (SIGTERM, then SIGKILL after 10 s); its results record."""
        if self.process.poll() is None:
            try:
                self.process.send_signal(signal.SIGTERM)
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.process.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
                self.process.wait()
        record = self._record()
        record["interrupted"] = True
        return record

    def cleanup(self) -> None:
        if self.process.poll() is None:
            self.stop()
        shutil.rmtree(self.folder, ignore_errors=True)

    def _new_events(self) -> list[tuple[str, dict]]:
        try:
            with open(self.progress, "rb") as handle:
                handle.seek(self._read)
                chunk = handle.read()
        except OSError:
            return []
        complete = chunk[:chunk.rfind(b"\n") + 1]  # a line still being written waits for the next look
        self._read += len(complete)
        events = []
        for line in complete.splitlines():
            try:
                ((event, record),) = json.loads(line).items()
            except (ValueError, AttributeError):
                continue
            if event in ("start", "done") and isinstance(record, dict):
                events.append((event, record))
        return events

    def _record(self) -> dict:
        """Its results file; if it ended without its final record, its unfinished tests as grader errors."""
        final, data = results.read_record(self.results)
        if final is not None:
            return final
        tests = data.get("tests", []) if data is not None else []
        reason = (f"grader error (not your fault): the grading process of {', '.join(self.modules)} stopped "
                  f"unexpectedly (exit status {self.process.returncode}); this test was not graded")
        result = results.failed_grading(tests, reason, time.monotonic() - self.started)
        for test in result["tests"]:
            if test["kind"] in ("not_run", "not_finished"):
                test.update(kind="grader_error", output=reason, score=0.0, status="failed")
        if not tests:
            try:
                said = self.log.read_text(errors="replace").strip()[-1500:]
            except OSError:
                said = ""
            result["collection_errors"] = [f"the grading process of {', '.join(self.modules)} wrote no results"
                                           + (f": {said}" if said else "")]
        return result


def merge_records(records: list[dict]) -> dict:
    """One results record of sessions that graded disjoint modules (the first is this process's)."""
    if len(records) == 1:
        return records[0]
    merged = dict(records[0])
    merged["tests"] = [test for record in records for test in record.get("tests", [])]
    for key in ("collection_errors", "internal_errors", "import_notes"):
        merged[key] = [item for record in records for item in record.get(key) or []]
    for key in ("timeouts", "crashes", "grader_errors"):
        merged[key] = sum(int(record.get(key) or 0) for record in records)
    merged["final"] = all(record.get("final", False) for record in records)
    merged["interrupted"] = any(record.get("interrupted", False) for record in records)
    merged["execution_time"] = max(float(record.get("execution_time") or 0.0) for record in records)  # (at once)
    merged["isolation"] = next((r["isolation"] for r in records if r.get("isolation")), "")
    return merged


class LiveReport:
    """At a terminal: each test's verdict as soon as it is known, and a status line for the running one.

    The status line ("  ....  mc: generate_episode ... (running 7 s)") is
    refreshed every second by a thread, so a hanging submission is visibly
    running, not silent.  ``shown`` lists the tests already printed, which
    ``report`` then leaves out (it prints the module totals and the summary).
    """

    def __init__(self, impl_dir: Path, out) -> None:
        out.flush()
        # A stream of its own on the terminal: pytest captures fd 1 while a test runs, and the status
        # line must get through then too.
        self.impl_dir, self.out = impl_dir, os.fdopen(os.dup(out.fileno()), "w", buffering=1)
        self.shown: list[str] = []
        self.module: str | None = None
        self.running: tuple[str, float] | None = None
        self.previous: dict | None = None
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.config = None
        self.ticker = threading.Thread(target=self._tick, daemon=True)
        self.ticker.start()

    # pytest hooks (this object is registered as a plugin of the session)
    def pytest_configure(self, config) -> None:
        self.config = config

    def pytest_runtest_logstart(self, nodeid, location) -> None:
        record = self._record(nodeid)
        if record is not None:
            self.started(record)

    def pytest_runtest_logfinish(self, nodeid, location) -> None:
        record = self._record(nodeid)
        if record is not None:
            self.finished(record)

    # a test of this session (the hooks above) or of a SideSession (its progress stream)
    def started(self, record: dict) -> None:
        with self.lock:
            if record["module"] != self.module:
                self.module = record["module"]
                self._clear()
                self.out.write(f"\n{self.module}  ({_display(self.impl_dir, self.module)})\n")
            self.running = (record["name"], time.monotonic())
            self._status()

    def finished(self, record: dict) -> None:
        with self.lock:
            self.running = None
            self._clear()
            self.out.write("".join(_test_lines(record, self.previous)))
            self.out.flush()
            self.shown.append(record["nodeid"])
            self.previous = record

    def close(self) -> None:
        self.stop.set()
        with self.lock:
            self.running = None
            self._clear()
            self.out.close()

    # drawing
    def _record(self, nodeid):
        from autograder.harness.plugin import session_of

        session = session_of(self.config) if self.config is not None else None
        return session.records.get(nodeid) if session is not None else None

    def _status(self) -> None:
        if self.running is None:
            return
        name, since = self.running
        text = f"  ....  {name}"[:70] + f"  (running {time.monotonic() - since:.0f} s)"
        self.out.write("\r\x1b[2K" + text)
        self.out.flush()

    def _clear(self) -> None:
        self.out.write("\r\x1b[2K")

    def _tick(self) -> None:
        while not self.stop.wait(1.0):
            with self.lock:
                self._status()


def _test_lines(test: dict, previous: dict | None = None) -> list[str]:
    """A test's verdict line and its feedback; feedback identical to the previous test's of the same
    module (an import failure fails every test of the module alike) is said once."""
    passed = test["status"] == "passed"
    points = f"{points_text(test['score'])}/{points_text(test['max_score'])}"
    lines = [f"  {'PASS' if passed else 'FAIL'}  {points}  {test['name']}\n"]
    if not passed and test.get("output"):
        if results.same_feedback(test, previous):
            lines.append("        (the same as above)\n")
        else:
            lines.extend(f"        {line}\n" for line in str(test["output"]).splitlines())
    return lines


def report(data: dict, impl_dir: Path, *, quiet: bool = False, out: TextIO = sys.stdout,
           already_shown: Collection[str] = ()) -> int:
    if data.get("collection_errors"):
        for error in data["collection_errors"]:
            sys.stderr.write(f"course-rl check: grader configuration error: {error}\n")
        return 2
    if not data.get("final", False):
        sys.stderr.write("course-rl check: error: the grading session stopped early (a grader error)\n")
        return 2
    tests = data.get("tests", [])
    if not tests:
        sys.stderr.write("course-rl check: error: no tests found for these modules\n")
        return 2
    write = out.write
    per_module = module_scores(tests)
    shown = set(already_shown)
    if shown:  # the verdicts were printed live: the points per module, together
        write("\n")
    for module in per_module:
        module_tests = [t for t in tests if t["module"] == module]
        if not shown:
            write(f"\n{module}  ({_display(impl_dir, module)})\n")
        previous = None
        for test in module_tests:
            if test["nodeid"] in shown or (test["status"] == "passed" and quiet):
                continue
            write("".join(_test_lines(test, previous)))
            previous = test
        score, total = per_module[module]
        write(f"  {module}: {points_text(score)}/{points_text(total)} points\n")
    for note in data.get("import_notes") or []:
        write(f"\nNote: {note}\n")
    score = sum(t["score"] for t in tests)
    total = sum(t["max_score"] for t in tests)
    passed = sum(t["status"] == "passed" for t in tests)
    write(f"\nTotal: {points_text(score)}/{points_text(total)} points; {passed} of {len(tests)} tests passed"
          f" ({data.get('execution_time', 0.0):.1f} s)\n")
    broken = sum(1 for t in tests if t.get("kind") == "grader_error")
    if broken:
        write(f"{broken} test(s) failed because of a grader error, not your code: tell your instructor\n")
    if data.get("isolation"):
        write(f"({data['isolation']})\n")
    for trace in data.get("internal_errors") or []:
        sys.stderr.write("course-rl check: grader error (pytest INTERNALERROR, not your code):\n"
                         + trace.rstrip() + "\n")
    if data.get("internal_errors"):
        return 2
    if data.get("interrupted"):
        unfinished = sum(1 for t in tests if t.get("kind") in ("not_finished", "not_run"))
        write(f"Interrupted: {unfinished} test(s) not finished or not run (scored 0); run check again to finish\n")
        return 130
    return 0 if passed == len(tests) else 1


def _display(impl_dir: Path, module: str) -> str:
    path = Path(impl_dir) / f"{module}.py"
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)
