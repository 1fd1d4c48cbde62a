"""Every numerical claim of the course's texts, computed (issue 12).

The docstrings of solutions/*.py (copied into the stubs and notebooks), of the
lecture's models in course_rl/envs/lecture.py and of the demos make claims a
student will take as true.  Each test below computes one group of them from
the models' tables, independently of the text: exact linear solves, value
iteration run here to a tolerance of 1e-12 and certified by the Bellman
optimality residual, or the enumeration of every episode of a small MDP
(tests/policy_gradient_exact.py).  Nothing here is statistical.

The hints of the exercises (the text after ``### BEGIN SOLUTION:``, shown by
the stubs) are checked to name the idea and the trap, not to spell the code.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pytest

from course_rl import TabularEnv
from course_rl.build import find_blocks
from course_rl.envs import make_mdp, policy_evaluation_example
from course_rl.envs.lecture import (LECTURE_ROUTE_OBSERVATIONS, ROUTE_MINUTES, ROUTE_PROBABILITIES,
                                    _POLICY_EVALUATION_ARROWS)
from course_rl.impl import MODULES, load_module
from course_rl.policies import deterministic, uniform_random
from exact_values import policy_value
from policy_gradient_exact import THETA, expectation, fd_gradient_J, layered_mdp, softmax, visits

ROOT = Path(__file__).resolve().parent.parent
rf = load_module("solutions", "reinforce")
dp = load_module("solutions", "dp")


# ------------------------------------------------------------------ helpers
def optimal_values(mdp, tol=1e-12):
    """(V*, Q*) by value iteration run here, certified: the greedy policy's exact V satisfies T* V = V."""
    V = np.zeros(mdp.n_states)
    live = ~mdp.terminal
    for _ in range(1_000_000):
        Q = mdp.R + mdp.gamma * mdp.P @ np.where(live, V, 0.0)
        Q[~live] = 0.0
        V_new = Q.max(axis=1)
        if np.abs(V_new - V).max() < tol:
            break
        V = V_new
    greedy = deterministic(np.argmax(Q, axis=1), mdp.n_actions)
    V_greedy = policy_value(mdp, greedy)
    Q_greedy = mdp.R + mdp.gamma * mdp.P @ V_greedy
    Q_greedy[~live] = 0.0
    assert np.abs(Q_greedy.max(axis=1) - V_greedy).max() < 1e-9  # Bellman optimality: V_greedy is V*
    return V_greedy, Q_greedy


def spectral_radius_of_uniform_policy(mdp) -> float:
    live = ~mdp.terminal
    P_pi = np.einsum("sa,sat->st", uniform_random(mdp.n_states, mdp.n_actions), mdp.P)[np.ix_(live, live)]
    return float(np.max(np.abs(np.linalg.eigvals(P_pi))))


def start_state(mdp) -> int:
    return int(np.flatnonzero(mdp.initial)[0])


# ================================================================== reinforce.py
GAMMAS_BELOW_ONE = (0.8, 0.5)


def whole_return(gamma, baseline=0.0):
    return lambda s, a, r: rf.reinforce_gradient(THETA, s, a, r, gamma, reward_to_go=False, baseline=baseline)


def reward_to_go(gamma, baseline=0.0):
    return lambda s, a, r: rf.reinforce_gradient(THETA, s, a, r, gamma, reward_to_go=True, baseline=baseline)


def reward_to_go_with_gamma_t(gamma, baseline=0.0):
    """sum_t gamma^t (R_>=t - b) grad log pi(a_t|s_t), built from one-step calls of the reference."""
    def estimate(s, a, r):
        to_go = [sum(gamma ** (k - t) * r[k] for k in range(t, len(r))) for t in range(len(r))]
        return sum(gamma ** t * (to_go[t] - baseline) * rf.log_policy_gradient(THETA, s[t], a[t])
                   for t in range(len(r)))
    return estimate


@pytest.mark.parametrize("gamma", (1.0,) + GAMMAS_BELOW_ONE)
@pytest.mark.parametrize("baseline", [0.0, 0.7])
def test_the_lectures_reinforce_is_unbiased_for_every_gamma(gamma, baseline):
    """g = (R(xi) - b) sum_t grad log pi(a_t|s_t): E[g] = grad J for gamma = 1, 0.8, 0.5, with or without b."""
    mdp = layered_mdp(gamma)
    np.testing.assert_allclose(expectation(mdp, THETA, whole_return(gamma, baseline)), fd_gradient_J(mdp, THETA),
                               atol=1e-7)


@pytest.mark.parametrize("baseline", [0.0, 0.7])
def test_reward_to_go_is_unbiased_for_gamma_one(baseline):
    mdp = layered_mdp(1.0)
    np.testing.assert_allclose(expectation(mdp, THETA, reward_to_go(1.0, baseline)), fd_gradient_J(mdp, THETA),
                               atol=1e-7)


@pytest.mark.parametrize("gamma", GAMMAS_BELOW_ONE)
def test_reward_to_go_without_gamma_t_is_biased_below_one_and_with_it_unbiased(gamma):
    mdp = layered_mdp(gamma)
    grad_J = fd_gradient_J(mdp, THETA)
    biased = expectation(mdp, THETA, reward_to_go(gamma))
    assert np.abs(biased - grad_J).max() > 0.1  # 0.128 at gamma 0.8, 0.308 at 0.5
    for baseline in (0.0, 0.7):
        np.testing.assert_allclose(expectation(mdp, THETA, reward_to_go_with_gamma_t(gamma, baseline)), grad_J,
                                   atol=1e-7)


@pytest.mark.parametrize("gamma", (1.0,) + GAMMAS_BELOW_ONE)
def test_a_baseline_keeps_the_expectation_for_every_gamma(gamma):
    """E[grad log pi(a|s)] = 0 in every state, so subtracting b changes no expectation (either form)."""
    pi = softmax(THETA)
    for s in range(3):
        np.testing.assert_allclose(sum(pi[s, a] * rf.log_policy_gradient(THETA, s, a) for a in range(2)), 0.0,
                                   atol=1e-15)
    mdp = layered_mdp(gamma)
    for form in (whole_return, reward_to_go):
        np.testing.assert_allclose(expectation(mdp, THETA, form(gamma, 1.3)), expectation(mdp, THETA, form(gamma)),
                                   atol=1e-12)


THETAS = [THETA] + [np.random.default_rng(seed).normal(scale=1.5, size=(4, 2)) for seed in range(3)]


@pytest.mark.parametrize("gamma", GAMMAS_BELOW_ONE)
@pytest.mark.parametrize("theta_index", range(len(THETAS)))
def test_the_biased_rows_are_the_exact_rows_scaled_by_the_visit_ratio(gamma, theta_index):
    """Row s of E[g_rtg] = d(s) / d_gamma(s) * row s of grad J, the ratio >= 1 and not the same in every row.

    Also the closed forms: E[g_rtg] = sum_s d(s) sum_a pi Q_pi grad log pi, and grad J the same sum with
    d_gamma (policy gradient theorem).  Hence an ascent direction (positive inner product with grad J)
    that vanishes exactly where grad J does.
    """
    theta = THETAS[theta_index]
    mdp = layered_mdp(gamma)
    estimate = lambda s, a, r: rf.reinforce_gradient(theta, s, a, r, gamma, reward_to_go=True)
    biased = expectation(mdp, theta, estimate)
    grad_J = fd_gradient_J(mdp, theta)
    d, d_gamma = visits(mdp, theta, 1.0), visits(mdp, theta, gamma)

    pi = softmax(theta)
    Q = mdp.R + gamma * mdp.P @ policy_value(mdp, pi)
    score = lambda s, a: rf.log_policy_gradient(theta, s, a)
    weighted = lambda weights: sum(weights[s] * pi[s, a] * Q[s, a] * score(s, a) for s in range(3) for a in range(2))
    np.testing.assert_allclose(weighted(d_gamma), grad_J, atol=1e-7)
    np.testing.assert_allclose(weighted(d), biased, atol=1e-10)

    ratio = d[:3] / d_gamma[:3]
    assert np.all(ratio >= 1.0) and ratio[0] == 1.0 and ratio[1] == pytest.approx(1 / gamma)
    assert ratio[2] > ratio[1] + 1e-3  # state 2 is also reached later: a per-state factor, not a global one
    for s in range(3):
        np.testing.assert_allclose(biased[s], ratio[s] * grad_J[s], atol=1e-7)
    assert np.sum(biased * grad_J) > 0


@pytest.mark.parametrize("gamma", GAMMAS_BELOW_ONE)
def test_with_shared_parameters_the_biased_direction_can_point_downhill(gamma):
    """theta = THETA + w * phi (one parameter w shared by all states): E[dg/dw] > 0 while dJ/dw < 0.

    phi = |b|^2 a - (a.b) b - delta b, with a = E[g_rtg] and b = grad J (not parallel), gives
    phi.b = -delta |b|^2 < 0 and phi.a = |a|^2 |b|^2 - (a.b)^2 - delta (a.b) > 0 for a small delta.
    """
    mdp = layered_mdp(gamma)
    a = expectation(mdp, THETA, reward_to_go(gamma))
    b = fd_gradient_J(mdp, THETA)
    delta = 0.5 * (np.sum(a * a) * np.sum(b * b) - np.sum(a * b) ** 2) / abs(np.sum(a * b))
    phi = np.sum(b * b) * a - np.sum(a * b) * b - delta * b
    assert np.sum(phi * a) > 0 > np.sum(phi * b)  # the estimate's expected step in w, and dJ/dw
    # dJ/dw directly, by finite differences along phi:
    from policy_gradient_exact import exact_J
    h = 1e-5
    assert exact_J(mdp, THETA + h * phi) < exact_J(mdp, THETA - h * phi)


def test_the_reinforce_demos_gamma_below_one_examples():
    """The reinforce demo's docstring: FrozenLake4x4-v0 has gamma 0.99, PolicyEvaluation-v0 0.9; its default 1."""
    from course_rl.demos.reinforce import DEFAULTS

    assert make_mdp("FrozenLake4x4-v0").gamma == 0.99 and make_mdp("PolicyEvaluation-v0").gamma == 0.9
    assert DEFAULTS["env"] == "LectureCommute-v0" and make_mdp(DEFAULTS["env"]).gamma == 1.0


def test_reward_to_go_can_raise_the_variance():
    """reinforce.py: two steps, gamma 1, uniform policy (theta = 0), r_0 = 5 a_0, r_1 = -5 a_0 + a_1 (the second
    state remembers a_0, so r_1 = r(s_1, a_1)).  Over the four equally likely episodes, both estimates have the
    same mean, and the total variance (the sum over the entries of g of their variances) is 0.44 with the whole
    return and 5.44 with reward-to-go."""
    theta = np.zeros((3, 2))  # states: start, after a_0 = 0, after a_0 = 1
    variances, means = {}, {}
    for rtg in (False, True):
        gs = np.array([rf.reinforce_gradient(theta, [0, 1 + a0], [a0, a1], [5.0 * a0, -5.0 * a0 + a1], 1.0,
                                             reward_to_go=rtg) for a0 in (0, 1) for a1 in (0, 1)])
        means[rtg], variances[rtg] = gs.mean(axis=0), float(gs.var(axis=0).sum())  # each episode has p = 1/4
    np.testing.assert_allclose(means[True], means[False], atol=1e-15)
    assert (round(variances[False], 2), round(variances[True], 2)) == (0.44, 5.44)
    assert variances[True] > 10 * variances[False]


def test_reinforce_defaults_are_the_lectures_reinforce():
    """Called with its defaults, reinforce_gradient weighs every step by the whole return R(xi), as the lecture's
    REINFORCE does, and reinforce runs with reward_to_go=False and baseline=False."""
    import inspect

    states, actions, rewards = [0, 1, 2], [1, 0, 1], [1.0, -2.0, 0.5]
    np.testing.assert_array_equal(rf.reinforce_gradient(THETA, states, actions, rewards, 0.9),
                                  whole_return(0.9)(states, actions, rewards))
    defaults = {name: p.default for name, p in inspect.signature(rf.reinforce).parameters.items()
                if p.default is not inspect.Parameter.empty}
    assert defaults == {"reward_to_go": False, "baseline": False}


# ================================================================== dp.py
SSP_MODELS = ("Gridworld4x4-v0", "CliffWalking-v0", "Commute-v0", "LectureCommute-v0", "TwoRoutes-v0")


@pytest.mark.parametrize("name", SSP_MODELS)
def test_the_gamma_one_models_meet_the_stochastic_shortest_path_conditions(name):
    """gamma = 1; every step from a live state costs (r < 0 on every outcome); a terminal state is reachable
    from every state; the uniform random policy ends surely (spectral radius of P_pi on the live states < 1);
    and value iteration (the reference) converges to V*, certified here."""
    mdp = make_mdp(name)
    live = ~mdp.terminal
    assert mdp.gamma == 1.0
    outcomes = mdp.reward_table()[live][mdp.P[live] > 0]
    assert outcomes.max() < 0
    reach = mdp.terminal.copy()
    edges = mdp.P.sum(axis=1) > 0  # s -> s' under some action
    while True:
        grown = reach | (edges & reach[None, :]).any(axis=1)
        if np.array_equal(grown, reach):
            break
        reach = grown
    assert reach.all()
    assert spectral_radius_of_uniform_policy(mdp) < 1.0
    V_star, _ = optimal_values(mdp)
    V, policy = dp.value_iteration(mdp)
    np.testing.assert_allclose(V, V_star, atol=1e-6)
    np.testing.assert_allclose(policy_value(mdp, policy), V_star, atol=1e-6)


def test_random_walk_does_not_meet_them_but_value_iteration_from_zero_still_converges():
    """RandomWalk-v0 (gamma 1): rewards 0 except entering the right end, so a policy can loop at value 0."""
    mdp = make_mdp("RandomWalk-v0")
    live = ~mdp.terminal
    assert mdp.gamma == 1.0 and mdp.reward_table()[live][mdp.P[live] > 0].max() > 0
    assert (mdp.reward_table()[live][mdp.P[live] > 0] == 0).any()
    # An improper policy with a finite value: alternate between two neighbours for ever.
    live_states = np.flatnonzero(live)
    first, second = live_states[1], live_states[2]
    toward = [int(np.argmax(mdp.P[first, :, second])), int(np.argmax(mdp.P[second, :, first]))]
    assert mdp.P[first, toward[0], second] == 1.0 and mdp.P[second, toward[1], first] == 1.0
    assert mdp.R[first, toward[0]] == 0.0 and mdp.R[second, toward[1]] == 0.0
    V, _ = dp.value_iteration(mdp)
    np.testing.assert_allclose(V[live], 1.0, atol=1e-8)


def test_cliff_walkings_uniform_policy_contracts_by_0_99984():
    """dp.py: evaluating the uniform random policy on cliff walking contracts by 0.99984 per sweep."""
    assert round(spectral_radius_of_uniform_policy(make_mdp("CliffWalking-v0")), 5) == 0.99984


def sweeps_until_settled(mdp, policy, tol, block=100):
    """The number of sweeps V <- r_pi + gamma P_pi V from 0 until no state changes by tol (policy_evaluation's rule).

    Sweep k changes V by M^(k-1) r_pi, M = gamma P_pi (terminal columns 0): the changes are iterated ``block``
    sweeps at a time with M^block, then one by one inside the block where the change first drops below tol
    (the changes of these models shrink monotonically).
    """
    M = mdp.gamma * np.einsum("sa,sat->st", policy, mdp.P)
    M[:, mdp.terminal] = 0.0
    M_block = np.linalg.matrix_power(M, block)
    change, sweeps = np.sum(policy * mdp.R, axis=1), 1  # the first sweep's change
    while np.abs(M_block @ change).max() >= tol:
        change, sweeps = M_block @ change, sweeps + block
    while np.abs(change).max() >= tol:
        change, sweeps = M @ change, sweeps + 1
    return sweeps


def test_cliff_walkings_uniform_policy_takes_about_133000_sweeps_and_max_sweeps_allows_it():
    """dp.py and the demos: about 133,000 sweeps at the default tol 1e-8 (160,000 at 1e-10), below MAX_SWEEPS;
    the demos' estimate (common.sweeps_to_converge) is within 1% of both counts.  Counted here on the exact
    changes M^(k-1) r_pi; a loop on V's own differences stops a few sweeps later at 1e-8 (V is about -65,000 there,
    so its round-off is 1e-11) and about 0.2% later at 1e-10, hence 160,000 to two figures."""
    from course_rl.demos.common import sweeps_to_converge

    mdp = make_mdp("CliffWalking-v0")
    uniform = uniform_random(mdp.n_states, mdp.n_actions)
    counts = {tol: sweeps_until_settled(mdp, uniform, tol) for tol in (1e-8, 1e-10)}
    assert (round(counts[1e-8], -3), round(counts[1e-10], -4)) == (133_000, 160_000)
    assert counts[1e-8] < counts[1e-10] < dp.MAX_SWEEPS
    for tol, count in counts.items():
        assert abs(sweeps_to_converge(mdp, uniform, tol) - count) < 0.01 * count
    for where in ("solutions/dp.py", "course_rl/demos/policy_iteration.py", "course_rl/demos/policy_evaluation.py"):
        text = (ROOT / where).read_text(encoding="utf-8")
        assert "133,000" in text and not re.search(r"~\s*[12]e5|1e5\+|150,000", text), where


def test_the_singular_system_does_not_reliably_raise():
    """exact_policy_evaluation's docstring: with gamma 1 and a policy that can loop for ever, np.linalg.solve often
    does not raise but returns huge values.  200 random models whose states 0, 1 form a closed class under the
    uniform policy: over a quarter of the solves return, every one of those with max |V| above 1e10."""
    from course_rl import TabularMDP

    returned = []
    for seed in range(200):
        rng = np.random.default_rng(seed)
        P = rng.random((6, 2, 6))
        P[:2, :, 2:] = 0.0  # 0 and 1 never leave {0, 1}
        P[5] = 0.0
        P[5, :, 5] = 1.0
        P /= P.sum(axis=2, keepdims=True)
        R = rng.normal(size=(6, 2))
        R[5] = 0.0
        mdp = TabularMDP(P, R, 1.0, [False] * 5 + [True])
        try:
            returned.append(np.abs(dp.exact_policy_evaluation(mdp, np.full((6, 2), 0.5))).max())
        except np.linalg.LinAlgError:
            pass
    assert len(returned) > 50 and min(returned) > 1e10


def _named_after(text, phrase):
    """The catalog names (``Name-v0``) in the sentence of ``text`` that contains ``phrase``."""
    flat = " ".join(text.split())
    sentence = next(part for part in flat.split(". ") if phrase in part)
    return set(re.findall(r"\b[A-Z][A-Za-z0-9]*-v\d\b", sentence))


def test_dps_docstring_lists_exactly_the_gamma_one_models_that_meet_the_ssp_conditions():
    """Every gamma = 1 catalog model is either in dp.py's list (and meets the conditions: the test above) or
    named as not meeting them (RandomWalk-v0: the test above shows its value-0 loop)."""
    from course_rl.envs import names

    text = dp.__doc__
    listed = _named_after(text, "meet them:")
    not_meeting = _named_after(text, "does not:")
    gamma_one = {name for name in names() if make_mdp(name).gamma == 1.0}
    assert listed == set(SSP_MODELS) and not_meeting == {"RandomWalk-v0"}
    assert listed | not_meeting == gamma_one, "a gamma = 1 model is missing from dp.py's list (or its exception)"


def test_the_policy_iteration_demos_tie_on_gridworld4x4():
    """The demo's screen, its steps run here with the reference: greedy_policy on Q_1 differs from pi_1 at (2,1)
    only, where the two actions' exact Q_1 are equal (a tie, -3 each), so pi_1 is greedy too and the demo stops
    after 1 improvement.  (pi_1 comes from policy_evaluation at tol 1e-8, whose round-off breaks the uniform
    policy's ties among equally good first steps: which of them pi_1 holds is not a claim.)"""
    mdp = make_mdp("Gridworld4x4-v0")
    uniform = uniform_random(mdp.n_states, mdp.n_actions)
    pi_1 = dp.greedy_policy(dp.q_from_v(mdp, dp.policy_evaluation(mdp, uniform)))
    Q_1 = dp.q_from_v(mdp, policy_value(mdp, pi_1))
    pi_2 = dp.greedy_policy(dp.q_from_v(mdp, dp.policy_evaluation(mdp, pi_1)))
    differ = [mdp.grid.cells[s] for s in np.flatnonzero((pi_2 != pi_1).any(axis=1))]
    assert differ == [(2, 1)]
    s = mdp.grid.cells.index((2, 1))
    assert Q_1[s, np.argmax(pi_1[s])] == pytest.approx(-3.0) == Q_1[s, np.argmax(pi_2[s])] == Q_1[s].max()
    assert np.allclose(np.sum(pi_1 * Q_1, axis=1), Q_1.max(axis=1))  # pi_1 greedy in its own value


# ================================================================== the policy-evaluation example
def test_the_policy_evaluation_examples_policy_is_what_its_docstring_says():
    """V_pi(S) = 0.327, the arrows always 0.544, V*(S) = 0.545; greedy in V* differs from the arrows only at
    (row 2, column 1), ← for →; the arrows from S go up the left column and along the top row to G, away from
    the pit, while the arrow at (2, 1) leads up the third column, past the pit."""
    mdp, policy = policy_evaluation_example()
    S = start_state(mdp)
    arrows = np.argmax(policy, axis=1)
    assert np.allclose(policy.max(axis=1), 0.7) and np.allclose(np.sort(policy, axis=1)[:, :-1], 0.1)
    V_pi = policy_value(mdp, policy)
    V_arrows = policy_value(mdp, deterministic(arrows, mdp.n_actions))
    V_star, Q_star = optimal_values(mdp)
    assert (round(V_pi[S], 3), round(V_arrows[S], 3), round(V_star[S], 3)) == (0.327, 0.544, 0.545)
    assert V_star[S] - V_arrows[S] < 0.05 * (V_star[S] - V_pi[S])  # "mainly because of the 0.7"

    cells = mdp.grid.cells
    live = np.flatnonzero(~mdp.terminal)
    greedy = np.argmax(Q_star, axis=1)
    assert all(Q_star[s, greedy[s]] - np.sort(Q_star[s])[-2] > 1e-6 for s in live)  # no ties
    differ = [cells[s] for s in live if greedy[s] != arrows[s]]
    assert differ == [(2, 1)]
    s21 = cells.index((2, 1))
    assert (mdp.action_arrows[greedy[s21]], mdp.action_arrows[arrows[s21]]) == ("←", "→")
    assert _POLICY_EVALUATION_ARROWS[2][1] == "→"

    def follow(s):
        """The cells visited following the arrows' intended moves (the most likely next state) to the end."""
        path = [cells[s]]
        while not mdp.terminal[s]:
            s = int(np.argmax(mdp.P[s, arrows[s]]))
            path.append(cells[s])
        return path

    pit = next(cell for cell, label in mdp.grid.labels.items() if label == "H")
    next_to_pit = lambda cell: abs(cell[0] - pit[0]) + abs(cell[1] - pit[1]) == 1
    assert follow(S) == [(2, 0), (1, 0), (0, 0), (0, 1), (0, 2), (0, 3)]
    assert not any(next_to_pit(cell) for cell in follow(S)[:-1])  # until G, which borders it
    assert follow(s21)[:3] == [(2, 1), (2, 2), (1, 2)] and next_to_pit((1, 2))


# ================================================================== the lecture's commute
def test_the_lecture_commute_has_the_lectures_times_and_its_credit_assignment_numbers():
    """Day 1 (route 1, route 2) = 40 + 10, day 2 (route 3, route 4) = 30 + 30, through the env; MC's whole-day
    values of the morning routes -50 and -60; TD's -40 + V(work) = -60 and -30 + V(work) = -50 with V(work) the
    mean of the two evenings, -20, which are Q_pi(home, .) of the uniform policy; the best day, route 3 then
    route 2, 40 minutes, unique; every day ends after exactly two steps."""
    mdp = make_mdp("LectureCommute-v0")
    days = {}
    for day, actions in (("day 1", (0, 0)), ("day 2", (1, 1))):
        env = TabularEnv(mdp)
        env.reset(seed=0)
        minutes = []
        for t, a in enumerate(actions):
            _, r, terminated, truncated, _ = env.step(a)
            minutes.append(-r)
            assert terminated == (t == 1) and not truncated
        days[day] = minutes
    assert days == {"day 1": [40.0, 10.0], "day 2": [30.0, 30.0]}

    mc_route_1, mc_route_3 = -sum(days["day 1"]), -sum(days["day 2"])
    assert (mc_route_1, mc_route_3) == (-50.0, -60.0)  # whole days: route 1 looks better
    V_work = -(days["day 1"][1] + days["day 2"][1]) / 2
    td_route_1, td_route_3 = -days["day 1"][0] + V_work, -days["day 2"][0] + V_work
    assert V_work == -20.0 and (td_route_1, td_route_3) == (-60.0, -50.0)  # bootstrapped: route 3 better
    uniform = uniform_random(mdp.n_states, mdp.n_actions)
    Q_uniform = mdp.R + mdp.P @ policy_value(mdp, uniform)
    assert Q_uniform[0].tolist() == [td_route_1, td_route_3]

    plans = {plan: policy_value(mdp, deterministic([*plan, 0], 2))[0] for plan in itertools.product(range(2), repeat=2)}
    best = max(plans, key=plans.get)
    assert best == (1, 0) and plans[best] == -40.0 and sorted(plans.values())[-2] < -40.0


def test_the_two_routes_are_the_lectures_observations_and_our_distributions():
    """Route 1: the lecture's three times, equally likely, mean 30 (the lecture's); route 2: mean 26, 4 minutes
    faster, each of its lecture times possible, though they average 31.7."""
    mdp = make_mdp("TwoRoutes-v0")
    home = start_state(mdp)
    means = -mdp.R[home]
    assert means.tolist() == pytest.approx([30.0, 26.0]) and means[0] - means[1] == pytest.approx(4.0)
    for route, observed in enumerate(LECTURE_ROUTE_OBSERVATIONS):
        possible = {m for m, p in zip(ROUTE_MINUTES, ROUTE_PROBABILITIES[route]) if p > 0}
        assert set(observed) <= possible
    route_1 = {m: p for m, p in zip(ROUTE_MINUTES, ROUTE_PROBABILITIES[0]) if p > 0}
    assert set(route_1) == set(LECTURE_ROUTE_OBSERVATIONS[0]) and np.allclose(list(route_1.values()), 1 / 3)
    assert round(np.mean(LECTURE_ROUTE_OBSERVATIONS[1]), 1) == 31.7 and np.mean(LECTURE_ROUTE_OBSERVATIONS[0]) == 30
    # The env pays those minutes: the outcome reward of each arrival state is minus its minutes.
    for route in range(2):
        arrivals = np.flatnonzero(mdp.P[home, route])
        assert sorted(-mdp.reward_table()[home, route, arrivals]) == sorted(
            m for m, p in zip(ROUTE_MINUTES, ROUTE_PROBABILITIES[route]) if p > 0)


# ================================================================== mc.py
def test_every_visit_is_biased_after_one_episode_first_visit_is_not():
    """A state that repeats itself w.p. 1/2, reward 1 per step, gamma 1: V = 2, every-visit's one-episode
    average (K + 1) / 2 has expectation 1.5, first-visit's K has expectation 2 (K = number of visits)."""
    k = np.arange(1, 400)
    p = 0.5 ** k  # P(K = k): stay k - 1 times, then leave
    assert p.sum() == pytest.approx(1.0, abs=1e-15)
    every_visit = np.array([np.mean([kk - i for i in range(kk)]) for kk in k])  # returns K, K-1, ..., 1
    np.testing.assert_allclose(every_visit, (k + 1) / 2)
    assert (p @ k, p @ every_visit) == (pytest.approx(2.0), pytest.approx(1.5))


# ================================================================== q_learning.py
def largest_move_at_q_star(name, alpha=0.5):
    """max over (s, a, s') possible of alpha |r + gamma max Q*(s') - Q*(s, a)|: one update started at Q*."""
    mdp = make_mdp(name)
    V_star, Q_star = optimal_values(mdp)
    rewards = mdp.reward_table()
    moves = [alpha * abs(rewards[s, a, s2] + mdp.gamma * V_star[s2] - Q_star[s, a])
             for s in np.flatnonzero(~mdp.terminal) for a in range(mdp.n_actions) for s2 in np.flatnonzero(mdp.P[s, a])]
    return max(moves), Q_star


def test_a_constant_step_keeps_q_learning_moving_on_slippery_frozen_lake_only():
    move, Q_star = largest_move_at_q_star("FrozenLake4x4-v0")
    assert make_mdp("FrozenLake4x4-v0").gamma == 0.99
    assert round(move, 2) == 0.26 and Q_star.min() >= 0 and Q_star.max() <= 1
    move, _ = largest_move_at_q_star("CliffWalking-v0")
    assert move < 1e-9


# ================================================================== hints and words
def _hints():
    for module in MODULES:
        source = (ROOT / "solutions" / f"{module}.py").read_text(encoding="utf-8")
        for block in find_blocks(source):
            yield f"{module}.{block.function}", block.hint


#: What code looks like in a hint: array indexing, assignments, numpy/rng calls, einsum strings.
CODE = re.compile(r"np\.|rng\.|mdp\.|\+=|\s=\s|==|\[|\]|einsum|\.dot\b|@|\w+\(\w+,")


def _strings(node) -> list[str]:
    """The text of a string expression: a constant, an f-string's literal parts, a + or a conditional of them."""
    import ast

    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.JoinedStr):
        return ["".join(v.value if isinstance(v, ast.Constant) else "{...}" for v in node.values)]
    if isinstance(node, ast.BinOp):
        return _strings(node.left) + _strings(node.right)
    if isinstance(node, ast.IfExp):
        return _strings(node.body) + _strings(node.orelse)
    return []


def _feedback_hints():
    """Every hint a failing grading test can show: ``hint=`` arguments, the ``*HINT`` constants, the
    ``"  hint: ..."`` lines a test writes itself, of every grading-test file (hidden tests too: their feedback
    reaches the student after grading)."""
    import ast

    for path in sorted((ROOT / "autograder" / "tests").glob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            found = []
            if isinstance(node, ast.Call):
                found += [text for kw in node.keywords if kw.arg == "hint" for text in _strings(kw.value)]
            elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id.endswith("HINT")
                                                      for t in node.targets):
                found += _strings(node.value)
            elif isinstance(node, (ast.Constant, ast.JoinedStr)):
                found += [text for text in _strings(node) if text.lstrip().startswith("hint:")]
            for text in found:
                yield f"{path.name}:{node.lineno}", text


@pytest.mark.parametrize("where, hint", list(_hints()) + list(_feedback_hints()))
def test_hints_name_the_idea_not_the_code(where, hint):
    """The stubs' hints (also the notebooks': the same cells) and the feedback's."""
    assert not CODE.search(hint), f"{where}: the hint spells code: {CODE.search(hint).group()!r} in {hint!r}"
    assert "G_t" not in hint and "G[" not in hint, f"{where}: the lecture writes R_>=t, not G_t"


def test_the_feedback_hints_are_found():
    """The collection above is not empty by accident: each module's file gives some."""
    files = {where.split(":")[0] for where, _ in _feedback_hints()}
    assert {f"test_{module}.py" for module in MODULES} <= files, files


@pytest.mark.parametrize("module", MODULES)
def test_the_prose_uses_the_lectures_symbols(module):
    import ast

    tree = ast.parse((ROOT / "solutions" / f"{module}.py").read_text(encoding="utf-8"))
    docstrings = [ast.get_docstring(node) or "" for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.FunctionDef))]
    assert not [d for d in docstrings if "G_t" in d], f"solutions/{module}.py: write R_>=t, the lecture's symbol"


# ================================================================== the mc-vs-td demo (S&B Example 6.2)
def random_walk_rms_curves(start_value, runs, episodes, seed, alphas_td=(0.15, 0.1, 0.05),
                           alphas_mc=(0.01, 0.02, 0.03, 0.04), max_steps=100):
    """RMS error over A..E after 0..episodes episodes, per run, for TD(0) and constant-alpha every-visit MC.

    Written here, vectorised over runs and settings, independently of solutions/ and of the env: the walk
    starts in C (index 3), moves -1 or +1 with probability 1/2, ends at 0 (reward 0) or 6 (reward 1), gamma 1,
    every estimate starts at ``start_value``; MC updates t = 0..T-1 forwards with R_>=t (1 if the walk ends
    right, else 0).  Every setting sees the same episodes.  Returns {"TD 0.15": (runs, episodes + 1), ...}.
    """
    rng = np.random.default_rng(seed)
    true = np.arange(1, 6) / 6
    alphas = np.array(alphas_td + alphas_mc)[:, None]
    td, mc = slice(0, len(alphas_td)), slice(len(alphas_td), len(alphas))
    V = np.full((len(alphas), runs, 7), float(start_value))
    V[:, :, [0, 6]] = 0.0
    errors = np.zeros((len(alphas), runs, episodes + 1))
    errors[:, :, 0] = np.sqrt(np.mean((V[:, :, 1:6] - true) ** 2, axis=2))
    run = np.arange(runs)
    for episode in range(episodes):
        path = 3 + np.cumsum(np.concatenate([np.zeros((runs, 1), int), rng.choice((-1, 1), size=(runs, max_steps))],
                                            axis=1), axis=1)
        ended = (path == 0) | (path == 6)
        T = np.where(ended.any(axis=1), ended.argmax(axis=1), max_steps)  # steps taken (cut at max_steps)
        path = np.clip(path, 0, 6)  # past T a path is never used (masked) but must stay an index
        right = (path[run, T] == 6).astype(float)  # R_>=t for every t of the episode
        for t in range(int(T.max())):
            on = run[t < T]
            s, s_next = path[on, t], path[on, t + 1]
            terminal = (s_next == 0) | (s_next == 6)
            target = (s_next == 6) + np.where(terminal, 0.0, V[td, on, s_next])
            V[td, on, s] += alphas[td] * (target - V[td, on, s])
        for t in range(int(T.max())):
            on = run[t < T]
            s = path[on, t]
            V[mc, on, s] += alphas[mc] * (right[on] - V[mc, on, s])
        errors[:, :, episode + 1] = np.sqrt(np.mean((V[:, :, 1:6] - true) ** 2, axis=2))
    labels = [f"TD {a:g}" for a in alphas_td] + [f"MC {a:g}" for a in alphas_mc]
    return dict(zip(labels, errors))


def test_mc_vs_td_starts_at_the_books_rms():
    """From V = 0.5 the RMS error over A..E is sqrt(10/180) = 0.236 (the book's start); from 0, 0.553."""
    from course_rl.demos.mc_vs_td import BOOK_START, BOOK_VALUES

    assert BOOK_START == 0.5
    assert round(float(np.sqrt(np.mean((0.5 - BOOK_VALUES[1:6]) ** 2))), 3) == 0.236
    assert round(float(np.sqrt(np.mean(BOOK_VALUES[1:6] ** 2))), 3) == 0.553
    curves = random_walk_rms_curves(0.5, 2, 0, seed=0)
    assert all(round(float(c[0, 0]), 3) == 0.236 for c in curves.values())


def test_mc_vs_td_from_the_books_start_every_td_curve_is_below_every_mc_curve_from_20_episodes_on():
    """The demo's claim, measured: 1000 runs from V = 0.5; at every n = 20..100 episodes the highest mean TD
    curve lies below the lowest mean MC curve, by at least 5 standard errors of the paired difference (its runs
    share their episodes), so the ordering is not an accident of this seed: under a normal approximation a
    fresh set of 1000 runs reverses it at one n with probability below 3e-7 (the margins measured here are
    10 standard errors and more).  Before 20 episodes the curves are close: at 10, TD 0.05 and MC 0.04 are
    within 0.01 of each other."""
    curves = random_walk_rms_curves(0.5, 1000, 100, seed=2026)
    td = [c for label, c in curves.items() if label.startswith("TD")]
    mc = [c for label, c in curves.items() if label.startswith("MC")]
    for n in range(20, 101):
        worst_td = max(td, key=lambda c: c[:, n].mean())
        best_mc = min(mc, key=lambda c: c[:, n].mean())
        difference = best_mc[:, n] - worst_td[:, n]
        standard_error = difference.std(ddof=1) / np.sqrt(len(difference))
        assert difference.mean() > 5 * standard_error, (n, difference.mean(), standard_error)
    assert abs(curves["TD 0.05"][:, 10].mean() - curves["MC 0.04"][:, 10].mean()) < 0.01
    means = {label: round(float(c[:, 100].mean()), 3) for label, c in curves.items()}
    assert max(means[k] for k in means if k.startswith("TD")) < min(means[k] for k in means if k.startswith("MC"))


def test_mc_vs_td_runs_the_books_start_through_code_that_starts_at_zero():
    """StartShift: the solutions' TD(0) and every-visit MC from V = 0 on the shifted env, plus 0.5, are the same
    updates started at V = 0.5 on the plain env (same env seed, same agent stream), written here with the
    one-step pieces."""
    from course_rl.demos.common import agent_rng, make_env
    from course_rl.demos.mc_vs_td import StartShift

    td, mc = load_module("solutions", "td"), load_module("solutions", "mc")
    mdp = make_mdp("RandomWalk-v0")
    policy = uniform_random(mdp.n_states, mdp.n_actions)
    live = ~mdp.terminal
    for seed in range(5):
        shifted = td.td0_policy_evaluation(StartShift(make_env(mdp, "RandomWalk-v0", seed), 0.5), policy, 1.0, 0.1,
                                           30, agent_rng(seed)) + 0.5 * live
        env, rng, V = make_env(mdp, "RandomWalk-v0", seed), agent_rng(seed), 0.5 * live
        for _ in range(30):
            s, _ = env.reset()
            while True:
                s_next, r, terminated, truncated, _ = env.step(int(rng.choice(2, p=policy[s])))
                td.td0_update(V, s, r, s_next, terminated, 0.1, 1.0)
                if terminated or truncated:
                    break
                s = s_next
        np.testing.assert_allclose(shifted, V, atol=1e-12)

        shifted = mc.mc_policy_evaluation(StartShift(make_env(mdp, "RandomWalk-v0", seed), 0.5), policy, 1.0, 30,
                                          agent_rng(seed), first_visit=False, alpha=0.03) + 0.5 * live
        env, rng, V = make_env(mdp, "RandomWalk-v0", seed), agent_rng(seed), 0.5 * live
        for _ in range(30):
            states, _, rewards = mc.generate_episode(env, policy, rng)
            for s, R in zip(states, mc.discounted_returns(rewards, 1.0)):
                V[s] += 0.03 * (R - V[s])
        np.testing.assert_allclose(shifted, V, atol=1e-12)


def test_the_random_walks_time_limit_cuts_under_one_episode_in_a_million():
    from course_rl.demos.common import share_cut_by_time_limit, time_limit

    mdp = make_mdp("RandomWalk-v0")
    cut = share_cut_by_time_limit(mdp, uniform_random(mdp.n_states, mdp.n_actions), time_limit("RandomWalk-v0"))
    assert 0 < cut < 1e-6


def _catalog_entries():
    """Every mistake the feedback can name: the shared CATALOG and each module's MISTAKES (mistakes.catalog())."""
    from autograder import mistakes

    return [(name, m.title, m.hint) for name, m in mistakes.catalog().items()]


@pytest.mark.parametrize("name, title, hint", _catalog_entries())
def test_the_mistake_catalogs_hints_name_the_idea_not_the_code(name, title, hint):
    """The hints shown after "this looks like a known mistake", wherever the mistake is declared."""
    assert not CODE.search(hint), f"[{name}]: the hint spells code: {CODE.search(hint).group()!r} in {hint!r}"
    assert not READS_G_T.search(title + " " + hint), f"[{name}]: the lecture writes R_>=t, not G_t"


#: The book's and the tutorial's symbol for the reward-to-go, which the lecture writes R_>=t.
READS_G_T = re.compile(r"\bG_t\b|\bG_\{|\bG_0\b|\bG_\(")


def test_one_symbol_for_the_reward_to_go_in_what_a_student_reads():
    """The stubs (and so the notebooks' cells), the public copies of the grading tests (their docstrings, hints
    and messages), the mistake catalog and the demos' texts write R_>=t, never G_t."""
    from autograder import publish

    texts = {f"exercises/{m}.py": (ROOT / "exercises" / f"{m}.py").read_text(encoding="utf-8") for m in MODULES}
    for path in sorted((ROOT / "autograder" / "tests").glob("test_*.py")):
        public = publish.public_copy(f"autograder/tests/{path.name}", path.read_bytes())
        if public is not None:
            texts[f"autograder/tests/{path.name} (public copy)"] = public.decode("utf-8")
    texts["the mistake catalog"] = "\n".join(f"{t} {h}" for _, t, h in _catalog_entries())
    for path in sorted((ROOT / "course_rl" / "demos").glob("*.py")):
        texts[f"course_rl/demos/{path.name}"] = path.read_text(encoding="utf-8")
    found = {where: READS_G_T.search(text).group() for where, text in texts.items() if READS_G_T.search(text)}
    assert not found, found
