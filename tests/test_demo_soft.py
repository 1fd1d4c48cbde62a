"""``course-rl demo soft``: what it shows follows from the problem, checked against values computed here.

On the cliff with gamma 0.9 and a uniform prior: V*(start) = -(1 - 0.9^13) / 0.1 (the 13-step shortest path),
the prior's own value by a linear solve, and the bounded optimizer's bounds
V* - tau log 4 / (1 - gamma) <= V_tau <= V* and V_tau >= V_pi0; V_tau is non-increasing in tau
(its derivative is -KL(pi_tau || pi_0) <= 0).
"""

from __future__ import annotations

import re

import numpy as np

from course_rl.demos.common import make_mdp
from exact_values import policy_value
from test_demos import run_demo


def _limits(out):
    found = re.search(r"limits: tau 0.001 \(the optimizer, V\*\): (-?[\d.]+)\n\s+tau 100000 \(the prior's value\): "
                      r"(-?[\d.]+)", out)
    assert found, out
    return float(found.group(1)), float(found.group(2))


def test_the_limits_are_the_optimizer_and_the_prior(capsys):
    code, out, err = run_demo(capsys, "soft", "--episodes", "5", "--runs", "1")
    assert code == 0, err
    optimizer, prior = _limits(out)
    v_star = -(1 - 0.9 ** 13) / 0.1
    assert v_star - 1e-3 * np.log(4) / 0.1 - 0.005 <= optimizer <= v_star + 0.005
    mdp = make_mdp("CliffWalking-v0", 0.9)
    v_prior = policy_value(mdp, np.full((mdp.n_states, mdp.n_actions), 0.25))[int(np.argmax(mdp.initial))]
    assert abs(prior - v_prior) < 0.2


def test_the_value_falls_as_tau_grows_and_the_policy_gets_more_random(capsys):
    code, out, _ = run_demo(capsys, "soft", "--episodes", "5", "--runs", "1")
    assert code == 0
    rows = re.findall(r"^\s*([\d.]+)\s+(-[\d.]+)\s+([\d.]+)$", out, re.M)
    taus, values, entropies = (np.array([float(r[i]) for r in rows]) for i in range(3))
    assert list(taus) == [10, 3, 1, 0.3, 0.1]
    assert np.all(np.diff(values) > 0) and np.all(np.diff(entropies) < 0)
    curve = re.search(r"^V\(start\)((?:\s+-[\d.]+)+)$", out, re.M)
    assert curve and np.all(np.diff([float(x) for x in curve.group(1).split()]) < 0)


def test_gamma_one_and_models_without_terminal_states_are_refused_in_one_line(capsys):
    code, out, err = run_demo(capsys, "soft", "--gamma", "1")
    assert code == 2 and "needs gamma < 1" in err and len(err.strip().splitlines()) <= 2
    code, out, err = run_demo(capsys, "soft", "--env", "Gridworld5x5-v0")
    assert code == 2 and "needs an episodic model" in err
