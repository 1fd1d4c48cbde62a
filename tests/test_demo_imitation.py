"""`course-rl demo imitation`: its three parts on the references, the stubs and a half-written folder.

Values printed by the demo are checked against computations done here
(linear solves, backward recursions, the advantage weighting written out),
never against numbers copied from a run.
"""

from __future__ import annotations

import io
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from course_rl import cli
from course_rl.envs import make_mdp

ROOT = Path(__file__).resolve().parent.parent
WIDTH = 80
SMALL = ["--runs", "2"]


def run_demo(capsys, *argv, stdin: str | None = None, monkeypatch=None):
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    try:
        code = cli.main(["demo", "imitation", *argv])
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def values(mdp, policy):
    live = ~np.asarray(mdp.terminal)
    P_pi = np.einsum("sa,sat->st", policy, mdp.P)[np.ix_(live, live)]
    V = np.zeros(mdp.n_states)
    V[live] = np.linalg.solve(np.eye(int(live.sum())) - mdp.gamma * P_pi, np.sum(policy * mdp.R, axis=1)[live])
    return V


def optimal(mdp):
    V = np.zeros(mdp.n_states)
    for _ in range(5000):
        Q = mdp.R + mdp.gamma * np.einsum("sat,t->sa", mdp.P, V)
        V_new = np.where(mdp.terminal, 0.0, Q.max(axis=1))
        if np.max(np.abs(V_new - V)) < 1e-12:
            break
        V = V_new
    return np.eye(mdp.n_actions)[np.argmax(Q, axis=1)]


def row(out: str, first: str, after: str = "") -> list[str]:
    """The words of the first line starting with the word ``first`` after the text ``after``."""
    line = next(line for line in out[out.index(after):].splitlines() if line.split() and line.split()[0] == first)
    return line.split()


def test_default_run_shows_the_three_parts_in_80_columns(capsys):
    code, out, err = run_demo(capsys)
    assert code == 0, err
    for heading in ("Behaviour cloning of 3 expert episodes on FrozenLake4x4-v0", "horizon H",
                    "V(start) against expert labels on FrozenLake4x4-v0", "gap closed by DAgger",
                    "MARWIL on 20 noisy episodes of Gridworld5x5-v0", "pi~ (exact A^pi) V", "clone (* never"):
        assert heading in out, heading
    assert not [line for line in out.splitlines() if len(line) > WIDTH]


def test_printed_values_match_independent_computations(capsys):
    code, out, err = run_demo(capsys, *SMALL)
    assert code == 0, err
    lake, grid = make_mdp("FrozenLake4x4-v0"), make_mdp("Gridworld5x5-v0")
    # the expert's values (the DAgger table's header, the MARWIL footer)
    V_lake = float(lake.initial @ values(lake, optimal(lake)))
    assert f"expert {V_lake:.4f}" in out
    expert = optimal(grid)
    assert f"expert {float(grid.initial @ values(grid, expert)):.3f}" in out
    # the exact advantage-weighted column: pi~ proportional to pi exp(beta A^pi), A^pi by a linear solve
    behaviour = 0.3 * expert + 0.7 / grid.n_actions
    V = values(grid, behaviour)
    A = grid.R + grid.gamma * np.einsum("sat,t->sa", grid.P, V) - V[:, None]
    assert f"behaviour policy {float(grid.initial @ V):.3f}" in out
    for beta, first in ((0.0, "0"), (0.5, "0.5"), (2.0, "2")):
        w = behaviour * np.exp(beta * (A - A.max(axis=1, keepdims=True)))
        tilde = w / w.sum(axis=1, keepdims=True)
        assert row(out, first, "MARWIL on 20")[-1] == f"{float(grid.initial @ values(grid, tilde)):.3f}"
    # the horizon table's expert column: E sum_{t<H} gamma^t r_t by backward recursion
    P_pi, r_pi = np.einsum("sa,sat->st", optimal(lake), lake.P), np.sum(optimal(lake) * lake.R, axis=1)
    V_h = np.zeros(lake.n_states)
    for h in range(1, 101):
        V_h = np.where(lake.terminal, 0.0, r_pi + lake.gamma * P_pi @ V_h)
        if h in (5, 10, 20, 50, 100):
            assert row(out, str(h), "horizon H")[1] == f"{float(lake.initial @ V_h):.4f}", h


def test_dagger_with_one_iteration_is_the_bc_row(capsys):
    code, out, _ = run_demo(capsys, *SMALL)
    assert code == 0
    k1 = row(out, "1", "DAgger labels")
    assert k1[1] == k1[3] and k1[2] == k1[4]  # k = 1: DAgger is cloning the same expert episodes


def test_marwil_beats_cloning_on_the_noisy_data(capsys):
    code, out, _ = run_demo(capsys, *SMALL)
    assert code == 0
    lines = out[out.index("MARWIL on 20"):].splitlines()
    marwil = [float(line.split()[-3]) for line in lines if re.match(r"^(0 \(BC\)|0\.25|0\.5|0\.75|1|2) ", line)]
    assert len(marwil) == 6 and all(v > marwil[0] for v in marwil[1:]), marwil


def test_plot_writes_a_png_whose_text_and_legends_fit(capsys, tmp_path, monkeypatch):
    import figure_checks

    from course_rl.demos import imitation as demo

    built = []
    original = demo.build_figure
    monkeypatch.setattr(demo, "build_figure", lambda *a, **k: built.append(original(*a, **k)) or built[-1])
    target = tmp_path / "imitation.png"
    code, out, err = run_demo(capsys, *SMALL, "--plot", str(target))
    assert code == 0, err
    assert target.read_bytes()[:4] == b"\x89PNG" and f"Wrote {target}" in out
    assert len(built) == 1 and len(built[0].axes) == 3
    assert figure_checks.problems(built[0]) == []


def test_step_pauses_after_each_part(capsys, monkeypatch):
    code, _, err = run_demo(capsys, *SMALL, "--step", stdin="\n\n\n", monkeypatch=monkeypatch)
    assert code == 0
    assert err.count("[Enter:") == 2


def test_on_the_stubs_each_part_says_one_line_and_exit_1(capsys):
    code, out, err = run_demo(capsys, *SMALL, "--impl", "exercises")
    assert code == 1 and "Traceback" not in err
    for part in ("Behaviour cloning", "BC against DAgger", "MARWIL"):
        assert f"{part} not shown: " in out and "is not implemented yet" in out


def test_only_marwil_missing_leaves_the_other_parts(capsys, tmp_path):
    folder = tmp_path / "student"
    folder.mkdir()
    for module in ("dp", "mc"):
        shutil.copy(ROOT / "solutions" / f"{module}.py", folder / f"{module}.py")
    source = (ROOT / "solutions" / "imitation.py").read_text()
    stub = (ROOT / "exercises" / "imitation.py").read_text()
    start = source.index("def marwil(")
    (folder / "imitation.py").write_text(source[:start] + stub[stub.index("def marwil("):])
    code, out, err = run_demo(capsys, *SMALL, "--impl", str(folder))
    assert code == 0, err
    assert "MARWIL not shown: marwil in " in out and "is not implemented yet" in out
    assert "horizon H" in out and "gap closed by DAgger" in out


@pytest.mark.parametrize("env", ["FrozenLake8x8-v0", "Gridworld4x4-v0"])
def test_another_env_runs_all_parts_on_it(capsys, env):
    code, out, err = run_demo(capsys, "--runs", "1", "--env", env)
    assert code == 0, err
    assert f"BC and DAgger on {env}, MARWIL on {env}" in out
    assert not [line for line in out.splitlines() if len(line) > WIDTH]


@pytest.mark.parametrize("argv, fragment", [
    (["--episodes", "3"], "does not take --episodes"),
    (["--runs", "0"], "--runs must be a positive integer"),
    (["--env", "NoSuch-v0"], "unknown environment"),
])
def test_bad_options_are_one_line_exit_2(capsys, argv, fragment):
    code, _, err = run_demo(capsys, *argv)
    assert code == 2 and fragment in err and "Traceback" not in err
