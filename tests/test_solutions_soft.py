"""solutions/soft.py against independent truth computed here.

Truth: the regularised value of a fixed policy by one linear solve,
J_tau(pi) = (I - gamma P_pi)^-1 [ sum_a pi(a|s) (r(s,a) - tau log pi(a|s)/pi_0(a|s)) ] on the live states
(tests/exact_values.py with the regularised rewards); V* by brute force over the deterministic
policies; the lecture's identity V = Q - tau log pi/pi_0 at the optimum.
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

from course_rl import TabularMDP
from course_rl.impl import load_module
from exact_values import policy_value

soft = load_module("solutions", "soft")


def random_mdp(rng, S=4, A=3, gamma=0.9):
    """A random MDP with one terminal state (the last), every state able to reach it."""
    P = rng.dirichlet(np.ones(S), size=(S, A))
    P[:, :, -1] += 0.1
    P /= P.sum(axis=2, keepdims=True)
    P[-1] = 0.0
    P[-1, :, -1] = 1.0
    R = np.round(rng.normal(size=(S, A)), 2)
    R[-1] = 0.0
    terminal = np.zeros(S, dtype=bool)
    terminal[-1] = True
    return TabularMDP(P, R, gamma, terminal=terminal, name="random")


def random_prior(rng, S, A):
    prior = rng.dirichlet(np.ones(A), size=S)
    prior[0, 0] = 0.0  # one action ruled out by the prior
    return prior / prior.sum(axis=1, keepdims=True)


def regularised_value(mdp, policy, tau, prior):
    """J_tau(pi): the value of pi with rewards r(s,a) - tau log pi(a|s)/pi_0(a|s) (0 where pi(a|s) = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        penalty = np.where(policy > 0, tau * np.log(policy / prior), 0.0)
    regularised = TabularMDP(mdp.P, np.where(mdp.terminal[:, None], 0.0, mdp.R - penalty), mdp.gamma,
                             terminal=mdp.terminal, name="regularised")
    return policy_value(regularised, policy)


def look_ahead(mdp, V):
    Q = mdp.R + mdp.gamma * np.einsum("sat,t->sa", mdp.P, np.where(mdp.terminal, 0.0, V))
    Q[mdp.terminal] = 0.0
    return Q


def optimal_value(mdp):
    """V* by brute force over the deterministic policies (small MDPs)."""
    best = None
    for actions in itertools.product(range(mdp.n_actions), repeat=mdp.n_states):
        V = policy_value(mdp, np.eye(mdp.n_actions)[list(actions)])
        best = V if best is None else np.maximum(best, V)
    return best


#: soft Q-learning's convergence test: measured over the 40 calibration seeds 1000..1039 on 2026-12-20
#: (largest max |Q - Q_soft*| 0.213, median 0.101; the 5 test seeds 0..4: largest 0.162); the bound is twice
#: the calibration's largest.
CAL_MAX = 0.213
BOUND = 2 * CAL_MAX

CASES = [(seed, tau, with_prior) for seed in range(6) for tau in (0.1, 1.0, 5.0) for with_prior in (False, True)]


@pytest.mark.parametrize("seed, tau, with_prior", CASES)
def test_fixed_point_identity_and_value(seed, tau, with_prior):
    """V(s) = Q(s,a) - tau log pi(a|s)/pi_0(a|s) for every allowed a, and V = J_tau(pi) by a linear solve."""
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng)
    prior = random_prior(rng, mdp.n_states, mdp.n_actions) if with_prior else None
    V, pi = soft.soft_value_iteration(mdp, tau, prior, tol=1e-12)
    p0 = np.full_like(pi, 1 / mdp.n_actions) if prior is None else prior
    Q = look_ahead(mdp, V)
    allowed = (p0 > 0) & ~mdp.terminal[:, None]
    identity = Q - tau * np.log(np.where(allowed, pi / np.where(allowed, p0, 1.0), 1.0))
    assert np.allclose(np.where(allowed, identity, 0.0), np.where(allowed, V[:, None], 0.0), atol=1e-9)
    assert np.all(pi[p0 == 0] == 0.0)
    assert np.allclose(regularised_value(mdp, pi, tau, p0), V, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_no_other_policy_scores_higher(seed):
    """Random perturbations of the soft-optimal policy never beat it on J_tau, in any state."""
    rng = np.random.default_rng(100 + seed)
    mdp = random_mdp(rng)
    prior = random_prior(rng, mdp.n_states, mdp.n_actions)
    tau = 0.7
    V, pi = soft.soft_value_iteration(mdp, tau, prior, tol=1e-12)
    for _ in range(200):
        other = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states) * (prior > 0)
        other /= other.sum(axis=1, keepdims=True)
        mixed = (1 - (w := rng.random())) * pi + w * other
        assert np.all(regularised_value(mdp, mixed, tau, prior) <= V + 1e-9)


def test_brute_force_on_a_tiny_mdp():
    """Two live states, two actions: a grid of 101 x 101 stochastic policies; none beats soft VI, the best is close."""
    rng = np.random.default_rng(7)
    mdp = random_mdp(rng, S=3, A=2, gamma=0.8)
    tau, prior = 0.5, np.array([[0.7, 0.3], [0.4, 0.6], [0.5, 0.5]])
    V, pi = soft.soft_value_iteration(mdp, tau, prior, tol=1e-12)
    best = -np.inf
    for p, q in itertools.product(np.linspace(0, 1, 101), repeat=2):
        policy = np.array([[p, 1 - p], [q, 1 - q], [0.5, 0.5]])
        J = regularised_value(mdp, policy, tau, prior)
        assert np.all(J <= V + 1e-9)
        best = max(best, J[0])
    assert V[0] - best < 1e-3  # the grid's step 0.01 comes within 1e-3 of the optimum


def test_small_tau_tends_to_the_optimizer_large_tau_to_the_prior(capsys):
    """max - tau log A <= soft max <= max gives V* - tau log A / (1 - gamma) <= V_tau <= V*; tau -> inf gives V_pi0."""
    rng = np.random.default_rng(3)
    mdp = random_mdp(rng, S=4, A=3, gamma=0.9)
    V_star = optimal_value(mdp)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1 / 3)
    V_prior = policy_value(mdp, uniform)
    rows = []
    for tau in (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4):
        V, pi = soft.soft_value_iteration(mdp, tau, tol=1e-12)
        assert np.all(V <= V_star + 1e-9) and np.all(V >= V_star - tau * np.log(3) / (1 - mdp.gamma) - 1e-9)
        assert np.all(V >= V_prior - 1e-9)  # the prior itself is a candidate with no divergence
        rows.append((tau, V[0], np.abs(pi - uniform).max()))
    with capsys.disabled():
        print(f"\n  tau       V(s0)    max |pi - pi_0|   (V*(s0) = {V_star[0]:.4f}, V_pi0(s0) = {V_prior[0]:.4f})")
        for tau, v, gap in rows:
            print(f"  {tau:8g} {v:9.4f} {gap:12.2e}")
    # as tau grows the policy falls back to the prior and V to V_pi0
    assert rows[-1][2] < 1e-3 and abs(rows[-1][1] - V_prior[0]) < 1e-2
    assert [r[2] for r in rows[4:]] == sorted((r[2] for r in rows[4:]), reverse=True)
    # as tau shrinks the policy becomes greedy optimal: the mass on the optimal actions goes to 1
    V, pi = soft.soft_value_iteration(mdp, 1e-3, tol=1e-12)
    optimal_actions = np.isclose(look_ahead(mdp, V_star), look_ahead(mdp, V_star).max(axis=1, keepdims=True))
    live = ~mdp.terminal
    assert np.all(np.sum(pi * optimal_actions, axis=1)[live] > 1 - 1e-6)


def test_a_prior_pulls_the_soft_policy_towards_it():
    """One step (a bandit): pi ∝ pi_0 exp(r/tau) exactly, so a prior leaning on an action raises its probability."""
    P = np.zeros((2, 3, 2))
    P[:, :, 1] = 1.0
    mdp = TabularMDP(P, np.array([[1.0, 0.5, 0.0], [0.0, 0.0, 0.0]]), 0.9, terminal=[False, True], name="bandit")
    leaning = np.array([[0.1, 0.1, 0.8], [1 / 3, 1 / 3, 1 / 3]])
    _, uniform_pi = soft.soft_value_iteration(mdp, 1.0)
    _, leaning_pi = soft.soft_value_iteration(mdp, 1.0, leaning)
    want = leaning[0] * np.exp(mdp.R[0]) / np.sum(leaning[0] * np.exp(mdp.R[0]))
    assert np.allclose(leaning_pi[0], want, atol=1e-12)
    assert leaning_pi[0, 2] > 3 * uniform_pi[0, 2]


def test_soft_q_learning_converges_to_the_soft_value_iteration_q():
    """On a 4-state MDP, 1500 episodes at alpha 0.05: max |Q - Q_soft*| on the live pairs below BOUND on 5 seeds.

    Calibration (CAL_MAX above): over 40 other seeds (1000..1039) the largest error was 0.213; the bound is twice
    the largest, so a correct implementation fails it on none of them (constant alpha leaves a fluctuation of
    order alpha around Q_soft*).
    """
    rng = np.random.default_rng(11)
    mdp = random_mdp(rng, S=4, A=2, gamma=0.8)
    tau = 1.0
    V, _ = soft.soft_value_iteration(mdp, tau, tol=1e-12)
    Q_star = look_ahead(mdp, V)
    from course_rl.env import TabularEnv

    errors = []
    for seed in range(5):
        env = TabularEnv(mdp)
        env.reset(seed=seed)
        Q, _ = soft.soft_q_learning(env, mdp.gamma, 0.05, tau, 1500, np.random.default_rng([seed, 1]))
        errors.append(np.abs(Q - Q_star)[~mdp.terminal].max())
    assert max(errors) < BOUND, errors


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
def test_every_function_works_on_gymnasiums_own_envs(env_id):
    env = gym.make(env_id)
    mdp = TabularMDP.from_gymnasium(env, 0.9)
    V, pi = soft.soft_value_iteration(mdp, 0.5)
    assert V.shape == (mdp.n_states,) and np.allclose(pi.sum(axis=1), 1.0)
    assert np.allclose(soft.soft_backup(mdp, V, 0.5), V, atol=1e-7)
    env.reset(seed=0)
    Q, returns = soft.soft_q_learning(env, 0.9, 0.5, 0.5, 20, np.random.default_rng(0))
    assert Q.shape == (mdp.n_states, mdp.n_actions) and returns.shape == (20,) and np.isfinite(Q).all()
    before = Q.copy()
    delta = soft.soft_q_learning_update(Q, 0, 0, 1.0, 1, False, 0.1, 0.9, 0.5)
    want = 1.0 + 0.9 * 0.5 * np.log(np.mean(np.exp(before[1] / 0.5))) - before[0, 0]
    assert delta == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert Q[0, 0] == pytest.approx(before[0, 0] + 0.1 * want, rel=1e-9, abs=1e-12)
    with pytest.raises(ValueError, match="tau must be a positive number"):
        soft.soft_policy(Q, 0.0)
