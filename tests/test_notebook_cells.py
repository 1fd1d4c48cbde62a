"""A notebook is graded even when one of its cells needs a person or fails at grading time (issue 20, part 6).

A cell calling ``input()`` (or getpass, breakpoint, reading sys.stdin) at its
top level is left out with a warning naming the notebook, the cell and the
line; any other top-level statement that raises while the module is imported
skips the rest of its run of statements with a line naming the notebook, the
cell and the line, and the exercise functions are still there to grade.
"""

from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import nbformat

from autograder.submission import prepare_submission

PROJECT = Path(__file__).resolve().parent.parent


def _notebook(cells: list[str]) -> str:
    nb = nbformat.v4.new_notebook()
    nb.cells.append(nbformat.v4.new_markdown_cell("# TD(0)"))
    nb.cells.extend(nbformat.v4.new_code_cell(source) for source in cells)
    return nbformat.writes(nb)


def _import(info, module: str) -> tuple[dict, str]:
    """The prepared module run as the worker imports it (stdin at EOF): (its namespace, what it wrote)."""
    namespace: dict = {"__name__": f"prepared_{module}"}
    path = info.folder / f"{module}.py"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        exec(compile(path.read_bytes(), str(path), "exec"), namespace)
    return namespace, out.getvalue()


def test_a_cell_waiting_for_input_is_left_out_with_a_warning(tmp_path):
    path = tmp_path / "td.ipynb"
    path.write_text(_notebook([
        "import numpy as np",
        "def td0_update(V, s, r, s_next, terminated, alpha, gamma):\n    return 1.0",
        "alpha = 0.1\nname = input('your name? ')\nprint('hello', name)",
        "def later():\n    return input('asked only when called')",  # inside a function: kept
    ]))
    info = prepare_submission(path, tmp_path / "prepared")
    assert info.modules == ["td"]
    assert [w for w in info.warnings if "waits for a person" in w] == [
        "td.ipynb: cell 4 waits for a person at line 2 (input()): nobody answers during grading, so the cell "
        "was left out (keep such calls out of the cells that define your functions)"]
    namespace, _ = _import(info, "td")
    assert namespace["td0_update"](None, 0, 0, 0, False, 0, 0) == 1.0 and "later" in namespace
    assert "alpha" not in namespace


def test_a_cell_that_raises_at_import_is_skipped_and_named_with_its_line(tmp_path):
    path = tmp_path / "td.ipynb"
    path.write_text(_notebook([
        'TEXT = """two\nlines"""\nV = load_my_results()\nassert False',  # NameError at line 3 of cell 2
        "def td0_update(V, s, r, s_next, terminated, alpha, gamma):\n"
        '    """A docstring\n    over two lines."""\n    return 2.0\n'
        "x = 1 / 0\n"
        "def td0_policy_evaluation(env, policy, gamma, alpha, num_episodes, rng):\n    return TEXT",
    ]))
    info = prepare_submission(path, tmp_path / "prepared")
    namespace, output = _import(info, "td")
    assert namespace["td0_update"](None, 0, 0, 0, False, 0, 0) == 2.0
    assert namespace["td0_update"].__doc__ == "A docstring\n    over two lines."  # the string's text unchanged
    assert namespace["td0_policy_evaluation"](None, None, 0, 0, 0, None) == "two\nlines"
    assert output.splitlines() == [
        "td.ipynb: cell 2 raised NameError: name 'load_my_results' is not defined at line 3 of the cell while "
        "the module was imported; the rest of the cell was left out",
        "td.ipynb: cell 3 raised ZeroDivisionError: division by zero at line 5 of the cell while the module was "
        "imported; the rest of the cell was left out"]
    source = (info.folder / "td.py").read_text()
    assert "\ndef td0_update(" in source and "\ndef td0_policy_evaluation(" in source  # still top-level defs


def test_a_notebook_with_an_input_cell_gets_full_marks(tmp_path):
    """The issue's case: a correct td notebook plus a cell calling input() scored 0; now it is graded."""
    solution = (PROJECT / "solutions" / "td.py").read_text(encoding="utf-8")
    path = tmp_path / "td.ipynb"
    path.write_text(_notebook([solution, "answer = input('continue? ')"]))
    result = subprocess.run([sys.executable, "-c", "import sys; from course_rl.cli import main; "
                             "sys.exit(main(sys.argv[1:]))", "grade", str(path), "-q"],
                            capture_output=True, text=True, timeout=600, cwd=PROJECT)
    output = result.stdout + result.stderr
    assert re.search(r"^\s+td\s+20\.00\s+20\s+1/1$", output, re.MULTILINE), output[-3000:]
