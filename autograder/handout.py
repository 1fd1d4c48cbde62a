"""The student distribution: ``course-rl handout OUT_DIR [--force]``.

Writes a folder a student can use on its own:

* ``course_rl/``    the library (demos, envs, plotting, the CLI);
* ``exercises/``    the stubs, generated from ``solutions/`` by
                    ``course_rl.build.make_stub`` (so they are never stale);
* ``autograder/``   the engine and the *public* tests only: every test
                    marked hidden or after_published is cut out of the test
                    files, and the oracle, the generator of the committed
                    data, the Gradescope and handout builders stay behind;
* ``notebooks/``    the exercise notebooks (``course_rl.notebooks``);
* ``.course-rl/stubs/``  the stubs once more, as handed out: ``course-rl
                    notebooks`` rebuilds the notebooks from them (never from
                    ``exercises/``, where the student's code goes);
* ``README.md``, ``pyproject.toml``  for students (``pip install -e .``).

Never ``solutions/``, never hidden tests, never the oracle; ``course-rl
check`` works inside it (the public tests read their expected values from
committed data, not from the oracle).  A marker file ``.course-rl-handout``
lists what was written, so ``--force`` can replace a previous handout
cleanly; without ``--force`` a non-empty OUT_DIR is refused.
"""

from __future__ import annotations

import argparse
import ast
import json
import shutil
import sys
from pathlib import Path

from course_rl.impl import MODULES

#: The folder holding course_rl/, autograder/, solutions/ (a checkout).
PROJECT_ROOT = Path(__file__).resolve().parent.parent
MARKER = ".course-rl-handout"

#: Paths under autograder/ that never go to students (instructor-only tools, answers).
PRIVATE_IN_AUTOGRADER = (
    "oracle.py",
    "oracle",
    "gradescope.py",
    "gradescope_files",
    "handout.py",
    "cli_grade.py",
    "data/make_expected.py",
)
#: Visibility values that keep a test out of the handout.
HIDDEN_VISIBILITIES = frozenset({"hidden", "after_published", "after_due_date"})

_SKIP_PARTS = {"__pycache__", ".pytest_cache", ".hypothesis", ".ipynb_checkpoints", ".git"}
_SKIP_SUFFIXES = (".pyc", ".pyo")

STUDENT_README = """\
# course-rl: tabular reinforcement learning exercises

Your workbook for the exercises of "RL in a nutshell": dynamic programming,
Monte Carlo, TD(0), Q-learning and SARSA, and REINFORCE, on small MDPs you
can watch.

## Set up (once)

```bash
python3 -m venv .venv && . .venv/bin/activate && pip install -e .
```

(Python >= 3.10.  Without installing: run the commands below as
`python -m course_rl.cli ...` from this folder.)  To work in the notebooks,
install Jupyter with the notebook extra, `pip install -e ".[notebook]"`, then
run `jupyter notebook notebooks/`.

## What to do

1. Open `exercises/<module>.py` ({modules}), or the notebook of the same
   name in `notebooks/`. Each function's docstring gives the math in the
   lecture's notation; replace each `raise NotImplementedError(...)` with
   your code.
2. Check yourself as often as you like:

   ```bash
   course-rl check            # every module
   course-rl check td         # one module
   ```

   Each public test prints pass/fail, its points and, when it fails, the
   smallest failing case, expected vs got, and a hint.
3. Watch your own code at work: `course-rl demo` lists the demos;
   `course-rl demo policy-evaluation --impl exercises` runs one on your code
   (`--method dp`, `mc` or `td` shows one method; a method you have not
   written yet is one line, the others still run; `--step` pauses after
   every sweep or batch of episodes).
4. `course-rl notebooks` rebuilds a notebook you deleted; it never
   overwrites one you edited (it says so; `--force` replaces it).

## Submitting

Upload your `.py` files ({files}), or the notebooks if you worked in them
(a `.py` file wins over a notebook of the same name). A zip of them is fine.
The grader runs these public tests and more hidden ones, on fresh random
cases: passing `course-rl check` is necessary, not sufficient. Write code
that is right for any MDP, not for the cases you see.

Rules: use only the randomness you are given (`rng`, the `env` seeded by the
caller), do not change the MDP or environment you are passed, and keep
prints to a minimum.
"""


class HandoutError(Exception):
    """The handout cannot be written; the message says why in one line."""


# --------------------------------------------------------------------------- the command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out_dir", metavar="OUT_DIR", help="the folder to write the student distribution into")
    parser.add_argument("--force", action="store_true", help="write into OUT_DIR even if it is not empty")


def run(args: argparse.Namespace) -> int:
    try:
        written = write_handout(Path(args.out_dir), force=args.force)
    except HandoutError as error:
        sys.stderr.write(f"course-rl: error: {error}\n")
        return 2
    print(f"wrote the student handout to {args.out_dir} ({len(written)} files; no solutions, no hidden tests)")
    return 0


# --------------------------------------------------------------------------- public tests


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


def public_test_source(source: str, filename: str = "<test>") -> str | None:
    """``source`` without its hidden tests; None if nothing public is left.

    A test (function or class) is hidden when decorated with
    ``@pytest.mark.visibility("hidden" | "after_published" | ...)``, or when the
    file sets ``pytestmark`` to such a mark.  Hidden definitions are cut out
    line by line (decorators included); the rest of the file is unchanged.
    """
    try:
        tree = ast.parse(source, filename=filename)
    except SyntaxError as error:
        raise HandoutError(f"{filename} has a syntax error at line {error.lineno}: {error.msg}") from None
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
        raise HandoutError(f"cutting hidden tests out of {filename} broke it (line {error.lineno})") from None
    return text


# --------------------------------------------------------------------------- the files


def _walk(folder: Path):
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if path.is_dir() or set(relative.parts) & _SKIP_PARTS or path.name.endswith(_SKIP_SUFFIXES):
            continue
        yield relative, path


def _is_private(relative: Path) -> bool:
    text = relative.as_posix()
    return any(text == p or text.startswith(p + "/") for p in PRIVATE_IN_AUTOGRADER)


def planned_files(project_root: Path = PROJECT_ROOT) -> dict[str, bytes]:
    """Every file of the handout: relative path -> content."""
    from course_rl.build import make_stub

    files: dict[str, bytes] = {}
    for relative, path in _walk(project_root / "course_rl"):
        files[f"course_rl/{relative.as_posix()}"] = path.read_bytes()

    # Stubs: generated from the solutions when they are here (never stale), else copied.
    solutions = project_root / "solutions"
    exercises = project_root / "exercises"
    files["exercises/__init__.py"] = (exercises / "__init__.py").read_bytes() if (exercises / "__init__.py").is_file() else b""
    for module in MODULES:
        if (solutions / f"{module}.py").is_file():
            source = (solutions / f"{module}.py").read_text(encoding="utf-8")
            files[f"exercises/{module}.py"] = make_stub(source, f"solutions/{module}.py").encode("utf-8")
        elif (exercises / f"{module}.py").is_file():
            files[f"exercises/{module}.py"] = (exercises / f"{module}.py").read_bytes()
        else:
            raise HandoutError(f"neither solutions/{module}.py nor exercises/{module}.py exists")
        # The stubs as handed out, apart from exercises/ (which the student edits): what
        # `course-rl notebooks` builds the exercise cells from in a handout (course_rl.notebooks).
        files[f".course-rl/stubs/{module}.py"] = files[f"exercises/{module}.py"]

    autograder = project_root / "autograder"
    public_tests = 0
    for relative, path in _walk(autograder):
        if _is_private(relative):
            continue
        name = f"autograder/{relative.as_posix()}"
        if relative.parts[0] == "tests" and relative.name.startswith("test_") and relative.suffix == ".py":
            public = public_test_source(path.read_text(encoding="utf-8"), name)
            if public is None:
                continue
            public_tests += 1
            files[name] = public.encode("utf-8")
        else:
            files[name] = path.read_bytes()
    if public_tests == 0:
        raise HandoutError("autograder/tests holds no public (visible) test; the handout's `course-rl check` would test nothing")

    files["README.md"] = STUDENT_README.format(
        modules=", ".join(MODULES), files=", ".join(f"{m}.py" for m in MODULES)
    ).encode("utf-8")
    files["pyproject.toml"] = _student_pyproject(project_root).encode("utf-8")
    files.update(_notebooks(files))
    return files


def _student_pyproject(project_root: Path) -> str:
    text = (project_root / "pyproject.toml").read_text(encoding="utf-8")
    find = 'include = ["course_rl*", "exercises*", "solutions*", "autograder*"]'
    if find not in text:
        raise HandoutError("pyproject.toml has an unexpected [tool.setuptools.packages.find]; update autograder/handout.py")
    return text.replace(find, 'include = ["course_rl*", "exercises*", "autograder*"]')


def _notebooks(files: dict[str, bytes]) -> dict[str, bytes]:
    """The exercise notebooks, from course_rl.notebooks (empty if it is not there)."""
    try:
        from course_rl import notebooks
    except ModuleNotFoundError:
        return {}
    builder = getattr(notebooks, "notebook_for_module", None) or getattr(notebooks, "build_notebook", None)
    if builder is None:
        return {}
    return {f"notebooks/{module}.ipynb": builder(module) for module in MODULES}


# --------------------------------------------------------------------------- writing


def write_handout(out_dir: Path, *, force: bool = False, project_root: Path = PROJECT_ROOT) -> list[str]:
    """Write the handout into ``out_dir``; return the relative paths written."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise HandoutError(f"{out_dir} exists and is not a folder")
    resolved = out_dir.resolve()
    if resolved == project_root.resolve() or project_root.resolve().is_relative_to(resolved) or (resolved / "solutions").exists():
        raise HandoutError(f"refusing to write a handout into a course checkout ({out_dir})")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise HandoutError(f"{out_dir} is not empty (use --force to write into it)")

    files = planned_files(project_root)
    leaks = [name for name in files if name.split("/")[0] == "solutions"]
    if leaks:  # by construction impossible; a guard for future edits
        raise HandoutError(f"refusing to ship {leaks[0]}")

    out_dir.mkdir(parents=True, exist_ok=True)
    _remove_previous_handout(out_dir)
    for name, data in files.items():
        target = out_dir / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    (out_dir / MARKER).write_text(json.dumps(sorted(files), indent=1) + "\n", encoding="utf-8")
    return sorted(files)


def _remove_previous_handout(out_dir: Path) -> None:
    """With --force: delete what an earlier handout wrote (listed in its marker), nothing else."""
    marker = out_dir / MARKER
    if not marker.is_file():
        return
    try:
        names = json.loads(marker.read_text(encoding="utf-8"))
    except ValueError:
        return
    for name in names:
        target = (out_dir / str(name)).resolve()
        if target.is_relative_to(out_dir.resolve()) and target.is_file():
            target.unlink()
    # Empty folders left behind by the files above.
    for folder in sorted({(out_dir / str(n)).parent for n in names}, key=lambda p: -len(p.parts)):
        while folder != out_dir and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()
            folder = folder.parent
    shutil.rmtree(out_dir / "__pycache__", ignore_errors=True)
