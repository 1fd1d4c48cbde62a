"""dp: dynamic programming (20 points).

Pure functions are compared with the oracle (exact linear solves, closed
forms) to 1e-9 (exact_policy_evaluation too: it solves the same system);
value_iteration and policy_iteration are judged on their own:
their V against V* and their policy by its *exact value* (any optimal policy
passes, whatever its tie-breaking), never through the student's
policy_evaluation.

The file reads top to bottom: the cases, the oracle (the right answers, the
known mistakes' answers and the visible tests' expected data, between the
ORACLE markers: public copies of the course leave it out and read
autograder/data/expected.json instead), then the tests.
"""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from autograder.feedback import Cases, fmt
from autograder.harness.failures import StudentException
from autograder.tests import grading_cases as cases

# The exercise this file grades (course_rl/registry.py reads it with ast; docs/ADDING_AN_EXERCISE.md).
EXERCISE = {"order": 10, "title": "Dynamic programming"}

# This module's own known mistakes, name -> (title, hint), read with ast (autograder/mistakes.py;
# the mistakes several modules share are in its CATALOG).
MISTAKES = {
    "max_instead_of_expectation": (
        "max instead of expectation in evaluation",
        "evaluating a policy averages over its actions, sum_a pi(a|s) [...]; max_a belongs to value iteration."),
    "expectation_instead_of_max": (
        "expectation instead of max",
        "value iteration backs up max_a Q(s,a), not the average under a policy."),
    "in_place_sweep": (
        "an in-place (Gauss-Seidel) sweep where a synchronous one is asked",
        "compute every V_new(s) from the OLD V: write into a new array, do not update V while sweeping."),
    "single_sweep": ("only one sweep", "repeat the backup until the largest change is below tol."),
    "q_uses_current_state": (
        "V(s) used instead of the expectation over s'",
        "Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'): contract P with V over the next state."),
    "terminal_states_in_solve": (
        "the terminal states kept in the linear system",
        "solve (I - gamma P_pi) V = r_pi on the non-terminal states only and set V = 0 on the terminal ones: a "
        "terminal state's row of I - gamma P_pi is 1 - gamma, which is 0 when gamma = 1 (a singular system)."),
    "transposed_transition_matrix": (
        "P_pi transposed",
        "P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) has the current state s in its rows: np.einsum(\"sa,sat->st\", "
        "policy, P), and the system is (I - gamma P_pi) V = r_pi."),
    "evaluation_only": (
        "the policy was never improved",
        "after evaluating, make the policy greedy in q_from_v(mdp, V) and repeat until it is stable."),
    "ties_to_highest": ("ties broken to the highest index", "np.argmax picks the lowest index among equal values."),
    "argmin": ("argmin instead of argmax", "the greedy action maximises Q(s, a)."),
    "uniform_over_ties": ("ties spread uniformly", "greedy_policy is one-hot: put all the mass on one action."),
}

TOL = 1e-9


def frozen(values) -> np.ndarray:
    """A read-only float array: a case shared by several tests (the harness copies a student's in-place
    changes back only into writeable arrays, so one test's call cannot change another test's inputs)."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


# The visible tests' cases.  FIXED_MDP: 4 states, 2 actions, gamma 0.9, state 3 terminal.  TIE_MDP: 3 states,
# actions 0 and 2 copies of each other (every optimal policy has ties), gamma 1, state 2 terminal.
FIXED_MDP = cases.small_fixed_mdp()
TIE_MDP = cases.tie_mdp()
FIXED_POLICIES = [frozen(np.full((4, 2), 0.5)), frozen([[0.2, 0.8], [1.0, 0.0], [0.6, 0.4], [0.5, 0.5]])]
FIXED_VALUES = [frozen(np.zeros(4)), frozen([1.0, -2.0, 0.5, 0.0])]
TIE_POLICY = frozen([[0.3, 0.3, 0.4], [0.0, 1.0, 0.0], [1 / 3, 1 / 3, 1 / 3]])

BACKUP_CASES = [(FIXED_MDP, policy, V) for policy in FIXED_POLICIES for V in FIXED_VALUES]
# policy_evaluation's and exact_policy_evaluation's cases
EVALUATION_CASES = [(FIXED_MDP, policy) for policy in FIXED_POLICIES] + [(TIE_MDP, TIE_POLICY)]
Q_FROM_V_CASES = [(FIXED_MDP, V) for V in FIXED_VALUES]
GREEDY_CASES = [frozen([[1.0, 2.0]]), frozen([[0.0, 0.0, 0.0], [1.0, 3.0, 3.0], [-1.0, -2.0, -1.0], [5.0, 4.0, 0.0]])]
# value_iteration's and policy_iteration's cases: (what the MDP is, the MDP)
OPTIMAL_CASES = [("hand-written 4-state MDP", FIXED_MDP), ("an MDP whose actions 0 and 2 are copies (ties)", TIE_MDP)]

### BEGIN ORACLE
# The right answers, from the lecture's definitions (written apart from solutions/dp.py: linear solves
# instead of sweeps, closed forms instead of loops, so that a shared bug is unlikely).


def transition_matrix(mdp, policy):
    """P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) and r_pi[s] = sum_a pi(a|s) r(s,a)."""
    policy = np.asarray(policy, dtype=float)
    P_pi = np.einsum("sa,sat->st", policy, np.asarray(mdp.P))
    r_pi = np.einsum("sa,sa->s", policy, np.asarray(mdp.R))
    return P_pi, r_pi


def solve_on_live_states(mdp, P_pi, r_pi):
    """V with (I - gamma P_pi[N, N]) V[N] = r_pi[N] on the non-terminal states N and V = 0 on the terminal ones.

    None when that system is singular (condition number above 1e12): gamma = 1
    and a policy that never ends.
    """
    live = ~np.asarray(mdp.terminal)
    A = np.eye(int(live.sum())) - mdp.gamma * P_pi[np.ix_(live, live)]
    V = np.zeros(mdp.n_states)
    try:
        if np.linalg.cond(A) > 1e12:
            return None
        V[live] = np.linalg.solve(A, r_pi[live])
    except np.linalg.LinAlgError:
        return None
    return V


def policy_values(mdp, policy):
    """V_pi exactly: the Bellman equation V = r_pi + gamma P_pi V solved as one linear system (None if singular)."""
    return solve_on_live_states(mdp, *transition_matrix(mdp, policy))


def q_from_v(mdp, V):
    """Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'), with V(terminal) and Q(terminal, .) = 0."""
    terminal = np.asarray(mdp.terminal)
    V = np.where(terminal, 0.0, np.asarray(V, dtype=float))
    Q = np.asarray(mdp.R) + mdp.gamma * np.einsum("sat,t->sa", np.asarray(mdp.P), V)
    Q[terminal] = 0.0
    return Q


def backup(mdp, policy, V):
    """One synchronous Bellman expectation sweep: V_new(s) = sum_a pi(a|s) Q(s,a) from the old V (terminal: 0)."""
    out = np.einsum("sa,sa->s", np.asarray(policy, dtype=float), q_from_v(mdp, V))
    out[np.asarray(mdp.terminal)] = 0.0
    return out


def greedy(Q):
    """One-hot on the first maximum of each row of Q (the contract's tie rule: the lowest action index)."""
    Q = np.asarray(Q, dtype=float)
    policy = np.zeros_like(Q)
    for s in range(Q.shape[0]):
        policy[s, int(np.flatnonzero(Q[s] == Q[s].max())[0])] = 1.0
    return policy


def optimal_values(mdp):
    """V* by policy iteration with exact linear solves (then checked against T*).

    Policy iteration on the deterministic policies; a switch needs a gain above
    1e-12 so that ties cannot cycle.  Starts from the policy that is greedy in
    r(s, a).  With gamma = 1 every policy must end, so that each evaluation is a
    regular system: true of every MDP graded here (TIE_MDP, and random_mdp,
    which makes every (state, action) end with probability >= 0.2 when gamma = 1).
    """
    actions = np.argmax(np.asarray(mdp.R), axis=1)
    S, A = mdp.n_states, mdp.n_actions
    for _ in range(10_000):
        pi = np.zeros((S, A))
        pi[np.arange(S), actions] = 1.0
        V = policy_values(mdp, pi)
        if V is None:
            raise ValueError("optimal_values: a deterministic policy never ends (gamma = 1)")
        Q = q_from_v(mdp, V)
        current = Q[np.arange(S), actions]
        better = Q.max(axis=1) > current + 1e-12 * (1 + np.abs(current))
        if not better.any():
            residual = np.max(np.abs(Q.max(axis=1) - V))
            assert residual < 1e-8, f"oracle V* failed the optimality equation ({residual})"
            return V
        actions = np.where(better, np.argmax(Q, axis=1), actions)
    raise RuntimeError("oracle policy iteration did not converge")


# The known mistakes' answers on the same inputs: {mistake name (MISTAKES, or the shared CATALOG): answer}..


def undiscounted(mdp):
    """The model of ``mdp`` with gamma = 1, as the oracle reads it (P, R, terminal): the missing-gamma mistake.

    Not ``mdp.with_gamma(1.0)``: a TabularMDP refuses gamma = 1 without
    terminal states, and the mistake is made on every MDP.
    """
    return SimpleNamespace(P=mdp.P, R=mdp.R, gamma=1.0, terminal=mdp.terminal, n_states=mdp.n_states,
                           n_actions=mdp.n_actions)


def uniform_policy(mdp):
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def mistaken_backups(mdp, policy, V) -> dict:
    """bellman_expectation_backup's mistaken answers."""
    V = np.asarray(V, dtype=float)
    gauss_seidel = V.copy()  # each state backed up from the values already updated in this sweep
    for s in range(mdp.n_states):
        gauss_seidel[s] = backup(mdp, policy, gauss_seidel)[s]
    return {
        "missing_gamma": backup(undiscounted(mdp), policy, V),
        "max_instead_of_expectation": q_from_v(mdp, V).max(axis=1),
        "in_place_sweep": gauss_seidel,
        "policy_ignored": backup(mdp, uniform_policy(mdp), V),
    }


def mistaken_evaluations(mdp, policy) -> dict:
    """policy_evaluation's mistaken answers: the backup's mistakes swept to convergence, or one sweep only."""
    out = {
        "max_instead_of_expectation": optimal_values(mdp),
        "single_sweep": backup(mdp, policy, np.zeros(mdp.n_states)),
        "policy_ignored": policy_values(mdp, uniform_policy(mdp)),
    }
    if np.asarray(mdp.terminal).any():  # without terminal states the undiscounted values are infinite
        out["missing_gamma"] = policy_values(undiscounted(mdp), policy)
    return out


def mistaken_exact_evaluations(mdp, policy) -> dict:
    """exact_policy_evaluation's mistaken answers (None where the mistaken system is singular).

    "terminal_states_in_solve" has no answer to compare with: terminal states
    are absorbing with zero reward, so keeping them in the system changes
    nothing for gamma < 1 and makes it singular for gamma = 1; the test names it
    from the student's "singular" error on a case whose proper system is regular.
    """
    P_pi, r_pi = transition_matrix(mdp, policy)
    return {
        "missing_gamma": policy_values(undiscounted(mdp), policy),
        "policy_ignored": policy_values(mdp, uniform_policy(mdp)),
        "transposed_transition_matrix": solve_on_live_states(mdp, P_pi.T, r_pi),
    }


def mistaken_q_tables(mdp, V) -> dict:
    """q_from_v's mistaken answers."""
    terminal = np.asarray(mdp.terminal)
    current_state = np.asarray(mdp.R) + mdp.gamma * np.where(terminal, 0.0, np.asarray(V, dtype=float))[:, None]
    current_state[terminal] = 0.0
    return {"missing_gamma": q_from_v(undiscounted(mdp), V), "q_uses_current_state": current_state}


def mistaken_greedy_policies(Q) -> dict:
    """greedy_policy's mistaken answers."""
    Q = np.asarray(Q, dtype=float)
    S, A = Q.shape
    highest = np.zeros_like(Q)
    highest[np.arange(S), A - 1 - np.argmax(Q[:, ::-1], axis=1)] = 1.0
    lowest_min = np.zeros_like(Q)
    lowest_min[np.arange(S), np.argmin(Q, axis=1)] = 1.0
    ties = (Q == Q.max(axis=1, keepdims=True)).astype(float)
    return {"ties_to_highest": highest, "argmin": lowest_min,
            "uniform_over_ties": ties / ties.sum(axis=1, keepdims=True)}


def mistaken_value_iterations(mdp) -> dict:
    """value_iteration's mistaken V: backing up the average over the actions evaluates the uniform policy."""
    return {"expectation_instead_of_max": policy_values(mdp, uniform_policy(mdp))}


def mistaken_policy_iterations(mdp) -> dict:
    """policy_iteration's mistaken V: never improving its start, the uniform policy, returns that policy's value."""
    return {"evaluation_only": policy_values(mdp, uniform_policy(mdp))}


def answers(right, mistaken, *inputs) -> dict:
    """What a test compares one case with: the right answer and the known mistakes' answers on ``inputs``."""
    return {"expected": right(*inputs), "mistaken_answers": mistaken(*inputs)}


def optimal_answers(mdp, mistaken) -> dict:
    """What value_iteration and policy_iteration are judged by: V*, Q*, and the mistaken V (``mistaken(mdp)``)."""
    V_star = optimal_values(mdp)
    return {"V_star": V_star, "Q_star": q_from_v(mdp, V_star), "mistaken_answers": mistaken(mdp)}


# The visible tests' expected data (``expected_<test>``, read through the ``expected_data`` fixture).


def expected_test_backup_fixed():
    return [answers(backup, mistaken_backups, *case) for case in BACKUP_CASES]


def expected_test_policy_evaluation_fixed():
    return [answers(policy_values, mistaken_evaluations, *case) for case in EVALUATION_CASES]


def expected_test_exact_policy_evaluation_fixed():
    return [answers(policy_values, mistaken_exact_evaluations, *case) for case in EVALUATION_CASES]


def expected_test_q_from_v_fixed():
    return [answers(q_from_v, mistaken_q_tables, *case) for case in Q_FROM_V_CASES]


def expected_test_greedy_policy_fixed():
    return [answers(greedy, mistaken_greedy_policies, Q) for Q in GREEDY_CASES]


def expected_test_value_iteration_fixed():
    return [optimal_answers(mdp, mistaken_value_iterations) for _, mdp in OPTIMAL_CASES]


def expected_test_policy_iteration_fixed():
    return [optimal_answers(mdp, mistaken_policy_iterations) for _, mdp in OPTIMAL_CASES]
### END ORACLE


def _random_values(rng, mdp):
    """A V with entries that are multiples of 0.01 (readable feedback), 0 on the terminal states."""
    return np.where(mdp.terminal, 0.0, np.round(rng.normal(size=mdp.n_states), 2))


def _random_policy_cases(grading_seed: int, tag: int):
    """(case with the policy, order, mdp, pi) for each random DP case, pi a random stochastic policy."""
    for case, order, mdp, rng in cases.dp_random_cases(grading_seed, tag):
        pi = cases.random_policy(rng, mdp.n_states, mdp.n_actions)
        yield f"{case}\n  policy={np.round(pi, 4).tolist()}", order, mdp, pi


# -------------------------------------------------- bellman_expectation_backup


def _check_backup(dp, check, case, order, mdp, policy, V, want):
    """One backup: V must come back unchanged, and the result match ``want["expected"]``."""
    V_in = np.array(V, dtype=float)
    got = dp.bellman_expectation_backup(mdp, policy, V_in)
    if not np.array_equal(V_in, V):
        check.fail(case, V_in, V, order=order, output="V after the call (must be unchanged)",
                   mistaken_answers={}, known_mistakes=["modified_input"])
        return
    check.compare(case, got, want["expected"], order=order, atol=TOL, rtol=TOL,
                  mistaken_answers=want["mistaken_answers"],
                  hint="V_new(s) = sum_a pi(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V(s')], all states from the old V.")


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_backup_fixed(dp, expected_data):
    """bellman_expectation_backup on a hand-written 4-state MDP"""
    check = Cases("bellman_expectation_backup")
    for order, ((mdp, policy, V), want) in enumerate(zip(BACKUP_CASES, expected_data)):
        _check_backup(dp, check, f"{cases.describe_mdp(mdp)}\n  policy={policy.tolist()}\n  V={V.tolist()}", order,
                      mdp, policy, V, want)
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_backup_random(dp, grading_seed):
    """bellman_expectation_backup on random MDPs (with and without terminal states, gamma up to 1)"""
    check = Cases("bellman_expectation_backup")
    for case, order, mdp, rng in cases.dp_random_cases(grading_seed, 101):
        pi = cases.random_policy(rng, mdp.n_states, mdp.n_actions)
        V = _random_values(rng, mdp)
        _check_backup(dp, check, f"{case}\n  policy={np.round(pi, 4).tolist()}\n  V={V.tolist()}", order,
                      mdp, pi, V, answers(backup, mistaken_backups, mdp, pi, V))
    check.done()


# ----------------------------------------------------------- policy_evaluation


def _check_policy_evaluation(dp, check, case, order, mdp, pi, want):
    # tol 1e-10: the error after stopping is at most tol * gamma / (1 - gamma) for
    # gamma < 1 (here <= 1e-9), and of the same order on our gamma = 1 cases, whose
    # policies end with probability >= 0.2 per step; 1e-6 leaves a wide margin.
    got = dp.policy_evaluation(mdp, pi, 1e-10)
    check.compare(case, got, want["expected"], order=order, atol=1e-6, rtol=0,
                  mistaken_answers=want["mistaken_answers"],
                  hint="repeat synchronous backups from V = 0 until the largest change is below tol.")


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_policy_evaluation_fixed(dp, expected_data):
    """policy_evaluation against the exact solution of the Bellman equation"""
    check = Cases("policy_evaluation")
    for (mdp, pi), want in zip(EVALUATION_CASES, expected_data):
        _check_policy_evaluation(dp, check, f"{cases.describe_mdp(mdp)}\n  policy={pi.tolist()}", mdp.n_states,
                                 mdp, pi, want)
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_policy_evaluation_random(dp, grading_seed):
    """policy_evaluation on random MDPs against an exact linear solve"""
    check = Cases("policy_evaluation")
    for case, order, mdp, pi in _random_policy_cases(grading_seed, 102):
        _check_policy_evaluation(dp, check, case, order, mdp, pi,
                                 answers(policy_values, mistaken_evaluations, mdp, pi))
    check.done()


# ------------------------------------------------------ exact_policy_evaluation

EXACT_PE_HINT = ("on the non-terminal states N solve (I - gamma P_pi[N, N]) V[N] = r_pi[N], with "
                 "P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) and r_pi(s) = sum_a pi(a|s) r(s,a); V = 0 on terminal states.")

_SINGULAR = re.compile(r"LinAlgError|singular", re.IGNORECASE)


def _check_exact_policy_evaluation(dp, check, case, order, mdp, pi, want):
    """Exact to 1e-9: both sides solve the same linear system (no stopping rule)."""
    try:
        got = dp.exact_policy_evaluation(mdp, pi)
    except StudentException as error:
        # The proper system (non-terminal states) of every case here is regular; a "singular" error
        # with gamma = 1 and terminal states comes from keeping their rows, 1 - gamma = 0.
        if not (_SINGULAR.search(str(error)) and mdp.gamma == 1.0 and np.asarray(mdp.terminal).any()):
            raise
        check.add(f"case {case}:\n  {error}\n  expected V_pi: {fmt(want['expected'])} (this system, on the "
                  f"non-terminal states, is regular)", order, known_mistakes=["terminal_states_in_solve"])
        return
    check.compare(case, got, want["expected"], order=order, atol=TOL, rtol=TOL,
                  mistaken_answers=want["mistaken_answers"], output="V_pi", hint=EXACT_PE_HINT)


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_exact_policy_evaluation_fixed(dp, expected_data):
    """exact_policy_evaluation: V_pi by one linear solve (terminal states, gamma = 1 included)"""
    check = Cases("exact_policy_evaluation")
    for (mdp, pi), want in zip(EVALUATION_CASES, expected_data):
        _check_exact_policy_evaluation(dp, check, f"{cases.describe_mdp(mdp)}\n  policy={pi.tolist()}",
                                       mdp.n_states, mdp, pi, want)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_exact_policy_evaluation_random(dp, grading_seed):
    """exact_policy_evaluation on random MDPs (with and without terminal states, gamma up to 1)"""
    check = Cases("exact_policy_evaluation")
    for case, order, mdp, pi in _random_policy_cases(grading_seed, 107):
        _check_exact_policy_evaluation(dp, check, case, order, mdp, pi,
                                       answers(policy_values, mistaken_exact_evaluations, mdp, pi))
    check.done()


# -------------------------------------------------------------------- q_from_v


def _check_q_from_v(dp, check, case, order, mdp, V, want, hint):
    check.compare(f"{case}\n  V={V.tolist()}", dp.q_from_v(mdp, V), want["expected"], order=order, atol=TOL,
                  rtol=TOL, mistaken_answers=want["mistaken_answers"], hint=hint)


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_q_from_v_fixed(dp, expected_data):
    """q_from_v on a hand-written MDP"""
    check = Cases("q_from_v")
    for order, ((mdp, V), want) in enumerate(zip(Q_FROM_V_CASES, expected_data)):
        _check_q_from_v(dp, check, cases.describe_mdp(mdp), order, mdp, V, want,
                        hint="Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'); Q(terminal, .) = 0.")
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_q_from_v_random(dp, grading_seed):
    """q_from_v on random MDPs"""
    check = Cases("q_from_v")
    for case, order, mdp, rng in cases.dp_random_cases(grading_seed, 103):
        V = _random_values(rng, mdp)
        _check_q_from_v(dp, check, case, order, mdp, V, answers(q_from_v, mistaken_q_tables, mdp, V),
                        hint="Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s').")
    check.done()


# --------------------------------------------------------------- greedy_policy


def _check_greedy(dp, check, order, Q, want):
    check.compare(f"Q={Q.tolist()}", dp.greedy_policy(Q), want["expected"], order=order, atol=0, rtol=0,
                  mistaken_answers=want["mistaken_answers"],
                  hint="a one-hot row per state on argmax_a Q(s,a); ties go to the lowest action index.")


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_greedy_policy_fixed(dp, expected_data):
    """greedy_policy with ties (ties go to the lowest index)"""
    check = Cases("greedy_policy")
    for order, (Q, want) in enumerate(zip(GREEDY_CASES, expected_data)):
        _check_greedy(dp, check, order, Q, want)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_greedy_policy_random(dp, grading_seed):
    """greedy_policy on random Q tables with many ties"""
    rng = cases.case_rng(grading_seed, 104)
    check = Cases("greedy_policy")
    for i in range(5):
        Q = rng.integers(-2, 3, size=(2 + i, 2 + i % 3)).astype(float)
        _check_greedy(dp, check, Q.size, Q, answers(greedy, mistaken_greedy_policies, Q))
    check.done()


# ------------------------------------------------ value_iteration, policy_iteration


def _judge_optimal(check, function, case, order, mdp, result, want):
    """V close to V*, and the policy optimal: supported on argmax_a Q*(s, a) in every state.

    A policy has V_pi = V* everywhere exactly when each pi(.|s) puts its mass on
    actions with Q*(s, a) = V*(s), so any optimal policy passes, whatever its
    tie-breaking (deterministic or not), and nothing relies on the student's
    policy_evaluation.
    """
    V_star, Q_star = want["V_star"], want["Q_star"]
    if not isinstance(result, (tuple, list)) or len(result) != 2:
        check.add(f"case {case}:\n  {function} should return (V, policy); got {str(result)[:200]}", order)
        return
    V, policy = result
    if not check.compare(case, V, V_star, order=order, atol=1e-5, rtol=0, output="V (should be V*)",
                         mistaken_answers=want["mistaken_answers"],
                         hint="V* satisfies V*(s) = max_a [r(s,a) + gamma sum_s' p(s'|s,a) V*(s')]."):
        return
    try:
        policy = np.asarray(policy, dtype=float)
        ok = (policy.shape == (mdp.n_states, mdp.n_actions) and (policy >= 0).all()
              and np.allclose(policy.sum(axis=1), 1.0, atol=1e-8))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        check.add(f"case {case}:\n  {function}: the policy must be an (S, A) array of probability rows; "
                  f"got {str(policy)[:200]}", order)
        return
    # Action gaps below 1e-6 count as ties: V is only known to ~1e-8 after the
    # stopping rule, so such an action loses at most ~1e-6 of value.
    optimal = Q_star >= V_star[:, None] - 1e-6
    live = ~np.asarray(mdp.terminal)
    wrong = [(s, a) for s in np.flatnonzero(live) for a in range(mdp.n_actions)
             if policy[s, a] > 1e-9 and not optimal[s, a]]
    if wrong:
        s, a = wrong[0]
        check.add(f"case {case}:\n  {function}: in state {s} your policy takes action {a} (probability "
                  f"{policy[s, a]:.3g}), whose value Q*({s}, {a}) = {Q_star[s, a]:.6g} "
                  f"is below V*({s}) = {V_star[s]:.6g}"
                  f"\n  Q*[{s}] = {fmt(Q_star[s])}; your policy[{s}] = {fmt(policy[s])}"
                  f"\n  hint: the returned policy must be greedy with respect to the final V (any optimal action is "
                  f"fine).", order)


def _judge_optimal_fixed(check, function, solve, expected_data):
    """value_iteration or policy_iteration (``solve(mdp)``) on OPTIMAL_CASES."""
    for (what, mdp), want in zip(OPTIMAL_CASES, expected_data):
        _judge_optimal(check, function, f"{what}\n  {cases.describe_mdp(mdp)}", mdp.n_states, mdp, solve(mdp), want)


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_value_iteration_fixed(dp, expected_data):
    """value_iteration: V* and an optimal policy (any optimal policy passes)"""
    check = Cases("value_iteration")
    _judge_optimal_fixed(check, "value_iteration", lambda mdp: dp.value_iteration(mdp, 1e-10), expected_data)
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_value_iteration_random(dp, grading_seed):
    """value_iteration on random MDPs"""
    check = Cases("value_iteration")
    for case, order, mdp, _ in cases.dp_random_cases(grading_seed, 105):
        _judge_optimal(check, "value_iteration", case, order, mdp, dp.value_iteration(mdp, 1e-10),
                       optimal_answers(mdp, mistaken_value_iterations))
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_policy_iteration_fixed(dp, expected_data):
    """policy_iteration: V* and an optimal policy (judged by its value, not via your policy_evaluation)"""
    check = Cases("policy_iteration")
    _judge_optimal_fixed(check, "policy_iteration", dp.policy_iteration, expected_data)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_policy_iteration_random(dp, grading_seed):
    """policy_iteration on random MDPs"""
    check = Cases("policy_iteration")
    for case, order, mdp, _ in cases.dp_random_cases(grading_seed, 106):
        _judge_optimal(check, "policy_iteration", case, order, mdp, dp.policy_iteration(mdp),
                       optimal_answers(mdp, mistaken_policy_iterations))
    check.done()


### BEGIN ORACLE
# This module's correct variants (autograder/correct_variants.py): the reference drawing its randomness
# another way, with the same law; the seed check grades them with the reference. Here, in an oracle
# region, because the edits quote the solution.
CORRECT_VARIANTS = {
    "inverse_cdf": (
        ("inverse CDF on rng.random(); epsilon_greedy reuses its exploration uniform for "
         "the action; value_iteration breaks ties to the highest action"),
        [
            ("            return V_new, greedy_policy(q_from_v(mdp, V_new))",
             ("            Q = q_from_v(mdp, V_new)\n"
              "            best = Q.shape[1] - 1 - np.argmax(Q[:, ::-1], axis=1)\n"
              "            return V_new, np.eye(Q.shape[1])[best]")),
        ],
    ),
}
### END ORACLE
