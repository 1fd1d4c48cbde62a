"""``course-rl check [MODULE ...] [--path DIR]``: run the tests against your exercises.

Prints, per test, PASS/FAIL, its points and, for a failure, the feedback;
then the points per module and the total.  Exit 0 when every test passes,
1 otherwise, 2 on a usage or configuration error or a grader crash, 130 when
interrupted (Ctrl-C, SIGTERM, SIGHUP: the test in progress is "not finished").  Your code runs in child
processes (one per module), exactly as when it is graded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from autograder.harness.results import MODULES, module_scores

_fmt = "{:g}".format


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


def _error(args, message: str) -> int:
    parser = getattr(args, "_parser", None)
    sys.stderr.write(f"course-rl check: error: {message}\n")
    return 2


def run(args: argparse.Namespace) -> int:
    from course_rl.impl import ImplementationError, resolve_source

    unknown = [m for m in args.modules if m not in MODULES]
    if unknown:
        return _error(args, f"unknown module {unknown[0]!r}; choose from {', '.join(MODULES)}")
    try:
        impl_dir = resolve_source(args.path)
    except ImplementationError as error:
        return _error(args, str(error))
    from autograder.harness.run import default_tests_dir, run_session

    tests_dir = Path(args.tests) if args.tests else default_tests_dir()
    if not tests_dir.is_dir():
        return _error(args, f"tests folder {tests_dir} not found")
    if args.time_limit is not None and args.time_limit <= 0:
        return _error(args, "--time-limit must be positive")
    data = run_session(tests_dir, impl_dir, modules=args.modules or None, seed=args.seed,
                       time_limit=args.time_limit)
    return report(data, impl_dir, quiet=args.quiet, out=sys.stdout)


def report(data: dict, impl_dir: Path, *, quiet: bool = False, out=sys.stdout) -> int:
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
    for module in per_module:
        module_tests = [t for t in tests if t["module"] == module]
        write(f"\n{module}  ({_display(impl_dir, module)})\n")
        for test in module_tests:
            passed = test["status"] == "passed"
            if passed and quiet:
                continue
            mark = "PASS" if passed else "FAIL"
            write(f"  {mark}  {_fmt(test['score'])}/{_fmt(test['max_score'])}  {test['name']}\n")
            if not passed and test.get("output"):
                for line in str(test["output"]).splitlines():
                    write(f"        {line}\n")
        score, total = per_module[module]
        write(f"  {module}: {_fmt(score)}/{_fmt(total)} points\n")
    score = sum(t["score"] for t in tests)
    total = sum(t["max_score"] for t in tests)
    passed = sum(t["status"] == "passed" for t in tests)
    write(f"\nTotal: {_fmt(score)}/{_fmt(total)} points; {passed} of {len(tests)} tests passed"
          f" ({data.get('execution_time', 0.0):.1f} s)\n")
    broken = sum(1 for t in tests if t.get("kind") == "grader_error")
    if broken:
        write(f"{broken} test(s) failed because of a grader error, not your code: tell your instructor\n")
    if data.get("isolation"):
        write(f"({data['isolation']})\n")
    for trace in data.get("internal_errors") or []:
        sys.stderr.write("course-rl check: grader error (pytest INTERNALERROR, not your code):\n" + trace.rstrip() + "\n")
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
