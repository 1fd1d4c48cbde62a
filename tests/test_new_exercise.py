"""Adding an exercise module is adding two files (issue 16's "done when").

A copy of the project (the files ``git ls-files`` lists, committed to a fresh
git repository) gets a toy module ``toy``: its solution ``solutions/toy.py``
(with solution markers) and its grading-test file
``autograder/tests/test_toy.py`` (EXERCISE, one visible and one hidden test),
nothing else.  The copy's own commands (``python -m course_rl.cli`` with the
copy as the current directory and the only source of course_rl and
autograder, so its registry discovers the toy) then take it through
``build`` and ``autograder/data/make_expected.py`` (the author's two
generating steps), then ``check``, ``grade``, ``handout``, ``notebooks`` and
``gradescope-bundle``, and ``git status`` shows that only the two files and
what those two steps generate from them changed.  Every other output goes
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


def discounted_return(rewards: list[float], gamma: float) -> float:
    """G = sum_t gamma^t r_t of the rewards of one episode (0.0 for no reward)."""
    ### BEGIN SOLUTION: add up gamma**t * rewards[t]
    return float(sum(gamma**t * r for t, r in enumerate(rewards)))
    ### END SOLUTION


if __name__ == "__main__":  # try it: `python exercises/toy.py`
    # %% setup
    rewards = [1.0, 2.0, 3.0]

    # %% try discounted_return
    print("G =", discounted_return(rewards, 0.5))   # by hand: 1 + 2 * 0.5 + 3 * 0.25 = 2.75

    # %% demo
    for gamma in (0.0, 0.5, 0.9, 1.0):
        print(f"gamma {gamma}: G = {discounted_return(rewards, gamma):.3f}")
'''

TOY_TITLE = "A toy: the discounted return"
TOY_ORDER = 60

#: The toy's grading tests: 1 visible point (its data from the ORACLE region, or expected.json where the
#: region is cut), 2 hidden ones (one per parameter), two known mistakes by their catalog names.
TOY_TESTS = f'''\
"""toy: the discounted return (3 points)."""

from __future__ import annotations

import numpy as np
import pytest

from autograder.feedback import Cases, assert_close
from autograder.tests.grading_cases import case_rng

EXERCISE = {{"order": {TOY_ORDER}, "title": "{TOY_TITLE}"}}

HINT = "G = sum_t gamma**t * rewards[t]; 0.0 for no reward."

FIXED = [([1.0, 2.0, 3.0], 0.5), ([], 0.9), ([0.0, 0.0, 1.0], 0.9)]

### BEGIN ORACLE


def discounted_return(rewards, gamma):
    """Backwards, G_t = r_t + gamma G_(t+1): not the forward sum the reference writes."""
    G = 0.0
    for r in reversed(rewards):
        G = r + gamma * G
    return G


def mistaken_returns(rewards, gamma):
    return {{"missing_gamma": float(sum(rewards)), "last_reward_dropped": discounted_return(rewards[:-1], gamma)}}


def expected_test_discounted_return():
    return [{{"G": discounted_return(r, g), "mistaken_answers": mistaken_returns(r, g)}} for r, g in FIXED]
### END ORACLE


@pytest.mark.points(1)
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
    rng = case_rng(grading_seed, 600 + length)
    rewards, gamma = np.round(rng.normal(size=length), 2).tolist(), float(rng.choice([0.5, 0.9]))
    assert_close(toy.discounted_return(rewards, gamma), discounted_return(rewards, gamma),
                 function="discounted_return", case=f"discounted_return({{rewards}}, gamma={{gamma}})",
                 mistaken_answers=mistaken_returns(rewards, gamma), hint=HINT, output="G")
'''

ADDED = {"solutions/toy.py": TOY_SOLUTION, "autograder/tests/test_toy.py": TOY_TESTS}
#: What the author's commands generate inside the copy: the stub (``build``), and the toy's visible test's data
#: added to expected.json (``make_expected.py``).  Every other output goes elsewhere.
GENERATED = {"?? exercises/toy.py", " M autograder/data/expected.json"}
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
    """The copy of the project with the toy's two files added (after a commit of the rest) and built."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.fail(f"this test copies the files git tracks; {ROOT} is no git checkout: {listed.stderr.strip()}")
    copy = tmp_path_factory.mktemp("new_exercise") / "course"
    for name in listed.stdout.split("\0"):
        if name and (ROOT / name).is_file():  # a tracked file deleted in the work tree is not copied
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, copy / name)
    assert not (copy / "solutions" / "toy.py").exists() and "toy" not in registry.MODULES
    _git("init", "-q", cwd=copy)
    _git("add", "-A", cwd=copy)
    _git("commit", "-q", "-m", "the course", cwd=copy)
    for name, text in ADDED.items():
        (copy / name).write_text(text, encoding="utf-8")
    output = _cli("build", cwd=copy)
    assert "wrote exercises/toy.py" in output and "1 written" in output, output
    made = subprocess.run([sys.executable, "-S", "autograder/data/make_expected.py"], cwd=copy, env=_env(copy),
                          capture_output=True, text=True, timeout=900)
    assert made.returncode == 0 and made.stdout.startswith("wrote "), made.stdout + made.stderr
    return copy


def test_build_writes_the_stub_which_runs_its_try_it_cells_as_a_script(course):
    stub = (course / "exercises" / "toy.py").read_text(encoding="utf-8")
    assert 'raise NotImplementedError("discounted_return: add up gamma**t * rewards[t]")' in stub
    assert "enumerate(rewards)" not in stub and "BEGIN SOLUTION" not in stub
    assert _cli("build", "--check", cwd=course)  # and it is up to date
    # `python solutions/toy.py` runs the notebook's cells; on the stub they stop at the unwritten function.
    run = lambda path: subprocess.run([sys.executable, "-S", path], cwd=course, env=_env(course),
                                      capture_output=True, text=True, timeout=900)
    reference, stub_run = run("solutions/toy.py"), run("exercises/toy.py")
    assert reference.returncode == 0 and reference.stdout.startswith("G = 2.75\n"), reference.stderr
    assert "gamma 0.9: G = 5.230" in reference.stdout, reference.stdout  # 1 + 1.8 + 2.43
    assert stub_run.returncode == 1 and stub_run.stdout == "", stub_run.stdout
    assert stub_run.stderr.rstrip().endswith("NotImplementedError: discounted_return: add up gamma**t * rewards[t]")


def test_the_copy_discovers_the_toy_in_its_place(course):
    result = subprocess.run([sys.executable, "-S", "-c", "from course_rl import registry; "
                             "print(*registry.MODULES); print(registry.TITLES['toy']); print(registry.__file__)"],
                            cwd=course, env=_env(course), capture_output=True, text=True, check=True)
    modules, title, where = result.stdout.splitlines()
    ordered = sorted([*((e.order, e.name) for e in registry.EXERCISES), (TOY_ORDER, "toy")])
    assert modules.split() == [name for _, name in ordered]
    assert title == TOY_TITLE and Path(where).is_relative_to(course)


def test_make_expected_adds_the_toys_visible_data_and_changes_nothing_else(course):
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


def test_grade_gives_the_reference_full_marks_and_a_toy_column(course, tmp_path):
    submission = tmp_path / "alice"
    submission.mkdir()
    shutil.copy(course / "solutions" / "toy.py", submission / "toy.py")
    out = tmp_path / "graded"
    _cli("grade", submission, "--out", out, "--csv", out / "gradebook.csv", "--json", out / "results.json", cwd=course)
    (row,) = list(csv.DictReader((out / "gradebook.csv").open(encoding="utf-8")))
    assert row["toy"] == "3" and row["total"] == "3" and row["status"] == "graded", row
    assert list(row).index("toy") == list(row).index("total") - 1  # order 60: after every module of today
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


def test_nothing_but_the_two_files_and_the_stub_changed(course):
    """Runs last: the commands above write nothing else into the copy (their outputs go elsewhere)."""
    status = _git("status", "--porcelain", "--untracked-files=all", cwd=course).splitlines()
    assert sorted(status) == sorted({*(f"?? {name}" for name in ADDED), *GENERATED}), status
