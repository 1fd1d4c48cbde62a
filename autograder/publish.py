"""What a public copy of the course holds: one set of rules for the wheel, the sdist and the handout.

A course repository (the instructor's checkout) holds three kinds of files:

* **public**: the library (``course_rl/``), the grading engine
  (``autograder/harness/``), the feedback and known-mistakes code, the public
  (visible) grading tests and the committed data they read.  In the wheel and
  sdist (``python -m build``: what ``pip install course-rl`` gives anyone, a
  student included) and in the student handout (``course-rl handout``).
* **instructor tools** (``INSTRUCTOR_TOOLS``): ``grade``, the handout and
  Gradescope bundle builders.  Not secret: they are in the wheel, which is also
  what an instructor installs to build from the repository; the handout leaves
  them out (a student has no use for them).
* **secret** (``SECRET``, and every grading test marked ``hidden``,
  ``after_due_date`` or ``after_published``): the reference solutions, the
  oracle and the generator of the expected data.  Never in the wheel, the sdist
  or the handout; they stay in the course repository, which the instructor's
  commands read (``--course DIR``), and go only into the Gradescope bundle,
  where the grader runs them root-only.

A test file is made public by cutting its hidden tests out
(``public_test_source``); a test file with no public test left is left out.

This module imports nothing but the standard library and nothing of the
project: ``setup.py`` loads it by path when it builds the wheel and the sdist,
where numpy and course_rl are not installed.
"""

from __future__ import annotations

import ast

#: Visibility values that keep a test out of every public copy.
HIDDEN_VISIBILITIES = frozenset({"hidden", "after_published", "after_due_date"})

#: Paths (relative to the course repository, POSIX) never in a public copy; a folder covers what it holds.
SECRET = (
    "solutions",
    "autograder/oracle.py",
    "autograder/oracle",
    "autograder/data/make_expected.py",
)

#: In the wheel (instructors install it) but not in the student handout.
INSTRUCTOR_TOOLS = (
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


def public_test_source(source: str, filename: str = "<test>") -> str | None:
    """``source`` without its hidden tests; None if nothing public is left.

    A test (function or class) is hidden when decorated with
    ``@pytest.mark.visibility("hidden" | "after_published" | ...)``, or when the
    file sets ``pytestmark`` to such a mark.  Hidden definitions are cut out
    line by line (decorators included); the rest of the file is unchanged, so
    the cut is idempotent (a public file comes back as it is).
    """
    tree = _parse(source, filename)
    if _module_visibility(tree) in HIDDEN_VISIBILITIES:
        return None
    lines = source.splitlines(keepends=True)
    cut: list[tuple[int, int]] = []
    public_tests = 0
    for statement in tree.body:
        if not isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        is_test = statement.name.startswith(("test", "Test"))
        if _visibility_of(statement.decorator_list) in HIDDEN_VISIBILITIES:
            first = min([statement.lineno] + [d.lineno for d in statement.decorator_list])
            cut.append((first, statement.end_lineno or statement.lineno))
        elif is_test:
            public_tests += 1
    if public_tests == 0:
        return None
    for first, last in reversed(cut):
        lines[first - 1 : last] = ["\n"] if first > 1 else []
    text = "".join(lines)
    try:
        compile(text, filename, "exec")
    except SyntaxError as error:  # cannot happen for whole top-level definitions; a guard
        raise PublicationError(f"cutting hidden tests out of {filename} broke it (line {error.lineno})") from None
    return text
