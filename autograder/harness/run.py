"""One grading session: pytest on a tests folder against one implementation folder.

``run_session(...)`` runs in this process (``course-rl check``) and returns the
internal results record (see results.py) in memory; ``python -m
autograder.harness.run ...`` runs it as a separate process (``course-rl grade``
starts one per submission, so N of them grade in parallel on N cores), and the
record crosses that process boundary as the ``--results`` file (written once
before the tests run and again at the end, so a grading process killed
mid-way still leaves a valid record for ``grade``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from pathlib import Path

HARNESS_DIR = Path(__file__).resolve().parent
AUTOGRADER_DIR = HARNESS_DIR.parent


#: Signals that end a grading run the way Ctrl-C does (SIGHUP: the terminal closed).
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def _handling(numbers, handler):
    """While inside, ``handler`` handles the signals ``numbers`` (in the main thread only: elsewhere none can)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.signal(number, handler) for number in numbers}
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


def stop_signals_interrupt():
    """While inside, SIGTERM and SIGHUP raise KeyboardInterrupt, as Ctrl-C does.

    pytest turns a KeyboardInterrupt into an orderly end of the session (the
    plugin's ``pytest_sessionfinish`` kills the workers, removes the scratch
    and writes results with the unfinished tests marked "not finished"), and
    ``grade`` stops its grading processes the same way, so no exit path
    leaves a worker running or a ``course-rl-grading-*`` folder behind.
    Outside the main thread (where signals cannot be handled) it does nothing.
    """
    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"stopped by {signal.Signals(signum).name}")

    return _handling(STOP_SIGNALS, interrupt)


def signals_ignored():
    """While inside, Ctrl-C and the stop signals are ignored: a clean-up that a second signal must not cut short."""
    return _handling((signal.SIGINT, *STOP_SIGNALS), signal.SIG_IGN)


@contextlib.contextmanager
def no_plugin_autoload():
    """While inside, pytest loads no plugin through entry points: a grading session has the harness's only.

    An installed third-party plugin (hypothesis, anyio, pytest-randomly: any
    a course's or instructor's environment happens to hold) would otherwise
    load into every grading session: about 0.5 s of each ``check`` here, and
    one that reorders tests or reseeds generators could change a verdict.
    ``PYTEST_DISABLE_PLUGIN_AUTOLOAD`` works with every pytest the package
    accepts (the command-line flag is pytest 8.4+).
    """
    previous = os.environ.get("PYTEST_DISABLE_PLUGIN_AUTOLOAD")
    os.environ["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = "1"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("PYTEST_DISABLE_PLUGIN_AUTOLOAD", None)
        else:
            os.environ["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = previous


def default_tests_dir() -> Path:
    """The autograder's own tests: autograder/tests/."""
    return AUTOGRADER_DIR / "tests"


def pytest_arguments(tests_dir, impl_dir, results_path=None, *, modules=None, seed=None, time_limit=None,
                     submission_limit=None, import_limit=None, context_path=None, protect=(),
                     progress_path=None) -> list[str]:
    tests_dir = Path(tests_dir).resolve()
    args = [
        str(tests_dir),
        "-c", str(HARNESS_DIR / "pytest_grading.ini"),
        "--rootdir", str(tests_dir),
        "--confcutdir", str(tests_dir),  # autograder/conftest.py (for plain pytest runs) is not loaded twice
        "-p", "autograder.harness.plugin",
        "-p", "no:cacheprovider",
        "-p", "no:terminal",
        "--impl", str(impl_dir),
    ]
    if results_path is not None:
        args += ["--grading-results", str(results_path)]
    if modules:
        args += ["--grading-modules", ",".join(modules)]
    if seed is not None:
        args += ["--grading-seed", str(int(seed))]
    if time_limit is not None:
        args += ["--time-limit", str(float(time_limit))]
    if submission_limit is not None:
        args += ["--submission-time-limit", str(float(submission_limit))]
    if import_limit is not None:
        args += ["--import-time-limit", str(float(import_limit))]
    if context_path is not None:
        args += ["--grading-context", str(context_path)]
    if progress_path is not None:
        args += ["--grading-progress", str(progress_path)]
    for path in protect:
        args += ["--protect", str(path)]
    return args


def run_session(tests_dir, impl_dir, *, modules=None, seed=None, time_limit=None, submission_limit=None,
                import_limit=None, context=None, protect=(), plugins=()) -> dict:
    """Run the tests in this process; return the internal results record (with ``pytest_exit_code``).

    ``context``: as ``--grading-context``'s file holds it (missing_reasons, protect), handed over in memory.
    ``plugins``: extra pytest plugin objects (``check``'s live progress at a terminal).
    """
    import pytest

    from autograder.harness.plugin import GradingSession

    session = GradingSession(context=context)
    args = pytest_arguments(tests_dir, impl_dir, modules=modules, seed=seed, time_limit=time_limit,
                            submission_limit=submission_limit, import_limit=import_limit, protect=protect)
    with stop_signals_interrupt(), no_plugin_autoload():
        code = pytest.main(args, plugins=[session, *plugins])
    if session.results is None:
        return {"version": 1, "final": False, "tests": [], "execution_time": 0.0, "isolation": "",
                "collection_errors": [f"pytest stopped before collecting the tests (exit code {int(code)})"],
                "timeouts": 0, "crashes": 0, "seed": seed, "pytest_exit_code": int(code)}
    return {**session.results, "pytest_exit_code": int(code)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m autograder.harness.run")
    parser.add_argument("--tests", required=True)
    parser.add_argument("--impl", required=True)
    parser.add_argument("--results", required=True)
    parser.add_argument("--modules", default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--time-limit", type=float, default=None)
    parser.add_argument("--submission-time-limit", type=float, default=None)
    parser.add_argument("--import-time-limit", type=float, default=None)
    parser.add_argument("--context", default=None)
    parser.add_argument("--progress", default=None)
    parser.add_argument("--protect", action="append", default=[])
    args = parser.parse_args(argv)

    import pytest

    # SIGTERM is the orchestrator's time-out or interruption: end the session, kill the workers, write results.
    with stop_signals_interrupt(), no_plugin_autoload():
        code = pytest.main(pytest_arguments(
            args.tests, args.impl, args.results, modules=args.modules.split(",") if args.modules else None,
            seed=args.seed, time_limit=args.time_limit, submission_limit=args.submission_time_limit,
            import_limit=args.import_time_limit, context_path=args.context, protect=args.protect,
            progress_path=args.progress,
        ))
    if not Path(args.results).exists():
        return 3 if int(code) == 0 else int(code)
    # An INTERNALERROR (a grader bug) is never a clean exit, even though the results were written.
    return int(pytest.ExitCode.INTERNAL_ERROR) if int(code) == int(pytest.ExitCode.INTERNAL_ERROR) else 0


if __name__ == "__main__":
    sys.exit(main())
