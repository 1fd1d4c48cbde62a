"""solutions/dp.py against independent truth computed here.

Truth: V_pi by a linear solve of the Bellman equation on the non-terminal
states, V_pi = (I - gamma P_pi)^-1 r_pi; V* by brute force over all
deterministic policies (small MDPs) or by the Bellman optimality equation;
Sutton & Barto's published tables (Examples 3.5 and 4.1).
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

from course_rl import TabularMDP
from course_rl.envs import make_mdp
from course_rl.impl import load_module
from exact_values import policy_value as exact_policy_value  # (I - gamma P_pi) V = r_pi on the live states

dp = load_module("solutions", "dp")


# ------------------------------------------------------------------ truth
def loop_q(mdp, V):
    """Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s') by explicit loops, V masked to 0 on terminal states."""
    S, A = mdp.n_states, mdp.n_actions
    Q = np.zeros((S, A))
    for s in range(S):
        if mdp.terminal[s]:
            continue
        for a in range(A):
            Q[s, a] = mdp.R[s, a] + mdp.gamma * sum(
                mdp.P[s, a, t] * (0.0 if mdp.terminal[t] else V[t]) for t in range(S)
            )
    return Q


def one_hot(actions, n_actions):
    policy = np.zeros((len(actions), n_actions))
    policy[np.arange(len(actions)), actions] = 1.0
    return policy


def brute_force_optimum(mdp):
    """V*(s) = max over all A^S deterministic policies of V_pi(s) (an optimal deterministic policy exists)."""
    best = np.full(mdp.n_states, -np.inf)
    for actions in itertools.product(range(mdp.n_actions), repeat=mdp.n_states):
        best = np.maximum(best, exact_policy_value(mdp, one_hot(actions, mdp.n_actions)))
    return best


def random_mdp(seed, *, with_terminal, episodic_gamma_one=False):
    """A random MDP: S in 2..6, A in 1..3, random sparse-ish P and normal R.

    With terminal states, every action of every live state reaches a terminal
    state with probability >= 0.2, so every policy ends (needed for gamma = 1)
    and T_pi contracts by at least 0.8 per sweep.
    """
    rng = np.random.default_rng(seed)
    S = int(rng.integers(2, 7))
    A = int(rng.integers(1, 4))
    P = rng.dirichlet(np.full(S, 0.5), size=(S, A))
    R = rng.normal(size=(S, A))
    terminal = np.zeros(S, dtype=bool)
    if with_terminal:
        terminal[rng.choice(S, size=int(rng.integers(1, S)), replace=False)] = True
        to_terminal = np.zeros(S)
        to_terminal[terminal] = 1.0 / terminal.sum()
        P = 0.8 * P + 0.2 * to_terminal
        P[terminal] = 0.0
        P[terminal, :, terminal] = 0.0
        for t in np.flatnonzero(terminal):
            P[t, :, t] = 1.0
        R[terminal] = 0.0
    gamma = 1.0 if episodic_gamma_one else float(rng.uniform(0.0, 0.95))
    return TabularMDP(P, R, gamma, terminal)


def random_policy(mdp, seed):
    return np.random.default_rng(seed + 10_000).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)


CASES = (
    [pytest.param(seed, False, False, id=f"seed{seed}-no-terminal") for seed in range(12)]
    + [pytest.param(seed, True, False, id=f"seed{seed}-terminal") for seed in range(12)]
    + [pytest.param(seed, True, True, id=f"seed{seed}-gamma1") for seed in range(12)]
)


# ------------------------------------------------------------------ backups
@pytest.mark.parametrize("seed, with_terminal, gamma_one", CASES)
def test_backup_and_q_from_v_match_explicit_loops(seed, with_terminal, gamma_one):
    mdp = random_mdp(seed, with_terminal=with_terminal, episodic_gamma_one=gamma_one)
    policy = random_policy(mdp, seed)
    V = np.random.default_rng(seed).normal(size=mdp.n_states)  # nonzero on terminal states too: must be masked
    V.setflags(write=False)  # the backup must not modify V
    Q = dp.q_from_v(mdp, V)
    np.testing.assert_allclose(Q, loop_q(mdp, V), rtol=1e-12, atol=1e-12)
    V_new = dp.bellman_expectation_backup(mdp, policy, V)
    np.testing.assert_allclose(V_new, np.sum(policy * loop_q(mdp, V), axis=1), rtol=1e-12, atol=1e-12)
    assert np.all(V_new[mdp.terminal] == 0.0)


def test_backup_returns_a_new_array():
    mdp = random_mdp(3, with_terminal=True)
    V = np.ones(mdp.n_states)
    V_new = dp.bellman_expectation_backup(mdp, random_policy(mdp, 3), V)
    assert V_new is not V and np.all(V == 1.0)


def test_bad_inputs_are_value_errors():
    mdp = random_mdp(1, with_terminal=False)
    with pytest.raises(ValueError, match="policy must have shape"):
        dp.policy_evaluation(mdp, np.ones((mdp.n_states + 1, mdp.n_actions)))
    with pytest.raises(ValueError, match="probability distributions"):
        dp.policy_evaluation(mdp, np.full((mdp.n_states, mdp.n_actions), 2.0))
    with pytest.raises(ValueError, match="V must have shape"):
        dp.q_from_v(mdp, np.zeros(mdp.n_states + 2))
    with pytest.raises(ValueError, match="tol"):
        dp.value_iteration(mdp, tol=0.0)


# ------------------------------------------------------------------ evaluation
@pytest.mark.parametrize("seed, with_terminal, gamma_one", CASES)
def test_policy_evaluation_matches_linear_solve(seed, with_terminal, gamma_one):
    mdp = random_mdp(seed, with_terminal=with_terminal, episodic_gamma_one=gamma_one)
    policy = random_policy(mdp, seed)
    tol = 1e-10
    V = dp.policy_evaluation(mdp, policy, tol=tol)
    # Stopping after a change < tol leaves an error <= tol * c / (1 - c) with c the
    # contraction factor: gamma, or 0.8 when gamma = 1 (see random_mdp).
    c = 0.8 if gamma_one else mdp.gamma
    np.testing.assert_allclose(V, exact_policy_value(mdp, policy), rtol=0, atol=tol * c / (1 - c) + 1e-12)
    assert np.all(V[mdp.terminal] == 0.0)


@pytest.mark.parametrize("seed, with_terminal, gamma_one", CASES)
def test_exact_policy_evaluation_solves_the_bellman_equation(seed, with_terminal, gamma_one):
    """dp.exact_policy_evaluation (the linear solve policy_iteration uses) is V_pi.

    Two checks: it is the fixed point of the Bellman expectation equation written
    with explicit loops, V(s) = sum_a pi(a|s) Q_V(s, a) (residual at round-off
    level), and it equals this file's own linear solve.
    """
    mdp = random_mdp(seed, with_terminal=with_terminal, episodic_gamma_one=gamma_one)
    policy = random_policy(mdp, seed)
    V = dp.exact_policy_evaluation(mdp, policy)
    assert V.shape == (mdp.n_states,) and np.all(V[mdp.terminal] == 0.0)
    residual = np.where(mdp.terminal, 0.0, np.sum(policy * loop_q(mdp, V), axis=1)) - V
    assert np.max(np.abs(residual)) < 1e-9 * (1 + np.max(np.abs(V)))
    np.testing.assert_allclose(V, exact_policy_value(mdp, policy), rtol=0, atol=1e-9)


def test_policy_evaluation_without_ending_is_an_error(monkeypatch):
    monkeypatch.setattr(dp, "MAX_SWEEPS", 2000)  # the module's safety net, shortened to keep the test fast
    # gamma = 1 and a policy that stays forever in a state paying 1: V is infinite.
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0   # action 0 loops on state 0
    P[0, 1, 1] = 1.0   # action 1 ends
    P[1, :, 1] = 1.0
    R = np.array([[1.0, 0.0], [0.0, 0.0]])
    mdp = TabularMDP(P, R, 1.0, [False, True])
    with pytest.raises(RuntimeError, match="did not converge"):
        dp.policy_evaluation(mdp, np.array([[1.0, 0.0], [1.0, 0.0]]), tol=1e-3)


# ------------------------------------------------------------------ greedy
def test_greedy_policy_one_hot_ties_to_lowest_index():
    Q = np.array([[1.0, 3.0, 3.0], [0.0, 0.0, 0.0], [-1.0, -2.0, -0.5]])
    np.testing.assert_array_equal(dp.greedy_policy(Q), [[0, 1, 0], [1, 0, 0], [0, 0, 1]])


# ------------------------------------------------------------------ control
OPTIMALITY_CASES = [c for c in CASES]


@pytest.mark.parametrize("seed, with_terminal, gamma_one", OPTIMALITY_CASES)
def test_value_and_policy_iteration_are_optimal(seed, with_terminal, gamma_one):
    """V equals the brute-force optimum over all deterministic policies; the returned policy achieves it."""
    mdp = random_mdp(seed, with_terminal=with_terminal, episodic_gamma_one=gamma_one)
    V_star = brute_force_optimum(mdp)
    c = 0.8 if gamma_one else mdp.gamma
    vi_error = 1e-8 * c / (1 - c) + 1e-10
    V_vi, policy_vi = dp.value_iteration(mdp)
    np.testing.assert_allclose(V_vi, V_star, rtol=0, atol=vi_error)
    # A greedy policy of a V that is eps-close to V* is within 2 gamma eps / (1 - gamma) of optimal.
    np.testing.assert_allclose(exact_policy_value(mdp, policy_vi), V_star, rtol=0, atol=2 * vi_error / (1 - c) + 1e-9)
    V_pi, policy_pi = dp.policy_iteration(mdp)
    assert set(np.unique(policy_pi)) <= {0.0, 1.0} and np.all(policy_pi.sum(axis=1) == 1)
    np.testing.assert_allclose(exact_policy_value(mdp, policy_pi), V_star, rtol=0, atol=1e-6)
    np.testing.assert_allclose(V_pi, V_star, rtol=0, atol=1e-6)


def bellman_optimality_residual(mdp, V):
    return np.max(np.abs(loop_q(mdp, V).max(axis=1) - np.where(mdp.terminal, 0.0, V)))


@pytest.mark.parametrize("seed", range(4))
def test_larger_random_mdps_satisfy_bellman_optimality(seed):
    """Too big for brute force (S = 40): check V = max_a Q(s,a) and that PI and VI agree."""
    rng = np.random.default_rng(100 + seed)
    S, A = 40, 4
    P = rng.dirichlet(np.full(S, 0.1), size=(S, A))
    mdp = TabularMDP(P, rng.normal(size=(S, A)), 0.9)
    V_vi, policy_vi = dp.value_iteration(mdp, tol=1e-10)
    assert bellman_optimality_residual(mdp, V_vi) < 1e-9
    V_pi, policy_pi = dp.policy_iteration(mdp)
    assert bellman_optimality_residual(mdp, V_pi) < 1e-6
    np.testing.assert_allclose(exact_policy_value(mdp, policy_pi), exact_policy_value(mdp, policy_vi), atol=1e-6)


# ------------------------------------------------------------------ Sutton & Barto
# Example 3.5 / Figure 3.2 (uniform random policy) and Figure 3.5 (optimal), gamma = 0.9,
# printed to one decimal in Sutton & Barto (2018), pp. 60 and 65.
SB_3_5_RANDOM = [
    [3.3, 8.8, 4.4, 5.3, 1.5],
    [1.5, 3.0, 2.3, 1.9, 0.5],
    [0.1, 0.7, 0.7, 0.4, -0.4],
    [-1.0, -0.4, -0.4, -0.6, -1.2],
    [-1.9, -1.3, -1.2, -1.4, -2.0],
]
SB_3_5_OPTIMAL = [
    [22.0, 24.4, 22.0, 19.4, 17.5],
    [19.8, 22.0, 19.8, 17.8, 16.0],
    [17.8, 19.8, 17.8, 16.0, 14.4],
    [16.0, 17.8, 16.0, 14.4, 13.0],
    [14.4, 16.0, 14.4, 13.0, 11.7],
]
# Example 4.1 / Figure 4.1 (k = infinity): the uniform random policy, gamma = 1, -1 per step.
SB_4_1_RANDOM = [
    [0, -14, -20, -22],
    [-14, -18, -20, -20],
    [-20, -20, -18, -14],
    [-22, -20, -14, 0],
]


def as_grid(mdp, V):
    table = np.full((mdp.grid.n_rows, mdp.grid.n_cols), np.nan)
    for s, (row, col) in enumerate(mdp.grid.cells):
        table[row, col] = V[s]
    return table


def uniform(mdp):
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def test_sutton_barto_example_3_5():
    mdp = make_mdp("Gridworld5x5-v0")
    # The book prints one decimal: |exact - printed| <= 0.05 (+ float slack).
    np.testing.assert_allclose(as_grid(mdp, dp.policy_evaluation(mdp, uniform(mdp))), SB_3_5_RANDOM, atol=0.0501)
    V_vi, _ = dp.value_iteration(mdp)
    np.testing.assert_allclose(as_grid(mdp, V_vi), SB_3_5_OPTIMAL, atol=0.0501)
    V_pi, _ = dp.policy_iteration(mdp)
    np.testing.assert_allclose(as_grid(mdp, V_pi), SB_3_5_OPTIMAL, atol=0.0501)


def test_sutton_barto_example_4_1():
    mdp = make_mdp("Gridworld4x4-v0")
    # The book's k = infinity values are integers; the exact solution is too (checked by the linear solve).
    np.testing.assert_allclose(exact_policy_value(mdp, uniform(mdp)), as_grid_flat(mdp, SB_4_1_RANDOM), atol=1e-9)
    np.testing.assert_allclose(dp.exact_policy_evaluation(mdp, uniform(mdp)), as_grid_flat(mdp, SB_4_1_RANDOM),
                               atol=1e-9)
    np.testing.assert_allclose(as_grid(mdp, dp.policy_evaluation(mdp, uniform(mdp), tol=1e-10)), SB_4_1_RANDOM,
                               atol=1e-6)
    # Optimal: -1 per step to the nearest terminal corner: V*(row, col) = -min(row+col, 6-row-col).
    optimal = [[-min(r + c, 6 - r - c) for c in range(4)] for r in range(4)]
    np.testing.assert_allclose(as_grid(mdp, dp.value_iteration(mdp)[0]), optimal, atol=1e-9)
    V_pi, policy = dp.policy_iteration(mdp)
    np.testing.assert_allclose(as_grid(mdp, V_pi), optimal, atol=1e-6)
    np.testing.assert_allclose(as_grid(mdp, exact_policy_value(mdp, policy)), optimal, atol=1e-9)


def as_grid_flat(mdp, table):
    return np.array([table[row][col] for row, col in mdp.grid.cells], dtype=float)


# ------------------------------------------------------------------ Gymnasium's own envs
@pytest.mark.parametrize("env_id, gamma", [("FrozenLake-v1", 0.99), ("FrozenLake-v1", 1.0), ("CliffWalking-v1", 1.0),
                                           ("CliffWalking-v1", 0.9)])
def test_dp_on_gymnasium_envs(env_id, gamma):
    mdp = TabularMDP.from_gymnasium(gym.make(env_id), gamma)
    V_vi, policy_vi = dp.value_iteration(mdp)
    # The uniform policy on CliffWalking with gamma = 1 takes ~1e4+ steps to reach the goal
    # (the cliff sends it back), far too slow for sweeps; evaluate an epsilon-soft optimal policy there.
    policy = uniform(mdp) if gamma < 1 or env_id.startswith("Frozen") else 0.8 * policy_vi + 0.2 * uniform(mdp)
    V = dp.policy_evaluation(mdp, policy, tol=1e-10)
    np.testing.assert_allclose(V, exact_policy_value(mdp, policy), rtol=1e-7, atol=1e-7)
    assert bellman_optimality_residual(mdp, V_vi) < 1e-6
    V_pi, policy_pi = dp.policy_iteration(mdp)
    np.testing.assert_allclose(V_pi, V_vi, atol=1e-6)
    np.testing.assert_allclose(exact_policy_value(mdp, policy_vi), V_vi, atol=1e-5)
    if env_id.startswith("CliffWalking") and gamma == 1.0:
        assert V_vi[36] == pytest.approx(-13.0)  # 13 steps along the cliff edge from the start
