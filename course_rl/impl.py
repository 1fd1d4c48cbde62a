"""Load an implementation of the exercise modules by path, as a plug-in.

Demos, notebooks and the grader never import ``solutions`` or ``exercises`` by
name: they are given a *source* and load ``<source>/<module>.py`` from it.

* ``"solutions"``  the reference solutions of the course repository (course authors);
* ``"exercises"``  the student stubs: the handout's or checkout's this course_rl
                    runs from, else the course repository's, else ``./exercises``;
* any directory     a student's folder holding some of ``dp.py``, ``mc.py``, ...

Each file is loaded under a private module name, so two implementations can
be loaded side by side and neither shadows an installed package.

Where the course lives is found here too (``course_repository``): an
installed course_rl (a wheel) holds no course content, so the commands that
need the instructor's files (build, handout, gradescope-bundle, grade,
notebooks --solutions) read them from a *course repository*: ``--course DIR``,
else the current directory or one of its parents, else the checkout this
course_rl runs from (an editable install).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from course_rl import registry as _registry

#: The exercise modules, in teaching order (re-exported from the registry, their one list).
MODULES = _registry.MODULES

#: The folder holding course_rl/: a checkout or a handout (an editable install, or run in place),
#: or site-packages (a wheel), which is neither: see ``local_project``.
PROJECT_ROOT = Path(__file__).resolve().parent.parent

#: The file ``course-rl handout`` writes at the root of a handout (autograder/handout.py).
HANDOUT_MARKER = ".course-rl-handout"

#: What a course repository holds, in the words of the one-line errors.
COURSE_REPOSITORY = "a course repository (a folder with solutions/ and autograder/tests/)"


class ImplementationError(Exception):
    """An implementation could not be found or loaded; the message says why in one line."""


class NotImplementedYet(ImplementationError):
    """Code that is not written yet: a stub called before the student wrote it, or a missing file or function.

    Demos show what is written and say in one line what is not yet (not an
    error); every other ``ImplementationError`` (a syntax error, an import
    that fails) is a failure of the code.
    """


class CourseRepositoryError(ImplementationError):
    """No course repository where one is needed; the message says so in one line."""


# --------------------------------------------------------------------------- where the course is


def course_exercises(course: str | Path | None = None) -> tuple[_registry.Exercise, ...]:
    """The exercise modules of the course repository ``course``: its own ``autograder/tests`` (``registry.discover``),
    not the running package's; the registry's (``registry.EXERCISES``) when ``course`` is None or has no grading
    tests."""
    if course is not None:
        tests = Path(course) / _registry.TESTS_FOLDER
        if tests.is_dir() and any(tests.glob("test_*.py")):
            return _registry.discover(tests)
    return _registry.EXERCISES


def course_repository_problem(folder: str | Path) -> str | None:
    """None if ``folder`` is a course repository, else what it lacks (a few words).

    A course repository is the instructor's source of the course: the
    reference solutions (``solutions/<module>.py``) and the grading tests
    (``autograder/tests/``), in the layout of this project's checkout.  A
    handout (no solutions) and an installed package (site-packages) are not.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return "is not a folder"
    solutions = folder / "solutions"
    if not solutions.is_dir():
        return "has no solutions/ folder"
    if not any(path.name != "__init__.py" for path in solutions.glob("*.py")):
        return "has no solution files (solutions/*.py)"
    if not (folder / "autograder" / "tests").is_dir():
        return "has no autograder/tests/ folder"
    return None


def is_course_repository(folder: str | Path) -> bool:
    return course_repository_problem(folder) is None


def local_project() -> Path | None:
    """The checkout or handout this course_rl runs from, or None (an installed wheel: site-packages)."""
    if is_course_repository(PROJECT_ROOT) or (PROJECT_ROOT / HANDOUT_MARKER).is_file():
        return PROJECT_ROOT
    return None


def find_course_repository(cwd: str | Path | None = None) -> Path | None:
    """The course repository in use, or None: the current directory or a parent, else this checkout."""
    here = Path.cwd() if cwd is None else Path(cwd)
    here = here.expanduser().resolve()
    for folder in (here, *here.parents):
        if is_course_repository(folder):
            return folder
    if is_course_repository(PROJECT_ROOT):  # course_rl runs from a checkout (an editable install)
        return PROJECT_ROOT
    return None


def course_repository(explicit: str | Path | None = None, *, cwd: str | Path | None = None) -> Path:
    """``explicit`` (``--course DIR``) if it is a course repository, else the one found; one-line errors.

    Raises ``CourseRepositoryError`` when ``explicit`` is not one ("--course
    /x has no solutions/ folder") or when none is found.
    """
    if explicit is not None:
        problem = course_repository_problem(Path(explicit).expanduser())
        if problem is not None:
            raise CourseRepositoryError(f"--course {explicit} {problem}: it must be {COURSE_REPOSITORY}")
        return Path(explicit).expanduser().resolve()
    found = find_course_repository(cwd)
    if found is None:
        raise CourseRepositoryError(
            f"this needs {COURSE_REPOSITORY}: run it inside one or pass --course DIR "
            "(an installed course-rl holds no solutions)")
    return found


# --------------------------------------------------------------------------- implementations


def resolve_source(source: str | Path | None) -> Path:
    """The folder named by ``source``: "solutions", "exercises", or a path.

    ``None`` means the default: the course repository's solutions when there
    is one (an instructor), else the student's exercises.  "solutions" is the
    course repository's (or ``./solutions``); "exercises" is the stubs of the
    handout or checkout course_rl runs from, else of the course repository,
    else ``./exercises``.
    """
    if source is None:
        course = find_course_repository()
        if course is not None:
            return (course / "solutions").resolve()
        source = "exercises"
    if str(source) in ("solutions", "exercises"):
        name = str(source)
        roots = [local_project(), find_course_repository()] if name == "exercises" else [find_course_repository()]
        candidates = [root / name for root in roots if root is not None] + [Path(name)]
        path = next((c for c in candidates if c.is_dir()), candidates[-1])
        if not path.is_dir():
            where = ", ".join(dict.fromkeys(str(c.resolve()) for c in candidates))
            raise ImplementationError(f"implementation folder {name} not found (looked for {where})")
    else:
        path = Path(source)
    path = path.expanduser().resolve()
    if not path.is_dir():
        raise ImplementationError(f"implementation folder {source} not found ({path} is not a directory)")
    return path


def load_module(source: str | Path | None, module: str) -> ModuleType:
    """Import ``<source>/<module>.py`` under a private name and return it."""
    if module not in MODULES:
        raise ImplementationError(f"unknown exercise module {module!r}; choose from {', '.join(MODULES)}")
    folder = resolve_source(source)
    path = folder / f"{module}.py"
    if not path.is_file():
        raise NotImplementedYet(f"{path} not found: the implementation has no {module}.py")
    unique = f"_course_rl_impl_{abs(hash(str(path)))}_{module}"
    spec = importlib.util.spec_from_file_location(unique, path)
    if spec is None or spec.loader is None:
        raise ImplementationError(f"cannot load {path}")
    loaded = importlib.util.module_from_spec(spec)
    sys.modules[unique] = loaded
    try:
        spec.loader.exec_module(loaded)
    except SyntaxError as error:
        del sys.modules[unique]
        raise ImplementationError(f"{path} has a syntax error at line {error.lineno}: {error.msg}") from None
    except Exception as error:  # a student's import-time failure, reported in one line
        del sys.modules[unique]
        raise ImplementationError(f"importing {path} failed: {type(error).__name__}: {error}") from None
    return loaded


def display_path(source: str | Path | None, module: str) -> str:
    """How to name the file in a message: ``exercises/dp.py`` or the student's path."""
    folder = resolve_source(source)
    try:
        return str((folder / f"{module}.py").relative_to(Path.cwd()))
    except ValueError:
        try:
            return str((folder / f"{module}.py").relative_to(PROJECT_ROOT))
        except ValueError:
            return str(folder / f"{module}.py")


def call(module: ModuleType, function: str, *args: Any, source_label: str | None = None, **kwargs: Any) -> Any:
    """Call ``module.function``; a stub's NotImplementedError becomes one clear line.

    Raises ``NotImplementedYet("policy_evaluation in exercises/dp.py is not
    implemented yet")`` so a demo can print it instead of a traceback.
    """
    label = source_label or getattr(module, "__file__", module.__name__)
    target = getattr(module, function, None)
    if target is None:
        raise NotImplementedYet(f"{label} has no function {function}")
    try:
        return target(*args, **kwargs)
    except NotImplementedError as error:
        # Name the stub that raised (it may be a helper the called function uses).
        frame = error.__traceback__
        assert frame is not None  # a caught exception has its traceback
        while frame.tb_next is not None:
            frame = frame.tb_next
        raised_in = frame.tb_frame.f_code.co_name
        if raised_in == "<module>" or not hasattr(module, raised_in):
            raised_in = function
        raise NotImplementedYet(f"{raised_in} in {label} is not implemented yet") from None
