"""``course-rl grade SUBMISSION ... [--jobs N] [--out DIR] [--json FILE] [--csv FILE] [--seed N]``.

For instructors.  A submission is a folder, a .zip, or a .py/.ipynb file
holding any subset of the exercise modules (``course_rl.registry``)
(``autograder.submission.prepare_submission`` turns it into a folder of
modules).  Each submission is graded by its own process (one pytest session,
one worker per module); ``--jobs N`` runs N of them at once.

* ``--json FILE``  (one submission) Gradescope's results.json;
* ``--out DIR``    ``DIR/<name>.json`` (results.json schema) and ``DIR/<name>.txt``
                   (the feedback as text) per submission;
* ``--csv FILE``   a gradebook: a row per submission, a column per module, the total.

A chosen seed (``--seed K`` or $COURSE_RL_GRADING_SEED) is checked first
(``autograder.seed_check``): the reference and the correct variants are
graded at K, and K is refused in one line (exit 2, nothing graded) if any of
them loses a point; ``--force`` grades with K unchecked.  Where there are no
reference solutions (a Gradescope bundle) one line says the check cannot run
and grading goes on.

Progress goes to stderr, then a summary table (mean per module, how many
submissions timed out or crashed, and how many tests failed because of a
grader error: a grading test that broke by itself, e.g. missing data; those
score 0 and say "grader error (not your fault)").  A bad submission is a
graded result (exit 0, grader errors included: the summary names them); a
usage or configuration error exits 2; a crash of the grader itself (pytest
INTERNALERROR: its traceback is in the summary and in each affected
submission's results ``output``) exits 3; an interruption (Ctrl-C, SIGTERM,
SIGHUP) stops every grading process, writes nothing and exits 130.
"""

from __future__ import annotations

import argparse
import csv
import functools
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from autograder.harness import results
from autograder.harness.failures import printable
from autograder.harness.budget import DEFAULT_SUBMISSION_LIMIT
from autograder.harness.results import MODULES
from autograder.harness.run import signals_ignored, stop_signals_interrupt

#: What a submission given as a file may be (a folder may hold anything: the reader picks the exercise files).
SUBMISSION_SUFFIXES = (".py", ".ipynb", ".zip")

#: Seconds a grading process may run beyond the submission's budget (student seconds only) before it is
#: stopped: the grader's own time (pytest, oracle code, worker start-ups) on a loaded machine.
GRACE_SECONDS = 120.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("submissions", nargs="+", metavar="SUBMISSION",
                        help="folders, .zip files or .py/.ipynb files to grade")
    parser.add_argument("--jobs", "-j", type=int, default=1, metavar="N", help="submissions graded in parallel")
    parser.add_argument("--out", metavar="DIR", help="write <name>.json and <name>.txt per submission")
    parser.add_argument("--json", metavar="FILE", help="write the results.json of the (one) submission")
    parser.add_argument("--csv", metavar="FILE", help="write a gradebook CSV")
    parser.add_argument("--seed", type=int, default=None,
                        help="grading seed (default $COURSE_RL_GRADING_SEED or fixed); a chosen seed is checked "
                             "first: refused if a correct implementation loses a point at it (see --force)")
    parser.add_argument("--force", action="store_true",
                        help="grade with the chosen seed without checking it first")
    parser.add_argument("--tests", metavar="DIR", default=None,
                        help="folder of grading tests (default: autograder/tests)")
    parser.add_argument("--course", metavar="DIR", default=None,
                        help="the course repository whose grader and tests (hidden ones included) grade (default: "
                             "the current directory if it is one, or a parent, else the checkout course-rl runs "
                             "from; without one, the installed public tests, and a line says so)")
    parser.add_argument("--modules", metavar="M,M", default=None, help="grade only these modules")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S", help="default per-test limit (10 s)")
    parser.add_argument("--submission-time-limit", type=float, default=DEFAULT_SUBMISSION_LIMIT, metavar="S",
                        help=f"total budget per submission (default {DEFAULT_SUBMISSION_LIMIT:g} s)")
    parser.add_argument("--import-time-limit", type=float, default=None, metavar="S",
                        help="time to import one module (default 10 s)")
    parser.add_argument("--protect", action="append", default=[], metavar="PATH",
                        help="(root) also hide PATH from student code (see below)")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    parser.epilog = (
        "Isolation under root: student code runs as an unprivileged uid of its own. The grader's files "
        "(the autograder package with its hidden tests and data, solutions, and in a checkout the whole "
        "checkout except course_rl/ and venvs; the --tests folder, --protect paths, $COURSE_RL_PROTECT) are "
        "hidden from it in a private mount namespace per worker: nothing on disk changes. Where the kernel "
        "refuses mount namespaces (a container without CAP_SYS_ADMIN; or COURSE_RL_NO_MOUNT_NAMESPACE=1) "
        "the grader instead removes group/other permissions (chmod go-rwx, not undone afterwards) from "
        "the autograder package, solutions, the checkout's .git/, solutions/, tests/, benchmarks/, the "
        "--tests folder and the --protect/$COURSE_RL_PROTECT paths, and the summary says so. Every submission "
        "of the batch and the --out/--csv/--json paths are hidden the same way. With namespaces each worker "
        "also gets no network, a private /tmp, /var/tmp and /dev/shm, and a /proc showing only its own "
        "processes; without them it has none of these (see the README)."
    )


@dataclass
class Job:
    index: int
    source: Path
    name: str
    folder: Path
    notes: list = field(default_factory=list)
    missing_reasons: dict = field(default_factory=dict)
    process: subprocess.Popen | None = None  # set when the job starts
    started: float = 0.0
    results: dict = field(default_factory=dict)     # filled when the job ends
    gradescope: dict = field(default_factory=dict)  # filled from the results

    @property
    def prepared(self) -> Path:
        """The folder of the submission's modules as the grader reads them."""
        return self.folder / "modules"


def _usage(message: str) -> int:
    sys.stderr.write(f"course-rl grade: error: {message}\n")
    return 2


def _names(paths: list[Path]) -> list[str]:
    names: list[str] = []
    seen: dict[str, int] = {}
    for path in paths:
        base = path.name if path.is_dir() else path.stem
        base = "".join(c if c.isalnum() or c in "-_." else "_" for c in base) or "submission"
        count = seen.get(base, 0) + 1
        seen[base] = count
        names.append(base if count == 1 else f"{base}-{count}")
    return names


def run(args: argparse.Namespace) -> int:
    from autograder.harness.run import default_tests_dir

    if args.jobs < 1:
        return _usage("--jobs must be at least 1")
    if args.json and len(args.submissions) != 1:
        return _usage("--json takes one submission; use --out DIR for several")
    if args.submission_time_limit <= 0 or any(v is not None and v <= 0
                                              for v in (args.time_limit, args.import_time_limit)):
        return _usage("time limits must be positive")
    modules = None
    if args.modules:
        modules = [m for m in args.modules.split(",") if m]
        bad = [m for m in modules if m not in MODULES]
        if bad:
            return _usage(f"unknown module {bad[0]!r}; choose from {', '.join(MODULES)}")
    # The course repository's grader grades (its autograder/ and course_rl/ first on the grading processes'
    # path, as on Gradescope): its hidden tests and oracle regions, which an installed wheel does not have.
    from course_rl.impl import CourseRepositoryError, course_repository, find_course_repository

    try:
        course = course_repository(args.course) if args.course is not None else \
            (None if args.tests else find_course_repository())
    except CourseRepositoryError as error:
        return _usage(str(error))
    tests_dir = Path(args.tests) if args.tests else course / "autograder" / "tests" if course else default_tests_dir()
    if not tests_dir.is_dir():
        return _usage(f"tests folder {tests_dir} not found")
    # --tests inside some autograder package (a repository's, a bundle's): that package grades them.
    args.course_root = course or next((folder.parent for folder in tests_dir.resolve().parents
                                       if folder.name == "autograder" and (folder / "__init__.py").is_file()), None)
    from autograder.publish import PUBLIC_TESTS_NOTE

    if (tests_dir / Path(PUBLIC_TESTS_NOTE).name).is_file():
        sys.stderr.write("course-rl grade: note: grading with the public tests only (no course repository here: "
                         "run it inside yours or pass --course DIR)\n")
    sources = [Path(s) for s in args.submissions]
    for source in sources:
        if not os.path.lexists(source):
            return _usage(f"submission {source} does not exist")
        if source.is_file() and source.suffix.lower() not in SUBMISSION_SUFFIXES:
            # e.g. Gradescope's export: "grade export/*" takes its submission_metadata.yml too
            return _usage(f"{source} is not a submission: give folders, .zip files or .py/.ipynb files "
                          "(for Gradescope's export: its submission_*/ folders)")
    names = _names(sources)
    args.all_sources = [str(s) for s in sources]
    from autograder.seed_check import gate

    refused = gate("grade", args.seed, force=args.force, tests_dir=tests_dir, modules=modules,
                   project_root=course)
    if refused is not None:
        return refused

    started = time.monotonic()
    work = Path(tempfile.mkdtemp(prefix="course-rl-grade-"))
    try:
        jobs = [Job(i, s, n, work / f"s{i}") for i, (s, n) in enumerate(zip(sources, names))]
        for job in jobs:
            _prepare(job)
        with stop_signals_interrupt():
            _run_jobs(jobs, tests_dir, args, modules)
        config_errors = []
        for job in jobs:
            config_errors.extend(job.results.get("collection_errors", []))
            graded = {t["module"] for t in job.results.get("tests", [])}
            missing = [m for m in MODULES if m in job.missing_reasons and m in graded]
            if missing:
                job.notes.append("Missing or unusable (scored 0): " + ", ".join(f"{m}.py" for m in missing))
            job.gradescope = results.to_gradescope(job.results, notes=job.notes)
        _write_outputs(jobs, args)
        _summary(jobs, time.monotonic() - started, args.jobs, out=sys.stderr)
        if not (args.json or args.out or args.csv):
            for job in jobs:
                sys.stdout.write(f"{job.name}: {job.gradescope['score']:g}/{job.gradescope['max_score']:g}\n")
        if config_errors:
            sys.stderr.write(f"course-rl grade: grader configuration error: {config_errors[0]}\n")
            return 2
        if any(job.results.get("internal_errors") for job in jobs):
            sys.stderr.write("course-rl grade: the grader crashed (INTERNALERROR) on some submissions: "
                             "their unfinished tests are grader errors; fix the grader and regrade\n")
            return 3
        return 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _prepare(job: Job) -> None:
    job.folder.mkdir(parents=True)
    os.chmod(job.folder, 0o700)
    from autograder.submission import prepare_submission

    try:
        info = prepare_submission(job.source, job.prepared)
    except Exception as error:  # one submission must never sink the batch
        # (prepare_submission reports bad files itself; this is the last line of defence.)
        shutil.rmtree(job.prepared, ignore_errors=True)
        job.prepared.mkdir()
        unreadable = f"the submission could not be read by the grader ({type(error).__name__})"
        job.notes.append(f"Error: {unreadable}; tell your instructor if you think it is fine.")
        for module in MODULES:
            job.missing_reasons[module] = f"{unreadable}: its tests score 0"
        return
    summary = info.summary()
    if summary:
        job.notes.append(summary)
    unmatched = f" (not taken as exercise files: {info.unmatched_text()})" if info.unmatched else ""
    for module in info.missing:
        reason = info.module_errors.get(module)
        job.missing_reasons[module] = (
            f"{module}.py could not be used: {reason}; its tests score 0" if reason
            else f"the submission has no {module}.py{unmatched}: its tests score 0"
        )


def _command(job: Job, tests_dir: Path, args, modules) -> list[str]:
    context = job.folder / "context.json"
    # Hidden from every worker (sandbox.protected: each submission of the batch, the output files): in a
    # file of the 0700 job folder, not on a command line any process can read in /proc.
    protect = [str(Path(os.path.abspath(j))) for j in [*getattr(args, "all_sources", []), *_output_paths(args)]]
    context.write_text(json.dumps({"missing_reasons": job.missing_reasons, "protect": protect}))
    command = [sys.executable, "-m", "autograder.harness.run", "--tests", str(tests_dir),
               "--impl", str(job.prepared), "--results", str(job.folder / "results.json"),
               "--context", str(context), "--submission-time-limit", str(args.submission_time_limit)]
    if args.seed is not None:
        command += ["--seed", str(args.seed)]
    if args.time_limit is not None:
        command += ["--time-limit", str(args.time_limit)]
    if args.import_time_limit is not None:
        command += ["--import-time-limit", str(args.import_time_limit)]
    if modules:
        command += ["--modules", ",".join(modules)]
    for path in args.protect:
        command += ["--protect", str(path)]
    return command


def _output_paths(args) -> list[str]:
    """What grade writes for the instructor (--out folder, --csv, --json): no worker may read an earlier run's."""
    return [path for path in (args.out, args.csv, args.json) if path]


def _run_jobs(jobs: list[Job], tests_dir: Path, args, modules) -> None:
    pending = list(jobs)
    running: list[Job] = []
    done = 0
    progress = _Progress(len(jobs), enabled=not args.quiet)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    if getattr(args, "course_root", None) is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(args.course_root), *filter(None, [env.get("PYTHONPATH")])])
    limit = args.submission_time_limit + GRACE_SECONDS
    try:
        while pending or running:
            done = _step(pending, running, done, tests_dir, args, modules, env, limit, progress)
    except BaseException:  # Ctrl-C, SIGTERM, SIGHUP (see stop_signals_interrupt) or a bug: no orphan grading
        with signals_ignored():  # a second signal must not cut the clean-up short
            for job in running:
                if job.process is not None:  # every running job has been started
                    _stop(job.process)
        progress.finish()
        sys.stderr.write(f"course-rl grade: interrupted after {done} of {len(jobs)} submission(s); "
                         "no results written (grading processes stopped)\n")
        raise
    progress.finish()


def _step(pending, running, done, tests_dir, args, modules, env, limit, progress) -> int:
    """Start jobs up to --jobs, collect the finished or overdue ones; return the count done."""
    while pending and len(running) < args.jobs:
        job = pending.pop(0)
        with open(job.folder / "grader.log", "wb") as log:  # the child keeps its own copy
            job.process = subprocess.Popen(_command(job, tests_dir, args, modules), stdin=subprocess.DEVNULL,
                                           stdout=log, stderr=log, env=env, start_new_session=True)
        job.started = time.monotonic()
        running.append(job)
    time.sleep(0.02)
    for job in list(running):
        assert job.process is not None  # started above
        code = job.process.poll()
        overdue = time.monotonic() - job.started > limit
        if code is None and not overdue:
            continue
        if code is None:
            _stop(job.process)
        running.remove(job)
        job.results = _collect(job, overdue and code is None)
        done += 1
        # Counted as it will be a moment later: a pending submission takes the freed slot at once.
        progress.update(done, job.name, min(len(running) + len(pending), args.jobs))
    return done


def _stop(process: subprocess.Popen) -> None:
    """SIGTERM (the session ends cleanly: workers killed, results written), then SIGKILL."""
    try:
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    process.wait()


def _collect(job: Job, timed_out: bool) -> dict:
    final, data = results.read_record(job.folder / "results.json")
    if final is not None:
        return final
    tests = data.get("tests", []) if data is not None else []
    if timed_out:
        reason = "not run: grading of this submission did not finish in time and was stopped"
    else:
        status = job.process.returncode if job.process is not None else None
        reason = (f"not run: the grader stopped unexpectedly (exit status {status}); "
                  "tell your instructor")
    result = results.failed_grading(tests, reason, time.monotonic() - job.started)
    if isinstance(data, dict):
        result["collection_errors"] = data.get("collection_errors", [])
    if not tests:
        result["collection_errors"] = result.get("collection_errors") or [_log_tail(job)]
    return result


def _log_tail(job: Job) -> str:
    try:
        return (job.folder / "grader.log").read_text(errors="replace")[-1500:].strip() or "the grader wrote no results"
    except OSError:
        return "the grader wrote no results"


def _write_outputs(jobs: list[Job], args) -> None:
    if args.json:
        results.write_json_atomic(Path(args.json), jobs[0].gradescope)
    if args.out:
        out = Path(args.out)
        for job in jobs:
            results.write_json_atomic(out / f"{job.name}.json", job.gradescope)
            results.write_text_atomic(out / f"{job.name}.txt",
                                results.feedback_text(job.gradescope, title=f"Feedback for {job.name} ({job.source})"))
    if args.csv:
        results.write_text_atomic(Path(args.csv), gradebook_csv(jobs))


#: The gradebook's columns before the per-module points.
GRADEBOOK_ID_COLUMNS = ("student_id", "student_name", "submission", "path", "status")


def gradebook_csv(jobs: list[Job]) -> str:
    """The gradebook: a header row, then one row per submission (UTF-8, comma-separated, RFC 4180 quoting).

    Columns: ``student_id`` (the e-mail addresses, else ids, of the
    submitters the platform names beside the submission: a Gradescope
    export's ``submission_metadata.yml`` beside the ``submission_<id>``
    folders, or the ``submission_metadata.json`` Gradescope puts beside the
    one submission it grades; never a file inside it, which the student
    wrote; several joined by ';'; else the submission's name),
    ``student_name``, ``submission`` (the name used for --out files: unique,
    ``alice-2`` for the second ``alice``), ``path`` (the submission as given:
    which file or folder the row is), ``status`` (graded, import failed, not
    finished, grader error: the worst that happened), the points per module
    in the course's order, ``total`` and ``max_score``.  A plain table with
    one key column, as LMS grade imports take it (Moodle's CSV import and
    Blackboard's map a chosen column to the user: pick ``student_id``).
    A text cell that a spreadsheet would read as a formula (starting with
    ``=``, ``+``, ``-``, ``@``, a tab or a carriage return) is written with a
    leading ``'``, which spreadsheets show as text (``as_text_cell``).
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    modules = [m for m in MODULES if any(m in results.module_scores(j.results["tests"]) for j in jobs)]
    writer.writerow([*GRADEBOOK_ID_COLUMNS, *modules, "total", "max_score"])
    beside = _platform_metadata_folders(jobs)
    for job in jobs:
        scores = results.module_scores(job.results["tests"])
        student_id, student_name = _student_identity(job, beside)
        writer.writerow([*map(as_text_cell, (student_id, student_name, job.name, str(job.source),
                                             _status(job.results))),
                         *(f"{scores.get(m, (0.0, 0.0))[0]:g}" for m in modules),
                         f"{job.gradescope['score']:g}", f"{job.gradescope['max_score']:g}"])
    return buffer.getvalue()


def _status(results: dict) -> str:
    kinds = {t.get("kind") for t in results.get("tests", [])}
    if "grader_error" in kinds or results.get("collection_errors") or results.get("internal_errors"):
        return "grader error"
    if kinds & {"not_run", "not_finished"}:
        return "not finished"
    if "import" in kinds:
        return "import failed"
    return "graded"


#: First characters with which a spreadsheet (Excel, LibreOffice, Google Sheets) reads a cell as a formula.
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def as_text_cell(value: str) -> str:
    """``value`` for a CSV cell that spreadsheets show as text: a leading ``'`` before a formula's start
    (``=HYPERLINK(...)`` is shown, never evaluated; OWASP's advice on CSV injection)."""
    value = str(value)
    return "'" + value if value.startswith(FORMULA_STARTS) else value


def _platform_metadata_folders(jobs: list[Job]) -> set[Path]:
    """Folders whose submission_metadata.json is the platform's for a submission of this batch: the folder
    holding the submission, when it holds no other submission of the batch (Gradescope's
    /autograder/submission_metadata.json beside /autograder/submission/; a copy of that layout).  A folder
    shared by several submissions names none of them."""
    parents: dict[Path, int] = {}
    for job in jobs:
        parent = Path(os.path.abspath(job.source)).parent
        parents[parent] = parents.get(parent, 0) + 1
    return {parent for parent, count in parents.items() if count == 1}


def _student_identity(job: Job, beside: set[Path] | None = None) -> tuple[str, str]:
    """(id, name) from the platform's metadata beside the submission, else its name.

    Gradescope's export: ``submission_metadata.yml`` in the folder holding the
    ``submission_<id>`` folders names each one's submitters
    (``export_submitters``).  Gradescope's own layout when it grades:
    ``submission_metadata.json`` beside the one submission.  Only a file
    beside the submission counts: one inside it is the student's own (anyone
    can write one naming someone else).  ``beside``: the folders whose JSON
    metadata may be used (``_platform_metadata_folders``; default: this
    submission's folder).
    """
    parent = Path(os.path.abspath(job.source)).parent
    submitters = _export_metadata(parent).get(Path(os.path.abspath(job.source)).name)
    if submitters:
        ids = [s.get("email") or s.get("sid") or "" for s in submitters]
        if any(ids):
            return ";".join(i for i in ids if i), ";".join(s["name"] for s in submitters if s.get("name"))
    candidates = [parent / "submission_metadata.json"] if beside is None or parent in beside else []
    for candidate in candidates:
        try:
            if not candidate.is_file() or candidate.stat().st_size > 1 << 20:
                continue
            users = json.loads(candidate.read_text(encoding="utf-8")).get("users") or []
        except (OSError, ValueError, AttributeError, RecursionError):
            continue
        if not isinstance(users, list):
            continue
        ids = [str(u.get("email") or u.get("id") or "") for u in users if isinstance(u, dict)]
        names = [str(u.get("name") or "") for u in users if isinstance(u, dict)]
        if any(ids):
            return ";".join(i for i in ids if i), ";".join(n for n in names if n)
    return job.name, ""


@functools.lru_cache(maxsize=64)
def _export_metadata(folder: Path) -> dict[str, list[dict[str, str]]]:
    """``folder/submission_metadata.yml`` read by ``export_submitters`` ({} when absent or unreadable)."""
    path = folder / "submission_metadata.yml"
    try:
        if not path.is_file() or path.stat().st_size > 64 << 20:
            return {}
        return export_submitters(path.read_text(encoding="utf-8", errors="replace"))
    except OSError:
        return {}


def export_submitters(text: str) -> dict[str, list[dict[str, str]]]:
    """The submitters of each submission in a Gradescope export's ``submission_metadata.yml``.

    ``{"submission_1001": [{"name": "Ada Lovelace", "sid": "1001", "email": "ada@example.edu"}], ...}``.
    Gradescope writes the file with Ruby symbol keys::

        submission_1001:
          :submitters:
          - :name: Ada Lovelace
            :sid: '1001'
            :email: ada@example.edu
          :created_at: 2027-02-01 10:00:00.000000000 -08:00

    This reads that shape only (no YAML library: a top-level key per
    submission, its ``:submitters:`` list and their name, sid and email;
    plain, single- and double-quoted scalars); everything else (scores,
    results, nested data) is skipped.  A line it cannot read is skipped too:
    a submission without readable submitters keeps its folder name.
    """
    found: dict[str, list[dict[str, str]]] = {}
    current: list[dict[str, str]] | None = None
    child_indent: int | None = None  # the indentation of a submission's own keys (:submitters:, :created_at:)
    list_indent: int | None = None  # the :submitters: key's indentation while inside its list
    person: dict[str, str] | None = None
    for raw in text.splitlines():
        stripped = raw.strip()
        if not stripped or stripped.startswith("#") or stripped in ("---", "..."):
            continue
        indent = len(raw) - len(raw.lstrip(" "))
        if indent == 0:
            key = re.fullmatch(r"""(['"]?)([^'":\s][^'":]*)\1:""", stripped)
            current = found.setdefault(key.group(2), []) if key else None
            child_indent, list_indent, person = None, None, None
            continue
        if current is None:
            continue
        child_indent = indent if child_indent is None else child_indent
        if list_indent is not None and (indent < list_indent or (indent == list_indent
                                                                 and not stripped.startswith("- "))):
            list_indent, person = None, None  # the next key of this submission
        if list_indent is None:
            if indent == child_indent and re.fullmatch(r":?submitters:", stripped):
                list_indent = indent
            continue
        if stripped.startswith("- "):
            person = {}
            current.append(person)
            stripped = stripped[2:].strip()
        field = re.fullmatch(r":?(name|sid|email):\s*(.*)", stripped)
        if field and person is not None:
            person[field.group(1)] = _yaml_scalar(field.group(2))
    return {key: people for key, people in found.items() if people}


def _yaml_scalar(text: str) -> str:
    """A one-line YAML scalar: plain, 'single' ('' is a quote) or "double" (backslash escapes)."""
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] == "'":
        return text[1:-1].replace("''", "'")
    if len(text) >= 2 and text[0] == text[-1] == '"':
        escapes = {"n": "\n", "t": "\t", "0": "\0", '"': '"', "\\": "\\", "/": "/", " ": " ", "e": "\x1b"}

        def unescape(match: re.Match) -> str:
            code = match.group(1)
            if code[0] in "xuU":
                try:
                    return chr(int(code[1:], 16))
                except ValueError:
                    return match.group(0)
            return escapes.get(code, match.group(0))

        return re.sub(r'\\(x[0-9A-Fa-f]{2}|u[0-9A-Fa-f]{4}|U[0-9A-Fa-f]{8}|.)', unescape, text[1:-1])
    return text.split(" #", 1)[0].strip()


def _summary(jobs: list[Job], seconds: float, n_jobs: int, out) -> None:
    out.write(f"\n{len(jobs)} submission(s) graded in {seconds:.1f} s (--jobs {n_jobs})\n")
    per_module: dict[str, list] = {}
    for job in jobs:
        for module, (score, total) in results.module_scores(job.results["tests"]).items():
            per_module.setdefault(module, []).append((score, total))
    out.write(f"  {'module':<12}{'mean':>8}{'max':>8}{'full marks':>12}\n")
    for module, values in per_module.items():
        mean = sum(s for s, _ in values) / len(values)
        total = max(t for _, t in values)
        full = sum(1 for s, t in values if s == t)
        out.write(f"  {module:<12}{mean:>8.2f}{total:>8g}{full:>7}/{len(values)}\n")
    scores = [j.gradescope["score"] for j in jobs]
    out.write(f"  {'total':<12}{sum(scores) / len(scores):>8.2f}{max(j.gradescope['max_score'] for j in jobs):>8g}\n")
    labels = [("timeout", "a test timed out"), ("crash", "a test crashed"), ("import", "a module failed to import"),
              ("not_run", "tests not run"), ("not_finished", "a test not finished"),
              ("grader_error", "a grader error")]
    problems = 0
    for kind, text in labels:
        names = [job.name for job in jobs if any(t.get("kind") == kind for t in job.results["tests"])]
        if names:
            problems += 1
            shown = ", ".join(names[:8]) + (f", ... ({len(names) - 8} more)" if len(names) > 8 else "")
            out.write(f"  {text}: {len(names)} submission(s): {shown}\n")
    if not problems:
        out.write("  time-outs, crashes, import failures: none\n")
    broken = [(job, t) for job in jobs for t in job.results["tests"] if t.get("kind") == "grader_error"]
    if broken:
        count = len({job.name for job, _ in broken})
        job, test = broken[0]
        out.write(f"  GRADER ERRORS: {len(broken)} test(s) in {count} submission(s) failed because of the grader "
                  f"itself, not the students (scored 0; fix the grader and regrade). First: {job.name} / "
                  f"{test['name']}: {printable(test['output'][:300])}\n")
    else:
        out.write("  grader errors: none\n")
    crashed = [job for job in jobs if job.results.get("internal_errors")]
    for job in crashed:
        out.write(f"  GRADER CRASH (pytest INTERNALERROR) grading {job.name}:\n")
        for line in str(job.results["internal_errors"][-1]).rstrip().splitlines()[-40:]:
            out.write(f"    {printable(line)}\n")
    notes = {j.results.get("isolation") for j in jobs if j.results.get("isolation")}
    for note in notes:
        out.write(f"  ({note})\n")


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.enabled = enabled
        self.tty = sys.stderr.isatty()

    def update(self, done: int, name: str, running: int) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / self.total)
        bar = "#" * filled + "-" * (width - filled)
        text = f"[{bar}] {done}/{self.total} graded ({running} running) last: {name}"
        if self.tty:
            sys.stderr.write("\r" + text[:120].ljust(120))
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def finish(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")
