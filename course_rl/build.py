"""One source for solution and stub: ``course-rl build`` writes exercises/ from solutions/.

A reference solution marks the code a student must write, nbgrader style,
inside a function body::

    def policy_evaluation(mdp, policy, tol=1e-8):
        \"\"\"Docstring: stays.\"\"\"
        policy = _check_policy(mdp, policy)          # stays (helper code)
        ### BEGIN SOLUTION: repeat bellman_expectation_backup until max |V_new - V| < tol
        V = np.zeros(mdp.n_states)                   # removed
        ...
        ### END SOLUTION

``make_stub`` replaces every marked block (markers included) by one statement at
the block's indentation::

        raise NotImplementedError("policy_evaluation: repeat bellman_expectation_backup until max |V_new - V| < tol")

The text after ``### BEGIN SOLUTION:`` is the hint (what to write), prefixed
with the enclosing function's name; without a hint the message is
``"<function>: not implemented yet"``.  A hint too long for one line continues
on the comment lines right after the BEGIN marker that start with ``###`` and a
space (joined with single spaces).  A raise longer than ``STUB_LINE_LENGTH``
(the project's line length) is written over several lines, the message cut at
spaces into adjacent string literals (the same message).  Everything outside
the markers (docstrings, signatures, imports, helpers) is copied unchanged.

Markers are comment lines whose stripped text starts with ``### BEGIN
SOLUTION`` / ``### END SOLUTION``.  A nested BEGIN, an END without BEGIN or a
BEGIN never closed raises ``MarkerError`` (a ValueError) naming the file and
line; so does a stub that would not compile.

``split_solution`` cuts a solution file into top-level segments (module
docstring, code between definitions, each function or class, and the trailing
``if __name__ == "__main__":`` block that holds the notebook's set-up, try-it
and demo cells, see ``course_rl.notebooks``) for the notebook builder.  The
stub keeps that block as it is: ``python exercises/<m>.py`` tries the
student's functions and stops at the first one not written yet.

The command::

    course-rl build [--check] [--course DIR] [--solutions DIR] [--exercises DIR]

regenerates ``exercises/<m>.py`` for every ``solutions/<m>.py`` (not
``__init__.py``) of the course repository (``--course``, else the current
directory or a parent, else the checkout course-rl runs from), the
generated parts of its ``README.md`` (the modules table and list, from the
course's own registry: ``readme_parts``) and ``autograder/data/expected.json``
(the visible tests' expected data, computed by the course's own oracle:
``autograder.expected_data``, run with the course first on the path) with
``autograder/data/expected_sources.json`` (what that data was computed
from), writing only files whose content changes.  ``--check`` writes nothing
and exits 1 naming each out-of-date file on a line of its own (for
expected.json, its stale entries).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from course_rl.registry import RegistryError

BEGIN_MARKER = "### BEGIN SOLUTION"
END_MARKER = "### END SOLUTION"
_BEGIN_RE = re.compile(r"^(?P<indent>[ \t]*)### BEGIN SOLUTION(?P<rest>.*)$")
_END_RE = re.compile(r"^(?P<indent>[ \t]*)### END SOLUTION\s*$")
# A line continuing the hint of the BEGIN marker right above it (or of the continuation above it).
_HINT_CONTINUATION_RE = re.compile(r"^[ \t]*### (?P<text>.*)$")
# pyproject.toml's [tool.ruff] line-length: generated stubs stay within it.
STUB_LINE_LENGTH = 120
# A comment that looks like a marker but is not one (typos such as "### END SOLUTIN",
# "# begin solution"): an error rather than silently kept, which would leave the block open.
_NEAR_MARKER_RE = re.compile(r"^[ \t]*#+[ \t]*(BEGIN|END)[ \t]+SOL", re.IGNORECASE)


class MarkerError(ValueError):
    """Solution markers that cannot be turned into a stub; the message names file and line."""


@dataclass(frozen=True)
class SolutionBlock:
    """One marked block: 1-based line numbers of its BEGIN and END markers."""

    begin_line: int
    end_line: int
    indent: str
    hint: str | None
    function: str | None  # the innermost enclosing def (``Class.method`` for a method), None at module level


def _enclosing_functions(source: str, filename: str) -> list[tuple[int, int, str]]:
    """(first line, last line, name) of every def in ``source``; a method's name is ``Class.method``.

    So the stub of a method says which class it belongs to (``ReplayBuffer.add: ...``).
    """
    try:
        tree = ast.parse(source, filename=filename)
    except SyntaxError as error:
        raise MarkerError(f"{filename}:{error.lineno}: syntax error in the solution: {error.msg}") from None
    found: list[tuple[int, int, str]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                found.append((child.lineno, child.end_lineno or child.lineno, prefix + child.name))
                visit(child, "")
            else:
                visit(child, prefix + child.name + "." if isinstance(child, ast.ClassDef) else prefix)

    visit(tree, "")
    return found


def find_blocks(source: str, filename: str = "<solution>") -> list[SolutionBlock]:
    """The marked blocks of ``source``, in order; MarkerError on unbalanced or nested markers."""
    lines = source.splitlines()
    functions = _enclosing_functions(source, filename)
    blocks: list[SolutionBlock] = []
    open_begin: tuple[int, str, str | None] | None = None  # (line, indent, hint)
    continues_hint = False  # the previous line was a BEGIN with a hint, or a continuation of it
    for number, line in enumerate(lines, start=1):
        begin = _BEGIN_RE.match(line)
        end = _END_RE.match(line)
        continuation = _HINT_CONTINUATION_RE.match(line) if continues_hint and not (begin or end) else None
        continues_hint = False
        if continuation and open_begin is not None and open_begin[2] is not None:
            more = continuation.group("text").strip()
            if more:
                open_begin = (open_begin[0], open_begin[1], f"{open_begin[2]} {more}")
            continues_hint = True
        elif begin:
            if open_begin is not None:
                raise MarkerError(
                    f"{filename}:{number}: nested '{BEGIN_MARKER}' (the block opened at line "
                    f"{open_begin[0]} is not closed)"
                )
            rest = begin.group("rest").strip()
            if rest and not rest.startswith(":"):
                raise MarkerError(
                    f"{filename}:{number}: write '{BEGIN_MARKER}' alone or '{BEGIN_MARKER}: <hint>'; "
                    f"got {line.strip()!r}"
                )
            hint = rest[1:].strip() or None
            open_begin = (number, begin.group("indent"), hint)
            continues_hint = hint is not None
        elif end:
            if open_begin is None:
                raise MarkerError(f"{filename}:{number}: '{END_MARKER}' without a '{BEGIN_MARKER}' before it")
            begin_line, indent, hint = open_begin
            inside = [(first, last, name) for first, last, name in functions if first <= begin_line <= last]
            function = max(inside)[2] if inside else None  # the innermost: the latest first line
            blocks.append(SolutionBlock(begin_line, number, indent, hint, function))
            open_begin = None
        elif ("BEGIN SOLUTION" in line or "END SOLUTION" in line or _NEAR_MARKER_RE.match(line)) \
                and line.lstrip().startswith("#"):
            raise MarkerError(
                f"{filename}:{number}: malformed solution marker {line.strip()!r} "
                f"(write '{BEGIN_MARKER}' or '{END_MARKER}', three '#')"
            )
    if open_begin is not None:
        raise MarkerError(f"{filename}:{open_begin[0]}: '{BEGIN_MARKER}' is never closed by '{END_MARKER}'")
    return blocks


def _stub_message(block: SolutionBlock) -> str:
    name = block.function or "this block"
    return f"{name}: {block.hint}" if block.hint else f"{name}: not implemented yet"


def _quoted(text: str) -> str:
    """A Python string literal for ``text``, in double quotes when that needs no escaping."""
    if '"' not in text and "\\" not in text and text.isprintable():
        return f'"{text}"'
    return repr(text)


def _raise_lines(indent: str, message: str, newline: str) -> list[str]:
    """``raise NotImplementedError(message)`` at ``indent``: one line, or the message cut at spaces when too long."""
    one_line = f"{indent}raise NotImplementedError({_quoted(message)})"
    if len(one_line) <= STUB_LINE_LENGTH:
        return [one_line + newline]
    inner = indent + "    "
    pieces: list[str] = []
    for word in re.findall(r"\S+\s*|\s+", message):  # each word keeps the spaces after it
        if pieces and len(inner) + len(_quoted(pieces[-1] + word)) <= STUB_LINE_LENGTH:
            pieces[-1] += word
        else:
            pieces.append(word)
    assert "".join(pieces) == message
    return ([f"{indent}raise NotImplementedError({newline}"] + [f"{inner}{_quoted(piece)}{newline}" for piece in pieces]
            + [f"{indent}){newline}"])


def make_stub(source: str, filename: str = "<solution>") -> str:
    """The student stub of a solution file: each marked block becomes ``raise NotImplementedError(hint)``.

    ``filename`` only names the file in error messages.  Raises MarkerError on
    unbalanced or nested markers, or when the stub would not compile.
    """
    blocks = find_blocks(source, filename)
    lines = source.splitlines(keepends=True)
    newline = "\r\n" if lines and lines[0].endswith("\r\n") else "\n"
    out: list[str] = []
    position = 0  # 0-based index of the next line to copy
    for block in blocks:
        out.extend(lines[position:block.begin_line - 1])
        out.extend(_raise_lines(block.indent, _stub_message(block), newline))
        position = block.end_line
    out.extend(lines[position:])
    stub = "".join(out)
    try:
        compile(stub, filename, "exec", dont_inherit=True)
    except SyntaxError as error:
        raise MarkerError(
            f"{filename}: the generated stub does not compile (stub line {error.lineno}: {error.msg}); "
            "put each solution block around whole statements inside a function body"
        ) from None
    return stub


@dataclass(frozen=True)
class Segment:
    """A top-level piece of a solution file, in file order.

    kind          "docstring" (the module docstring), "code" (imports, constants,
                  statements between definitions), "function", "class" or "main"
                  (an ``if __name__ == "__main__":`` statement: run as a script,
                  never on import; not given code)
    name          the function/class name; None for "docstring" and "code"
    source        the solution text of the segment, lines as in the file (the
                  comment lines right above a definition belong to it)
    stub          the same text with its solution blocks replaced (== source when
                  there are none)
    has_solution  whether the segment holds a ### BEGIN SOLUTION block
    first_line    1-based line of the segment's first line in the file
    docstring     the cleaned docstring (module docstring, or the function's/class's), else None

    ``"".join(segment.source for segment in split_solution(text)) == text``.
    """

    kind: str
    name: str | None
    source: str
    stub: str
    has_solution: bool
    first_line: int
    docstring: str | None


def is_main_block(node: ast.stmt) -> bool:
    """Whether ``node`` is ``if __name__ == "__main__":`` (the script part of a module)."""
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
            and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq)
            and isinstance(test.comparators[0], ast.Constant) and test.comparators[0].value == "__main__")


def split_solution(source: str, filename: str = "<solution>") -> list[Segment]:
    """Cut a solution file into its top-level segments (see ``Segment``); MarkerError on bad markers."""
    blocks = find_blocks(source, filename)
    tree = ast.parse(source, filename=filename)
    lines = source.splitlines(keepends=True)
    # Each top-level statement starts a piece at its first line (decorators included),
    # pulled up over the comment lines directly above it.
    starts: list[tuple[int, ast.stmt]] = []
    for node in tree.body:
        first = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
        while first > 1 and lines[first - 2].strip().startswith("#") and not _BEGIN_RE.match(lines[first - 2]) \
                and not _END_RE.match(lines[first - 2]):
            first -= 1
        starts.append((first, node))
    pieces: list[tuple[str, str | None, int, int, str | None]] = []  # kind, name, first, last, docstring
    for index, (first, node) in enumerate(starts):
        last = (starts[index + 1][0] - 1) if index + 1 < len(starts) else len(lines)
        if index == 0:
            first = 1  # anything before the first statement (a shebang, comments) goes with it
        if index == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) \
                and isinstance(node.value.value, str):
            pieces.append(("docstring", None, first, last, ast.get_docstring(tree)))
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            kind = "class" if isinstance(node, ast.ClassDef) else "function"
            pieces.append((kind, node.name, first, last, ast.get_docstring(node)))
        elif is_main_block(node):
            pieces.append(("main", None, first, last, None))
        elif pieces and pieces[-1][0] == "code":
            kind, name, first0, _, doc = pieces[-1]
            pieces[-1] = (kind, name, first0, last, doc)  # consecutive statements: one code segment
        else:
            pieces.append(("code", None, first, last, None))
    if not pieces and lines:
        pieces.append(("code", None, 1, len(lines), None))
    segments = []
    for kind, name, first, last, doc in pieces:
        text = "".join(lines[first - 1:last])
        has_solution = any(first <= block.begin_line <= last for block in blocks)
        stub = make_stub(text, f"{filename} (segment at line {first})") if has_solution else text
        segments.append(Segment(kind, name, text, stub, has_solution, first, doc))
    return segments


# ------------------------------------------------------------------ the command
def planned_stubs(solutions: Path, exercises: Path) -> dict[Path, str]:
    """exercise path -> stub text, for every solutions/*.py except ``__init__.py``."""
    planned = {}
    for path in sorted(solutions.glob("*.py")):
        if path.name == "__init__.py":
            continue
        source = path.read_text(encoding="utf-8")
        planned[exercises / path.name] = make_stub(source, str(path))
    return planned


def out_of_date(planned: dict[Path, str]) -> list[Path]:
    """The planned files whose current content differs (or that are missing)."""
    stale = []
    for path, text in planned.items():
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            stale.append(path)
    return stale


# ------------------------------------------------------------------ the README's generated parts
#: A part of a course repository's README that ``course-rl build`` writes from the registry: the text between
#: ``<!-- generated: NAME ... -->`` and ``<!-- end generated: NAME -->`` (NAME one of ``readme_parts``' keys).
_GENERATED_RE = re.compile(r"(?P<open><!-- generated: (?P<name>[\w-]+)[^>]*-->)(?P<body>.*?)"
                           r"(?P<close><!-- end generated: (?P=name) -->)", re.DOTALL)


def readme_parts(exercises, solutions: Path) -> dict[str, str]:
    """The README's generated parts for the modules ``exercises`` (``registry.discover``'s, in teaching order).

    ``modules-table``  a table: each module, its topic (its EXERCISE title) and
                       the functions the student writes (those with a solution
                       block in ``solutions/<m>.py``, in file order);
    ``module-list``    the module names, as code, comma-separated;
    ``demos-table``    a table of the package's demos (each demo file's
                       ``DEMO`` declaration, in its order): name, what it
                       shows, the exercise modules it runs.
    """
    from course_rl.demos.cli import declared_demos

    rows = ["", "| module | topic | what the student writes |", "| --- | --- | --- |"]
    for exercise in exercises:
        path = solutions / f"{exercise.name}.py"
        source = path.read_text(encoding="utf-8") if path.is_file() else ""
        functions = dict.fromkeys(block.function for block in find_blocks(source, str(path)) if block.function)
        rows.append(f"| `{exercise.name}` | {exercise.title} | {', '.join(f'`{f}`' for f in functions)} |")
    demos = ["", "| demo | what it shows | runs your |", "| --- | --- | --- |"]
    demos += [f"| `{name}` | {demo['summary']} | {', '.join(f'`{m}`' for m in demo['needs'])} |"
              for name, demo in declared_demos().items()]
    return {"modules-table": "\n".join(rows) + "\n",
            "module-list": ", ".join(f"`{exercise.name}`" for exercise in exercises),
            "demos-table": "\n".join(demos) + "\n"}


def generated_readme(text: str, parts: dict[str, str], filename: str = "README.md") -> str:
    """``text`` with each generated part's body replaced by ``parts[name]``; MarkerError for an unknown NAME."""
    def body(match: re.Match) -> str:
        name = match["name"]
        if name not in parts:
            line = text.count("\n", 0, match.start()) + 1
            raise MarkerError(f"{filename}:{line}: unknown generated part {name!r} (known: {', '.join(parts)})")
        return match["open"] + parts[name] + match["close"]

    return _GENERATED_RE.sub(body, text)


def planned_readme(course: Path, solutions: Path) -> dict[Path, str]:
    """{README path: its text with the generated parts current}, or {} if the course's README has none."""
    from course_rl import registry

    readme = course / "README.md"
    tests = course / registry.TESTS_FOLDER
    if not readme.is_file() or not tests.is_dir():
        return {}
    text = readme.read_text(encoding="utf-8")
    if not _GENERATED_RE.search(text):
        return {}
    return {readme: generated_readme(text, readme_parts(registry.discover(tests), solutions), str(readme))}


# ------------------------------------------------------------------ the visible tests' expected data
#: Where the expected data lives in a course repository.
EXPECTED_DATA = Path("autograder") / "data" / "expected.json"


class ExpectedDataError(Exception):
    """The course's oracle could not compute the expected data; the message says why in one line."""


#: Beside it: what the expected data was computed from (``autograder.expected_data.sources``).
EXPECTED_SOURCES = EXPECTED_DATA.with_name("expected_sources.json")


def planned_expected_data(course: Path) -> tuple[dict[Path, str], dict[Path, str], list[str]]:
    """(stale files, refreshed files, the stale entries' keys) of the expected data, from the course's oracle.

    Stale files: {path: its current text} of expected.json when an entry is
    stale and of expected_sources.json when a source hash differs (``--check``
    names them); refreshed: expected_sources.json when only a library version
    differs (``build`` rewrites it, ``--check`` does not complain: CI may
    install newer releases than the committed ones).

    Computed in a child Python with ``course`` first on its path (``python -m
    autograder.expected_data``): the course's own grading tests and oracle
    regions, not the installed package's (a wheel has no oracle).
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(course), *filter(None, [env.get("PYTHONPATH")])])
    command = [sys.executable, *(["-S"] if sys.flags.no_site else []), "-m", "autograder.expected_data"]
    try:
        child = subprocess.run(command, cwd=course, env=env, capture_output=True, text=True, timeout=900)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise ExpectedDataError(f"cannot run the course's oracle: {error}") from None
    lines = child.stdout.strip().splitlines()
    try:
        answer = json.loads(lines[-1]) if child.returncode == 0 and lines else None
    except ValueError:
        answer = None
    if not isinstance(answer, dict) or not isinstance(answer.get("stale"), list):
        said = [line for line in child.stderr.strip().splitlines() if line.strip()]
        raise ExpectedDataError(f"computing {EXPECTED_DATA} failed: " + (said[-1][:300] if said else
                                                                        f"exit status {child.returncode}"))
    path, sources_path = course / EXPECTED_DATA, course / EXPECTED_SOURCES
    stale = {path: answer["text"]} if answer["stale"] else {}
    refreshed: dict[Path, str] = {}
    if answer.get("sources_stale"):
        stale[sources_path] = answer["sources_text"]
    elif answer.get("sources_differ"):
        refreshed[sources_path] = answer["sources_text"]
    return stale, refreshed, [str(key) for key in answer["stale"]]


def _stale_entries_text(keys: list[str], limit: int = 4) -> str:
    shown = ", ".join(keys[:limit]) + (f" and {len(keys) - limit} more" if len(keys) > limit else "")
    return f"{len(keys)} stale entr{'y' if len(keys) == 1 else 'ies'}: {shown}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 naming each generated file that is out of date (one line each)")
    parser.add_argument("--solutions", metavar="DIR", default=None,
                        help="folder of reference solutions (default: solutions/ of the course repository)")
    parser.add_argument("--exercises", metavar="DIR", default=None,
                        help="folder to write the stubs to (default: exercises/ of the course repository)")
    parser.add_argument("--course", metavar="DIR", default=None,
                        help="the course repository (default: the current directory if it is one, or a parent, "
                             "else the checkout course-rl runs from)")


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def run(args: argparse.Namespace) -> int:
    from course_rl.impl import CourseRepositoryError, course_repository

    course: Path | None = None
    if args.course is not None or not (args.solutions and args.exercises):
        try:
            course = course_repository(args.course)
        except CourseRepositoryError as error:
            sys.stderr.write(f"course-rl build: error: {error}\n")
            return 2
    # course is None only when both folders were given
    solutions = Path(args.solutions) if args.solutions or course is None else course / "solutions"
    exercises = Path(args.exercises) if args.exercises or course is None else course / "exercises"
    if not solutions.is_dir():
        sys.stderr.write(f"course-rl build: error: solutions folder {solutions} not found\n")
        return 2
    if exercises.exists() and not exercises.is_dir():
        sys.stderr.write(f"course-rl build: error: {exercises} is not a folder\n")
        return 2
    try:
        planned = planned_stubs(solutions, exercises)
        readme = planned_readme(course, solutions) if course is not None and planned else {}
        expected, refreshed, stale_keys = (planned_expected_data(course) if course is not None and planned
                                           else ({}, {}, []))
    except (MarkerError, ExpectedDataError) as error:
        sys.stderr.write(f"course-rl build: error: {error}\n")
        return 2
    except (OSError, UnicodeDecodeError) as error:
        sys.stderr.write(f"course-rl build: error: cannot read the solutions: {error}\n")
        return 2
    except RegistryError as error:
        sys.stderr.write(f"course-rl build: error: {error}\n")
        return 2
    if not planned:
        sys.stderr.write(f"course-rl build: error: no solution files (*.py) in {solutions}\n")
        return 2
    stale = out_of_date(planned) + out_of_date(readme) + list(expected)  # (expected: only when stale)
    if args.check:
        if stale:
            print(f"{len(stale)} generated file(s) out of date (run 'course-rl build'):")
            for path in stale:
                note = ""
                if path in expected:
                    note = (f" ({_stale_entries_text(stale_keys)})" if path.name == EXPECTED_DATA.name
                            else " (a file the expected data is computed from changed)")
                print(f"  {_shown(path)}{note}")
            return 1
        print(f"exercises up to date ({len(planned)} files)" + (", and the README's module lists" if readme else "")
              + (", and the expected data" if course is not None else ""))
        return 0
    planned.update(readme)
    planned.update(expected)
    planned.update(refreshed)
    stale += list(refreshed)
    try:
        exercises.mkdir(parents=True, exist_ok=True)
        for path in stale:
            path.write_text(planned[path], encoding="utf-8")
            print(f"wrote {_shown(path)}")
    except OSError as error:  # an unwritable --exercises (read-only, under /proc...)
        sys.stderr.write(f"course-rl build: error: cannot write to {exercises}: {error.strerror or error}\n")
        return 2
    print(f"{len(stale)} written, {len(planned) - len(stale)} unchanged")
    return 0
