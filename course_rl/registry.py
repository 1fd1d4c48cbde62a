"""The registry of exercise modules, discovered from their grading-test files.

An exercise module ``m`` exists when the grading-test folder of the installed
autograder holds ``test_m.py`` declaring, at top level, a literal

    EXERCISE = {"order": 30, "title": "Temporal-difference learning: TD(0)"}

``order``  an int, the teaching order (the order of every listing, report and
           gradebook column; by convention gaps of 10, so a module can go
           between two others); no two modules share one;
``title``  the notebook's heading when the solution's docstring has none.

The module's name is the file's stem after ``test_`` (a Python identifier: it
is also the grading fixture, ``solutions/m.py``, ``exercises/m.py`` and
``notebooks/m.ipynb``).  Further test files ``test_m_<anything>.py`` without
an EXERCISE belong to module ``m`` (the plugin maps them by name).  So adding
a module is adding its two files, ``solutions/m.py`` and
``autograder/tests/test_m.py`` (docs/ADDING_AN_EXERCISE.md); nothing else
names it, and nothing here lists the modules (tests/test_registry.py checks
that no source spells the list out).

The folder read is ``autograder/tests/`` beside ``course_rl/`` (a checkout, a
handout, a wheel), else the one of the importable ``autograder`` package (the
Gradescope bundle installs course_rl alone and runs the autograder from its
own folder).  A command told to serve another course (``--course DIR``,
``--tests DIR``) names that course's folder in ``$COURSE_RL_TESTS`` before
anything reads the registry (``course_rl.cli``), so it and the processes it
starts discover the course's modules, not the running package's.  Public
copies keep the EXERCISE line (only hidden tests and the oracle are cut), so
they discover the same modules.

The files are read as text, never imported; only the few lines up to the
EXERCISE statement are parsed (``ast``), so discovery costs well under a
millisecond per file, once per process, on first use of ``EXERCISES``,
``MODULES`` or ``TITLES``.  A malformed declaration is a ``RegistryError``
naming the file, in one line; ``course-rl`` prints it and exits 2.
"""

from __future__ import annotations

import ast
import keyword
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The keys of an EXERCISE declaration and their types.
FIELDS = {"order": int, "title": str}

#: How a declaration reads, for the messages.
DECLARATION = 'EXERCISE = {"order": <int>, "title": <str>}'

#: Where the grading tests live in a course repository, a handout or an installed package.
TESTS_FOLDER = Path("autograder") / "tests"

_HERE = Path(__file__).resolve().parent.parent  # the folder holding course_rl/ (course_rl.impl.PROJECT_ROOT)



def _candidates(name: str) -> re.Pattern[str]:
    """A candidate statement: ``NAME =`` (or ``NAME: dict =``) at column 0, not ``==``."""
    return re.compile(rf"^{re.escape(name)}[ \t]*(?::[^=\n]*)?=(?!=)", re.MULTILINE)


class RegistryError(ValueError):
    """The exercise modules cannot be discovered; the message names the file and says why, in one line."""


@dataclass(frozen=True)
class Exercise:
    """One exercise module, as its grading-test file declares it.

    ``name``   the module's file stem (``solutions/<name>.py``, the grading
               fixture ``<name>``, the notebook ``<name>.ipynb``); an identifier;
    ``title``  the notebook's heading when the solution's docstring has none;
    ``order``  its place in the teaching order (smaller first);
    ``source`` the grading-test file that declares it.
    """

    name: str
    title: str
    order: int
    source: Path


# --------------------------------------------------------------------------- reading one file


def _statement(source: str, start: int) -> ast.stmt | None:
    """The top-level statement starting at offset ``start`` (column 0), by parsing the file up to its end.

    The prefix of the file that ends with the statement parses only if the
    statement is at top level (inside a string, brackets or a continued line
    the prefix is cut mid-construct).  None if that cannot be told this way.
    """
    first = source.count("\n", 0, start)  # 0-based line of the statement
    lines = source.splitlines(keepends=True)
    # The statement's end: the first line after which its brackets are balanced and no backslash continues it.
    depth = 0
    for last in range(first, min(len(lines), first + 200)):
        line = lines[last]
        # Strings in a declaration are titles; brackets inside them are rare and only make this try again below.
        depth += sum(line.count(c) for c in "([{") - sum(line.count(c) for c in ")]}")
        if depth <= 0 and not line.rstrip("\r\n").endswith("\\"):
            break
    else:
        return None
    try:
        tree = ast.parse("".join(lines[: last + 1]))
    except SyntaxError:
        return None
    if tree.body and tree.body[-1].lineno == first + 1:
        return tree.body[-1]
    return None


def _declarations(body: list[ast.stmt], name: str = "EXERCISE") -> list[ast.Assign | ast.AnnAssign]:
    """The statements of ``body`` that assign ``name`` (alone or among other targets)."""
    found: list[ast.Assign | ast.AnnAssign] = []
    for statement in body:
        targets: list[ast.expr]
        if isinstance(statement, ast.Assign):
            targets = statement.targets
        elif isinstance(statement, ast.AnnAssign) and statement.value is not None:
            targets = [statement.target]
        else:
            continue
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            found.append(statement)
    return found


def declaration(source: str, filename: str = "<test>", name: str = "EXERCISE") -> ast.Assign | ast.AnnAssign | None:
    """The top-level ``EXERCISE = ...`` statement (or ``name = ...``) of a grading-test file's ``source``, or None.

    Cheap: a file with no ``EXERCISE =`` at the start of a line is not
    parsed at all, and one with a single such line is parsed only up to it.
    Anything unusual (two candidates, a candidate inside a string) falls back
    to parsing the whole file.  Raises ``RegistryError`` if the name is
    assigned twice at top level or the file needed to be parsed and does not.
    ``autograder.mistakes`` reads a module's ``MISTAKES`` the same way.
    """
    candidates = list(_candidates(name).finditer(source))
    if not candidates:
        return None
    if len(candidates) == 1:
        statement = _statement(source, candidates[0].start())
        found = _declarations([statement], name) if statement is not None else []
        if found:
            return found[0]
    try:
        tree = ast.parse(source, filename=filename)
    except SyntaxError as error:
        raise RegistryError(f"{filename}: cannot read its {name}: syntax error at line {error.lineno}: "
                            f"{error.msg}") from None
    found = _declarations(tree.body, name)
    if len(found) > 1:
        raise RegistryError(f"{filename}: {name} is assigned {len(found)} times (lines "
                            f"{', '.join(str(s.lineno) for s in found)}); declare it once"
                            + (f": {DECLARATION}" if name == "EXERCISE" else ""))
    return found[0] if found else None


def _fields(statement: ast.Assign | ast.AnnAssign, filename: str) -> dict[str, Any]:
    """The checked ``{"order": int, "title": str}`` of a declaration statement."""
    where = f"{filename} line {statement.lineno}"
    if isinstance(statement, ast.Assign) and (len(statement.targets) != 1 or isinstance(statement.value, ast.Tuple)):
        raise RegistryError(f"{where}: EXERCISE must be assigned alone: {DECLARATION}")
    value_node = statement.value
    assert value_node is not None  # _declarations keeps only assignments with a value
    if not isinstance(value_node, ast.Dict):
        raise RegistryError(f"{where}: EXERCISE must be a literal dict, {DECLARATION}")
    try:
        value = ast.literal_eval(value_node)
    except ValueError:
        raise RegistryError(f"{where}: EXERCISE must hold literals only (no names, calls or "
                            f"expressions): {DECLARATION}") from None
    keys = [k.value if isinstance(k, ast.Constant) else None for k in value_node.keys]
    repeated = sorted({str(k) for k in keys if keys.count(k) > 1})
    if repeated:
        raise RegistryError(f"{where}: EXERCISE repeats the key {repeated[0]!r}: {DECLARATION}")
    missing = [k for k in FIELDS if k not in value]
    extra = sorted(repr(k) for k in value if k not in FIELDS)
    if missing or extra:
        what = "; ".join(part for part in (f"missing {', '.join(map(repr, missing))}" if missing else "",
                                           f"unknown {', '.join(extra)}" if extra else "") if part)
        raise RegistryError(f"{where}: EXERCISE has the wrong keys ({what}): {DECLARATION}")
    for key, kind in FIELDS.items():
        if type(value[key]) is not kind:  # not isinstance: True is no order
            raise RegistryError(f"{where}: EXERCISE {key!r} must be a{'n' if kind is int else ''} "
                                f"{kind.__name__}, got {value[key]!r}: {DECLARATION}")
    title = value["title"]
    if not title.strip() or "\n" in title:
        raise RegistryError(f"{where}: EXERCISE 'title' must be one non-empty line, got {title!r}")
    return value


def read_exercise(path: Path) -> Exercise | None:
    """The exercise ``path`` (a ``test_<name>.py``) declares, or None if it has no EXERCISE."""
    try:
        source = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise RegistryError(f"{path}: cannot read it to find its EXERCISE: {error}") from None
    statement = declaration(source, str(path))
    if statement is None:
        return None
    fields = _fields(statement, str(path))
    name = path.stem[len("test_"):]
    if not name.isidentifier() or keyword.iskeyword(name):
        raise RegistryError(f"{path}: declares an EXERCISE but {name!r} is not a Python identifier; a module's "
                            "name is its grading-test file's stem after test_ (letters, digits, _)")
    return Exercise(name, fields["title"], fields["order"], path)


# --------------------------------------------------------------------------- a whole folder


def discover(folder: Path) -> tuple[Exercise, ...]:
    """The exercise modules declared by the ``test_*.py`` files of ``folder``, in teaching order.

    Raises ``RegistryError`` (one line, naming the file) for a malformed
    declaration, two modules with one order, a ``test_*.py`` file that is
    neither a module nor one of a module's further files (``test_m_*.py``),
    most often a new module's file that forgot its EXERCISE, or no module at all.
    """
    folder = Path(folder)
    try:
        files = sorted(folder.glob("test_*.py"))
    except OSError as error:
        raise RegistryError(f"{folder}: cannot list the grading tests to find the exercise modules: {error}") from None
    declared, others = [], []
    for path in files:
        exercise = read_exercise(path)
        if exercise is None:
            others.append(path)
        else:
            declared.append(exercise)
    by_order: dict[int, Exercise] = {}
    for exercise in declared:
        if exercise.order in by_order:
            raise RegistryError(f"{exercise.source}: EXERCISE order {exercise.order} is also the order of "
                                f"{by_order[exercise.order].source.name}; give each module its own")
        by_order[exercise.order] = exercise
    names = {exercise.name for exercise in declared}
    for path in others:
        if not any(path.stem.startswith(f"test_{name}_") for name in names):
            raise RegistryError(f"{path}: declares no {DECLARATION} at top level and is no module's further "
                                "test file (test_<module>_*.py); a new exercise module declares its EXERCISE there")
    if not declared:
        raise RegistryError(f"{folder}: no grading-test file declares an exercise module "
                            f"(test_<module>.py with {DECLARATION})")
    return tuple(sorted(declared, key=lambda e: e.order))


#: The environment variable naming the grading-test folder this process (and the processes it starts) discovers
#: the modules from: set by a command told to serve a course (``--course DIR``, ``--tests DIR``: course_rl.cli).
FOLDER_VARIABLE = "COURSE_RL_TESTS"


def tests_folder() -> Path:
    """The grading-test folder of the course this process serves: ``$COURSE_RL_TESTS`` when set, else the one of
    the installed autograder (see the module docstring)."""
    chosen = os.environ.get(FOLDER_VARIABLE)
    if chosen:
        if not Path(chosen).is_dir():
            raise RegistryError(f"${FOLDER_VARIABLE} names {chosen}, which is no folder of grading tests")
        return Path(chosen)
    beside = _HERE / TESTS_FOLDER
    if beside.is_dir():
        return beside
    import importlib.util  # only here: the Gradescope bundle's layout

    try:
        spec = importlib.util.find_spec("autograder")  # finds it without importing it
    except (ImportError, ValueError):
        spec = None
    for location in (spec.submodule_search_locations or []) if spec is not None else []:
        folder = Path(location) / "tests"
        if folder.is_dir():
            return folder
    raise RegistryError(f"no grading tests to discover the exercise modules from: neither {beside} nor an "
                        "importable autograder package with a tests/ folder")


# --------------------------------------------------------------------------- the registry (lazy)

#: The exercise modules, in teaching order.
EXERCISES: tuple[Exercise, ...]
#: The modules' names, in teaching order.
MODULES: tuple[str, ...]
#: Each module's notebook title.
TITLES: dict[str, str]


def __getattr__(name: str) -> Any:
    """``EXERCISES``, ``MODULES`` and ``TITLES``, discovered on first use (``import course_rl.registry`` is free)."""
    if name not in ("EXERCISES", "MODULES", "TITLES"):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if name in globals():
        return globals()[name]
    exercises = discover(tests_folder())
    values = {"EXERCISES": exercises, "MODULES": tuple(e.name for e in exercises),
              "TITLES": {e.name: e.title for e in exercises}}
    globals().update(values)  # later look-ups find them without coming here again
    return values[name]


def alternation(modules: tuple[str, ...] | None = None) -> str:
    """A regular-expression group body matching exactly one module name: ``dp|mc|...`` (escaped).

    ``modules`` defaults to ``MODULES``.  Longest names first, so that no name
    is cut short by another that is its prefix.
    """
    names = __getattr__("MODULES") if modules is None else modules  # a global look-up here would skip __getattr__
    return "|".join(re.escape(m) for m in sorted(names, key=len, reverse=True))


def module_of_test_file(filename: str, modules: tuple[str, ...] | None = None) -> str | None:
    """The exercise module a grading-test file belongs to: ``test_<m>.py`` or ``test_<m>_*.py``, else None.

    The longest matching name wins (``test_q_learning.py`` is q_learning's
    even if a module ``q`` exists).
    """
    match = re.match(rf"^test_({alternation(modules)})(?:_.*)?\.py$", Path(filename).name)
    return match.group(1) if match else None
