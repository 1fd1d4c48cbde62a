"""The differential battery (issue 11): correct code, written the way students write it, gets full marks
however it is packaged and wherever it is graded.

Each case is a correct submission built at test time from today's references in ``solutions/`` (so nothing
near-copied is committed and nothing goes stale), dressed up as students do: plotting and stdlib imports, a
helper file of their own, CRLF and a BOM, a ``__main__`` block, a notebook with extra cells and magics, the
untouched stub next to a worked notebook, zips from Windows (PowerShell's backslashes, Explorer's DOS
attributes) and macOS (``__MACOSX/``, ``._`` AppleDouble files, ``.DS_Store``), a browser-renamed upload.

All cases are graded in ONE ``course-rl grade --jobs 2`` run (as root here: the way CI, Gradescope and
many instructors run it), and each is checked with ``course-rl check <its modules>`` as an unprivileged
user (uid 65534), as a student does on their own machine.  Both must give full marks on the modules the
case concerns, with identical per-test verdicts (names, pass/fail, points).

The unprivileged run needs an interpreter and a course-rl installation it can read.  A student's machine
has them; here the interpreters live under ``/root`` (mode 0700), and this checkout with its virtual
environment may lie anywhere: in a ``mktemp -d`` folder (0700), under /root, in a 0750 home.  So, only
when one of those (the interpreter's prefix, the venv, the checkout, see ``_needed_by_the_user``) is not
reachable by that uid, the check runs in a mount namespace of its own (``unshare --mount``) in which each
closed folder on the way is covered by an empty tmpfs with just the needed entry bound back at its place
(a needed folder that is itself closed gets all its entries bound back); nothing on disk changes and no
other process sees it.  Not root: both runs are as the current user.
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import nbformat
import pytest

from autograder.submission import prepare_submission

PROJECT = Path(__file__).resolve().parent.parent
SOLUTIONS = PROJECT / "solutions"
SEED = 20240601
USER = 65534  # nobody
IS_ROOT = os.geteuid() == 0


def _reference(module: str) -> str:
    return (SOLUTIONS / f"{module}.py").read_text(encoding="utf-8")


def _after_header(source: str, text: str) -> str:
    """``text`` inserted where a student adds imports: after the module docstring and __future__ imports."""
    tree = ast.parse(source)
    end = 0
    for statement in tree.body:
        docstring = (isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
                     and isinstance(statement.value.value, str))
        if docstring or (isinstance(statement, ast.ImportFrom) and statement.module == "__future__"):
            end = statement.end_lineno
        else:
            break
    lines = source.splitlines(keepends=True)
    return "".join(lines[:end]) + text + "".join(lines[end:])


def _without_function(source: str, name: str) -> str:
    tree = ast.parse(source)
    [node] = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name]
    first = min([node.lineno] + [d.lineno for d in node.decorator_list])
    lines = source.splitlines(keepends=True)
    return "".join(lines[: first - 1] + lines[node.end_lineno:])


def _crlf(text: str) -> str:
    return text.replace("\r\n", "\n").replace("\n", "\r\n")


def _zip_windows(path: Path, members: dict[str, str], *, backslashes: bool) -> Path:
    """As Windows tools write them: 'version made by' MS-DOS (0), DOS attributes (0x10 folder, 0x20 archive),
    no Unix mode.  PowerShell's Compress-Archive (Windows PowerShell 5.1 / .NET Framework) writes backslash
    separators and no folder entries; Explorer's "Compressed (zipped) folder" writes '/' and folder entries."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        folders = sorted({str(Path(name).parent) + "/" for name in members if "/" in name})
        entries = [] if backslashes else [(folder, None) for folder in folders]
        for name, data in entries + list(members.items()):
            info = zipfile.ZipInfo(name.replace("/", "\\") if backslashes else name, date_time=(2024, 5, 6, 7, 8, 10))
            info.create_system = 0
            info.external_attr = 0x10 if data is None else 0x20
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, b"" if data is None else data.encode("utf-8"))
    return path


def _plain_zip(path: Path, members: dict[str, str]) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, text in members.items():
            zf.writestr(name, text)
    return path


# An AppleDouble header ("Mac OS X" resource fork / extended attributes), as in every ._ file.
_APPLE_DOUBLE = b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        \x00\x02" + b"\x00" * 40 + b"ATTR\x00\x00"


def _zip_macos(path: Path, members: dict[str, str]) -> Path:
    """As Finder's "Compress" (ditto) writes them: Unix modes, folder entries, every file's extended
    attributes as __MACOSX/<folder>/._<name>, a .DS_Store; plus a ._ file beside the real one, as zips made
    from a FAT/exFAT stick on a Mac have."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        def put(name: str, data: bytes | None) -> None:
            info = zipfile.ZipInfo(name, date_time=(2024, 5, 6, 7, 8, 10))
            info.create_system = 3
            info.external_attr = ((0o40755 if data is None else 0o100644) << 16) | (0x10 if data is None else 0)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data or b"")

        folders = sorted({str(Path(name).parent) for name in members})
        for folder in folders:
            put(folder + "/", None)
            put(folder + "/.DS_Store", b"\x00\x00\x00\x01Bud1" + b"\x00" * 64)
        for name, text in members.items():
            put(name, text.encode("utf-8"))
            parent, base = str(Path(name).parent), Path(name).name
            put(f"{parent}/._{base}", _APPLE_DOUBLE)
        put("__MACOSX/", None)
        for folder in folders:
            put(f"__MACOSX/{folder}/", None)
        for name in members:
            parent, base = str(Path(name).parent), Path(name).name
            put(f"__MACOSX/{parent}/._{base}", _APPLE_DOUBLE)
    return path


def _notebook_with_student_cells() -> str:
    """The q_learning notebook, worked (reference code in the exercise cells), with what students add:
    a cell above the given cell (``%matplotlib inline``, imports), shell lines, IPython display imports,
    an experiment cell under ``%%time`` that starts with its own ``from __future__`` import, a ``%%bash``
    cell, ``display(...)`` in a helper and at top level, a help line, a trailing bare expression."""
    from course_rl import notebooks

    v4 = nbformat.v4
    nb = notebooks.build_notebook("q_learning", solutions=True)
    given = next(i for i, c in enumerate(nb.cells) if "given" in c.metadata.get("tags", []))
    nb.cells.insert(given, v4.new_code_cell("%matplotlib inline\nimport numpy as np\nimport matplotlib.pyplot as plt"))
    nb.cells.insert(given + 2, v4.new_code_cell(
        "!echo installing nothing\nfrom IPython.display import display, clear_output\nnp.argmax?"))
    nb.cells += [
        v4.new_markdown_cell("## My experiments"),
        v4.new_code_cell(
            "%%time\nfrom __future__ import annotations\n\n"
            "def greedy_values(Q: np.ndarray) -> np.ndarray:\n"
            "    values = Q.max(axis=1)\n    display(values)\n    clear_output(wait=True)\n    return values\n"),
        v4.new_code_cell("%%bash\necho this cell is not Python"),
        v4.new_code_cell("Q_demo = np.zeros((4, 2))\ndisplay(greedy_values(Q_demo))\nfor _ in range(2):\n"
                         "    %time greedy_values(Q_demo)\nQ_demo"),
    ]
    nbformat.validate(nb)
    return nbformat.writes(nb)


@dataclass
class Case:
    modules: tuple[str, ...]
    build: object  # (empty folder) -> the submission's path
    check_folder_itself: bool = True  # False: check the prepared modules (a zip, notebook or renamed file)


def _folder(files: dict[str, str | bytes]):
    def build(where: Path) -> Path:
        for name, data in files.items():
            (where / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
        return where
    return build


def _file(name: str, data_of):
    def build(where: Path) -> Path:
        data = data_of()
        (where / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
        return where / name
    return build


def _zipped(writer, members_of):
    def build(where: Path) -> Path:
        return writer(where / f"{where.name}.zip", members_of())
    return build


PLOT_FUNCTION = '''

def plot_values(V, path):
    """My plot of the state values (not called by the grader)."""
    fig, ax = plt.subplots()
    ax.bar(range(len(V)), V)
    fig.savefig(path)
    plt.close(fig)
'''
SAVE_FUNCTION = '''

def save_returns(path, returns):
    """My log of the returns of a run, gzipped CSV with a time stamp (not called by the grader)."""
    with gzip.open(path, "wt", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["when", datetime.datetime.now().isoformat()])
        writer.writerows([i, g] for i, g in enumerate(returns))
'''
MAIN_BLOCK = '''

def main():
    """Train on the short corridor and print the greedy actions (a run of my own)."""
    import gymnasium as gym
    import course_rl  # noqa: F401 - registers the environments

    env = gym.make("course_rl/CliffWalking-v0", max_episode_steps=100)
    env.reset(seed=0)
    theta, returns = reinforce(env, 1.0, 0.1, 200, np.random.default_rng(0))[:2]
    print(np.argmax(theta, axis=1), returns[-10:])
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
'''


def _td_using_helper() -> dict[str, str]:
    td = _without_function(_reference("td"), "td0_update")
    td = _after_header(td, "\nfrom helper import td0_update  # my update rule lives in my own helper file\n")
    return {"td.py": td, "helper.py": _reference("td")}


def _stub_and_worked_notebook() -> dict[str, str]:
    from course_rl import notebooks
    from course_rl.build import make_stub

    return {"exercises/td.py": make_stub(_reference("td")),
            "notebooks/td.ipynb": notebooks.notebook_for_module("td", solutions=True).decode("utf-8")}


CASES: dict[str, Case] = {
    "matplotlib_in_td": Case(("td",), lambda w: _folder(
        {"td.py": _after_header(_reference("td"), "\nimport matplotlib.pyplot as plt\n") + PLOT_FUNCTION})(w)),
    "stdlib_imports_in_mc": Case(("mc",), lambda w: _folder(
        {"mc.py": _after_header(_reference("mc"), "\nimport csv, datetime, gzip\n") + SAVE_FUNCTION})(w)),
    "td_imports_own_helper": Case(("td",), lambda w: _folder(_td_using_helper())(w)),
    "crlf_and_bom": Case(("dp",), lambda w: _folder({"dp.py": b"\xef\xbb\xbf" + _crlf(_reference("dp")).encode()})(w)),
    "main_block": Case(("reinforce",), lambda w: _folder({"reinforce.py": _reference("reinforce") + MAIN_BLOCK})(w)),
    "notebook_extra_cells_and_magics": Case(("q_learning",), _file("q_learning.ipynb", _notebook_with_student_cells),
                                            check_folder_itself=False),
    "stub_beside_worked_notebook": Case(("td",), _zipped(_plain_zip, _stub_and_worked_notebook),
                                        check_folder_itself=False),
    "windows_powershell_zip": Case(("dp", "mc"), _zipped(
        lambda p, m: _zip_windows(p, m, backslashes=True),
        lambda: {"hw3/dp.py": _crlf(_reference("dp")), "hw3/mc.py": _crlf(_reference("mc"))}),
        check_folder_itself=False),
    "windows_explorer_zip": Case(("td",), _zipped(
        lambda p, m: _zip_windows(p, m, backslashes=False), lambda: {"hw3/td.py": _crlf(_reference("td"))}),
        check_folder_itself=False),
    "macos_finder_zip": Case(("q_learning",),
                             _zipped(_zip_macos, lambda: {"hw3/q_learning.py": _reference("q_learning")}),
                             check_folder_itself=False),
    "browser_renamed_upload": Case(("mc",), _file("mc (1).py", lambda: _reference("mc")), check_folder_itself=False),
}



# --------------------------------------------------------------------------- running as an unprivileged user


#: Run as root inside the check's own mount namespace, before the privilege drop: make each path given
#: reachable by every user (see the module doc), then exec the command that follows "--".
_REVEAL = r"""
import os, subprocess, sys

def passable(path):  # others may pass through it
    return os.stat(path).st_mode & 0o001

def open_to_others(path):  # others may enter it and list it
    return os.stat(path).st_mode & 0o005 == 0o005

def mount(*args):
    subprocess.run(["mount", *args], check=True)

def stash_and_cover(folder, stashes, stage):
    # the folder's entries stay at hand in the stage; the folder becomes an empty tmpfs anyone can pass
    stashes[folder] = os.path.join(stage, str(len(stashes)))
    os.makedirs(stashes[folder], exist_ok=True)  # (a stage used before keeps its empty mount points)
    mount("--bind", folder, stashes[folder])
    mount("-t", "tmpfs", "-o", "mode=0755,size=1m", "tmpfs", folder)

def bring_back(folder, name, stashes):
    source, target = os.path.join(stashes[folder], name), os.path.join(folder, name)
    if os.path.lexists(target):
        return
    if os.path.islink(source):
        os.symlink(os.readlink(source), target)
        return
    if os.path.isdir(source):
        os.mkdir(target)
    else:
        open(target, "w").close()
    mount("--bind", source, target)

def reveal(path, stashes, stage):
    parts = path.strip("/").split("/")
    for depth in range(len(parts)):
        folder = "/" + "/".join(parts[:depth])
        if folder not in stashes and not passable(folder):
            stash_and_cover(folder, stashes, stage)
        if folder in stashes:
            bring_back(folder, parts[depth], stashes)
    if path not in stashes and not open_to_others(path):  # closed itself: all of it is needed
        stash_and_cover(path, stashes, stage)
        for name in sorted(os.listdir(stashes[path])):
            bring_back(path, name, stashes)

stage, paths, command = sys.argv[1], sys.argv[2:sys.argv.index("--")], sys.argv[sys.argv.index("--") + 1:]
stashes = {}
for path in paths:
    reveal(path, stashes, stage)
os.execvp(command[0], command)
"""


def _needed_by_the_user() -> list[Path]:
    """What the unprivileged check reads: the interpreter's installation, the virtual environment with its
    site-packages, and this checkout (course_rl and autograder, installed in editable mode from here)."""
    return sorted({Path(sys.base_prefix).resolve(), Path(sys.prefix).resolve(), PROJECT.resolve()})


def _closed_on_the_way(path: Path) -> list[Path]:
    """The folders from / to ``path`` that others may not pass, and ``path`` if they may not list it."""
    return [folder for folder in reversed(path.parents) if not os.stat(folder).st_mode & 0o001] + (
        [path] if os.stat(path).st_mode & 0o005 != 0o005 else [])


def _as_user(command: list[str], stage: Path) -> list[str]:
    """``command`` as uid USER (root only), with the interpreter and this checkout reachable (module doc).

    ``stage`` is a folder of root's outside every closed one; the namespace keeps its stashes there.
    """
    if not IS_ROOT:
        return command
    drop = ["setpriv", f"--reuid={USER}", f"--regid={USER}", "--clear-groups"]
    needed = _needed_by_the_user()
    closed = sorted({folder for path in needed for folder in _closed_on_the_way(path)})
    if not closed:
        return drop + command
    assert not any(stage.resolve().is_relative_to(folder) for folder in closed), (stage, closed)
    return ["unshare", "--mount", "--propagation", "private", sys.executable, "-I", "-c", _REVEAL,
            str(stage), *map(str, needed), "--", *drop, *command]


def _readable_copy(folder: Path, parent: Path) -> Path:
    target = parent / "modules"
    shutil.copytree(folder, target)
    for path in [target, *target.rglob("*")]:
        os.chmod(path, 0o755 if path.is_dir() else 0o644)
    return target


_LINE = re.compile(r"^  (PASS|FAIL)  (\S+)/(\S+)  (.+)$")


def _check_verdicts(stdout: str) -> dict[str, tuple[str, float, float]]:
    verdicts = {}
    for line in stdout.splitlines():
        match = _LINE.match(line)
        if match:
            mark, score, total, name = match.groups()
            verdicts[name] = ("passed" if mark == "PASS" else "failed", float(score), float(total))
    return verdicts


def _cli() -> list[str]:
    return [sys.executable, "-m", "course_rl.cli"]


@pytest.fixture(scope="module")
def battery(tmp_path_factory):
    from autograder.cli_grade import _names

    base = tmp_path_factory.mktemp("styles")
    paths = {}
    for name, case in CASES.items():
        where = base / name
        where.mkdir()
        paths[name] = case.build(where)
    names = dict(zip(CASES, _names([paths[n] for n in CASES])))

    # 1. One grading run for the whole battery, as the user running the tests (root here).
    out = base / "out"
    started = time.monotonic()
    graded = subprocess.run([*_cli(), "grade", *map(str, paths.values()), "--jobs", "2", "--out", str(out),
                             "--seed", str(SEED), "--force",  # the seed check has its own tests
                             "--quiet"], capture_output=True, text=True, timeout=900, cwd=base)
    grade_seconds = time.monotonic() - started
    root = {}
    for name in CASES:
        path = out / f"{names[name]}.json"
        root[name] = json.loads(path.read_text()) if path.exists() else None

    # 2. `course-rl check <modules>` per case as an unprivileged user, two at a time.
    work = Path(tempfile.mkdtemp(prefix="course-rl-styles-user-"))
    os.chmod(work, 0o755)
    commands, user = {}, {}
    try:
        for name, case in CASES.items():
            own = work / name
            own.mkdir()
            source = (paths[name] if case.check_folder_itself
                      else prepare_submission(paths[name], base / f"{name}-prepared").folder)
            folder = _readable_copy(source, own)
            home = own / "home"
            home.mkdir()
            stage = own / "stage"
            stage.mkdir()
            if IS_ROOT:
                os.chown(home, USER, USER)
            command = _as_user([*_cli(), "check", *case.modules, "--path", str(folder), "--seed", str(SEED)], stage)
            commands[name] = (command, home)
        started = time.monotonic()
        pending, running = list(commands), []
        while pending or running:
            while pending and len(running) < 2:
                name = pending.pop(0)
                command, home = commands[name]
                env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home), "LANG": "C.UTF-8"}
                running.append((name, subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                       text=True, cwd=home, env=env)))
            name, process = running.pop(0)
            stdout, stderr = process.communicate(timeout=600)
            user[name] = {"code": process.returncode, "stdout": stdout, "stderr": stderr}
        seconds = {"grade": grade_seconds, "check": time.monotonic() - started}
        yield {"graded": graded, "root": root, "user": user, "seconds": seconds}
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _root_verdicts(result: dict, modules) -> dict[str, tuple[str, float, float]]:
    return {t["name"]: (t["status"], float(t["score"]), float(t["max_score"])) for t in result["tests"]
            if t["name"].split(":", 1)[0] in modules}


def _failures(verdicts: dict, outputs: dict) -> list[str]:
    return [f"{name}: {outputs.get(name, '')[:300]}" for name, (status, score, total) in verdicts.items()
            if status != "passed" or score != total]


def test_the_battery_grading_run_succeeds(battery):
    graded = battery["graded"]
    assert graded.returncode == 0, graded.stderr[-3000:]
    assert f"{len(CASES)} submission(s) graded" in graded.stderr
    print(f"{len(CASES)} cases: one grade --jobs 2 run {battery['seconds']['grade']:.1f} s, "
          f"the checks as a user (2 at a time) {battery['seconds']['check']:.1f} s")


@pytest.mark.parametrize("case", list(CASES))
def test_full_marks_as_root_and_as_a_user_with_the_same_verdicts(battery, case):
    modules = CASES[case].modules
    result = battery["root"][case]
    assert result is not None, f"{case}: no results from the grading run: {battery['graded'].stderr[-2000:]}"
    root = _root_verdicts(result, modules)
    assert root, f"{case}: no tests of {modules} were graded"
    outputs = {t["name"]: t["output"] for t in result["tests"]}
    top = result["output"].split("Points per module")[0].strip()
    checked = battery["user"][case]
    user = _check_verdicts(checked["stdout"])

    def score(verdicts):
        return f"{sum(v[1] for v in verdicts.values()):g}/{sum(v[2] for v in verdicts.values()):g}"

    print(f"{case} ({', '.join(modules)}): grade as {'root' if IS_ROOT else 'this user'} {score(root)}, "
          f"check as uid {USER if IS_ROOT else os.geteuid()} {score(user)}; Python {sys.version.split()[0]}")
    failures = _failures(root, outputs)
    if failures:
        pytest.fail(f"{case} graded as {'root' if IS_ROOT else 'a user'}: {sum(v[1] for v in root.values()):g}/"
                    f"{sum(v[2] for v in root.values()):g} ({top}):\n" + "\n".join(failures[:3]), pytrace=False)

    assert user, f"{case}: course-rl check as uid {USER} printed no verdicts: {checked['stderr'][-2000:]}"
    if _failures(user, {}):
        pytest.fail(f"{case} checked as uid {USER}: {sum(v[1] for v in user.values()):g}/"
                    f"{sum(v[2] for v in user.values()):g}:\n{checked['stdout'][-3000:]}", pytrace=False)
    assert checked["code"] == 0, checked["stdout"][-2000:] + checked["stderr"][-2000:]
    assert user == root, f"{case}: the verdicts differ between grade and check"


def test_the_unprivileged_run_uses_this_interpreter(tmp_path):
    """The user's check runs on the very interpreter of the tests, not on whatever the system falls back to."""
    stage = tmp_path / "stage"
    stage.mkdir()
    command = _as_user([sys.executable, "-c", "import os, sys; print(os.geteuid(), sys.version, sys.prefix)"], stage)
    shown = subprocess.run(command, capture_output=True, text=True, timeout=60, cwd="/")
    assert shown.stdout.strip() == f"{USER if IS_ROOT else os.geteuid()} {sys.version} {sys.prefix}", shown.stderr


def test_the_battery_notebook_runs_top_to_bottom_in_jupyter(tmp_path):
    """The notebook case is one Jupyter really runs (so grading it as a module is the right yardstick).
    Run without its check and demo cells (they start the grader and draw plots; grading leaves them out)."""
    from nbclient import NotebookClient

    nb = nbformat.reads(_notebook_with_student_cells(), as_version=4)
    nb.cells = [c for c in nb.cells if not {"check", "demo"} & set(c.metadata.get("tags", []))]
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("this cell is not Python" in o.get("text", "") for o in outputs)  # the %%bash cell did run there
