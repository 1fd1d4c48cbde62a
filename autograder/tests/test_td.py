"""td: temporal-difference learning (20 points).

td0_update is checked exactly, including a scripted sequence of updates whose
feedback is the first step where the student's V leaves the reference.
td0_policy_evaluation is checked exactly on reproducible episodes
(deterministic policy; with and without a time limit, which must be
bootstrapped) and statistically with a stochastic policy (Hoeffding band of
the TD estimate, which is linear in the rewards given the visited states).
"""

from __future__ import annotations

import numpy as np
import pytest

from autograder import mistakes
from autograder.feedback import matching_mistakes, Cases, check_env_trace, expectation, expected, fmt
from autograder.stats import declared_delta
from autograder.tests import grading_cases as cases
from autograder.tests.grading_cases import DETERMINISTIC_POLICY, STOCHASTIC_POLICY, determinism as _determinism, \
    judge_statistical, linear_estimate_band, linear_estimate_mean

HINT = "delta = r + gamma V(s') - V(s) (r - V(s) if terminated); V[s] += alpha * delta in place; return delta."

# (V, s, r, s_next, terminated, alpha, gamma): small and readable
FIXED_UPDATES = [
    ([0.0, 0.0, 0.0], 0, 1.0, 1, False, 0.5, 0.9),
    ([0.5, 2.0, 0.0], 0, 1.0, 1, False, 0.5, 0.9),
    ([0.5, 2.0, 4.0], 1, -1.0, 2, True, 0.1, 0.9),
    ([1.0, 0.0, 0.0], 0, 0.0, 0, False, 0.2, 0.5),
]


def _run_update(td, V, s, r, s2, term, alpha, gamma):
    arr = np.array(V, dtype=float)
    delta = td.td0_update(arr, s, r, s2, term, alpha, gamma)
    try:
        delta = float(delta)
    except (TypeError, ValueError):
        delta = np.nan
    return np.append(arr, delta)


@expectation("td.update.fixed")
def _update_fixed():
    from autograder import oracle

    return [{"expected": np.append(*oracle.td0_step(*case)), "candidates": mistakes.td0_update_candidates(*case)}
            for case in FIXED_UPDATES]


def _label(case):
    V, s, r, s2, term, alpha, gamma = case
    return f"td0_update(V={list(V)}, s={s}, r={r}, s_next={s2}, terminated={term}, alpha={alpha}, gamma={gamma})"


@pytest.mark.points(3)
@pytest.mark.visibility("visible")
def test_td0_update_fixed(td):
    """td0_update: V updated in place and the TD error returned"""
    check = Cases("td0_update")
    for i, (case, d) in enumerate(zip(FIXED_UPDATES, expected("td.update.fixed"))):
        check.compare(_label(case), _run_update(td, *case), d["expected"], order=i, atol=1e-12, rtol=1e-12,
                      mistaken_answers=d["candidates"], hint=HINT, output="[V after the call..., returned delta]")
    check.done()


@pytest.mark.points(3)
@pytest.mark.visibility("hidden")
def test_td0_update_random(td, grading_seed):
    """td0_update on random inputs"""
    from autograder import oracle

    rng = cases.case_rng(grading_seed, 301)
    check = Cases("td0_update")
    for i in range(8):
        S = 2 + i // 2
        case = (np.round(rng.normal(size=S), 2).tolist(), int(rng.integers(S)), float(np.round(rng.normal(), 2)),
                int(rng.integers(S)), bool(rng.random() < 0.4), float(rng.choice([0.1, 0.5, 0.9])),
                float(rng.choice([0.5, 0.9, 1.0])))
        check.compare(_label(case), _run_update(td, *case), np.append(*oracle.td0_step(*case)), order=i,
                      atol=1e-12, rtol=1e-12, mistaken_answers=mistakes.td0_update_candidates(*case), hint=HINT,
                      output="[V after the call..., returned delta]")
    check.done()


SCRIPT = [(0, 0.0, 1, False), (1, 1.0, 2, False), (2, 0.0, 3, True), (0, 0.5, 1, False), (1, 1.0, 2, False),
          (2, -1.0, 0, False), (0, 0.0, 1, False), (1, 2.0, 3, True)]


@expectation("td.update.script")
def _update_script():
    from autograder import oracle

    V = np.zeros(4)
    states = []
    for s, r, s2, term in SCRIPT:
        V, _ = oracle.td0_step(V, s, r, s2, term, 0.5, 0.9)
        states.append(V)
    return states


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_td0_update_sequence(td):
    """td0_update: a scripted sequence of 8 updates on one V (feedback: the first step that goes wrong)"""
    want = expected("td.update.script")
    V = np.zeros(4)
    for i, (s, r, s2, term) in enumerate(SCRIPT):
        before = V.copy()
        td.td0_update(V, s, r, s2, term, 0.5, 0.9)
        if not np.allclose(V, want[i], atol=1e-12, rtol=1e-12):
            from autograder import mistakes as m

            cands = m.td0_update_candidates(before, s, r, s2, term, 0.5, 0.9) if _has_oracle() else {}
            check = Cases("td0_update (scripted sequence, alpha=0.5, gamma=0.9)")
            check.fail(f"step {i} of the script (the first one that leaves the reference): "
                       f"V={before.tolist()}, s={s}, r={r}, s_next={s2}, terminated={term}",
                       np.append(V, 0.0), np.append(want[i], 0.0), mistaken_answers={k: np.append(v[:-1], 0.0)
                                                                               for k, v in cands.items()},
                       output="[V after this step..., 0]", hint=HINT)
            check.done()


def _has_oracle():
    from autograder.feedback import oracle_available

    return oracle_available()


# ------------------------------------------------- td0_policy_evaluation

EXACT_EPISODES = 12


def _td_exact_data(mdp, policy, seed, n, gamma, alpha, max_episode_steps):
    from autograder import oracle

    episodes = cases.replay_episodes(mdp, seed, n, lambda s: int(np.argmax(policy[s])), max_episode_steps)
    S = mdp.n_states
    prefixes = [oracle.td0_estimate(episodes[:k], S, gamma, alpha) for k in range(1, n + 1)]
    candidates = {
        "missing_gamma": oracle.td0_estimate(episodes, S, 1.0, alpha),
        "alpha_ignored": oracle.td0_estimate(episodes, S, gamma, 1.0),
    }
    if max_episode_steps is not None:
        candidates["no_bootstrap_on_truncation"] = oracle.td0_estimate(episodes, S, gamma, alpha,
                                                                       bootstrap_on_truncation=False)
    return {"prefixes": prefixes, "candidates": candidates,
            "episodes": [{k: e[k] for k in ("states", "rewards", "next_states", "terminated")} for e in episodes]}


def _judge_exact_td(td, mdp, policy, seed, gamma, alpha, max_episode_steps, data, label):
    n = len(data["prefixes"])
    spec = lambda: cases.env_spec(mdp, seed, max_episode_steps)
    got = td.td0_policy_evaluation(spec(), policy, gamma, alpha, n, cases.student_rng(0, 302, seed))
    check_env_trace(td.last_call.env_trace, "td0_policy_evaluation", n, max_episode_steps=max_episode_steps)
    check = Cases("td0_policy_evaluation")
    if check.compare(label, got, data["prefixes"][-1], atol=1e-9, rtol=1e-9, mistaken_answers=data["candidates"],
                     output=f"V after {n} episodes"):
        return
    named = matching_mistakes(got, data["candidates"], data["prefixes"][-1])
    for k in range(1, n + 1):
        got_k = np.asarray(td.td0_policy_evaluation(spec(), policy, gamma, alpha, k, cases.student_rng(0, 302, seed)),
                           dtype=float)
        if got_k.shape != data["prefixes"][0].shape or not np.allclose(got_k, data["prefixes"][k - 1], atol=1e-9,
                                                                        rtol=1e-9):
            ep = data["episodes"][k - 1]
            before = data["prefixes"][k - 2] if k > 1 else np.zeros(mdp.n_states)
            steps = ", ".join(f"({int(s)}, r={r:g}, s'={int(s2)}{', terminated' if t else ''})"
                              for s, r, s2, t in zip(ep["states"], ep["rewards"], ep["next_states"], ep["terminated"]))
            truncated = "" if ep["terminated"][-1] else " (cut by the time limit: truncated)"
            check.replace_failures(
                       label + f"\n  the values first leave the reference in episode {k}: steps {steps}{truncated}"
                       f"\n  V before that episode (reference): {fmt(before)}",
                       got_k, data["prefixes"][k - 1], mistaken_answers={}, known_mistakes=named,
                       output=f"V after {k} episode(s)",
                       hint="update after every step with td0_update; bootstrap on truncation, never on termination.")
            break
    check.done()


def _td_label(mdp, policy, seed, gamma, alpha, limit):
    return (f"{cases.describe_mdp(mdp)}\n  deterministic policy {policy.tolist()}, env seed {seed}, gamma={gamma}, "
            f"alpha={alpha}, time limit={limit}")


@expectation("td.exact")
def _td_exact():
    return _td_exact_data(cases.small_fixed_mdp(), DETERMINISTIC_POLICY, 31, EXACT_EPISODES, 0.9, 0.3, None)


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_td0_policy_evaluation_exact(td):
    """td0_policy_evaluation on reproducible episodes (deterministic policy)

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    mdp = cases.small_fixed_mdp()
    _judge_exact_td(td, mdp, DETERMINISTIC_POLICY, 31, 0.9, 0.3, None, expected("td.exact"),
                    _td_label(mdp, DETERMINISTIC_POLICY, 31, 0.9, 0.3, None))


@expectation("td.exact.time_limit")
def _td_exact_limit():
    return _td_exact_data(cases.small_fixed_mdp(), DETERMINISTIC_POLICY, 32, EXACT_EPISODES, 0.9, 0.3, 2)


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_td0_policy_evaluation_time_limit_fixed(td):
    """td0_policy_evaluation with a time limit of 2 steps: bootstrap on truncation, never on termination

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    mdp = cases.small_fixed_mdp()
    _judge_exact_td(td, mdp, DETERMINISTIC_POLICY, 32, 0.9, 0.3, 2, expected("td.exact.time_limit"),
                    _td_label(mdp, DETERMINISTIC_POLICY, 32, 0.9, 0.3, 2))


@pytest.mark.points(3)
@pytest.mark.visibility("hidden")
def test_td0_policy_evaluation_truncation(td, grading_seed):
    """td0_policy_evaluation with a time limit: bootstrap on truncation, not on termination

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    rng = cases.case_rng(grading_seed, 303)
    mdp = cases.random_mdp(rng, 5, 2, 0.9, 1, episodic=True)
    policy = np.eye(2)[rng.integers(2, size=5)]
    seed, limit = int(rng.integers(1 << 30)), 3
    data = _td_exact_data(mdp, policy, seed, EXACT_EPISODES, 0.9, 0.4, limit)
    _judge_exact_td(td, mdp, policy, seed, 0.9, 0.4, limit, data, _td_label(mdp, policy, seed, 0.9, 0.4, limit))


@pytest.mark.points(4)
@pytest.mark.visibility("hidden")
@pytest.mark.false_failure(1e-6)
def test_td0_policy_evaluation_statistical(td, grading_seed, request):
    """td0_policy_evaluation with a stochastic policy: estimate within a Hoeffding band

    False-failure probability <= 1e-6: on an MDP whose transitions do not
    depend on the action, the visited states are fixed by the env seed and the
    TD(0) estimate is linear in the rewards r(s_t, a_t), which are independent
    given the states; Hoeffding per state, Bonferroni over the states.
    """
    from autograder import oracle

    rng = cases.case_rng(grading_seed, 304)
    S = 5
    mdp = cases.action_independent_mdp(rng, S, 3, stop=0.25)
    policy = np.array([[0.8, 0.1, 0.1], [0.1, 0.1, 0.8], [0.2, 0.6, 0.2], [0.5, 0.0, 0.5], [1 / 3, 1 / 3, 1 / 3]])
    seed, n, gamma, alpha, delta = int(rng.integers(1 << 30)), 200, 0.6, 0.1, declared_delta(request)
    got = td.td0_policy_evaluation(cases.env_spec(mdp, seed), policy, gamma, alpha, n,
                                   cases.student_rng(grading_seed, 304))
    check_env_trace(td.last_call.env_trace, "td0_policy_evaluation", n)
    episodes = cases.replay_episodes(mdp, seed, n, lambda s: 0)
    est = lambda g, a: (lambda eps, rows: oracle.td0_estimate(eps, S, g, a, rows))
    mean, radius, C, _ = linear_estimate_band(mdp, policy, episodes, est(gamma, alpha), delta)
    uniform = np.full_like(policy, 1 / 3)
    mistaken = {"missing_gamma": linear_estimate_mean(mdp, policy, episodes, est(1.0, alpha)),
                "alpha_ignored": linear_estimate_mean(mdp, policy, episodes, est(gamma, 1.0)),
                "policy_ignored": C @ np.concatenate(cases.reward_rows(mdp, uniform, episodes)[0])}
    check = Cases("td0_policy_evaluation")
    judge_statistical(check, "td0_policy_evaluation",
                      f"{cases.describe_mdp(mdp)} (transitions independent of the action), policy {policy.tolist()}, "
                      f"env seed {seed}, {n} episodes, gamma={gamma}, alpha={alpha}",
                      np.asarray(got, dtype=float), mean, radius, mistaken, delta)
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_td0_policy_evaluation_deterministic(td):
    """td0_policy_evaluation is reproducible: same seeds, same estimate"""
    mdp = cases.small_fixed_mdp()
    _determinism(lambda: [[td.td0_policy_evaluation(cases.env_spec(mdp, 22), STOCHASTIC_POLICY, 0.9, 0.2, 10,
                                                     cases.student_rng(0, 305))] for _ in range(2)],
                 "td0_policy_evaluation",
                 "td0_policy_evaluation(env seed 22, gamma=0.9, alpha=0.2, 10 episodes) called twice")
