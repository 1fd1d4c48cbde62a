"""Exact policy-gradient quantities on a small layered MDP, for the project's tests.

Shared by test_solutions_reinforce (the reference against exact computations)
and test_content_claims (the claims of solutions/reinforce.py's docstring):

* ``layered_mdp(gamma)``: every episode ends within 3 steps, so every episode
  can be enumerated with its probability (``all_episodes``);
* ``exact_J`` (J(theta) = initial @ V_pi, V_pi by a linear solve) and
  ``fd_gradient_J`` (central finite differences of it): the truth grad J;
* ``expectation(mdp, theta, estimate)``: the exact expectation of any
  one-episode estimate, the sum over every episode of p(xi) * estimate(xi);
* ``visits(mdp, theta, discount)``: d(s) = sum_t discount^t P(s_t = s), the
  expected (discounted) number of visits, by a linear solve.
"""

from __future__ import annotations

import numpy as np

from course_rl import TabularMDP
from exact_values import policy_value

#: A fixed, non-uniform set of logits for the layered MDP (state 3 is terminal).
THETA = np.array([[0.3, -0.2], [1.0, 0.1], [-0.5, 0.4], [0.0, 0.0]])


def softmax(theta) -> np.ndarray:
    """pi(a|s) = exp(theta[s, a]) / sum_b exp(theta[s, b]), row by row."""
    pi = np.exp(theta - theta.max(axis=1, keepdims=True))
    return pi / pi.sum(axis=1, keepdims=True)


def layered_mdp(gamma):
    """0 --> {1, 2} --> 2 --> end (state 3, terminal).  Two actions everywhere.

    s0: a0 reward 1, to s1 w.p. 0.7 / s2 w.p. 0.3;  a1 reward 0, to s1 0.2 / s2 0.8.
    s1: a0 reward 2, ends;  a1 reward 0.5, to s2 or the end w.p. 1/2 each.
    s2: a0 reward 3, ends;  a1 reward -2, ends.

    State 2 can be reached at t = 1 or t = 2, so its visits are discounted by
    different powers of gamma (what makes d(s) / d_gamma(s) differ by state).
    """
    P = np.zeros((4, 2, 4))
    P[0, 0, [1, 2]] = [0.7, 0.3]
    P[0, 1, [1, 2]] = [0.2, 0.8]
    P[1, 0, 3] = 1.0
    P[1, 1, [2, 3]] = [0.5, 0.5]
    P[2, :, 3] = 1.0
    P[3, :, 3] = 1.0
    R = np.array([[1.0, 0.0], [2.0, 0.5], [3.0, -2.0], [0.0, 0.0]])
    return TabularMDP(P, R, gamma, [False, False, False, True], [1.0, 0.0, 0.0, 0.0])


def exact_J(mdp, theta):
    """J(theta) = sum_s initial(s) V_pi(s), V_pi by linear solve on the live states."""
    return float(mdp.initial @ policy_value(mdp, softmax(theta)))


def fd_gradient_J(mdp, theta, h=1e-6):
    """grad J by central finite differences of the exact J (error ~1e-10 here)."""
    grad = np.zeros_like(theta)
    for index in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[index] = h
        grad[index] = (exact_J(mdp, theta + step) - exact_J(mdp, theta - step)) / (2 * h)
    return grad


def all_episodes(mdp, theta):
    """Every episode (states, actions, rewards, probability) from state 0 (the MDP is layered)."""
    pi = softmax(theta)
    finished = []

    def extend(s, states, actions, rewards, prob):
        for a in range(mdp.n_actions):
            for s_next in np.flatnonzero(mdp.P[s, a]):
                p = prob * pi[s, a] * mdp.P[s, a, s_next]
                step = (states + [s], actions + [a], rewards + [mdp.R[s, a]])
                if mdp.terminal[s_next]:
                    finished.append((*step, p))
                else:
                    extend(int(s_next), *step, p)

    extend(0, [], [], [], 1.0)
    assert abs(sum(p for *_, p in finished) - 1.0) < 1e-12
    return finished


def expectation(mdp, theta, estimate):
    """E_xi[estimate(states, actions, rewards)], exactly: the sum over every episode."""
    return sum(p * estimate(s, a, r) for s, a, r, p in all_episodes(mdp, theta))


def visits(mdp, theta, discount):
    """d(s) = sum_t discount^t P(s_t = s) on every state (0 on terminal ones), by a linear solve."""
    live = ~mdp.terminal
    P_pi = np.einsum("sa,sat->st", softmax(theta), mdp.P)[np.ix_(live, live)]
    d = np.zeros(mdp.n_states)
    d[live] = mdp.initial[live] @ np.linalg.inv(np.eye(int(live.sum())) - discount * P_pi)
    return d
