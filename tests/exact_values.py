"""Independent truth for the project's tests: V_pi by one linear solve (course_rl has no solver).

On the non-terminal states N the Bellman expectation equation V = r_pi + gamma P_pi V
is the linear system

    (I - gamma P_pi[N, N]) V[N] = r_pi[N],   P_pi[s, s'] = sum_a pi(a|s) p(s'|s, a),  r_pi(s) = sum_a pi(a|s) r(s, a),

and V = 0 on terminal states (absorbing, zero reward).  Shared by test_catalog,
test_demos and the test_solutions_* files, so that one tested formula is the truth.
"""

from __future__ import annotations

import numpy as np


def policy_value(mdp, policy) -> np.ndarray:
    """V_pi (S,) of ``policy`` (S, A) on ``mdp`` by the linear solve above."""
    policy = np.asarray(policy, dtype=float)
    live = ~np.asarray(mdp.terminal, dtype=bool)
    P_pi = np.einsum("sa,sat->st", policy, mdp.P)
    r_pi = np.sum(policy * mdp.R, axis=1)
    V = np.zeros(mdp.n_states)
    V[live] = np.linalg.solve(np.eye(int(live.sum())) - mdp.gamma * P_pi[np.ix_(live, live)], r_pi[live])
    return V
