"""Adding an exercise module is adding two files (issue 16's "done when").

A copy of the project's working tree (the files git tracks and the new ones it
does not ignore, staged or not: an author's work in progress, committed to a
fresh git repository) gets a toy module ``toy``: its solution
``solutions/toy.py`` (with solution markers, and a parameter name no other
module uses) and its grading-test file ``autograder/tests/test_toy.py``
(EXERCISE, a mistake of its own in MISTAKES, one visible and one hidden test),
nothing else.  The copy's own commands (``python -m course_rl.cli`` with the
copy as the current directory and the only source of course_rl and
autograder, so its registry discovers the toy) then take it through
``build`` (the author's generating step: the stub, the README's module
lists and the toy's expected data), then ``check``, ``grade``, ``handout``, ``notebooks`` and
``gradescope-bundle``; the suite's own tests that depend on the registry
(every test parametrized by module, and the registry-wide checks) then pass on
the copy, toy included; and ``git status`` shows that only the two files and
what that step generates from them changed.  Every other output goes
outside the copy.

The toy's solution ends with the notebook's set-up, try-it and demo cells in
its ``if __name__ == "__main__":`` block.  Its test file is written as
docs/ADDING_AN_EXERCISE.md says: EXERCISE,
an ORACLE region with the right answer, the known mistakes' answers and the
visible test's ``expected_test_...`` builder, a visible test reading
``expected_data`` through ``Cases``, a hidden parametrized one with
``assert_close``.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from course_rl import registry

ROOT = Path(__file__).resolve().parents[1]

#: The toy's reference solution: one function, one marked block with its hint.
TOY_SOLUTION = '''\
"""A toy exercise: the discounted return.

The return of an episode with rewards r_0, ..., r_{T-1} is

    G = r_0 + gamma r_1 + gamma^2 r_2 + ... = sum_t gamma^t r_t.
"""

from __future__ import annotations


def discounted_return(episode_rewards: list[float], gamma: float) -> float:
    """G = sum_t gamma^t r_t of the rewards of one episode (0.0 for no reward)."""
    ### BEGIN SOLUTION: add up the rewards, step t's discounted by gamma to the power t
    return float(sum(gamma**t * r for t, r in enumerate(episode_rewards)))
    ### END SOLUTION


if __name__ == "__main__":  # try it: `python exercises/toy.py`
    # %% setup
    rewards = [1.0, 2.0, 3.0]

    # %% try discounted_return
    print("G =", discounted_return(rewards, 0.5))   # by hand: 1 + 2 * 0.5 + 3 * 0.25 = 2.75

    # %% demo
    import matplotlib.pyplot as plt
    for gamma in (0.0, 0.5, 0.9, 1.0):
        print(f"gamma {gamma}: G = {discounted_return(rewards, gamma):.3f}")
    gammas = [g / 20 for g in range(21)]
    plt.plot(gammas, [discounted_return(rewards, g) for g in gammas], marker="o")
    plt.xlabel("gamma")
    plt.ylabel("G, the discounted return")
    plt.title("The return of the rewards 1, 2, 3 as gamma grows")
    plt.show()
'''

TOY_TITLE = "A toy: the discounted return"
TOY_ORDER = 1000  # after every module, the new ones' orders included (coordination board: 1000+)
HINT_MESSAGE = "discounted_return: add up the rewards, step t's discounted by gamma to the power t"
#: The toy's own mistake (its MISTAKES), and its title as the feedback shows it.
OWN_MISTAKE, OWN_MISTAKE_TITLE = "discount_from_the_end", "the discount counted from the end of the episode"

#: The toy's grading tests: 1 visible point (its data from the ORACLE region, or expected.json where the
#: region is cut), 2 hidden ones (one per parameter), two known mistakes: a shared one (missing_gamma) and
#: one of its own, declared in its MISTAKES.
TOY_TESTS = f'''\
"""toy: the discounted return (3 points)."""

from __future__ import annotations

import numpy as np
import pytest

from autograder.feedback import Cases, assert_close
from autograder.tests.grading_cases import case_rng

EXERCISE = {{"order": {TOY_ORDER}, "title": "{TOY_TITLE}"}}
MISTAKES = {{
    "{OWN_MISTAKE}": ("{OWN_MISTAKE_TITLE}",
                      "gamma's power is the step's distance from the start of the episode, not from its end"),
}}

HINT = "add the rewards, each discounted by gamma to the power of its step; the trap: an empty episode returns 0.0."

# Every rule the docstring states, the tests that check it and the buggy variants that break it.
RULES = {{
    "G sums the rewards, step t's discounted by gamma to the power t": {{
        "where": ("discounted_return",), "says": ("G = sum_t gamma^t r_t",),
        "tests": ("test_discounted_return",), "broken_by": ("missing_gamma",)}},
    "an episode with no reward returns 0.0": {{
        "where": ("discounted_return",), "says": ("(0.0 for no reward)",),
        "tests": ("test_discounted_return",), "broken_by": ("empty_episode_none",)}},
}}
NOT_RULES: dict = {{}}

FIXED = [([1.0, 2.0, 3.0], 0.5), ([], 0.9), ([0.0, 0.0, 1.0], 0.9)]

### BEGIN ORACLE


def discounted_return(rewards, gamma):
    """Backwards, G_t = r_t + gamma G_(t+1): not the forward sum the reference writes."""
    G = 0.0
    for r in reversed(rewards):
        G = r + gamma * G
    return G


def mistaken_returns(rewards, gamma):
    return {{"missing_gamma": float(sum(rewards)),
            "{OWN_MISTAKE}": discounted_return(list(reversed(rewards)), gamma)}}


def expected_test_discounted_return():
    return [{{"G": discounted_return(r, g), "mistaken_answers": mistaken_returns(r, g)}} for r, g in FIXED]


BUGGY_VARIANTS = {{
    "missing_gamma": ("gamma**t * r for t, r", "r for t, r", "missing_gamma"),
    "empty_episode_none": ("enumerate(episode_rewards)))", "enumerate(episode_rewards))) if episode_rewards else None",
                           None),
}}
### END ORACLE


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_discounted_return(toy, expected_data):
    """discounted_return on fixed episodes"""
    check = Cases("discounted_return")
    for (rewards, gamma), want in zip(FIXED, expected_data):
        check.compare(f"discounted_return({{rewards}}, gamma={{gamma}})", toy.discounted_return(rewards, gamma),
                      want["G"], order=len(rewards), mistaken_answers=want["mistaken_answers"], hint=HINT,
                      output="G")
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
@pytest.mark.parametrize("length", [2, 6])
def test_discounted_return_random(toy, grading_seed, length):
    """discounted_return on a random episode"""
    rng = case_rng(grading_seed, 9000 + length)
    rewards, gamma = np.round(rng.normal(size=length), 2).tolist(), float(rng.choice([0.5, 0.9]))
    assert_close(toy.discounted_return(rewards, gamma), discounted_return(rewards, gamma),
                 function="discounted_return", case=f"discounted_return({{rewards}}, gamma={{gamma}})",
                 mistaken_answers=mistaken_returns(rewards, gamma), hint=HINT, output="G")
'''

ADDED = {"solutions/toy.py": TOY_SOLUTION, "autograder/tests/test_toy.py": TOY_TESTS}
#: What the author's command generates inside the copy (``build``): the stub, the README's module lists, the
#: toy's visible test's data added to expected.json and its test file's hash to expected_sources.json.  Every
#: other output goes elsewhere.
GENERATED = {"?? exercises/toy.py", " M autograder/data/expected.json", " M autograder/data/expected_sources.json",
             " M README.md"}
EXPECTED_JSON = "autograder/data/expected.json"

_GIT = ["git", "-c", "user.name=course-rl test", "-c", "user.email=test@example.invalid",
        "-c", "commit.gpgsign=false", "-c", "init.defaultBranch=main"]


def _git(*args: str, cwd: Path) -> str:
    return subprocess.run([*_GIT, *args], cwd=cwd, capture_output=True, text=True, check=True).stdout


def _env(*pythonpath: Path) -> dict[str, str]:
    """Only ``pythonpath`` and the installed packages: run with ``python -S``, the editable install's
    import hook (a .pth file, processed by ``site``) cannot bring this checkout's course_rl back."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("COURSE_RL_")}
    paths = sysconfig.get_paths()
    env["PYTHONPATH"] = os.pathsep.join([*map(str, pythonpath), paths["purelib"], paths["platlib"]])
    return env


def _cli(*args: str | Path, cwd: Path, expect: int = 0) -> str:
    """``course-rl ARGS`` as the copy (or handout) at ``cwd`` runs it; its output, after checking its exit status."""
    result = subprocess.run([sys.executable, "-S", "-m", "course_rl.cli", *map(str, args)], cwd=cwd, env=_env(cwd),
                            capture_output=True, text=True, timeout=900)  # a guard against a hang, not a limit
    output = result.stdout + result.stderr
    assert result.returncode == expect, f"course-rl {' '.join(map(str, args))}: exit {result.returncode}\n{output}"
    assert "Traceback" not in output, output
    return output


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> Path:
    """The copy of the project with the toy's two files added (after a commit of the rest) and built.

    The copy is of the working tree as git sees it: tracked files and untracked ones it does not ignore (an
    author's new, unstaged files come along; venvs, caches and build output, which .gitignore names, do not).
    """
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.fail(f"this test copies the files git sees; {ROOT} is no git checkout: {listed.stderr.strip()}")
    copy = tmp_path_factory.mktemp("new_exercise") / "course"
    for name in dict.fromkeys(listed.stdout.split("\0")):
        if name and (ROOT / name).is_file():  # a tracked file deleted in the work tree is not copied
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, copy / name)
    assert not (copy / "solutions" / "toy.py").exists() and "toy" not in registry.MODULES
    _git("init", "-q", cwd=copy)
    _git("add", "-A", cwd=copy)
    _git("commit", "-q", "-m", "the course", cwd=copy)
    for name, text in ADDED.items():
        (copy / name).write_text(text, encoding="utf-8")
    assert "autograder/data/expected.json (1 stale entry: toy::test_discounted_return)" in _cli(
        "build", "--check", cwd=copy, expect=1)
    output = _cli("build", cwd=copy)
    assert all(f"wrote {name}" in output for name in ("exercises/toy.py", "README.md", "autograder/data/expected.json",
                                                      "autograder/data/expected_sources.json"))  # (a new test file)
    assert "4 written" in output, output
    return copy


def test_build_writes_the_stub_which_runs_its_try_it_cells_as_a_script(course):
    stub = (course / "exercises" / "toy.py").read_text(encoding="utf-8")
    assert f'raise NotImplementedError("{HINT_MESSAGE}")' in stub
    assert "enumerate(episode_rewards)" not in stub and "BEGIN SOLUTION" not in stub
    assert _cli("build", "--check", cwd=course)  # and it is up to date
    # `python solutions/toy.py` runs the notebook's cells; on the stub they stop at the unwritten function.
    run = lambda path: subprocess.run([sys.executable, "-S", path], cwd=course, env=_env(course),
                                      capture_output=True, text=True, timeout=900)
    reference, stub_run = run("solutions/toy.py"), run("exercises/toy.py")
    assert reference.returncode == 0 and reference.stdout.startswith("G = 2.75\n"), reference.stderr
    assert "gamma 0.9: G = 5.230" in reference.stdout, reference.stdout  # 1 + 1.8 + 2.43
    assert stub_run.returncode == 1 and stub_run.stdout == "", stub_run.stdout
    assert stub_run.stderr.rstrip().endswith(f"NotImplementedError: {HINT_MESSAGE}")


def test_the_copy_discovers_the_toy_in_its_place(course):
    result = subprocess.run([sys.executable, "-S", "-c", "from course_rl import registry; "
                             "print(*registry.MODULES); print(registry.TITLES['toy']); print(registry.__file__)"],
                            cwd=course, env=_env(course), capture_output=True, text=True, check=True)
    modules, title, where = result.stdout.splitlines()
    ordered = sorted([*((e.order, e.name) for e in registry.EXERCISES), (TOY_ORDER, "toy")])
    assert modules.split() == [name for _, name in ordered]
    assert title == TOY_TITLE and Path(where).is_relative_to(course)


def test_build_adds_the_toys_visible_data_and_changes_nothing_else(course):
    before = json.loads((ROOT / EXPECTED_JSON).read_text(encoding="utf-8"))
    after = json.loads((course / EXPECTED_JSON).read_text(encoding="utf-8"))
    assert sorted(set(after) - set(before)) == ["toy::test_discounted_return"]
    assert {key: after[key] for key in before} == before
    G = [entry["G"] for entry in after["toy::test_discounted_return"]]
    assert G == pytest.approx([1 + 2 * 0.5 + 3 * 0.25, 0.0, 0.81], abs=1e-15)  # by hand


def test_check_passes_the_reference_fails_the_stub_and_names_a_known_mistake(course, tmp_path):
    output = _cli("check", "toy", "--path", "solutions", cwd=course)
    assert "toy: 3/3 points" in output and "FAIL" not in output, output
    output = _cli("check", "toy", cwd=course, expect=1)
    assert "toy: 0/3 points" in output and "toy.discounted_return is not implemented yet" in output, output
    (tmp_path / "toy.py").write_text("def discounted_return(rewards, gamma):\n    return float(sum(rewards))\n")
    output = _cli("check", "toy", "--path", tmp_path, cwd=course, expect=1)
    visible = output[output.index("toy: discounted_return on fixed episodes"):]
    assert visible.startswith("toy: discounted_return on fixed episodes\n        discounted_return: 2 of 3 case(s) "
                              "wrong"), output
    assert "this looks like a known mistake: a missing gamma [missing_gamma]" in visible, output
    assert "toy: 0/3 points" in output, output  # the hidden tests catch it too
    # The toy's own mistake, declared in its MISTAKES only, is named with its title and hint.
    (tmp_path / "toy.py").write_text("def discounted_return(episode_rewards, gamma):\n"
                                     "    T = len(episode_rewards)\n"
                                     "    return float(sum(gamma ** (T - 1 - t) * r\n"
                                     "                     for t, r in enumerate(episode_rewards)))\n")
    output = _cli("check", "toy", "--path", tmp_path, cwd=course, expect=1)
    assert f"this looks like a known mistake: {OWN_MISTAKE_TITLE} [{OWN_MISTAKE}]" in output, output
    assert "gamma's power is the step's distance from the start of the episode" in output, output


def test_grade_gives_the_reference_full_marks_and_a_toy_column(course, tmp_path):
    submission = tmp_path / "alice"
    submission.mkdir()
    shutil.copy(course / "solutions" / "toy.py", submission / "toy.py")
    out = tmp_path / "graded"
    _cli("grade", submission, "--out", out, "--csv", out / "gradebook.csv", "--json", out / "results.json", cwd=course)
    (row,) = list(csv.DictReader((out / "gradebook.csv").open(encoding="utf-8")))
    assert row["toy"] == "3" and row["total"] == "3" and row["status"] == "graded", row
    assert list(row).index("toy") == list(row).index("total") - 1  # order 1000: after every module
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    toy_tests = {t["name"]: (t["score"], t["max_score"], t["visibility"]) for t in results["tests"]
                 if t["name"].startswith("toy: ")}
    assert toy_tests == {"toy: discounted_return on fixed episodes": (1.0, 1.0, "visible"),
                         "toy: discounted_return on a random episode [2]": (1.0, 1.0, "hidden"),
                         "toy: discounted_return on a random episode [6]": (1.0, 1.0, "hidden")}
    assert results["score"] == 3.0


def test_handout_holds_the_toy_without_its_hidden_test(course, tmp_path):
    handout = tmp_path / "handout"
    _cli("handout", handout, cwd=course)
    assert "NotImplementedError" in (handout / "exercises" / "toy.py").read_text(encoding="utf-8")
    assert (handout / "notebooks" / "toy.ipynb").is_file()
    public = (handout / "autograder" / "tests" / "test_toy.py").read_text(encoding="utf-8")
    assert "def test_discounted_return(" in public and "test_discounted_return_random" not in public
    assert "ORACLE" not in public.replace("(The oracle", "") and "def discounted_return" not in public
    assert f'EXERCISE = {{"order": {TOY_ORDER}, "title": "{TOY_TITLE}"}}' in public
    assert not (handout / "solutions").exists()
    # The handout's own course_rl discovers the toy, and its public test passes the reference there (reading
    # its expected data from expected.json: the oracle region is cut).
    mine = tmp_path / "mine"
    mine.mkdir()
    shutil.copy(course / "solutions" / "toy.py", mine / "toy.py")
    output = _cli("check", "toy", "--path", mine, cwd=handout)
    assert "toy: 1/1 points" in output, output


def test_notebooks_builds_the_toy_notebook(course, tmp_path):
    out = tmp_path / "notebooks"
    _cli("notebooks", "--out", out, "toy", cwd=course)
    assert sorted(p.name for p in out.iterdir()) == ["toy.ipynb"]
    cells = json.loads((out / "toy.ipynb").read_text(encoding="utf-8"))["cells"]
    sources = ["".join(c["source"]) if isinstance(c["source"], list) else c["source"] for c in cells]
    assert sources[0].startswith("# `toy`: A toy exercise: the discounted return.")
    roles = [c["metadata"].get("course_rl", {}).get("role") for c in cells]
    code = {role: source for role, source in zip(roles, sources) if role}
    assert 'raise NotImplementedError("discounted_return: ' in code["exercise"]
    # The set-up, try-it and demo cells come from the solution's __main__ block, in their places.
    assert [r for r in roles if r in ("setup", "exercise", "try", "check", "demo")] == \
        ["setup", "exercise", "try", "check", "demo"]
    assert "rewards = [1.0, 2.0, 3.0]" in code["setup"]
    assert 'print("G =", discounted_return(rewards, 0.5))' in code["try"]
    assert "for gamma in (0.0, 0.5, 0.9, 1.0):" in code["demo"]


def test_gradescope_bundle_holds_the_whole_toy_test_file(course, tmp_path):
    bundle = tmp_path / "autograder.zip"
    _cli("gradescope-bundle", bundle, "--no-pin-check", "--force", cwd=course)
    archive = zipfile.ZipFile(bundle)
    assert archive.read("autograder/tests/test_toy.py").decode("utf-8") == TOY_TESTS  # hidden test included
    assert not [name for name in archive.namelist() if name.startswith(("solutions/", "exercises/"))]


@pytest.fixture(scope="module")
def installed_wheel(tmp_path_factory) -> Path:
    """A site-packages holding only course-rl installed from a wheel of this checkout (so without the toy)."""
    tree = tmp_path_factory.mktemp("wheel_tree")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("course_rl", "autograder", "solutions"):
        shutil.copytree(ROOT / name, tree / name, ignore=ignore)
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, tree / name)
    out, site = tmp_path_factory.mktemp("wheel"), tmp_path_factory.mktemp("site")
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(tree)],
                           capture_output=True, text=True, timeout=900)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = out.glob("*.whl")
    installed = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                                str(wheel)], capture_output=True, text=True, timeout=900)
    assert installed.returncode == 0, installed.stderr[-3000:]
    return site


def test_an_installed_wheel_grades_and_hands_out_a_course_with_a_sixth_module(course, installed_wheel, tmp_path):
    """``grade --course DIR`` and ``handout --course DIR`` read DIR's modules (registry.discover), not the wheel's."""
    run = lambda *args: subprocess.run([sys.executable, "-S", "-m", "course_rl.cli", *map(str, args)], cwd=tmp_path,
                                       env=_env(installed_wheel), capture_output=True, text=True, timeout=900)
    alone = subprocess.run([sys.executable, "-S", "-c", "import course_rl.registry as r; print(r.__file__); "
                            "print(*r.MODULES)"], cwd=tmp_path, env=_env(installed_wheel), capture_output=True,
                           text=True, timeout=900)
    where, modules = alone.stdout.splitlines()
    assert Path(where).is_relative_to(installed_wheel) and "toy" not in modules.split(), alone.stdout + alone.stderr
    submission = tmp_path / "alice"
    submission.mkdir()
    shutil.copy(course / "solutions" / "toy.py", submission / "toy.py")
    shutil.copy(course / "solutions" / "td.py", submission / "td.py")
    graded = run("grade", submission, "--course", course, "--out", tmp_path / "out", "--csv", tmp_path / "book.csv")
    assert graded.returncode == 0 and "Traceback" not in graded.stdout + graded.stderr, graded.stdout + graded.stderr
    (row,) = list(csv.DictReader((tmp_path / "book.csv").open(encoding="utf-8")))
    assert row["toy"] == "3" and row["td"] == "20" and row["total"] == "23", row
    # --tests DIR likewise: the course's grading tests name the modules.
    graded = run("grade", submission, "--tests", course / "autograder" / "tests", "--modules", "toy",
                 "--json", tmp_path / "toy.json", "--quiet")
    assert graded.returncode == 0, graded.stdout + graded.stderr
    assert json.loads((tmp_path / "toy.json").read_text(encoding="utf-8"))["score"] == 3.0
    handed = run("handout", tmp_path / "handout", "--course", course)
    assert handed.returncode == 0, handed.stdout + handed.stderr
    assert "NotImplementedError" in (tmp_path / "handout" / "exercises" / "toy.py").read_text(encoding="utf-8")
    assert (tmp_path / "handout" / "notebooks" / "toy.ipynb").is_file()
    readme = (tmp_path / "handout" / "README.md").read_text(encoding="utf-8")
    assert f"* `toy`: {TOY_TITLE}" in readme and "toy.py" in readme, readme


#: The suite's tests that depend on the registry: every case parametrized by module (the toy's, selected by its
#: name) and the checks over all modules.  Run on the copy, they hold for the toy with nothing else edited.
REGISTRY_DEPENDENT = ["tests/test_build.py", "tests/test_content_claims.py", "tests/test_notebooks.py",
                      "tests/test_submission.py", "tests/test_registry.py", "tests/test_case_tags.py",
                      "tests/test_readme.py", "tests/test_grading_content.py"]
REGISTRY_WIDE = ["test_registry", "test_case_tags", "test_readme", "committed_expected_data"]


def _suite_env(course: Path) -> dict[str, str]:
    """The venv as it is (pytest's subprocesses need its site), with the copy first on the path: the copy's
    course_rl and autograder are found before the editable install's (its finder comes after the path)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("COURSE_RL_")}
    env["PYTHONPATH"] = str(course)
    return env


def test_the_suites_registry_dependent_tests_pass_on_the_copy(course):
    selection = " or ".join(["toy", *REGISTRY_WIDE])
    result = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-o", "addopts=",
                             "-q", "-rfE", *REGISTRY_DEPENDENT, "-k", selection], cwd=course, env=_suite_env(course),
                            capture_output=True, text=True, timeout=1800)  # a guard against a hang, not a limit
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-6000:]
    counts = output.strip().splitlines()[-1]
    assert " passed" in counts and "failed" not in counts and "error" not in counts, counts
    # The toy's cases really ran (its stub's message, its hint, its notebook's cells, its submission names).
    listed = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-o", "addopts=", "-q",
                             "--collect-only", *REGISTRY_DEPENDENT, "-k", "toy"], cwd=course, env=_suite_env(course),
                            capture_output=True, text=True, timeout=1800).stdout
    for test in ("test_build.py::test_every_stub_raises_not_implemented_with_its_message[toy]",
                 "test_content_claims.py::test_hints_name_the_idea_not_the_code[toy.discounted_return",
                 "test_build.py::test_exercises_are_up_to_date[toy]"):
        assert test in listed, listed[-3000:]


def test_nothing_but_the_two_files_and_the_stub_changed(course):
    """Runs last: the commands above write nothing else into the copy (their outputs go elsewhere)."""
    status = _git("status", "--porcelain", "--untracked-files=all", cwd=course).splitlines()
    assert sorted(status) == sorted({*(f"?? {name}" for name in ADDED), *GENERATED}), status


def test_a_command_serves_the_course_it_is_told_to(tmp_path, monkeypatch, capsys):
    """``--tests DIR`` / ``--course DIR`` name the registry's folder ($COURSE_RL_TESTS) for the run, then it is gone."""
    from course_rl import cli

    course = tmp_path / "course"
    tests = course / "autograder" / "tests"
    tests.mkdir(parents=True)
    (tests / "test_alpha.py").write_text('EXERCISE = {"order": 10, "title": "Alpha"}\n', encoding="utf-8")
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "test_dp.py").write_text("def test_x(dp):\n    pass\n", encoding="utf-8")
    assert cli._served_tests_folder(["grade", "s", "--tests", str(tests)]) == tests.resolve()
    assert cli._served_tests_folder(["grade", "s", f"--course={course}"]) == tests.resolve()
    assert cli._served_tests_folder(["grade", "s", "--tests", str(bare)]) is None  # declares no module: as before
    assert cli._served_tests_folder(["grade", "s", "--tests", str(tmp_path / "nowhere")]) is None
    assert cli._served_tests_folder(["grade", "s"]) is None
    monkeypatch.delenv(registry.FOLDER_VARIABLE, raising=False)
    seen = []
    monkeypatch.setattr(cli, "_load", lambda name: type("Command", (), {"run": staticmethod(
        lambda args: seen.append(os.environ.get(registry.FOLDER_VARIABLE)) or 0)}))
    monkeypatch.setattr(cli, "build_parser", lambda command: type("Parser", (), {"parse_args": staticmethod(
        lambda argv: type("Args", (), {"command": "grade"})())})())
    assert cli.main(["grade", "s", "--course", str(course)]) == 0
    assert seen == [str(tests.resolve())] and registry.FOLDER_VARIABLE not in os.environ
