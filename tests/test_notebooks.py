"""`course-rl notebooks`: valid nbformat notebooks built from the single source, executed with nbclient.

The solution notebooks run from top to bottom (try-it cells, the check cell, the
demo cells); the stub notebooks stop at the first function to write with its
NotImplementedError message (the stub's hint).  Each notebook gets its own
kernel; the execution tests take ~2-4 s per notebook.
"""

from __future__ import annotations

import shutil
from pathlib import Path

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


# ------------------------------------------------------------------ rebuilding: never over the student's edits
def _notebooks_cli(capsys, *argv):
    try:
        code = cli.main(["notebooks", *argv])
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_rebuild_never_overwrites_an_edited_notebook(capsys, tmp_path):
    out = tmp_path / "nb"
    assert _notebooks_cli(capsys, "--out", str(out))[0] == 0
    # Running a notebook (outputs, execution counts) is not editing it: those are rebuilt.
    ran = nbformat.read(out / "td.ipynb", as_version=4)
    for cell in ran.cells:
        if cell.cell_type == "code":
            cell.execution_count = 1
            cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text="hello\n")]
    nbformat.write(ran, out / "td.ipynb")
    # An edited exercise cell is the student's work.
    edited = nbformat.read(out / "dp.ipynb", as_version=4)
    cell = next(c for c in edited.cells if "exercise" in tags(c))
    cell.source = cell.source.replace("raise NotImplementedError(", "return None  # mine (")
    nbformat.write(edited, out / "dp.ipynb")
    mine = (out / "dp.ipynb").read_bytes()
    (out / "mc.ipynb").write_text("my notes, not a notebook")

    code, stdout, stderr = _notebooks_cli(capsys, "--out", str(out))
    assert code == 1
    assert stderr.splitlines() == [
        f"not overwritten: {out / name} ({why}; --force replaces it, --out DIR writes elsewhere)"
        for name, why in (("dp.ipynb", "you edited it since it was built"),
                          ("mc.ipynb", "it is not a notebook this command wrote (it cannot be read as one)"))]
    assert (out / "dp.ipynb").read_bytes() == mine and (out / "mc.ipynb").read_text() == "my notes, not a notebook"
    assert f"wrote {out / 'td.ipynb'}" in stdout and not nbformat.read(out / "td.ipynb", as_version=4).cells[3].get(
        "outputs")  # rebuilt: fresh, no outputs
    # --force replaces them with the fresh build.
    assert _notebooks_cli(capsys, "--out", str(out), "--force", "dp", "mc")[0] == 0
    rebuilt = nbformat.read(out / "dp.ipynb", as_version=4)
    assert notebooks.cells_digest(rebuilt) == notebooks.cells_digest(notebooks.build_notebook("dp"))  # (ids are random)
    assert notebooks.edited_since_built(out / "dp.ipynb") is None


def test_the_fingerprint_is_of_the_cells_as_generated():
    notebook = notebooks.build_notebook("td")
    stored = notebook.metadata["course_rl"]["generated_sha256"]
    assert stored == notebooks.cells_digest(notebook)
    notebook.cells[0].source += " "
    assert notebooks.cells_digest(notebook) != stored


def test_the_cli_says_what_the_cells_hold_and_where_they_come_from(capsys, tmp_path):
    code, stdout, _ = _notebooks_cli(capsys, "--out", str(tmp_path / "s"), "dp")
    wrote = f"wrote {tmp_path / 's' / 'dp.ipynb'}  (stubs to fill in, built from solutions/dp.py)\n"
    assert code == 0 and stdout == wrote
    code, stdout, _ = _notebooks_cli(capsys, "--out", str(tmp_path / "r"), "--solutions", "dp")
    assert code == 0 and "(solutions filled in, built from solutions/dp.py)" in stdout


@pytest.fixture(scope="module")
def handout(tmp_path_factory):
    from autograder.handout import write_handout

    out = tmp_path_factory.mktemp("handout") / "course"
    write_handout(out)
    return out


def _in_handout(handout: Path, *argv: str):
    """``python -S -m course_rl.cli ...`` inside the handout: its own course_rl, no checkout behind it."""
    import os
    import subprocess
    import sys
    import sysconfig

    env = {k: v for k, v in os.environ.items() if not k.startswith("COURSE_RL_")}
    env["PYTHONPATH"] = os.pathsep.join([str(handout), sysconfig.get_paths()["purelib"],
                                         sysconfig.get_paths()["platlib"]])
    return subprocess.run([sys.executable, "-S", "-m", "course_rl.cli", *argv], cwd=handout, env=env,
                          capture_output=True, text=True, timeout=120)


def test_in_a_handout_the_exercise_cells_come_from_the_stubs_as_handed_out(handout, tmp_path):
    """The student wrote exercises/dp.py: a rebuilt notebook still has every exercise cell, as a stub."""
    shutil.copy(PROJECT_ROOT / "solutions" / "dp.py", handout / "exercises" / "dp.py")
    result = _in_handout(handout, "notebooks", "--out", str(tmp_path / "fresh"), "dp")
    assert result.returncode == 0, result.stderr
    assert result.stdout == (f"wrote {tmp_path / 'fresh' / 'dp.ipynb'}  "
                             "(stubs to fill in, built from .course-rl/stubs/dp.py)\n")
    notebook = nbformat.read(tmp_path / "fresh" / "dp.ipynb", as_version=4)
    expected = {s.name for s in split_solution((PROJECT_ROOT / "solutions" / "dp.py").read_text()) if s.has_solution}
    cells = [c for c in notebook.cells if "exercise" in tags(c)]
    assert {c.metadata["course_rl"]["function"] for c in cells} == expected
    assert all("raise NotImplementedError(" in c.source for c in cells)


def test_in_a_handout_the_shipped_notebooks_are_rebuilt_unless_edited(handout):
    """The handout's own notebooks/ carry the fingerprint: an untouched one is rebuilt, an edited one kept."""
    path = handout / "notebooks" / "mc.ipynb"
    notebook = nbformat.read(path, as_version=4)
    notebook.cells.append(nbformat.v4.new_markdown_cell("my notes"))
    nbformat.write(notebook, path)
    result = _in_handout(handout, "notebooks", "mc", "td")
    assert result.returncode == 1
    assert result.stderr == ("not overwritten: notebooks/mc.ipynb (you edited it since it was built; "
                             "--force replaces it, --out DIR writes elsewhere)\n")
    assert "my notes" in path.read_text() and "wrote notebooks/td.ipynb" in result.stdout


def test_without_a_source_the_notebooks_command_says_so_in_one_line(handout, tmp_path):
    """No solutions/ and no .course-rl/stubs/: one line (exercises/ is the student's code, never the source)."""
    bare = tmp_path / "bare"
    shutil.copytree(handout, bare, ignore=shutil.ignore_patterns(".course-rl"))
    result = _in_handout(bare, "notebooks", "--out", str(tmp_path / "x"), "td")
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "no source for the td notebook" in result.stderr
    assert "exercises/td.py holds your own code, so it is not used" in result.stderr


# ------------------------------------------------------------------ the demo cells' figures
def _demo_figures(module: str) -> list:
    """The figures of the solution notebook's cells, run in this process (pyplot's Agg backend).

    Every code cell but the check cell (which runs the grader in a subprocess);
    IPython magics dropped; ``plt.show()`` and ``display(fig)`` collect the figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []

    def show(*args, **kwargs):
        figures.append(plt.gcf())
        plt.figure()

    namespace = {"__name__": "__main__", "display": figures.append}
    original = plt.show
    plt.show = show
    try:
        for cell in notebooks.build_notebook(module, solutions=True).cells:
            if cell.cell_type != "code" or "check" in tags(cell):
                continue
            code = "\n".join(line for line in cell.source.splitlines() if not line.lstrip().startswith("%"))
            exec(compile(code, f"<{module}.ipynb cell>", "exec"), namespace)
    finally:
        plt.show = original
        plt.close("all")
    return figures


@pytest.mark.parametrize("module", MODULES)
def test_demo_cell_figures_are_labelled_and_keep_their_text_on_the_canvas(module, capsys):
    import figure_checks

    figures = _demo_figures(module)
    capsys.readouterr()  # the try-it cells' prints
    assert len(figures) == 1
    fig = figures[0]
    assert figure_checks.problems(fig) == []
    for ax in fig.axes:
        if ax.get_lines():  # a curve panel: both axes named, no "1 episodes"
            assert ax.get_xlabel() and ax.get_ylabel(), module
            legend = ax.get_legend()
            labels = [t.get_text() for t in legend.get_texts()] if legend else []
            assert not [label for label in labels if label.startswith("after 1 episodes")], labels


def test_the_handout_readme_says_how_to_get_jupyter_and_the_extra_exists(handout):
    """`jupyter notebook` is not a dependency: the README points to the extra that installs it."""
    readme = (handout / "README.md").read_text()
    assert 'pip install -e ".[notebook]"' in readme and "jupyter notebook" in readme
    assert "--method" in readme  # where the demo is introduced
    pyproject = (PROJECT_ROOT / "pyproject.toml").read_text()
    extras = pyproject.split("[project.optional-dependencies]", 1)[1].split("\n[", 1)[0]
    notebook = extras.split("notebook = [", 1)[1].split("]", 1)[0]
    assert '"notebook>=7"' in notebook and '"ipykernel' in notebook
    # The handout's own pyproject (the student installs that one) has the extra too.
    assert "notebook = [" in (handout / "pyproject.toml").read_text()
