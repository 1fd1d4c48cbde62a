"""What a public copy of the course holds: one set of rules for the wheel, the sdist and the handout.

A course repository (the instructor's checkout) holds three kinds of files:

* **public**: the library (``course_rl/``), the grading engine
  (``autograder/harness/``), the feedback and known-mistakes code, the public
  (visible) grading tests and the committed data they read.  In the wheel and
  sdist (``python -m build``: what ``pip install course-rl`` gives anyone, a
  student included) and in the student handout (``course-rl handout``).
* **instructor tools** (``INSTRUCTOR_TOOLS``): ``grade``, the handout and
  Gradescope bundle builders, the expected data's generator (``build``).  Not
  secret: they are in the wheel, which is also what an instructor installs to
  build from the repository; the handout leaves them out (a student has no use
  for them).
* **secret** (``SECRET``, and every grading test marked ``hidden``,
  ``after_due_date`` or ``after_published``): the reference solutions and the
  oracle (the grading tests' oracle regions).  Never in the wheel, the sdist
  or the handout; they stay in the course repository, which the instructor's
  commands read (``--course DIR``), and go only into the Gradescope bundle,
  where the grader runs them root-only.

A test file is made public by cutting out its hidden tests and its oracle
(``public_test_source``): the code between ``### BEGIN ORACLE`` and
``### END ORACLE`` lines (the right answers, the known mistakes' answers and
the builders of the visible tests' expected data, which the public copy reads
from ``autograder/data/expected.json`` instead).  A public copy that would
still use a name defined only in a cut part is refused; a test file with no
public test left is left out.

This module imports nothing but the standard library and nothing of the
project: ``setup.py`` loads it by path when it builds the wheel and the sdist,
where numpy and course_rl are not installed.
"""

from __future__ import annotations

import ast
import builtins
import symtable
from collections.abc import Iterator
from pathlib import Path

#: Visibility values that keep a test out of every public copy.
HIDDEN_VISIBILITIES = frozenset({"hidden", "after_published", "after_due_date"})

#: Paths (relative to the course repository, POSIX) never in a public copy; a folder covers what it holds.
SECRET = (
    "solutions",
    "autograder/tests/shared_oracle.py",  # oracle helpers several grading files import inside their ORACLE regions
    "autograder/data/expected_sources.json",  # what the oracle computed the expected data from: no oracle, no use
)

#: In the wheel (instructors install it) but not in the student handout.
INSTRUCTOR_TOOLS = (
    "autograder/expected_data.py",
    "autograder/gradescope.py",
    "autograder/gradescope_files",
    "autograder/handout.py",
    "autograder/cli_grade.py",
)

#: Written into a public copy's tests folder: says that the hidden tests are not there.
PUBLIC_TESTS_NOTE = "autograder/tests/PUBLIC_TESTS_ONLY.txt"
PUBLIC_TESTS_NOTE_TEXT = """\
This folder holds the public (visible) grading tests only: every test marked
hidden, after_due_date or after_published was cut out when this copy was made
(autograder/publish.py), and the oracle is not here.

`course-rl check` runs these tests.  To grade with all the tests, run
`course-rl grade` in the course repository, or pass it: `--course DIR`.
"""


#: Parts of a path that are never a package's file (caches, checkpoints, version control), and file endings.
SKIPPED_PARTS = frozenset({"__pycache__", ".pytest_cache", ".hypothesis", ".ipynb_checkpoints", ".git"})
SKIPPED_SUFFIXES = (".pyc", ".pyo")


def package_files(project_root: Path, package: str) -> Iterator[tuple[str, Path]]:
    """Every file of the package folder ``project_root/package``, sorted: (``"package/..."`` POSIX, path).

    The one walk the student handout and the Gradescope bundle both make
    (each then applies its own rules: ``public_copy`` for the handout, the
    whole autograder for the bundle); caches and compiled files are no files.
    """
    folder = Path(project_root) / package
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(project_root)
        if path.is_dir() or set(relative.parts) & SKIPPED_PARTS or path.name.endswith(SKIPPED_SUFFIXES):
            continue
        yield relative.as_posix(), path


class PublicationError(Exception):
    """A file cannot be made public (e.g. a test file that does not parse); the message says why in one line."""


def is_within(relative: str, prefixes) -> bool:
    """Whether ``relative`` (POSIX) is one of ``prefixes`` or lies inside one of them."""
    return any(relative == p or relative.startswith(p + "/") for p in prefixes)


def is_secret(relative: str) -> bool:
    return is_within(relative, SECRET)


def is_grading_test(relative: str) -> bool:
    """``autograder/tests/**/test_*.py``: a file whose hidden tests are cut out."""
    parts = relative.split("/")
    return parts[:2] == ["autograder", "tests"] and parts[-1].startswith("test_") and parts[-1].endswith(".py")


def public_copy(relative: str, data: bytes) -> bytes | None:
    """What a public copy holds at ``relative``: ``data``, a test file's public part, or None (left out)."""
    if is_secret(relative):
        return None
    if is_grading_test(relative):
        public = public_test_source(data.decode("utf-8"), relative)
        return None if public is None else public.encode("utf-8")
    return data


# --------------------------------------------------------------------------- cutting hidden tests


def _visibility_of(decorators: list[ast.expr]) -> str | None:
    """The value of a ``pytest.mark.visibility("...")`` decorator, if any."""
    for decorator in decorators:
        if (
            isinstance(decorator, ast.Call)
            and isinstance(decorator.func, ast.Attribute)
            and decorator.func.attr == "visibility"
            and decorator.args
            and isinstance(decorator.args[0], ast.Constant)
        ):
            return str(decorator.args[0].value)
    return None


def _module_visibility(tree: ast.Module) -> str | None:
    """``pytestmark = pytest.mark.visibility("hidden")`` (or a list holding it) at module level."""
    for statement in tree.body:
        if isinstance(statement, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "pytestmark" for t in statement.targets
        ):
            value = statement.value
            marks = value.elts if isinstance(value, (ast.List, ast.Tuple)) else [value]
            found = _visibility_of(marks)
            if found is not None:
                return found
    return None


def _parse(source: str, filename: str) -> ast.Module:
    try:
        return ast.parse(source, filename=filename)
    except SyntaxError as error:
        raise PublicationError(f"{filename} has a syntax error at line {error.lineno}: {error.msg}") from None


def hidden_test_names(source: str, filename: str = "<test>") -> list[str]:
    """The top-level tests (functions, classes) of a test file that no public copy may hold."""
    tree = _parse(source, filename)
    everything = _module_visibility(tree) in HIDDEN_VISIBILITIES
    return [
        statement.name
        for statement in tree.body
        if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
        and (everything or _visibility_of(statement.decorator_list) in HIDDEN_VISIBILITIES)
    ]


#: The lines that open and close a test file's oracle region (at the start of a line, nothing after them).
ORACLE_BEGIN = "### BEGIN ORACLE"
ORACLE_END = "### END ORACLE"

#: What a public copy holds where the oracle region was.
ORACLE_CUT_NOTE = "# (The oracle is not in this public copy: the visible tests read autograder/data/expected.json.)\n"


def oracle_regions(source: str, filename: str = "<test>") -> list[tuple[int, int]]:
    """(first, last) line numbers (1-based, markers included) of each oracle region of a test file.

    A region opens with a line ``### BEGIN ORACLE`` and closes with the next
    ``### END ORACLE``, both at the start of the line (module level).  An
    unclosed, unopened or nested region, or an indented marker, is a
    PublicationError naming the line.
    """
    regions: list[tuple[int, int]] = []
    start: int | None = None
    for number, line in enumerate(source.splitlines(), 1):
        stripped = line.strip()
        if stripped not in (ORACLE_BEGIN, ORACLE_END):
            continue
        if line.rstrip() != stripped:
            raise PublicationError(f"{filename} line {number}: {stripped!r} must start its line (module level)")
        if stripped == ORACLE_BEGIN:
            if start is not None:
                raise PublicationError(f"{filename} line {number}: {ORACLE_BEGIN} inside the region opened at "
                                       f"line {start} (close it first with {ORACLE_END})")
            start = number
        else:
            if start is None:
                raise PublicationError(f"{filename} line {number}: {ORACLE_END} without a {ORACLE_BEGIN} before it")
            regions.append((start, number))
            start = None
    if start is not None:
        raise PublicationError(f"{filename} line {start}: {ORACLE_BEGIN} is never closed by {ORACLE_END}")
    return regions


def public_test_source(source: str, filename: str = "<test>") -> str | None:
    """``source`` without its hidden tests and its oracle regions; None if nothing public is left.

    A test (function or class) is hidden when decorated with
    ``@pytest.mark.visibility("hidden" | "after_published" | ...)``, or when the
    file sets ``pytestmark`` to such a mark.  Hidden definitions are cut out
    line by line (decorators included), and each oracle region
    (:func:`oracle_regions`) is replaced by one comment line; the rest of the
    file is unchanged, so the cut is idempotent (a public file comes back as it
    is).  A region must hold whole top-level statements, and the public part
    must not use a name that only a cut part defines
    (:func:`undefined_names`): either is a PublicationError.
    """
    tree = _parse(source, filename)
    if _module_visibility(tree) in HIDDEN_VISIBILITIES:
        return None
    lines = source.splitlines(keepends=True)
    cut: list[tuple[int, int, list[str]]] = []
    for first, last in oracle_regions(source, filename):
        for statement in tree.body:
            end = statement.end_lineno or statement.lineno
            starts = min([statement.lineno] + [d.lineno for d in getattr(statement, "decorator_list", [])])
            if starts < first <= end or starts <= last < end:
                raise PublicationError(f"{filename} lines {first}-{last}: the oracle region cuts through the "
                                       f"statement of lines {starts}-{end} (a region holds whole statements)")
        cut.append((first, last, [ORACLE_CUT_NOTE]))
    public_tests = 0
    for statement in tree.body:
        if not isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        first = min([statement.lineno] + [d.lineno for d in statement.decorator_list])
        if any(a <= first <= b for a, b, _ in cut):
            continue  # inside an oracle region: cut with it
        is_test = statement.name.startswith(("test", "Test"))
        if _visibility_of(statement.decorator_list) in HIDDEN_VISIBILITIES:
            cut.append((first, statement.end_lineno or statement.lineno, ["\n"] if first > 1 else []))
        elif is_test:
            public_tests += 1
    if public_tests == 0:
        return None
    for first, last, replacement in sorted(cut, reverse=True):
        lines[first - 1 : last] = replacement
    text = "".join(lines)
    try:
        compile(text, filename, "exec")
    except SyntaxError as error:  # cannot happen for whole top-level definitions; a guard
        raise PublicationError(f"cutting hidden tests out of {filename} broke it (line {error.lineno})") from None
    missing = undefined_names(text, filename)
    if missing:
        name, line = missing[0]
        raise PublicationError(
            f"{filename}: its public copy uses {name!r} (line {line} of the public copy) but only a hidden test or "
            f"the oracle region defines it; a visible test gets the oracle's answers through the expected_data "
            f"fixture (an expected_<test name>() function in the oracle region)")
    return text


def undefined_names(source: str, filename: str = "<test>") -> list[tuple[str, int]]:
    """Global names that ``source`` reads but neither defines at module level nor has as builtins.

    (name, first line that reads it), in order of appearance: each one would
    be a NameError when that code runs.  Names bound by ``global`` statements
    in functions, and dunder names a module always has, count as defined.
    """
    table = symtable.symtable(source, filename, "exec")
    defined = set(dir(builtins)) | {"__file__", "__name__", "__doc__", "__spec__", "__loader__", "__package__",
                                    "__builtins__", "__path__", "__annotations__"}
    for symbol in table.get_symbols():
        if symbol.is_assigned() or symbol.is_imported() or symbol.is_namespace():
            defined.add(symbol.get_name())
    used: set[str] = set()

    def walk(scope: symtable.SymbolTable) -> None:
        for symbol in scope.get_symbols():
            if symbol.is_referenced() and (scope is table or symbol.is_global()):
                used.add(symbol.get_name())
            if scope is not table and symbol.is_declared_global() and symbol.is_assigned():
                defined.add(symbol.get_name())
        for child in scope.get_children():
            walk(child)

    walk(table)
    missing = used - defined
    if not missing:
        return []
    first_use: dict[str, int] = {}
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Name) and node.id in missing:
            first_use[node.id] = min(first_use.get(node.id, node.lineno), node.lineno)
    return sorted(first_use.items(), key=lambda item: (item[1], item[0]))
