"""The release: what the wheel holds, where the commands find the course, the version's single source.

The wheel test builds one wheel (isolated, as pip does: ~6 s here) from a copy
of the tree; the full check -- sdist too, a fresh venv, every command run from
outside the checkout, the handout's own wheel -- is .ci/release-check (CI).
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import course_rl
from autograder import publish
from course_rl import impl, registry
from course_rl.cli import main

try:
    import tomllib
except ImportError:  # Python 3.10: pytest's own dependency
    import tomli as tomllib

PROJECT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((PROJECT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGES = ("course_rl", "autograder")
#: File name suffixes of what code opens as data (not Python code).
DATA_NAME = re.compile(r"^[\w.-]+(?:/[\w.-]+)*\.(?:ini|json|sh|txt|npz|npy|csv|md|cfg|toml|ya?ml)$")
_CACHES = {"__pycache__", ".pytest_cache", ".hypothesis", ".ipynb_checkpoints"}


def _package_files() -> list[Path]:
    return [path for package in PACKAGES for path in sorted((PROJECT / package).rglob("*"))
            if path.is_file() and not set(path.relative_to(PROJECT).parts) & _CACHES
            and path.suffix not in (".py", ".pyc")]


def _declared_package_data() -> set[Path]:
    """The files pyproject's [tool.setuptools.package-data] puts into the wheel."""
    declared: set[Path] = set()
    for package, patterns in PYPROJECT["tool"]["setuptools"]["package-data"].items():
        folder = PROJECT / package.replace(".", "/")
        for pattern in patterns:
            declared.update(path for path in folder.glob(pattern) if path.is_file())
    return declared


def _public(path: Path) -> bool:
    return not publish.is_secret(path.relative_to(PROJECT).as_posix())


# --------------------------------------------------------------------------- package data


def test_every_data_file_the_code_names_is_declared_package_data():
    """A file name in the code (``HARNESS_DIR / "pytest_grading.ini"``) that is a file of the packages ships.

    Found by the AST: every string constant of course_rl/ and autograder/ that
    looks like a data file name and is the tail of a file under them.  The
    test that would have caught the missing pytest_grading.ini.
    """
    files = [path for path in _package_files() if _public(path)]
    named: dict[Path, str] = {}
    for package in PACKAGES:
        for source in sorted((PROJECT / package).rglob("*.py")):
            if not _public(source):
                continue
            for node in ast.walk(ast.parse(source.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Constant) and isinstance(node.value, str) and DATA_NAME.match(node.value):
                    for path in files:
                        if path.as_posix().endswith("/" + node.value):
                            named[path] = f"{source.relative_to(PROJECT)}: {node.value!r}"
    assert len(named) >= 4, named  # the ini, the two Gradescope scripts, the expected data
    missing = [where for path, where in named.items() if path not in _declared_package_data()]
    assert missing == [], f"named in the code but not in [tool.setuptools.package-data]: {missing}"


def test_every_public_non_python_file_of_the_packages_is_declared():
    """No data file is left behind by accident: each is package data, or secret (never shipped)."""
    undeclared = [path.relative_to(PROJECT).as_posix() for path in _package_files()
                  if _public(path) and path not in _declared_package_data()]
    assert undeclared == []


def test_the_wheel_installs_no_solutions_or_exercises_package():
    include = PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]
    assert sorted(include) == ["autograder*", "course_rl*"]


# --------------------------------------------------------------------------- the version


def test_the_version_has_one_source():
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "course_rl.__version__"}
    # setuptools reads it without importing course_rl (numpy is not in a build environment): a literal.
    tree = ast.parse((PROJECT / "course_rl" / "__init__.py").read_text(encoding="utf-8"))
    literal = [node.value.value for node in tree.body if isinstance(node, ast.Assign)
               and any(isinstance(t, ast.Name) and t.id == "__version__" for t in node.targets)
               and isinstance(node.value, ast.Constant)]
    assert literal == [course_rl.__version__]


def test_version_is_printed_and_has_a_changelog_section(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"course-rl {course_rl.__version__} ({Path(course_rl.__file__).parent})\n"
    changelog = (PROJECT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert re.search(rf"^## \[?{re.escape(course_rl.__version__)}\]?\b", changelog, re.MULTILINE)


def test_metadata_an_instructor_expects():
    project = PYPROJECT["project"]
    assert project["license"] == "MIT" and "MIT License" in (PROJECT / "LICENSE").read_text(encoding="utf-8")
    assert any(c.startswith("Programming Language :: Python :: 3.10") for c in project["classifiers"])
    assert "urls" not in project  # none is known yet; pyproject says so rather than inventing one


# --------------------------------------------------------------------------- the wheel, built


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built as ``pip install .`` builds it, from a copy of what the build reads."""
    tree = tmp_path_factory.mktemp("tree")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in (*PACKAGES, "solutions"):  # solutions/ too: the hooks, not its absence, must keep it out
        shutil.copytree(PROJECT / name, tree / name, ignore=ignore)
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "LICENSE"):
        shutil.copy(PROJECT / name, tree / name)
    for stale in ("solutions/dp.py", "exercises/dp.py"):  # an older build's left-overs: pip builds in the tree
        (tree / "build" / "lib" / stale).parent.mkdir(parents=True, exist_ok=True)
        (tree / "build" / "lib" / stale).write_text("LEFT_OVER = 1\n")
    out = tmp_path_factory.mktemp("wheel")
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(tree)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    (built,) = out.glob("*.whl")
    return built


def test_the_wheel_holds_the_library_the_engine_and_the_public_tests_only(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert {name.split("/")[0] for name in names} == {"course_rl", "autograder",
                                                      f"course_rl-{course_rl.__version__}.dist-info"}
    assert [name for name in names if publish.is_secret(name)] == []
    shipped = set(names)
    for path in filter(_public, _declared_package_data()):  # (a secret data file: the oracle's, not shipped)
        assert path.relative_to(PROJECT).as_posix() in shipped
    assert publish.PUBLIC_TESTS_NOTE in shipped
    archive = zipfile.ZipFile(wheel)
    for test_file in sorted((PROJECT / "autograder" / "tests").glob("test_*.py")):
        hidden = publish.hidden_test_names(test_file.read_text(encoding="utf-8"))
        name = test_file.relative_to(PROJECT).as_posix()
        assert hidden, f"{name} has no hidden test: this check would prove nothing"
        if name in shipped:
            text = archive.read(name).decode("utf-8")
            assert [t for t in hidden if re.search(rf"(?:def|class) {t}\b", text)] == []
            assert "def test_" in text
    # The public copies keep each module's EXERCISE: an installed wheel discovers every module.
    public_tests = wheel.parent / "public_tests"
    public_tests.mkdir(exist_ok=True)
    for name in shipped:
        if name.startswith("autograder/tests/test_"):
            (public_tests / name.rsplit("/", 1)[1]).write_bytes(archive.read(name))
    assert [(e.name, e.order, e.title) for e in registry.discover(public_tests)] == \
        [(e.name, e.order, e.title) for e in registry.EXERCISES]


#: The class the behaviour scan catches: what autograder/tests/grading_cases.py shipped until issue 20
#: (reinforce.softmax_policy's solution under another name).
STABLE_SOFTMAX = '''import numpy as np


def stable_softmax(theta) -> np.ndarray:
    theta = np.asarray(theta, dtype=float)
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def not_a_softmax(theta):
    return np.asarray(theta, dtype=float) * 0 + 0.5
'''


def _release_scan():
    import importlib.util

    spec = importlib.util.spec_from_file_location("release_scan", PROJECT / ".ci" / "release_scan.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_function_of_the_wheel_behaves_as_a_reference_solution(wheel, tmp_path):
    """The behaviour scan (.ci/release_scan.py): every function of the wheel, called on the inputs the grading
    tests give the references, never answers as a reference does; a planted copy of the old
    grading_cases.stable_softmax is caught (and only it), so the scan is not blind."""
    scan = _release_scan()
    calls = tmp_path / "calls.pickle"
    scan.recorded_calls_file(PROJECT, calls)
    assert scan.behaviour_leaks(scan.unpacked(wheel, tmp_path / "wheel"), PROJECT, calls) == []
    planted = tmp_path / "planted" / "autograder" / "tests"
    planted.mkdir(parents=True)
    (planted / "grading_cases.py").write_text(STABLE_SOFTMAX, encoding="utf-8")
    found = scan.behaviour_leaks(tmp_path / "planted", PROJECT, calls)
    assert len(found) == 1 and found[0].startswith(
        "autograder/tests/grading_cases.py: stable_softmax() behaves as the reference reinforce.softmax_policy"), found


def test_the_wheel_metadata(wheel):
    archive = zipfile.ZipFile(wheel)
    metadata = archive.read(f"course_rl-{course_rl.__version__}.dist-info/METADATA").decode("utf-8")
    assert f"\nVersion: {course_rl.__version__}\n" in metadata
    assert "\nLicense-Expression: MIT\n" in metadata and "Classifier: Intended Audience :: Education" in metadata
    assert any(name.endswith(".dist-info/licenses/LICENSE") for name in archive.namelist())


# --------------------------------------------------------------------------- where the course is


@pytest.fixture
def installed(tmp_path, monkeypatch) -> Path:
    """As if course_rl were installed from a wheel: it runs from a site-packages that is no checkout.

    The current directory is a folder of the student's with nothing else in it.
    """
    site = tmp_path / "site-packages"
    (site / "course_rl").mkdir(parents=True)
    monkeypatch.setattr(impl, "PROJECT_ROOT", site)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.chdir(home)
    return home


def _course(folder: Path) -> Path:
    (folder / "solutions").mkdir(parents=True)
    (folder / "solutions" / "dp.py").write_text("def f():\n    ### BEGIN SOLUTION\n    return 1\n"
                                                "    ### END SOLUTION\n")
    (folder / "autograder" / "tests").mkdir(parents=True)
    return folder


def test_outside_a_checkout_there_is_no_course_and_no_local_project(installed):
    assert impl.local_project() is None
    assert impl.find_course_repository() is None
    with pytest.raises(impl.CourseRepositoryError) as error:
        impl.course_repository()
    assert "--course DIR" in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(impl.ImplementationError, match="implementation folder exercises not found"):
        impl.resolve_source(None)
    (installed / "exercises").mkdir()
    assert impl.resolve_source(None) == (installed / "exercises").resolve()  # a student's folder
    assert impl.resolve_source("exercises") == (installed / "exercises").resolve()


def test_a_course_repository_is_found_from_inside_it(installed):
    course = _course(installed / "course")
    (course / "docs").mkdir()
    assert impl.find_course_repository(course / "docs") == course.resolve()
    assert impl.course_repository(cwd=course / "docs") == course.resolve()
    assert impl.course_repository(str(course)) == course.resolve()


def test_a_folder_that_is_not_a_course_repository_says_what_it_lacks(installed):
    handout = installed / "handout"
    (handout / "autograder" / "tests").mkdir(parents=True)
    (handout / "exercises").mkdir()
    with pytest.raises(impl.CourseRepositoryError, match=r"^--course .*handout has no solutions/ folder: it must be"):
        impl.course_repository(handout)
    (handout / "solutions").mkdir()
    assert impl.course_repository_problem(handout) == "has no solution files (solutions/*.py)"


def test_a_handout_is_a_local_project_and_its_exercises_are_found(tmp_path, monkeypatch):
    handout = tmp_path / "handout"
    (handout / "course_rl").mkdir(parents=True)
    (handout / "exercises").mkdir()
    (handout / impl.HANDOUT_MARKER).write_text("[]\n")
    monkeypatch.setattr(impl, "PROJECT_ROOT", handout)
    monkeypatch.chdir(tmp_path)
    assert impl.local_project() == handout
    assert impl.find_course_repository() is None
    assert impl.resolve_source(None) == (handout / "exercises").resolve()


def _status(argv: list[str]) -> int:
    """The exit status of ``course-rl ARGV`` (a usage error via argparse is a SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)


@pytest.mark.parametrize("command", [["handout", "OUT"], ["gradescope-bundle", "OUT.zip"], ["build"],
                                     ["notebooks", "--solutions", "--out", "nb"]])
def test_commands_that_need_the_course_say_so_in_one_line(installed, command, capsys):
    assert _status(command) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--course DIR" in err and "Traceback" not in err, err
    assert not (installed / "OUT").exists() and not (installed / "OUT.zip").exists()


def test_handout_from_a_course_repository_named_by_course(tmp_path, monkeypatch, capsys):
    """--course: the files come from that repository, whatever the current directory."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "handout"
    assert main(["handout", str(out), "--course", str(PROJECT)]) == 0, capsys.readouterr().err
    assert (out / "exercises" / "dp.py").is_file() and not (out / "solutions").exists()
    assert (out / publish.PUBLIC_TESTS_NOTE).is_file() and (out / "LICENSE").is_file()
    assert not (out / "autograder" / "cli_grade.py").exists()  # an instructor tool: not for students


def test_a_handout_pyproject_that_would_install_exercises_is_refused(tmp_path):
    from autograder.handout import HandoutError, _student_pyproject

    (tmp_path / "pyproject.toml").write_text('[tool.setuptools.packages.find]\n'
                                             'include = ["course_rl*", "exercises*", "autograder*"]\n')
    with pytest.raises(HandoutError, match="must include exactly course_rl"):
        _student_pyproject(tmp_path)


# --------------------------------------------------------------------------- the public-copy rules


def test_public_copy_rules():
    assert publish.public_copy("solutions/dp.py", b"x") is None
    assert publish.public_copy("autograder/data/expected.json", b"{}") == b"{}"
    assert publish.public_copy("autograder/harness/plugin.py", b"x = 1\n") == b"x = 1\n"
    hidden_only = b'import pytest\n@pytest.mark.visibility("hidden")\ndef test_a():\n    pass\n'
    assert publish.public_copy("autograder/tests/test_x.py", hidden_only) is None


def test_cutting_is_idempotent_and_cuts_exactly_the_hidden_tests_and_the_oracle():
    for test_file in sorted((PROJECT / "autograder" / "tests").glob("test_*.py")):
        source = test_file.read_text(encoding="utf-8")
        public = publish.public_test_source(source, test_file.name)
        assert public is not None
        assert publish.public_test_source(public, test_file.name) == public
        assert publish.hidden_test_names(public) == [] and publish.oracle_regions(public) == []
        assert publish.ORACLE_BEGIN not in public and publish.ORACLE_END not in public
        definitions = (ast.FunctionDef, ast.ClassDef)
        kept = {n.name for n in ast.parse(public).body if isinstance(n, definitions)}
        every = {n.name for n in ast.parse(source).body if isinstance(n, definitions)}
        in_oracle = {n.name for n in ast.parse(source).body if isinstance(n, definitions)
                     and any(a < n.lineno < b for a, b in publish.oracle_regions(source))}
        assert every - kept == set(publish.hidden_test_names(source)) | in_oracle
        assert not [n for n in kept if n.startswith("expected_test")], "an expected-data builder survived the cut"


ORACLE_EXAMPLE = '''import pytest

### BEGIN ORACLE
def right(x):
    return x + 1


def expected_test_a():
    return right(1)
### END ORACLE


def test_a(expected_data):
    assert expected_data == 2


@pytest.mark.visibility("hidden")
def test_b():
    assert right(2) == 3
'''


def test_the_oracle_region_is_cut_and_a_public_copy_never_needs_it():
    public = publish.public_test_source(ORACLE_EXAMPLE, "test_x.py")
    assert "def right" not in public and "expected_test_a" not in public and "def test_b" not in public
    assert publish.ORACLE_CUT_NOTE in public and "def test_a(expected_data)" in public
    compile(public, "test_x.py", "exec")
    # A visible test that calls the oracle directly would be a NameError in every public copy: refused.
    uses_oracle = ORACLE_EXAMPLE.replace("assert expected_data == 2", "assert right(1) == 2")
    with pytest.raises(publish.PublicationError, match=r"uses 'right' \(line \d+ of the public copy\)"):
        publish.public_test_source(uses_oracle, "test_x.py")


@pytest.mark.parametrize("broken, problem", [
    (ORACLE_EXAMPLE.replace("### END ORACLE\n", ""), "is never closed"),
    (ORACLE_EXAMPLE.replace("### BEGIN ORACLE\n", ""), "without a ### BEGIN ORACLE"),
    (ORACLE_EXAMPLE.replace("### BEGIN ORACLE", "    ### BEGIN ORACLE"), "must start its line"),
    (ORACLE_EXAMPLE.replace("### END ORACLE", "### BEGIN ORACLE\n### END ORACLE"), "inside the region"),
])
def test_a_malformed_oracle_region_is_one_clear_error(broken, problem):
    with pytest.raises(publish.PublicationError, match=problem):
        publish.public_test_source(broken, "test_x.py")


def test_an_oracle_region_cutting_through_a_statement_is_refused():
    broken = ORACLE_EXAMPLE.replace("def right(x):\n    return x + 1",
                                    "def right(x):\n### END ORACLE\n    return x + 1")
    broken = broken.replace("    return right(1)\n### END ORACLE", "    return right(1)")
    with pytest.raises(publish.PublicationError):
        publish.public_test_source(broken, "test_x.py")
