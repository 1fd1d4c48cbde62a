"""`course-rl demo policy-gradient`: the ladder REINFORCE -> + baseline -> + reward-to-go -> A2C -> PPO.

Checked on facts that follow from the problem, not on numbers copied from a run: the exact variance table's
estimators share their mean (the gradient of J; gamma 1 on the commute) and their total variance falls rung
by rung, and the largest one is recomputed here by enumerating the commute's episodes by hand.
"""

from __future__ import annotations

import io
import re
import sys

import numpy as np
import pytest

from course_rl import cli
from course_rl.envs import make_mdp

WIDTH = 80
RUNGS = ("REINFORCE (whole return)", "+ baseline", "+ reward-to-go", "A2C (critic)", "PPO (clip, 4 epochs)")
SMALL = ("--episodes", "40", "--runs", "2")


def run_demo(capsys, *argv, stdin=None, monkeypatch=None):
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    try:
        code = cli.main(["demo", "policy-gradient", *argv])
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def variance_rows(out: str) -> list[tuple[float, float]]:
    """(|E[g] - E[g_1]|, total variance) of each row of the exact table."""
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("g = sum_t Psi_t")) + 2
    rows = []
    for line in lines[start:start + 4]:
        *_, gap, variance = line.split()
        rows.append((float(gap), float(variance)))
    return rows


def whole_return_variance_by_hand() -> float:
    """Total variance of g = R(xi) sum_t grad log pi(a_t|s_t) at theta = 0 on the commute, enumerated here.

    The commute is deterministic in its states (home -> work -> home, then terminal) and its rewards
    r(s, a) are fixed per step, so an episode is a pair of actions (a_0, a_1), each of probability 1/4; with
    two actions the score of a in its row is onehot(a) - (1/2, 1/2).
    """
    mdp = make_mdp("LectureCommute-v0")
    table = mdp.reward_table()
    values = []
    for a0 in range(2):
        for a1 in range(2):
            s1 = int(np.argmax(mdp.P[0, a0]))
            R = table[0, a0, s1] + mdp.gamma * table[s1, a1, int(np.argmax(mdp.P[s1, a1]))]
            g = np.zeros((mdp.n_states, 2))
            g[0] = np.eye(2)[a0] - 0.5
            g[s1] += np.eye(2)[a1] - 0.5
            values.append(R * g)
    mean = np.mean(values, axis=0)
    return float(np.mean([np.sum((v - mean) ** 2) for v in values]))


def test_default_shows_every_rung_the_exact_table_and_the_policies(capsys):
    code, out, err = run_demo(capsys, *SMALL)
    assert code == 0, err
    for rung in RUNGS:
        assert re.search(rf"^{re.escape(rung)}\s+-?\d", out, re.M), rung   # its row of the learning table
    assert out.count("0.") > 10 and "Final policies pi_theta(a|s), run 1" in out
    rows = variance_rows(out)
    assert [mean_gap for mean_gap, _ in rows] == [0.0] * 4            # one mean: the gradient of J
    variances = [v for _, v in rows]
    assert variances == sorted(variances, reverse=True) and variances[0] > variances[-1]
    assert variances[0] == pytest.approx(whole_return_variance_by_hand(), rel=1e-3)
    assert not [line for line in out.splitlines() if len(line) > WIDTH]


def test_step_pauses_after_each_rung(capsys, monkeypatch):
    code, out, err = run_demo(capsys, *SMALL, "--step", stdin="\n" * 100, monkeypatch=monkeypatch)
    assert code == 0
    assert err.count("[Enter: next rung") == len(RUNGS)


def test_plot_writes_a_png(capsys, tmp_path):
    path = tmp_path / "pg.png"
    code, out, err = run_demo(capsys, *SMALL, "--plot", str(path))
    assert code == 0, err
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"Wrote {path}" in out


def test_stubs_leave_every_part_out_in_one_line_each(capsys):
    code, out, err = run_demo(capsys, *SMALL, "--impl", "exercises")
    assert code == 1   # nothing could be shown (common.Session.exit_status)
    for rung in RUNGS:
        assert f"{rung} not shown: " in out and "is not implemented yet" in out
    assert "The exact variance table not shown: " in out


def test_a_model_without_terminal_states_is_refused_in_one_line(capsys):
    code, out, err = run_demo(capsys, "--env", "Gridworld5x5-v0")
    assert code == 2 and "needs an episodic model (terminal states)" in err
    assert len(err.strip().splitlines()) <= 2   # argparse's usage line, then the error
