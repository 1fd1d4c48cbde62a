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

* markdown: the module docstring (the lecture's math) and each function's
  docstring above its cell;
* the *given* code (imports, constants, helpers), tagged ``given``;
* one cell per function to write, tagged ``exercise`` (metadata
  ``course_rl.function``), each followed by a short *try it* cell (tagged
  ``demo``) that calls it on a small example, so a stub notebook stops at the
  first unwritten function with its NotImplementedError message;
* a cell tagged ``check`` that runs the autograder's public tests on the code
  *as executed in this notebook* (see :func:`check_notebook_code`);
* demo/plot cells (tagged ``demo``) that use the student's functions.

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
import re
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from course_rl.impl import (COURSE_REPOSITORY, MODULES, PROJECT_ROOT, ImplementationError, course_repository,
                            find_course_repository)
from course_rl.registry import TITLES

if TYPE_CHECKING:  # imported on use
    from nbformat import NotebookNode

    from course_rl.build import Segment

#: Metadata key of the generated notebooks.
META = "course_rl"

# ------------------------------------------------------------------ demo code
# Setup of the try-it and demo cells of each module (tagged "demo"); a module without an entry here
# (or in _DEMO) gets no such cell.
_SETUP = {
    "dp": """\
from course_rl import textviz
from course_rl.envs import make_mdp, policy_evaluation_example

def show(*blocks):
    print("\\n".join(textviz.side_by_side(blocks)))

mdp, policy = policy_evaluation_example()   # a reconstruction of the lecture's example, gamma = 0.9
show(textviz.layout_grid(mdp, "The grid world"), textviz.policy_grid(mdp, policy, "The policy pi"))""",
    "mc": """\
import gymnasium as gym
import course_rl.envs  # registers the course_rl/ environments
from course_rl.envs import make_mdp
from course_rl.policies import uniform_random

mdp = make_mdp("RandomWalk-v0")     # Sutton & Barto Example 6.2: states A..E between two ends
policy = uniform_random(mdp.n_states, mdp.n_actions)
# The true values under the uniform policy are 1/6, ..., 5/6 for A..E (Sutton & Barto, Example 6.2).
true_values = np.array([0, 1, 2, 3, 4, 5, 0]) / 6
env = gym.make("course_rl/RandomWalk-v0")
env.reset(seed=0)                   # the caller seeds the env once
rng = np.random.default_rng([0, 1]) # the agent's own stream (not the env's seed)""",
    "td": """\
import gymnasium as gym
import course_rl.envs  # registers the course_rl/ environments
from course_rl.envs import make_mdp
from course_rl.policies import uniform_random

mdp = make_mdp("RandomWalk-v0")     # Sutton & Barto Example 6.2: states A..E between two ends
policy = uniform_random(mdp.n_states, mdp.n_actions)
# The true values under the uniform policy are 1/6, ..., 5/6 for A..E (Sutton & Barto, Example 6.2).
true_values = np.array([0, 1, 2, 3, 4, 5, 0]) / 6
env = gym.make("course_rl/RandomWalk-v0")
env.reset(seed=0)
rng = np.random.default_rng([0, 1])""",
    "q_learning": """\
import gymnasium as gym
import course_rl.envs  # registers the course_rl/ environments

env = gym.make("course_rl/CliffWalking-v0")   # Sutton & Barto Example 6.6
env.reset(seed=0)
rng = np.random.default_rng([0, 1])""",
    "reinforce": """\
import gymnasium as gym
import course_rl.envs  # registers the course_rl/ environments
from course_rl.envs import make_mdp

mdp = make_mdp("LectureCommute-v0")   # the lecture's commute: routes 1/3 to work, 2/4 home; reward = -minutes
env = gym.make("course_rl/LectureCommute-v0")
env.reset(seed=0)
rng = np.random.default_rng([0, 1])""",
}

# One small call per function, run right after its cell (tagged "demo").
_TRY = {
    "bellman_expectation_backup": """\
V1 = bellman_expectation_backup(mdp, policy, np.zeros(mdp.n_states))
show(textviz.value_grid(mdp, V1, "V_1: one sweep from V_0 = 0"))""",
    "policy_evaluation": """\
V_pi = policy_evaluation(mdp, policy)
show(textviz.value_grid(mdp, V_pi, "V_pi of the example's policy"))""",
    "q_from_v": """\
Q0 = q_from_v(mdp, np.zeros(mdp.n_states))   # with V = 0, Q(s, a) = r(s, a)
print(np.round(Q0, 3))""",
    "greedy_policy": """\
improved = greedy_policy(q_from_v(mdp, V_pi))
show(textviz.policy_grid(mdp, policy, "pi"), textviz.policy_grid(mdp, improved, "greedy in Q_pi"))""",
    "value_iteration": """\
V_star, pi_star = value_iteration(mdp)
show(textviz.value_grid(mdp, V_star, "V*"), textviz.policy_grid(mdp, pi_star, "an optimal policy"))""",
    "exact_policy_evaluation": """\
print(np.round(exact_policy_evaluation(mdp, policy), 4))""",
    "policy_iteration": """\
V_pi_star, pi_pi_star = policy_iteration(mdp)
show(textviz.value_grid(mdp, V_pi_star, "V from policy iteration"),
     textviz.policy_grid(mdp, pi_pi_star, "its policy"))""",
    "discounted_returns": """\
print(discounted_returns(np.array([0.0, 0.0, 1.0]), 0.9))   # by hand: [0.81, 0.9, 1.0]""",
    "generate_episode": """\
states, actions, rewards = generate_episode(env, policy, rng)
print("states ", [mdp.state_names[s] for s in states])
print("actions", [mdp.action_names[a] for a in actions])
print("rewards", rewards)""",
    "mc_policy_evaluation": """\
V_mc = mc_policy_evaluation(env, policy, 1.0, 300, rng)
for s in range(1, 6):
    print(f"{mdp.state_names[s]}: MC {V_mc[s]:.3f}   true {true_values[s]:.3f}")""",
    "td0_update": """\
V = np.zeros(3)
delta = td0_update(V, 0, 1.0, 1, False, 0.5, 0.9)   # target 1 + 0.9 * 0, so delta = 1 and V[0] = 0.5
print(delta, V)""",
    "td0_policy_evaluation": """\
V_td = td0_policy_evaluation(env, policy, 1.0, 0.1, 300, rng)
for s in range(1, 6):
    print(f"{mdp.state_names[s]}: TD(0) {V_td[s]:.3f}   true {true_values[s]:.3f}")""",
    "epsilon_greedy": """\
draws = [epsilon_greedy(np.array([1.0, 2.0, 2.0, 0.0]), 0.1, rng) for _ in range(2000)]
print("action counts (two greedy actions, epsilon 0.1):", np.bincount(draws, minlength=4))""",
    "boltzmann": """\
draws = [boltzmann(np.array([1000.0, 1001.0]), 1.0, rng) for _ in range(2000)]
print("counts for Q = [1000, 1001], beta 1:", np.bincount(draws, minlength=2), "(expect about 27% / 73%)")""",
    "q_learning_update": """\
Q = np.zeros((2, 2))
print(q_learning_update(Q, 0, 1, -1.0, 1, False, 0.5, 1.0), Q)""",
    "sarsa_update": """\
Q = np.zeros((2, 2))
print(sarsa_update(Q, 0, 1, -1.0, 1, 0, False, 0.5, 1.0), Q)""",
    "q_learning": """\
Q_q, returns_q = q_learning(env, 1.0, 0.5, 0.1, 300, rng)
print("Q-learning, mean return of the last 50 episodes:", np.mean(returns_q[-50:]))""",
    "sarsa": """\
Q_s, returns_s = sarsa(env, 1.0, 0.5, 0.1, 300, rng)
print("SARSA, mean return of the last 50 episodes:", np.mean(returns_s[-50:]))""",
    "softmax_policy": """\
print(softmax_policy(np.array([[0.0, 1.0, 1000.0], [0.0, 0.0, 0.0]])))   # no overflow""",
    "log_policy_gradient": """\
print(log_policy_gradient(np.zeros((2, 3)), 0, 2))   # row 0: 1[b = a] - 1/3""",
    "reinforce_gradient": """\
# The lecture's day 1: route 1 to work (40 minutes), route 2 home (10 minutes).
g = reinforce_gradient(np.zeros((mdp.n_states, mdp.n_actions)), np.array([0, 1]), np.array([0, 0]),
                       np.array([-40.0, -10.0]), 1.0)
print(g)""",
    "reinforce": """\
theta, returns = reinforce(env, 1.0, 0.001, 300, rng)
print("mean return, first / last 50 episodes:", np.mean(returns[:50]), np.mean(returns[-50:]))""",
}

# The closing demo/plot cell of each module (tagged "demo").
_DEMO = {
    "dp": """\
%matplotlib inline
from course_rl import plotting
# One colour scale for both panels: equal colours mean equal values.
display(plotting.value_heatmaps(mdp, {"V_pi (your policy_evaluation)": V_pi, "V* (your value_iteration)": V_star}))""",
    "mc": """\
import matplotlib.pyplot as plt
env.reset(seed=1)
for n in [1, 10, 100, 1000]:
    V = mc_policy_evaluation(env, policy, 1.0, n, rng)
    plt.plot(range(1, 6), V[1:6], marker="o", label=f"after {n} episode{'s' if n > 1 else ''}")
plt.plot(range(1, 6), true_values[1:6], "k--", label="true V (1/6 ... 5/6)")
plt.xticks(range(1, 6), mdp.state_names[1:6]); plt.xlabel("state"); plt.ylabel("V(s), estimated")
plt.legend(); plt.title("Your MC estimates on the random walk"); plt.show()""",
    "td": """\
import matplotlib.pyplot as plt
env.reset(seed=1)
for n in [1, 10, 100]:
    V = td0_policy_evaluation(env, policy, 1.0, 0.1, n, rng)
    plt.plot(range(1, 6), V[1:6], marker="o", label=f"after {n} episode{'s' if n > 1 else ''}")
plt.plot(range(1, 6), true_values[1:6], "k--", label="true V (1/6 ... 5/6)")
plt.xticks(range(1, 6), mdp.state_names[1:6]); plt.xlabel("state"); plt.ylabel("V(s), estimated")
plt.legend(); plt.title("Your TD(0) estimates on the random walk (alpha 0.1)"); plt.show()""",
    "q_learning": """\
import matplotlib.pyplot as plt
window = 10   # each point: the mean return of the `window` episodes ending there
smooth = lambda x: np.convolve(x, np.ones(window) / window, mode="valid")
episodes = np.arange(window, len(returns_q) + 1)
plt.plot(episodes, smooth(returns_s), label="SARSA"); plt.plot(episodes, smooth(returns_q), label="Q-learning")
plt.ylim(-150, 0); plt.xlabel("episode"); plt.ylabel(f"return (mean of the last {window} episodes)")
plt.legend(); plt.title("Online returns on the cliff (epsilon 0.1, alpha 0.5)"); plt.show()""",
    "reinforce": """\
import matplotlib.pyplot as plt
window = 20   # each point: the mean return of the `window` episodes ending there
plt.plot(np.arange(window, len(returns) + 1), np.convolve(returns, np.ones(window) / window, mode="valid"))
plt.xlabel("episode"); plt.ylabel(f"return (mean of the last {window} episodes)")
plt.title("Your REINFORCE on the lecture's commute")
plt.show()
print(np.round(softmax_policy(theta), 2))""",
}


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
    if module not in MODULES:
        raise ValueError(f"unknown exercise module {module!r}; choose from {', '.join(MODULES)}")
    root = Path(course) if course is not None else find_course_repository()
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
    return name


def _is_exercise(segment) -> bool:
    """A function the student writes: it holds a solution block (or, in a stub, raises NotImplementedError)."""
    if segment.kind != "function":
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

    docstring = next((s.docstring for s in segments if s.kind == "docstring"), "") or ""
    title, _, body = docstring.partition("\n")
    cells.append(markdown(f"# `{module}`: {title.strip() or TITLES[module]}\n\n"
                          f"{_markdown_of_docstring(body.strip())}"))
    cells.append(markdown(
        "## How to work in this notebook\n\n"
        "1. Run the *given* cell (imports and helpers).\n"
        "2. Write each function in its cell (tagged `exercise`): replace the "
        "`raise NotImplementedError(...)` line. The cell below each one tries it on a small example.\n"
        f"3. Run the **check** cell: it runs the course's public tests on the code you executed here "
        f"(the same tests as `course-rl check {module}`).\n"
        + ("4. The demo cells at the end use *your* functions.\n\n" if module in _DEMO else "\n") +
        "Keep the first comment line of the given and exercise cells: the check cell finds your code by it."
    ))

    given = [s.source for s in segments
             if s.kind in ("code", "class") or (s.kind == "function" and not _is_exercise(s))]
    given_text = "".join(given).strip("\n")
    cells.append(code(f"{_marker(module, 'given code')} (imports and helpers; run it, no need to change it)\n"
                      f"{given_text}\n", ["given"], role="given", module=module))
    if module in _SETUP:
        cells.append(code(_SETUP[module], ["demo"], role="setup", module=module))

    exercises = _dependency_order([s for s in segments if _is_exercise(s)])
    for segment in exercises:
        body_text = (segment.source if solutions else segment.stub).strip("\n")
        cells.append(markdown(f"## `{_signature(segment.source, segment.name)}`\n\n"
                              f"{_markdown_of_docstring(segment.docstring or '')}"))
        cells.append(code(f"{_marker(module, 'exercise: ' + segment.name)}\n{body_text}\n", ["exercise"],
                          role="exercise", module=module, function=segment.name))
        if segment.name in _TRY:
            cells.append(code(_TRY[segment.name], ["demo"], role="try", module=module, function=segment.name))

    cells.append(markdown(
        f"## Check your code\n\nRuns the public tests of `{module}` on the given cell and your exercise "
        "cells as you last executed them."
    ))
    cells.append(code(
        "from course_rl.notebooks import check_notebook_code\n"
        f"passed = check_notebook_code({module!r}, In)", ["check"], role="check", module=module))
    if module in _DEMO:
        cells.append(markdown("## Demo: your code at work"))
        cells.append(code(_DEMO[module], ["demo"], role="demo", module=module))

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
            target.write_bytes(notebook_for_module(module, solutions=args.solutions, course=course))
        except OSError as problem:
            parser.error(f"--out {out}: cannot write {target.name} ({problem.strerror or problem})")
        # What the exercise cells hold: the references' solutions, or stubs to fill in.
        kind = "solutions filled in" if args.solutions else "stubs to fill in"
        print(f"wrote {target}  ({kind}, built from {_display_source(path)})")
    return status

