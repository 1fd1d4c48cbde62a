"""dp: dynamic programming (20 points).

Pure functions are compared with the oracle (exact linear solves, closed
forms) to 1e-9 (exact_policy_evaluation too: it solves the same system);
value_iteration and policy_iteration are judged on their own:
their V against V* and their policy by its *exact value* (any optimal policy
passes, whatever its tie-breaking), never through the student's
policy_evaluation.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from autograder import mistakes
from autograder.feedback import Cases, expectation, expected, fmt
from autograder.harness.failures import StudentException
from autograder.tests import grading_cases as cases

TOL = 1e-9


def _fixed_inputs():
    mdp = cases.small_fixed_mdp()
    policies = [np.full((4, 2), 0.5), np.array([[0.2, 0.8], [1.0, 0.0], [0.6, 0.4], [0.5, 0.5]])]
    values = [np.zeros(4), np.array([1.0, -2.0, 0.5, 0.0])]
    return mdp, policies, values


@expectation("dp.backup.fixed")
def _backup_fixed():
    from autograder import oracle

    mdp, policies, values = _fixed_inputs()
    return [{"expected": oracle.backup(mdp, pi, V), "candidates": mistakes.backup_candidates(mdp, pi, V)}
            for pi in policies for V in values]


def _check_backup(dp, check, label, size, mdp, policy, V, want, candidates):
    V_in = np.array(V, dtype=float)
    got = dp.bellman_expectation_backup(mdp, policy, V_in)
    if not np.array_equal(V_in, V):
        check.fail(label, V_in, V, order=size, output="V after the call (must be unchanged)",
                   mistaken_answers={}, known_mistakes=["modified_input"])
        return
    check.compare(label, got, want, order=size, atol=TOL, rtol=TOL, mistaken_answers=candidates,
                  hint="V_new(s) = sum_a pi(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V(s')], all states from the old V.")


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_backup_fixed(dp):
    """bellman_expectation_backup on a hand-written 4-state MDP"""
    mdp, policies, values = _fixed_inputs()
    data = expected("dp.backup.fixed")
    check = Cases("bellman_expectation_backup")
    i = 0
    for pi in policies:
        for V in values:
            label = f"{cases.describe_mdp(mdp)}\n  policy={pi.tolist()}\n  V={V.tolist()}"
            _check_backup(dp, check, label, i, mdp, pi, V, data[i]["expected"], data[i]["candidates"])
            i += 1
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_backup_random(dp, grading_seed):
    """bellman_expectation_backup on random MDPs (with and without terminal states, gamma up to 1)"""
    from autograder import oracle

    check = Cases("bellman_expectation_backup")
    for label, size, mdp, rng in cases.dp_random_cases(grading_seed, 101):
        pi = cases.random_policy(rng, mdp.n_states, mdp.n_actions)
        V = np.where(mdp.terminal, 0.0, np.round(rng.normal(size=mdp.n_states), 2))
        _check_backup(dp, check, f"{label}\n  policy={np.round(pi, 4).tolist()}\n  V={V.tolist()}", size,
                      mdp, pi, V, oracle.backup(mdp, pi, V), mistakes.backup_candidates(mdp, pi, V))
    check.done()


@expectation("dp.policy_evaluation.fixed")
def _pe_fixed():
    from autograder import oracle

    mdp, policies, _ = _fixed_inputs()
    tie = cases.tie_mdp()
    tie_pi = np.array([[0.3, 0.3, 0.4], [0.0, 1.0, 0.0], [1 / 3, 1 / 3, 1 / 3]])
    out = [{"expected": oracle.policy_values(mdp, pi), "candidates": mistakes.policy_evaluation_candidates(mdp, pi)}
           for pi in policies]
    tie._grader_all_policies_end = True  # type: ignore[attr-defined]  # a tag mistakes.py reads
    out.append({"expected": oracle.policy_values(tie, tie_pi),
                "candidates": mistakes.policy_evaluation_candidates(tie, tie_pi)})
    return out


def _check_pe(dp, check, label, size, mdp, pi, want, candidates):
    # tol 1e-10: the error after stopping is at most tol * gamma / (1 - gamma) for
    # gamma < 1 (here <= 1e-9), and of the same order on our gamma = 1 cases, whose
    # policies end with probability >= 0.2 per step; 1e-6 leaves a wide margin.
    got = dp.policy_evaluation(mdp, pi, 1e-10)
    check.compare(label, got, want, order=size, atol=1e-6, rtol=0, mistaken_answers=candidates,
                  hint="repeat synchronous backups from V = 0 until the largest change is below tol.")


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_policy_evaluation_fixed(dp):
    """policy_evaluation against the exact solution of the Bellman equation"""
    mdp, policies, _ = _fixed_inputs()
    tie = cases.tie_mdp()
    tie_pi = np.array([[0.3, 0.3, 0.4], [0.0, 1.0, 0.0], [1 / 3, 1 / 3, 1 / 3]])
    data = expected("dp.policy_evaluation.fixed")
    check = Cases("policy_evaluation")
    inputs = [(mdp, pi) for pi in policies] + [(tie, tie_pi)]
    for (m, pi), d in zip(inputs, data):
        _check_pe(dp, check, f"{cases.describe_mdp(m)}\n  policy={pi.tolist()}", m.n_states, m, pi,
                  d["expected"], d["candidates"])
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_policy_evaluation_random(dp, grading_seed):
    """policy_evaluation on random MDPs against an exact linear solve"""
    from autograder import oracle

    check = Cases("policy_evaluation")
    for label, size, mdp, pi in _random_policy_cases(grading_seed, 102):
        _check_pe(dp, check, label, size, mdp, pi, oracle.policy_values(mdp, pi),
                  mistakes.policy_evaluation_candidates(mdp, pi))
    check.done()


def _random_policy_cases(grading_seed: int, salt: int):
    """(label with the policy, size, mdp, pi) for each random DP case, pi a random stochastic policy."""
    for label, size, mdp, rng in cases.dp_random_cases(grading_seed, salt):
        pi = cases.random_policy(rng, mdp.n_states, mdp.n_actions)
        yield f"{label}\n  policy={np.round(pi, 4).tolist()}", size, mdp, pi


# ------------------------------------------------------ exact_policy_evaluation

EXACT_PE_HINT = ("on the non-terminal states N solve (I - gamma P_pi[N, N]) V[N] = r_pi[N], with "
                 "P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) and r_pi(s) = sum_a pi(a|s) r(s,a); V = 0 on terminal states.")


@expectation("dp.exact_policy_evaluation.fixed")
def _exact_pe_fixed():
    from autograder import oracle

    return [{"expected": oracle.policy_values(m, pi), "candidates": mistakes.exact_policy_evaluation_candidates(m, pi)}
            for _, m, pi in _exact_pe_fixed_inputs()]


def _exact_pe_fixed_inputs():
    mdp, policies, _ = _fixed_inputs()
    tie = cases.tie_mdp()
    tie_pi = np.array([[0.3, 0.3, 0.4], [0.0, 1.0, 0.0], [1 / 3, 1 / 3, 1 / 3]])
    return [(f"{cases.describe_mdp(m)}\n  policy={pi.tolist()}", m, pi)
            for m, pi in [(mdp, policies[0]), (mdp, policies[1]), (tie, tie_pi)]]


_SINGULAR = re.compile(r"LinAlgError|singular", re.IGNORECASE)


def _check_exact_pe(dp, check, label, size, mdp, pi, want, candidates):
    """Exact to 1e-9: both sides solve the same linear system (no stopping rule)."""
    try:
        got = dp.exact_policy_evaluation(mdp, pi)
    except StudentException as error:
        # The proper system (non-terminal states) of every case here is regular; a "singular" error
        # with gamma = 1 and terminal states comes from keeping their rows, 1 - gamma = 0.
        if not (_SINGULAR.search(str(error)) and mdp.gamma == 1.0 and np.asarray(mdp.terminal).any()):
            raise
        check.add(f"case {label}:\n  {error}\n  expected V_pi: {fmt(want)} (this system, on the non-terminal "
                  f"states, is regular)", size, known_mistakes=["terminal_states_in_solve"])
        return
    check.compare(label, got, want, order=size, atol=TOL, rtol=TOL, mistaken_answers=candidates, output="V_pi",
                  hint=EXACT_PE_HINT)


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_exact_policy_evaluation_fixed(dp):
    """exact_policy_evaluation: V_pi by one linear solve (terminal states, gamma = 1 included)"""
    check = Cases("exact_policy_evaluation")
    for (label, m, pi), d in zip(_exact_pe_fixed_inputs(), expected("dp.exact_policy_evaluation.fixed")):
        _check_exact_pe(dp, check, label, m.n_states, m, pi, d["expected"], d["candidates"])
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_exact_policy_evaluation_random(dp, grading_seed):
    """exact_policy_evaluation on random MDPs (with and without terminal states, gamma up to 1)"""
    from autograder import oracle

    check = Cases("exact_policy_evaluation")
    for label, size, mdp, pi in _random_policy_cases(grading_seed, 107):
        _check_exact_pe(dp, check, label, size, mdp, pi, oracle.policy_values(mdp, pi),
                        mistakes.exact_policy_evaluation_candidates(mdp, pi))
    check.done()


@expectation("dp.q_from_v.fixed")
def _q_fixed():
    from autograder import oracle

    mdp, _, values = _fixed_inputs()
    return [{"expected": oracle.q_from_v(mdp, V), "candidates": mistakes.q_from_v_candidates(mdp, V)} for V in values]


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_q_from_v_fixed(dp):
    """q_from_v on a hand-written MDP"""
    mdp, _, values = _fixed_inputs()
    data = expected("dp.q_from_v.fixed")
    check = Cases("q_from_v")
    for i, (V, d) in enumerate(zip(values, data)):
        check.compare(f"{cases.describe_mdp(mdp)}\n  V={V.tolist()}", dp.q_from_v(mdp, V), d["expected"], order=i,
                      atol=TOL, rtol=TOL, mistaken_answers=d["candidates"],
                      hint="Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'); Q(terminal, .) = 0.")
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_q_from_v_random(dp, grading_seed):
    """q_from_v on random MDPs"""
    from autograder import oracle

    check = Cases("q_from_v")
    for label, size, mdp, rng in cases.dp_random_cases(grading_seed, 103):
        V = np.where(mdp.terminal, 0.0, np.round(rng.normal(size=mdp.n_states), 2))
        check.compare(f"{label}\n  V={V.tolist()}", dp.q_from_v(mdp, V), oracle.q_from_v(mdp, V), order=size,
                      atol=TOL, rtol=TOL, mistaken_answers=mistakes.q_from_v_candidates(mdp, V),
                      hint="Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s').")
    check.done()


def _greedy_check(dp, check, label, size, Q):
    from_oracle = np.zeros_like(Q)
    for s in range(Q.shape[0]):  # the first index of the maximum (the contract's tie rule)
        from_oracle[s, int(np.flatnonzero(Q[s] == Q[s].max())[0])] = 1.0
    check.compare(label, dp.greedy_policy(Q), from_oracle, order=size, atol=0, rtol=0,
                  mistaken_answers=mistakes.greedy_candidates(Q),
                  hint="a one-hot row per state on argmax_a Q(s,a); ties go to the lowest action index.")


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_greedy_policy_fixed(dp):
    """greedy_policy with ties (ties go to the lowest index)"""
    check = Cases("greedy_policy")
    Qs = [np.array([[1.0, 2.0]]), np.array([[0.0, 0.0, 0.0], [1.0, 3.0, 3.0], [-1.0, -2.0, -1.0], [5.0, 4.0, 0.0]])]
    for i, Q in enumerate(Qs):
        _greedy_check(dp, check, f"Q={Q.tolist()}", i, Q)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_greedy_policy_random(dp, grading_seed):
    """greedy_policy on random Q tables with many ties"""
    rng = cases.case_rng(grading_seed, 104)
    check = Cases("greedy_policy")
    for i in range(5):
        Q = rng.integers(-2, 3, size=(2 + i, 2 + i % 3)).astype(float)
        _greedy_check(dp, check, f"Q={Q.tolist()}", Q.size, Q)
    check.done()


def _optimal_data(mdp):
    from autograder import oracle

    V_star = oracle.optimal_values(mdp)
    return {"V_star": V_star, "Q_star": oracle.q_from_v(mdp, V_star), "candidates": mistakes.optimal_candidates(mdp)}


def _judge_optimal(check, function, label, size, mdp, result, data):
    """V close to V*, and the policy optimal: supported on argmax_a Q*(s, a) in every state.

    A policy has V_pi = V* everywhere exactly when each pi(.|s) puts its mass on
    actions with Q*(s, a) = V*(s), so any optimal policy passes, whatever its
    tie-breaking (deterministic or not), and nothing relies on the student's
    policy_evaluation.
    """
    V_star, Q_star = data["V_star"], data["Q_star"]
    if not isinstance(result, (tuple, list)) or len(result) != 2:
        check.add(f"case {label}:\n  {function} should return (V, policy); got {str(result)[:200]}", size)
        return
    V, policy = result
    wanted = "evaluation_only" if function == "policy_iteration" else "expectation_instead_of_max"
    if not check.compare(label, V, V_star, order=size, atol=1e-5, rtol=0, output="V (should be V*)",
                         mistaken_answers={k: v for k, v in data["candidates"].items() if k == wanted},
                         hint="V* satisfies V*(s) = max_a [r(s,a) + gamma sum_s' p(s'|s,a) V*(s')]."):
        return
    try:
        policy = np.asarray(policy, dtype=float)
        ok = (policy.shape == (mdp.n_states, mdp.n_actions) and (policy >= 0).all()
              and np.allclose(policy.sum(axis=1), 1.0, atol=1e-8))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        check.add(f"case {label}:\n  {function}: the policy must be an (S, A) array of probability rows; "
                  f"got {str(policy)[:200]}", size)
        return
    # Action gaps below 1e-6 count as ties: V is only known to ~1e-8 after the
    # stopping rule, so such an action loses at most ~1e-6 of value.
    optimal = Q_star >= V_star[:, None] - 1e-6
    live = ~np.asarray(mdp.terminal)
    wrong = [(s, a) for s in np.flatnonzero(live) for a in range(mdp.n_actions)
             if policy[s, a] > 1e-9 and not optimal[s, a]]
    if wrong:
        s, a = wrong[0]
        check.add(f"case {label}:\n  {function}: in state {s} your policy takes action {a} (probability "
                  f"{policy[s, a]:.3g}), whose value Q*({s}, {a}) = {Q_star[s, a]:.6g} "
                  f"is below V*({s}) = {V_star[s]:.6g}"
                  f"\n  Q*[{s}] = {fmt(Q_star[s])}; your policy[{s}] = {fmt(policy[s])}"
                  f"\n  hint: the returned policy must be greedy with respect to the final V (any optimal action is "
                  f"fine).", size)


def _optimal_fixed_inputs():
    tie = cases.tie_mdp()
    tie._grader_all_policies_end = True  # type: ignore[attr-defined]  # a tag mistakes.py reads
    return [("hand-written 4-state MDP\n  " + cases.describe_mdp(cases.small_fixed_mdp()), 4, cases.small_fixed_mdp()),
            ("an MDP whose actions 0 and 2 are copies (ties)\n  " + cases.describe_mdp(tie), 3, tie)]


@expectation("dp.optimal.fixed")
def _optimal_fixed():
    return [_optimal_data(mdp) for _, _, mdp in _optimal_fixed_inputs()]


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_value_iteration_fixed(dp):
    """value_iteration: V* and an optimal policy (any optimal policy passes)"""
    check = Cases("value_iteration")
    for (label, size, mdp), data in zip(_optimal_fixed_inputs(), expected("dp.optimal.fixed")):
        _judge_optimal(check, "value_iteration", label, size, mdp, dp.value_iteration(mdp, 1e-10), data)
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_value_iteration_random(dp, grading_seed):
    """value_iteration on random MDPs"""
    check = Cases("value_iteration")
    for label, size, mdp, _ in cases.dp_random_cases(grading_seed, 105):
        _judge_optimal(check, "value_iteration", label, size, mdp, dp.value_iteration(mdp, 1e-10), _optimal_data(mdp))
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_policy_iteration_fixed(dp):
    """policy_iteration: V* and an optimal policy (judged by its value, not via your policy_evaluation)"""
    check = Cases("policy_iteration")
    for (label, size, mdp), data in zip(_optimal_fixed_inputs(), expected("dp.optimal.fixed")):
        _judge_optimal(check, "policy_iteration", label, size, mdp, dp.policy_iteration(mdp), data)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_policy_iteration_random(dp, grading_seed):
    """policy_iteration on random MDPs"""
    check = Cases("policy_iteration")
    for label, size, mdp, _ in cases.dp_random_cases(grading_seed, 106):
        _judge_optimal(check, "policy_iteration", label, size, mdp, dp.policy_iteration(mdp), _optimal_data(mdp))
    check.done()
