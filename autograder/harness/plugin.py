"""The pytest plugin that grades: fixtures, markers, time limits, results.

Loaded explicitly by ``course-rl check``/``grade`` (``-p autograder.harness.plugin``)
and, for a plain ``pytest autograder/tests`` while writing tests, by
``autograder/conftest.py``.  Runs in the parent (the grading process): the
student's code runs only in the workers, which the session's ``WorkerPool``
starts; nothing of the student's is imported here.

This module holds the options, the markers and the fixtures (pytest finds
those by module attribute); the state of one grading session is a
``GradingSession`` object, registered in ``pytest_configure`` (as pytest's own
junitxml registers its ``LogXML``) and kept in ``config.stash``
(``session_of(config)``).  Its ``records`` are the results' test entries as
they fill in (``cli_check.LiveReport`` prints them live) and ``results`` the
whole record after the session, which ``run.run_session`` returns in memory.

Options (all optional):

``--impl DIR``                 the implementation folder (default: $COURSE_RL_IMPL, else the
                               course repository's solutions/, else exercises/: ``course_rl.impl.resolve_source``)
``--grading-seed N``           seed of the random cases (default $COURSE_RL_GRADING_SEED or 20240601)
``--time-limit S``             default per-test limit in seconds (marker ``time_limit`` overrides)
``--submission-time-limit S``  total budget of the submission
``--import-time-limit S``      time a worker may take to import the student's module (10 s)
``--grading-modules a,b``      grade only these modules' tests
``--grading-results FILE``     also write the results (internal JSON, see results.py) there: ``grade``'s
                               grading process hands them to its parent this way
``--grading-progress FILE``    append one JSON line per test as it starts ({"start": record}) and as it ends
                               ({"done": record}): ``check`` shows a session it runs beside its own live
``--grading-context FILE``     JSON {"missing_reasons": {module: text}, "protect": [path, ...]}
``--protect PATH``             (repeatable) also close PATH to the workers (root only; the tests
                               folder, pytest's rootdir, is always closed)

Markers: ``points(n)`` (default 1), ``visibility(v)`` with v one of ``VISIBILITIES``
("visible", the default, "hidden", "after_due_date", "after_published"; Gradescope's
values), ``time_limit(seconds)`` (default ``--time-limit``, 10 s), ``module("td")``
(default: from the file name ``test_<module>.py`` or ``test_<module>_<anything>.py``, else
the one module fixture the test uses, else "other"), ``false_failure(delta)`` (read by
``autograder.stats``).  A bad ``points``, ``visibility`` or ``time_limit`` value is a
configuration error (pytest's UsageError: exit 2) before anything is graded.

Fixtures: one per exercise module of the registry, named as the module (session-scoped
``ModuleProxy``), ``grading_seed`` and ``expected_data`` (see each).
"""

from __future__ import annotations


from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from autograder.harness import results as results_mod
from autograder.harness.budget import DEFAULT_IMPORT_LIMIT, DEFAULT_SUBMISSION_LIMIT, DEFAULT_TEST_LIMIT
from autograder.harness.failures import HarnessError, StudentFailure
from autograder.harness.pool import MODULES, WorkerPool
from autograder.harness.proxy import ModuleProxy
from autograder.harness.sandbox import Sandbox
from autograder.harness.sources import read_module_sources
from course_rl import registry

try:  # a builtin from Python 3.11; pytest depends on the backport before that
    _EXCEPTION_GROUPS: tuple[type[BaseException], ...] = (BaseExceptionGroup,)  # type: ignore[name-defined]
except NameError:  # Python 3.10
    from exceptiongroup import BaseExceptionGroup as _BackportGroup

    _EXCEPTION_GROUPS = (_BackportGroup,)

__all__ = [  # what autograder/conftest.py takes (hooks and fixtures, found by name)
    "pytest_addoption", "pytest_configure", "grading_seed", "expected_data",
    *MODULES,  # one fixture per exercise module, made at the end of this file
]

DEFAULT_SEED = 20240601
VISIBILITIES = results_mod.VISIBILITIES  # Gradescope's values, checked again in results.validate_gradescope
#: Output of a test that was set up but never reported its call (Ctrl-C, SIGTERM, a grader crash).
NOT_FINISHED = "not finished: grading stopped during this test (interrupted); it scores 0"


def pytest_addoption(parser):
    group = parser.getgroup("course-rl grading")
    group.addoption("--impl", default=None, help="folder holding the implementation's <module>.py files")
    group.addoption("--grading-seed", type=int, default=None, help="seed of the randomly generated cases")
    group.addoption("--time-limit", type=float, default=None, help="default per-test time limit (s)")
    group.addoption("--submission-time-limit", type=float, default=None, help="total time budget (s)")
    group.addoption("--import-time-limit", type=float, default=None, help="time to import a module (s)")
    group.addoption("--grading-modules", default=None, help="comma-separated modules to grade")
    group.addoption("--grading-results", default=None, help="write the results JSON here")
    group.addoption("--grading-progress", default=None, help="append a JSON line per test start and end here")
    group.addoption("--grading-context", default=None, help="JSON with missing_reasons and notes")
    group.addoption("--protect", action="append", default=[], help="also close this path to workers (root)")


def pytest_configure(config):
    config.addinivalue_line("markers", "points(n): points this test is worth (default 1)")
    config.addinivalue_line("markers", f"visibility(v): one of {', '.join(VISIBILITIES)} (default visible)")
    config.addinivalue_line("markers", "time_limit(seconds): per-test time limit for student calls")
    config.addinivalue_line("markers", "module(name): the exercise module this test grades")
    config.addinivalue_line("markers", "false_failure(delta): a statistical test's false-failure probability "
                                       "(autograder/stats.py)")
    # run_session passes its own (with its context); otherwise one per pytest run.
    if not any(isinstance(plugin, GradingSession) for plugin in config.pluginmanager.get_plugins()):
        config.pluginmanager.register(GradingSession(), "course-rl-grading-session")


_SESSION = pytest.StashKey["GradingSession"]()


def session_of(config) -> GradingSession | None:
    """The grading session of a pytest run (None before its ``pytest_configure``)."""
    return config.stash.get(_SESSION, None)


def _impl_dir(config) -> Path:
    value = config.getoption("--impl") or os.environ.get("COURSE_RL_IMPL")
    from course_rl.impl import resolve_source

    return resolve_source(value)


def _seed(config) -> int:
    value = config.getoption("--grading-seed")
    if value is None:
        env = os.environ.get("COURSE_RL_GRADING_SEED")
        if env:
            try:
                value = int(env)
            except ValueError:
                raise pytest.UsageError(f"COURSE_RL_GRADING_SEED must be an integer; got {env!r}") from None
    return DEFAULT_SEED if value is None else int(value)



class GradingSession:
    """One grading session's state and hooks: the records of its tests, its workers, its results.

    ``context`` (``run_session``'s, in memory; else the ``--grading-context``
    file): {"missing_reasons": {module: text}, "protect": [path, ...]}.
    """

    def __init__(self, context: dict | None = None) -> None:
        self._given_context = context
        self.config: pytest.Config | None = None
        self.records: dict[str, dict] = {}  # nodeid -> the results' entry of that test
        self.order: list[str] = []  # nodeids in running order
        self.collection_errors: list[str] = []
        self.internal_errors: list[str] = []
        self.interrupted = False
        self.started = time.monotonic()
        self.sandbox_note = ""
        self.timeouts = self.crashes = 0
        self._pool: WorkerPool | None = None
        self.results: dict | None = None  # the internal results record, once collection is done

    def pytest_configure(self, config) -> None:
        self.config = config
        self.started = time.monotonic()
        config.stash[_SESSION] = self

    def _context(self) -> dict:
        if self._given_context is not None:
            return self._given_context
        assert self.config is not None
        path = self.config.getoption("--grading-context")
        if not path:
            return {}
        with open(path) as handle:
            return json.load(handle)

    def pool(self) -> WorkerPool:
        """The session's workers (made on first use, with the sandbox and the student's helper files)."""
        if self._pool is None:
            config = self.config
            assert config is not None
            box = Sandbox()
            context = self._context()
            # (the context's "protect": grade's submissions and output files, kept off any command line)
            extra = [str(p) for p in context.get("protect", []) if isinstance(p, str)]
            box.protect(config.getoption("--protect") + [str(config.rootpath)] + extra)
            self.sandbox_note = box.describe()
            impl_dir = _impl_dir(config)
            # The student's own .py files the modules import: the submission reader's rule and limits, as
            # for grade (here, so that the engine never imports the submission reader).
            from autograder.submission import helper_sources

            helpers, helper_warnings = helper_sources(impl_dir, read_module_sources(impl_dir))
            self._pool = WorkerPool(
                impl_dir, helpers=helpers, helper_warnings=helper_warnings,
                test_limit=config.getoption("--time-limit") or DEFAULT_TEST_LIMIT,
                submission_limit=config.getoption("--submission-time-limit") or DEFAULT_SUBMISSION_LIMIT,
                import_limit=config.getoption("--import-time-limit") or DEFAULT_IMPORT_LIMIT,
                sandbox_box=box,
                missing_reasons=context.get("missing_reasons"),
            )
        return self._pool

    # ----------------------------------------------------------------------- collection
    def pytest_collection_modifyitems(self, session, config, items):
        wanted = config.getoption("--grading-modules")
        wanted = [m for m in wanted.split(",") if m] if wanted else None
        kept, dropped = [], []
        for item in items:
            module = module_of(item)
            if wanted is not None and module not in wanted:
                dropped.append(item)
            else:
                kept.append(item)
        if dropped:
            config.hook.pytest_deselected(items=dropped)
        # The course's order (the registry's), not the test files' alphabetical one.
        rank = {module: index for index, module in enumerate(MODULES)}
        items[:] = sorted(kept, key=lambda item: rank.get(module_of(item), len(rank)))
        for item in items:
            module = module_of(item)
            self.records[item.nodeid] = {
                "nodeid": item.nodeid, "module": module, "name": display_name(item, module),
                "max_score": _points(item), "score": 0.0, "status": "failed", "kind": "not_run",
                "output": "not run: grading stopped before this test", "visibility": _visibility(item),
                "seconds": 0.0,
            }
            self.order.append(item.nodeid)
            _time_limit(item)  # validate now: a bad marker is a configuration error, before any grading

    def pytest_collectreport(self, report):
        if report.failed:
            self.collection_errors.append(f"{report.nodeid or 'collection'}: {report.longreprtext.strip()[-2000:]}")

    def pytest_collection_finish(self, session):
        modules = []
        for nodeid in self.order:
            module = self.records[nodeid]["module"]
            if module in MODULES and module not in modules:
                modules.append(module)
        if self.order:
            try:
                self.pool().prestart(modules)
            except HarnessError as error:
                self.collection_errors.append(f"grader: {error}")
        for folder in sorted({str(item.path.parent) for item in session.items}):  # the grading tests' folders
            freeze_shared_arrays(Path(folder))
        self._write_results(final=False)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_fixture_setup(self, fixturedef, request):
        """A fixture value shared by several tests (module or session scope): its arrays are made read-only."""
        outcome = yield
        if fixturedef.scope != "function" and outcome.excinfo is None:
            import numpy as np

            _freeze(outcome.get_result(), np)

    # ----------------------------------------------------------------------- running
    @pytest.hookimpl(tryfirst=True)
    def pytest_runtest_setup(self, item):
        self.pool().start_test(_time_limit(item))

    @pytest.hookimpl(tryfirst=True)
    def pytest_runtest_makereport(self, item, call):
        """The report of a failed phase, with our feedback as its text.

        In a grading session (no terminal reporter: ``check``/``grade``) the
        report is built here without pytest's traceback rendering, which parses
        the source of every frame and cost ~0.5-1 s per failed test: most of a
        buggy submission's grading time.  Under a plain ``pytest autograder/tests``
        (a test author at a terminal) wrong answers and test errors keep pytest's
        full traceback.  Skips and passes take pytest's own path.
        """
        excinfo = call.excinfo
        if excinfo is None or not isinstance(excinfo, pytest.ExceptionInfo) \
                or isinstance(excinfo.value, (pytest.skip.Exception, *_EXCEPTION_GROUPS)):
            return None
        pool = self._pool
        kind, message = classify(excinfo, when=call.when, answers=pool.answers if pool is not None else 0)
        at_terminal = item.config.pluginmanager.get_plugin("terminalreporter") is not None
        if at_terminal and kind in ("failed", "test_error"):
            report = pytest.TestReport.from_item_and_call(item, call)
        else:
            sections = [(f"Captured {key} {when}", content) for when, key, content in item._report_sections]
            report = pytest.TestReport(item.nodeid, item.location, dict.fromkeys(item.keywords, 1), "failed",
                                       message, call.when, sections, call.duration, call.start, call.stop,
                                       user_properties=item.user_properties)
        report.course_rl = {"kind": kind, "message": message}  # type: ignore[attr-defined]  # read in logreport
        return report

    def pytest_runtest_logreport(self, report):
        """Keep each test's record in step with its phases: a test earns its points only when its call passed.

        Set-up marks the record "not finished" (0 points), so a run stopped
        mid-test (Ctrl-C, SIGTERM, a crash of the grader) never shows the test in
        progress as passed; the call's passing report gives the points; a
        failure in any phase takes them away.
        """
        record = self.records.get(report.nodeid)
        if record is None:
            return
        if report.when == "setup":
            record.update(seconds=0.0, status="failed", kind="not_finished", output=NOT_FINISHED, score=0.0)
        record["seconds"] += getattr(report, "duration", 0.0)
        if report.skipped and report.when in ("setup", "call"):
            reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
            record.update(status="failed", kind="skipped", score=0.0, output=f"not graded: skipped ({reason})")
        elif report.failed and record["kind"] in ("passed", "not_finished"):
            info = getattr(report, "course_rl", None)
            if info is None:
                info = {"kind": "test_error", "message": (report.longreprtext or "error")[-1500:]}
            if report.when == "teardown" and info["kind"] != "grader_error":
                info = {"kind": "test_error", "message": "error after the test: " + info["message"]}
            record.update(status="failed", kind=info["kind"],
                          output=results_mod.capped(info["message"], results_mod.MAX_TEST_OUTPUT), score=0.0)
        elif report.when == "call" and report.passed and record["kind"] == "not_finished":
            record.update(status="passed", kind="passed", output="", score=record["max_score"])

    def pytest_runtest_logstart(self, nodeid, location):
        self._progress("start", nodeid)

    def pytest_runtest_logfinish(self, nodeid, location):
        self._progress("done", nodeid)

    def _progress(self, event: str, nodeid: str) -> None:
        """One line of the ``--grading-progress`` stream (its reader may see the file grow line by line)."""
        record = self.records.get(nodeid)
        path = self.config.getoption("--grading-progress") if self.config is not None else None
        if record is None or not path:
            return
        with open(path, "a", encoding="utf-8") as handle:
            handle.write(json.dumps({event: record}, allow_nan=False, default=str) + "\n")

    def pytest_internalerror(self, excrepr, excinfo):
        """pytest's INTERNALERROR (a bug in this plugin or the grader): keep the traceback for the results."""
        self.internal_errors.append(str(excrepr)[-4000:])

    def pytest_keyboard_interrupt(self, excinfo):
        self.interrupted = True

    def pytest_sessionfinish(self, session, exitstatus):
        if int(exitstatus) == int(pytest.ExitCode.INTERRUPTED):
            self.interrupted = True
        if int(exitstatus) == int(pytest.ExitCode.INTERNAL_ERROR) and not self.internal_errors:
            self.internal_errors.append("pytest ended with INTERNALERROR (no traceback was reported)")
        # A second Ctrl-C must not cut the clean-up short: the workers die and the scratch goes, whatever comes.
        in_main_thread = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main_thread else None
        try:
            if self._pool is not None:
                self.timeouts, self.crashes = self._pool.timeouts, self._pool.crashes
                self._pool.cleanup()
            self._settle_unfinished()
            self._write_results(final=True)
        finally:
            if in_main_thread:
                signal.signal(signal.SIGINT, previous)

    def _settle_unfinished(self) -> None:
        """Tests that never finished: a grader error after an INTERNALERROR, else 'not finished'/'not run'.

        None of them is ever passed or counted as the student's failure.
        """
        internal = self.internal_errors
        if internal:
            last = internal[-1].strip().splitlines()[-1] if internal[-1].strip() else "INTERNALERROR"
            message = ("grader error (not your fault): the grader crashed (pytest INTERNALERROR: "
                       f"{last[:300]}); this test was not graded")
            for nodeid in self.order:
                record = self.records[nodeid]
                if record["kind"] in ("not_run", "not_finished"):
                    record.update(status="failed", kind="grader_error", score=0.0, output=message)
        elif self.interrupted:
            for nodeid in self.order:
                record = self.records[nodeid]
                if record["kind"] == "not_run":
                    record.update(output="not run: grading was interrupted before this test")

    def _write_results(self, final: bool) -> None:
        """The internal results record (results.py) as ``results``, and into ``--grading-results`` if given
        (also before the tests run, ``final`` false: a grading process killed mid-way leaves a valid record)."""
        config = self.config
        assert config is not None
        self.results = {
            "version": 1,
            "final": final,
            "tests": [self.records[n] for n in self.order],
            "collection_errors": self.collection_errors,
            "isolation": self.sandbox_note,
            "execution_time": time.monotonic() - self.started,
            "seed": _seed(config),
            "timeouts": self.timeouts,
            "crashes": self.crashes,
            "grader_errors": sum(1 for n in self.order if self.records[n]["kind"] == "grader_error"),
            "interrupted": self.interrupted,
            "internal_errors": self.internal_errors,
            # A converted notebook's cells that raised at import (the module still loaded): one line each.
            "import_notes": [line for module in MODULES
                             for line in (self._pool.cell_failures.get(module, []) if self._pool else [])],
        }
        path = config.getoption("--grading-results")
        if path:
            results_mod.write_json_atomic(Path(path), self.results)


# --------------------------------------------------------------------------- collection
# --------------------------------------------------------------------------- collection
def module_of(item) -> str:
    marker = item.get_closest_marker("module")
    if marker is not None and marker.args:
        return str(marker.args[0])
    owner = registry.module_of_test_file(item.path.name, MODULES)
    if owner is not None:
        return owner
    used = [m for m in MODULES if m in getattr(item, "fixturenames", ())]
    return used[0] if len(used) == 1 else "other"


def display_name(item, module: str) -> str:
    function = getattr(item, "function", None)
    doc = (getattr(function, "__doc__", None) or "").strip()
    title = doc.splitlines()[0].strip() if doc else item.originalname if hasattr(item, "originalname") else item.name
    callspec = getattr(item, "callspec", None)
    if callspec is not None:
        title += f" [{callspec.id}]"
    return f"{module}: {title}"


def _points(item) -> float:
    marker = item.get_closest_marker("points")
    if marker is None:
        return 1.0
    if len(marker.args) != 1 or isinstance(marker.args[0], bool) or not isinstance(marker.args[0], (int, float)) \
            or marker.args[0] < 0:
        raise pytest.UsageError(f"{item.nodeid}: @pytest.mark.points takes one non-negative number")
    return float(marker.args[0])


def _visibility(item) -> str:
    marker = item.get_closest_marker("visibility")
    if marker is None:
        return "visible"
    if len(marker.args) != 1 or marker.args[0] not in VISIBILITIES:
        raise pytest.UsageError(f"{item.nodeid}: @pytest.mark.visibility takes one of {', '.join(VISIBILITIES)}")
    return marker.args[0]


def _time_limit(item) -> float | None:
    marker = item.get_closest_marker("time_limit")
    if marker is None:
        return None
    if len(marker.args) != 1 or not isinstance(marker.args[0], (int, float)) or marker.args[0] <= 0:
        raise pytest.UsageError(f"{item.nodeid}: @pytest.mark.time_limit takes a positive number of seconds")
    return float(marker.args[0])



def freeze_shared_arrays(tests_dir: Path) -> int:
    """Make read-only every numpy array the grading tests share between tests: those held (directly or in
    lists, tuples, dicts and sets, a few levels deep) by the globals of modules loaded from ``tests_dir``
    (a folder of collected test files: the test files and their helpers, e.g. grading_cases.py; never the
    library's own modules).  Returns how many were frozen.

    A call's array arguments are copied back after the call only when they are writeable
    (``worker_process.WorkerProcess._fill_record``): a student's function that changes a shared constant in place would
    otherwise change it for every later test of every module (issue 29: an mc that rewrote a policy the
    td tests share).  Arrays a test makes for its call stay writeable and come back.
    Module- and session-scoped fixture values are frozen as they are made (``pytest_fixture_setup``).
    """
    import sys

    import numpy as np

    root = os.path.realpath(tests_dir) + os.sep
    count = 0
    for module in list(sys.modules.values()):
        filename = getattr(module, "__file__", None)
        if not filename or not os.path.realpath(filename).startswith(root):
            continue
        for value in list(vars(module).values()):
            count += _freeze(value, np)
    return count


def _freeze(value, np, depth: int = 0) -> int:
    if type(value) is np.ndarray:
        if value.flags.writeable:
            value.flags.writeable = False
            return 1
        return 0
    if depth >= 4 or not isinstance(value, (list, tuple, dict, set, frozenset)):
        return 0
    items = value.values() if isinstance(value, dict) else value
    return sum(_freeze(item, np, depth + 1) for item in list(items))



# --------------------------------------------------------------------------- feedback
#: Exceptions that come from the test's own machinery (a missing module, data file, name or
#: fixture), whatever the student returned: a broken grading test, not a wrong answer.
GRADER_EXCEPTIONS = (ImportError, OSError, NameError, SyntaxError, HarnessError)


def classify(excinfo, when: str = "call", answers: int = 1) -> tuple[str, str]:
    """(kind, feedback) for an exception that failed a test.

    * ``StudentFailure``: the student's code failed (its own kind and message);
    * an assertion (or ``pytest.fail``) in the test body: a wrong answer;
    * a grader error ("grader error (not your fault): ..."): a ``HarnessError``;
      anything raised while setting up or tearing down the test (fixtures);
      an exception of a kind that cannot come from a returned value
      (``GRADER_EXCEPTIONS``: ImportError, FileNotFoundError, NameError, ...);
      or any exception raised before the student's code returned anything in
      this test (``answers`` = the test's calls that returned a value), since
      then no answer of the student's can be its cause;
    * otherwise the test choked on the student's answer: "the test could not
      check your answer (...)" (e.g. a list where an array of a given shape
      was expected).
    """
    error = excinfo.value
    if isinstance(error, StudentFailure):
        return error.kind, str(error)
    if isinstance(error, HarnessError):
        return "grader_error", f"grader error (not your fault): {error}"
    if when != "call":
        return "grader_error", f"grader error (not your fault): the test's set-up failed: {_describe(excinfo)}"
    if isinstance(error, AssertionError):
        return "failed", assertion_feedback(error)
    if isinstance(error, pytest.fail.Exception):
        return "failed", str(error)
    if isinstance(error, GRADER_EXCEPTIONS) or answers == 0:
        return "grader_error", f"grader error (not your fault): the test itself failed: {_describe(excinfo)}"
    return "test_error", (
        f"the test could not check your answer ({type(error).__name__}: {str(error)[:500]}); "
        "is the returned value of the right type and shape?"
    )


def _describe(excinfo) -> str:
    """``Type: message (at file.py line N)``: the deepest frame of the grader's own code, for the instructor."""
    error = excinfo.value
    where = ""
    try:
        import traceback

        frames = [f for f in traceback.extract_tb(excinfo.tb)
                  if "site-packages" not in f.filename and "/_pytest/" not in f.filename
                  and "/pluggy/" not in f.filename and not f.filename.startswith("<")]
        if frames:
            where = f" (at {Path(frames[-1].filename).name} line {frames[-1].lineno})"
    except Exception:  # the location is a courtesy
        pass
    text = str(error)[:500] if not hasattr(error, "formatrepr") else str(error).strip().splitlines()[-1][:500]
    return f"{type(error).__name__}: {text}{where}"


def assertion_feedback(error: AssertionError) -> str:
    """The test author's message, without pytest's re-written 'assert ...' introspection."""
    text = str(error).strip()
    if not text:
        return "wrong answer (the check failed)"
    if text.startswith("assert "):
        return "wrong answer: " + text.splitlines()[0][:500]
    cut = text.find("\nassert ")
    return text[:cut].rstrip() if cut > 0 else text



# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def grading_seed(request) -> int:
    """The seed of every randomly generated case (--grading-seed / $COURSE_RL_GRADING_SEED)."""
    return _seed(request.config)


@pytest.fixture
def expected_data(request):
    """The expected data of the requesting visible test (see ``autograder.feedback.expected_for``).

    Built live by the test file's ``expected_<test name>()`` (its oracle
    region) where the file has it, else read from the committed
    ``autograder/data/expected.json`` (public copies: the oracle is cut out).
    """
    from autograder.feedback import expected_for

    return expected_for(request.module, request.function.__name__)


def _module_fixture(module: str):
    @pytest.fixture(scope="session", name=module)
    def fixture(request):
        session = session_of(request.config)
        assert session is not None  # registered in pytest_configure
        return ModuleProxy(session.pool(), module)

    fixture.__doc__ = f"The student's {module}.py, running in a worker process (see autograder.harness)."
    return fixture


# One module-level fixture per exercise module, named as the module (pytest finds fixtures by the
# plugin module's attributes): ``def test_x(dp): dp.policy_evaluation(...)``.
for _module in MODULES:
    globals()[_module] = _module_fixture(_module)
