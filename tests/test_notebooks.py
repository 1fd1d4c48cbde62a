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
        assert failure.value.evalue.startswith((f"{first}: ", f"{first}.")), failure.value.evalue  # a class: C.method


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
    assert notebooks.cells_digest(rebuilt) == notebooks.cells_digest(notebooks.build_notebook("dp"))
    assert notebooks.edited_since_built(out / "dp.ipynb") is None


def test_the_fingerprint_is_of_the_cells_as_generated():
    notebook = notebooks.build_notebook("td")
    stored = notebook.metadata["course_rl"]["generated_sha256"]
    assert stored == notebooks.cells_digest(notebook)
    notebook.cells[0].source += " "
    assert notebooks.cells_digest(notebook) != stored


def test_a_notebook_built_twice_is_the_same_file():
    """Cell ids come from the module and the cells, not at random: a handout rebuilt with `--force` into a git
    template shows no change where nothing changed (docs/INSTRUCTORS.md, section 3)."""
    from course_rl.notebooks import notebook_for_module

    for module in MODULES:
        first = notebook_for_module(module)
        assert notebook_for_module(module) == first, module
        ids = [cell["id"] for cell in nbformat.reads(first.decode("utf-8"), as_version=4).cells]
        assert len(set(ids)) == len(ids), module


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

    Every code cell but the check cell (which runs the grader in a subprocess),
    as plain Python (the cells are the solution file's ``__main__`` block: no
    magics, no ``display``); ``plt.show()`` collects the figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []

    def show(*args, **kwargs):
        figures.append(plt.gcf())
        plt.figure()

    namespace = {"__name__": "__main__"}
    original = plt.show
    plt.show = show
    try:
        for cell in notebooks.build_notebook(module, solutions=True).cells:
            if cell.cell_type != "code" or "check" in tags(cell):
                continue
            exec(compile(cell.source, f"<{module}.ipynb cell>", "exec"), namespace)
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


# ------------------------------------------------------------------ the cells' source: the __main__ block
def _roles(notebook) -> list[tuple[str | None, str | None]]:
    """(role, function) of each code cell, in order."""
    return [(c.metadata.get("course_rl", {}).get("role"), c.metadata.get("course_rl", {}).get("function"))
            for c in notebook.cells if c.cell_type == "code"]


#: The modules whose notebooks end with a "play with it" cell (the grid-world lab), after the demo.
PLAYED = ("dp", "td", "q_learning")


@pytest.mark.parametrize("solutions", [False, True])
@pytest.mark.parametrize("module", MODULES)
def test_each_exercise_cell_is_followed_by_its_one_try_cell(module, solutions):
    """Given, set-up, then (exercise f, try f) pairs, the check, the demo (and play): one try cell per exercise,
    right after it."""
    roles = _roles(notebooks.build_notebook(module, solutions=solutions))
    if module in PLAYED:
        assert roles[-1] == ("play", None)
        roles = roles[:-1]
    assert roles[:2] == [("given", None), ("setup", None)] and roles[-2:] == [("check", None), ("demo", None)]
    pairs = roles[2:-2]
    exercises = [function for role, function in pairs[0::2]]
    assert pairs == [pair for name in exercises for pair in (("exercise", name), ("try", name))]
    source = (PROJECT_ROOT / "solutions" / f"{module}.py").read_text()
    assert sorted(exercises) == sorted(s.name for s in split_solution(source) if s.has_solution)


@pytest.mark.parametrize("module", MODULES)
def test_the_block_runs_its_sections_in_the_notebooks_order(module):
    """The script (``python solutions/<m>.py``) and the notebook run the same cells in the same order."""
    path = PROJECT_ROOT / "solutions" / f"{module}.py"
    segments = split_solution(path.read_text(), str(path))
    exercises = [s.name for s in segments if s.has_solution]
    sections = notebooks.notebook_sections(segments, exercises, str(path))
    in_block = [(s.kind, s.function) for s in sections]
    in_notebook = [(role, function) for role, function in _roles(notebooks.build_notebook(module, solutions=True))
                   if role in ("setup", "try", "demo", "play")]
    assert in_block == in_notebook
    # Each cell is its section of the block, dedented: it compiles as a module of its own.
    cells = {(role, function): c.source for c, (role, function)
             in zip([c for c in notebooks.build_notebook(module).cells if c.cell_type == "code"],
                    _roles(notebooks.build_notebook(module)))}
    for section in sections:
        assert cells[section.kind, section.function] == section.source
        assert bool(section.note) == (section.kind == "play")  # only a play section's comments become markdown
        compile(section.source, f"{module} {section.kind}", "exec")
        assert not section.source.startswith((" ", "\n")) and not section.source.endswith("\n")


@pytest.mark.parametrize("module", MODULES)
def test_the_solution_and_the_stub_run_as_scripts(module):
    """``python solutions/<m>.py`` runs set-up, try-its and demo (exit 0); the stub stops at its first function.

    ``MPLBACKEND=Agg``: the demo's ``plt.show()`` draws nowhere.  A guard
    timeout only (each run takes well under a second on an idle machine).
    """
    import os
    import subprocess
    import sys

    env = {**os.environ, "MPLBACKEND": "Agg"}
    ran = subprocess.run([sys.executable, str(PROJECT_ROOT / "solutions" / f"{module}.py")], capture_output=True,
                         text=True, env=env, cwd=PROJECT_ROOT, timeout=120)
    assert ran.returncode == 0 and ran.stderr == "", ran.stderr
    tries = [f for role, f in _roles(notebooks.build_notebook(module, solutions=True)) if role == "try"]
    assert len(ran.stdout.splitlines()) >= len(tries), ran.stdout  # every try-it prints (one line at least)
    stub = subprocess.run([sys.executable, str(PROJECT_ROOT / "exercises" / f"{module}.py")], capture_output=True,
                          text=True, env=env, cwd=PROJECT_ROOT, timeout=120)
    last = stub.stderr.strip().splitlines()[-1]
    stopped_at = (f"NotImplementedError: {tries[0]}: ", f"NotImplementedError: {tries[0]}.")  # a class: C.m
    assert stub.returncode == 1 and last.startswith(stopped_at), stub.stderr


def _course_with(tmp_path: Path, module: str, source: str) -> Path:
    """A course repository in ``tmp_path`` whose solutions/<module>.py is ``source`` (the grader's tests beside)."""
    course = tmp_path / "course"
    (course / "solutions").mkdir(parents=True)
    (course / "autograder" / "tests").mkdir(parents=True)
    (course / "solutions" / f"{module}.py").write_text(source)
    return course


def _without_block(source: str) -> str:
    main = next(s for s in split_solution(source) if s.kind == "main")
    return source[:source.index(main.source)].rstrip("\n") + "\n"


def test_a_module_without_the_block_gets_no_setup_try_or_demo_cells(tmp_path):
    """A new module need not write notebook cells: without the __main__ block its notebook simply has none."""
    module = MODULES[0]
    source = _without_block((PROJECT_ROOT / "solutions" / f"{module}.py").read_text())
    notebook = notebooks.build_notebook(module, course=_course_with(tmp_path, module, source))
    roles = [role for role, _ in _roles(notebook)]
    assert roles[0] == "given" and roles[-1] == "check" and set(roles) == {"given", "exercise", "check"}
    how = notebook.cells[1].source
    assert "tries it" not in how and "4. The demo cells" not in how and "3. Run the **check** cell" in how
    # The rest is the notebook with the block, less those cells.
    full = notebooks.build_notebook(module)
    kept = [c.source for c in full.cells
            if c.metadata.get("course_rl", {}).get("role") not in ("setup", "try", "demo", "play")
            and c.source != "## Demo: your code at work" and not c.source.startswith("## Play with it")]
    assert [c.source for c in notebook.cells][2:] == kept[2:]


def test_the_title_is_the_docstrings_first_line():
    for module in MODULES:
        source = (PROJECT_ROOT / "solutions" / f"{module}.py").read_text()
        first_line = split_solution(source)[0].docstring.splitlines()[0]
        assert notebooks.build_notebook(module).cells[0].source.startswith(f"# `{module}`: {first_line}\n\n")


_TD = (PROJECT_ROOT / "solutions" / "td.py").read_text()
_TD_BLOCK = next(s for s in split_solution(_TD) if s.kind == "main")


# (old text, new text) of td.py; the line the error names: the last line starting with `at` in the edited file.
@pytest.mark.parametrize("edit, at, words", [
    (("# %% try td0_update", "# %% tri td0_update"), "# %% tri", "unknown notebook section '# %% tri td0_update'"),
    (("# %% demo", "# %% demo please"), "# %% demo please", "unknown notebook section"),
    (("# %% try td0_update", "# %% try _check_policy_for_env"), "# %% try _check",
     "_check_policy_for_env is not an exercise function of this file (those are: td0_update, td0_policy_evaluation)"),
    (("# %% try td0_policy_evaluation", "# %% try td0_update"), "# %% try td0_update",
     "'# %% try td0_update' given twice (first at line"),
    (("    # %% try td0_update\n", "    # %% setup\n"), "# %% setup", "'# %% setup' given twice"),
    (("    # %% setup\n", "    # %% try td0_update\n    V = 0\n    # %% setup\n"), "# %% setup",
     "'# %% setup' must be the first section"),
    (("    # %% demo\n", "    # %% setup\n"), "# %% setup", "'# %% setup' given twice"),
    (("    # %% try td0_policy_evaluation\n", "    # %% demo\n    x = 1\n    # %% try td0_policy_evaluation\n"),
     "x = 1", "'# %% demo' must be the last section"),
    (("    # %% setup\n", "    import os\n    # %% setup\n"), "import os", "code before the first '# %%' line"),
    (("    # %% try td0_update\n", "    # %% try td0_update\n    # %% try td0_policy_evaluation\n"),
     "# %% try td0_update", "'# %% try td0_update' is empty"),
    (("    # %% demo\n", "    if True:\n        # %% demo\n        pass\n"), "# %% demo",
     "'# %% demo' is not at the block's indentation"),
    (("    # %% demo\n", "    pass  # %% demo\n"), "pass  # %% demo", "after code"),
    (("    # %% demo\n", "    # %% play\n    x = 1\n    # %% demo\n"), "x = 1", "'# %% play' must be the last section"),
    (('    from course_rl.lab import open_lab\n    lab = open_lab(globals(), "td", env_id="PolicyEvaluation-v0", '
      'algorithm="td0")\n', ""), "# %% play", "'# %% play' is empty"),
    (("    # %% demo\n", "    # %% play please\n    x = 1\n    # %% demo\n"), "# %% play please",
     "unknown notebook section '# %% play please': write '# %% setup', '# %% try <function>', '# %% demo' or "
     "'# %% play'"),
    ((_TD_BLOCK.source, _TD_BLOCK.source + "\nx = 1\n"), "x = 1", "code after the if __name__"),
    ((_TD_BLOCK.source, _TD_BLOCK.source + '\nif __name__ == "__main__":\n    pass\n'), 'if __name__ == "__main__"',
     "a second if __name__"),
])
def test_a_bad_block_is_a_one_line_error_naming_file_and_line(tmp_path, capsys, edit, at, words):
    old, new = edit
    assert _TD.count(old) == 1
    source = _TD.replace(old, new)
    course = _course_with(tmp_path, "td", source)
    path = course / "solutions" / "td.py"
    line = [n for n, text in enumerate(source.splitlines(), 1) if text.strip().startswith(at)][-1]
    if "must be the last" in words:
        line -= 1  # the inserted section's own '# %%' line, just above its code
    with pytest.raises(notebooks.NotebookSourceError) as error:
        notebooks.build_notebook("td", course=course)
    message = str(error.value)
    assert message.startswith(f"{path}:{line}: ") and words in message and "\n" not in message, message
    # The command says it in one line (exit 2) and writes nothing.
    code, stdout, stderr = _notebooks_cli(capsys, "--course", str(course), "--out", str(tmp_path / "nb"), "td")
    assert code == 2 and stdout == "" and stderr.count("\n") == 1 and message in stderr, stderr
    assert not (tmp_path / "nb" / "td.ipynb").exists()


def test_the_grader_reads_a_py_with_the_block_without_running_it(tmp_path):
    """The block runs as a script only: importing the module (as the grader does) runs none of it."""
    from autograder.submission import prepare_submission

    (tmp_path / "sub").mkdir()
    bomb = _TD.replace("    # %% setup\n", "    # %% setup\n    raise SystemExit('the block ran on import')\n")
    assert bomb.count("the block ran on import") == 1
    (tmp_path / "sub" / "td.py").write_text(bomb)
    info = prepare_submission(tmp_path / "sub", tmp_path / "out")
    assert info.modules == ["td"] and not info.errors
    from course_rl.impl import load_module

    td = load_module(str(tmp_path / "out"), "td")
    assert td.td0_update.__name__ == "td0_update"


def _with_reference_pasted(notebook, module: str):
    """The notebook with each exercise cell's stub replaced by the reference function (its marker line kept) and
    the check cell left out (test_solution_notebooks_execute_and_their_check_cells_pass runs those)."""
    functions = {s.name: s.source.strip("\n")
                 for s in split_solution((PROJECT_ROOT / "solutions" / f"{module}.py").read_text(encoding="utf-8"))
                 if s.has_solution}
    cells = []
    for cell in notebook.cells:
        if "check" in tags(cell):
            continue
        if "exercise" in tags(cell):
            marker = cell.source.splitlines()[0]
            cell.source = f"{marker}\n{functions[cell.metadata['course_rl']['function']]}\n"
        cells.append(cell)
    notebook.cells = cells
    return notebook


def _exercise_order(notebook) -> list[str]:
    return [c.metadata["course_rl"]["function"] for c in notebook.cells if "exercise" in tags(c)]


def test_stub_notebooks_run_top_to_bottom_once_written(built):
    """A student who writes every function in its cell and runs the notebook top to bottom meets no NameError:
    each try-it cell comes after every function it needs (dp: q_from_v before bellman_expectation_backup, whose
    hint says to use it).  The stub notebooks as shipped, with the reference pasted into each exercise cell."""
    for module in MODULES:
        notebook = nbformat.read(built / "stubs" / f"{module}.ipynb", as_version=4)
        if module == "dp":
            order = _exercise_order(notebook)
            assert order.index("q_from_v") < order.index("bellman_expectation_backup"), order
        execute(_with_reference_pasted(notebook, module))  # raises CellExecutionError on the first failing cell


def test_notebooks_rebuilt_in_a_handout_keep_the_shipped_order(built, handout, monkeypatch):
    """`course-rl notebooks` in a handout builds from the stubs as handed out, whose bodies call nothing, so the
    order there is the file's own: it must be the order of the shipped notebooks (which the test above runs)."""
    monkeypatch.chdir(handout)
    for module in MODULES:
        rebuilt = nbformat.reads(notebooks.notebook_for_module(module, course=handout).decode("utf-8"), as_version=4)
        assert rebuilt.metadata["course_rl"]["built_from"].startswith(".course-rl/stubs"), rebuilt.metadata
        shipped = nbformat.read(built / "stubs" / f"{module}.ipynb", as_version=4)
        assert _exercise_order(rebuilt) == _exercise_order(shipped), module


@pytest.mark.parametrize("solutions", [False, True])
@pytest.mark.parametrize("module", PLAYED)
def test_the_lab_notebooks_end_with_a_play_cell_after_its_markdown(module, solutions):
    """dp, td, q_learning: the last code cell is the play cell (the lab on the notebook's own functions), the
    last cell of all, with its "Play with it" markdown just before it and the demo cell before that."""
    notebook = notebooks.build_notebook(module, solutions=solutions)
    *_, demo, note, play = notebook.cells
    assert play.metadata["course_rl"]["role"] == "play" and tags(play) == ["demo"]  # the grader skips it
    assert play.source.splitlines()[0] == "from course_rl.lab import open_lab"
    assert play.source.splitlines()[-1].startswith(f'lab = open_lab(globals(), "{module}", env_id=')
    assert note.cell_type == "markdown" and note.source.startswith("## Play with it\n\nThe grid-world lab on your ")
    assert "#" not in note.source.split("\n", 1)[1] and "open_lab" not in demo.source
    assert demo.metadata["course_rl"]["role"] == "demo"
    assert [c for c in notebook.cells if c.cell_type == "code"][-1] is play


@pytest.mark.parametrize("module", PLAYED)
def test_a_new_play_cell_keeps_the_ids_of_the_cells_before_it(module):
    """Cell ids come from (module, place, source): a section added at the end changes no earlier cell's id."""
    notebook = notebooks.build_notebook(module)
    path = PROJECT_ROOT / "solutions" / f"{module}.py"
    source = path.read_text()
    play_at = source.index("    # %% play\n")
    without = source[:play_at].rstrip("\n") + "\n"
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        course = Path(folder)
        (course / "solutions").mkdir()
        (course / "autograder" / "tests").mkdir(parents=True)
        (course / "solutions" / f"{module}.py").write_text(without)
        before = notebooks.build_notebook(module, course=course)
    assert [c["id"] for c in notebook.cells[:-2]] == [c["id"] for c in before.cells]
