"""Ship the autograder to Gradescope: ``course-rl gradescope-bundle OUT.zip``.

Gradescope's autograder specification
(https://gradescope-autograders.readthedocs.io/en/latest/specs/) asks for a
zip with, at its root,

* ``setup.sh``        run once as root when the image is built (the zip is
                      unpacked in ``/autograder/source``): install dependencies;
* ``run_autograder``  run for every submission in ``/autograder``: read
                      ``/autograder/submission``, write
                      ``/autograder/results/results.json``.

The bundle holds the library (``course_rl/``), the whole autograder
(``autograder/``: engine, all tests including hidden ones, oracle, committed
data), a ``pyproject.toml`` that installs only the library, and the two
scripts.  It never holds ``solutions/`` (grading does not need them) nor
``exercises/``, ``tests/``, ``benchmarks/``.

``setup.sh`` installs course_rl and its dependencies into ``$ROOT/venv`` and
makes the grader's private files root-only; ``run_autograder`` calls
``python -m autograder.gradescope run-autograder``, the function
``run_autograder(root)`` below, which runs ``course-rl grade`` on the
submission and always leaves a valid results.json: if grading itself fails
(a bug, a time-out of the whole run), the student gets a results.json saying
so instead of Gradescope's opaque "autograder failed".  The root is
``$COURSE_RL_AUTOGRADER_ROOT`` (default ``/autograder``) so the scripts can be
run in a temporary folder by the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

#: The folder holding course_rl/ and autograder/ (a checkout).
PROJECT_ROOT = Path(__file__).resolve().parent.parent
TEMPLATES = Path(__file__).resolve().parent / "gradescope_files"

ROOT_VARIABLE = "COURSE_RL_AUTOGRADER_ROOT"
DEFAULT_ROOT = "/autograder"
#: Config written into the bundle (seed, time limit), read by run_autograder.
CONFIG_NAME = "autograder/gradescope_config.json"

#: What student code must not read, made root-only by setup.sh: the whole
#: autograder (tests, oracle, data, the config with the secret seed).  The
#: student's child process does not need it: it runs from a private copy of
#: the worker (``python -I``, see autograder/harness/worker.py) and imports
#: only course_rl, which setup.sh installs into the world-readable venv.
PRIVATE_PATHS = ("autograder",)

#: Directories and files never shipped.
_SKIP_PARTS = {"__pycache__", ".pytest_cache", ".hypothesis", ".ipynb_checkpoints", ".git"}
_SKIP_SUFFIXES = (".pyc", ".pyo")

#: A fixed timestamp makes the zip reproducible (same inputs, same bytes).
_ZIP_DATE = (2020, 1, 1, 0, 0, 0)

#: Leave Gradescope's default 10-minute limit some room to write our own result.
DEFAULT_TIME_LIMIT = 540.0


class BundleError(Exception):
    """The bundle cannot be built; the message says why in one line."""


# --------------------------------------------------------------------------- the command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", metavar="OUT.zip", help="where to write the autograder zip for Gradescope")
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        help="secret grading seed baked into the bundle (default: the grader's fixed default seed)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=DEFAULT_TIME_LIMIT,
        help=f"seconds before run_autograder stops grading and reports a time-out (default {DEFAULT_TIME_LIMIT:.0f}; "
        "keep it below the limit set on Gradescope)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="bake --seed in without checking it first (by default the reference and the correct variants are "
        "graded at it, and a seed at which one of them loses a point is refused; see autograder/seed_check.py)",
    )


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix.lower() != ".zip":
        return _usage_error(f"OUT.zip must end in .zip (got {args.out})")
    if not out.parent.is_dir():
        return _usage_error(f"folder {out.parent} does not exist")
    if out.is_dir():
        return _usage_error(f"{out} is a folder")
    if args.seed is not None and args.time_limit > 0:  # (a bad --time-limit is reported first, below)
        from autograder.seed_check import gate

        refused = gate("gradescope-bundle", args.seed, force=args.force)
        if refused is not None:
            return refused
    if args.time_limit <= 0:
        return _usage_error("--time-limit must be positive")
    try:
        names = build_bundle(out, seed=args.seed, time_limit=args.time_limit)
    except BundleError as error:
        return _usage_error(str(error))
    print(f"wrote {out} ({len(names)} files, {out.stat().st_size / 1024:.0f} kB): upload it as the Gradescope autograder")
    return 0


def _usage_error(message: str) -> int:
    sys.stderr.write(f"course-rl: error: {message}\n")
    return 2


# --------------------------------------------------------------------------- building the zip


def bundle_files(project_root: Path = PROJECT_ROOT) -> dict[str, Path]:
    """The files shipped: bundle name -> file on disk (library and autograder only)."""
    files: dict[str, Path] = {}
    for package in ("course_rl", "autograder"):
        folder = project_root / package
        if not (folder / "__init__.py").is_file():
            raise BundleError(f"{folder} is not a package folder; run this from a course-rl checkout")
        for path in sorted(folder.rglob("*")):
            relative = path.relative_to(project_root)
            if path.is_dir() or set(relative.parts) & _SKIP_PARTS or path.name.endswith(_SKIP_SUFFIXES):
                continue
            if relative.parts[:2] == ("autograder", "gradescope_files"):
                continue  # the templates become setup.sh and run_autograder at the root
            files[relative.as_posix()] = path
    tests = [name for name in files if name.startswith("autograder/tests/test_") and name.endswith(".py")]
    if not tests:
        raise BundleError("no grading tests in autograder/tests (expected autograder/tests/test_<module>.py)")
    for name in files:
        if name.split("/")[0] == "solutions":  # by construction; kept as a guard for future edits
            raise BundleError("refusing to ship solutions/")
    return files


def library_pyproject(project_root: Path = PROJECT_ROOT) -> str:
    """The checkout's pyproject.toml, changed to package only course_rl (not the autograder)."""
    text = (project_root / "pyproject.toml").read_text(encoding="utf-8")
    find = 'include = ["course_rl*", "exercises*", "solutions*", "autograder*"]'
    if find not in text:
        raise BundleError("pyproject.toml has an unexpected [tool.setuptools.packages.find]; update autograder/gradescope.py")
    return text.replace(find, 'include = ["course_rl*"]')


def build_bundle(out: Path, *, seed: int | None = None, time_limit: float = DEFAULT_TIME_LIMIT,
                 project_root: Path = PROJECT_ROOT) -> list[str]:
    """Write the Gradescope autograder zip to ``out``; return the names in it."""
    files = bundle_files(project_root)
    private = " ".join(PRIVATE_PATHS)
    setup = (TEMPLATES / "setup.sh").read_text(encoding="utf-8").replace("@PRIVATE_PATHS@", private)
    runner = (TEMPLATES / "run_autograder.sh").read_text(encoding="utf-8")
    config = json.dumps({"seed": seed, "time_limit": time_limit}, indent=2) + "\n"
    readme = project_root / "README.md"

    # Write to a temporary name first, so a failure never leaves half a zip.
    out = Path(out)
    temporary = out.with_name(out.name + ".partial")
    names: list[str] = []
    with zipfile.ZipFile(temporary, "w", compression=zipfile.ZIP_DEFLATED) as zf:

        def add(name: str, data: bytes, mode: int = 0o644) -> None:
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.external_attr = (0o100000 | mode) << 16  # a regular file with these permissions
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data)
            names.append(name)

        add("setup.sh", setup.encode(), 0o755)
        add("run_autograder", runner.encode(), 0o755)
        add("pyproject.toml", library_pyproject(project_root).encode())
        add("README.md", readme.read_bytes() if readme.is_file() else b"# course-rl autograder\n")
        add(CONFIG_NAME, config.encode())
        for name, path in files.items():
            if name == CONFIG_NAME:
                continue
            add(name, path.read_bytes())
    os.replace(temporary, out)
    return names


# --------------------------------------------------------------------------- running on Gradescope


def _fallback_results(message: str, seconds: float) -> dict:
    """A valid results.json for a run that could not grade (score 0, the reason in words)."""
    return {
        "score": 0.0,
        "max_score": 0.0,
        "execution_time": round(seconds, 3),
        "output": message,
        "tests": [],
    }


def _looks_like_results(data: object) -> str | None:
    """None if ``data`` has the shape Gradescope needs, else what is wrong (a light guard, not the test's validator)."""
    if not isinstance(data, dict):
        return "results is not a JSON object"
    if not isinstance(data.get("tests"), list):
        return "results has no list of tests"
    if not isinstance(data.get("score"), (int, float)) or isinstance(data.get("score"), bool):
        return "results has no numeric score"
    return None


#: ``course-rl grade``'s exit status when the grader crashed but still wrote valid results.
GRADER_CRASHED = 3


def run_autograder(root: Path, *, python: str = sys.executable) -> int:
    """Grade ``root/submission`` into ``root/results/results.json``; always write a valid file.

    Runs ``course-rl grade SUBMISSION --json FILE [--seed N]`` in a
    subprocess (so a crash of the grader is caught here), with the time limit
    from the bundle's config.  The grader's own log goes to stdout/stderr,
    which Gradescope shows to the instructor only.
    """
    started = time.monotonic()
    root = Path(root)
    submission = root / "submission"
    results_dir = root / "results"
    results_dir.mkdir(parents=True, exist_ok=True)
    results_path = results_dir / "results.json"
    source = root / "source"
    config_path = source / CONFIG_NAME
    config = {"seed": None, "time_limit": DEFAULT_TIME_LIMIT}
    if config_path.is_file():
        config.update(json.loads(config_path.read_text(encoding="utf-8")))

    def finish(results: dict) -> int:
        # Written by this (parent) process alone, atomically: whatever was at
        # results.json before (a student process cannot write there, but if
        # anything did) is replaced.
        handle, temporary = tempfile.mkstemp(dir=results_dir, prefix=".results-", suffix=".json")
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            json.dump(results, stream, indent=2)
        os.chmod(temporary, 0o644)
        os.replace(temporary, results_path)
        return 0

    if not submission.exists():
        return finish(_fallback_results(
            "No submission was found to grade (the submission folder is missing). Please resubmit.",
            time.monotonic() - started))

    with tempfile.TemporaryDirectory(prefix="course-rl-grade-") as scratch:
        graded = Path(scratch) / "results.json"
        command = [python, "-m", "course_rl.cli", "grade", str(submission), "--json", str(graded)]
        if config.get("seed") is not None:
            command += ["--seed", str(int(config["seed"]))]
        print("run_autograder:", " ".join(command), flush=True)
        # Its own session, so that on a time-out the grader *and* every child
        # it started are killed together.
        process = subprocess.Popen(command, cwd=source if source.is_dir() else None, start_new_session=True)
        try:
            process.wait(timeout=float(config["time_limit"]))
        except subprocess.TimeoutExpired:
            _kill_group(process)
            return finish(_fallback_results(
                f"Grading did not finish within {float(config['time_limit']):.0f} seconds and was stopped. "
                "Check your code for very slow loops or loops that never end, then resubmit.",
                time.monotonic() - started))
        problem = None
        results = None
        # 3: the grader crashed (INTERNALERROR) part-way but wrote valid results: its unfinished tests are
        # grader errors and the traceback is in the results' output (and in the log above).
        if process.returncode not in (0, GRADER_CRASHED):
            problem = f"the grader exited with status {process.returncode}"
        elif not graded.is_file():
            problem = "the grader wrote no results" if process.returncode == 0 else \
                f"the grader exited with status {process.returncode} and wrote no results"
        else:
            try:
                results = json.loads(graded.read_text(encoding="utf-8"))
            except (ValueError, UnicodeDecodeError) as error:
                problem = f"the grader wrote unreadable results ({error})"
            else:
                problem = _looks_like_results(results)
        if problem is not None:
            print(f"run_autograder: {problem}", file=sys.stderr, flush=True)
            return finish(_fallback_results(
                "The autograder failed on this submission before it could grade it "
                f"({problem}); this is not your fault. Your instructor can see the details in the autograder log.",
                time.monotonic() - started))
        return finish(results)


def _kill_group(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    process.wait()


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m autograder.gradescope")
    sub = parser.add_subparsers(dest="action", required=True)
    runner = sub.add_parser("run-autograder", help="grade ROOT/submission into ROOT/results/results.json")
    runner.add_argument("--root", default=os.environ.get(ROOT_VARIABLE, DEFAULT_ROOT))
    args = parser.parse_args(argv)
    return run_autograder(Path(args.root))


if __name__ == "__main__":
    raise SystemExit(_main())
