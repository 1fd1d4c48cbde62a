"""What grading feedback looks like to a student: an MDP printed line by line, readably."""

from __future__ import annotations

import numpy as np

from autograder.tests.grading_cases import describe_mdp
from course_rl import TabularMDP


def test_a_small_mdp_prints_one_indented_line_per_state_and_action():
    P = np.zeros((3, 2, 3))
    P[0, 0, 1], P[0, 1, 2] = 1.0, 1.0
    P[1, :, 0], P[1, :, 2] = 0.25, 0.75
    P[2, :, 2] = 1.0
    R = np.array([[1.0, -0.5], [0.125, 2.0], [0.0, 0.0]])
    text = describe_mdp(TabularMDP(P, R, 0.9, terminal=[False, False, True]))
    lines = text.splitlines()
    assert lines[0] == "MDP with S=3, A=2, gamma=0.9, terminal=[2]"
    assert len(lines) == 1 + 3 * 2 and all(line.startswith("  s=") for line in lines[1:])
    assert "" not in lines
    assert "  s=1, a=0: p(s'|s,a) = [0.25, 0.  , 0.75], r(s,a) = 0.125" in lines
