"""`course-rl notebooks`: valid nbformat notebooks built from the single source, executed with nbclient.

The solution notebooks run from top to bottom (try-it cells, the check cell, the
demo cells); the stub notebooks stop at the first function to write with its
NotImplementedError message (the stub's hint).  Each notebook gets its own
kernel; the execution tests take ~2-4 s per notebook.
"""

from __future__ import annotations

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from course_rl import cli, notebooks
from course_rl.build import split_solution
from course_rl.impl import MODULES, PROJECT_ROOT

TIMEOUT = 120  # seconds per cell: far above the slowest (the check cell, ~2 s)


def tags(cell) -> list[str]:
    return list(cell.metadata.get("tags", []))


def execute(notebook) -> None:
    NotebookClient(notebook, timeout=TIMEOUT, kernel_name="python3",
                   resources={"metadata": {"path": str(PROJECT_ROOT)}}).execute()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("notebooks")
    for kind, flag in (("stubs", []), ("solutions", ["--solutions"])):
        assert cli.main(["notebooks", "--out", str(out / kind), *flag]) == 0
    return out


@pytest.mark.parametrize("kind", ["stubs", "solutions"])
def test_every_notebook_is_valid_and_has_the_tagged_cells(built, kind):
    for module in MODULES:
        notebook = nbformat.read(built / kind / f"{module}.ipynb", as_version=4)
        nbformat.validate(notebook)
        all_tags = [tag for cell in notebook.cells for tag in tags(cell)]
        assert all_tags.count("check") == 1 and "demo" in all_tags and all_tags.count("given") == 1
        # One exercise cell per function with a solution block in solutions/<m>.py, and markdown with its docstring.
        source = (PROJECT_ROOT / "solutions" / f"{module}.py").read_text()
        expected = {s.name for s in split_solution(source) if s.has_solution}
        exercise_cells = [c for c in notebook.cells if "exercise" in tags(c)]
        assert {c.metadata["course_rl"]["function"] for c in exercise_cells} == expected
        markdown = "\n".join(c.source for c in notebook.cells if c.cell_type == "markdown")
        for name in expected:
            assert f"## `{name}(" in markdown
        stubbed = ["raise NotImplementedError(" in c.source for c in exercise_cells]
        assert all(stubbed) if kind == "stubs" else not any(stubbed)


def test_notebook_markdown_carries_the_module_docstring(built):
    notebook = nbformat.read(built / "stubs" / "dp.ipynb", as_version=4)
    first = notebook.cells[0]
    assert first.cell_type == "markdown" and first.source.startswith("# `dp`: ")
    assert "Bellman" in first.source


def test_collect_module_source_takes_the_last_run_of_each_marked_cell():
    history = ["", "# [td] given code\nimport numpy as np\n", "print('demo')",
               "# [td] exercise: td0_update\ndef td0_update():\n    return 1\n",
               "# [td] exercise: td0_update\ndef td0_update():\n    return 2\n", "# [mc] given code\nx = 1\n"]
    source = notebooks.collect_module_source("td", history)
    assert "return 2" in source and "return 1" not in source and "demo" not in source and "x = 1" not in source
    assert source.index("import numpy") < source.index("def td0_update")
    with pytest.raises(ValueError, match="given-code cell"):
        notebooks.collect_module_source("dp", history)


def test_solution_notebooks_execute_and_their_check_cells_pass(built):
    """Every solution notebook runs to the end; its check cell reports on the notebook's own code."""
    for module in MODULES:
        notebook = nbformat.read(built / "solutions" / f"{module}.ipynb", as_version=4)
        execute(notebook)
        check = next(c for c in notebook.cells if "check" in tags(c))
        text = "".join(o.get("text", "") for o in check.outputs)
        assert f"All public tests of {module} pass on the code of this notebook." in text, text
        # The closing demo cell draws a picture (not just a figure's text repr).
        demo = next(c for c in notebook.cells if c.metadata.get("course_rl", {}).get("role") == "demo")
        assert any("image/png" in o.get("data", {}) for o in demo.outputs), (module, demo.outputs)


def test_stub_notebooks_stop_at_the_first_function_with_its_message(built):
    for module in MODULES:
        notebook = nbformat.read(built / "stubs" / f"{module}.ipynb", as_version=4)
        first = next(c for c in notebook.cells if "exercise" in tags(c)).metadata["course_rl"]["function"]
        with pytest.raises(CellExecutionError) as failure:
            execute(notebook)
        assert failure.value.ename == "NotImplementedError"
        assert failure.value.evalue.startswith(f"{first}: "), failure.value.evalue


def test_notebooks_command_rejects_an_unknown_module(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["notebooks", "nope"])
    assert exit_.value.code == 2
    assert "unknown module 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("out, words", [
    ("/proc/no-such/notebooks", "cannot create the folder"),  # /proc refuses new folders, even to root
    ("/dev/null", "exists and is not a folder"),
])
def test_notebooks_command_unwritable_out_is_one_line_exit_2(capsys, out, words):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["notebooks", "--out", out, "dp"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--out {out}" in err and words in err, err
