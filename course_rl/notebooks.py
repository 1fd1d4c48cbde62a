"""``course-rl notebooks [--out DIR] [--solutions] [--force]``: one Jupyter notebook per exercise module.

Built from the single source the stubs come from: ``solutions/<m>.py`` cut by
``course_rl.build.split_solution`` (each function with a ``### BEGIN SOLUTION``
block becomes a stub cell, or keeps its solution with ``--solutions``).  A
handout has no ``solutions/``: there the stubs *as handed out* are kept in
``.course-rl/stubs/<m>.py`` (written by ``course-rl handout``) and the
notebooks are built from them; never from ``exercises/``, which holds the
student's own code once they start (its written functions would no longer
look like exercises, and the notebook would lose their cells).

A notebook the student edited is never overwritten.  Each generated notebook
carries in its metadata (``course_rl.generated_sha256``) the SHA-256 of its
cells as generated (each cell's type and source; outputs, execution counts
and cell ids do not count, so running a notebook is not editing it).  On a
rebuild, a target whose cells no longer match the hash it carries (or that
carries none, or is not a readable notebook) is left alone with one line
naming it, and the exit status is 1; ``--force`` replaces it.

A notebook holds, in order:

* markdown: the module docstring (its first line is the title; the lecture's
  math) and each function's docstring above its cell;
* the *given* code (imports, constants, helpers), tagged ``given``;
* the *set-up* cell (tagged ``demo``, role ``setup``): the example the try-it
  cells use;
* one cell per function to write, tagged ``exercise`` (metadata
  ``course_rl.function``), in file order except that a function comes after
  the exercises it calls; each followed by its *try it* cell (tagged ``demo``,
  role ``try``) that calls it on a small example, so a stub notebook stops at
  the first unwritten function with its NotImplementedError message;
* a cell tagged ``check`` that runs the autograder's public tests on the code
  *as executed in this notebook* (see :func:`check_notebook_code`);
* the demo/plot cell (tagged ``demo``, role ``demo``) that uses the student's
  functions;
* the *play* cell (tagged ``demo``, role ``play``), after a markdown cell
  "Play with it" holding the section's leading comment lines: an interactive
  view on the student's functions (the course's grid-world lab), the
  notebook's last cell.

The set-up, try-it, demo and play cells are course content, so they live in
the solution file, not here: its trailing ``if __name__ == "__main__":`` block,
cut at ``# %% setup`` / ``# %% try <function>`` / ``# %% demo`` / ``# %% play``
lines (see :func:`notebook_sections`).  The stub keeps the block, so ``python
exercises/<m>.py`` runs the same cells as a script on the student's code.  A
file without the block gets a notebook without those cells.  This module
names no exercise module and holds no course content.

Each given/exercise cell starts with a marker comment (``# [dp] exercise:
policy_evaluation``); the check cell collects the last executed version of
every marked cell from IPython's input history ``In`` into ``<module>.py`` in
a temporary folder and grades that folder.  The autograder's notebook reader
(``autograder.submission``) skips the ``check`` and ``demo`` cells, so a
submitted notebook grades the same code.
"""

from __future__ import annotations

import argparse
import ast
import io
import re
import subprocess
import sys
import tempfile
import textwrap
import tokenize
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from course_rl.impl import (COURSE_REPOSITORY, MODULES, PROJECT_ROOT, ImplementationError, course_exercises,
                            course_repository, find_course_repository)
from course_rl.registry import TITLES

if TYPE_CHECKING:  # imported on use
    from nbformat import NotebookNode

    from course_rl.build import Segment

#: Metadata key of the generated notebooks.
META = "course_rl"

# ------------------------------------------------------------------ the cells of the __main__ block
#: A section line of the ``__main__`` block, at the block's indentation.
_SECTION_RE = re.compile(r"^#\s*%%(?P<rest>.*)$")
_SECTION_FORMS = "'# %% setup', '# %% try <function>', '# %% demo' or '# %% play'"


class NotebookSourceError(ValueError):
    """A solution file whose ``__main__`` block cannot be cut into cells; the message names file and line."""


@dataclass(frozen=True)
class Section:
    """One ``# %%`` section of the ``__main__`` block: a cell of the notebook.

    kind      "setup", "try", "demo" or "play"
    function  the function tried (kind "try"), else None
    source    the section's code, dedented by the block's indentation, without
              leading and trailing blank lines (a play section: without its
              leading comment lines, which are its ``note``)
    line      1-based line of its ``# %%`` line in the file
    note      a play section's leading comment lines, ``# `` taken off (the
              markdown above its cell), else ""
    """

    kind: str
    function: str | None
    source: str
    line: int
    note: str = ""


def notebook_sections(segments: list[Segment], exercises: Iterable[str], filename: str) -> list[Section]:
    """The set-up, try-it and demo cells of a solution file, from its trailing ``__main__`` block.

    The block (``if __name__ == "__main__":``, the file's last statement) is
    cut at its ``# %%`` lines, written at the block's indentation::

        if __name__ == "__main__":
            # %% setup                     (at most one; the first section)
            ...
            # %% try td0_update            (at most one per exercise function)
            ...
            # %% demo                      (at most one; the last section but play)
            ...
            # %% play                      (at most one; the last section)
            # Play with it: ...            (leading comments: the markdown above the cell)
            ...

    So the same code runs as a script (``python exercises/td.py`` tries the
    student's functions) and as the notebook's cells.  No block: no
    sections.  Raises NotebookSourceError (one line, ``file:line: ...``) for
    an unknown section, a ``try`` of a name that is not one of
    ``exercises``, a section given twice or empty, code before the first
    section, or a block that is not the file's last statement.
    """
    mains = [segment for segment in segments if segment.kind == "main"]
    if not mains:
        return []
    main = mains[0]

    def error(line: int, what: str) -> NotebookSourceError:
        return NotebookSourceError(f"{filename}:{line}: {what}")

    if len(mains) > 1:
        raise error(mains[1].first_line, 'a second if __name__ == "__main__": block (the notebook\'s cells are '
                                         "in one, the file's last statement)")
    later = [s for s in segments[segments.index(main) + 1:] if s.source.strip()]
    if later:
        raise error(later[0].first_line, 'code after the if __name__ == "__main__": block (the block holding '
                                         "the notebook's cells must be the file's last statement)")
    tree = ast.parse(main.source)
    node = next(n for n in tree.body if isinstance(n, ast.If))
    offset = main.first_line - 1  # segment line + offset = file line
    if node.orelse:
        raise error(node.orelse[0].lineno + offset, 'the if __name__ == "__main__": block has an else part')
    lines = main.source.splitlines(keepends=True)
    indent = lines[node.body[0].lineno - 1][:node.body[0].col_offset]
    comments = [(token.start[0], token.start[1], token.string)
                for token in tokenize.generate_tokens(io.StringIO(main.source).readline)
                if token.type == tokenize.COMMENT and token.start[0] > node.lineno]
    headers: list[tuple[int, str, str | None]] = []  # (segment line, kind, function)
    for row, col, text in comments:
        match = _SECTION_RE.match(text)
        if match is None:
            continue
        if lines[row - 1][:col].strip():
            raise error(row + offset, f"{text.strip()!r} after code: write each '# %%' line on a line of its own")
        if lines[row - 1][:col] != indent:
            raise error(row + offset, f"{text.strip()!r} is not at the block's indentation (each '# %%' line "
                                      "starts a cell: write it at the indentation of the block's body)")
        words = match["rest"].split()
        if text.startswith("# %% ") and words in (["setup"], ["demo"], ["play"]):
            headers.append((row, words[0], None))
        elif text.startswith("# %% ") and len(words) == 2 and words[0] == "try" and words[1].isidentifier():
            headers.append((row, "try", words[1]))
        else:
            raise error(row + offset, f"unknown notebook section {text.strip()!r}: write {_SECTION_FORMS}")
    first_code = node.body[0].lineno
    if not headers or first_code < headers[0][0]:
        raise error(first_code + offset, f"code before the first '# %%' line of the __main__ block: start it with "
                                         f"{_SECTION_FORMS}")
    exercises = list(exercises)
    sections: list[Section] = []
    seen: dict[tuple[str, str | None], int] = {}
    for index, (row, kind, function) in enumerate(headers):
        label = f"'# %% {kind}{' ' + function if function else ''}'"
        if (kind, function) in seen:
            raise error(row + offset, f"{label} given twice (first at line {seen[kind, function] + offset})")
        seen[kind, function] = row
        if kind == "try" and function not in exercises:
            raise error(row + offset, f"{label}: {function} is not an exercise function of this file "
                                      f"(those are: {', '.join(exercises) or 'none'})")
        if kind == "setup" and index > 0:
            raise error(row + offset, f"{label} must be the first section (the notebook runs it before the rest)")
        if kind == "demo" and headers[index + 1:] and [h[1] for h in headers[index + 1:]] != ["play"]:
            raise error(row + offset, f"{label} must be the last section, or be followed by '# %% play' alone "
                                      "(the notebook runs it at the end)")
        if kind == "play" and index < len(headers) - 1:
            raise error(row + offset, f"{label} must be the last section (the notebook's last cell)")
        stop = min(headers[index + 1][0] - 1 if index + 1 < len(headers) else len(lines), node.end_lineno or 0)
        body = []
        for number in range(row + 1, stop + 1):
            line = lines[number - 1]
            if line.startswith(indent):
                body.append(line[len(indent):])
            elif not line.strip():
                body.append("\n")
            else:
                raise error(number + offset, "a line less indented than the __main__ block's body (the cell "
                                             "would not be the block's code dedented)")
        source = "".join(body).strip("\n").rstrip()
        note_lines: list[str] = []
        if kind == "play":  # its leading comment lines are the markdown cell above it
            code_lines = source.splitlines()
            while code_lines and code_lines[0].startswith("#"):
                note_lines.append(code_lines.pop(0)[1:].strip())
            source = "\n".join(code_lines).strip("\n").rstrip()
        if not source:
            raise error(row + offset, f"{label} is empty")
        sections.append(Section(kind, function, source, row + offset, " ".join(note_lines)))
    return sections



# ------------------------------------------------------------------ building
#: In a handout: the stubs as handed out, apart from exercises/ (which the student edits).
HANDOUT_STUBS = Path(".course-rl") / "stubs"


def source_path(module: str, solutions: bool = False, course: str | Path | None = None) -> Path:
    """The file a notebook is built from.

    The course repository's ``solutions/<m>.py`` (``course``, else the one
    found: see ``course_rl.impl.find_course_repository``); without one (a
    handout), the stubs as handed out in ``.course-rl/stubs/<m>.py``.  Never
    ``exercises/<m>.py``: the student's own code lives there.  Raises
    FileNotFoundError (one line) when there is no source.
    """
    root = Path(course) if course is not None else find_course_repository()
    known = [e.name for e in course_exercises(course)]  # the course's own modules when it is named
    if module not in known:
        raise ValueError(f"unknown exercise module {module!r}; choose from {', '.join(known)}")
    if root is not None and (root / "solutions" / f"{module}.py").is_file():
        return root / "solutions" / f"{module}.py"
    if solutions:
        raise FileNotFoundError(f"--solutions needs {COURSE_REPOSITORY} with solutions/{module}.py "
                                "(a handout has no solutions): run it inside one or pass --course DIR")
    for base in dict.fromkeys([Path.cwd(), PROJECT_ROOT]):
        pristine = base / HANDOUT_STUBS / f"{module}.py"
        if pristine.is_file():
            return pristine
    raise FileNotFoundError(f"no source for the {module} notebook: neither a {COURSE_REPOSITORY} with "
                            f"solutions/{module}.py nor {HANDOUT_STUBS.as_posix()}/{module}.py (a handout's) is here "
                            f"(exercises/{module}.py holds your own code, so it is not used); pass --course DIR")


def _display_source(path: Path) -> str:
    """``solutions/dp.py`` or ``.course-rl/stubs/dp.py``: the source as named from its folder's parent."""
    return f"{path.parent.parent.name}/{path.parent.name}/{path.name}" if path.parent.name == "stubs" \
        else f"{path.parent.name}/{path.name}"


def _marker(module: str, what: str) -> str:
    return f"# [{module}] {what}"


def _markdown_of_docstring(text: str) -> str:
    """A docstring as markdown: indented blocks become code blocks, ``x`` stays inline code."""
    text = text.replace("``", "`")
    lines = text.splitlines()
    out: list[str] = []
    for line in lines:
        if line.startswith("    ") and out and out[-1].strip() and not out[-1].startswith("    "):
            out.append("")  # markdown needs a blank line before an indented code block
        out.append(line)
    return "\n".join(out)


def _signature(segment_source: str, name: str) -> str:
    tree = ast.parse(textwrap.dedent(segment_source))
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name == name:
            return f"{name}({ast.unparse(node.args)})"
        if isinstance(node, ast.ClassDef) and node.name == name:  # a class: how it is built, without self
            init = next((n for n in node.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
            if init is None:
                return f"{name}()"
            init.args.args = init.args.args[1:]  # self (a parse of our own: nothing else sees it)
            return f"{name}({ast.unparse(init.args)})"
    return name


def _is_exercise(segment) -> bool:
    """A function (or a class) the student writes: it holds a solution block (or, in a stub, raises
    NotImplementedError).  A class with blocks in its methods is one exercise cell, never given code."""
    if segment.kind not in ("function", "class"):
        return False
    return segment.has_solution or "raise NotImplementedError" in segment.source


def _dependency_order(exercises):
    """File order, except that a function comes after the exercise functions it calls.

    So each try-it cell runs with everything it needs already written (in dp,
    ``q_from_v`` before ``bellman_expectation_backup``, which uses it).
    """
    names = {s.name for s in exercises}
    uses = {}
    for segment in exercises:
        tree = ast.parse(textwrap.dedent(segment.source))
        called = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
        uses[segment.name] = (called & names) - {segment.name}
    ordered: list[Segment] = []
    placed: set[str | None] = set()
    pending = list(exercises)
    while pending:
        for segment in pending:
            if uses[segment.name] <= placed:
                break
        else:  # a cycle (not in the course's modules): keep file order
            segment = pending[0]
        pending.remove(segment)
        ordered.append(segment)
        placed.add(segment.name)
    return ordered


def build_notebook(module: str, *, solutions: bool = False, course: str | Path | None = None) -> NotebookNode:
    """The notebook (an ``nbformat`` NotebookNode) of ``module``; stubs unless ``solutions``.

    ``course``: the course repository to build from (default: see ``source_path``).
    """
    import nbformat
    from nbformat import v4

    from course_rl.build import split_solution

    path = source_path(module, solutions, course)
    segments = split_solution(path.read_text(encoding="utf-8"), str(path))
    cells = []

    def markdown(text, **meta):
        cell = v4.new_markdown_cell(text)
        cell.metadata.update(meta)
        return cell

    def code(text, tags, **meta):
        cell = v4.new_code_cell(text)
        cell.metadata["tags"] = list(tags)
        if meta:
            cell.metadata[META] = meta
        return cell

    exercises = _dependency_order([s for s in segments if _is_exercise(s)])
    sections = notebook_sections(segments, [s.name for s in exercises if s.name], str(path))
    setup = next((section for section in sections if section.kind == "setup"), None)
    demo = next((section for section in sections if section.kind == "demo"), None)
    play = next((section for section in sections if section.kind == "play"), None)
    tries = {section.function: section for section in sections if section.kind == "try"}

    docstring = next((s.docstring for s in segments if s.kind == "docstring"), "") or ""
    title, _, body = docstring.partition("\n")
    cells.append(markdown(f"# `{module}`: {title.strip() or TITLES.get(module, module)}\n\n"
                          f"{_markdown_of_docstring(body.strip())}"))
    cells.append(markdown(
        "## How to work in this notebook\n\n"
        "1. Run the *given* cell (imports and helpers).\n"
        "2. Write each function in its cell (tagged `exercise`): replace the "
        "`raise NotImplementedError(...)` line."
        + (" The cell below each one tries it on a small example." if tries else "") + "\n"
        f"3. Run the **check** cell: it runs the course's public tests on the code you executed here "
        f"(the same tests as `course-rl check {module}`).\n"
        + ("4. The demo cells at the end use *your* functions.\n\n" if demo else "\n") +
        "Keep the first comment line of the given and exercise cells: the check cell finds your code by it."
    ))

    given = [s.source for s in segments  # not the "main" block: its sections are the cells above and below
             if s.kind == "code" or (s.kind in ("function", "class") and not _is_exercise(s))]
    given_text = "".join(given).strip("\n")
    cells.append(code(f"{_marker(module, 'given code')} (imports and helpers; run it, no need to change it)\n"
                      f"{given_text}\n", ["given"], role="given", module=module))
    if setup is not None:
        cells.append(code(setup.source, ["demo"], role="setup", module=module))

    for segment in exercises:
        body_text = (segment.source if solutions else segment.stub).strip("\n")
        cells.append(markdown(f"## `{_signature(segment.source, segment.name)}`\n\n"
                              f"{_markdown_of_docstring(segment.docstring or '')}"))
        cells.append(code(f"{_marker(module, 'exercise: ' + segment.name)}\n{body_text}\n", ["exercise"],
                          role="exercise", module=module, function=segment.name))
        if segment.name in tries:
            cells.append(code(tries[segment.name].source, ["demo"], role="try", module=module,
                              function=segment.name))

    cells.append(markdown(
        f"## Check your code\n\nRuns the public tests of `{module}` on the given cell and your exercise "
        "cells as you last executed them."
    ))
    cells.append(code(
        "from course_rl.notebooks import check_notebook_code\n"
        f"passed = check_notebook_code({module!r}, In)", ["check"], role="check", module=module))
    if demo is not None:
        cells.append(markdown("## Demo: your code at work"))
        cells.append(code(demo.source, ["demo"], role="demo", module=module))
    if play is not None:
        cells.append(markdown("## Play with it" + (f"\n\n{play.note}" if play.note else "")))
        cells.append(code(play.source, ["demo"], role="play", module=module))

    # Cell ids from the module, the place and the source, not nbformat's random ones: a notebook built
    # twice from the same source is the same file (a handout rebuilt into a git template changes nothing).
    import hashlib

    for index, cell in enumerate(cells):
        cell["id"] = hashlib.sha256(f"{module}/{index}/{cell.source}".encode()).hexdigest()[:8]
    notebook = v4.new_notebook(cells=cells)
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    notebook.metadata["language_info"] = {"name": "python"}
    notebook.metadata[META] = {"module": module, "solutions": bool(solutions and path.parent.name == "solutions"),
                               "built_from": _display_source(path), "generated_sha256": cells_digest(notebook)}
    nbformat.validate(notebook)
    return notebook


def cells_digest(notebook) -> str:
    """SHA-256 of the notebook's cells: each cell's type and source, in order (not outputs, counts, ids)."""
    import hashlib
    import json

    cells = [[cell.cell_type, cell.source] for cell in notebook.cells]
    return hashlib.sha256(json.dumps(cells, ensure_ascii=False).encode("utf-8")).hexdigest()


def edited_since_built(path: Path) -> str | None:
    """Why the notebook at ``path`` must not be overwritten (edited, or not one of ours), or None if it may be."""
    import nbformat

    try:
        notebook = nbformat.read(str(path), as_version=4)
    except Exception:  # not JSON, not a notebook: someone's file, not ours to replace
        return "it is not a notebook this command wrote (it cannot be read as one)"
    stored = dict(notebook.metadata.get(META) or {}).get("generated_sha256")
    if stored is None:
        return "it does not carry the fingerprint of a generated notebook (written by hand or by an older version)"
    if stored != cells_digest(notebook):
        return "you edited it since it was built"
    return None


def notebook_for_module(module: str, *, solutions: bool = False, course: str | Path | None = None) -> bytes:
    """The notebook file of ``module`` as bytes (what ``course-rl handout`` writes)."""
    import nbformat

    return (nbformat.writes(build_notebook(module, solutions=solutions, course=course)) + "\n").encode("utf-8")


# ------------------------------------------------------------------ checking
_MARKER_RE = re.compile(r"^# \[(?P<module>[a-z_]+)\] (?P<what>given code|exercise: (?P<name>\w+))")


def collect_module_source(module: str, history: Iterable[str]) -> str:
    """``<module>.py`` as executed in the notebook: the last run of each marked cell, in notebook order.

    ``history`` is IPython's ``In`` (a list of the executed cells' sources).
    The given cell comes first, then the exercise cells in the order they were
    first run.  Raises ValueError when the given cell was never run.
    """
    latest: dict[str, str] = {}
    order: list[str] = []
    for cell in history:
        match = _MARKER_RE.match(cell or "")
        if match is None or match["module"] != module:
            continue
        key = match["what"]
        if key not in latest:
            order.append(key)
        latest[key] = cell
    if "given code" not in latest:
        raise ValueError("run the given-code cell of this notebook "
                         f"(it starts with '{_marker(module, 'given code')}') first")
    keys = ["given code"] + [k for k in order if k != "given code"]
    return "\n\n".join(latest[k].rstrip() for k in keys) + "\n"


def _cell_spans(source: str) -> list[tuple[int, int, str]]:
    """(first line, last line, cell label) of each marked cell in a collected module source."""
    spans: list[tuple[int, int, str]] = []
    lines = source.splitlines()
    for number, line in enumerate(lines, 1):
        match = _MARKER_RE.match(line)
        if match:
            if spans:
                spans[-1] = (spans[-1][0], number - 1, spans[-1][2])
            spans.append((number, len(lines), match["what"]))
    return spans


def _in_notebook_words(text: str, module: str, folder: str, source: str) -> str:
    """The check's report with the temp file named as what it is: cells of this notebook."""
    spans = _cell_spans(source)

    def cell_line(match: re.Match) -> str:
        line = int(match.group(2))
        for first, last, label in spans:
            if first <= line <= last:
                return f"the cell '{label}', line {line - first + 1}"
        return match.group(0)

    text = text.replace(f"{folder}/{module}.py", "this notebook's code")
    text = re.sub(rf"\b({re.escape(module)}\.py has a syntax error at) line (\d+)",
                  lambda m: "the code has a syntax error in " + cell_line(m), text)
    return re.sub(rf"\b({re.escape(module)}\.py),? (?:at )?line (\d+)", cell_line, text)


def check_notebook_code(module: str, history: Iterable[str], *, stream: TextIO | None = None) -> bool:
    """Grade the notebook's code for ``module`` with the public tests; print the report; True if all pass.

    The code is written to ``<tmp>/<module>.py`` and checked by the autograder
    exactly as ``course-rl check <module> --path <tmp>`` does.
    """
    stream = stream or sys.stdout
    source = collect_module_source(module, history)
    with tempfile.TemporaryDirectory(prefix="course_rl_notebook_") as folder:
        (Path(folder) / f"{module}.py").write_text(source, encoding="utf-8")
        result = subprocess.run(
            [sys.executable, "-m", "course_rl.cli", "check", module, "--path", folder],
            capture_output=True, text=True, cwd=str(PROJECT_ROOT),
        )
        stream.write(_in_notebook_words(result.stdout, module, folder, source))
        if result.returncode not in (0, 1) or (result.returncode and not result.stdout.strip()):
            stream.write(_in_notebook_words(result.stderr, module, folder, source))
    if result.returncode == 0:
        stream.write(f"\nAll public tests of {module} pass on the code of this notebook.\n")
    else:
        stream.write(f"\nNot all public tests of {module} pass yet (exit code {result.returncode}).\n")
    stream.flush()
    return result.returncode == 0


# ------------------------------------------------------------------ the command
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="DIR", default="notebooks",
                        help="where to write <module>.ipynb (default: notebooks)")
    parser.add_argument("--solutions", action="store_true",
                        help="fill in the reference solutions (course authors; needs the course repository)")
    parser.add_argument("--course", metavar="DIR", default=None,
                        help="the course repository whose solutions/ the notebooks are built from (default: the "
                             "current directory if it is one, or a parent, else the checkout course-rl runs from; "
                             "without one, from exercises/)")
    parser.add_argument("modules", nargs="*", metavar="MODULE",
                        help=f"modules to build (default: all of {', '.join(MODULES)})")
    parser.add_argument("--force", action="store_true",
                        help="replace notebooks even if they were edited since they were built (their edits are lost)")
    parser.set_defaults(notebooks_parser=parser)


def run(args: argparse.Namespace) -> int:
    parser = args.notebooks_parser
    unknown = [m for m in args.modules if m not in MODULES]
    if unknown:
        parser.error(f"unknown module {unknown[0]!r}; choose from {', '.join(MODULES)}")
    try:
        course = course_repository(args.course) if args.course is not None or args.solutions else None
        sources = {module: source_path(module, args.solutions, course) for module in args.modules or MODULES}
    except (ImplementationError, FileNotFoundError) as problem:
        parser.error(str(problem))
    missing = [path for path in sources.values() if not path.is_file()]
    if missing:
        parser.error(f"{missing[0]} not found: no solutions or exercises to build the notebooks from "
                     "(run this in the course repository or a handout, or pass --course DIR)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as problem:  # e.g. under /proc, or a read-only place
        parser.error(f"--out {out}: cannot create the folder ({problem.strerror or problem})")
    status = 0
    for module, path in sources.items():
        target = out / f"{module}.ipynb"
        why = edited_since_built(target) if target.exists() and not args.force else None
        if why is not None:
            sys.stderr.write(f"not overwritten: {target} ({why}; --force replaces it, --out DIR writes elsewhere)\n")
            status = 1
            continue
        try:
            content = notebook_for_module(module, solutions=args.solutions, course=course)
        except ValueError as problem:  # NotebookSourceError, MarkerError: file:line and what, one line
            parser.error(str(problem))
        try:
            target.write_bytes(content)
        except OSError as problem:
            parser.error(f"--out {out}: cannot write {target.name} ({problem.strerror or problem})")
        # What the exercise cells hold: the references' solutions, or stubs to fill in.
        kind = "solutions filled in" if args.solutions else "stubs to fill in"
        print(f"wrote {target}  ({kind}, built from {_display_source(path)})")
    return status

