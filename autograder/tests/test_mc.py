"""mc: Monte Carlo policy evaluation (20 points).

How the sample-based functions are judged (see grading_cases for the replica):

* exact: with a deterministic policy the trajectory is fixed by the env seed
  (the student's rng cannot change it), so the estimate is compared exactly
  with the oracle's replay of MC on the same episodes; on a mismatch the
  grader reruns with 1, 2, ... episodes to show the first episode after which
  the values leave the reference;
* statistical: with a stochastic policy on an MDP whose transitions do not
  depend on the action, the states are still fixed by the env seed and only the
  rewards r(s_t, a_t) are random; every MC estimate is then a known linear
  function of independent rewards, so Hoeffding's inequality gives its
  acceptance band exactly (false-failure probability stated per test).

mc_policy_evaluation is judged on its estimates only: nothing here depends on
the output of the student's discounted_returns or generate_episode.
"""

from __future__ import annotations

import numpy as np
import pytest

from autograder import mistakes
from autograder.feedback import matching_mistakes, Cases, check_env_trace, expectation, expected, first_divergence, fmt
from autograder.stats import binomial_band, declared_delta, fmt_delta
from autograder.tests import grading_cases as cases
from autograder.tests.grading_cases import DETERMINISTIC_POLICY, STOCHASTIC_POLICY, determinism as _determinism, \
    judge_statistical, linear_estimate_band, linear_estimate_mean

FIXED_RETURNS = [([1.0], 0.9), ([0.0, 0.0, 1.0], 0.5), ([1.0, -1.0, 2.0, 0.5], 0.9), ([3.0, 1.0], 1.0), ([], 0.9)]


@expectation("mc.returns.fixed")
def _returns_fixed():
    from autograder import oracle

    return [{"expected": oracle.discounted_returns(r, g), "candidates": mistakes.returns_candidates(r, g)}
            for r, g in FIXED_RETURNS]


def _check_returns(mc, check, rewards, gamma, want, candidates, size):
    got = mc.discounted_returns(np.array(rewards, dtype=float), gamma)
    check.compare(f"rewards={list(rewards)}, gamma={gamma}", got, want, order=size, atol=1e-10, rtol=1e-10,
                  mistaken_answers=candidates, hint="G_t = r_t + gamma G_{t+1}, computed backwards from the end.")


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_discounted_returns_fixed(mc):
    """discounted_returns on small fixed reward sequences"""
    check = Cases("discounted_returns")
    for (r, g), d in zip(FIXED_RETURNS, expected("mc.returns.fixed")):
        _check_returns(mc, check, r, g, d["expected"], d["candidates"], len(r))
    check.done()


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_discounted_returns_random(mc, grading_seed):
    """discounted_returns on random reward sequences"""
    from autograder import oracle

    rng = cases.case_rng(grading_seed, 201)
    check = Cases("discounted_returns")
    for i in range(6):
        r = np.round(rng.normal(size=1 + 2 * i), 2).tolist()
        g = float(rng.choice([0.0, 0.5, 0.9, 1.0]))
        _check_returns(mc, check, r, g, oracle.discounted_returns(r, g), mistakes.returns_candidates(r, g), len(r))
    check.done()


# ------------------------------------------------------------ generate_episode



def _episode_arrays(result, what="generate_episode"):
    if not isinstance(result, (tuple, list)) or len(result) != 3:
        raise AssertionError(f"{what} should return (states, actions, rewards); got {fmt(result)}")
    arrays = [np.asarray(x) for x in result]
    if not (arrays[0].shape == arrays[1].shape == arrays[2].shape) or arrays[0].ndim != 1:
        raise AssertionError(f"{what}: states, actions, rewards should be 1-D arrays of one length T; "
                             f"got shapes {[a.shape for a in arrays]}")
    return arrays


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_generate_episode_follows_env(mc):
    """generate_episode records what the env did, and stops at the terminal state"""
    mdp = cases.small_fixed_mdp()
    for seed in (3, 4, 5):
        states, actions, rewards = _episode_arrays(mc.generate_episode(
            cases.env_spec(mdp, seed), STOCHASTIC_POLICY, cases.student_rng(0, 202, seed)))
        check_env_trace(mc.last_call.env_trace, "generate_episode", 1)
        if len(states) == 0:
            raise AssertionError("generate_episode returned an empty episode (the episode has at least one step)")
        bad = [t for t in range(len(actions)) if STOCHASTIC_POLICY[int(states[t]), int(actions[t])] == 0]
        if bad:
            t = bad[0]
            raise AssertionError(f"generate_episode: at t={t} in state {states[t]} the action {actions[t]} has "
                                 f"probability 0 under the policy {STOCHASTIC_POLICY.tolist()}\n"
                                 + "\n".join(mistakes.describe(["policy_ignored"])))
        replay = cases.replay_given_actions(mdp, seed, actions)
        T = len(replay["states"])
        if T != len(states) or not np.array_equal(replay["states"], states) \
                or not np.allclose(replay["rewards"], rewards):
            first = first_divergence([(s, r) for s, r in zip(replay["states"], replay["rewards"])],
                                     [(s, r) for s, r in zip(states, rewards)])
            raise AssertionError(
                f"generate_episode (env seed {seed}): with your actions {actions.tolist()} the env gives\n"
                f"  states  {replay['states'].tolist()}\n  rewards {replay['rewards'].tolist()}\n"
                f"  yours:  states {states.tolist()}\n          rewards {np.asarray(rewards).tolist()}\n"
                f"  first difference at t={first}. Record (s_t, a_t, r_t) with s_t the state the action was "
                f"taken in, start from env.reset(), and stop when terminated or truncated (the terminal state "
                f"itself is not recorded).")


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_generate_episode_max_steps(mc):
    """generate_episode stops after max_steps steps"""
    rng = cases.case_rng(0, 203)
    mdp = cases.action_independent_mdp(rng, 4, 2, stop=0.02)
    policy = np.full((4, 2), 0.5)
    for seed, max_steps in ((1, 1), (2, 5)):
        states, _, _ = _episode_arrays(mc.generate_episode(cases.env_spec(mdp, seed), policy,
                                                           cases.student_rng(0, 203, seed), max_steps))
        natural = len(cases.replay_episodes(mdp, seed, 1, lambda s: 0)[0]["states"])
        want = min(natural, max_steps)
        if len(states) != want:
            raise AssertionError(f"generate_episode(max_steps={max_steps}) returned {len(states)} steps; "
                                 f"expected {want} (the episode ends after max_steps steps or at a terminal state)")


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
@pytest.mark.false_failure(1e-6)
def test_generate_episode_samples_policy(mc, grading_seed, request):
    """generate_episode draws a_t from pi(.|s_t)

    Statistics: on an MDP whose transitions do not depend on the action, the
    number of visits n_s of each state is independent of the actions, and the
    actions taken at the visits of s are i.i.d. pi(.|s); so the count of a in s
    is exactly Binomial(n_s, pi(a|s)) given n_s.  Each (s, a) count is tested
    against its exact central binomial region at level delta / (S*A):
    false-failure probability <= delta = 1e-6 (Bonferroni), whatever the
    student's sampling method.
    """
    rng = cases.case_rng(grading_seed, 204)
    S, A = 4, 3
    mdp = cases.action_independent_mdp(rng, S + 1, A, stop=0.02)
    policy = np.array([[0.6, 0.3, 0.1], [0.1, 0.2, 0.7], [0.0, 0.5, 0.5], [0.25, 0.5, 0.25], [1 / 3, 1 / 3, 1 / 3]])
    counts = np.zeros((S + 1, A), dtype=int)
    for i in range(8):
        states, actions, _ = _episode_arrays(mc.generate_episode(
            cases.env_spec(mdp, 1000 + i + 17 * grading_seed % 100000), policy,
            cases.student_rng(grading_seed, 204, i), 100))
        np.add.at(counts, (states.astype(int), actions.astype(int)), 1)
    delta = declared_delta(request) / (S * A)
    for s in range(S):
        n = int(counts[s].sum())
        for a in range(A):
            lo, hi = binomial_band(n, policy[s, a], delta)
            if not lo <= counts[s, a] <= hi:
                raise AssertionError(
                    f"generate_episode: in state {s} (visited {n} times) action {a} was taken {counts[s, a]} times; "
                    f"with pi(a|s) = {policy[s, a]} a count in [{lo}, {hi}] was expected (a correct sampler falls "
                    f"outside with probability < {fmt_delta(delta)}). "
                    f"Counts per action in state {s}: {counts[s].tolist()}. "
                    f"Draw a_t with rng.choice(A, p=policy[s_t]).")


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_generate_episode_deterministic(mc):
    """generate_episode is reproducible: its only randomness is rng (and the seeded env)"""
    mdp = cases.small_fixed_mdp()
    _determinism(lambda: [mc.generate_episode(cases.env_spec(mdp, 9), STOCHASTIC_POLICY, cases.student_rng(0, 205))
                          for _ in range(2)], "generate_episode")


# -------------------------------------------------------- mc_policy_evaluation

EXACT_EPISODES = 12


def _exact_expectations(mdp, policy, seed, num_episodes, gamma, first_visit, alpha, max_episode_steps=None):
    """Per-prefix oracle answers and the mistaken answers for the final one."""
    from autograder import oracle

    episodes = cases.replay_episodes(mdp, seed, num_episodes, lambda s: int(np.argmax(policy[s])), max_episode_steps)
    S = mdp.n_states
    prefixes = [oracle.mc_estimate(episodes[:k], S, gamma, first_visit, alpha) for k in range(1, num_episodes + 1)]
    candidates = {
        ("every_visit_instead_of_first" if first_visit else "first_visit_instead_of_every"):
            oracle.mc_estimate(episodes, S, gamma, not first_visit, alpha),
        "missing_gamma": oracle.mc_estimate(episodes, S, 1.0, first_visit, alpha),
        "gamma_power_from_episode_start":
            oracle.mc_estimate(episodes, S, gamma, first_visit, alpha, returns_variant="gamma_t"),
    }
    if alpha is not None:
        candidates["alpha_ignored"] = oracle.mc_estimate(episodes, S, gamma, first_visit, None)
    return {"prefixes": prefixes, "candidates": candidates,
            "episodes": [{"states": e["states"], "rewards": e["rewards"]} for e in episodes]}


def _judge_exact_mc(mc, what, mdp, policy, seed, gamma, first_visit, alpha, data, label):
    num = len(data["prefixes"])
    got = mc.mc_policy_evaluation(cases.env_spec(mdp, seed), policy, gamma, num, cases.student_rng(0, 206, seed),
                                  first_visit, alpha)
    check_env_trace(mc.last_call.env_trace, what, num)
    check = Cases(what)
    if check.compare(label, got, data["prefixes"][-1], atol=1e-9, rtol=1e-9, mistaken_answers=data["candidates"],
                     output=f"V after {num} episodes"):
        return
    named = matching_mistakes(got, data["candidates"], data["prefixes"][-1])
    # Find the first episode after which the values leave the reference.
    for k in range(1, num + 1):
        got_k = mc.mc_policy_evaluation(cases.env_spec(mdp, seed), policy, gamma, k, cases.student_rng(0, 206, seed),
                                        first_visit, alpha)
        if not np.allclose(np.asarray(got_k, dtype=float), data["prefixes"][k - 1], atol=1e-9, rtol=1e-9):
            ep = data["episodes"][k - 1]
            before = data["prefixes"][k - 2] if k > 1 else np.zeros(mdp.n_states)
            check.replace_failures(label + f"\n  the values first leave the reference after episode {k}: "
                       f"states {np.asarray(ep['states']).tolist()}, rewards {np.asarray(ep['rewards']).tolist()}"
                       f"\n  V before that episode (reference): {fmt(before)}",
                       np.asarray(got_k, dtype=float), data["prefixes"][k - 1], atol=1e-9, rtol=1e-9,
                       mistaken_answers={}, known_mistakes=named, output=f"V after {k} episode(s)",
                       hint="after each episode, for t = 0..T-1 in order, move V(s_t) towards G_t "
                            "(first visits only if first_visit; step 1/N(s) or alpha).")
            break
    check.done()


def _exact_label(mdp, policy, seed, gamma, first_visit, alpha):
    return (f"{cases.describe_mdp(mdp)}\n  deterministic policy {policy.tolist()}, env seed {seed}, gamma={gamma}, "
            f"first_visit={first_visit}, alpha={alpha}")


@expectation("mc.exact.first_visit")
def _mc_first():
    return _exact_expectations(cases.small_fixed_mdp(), DETERMINISTIC_POLICY, 11, EXACT_EPISODES, 0.9, True, None)


@expectation("mc.exact.every_visit")
def _mc_every():
    return _exact_expectations(cases.small_fixed_mdp(), DETERMINISTIC_POLICY, 12, EXACT_EPISODES, 0.9, False, None)


@pytest.mark.points(2)
@pytest.mark.visibility("visible")
def test_mc_first_visit_exact(mc):
    """mc_policy_evaluation, first-visit sample averages, on reproducible episodes

    Exact: the policy is deterministic, so the episodes are fixed by the env seed.
    """
    mdp = cases.small_fixed_mdp()
    _judge_exact_mc(mc, "mc_policy_evaluation", mdp, DETERMINISTIC_POLICY, 11, 0.9, True, None,
                    expected("mc.exact.first_visit"), _exact_label(mdp, DETERMINISTIC_POLICY, 11, 0.9, True, None))


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_mc_every_visit_exact(mc):
    """mc_policy_evaluation, every-visit sample averages, on reproducible episodes

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    mdp = cases.small_fixed_mdp()
    _judge_exact_mc(mc, "mc_policy_evaluation", mdp, DETERMINISTIC_POLICY, 12, 0.9, False, None,
                    expected("mc.exact.every_visit"), _exact_label(mdp, DETERMINISTIC_POLICY, 12, 0.9, False, None))


@expectation("mc.exact.constant_alpha")
def _mc_alpha():
    return _exact_expectations(cases.small_fixed_mdp(), DETERMINISTIC_POLICY, 13, EXACT_EPISODES, 0.9, False, 0.3)


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_mc_constant_alpha_fixed(mc):
    """mc_policy_evaluation with a constant alpha (every-visit) on reproducible episodes

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    mdp = cases.small_fixed_mdp()
    _judge_exact_mc(mc, "mc_policy_evaluation", mdp, DETERMINISTIC_POLICY, 13, 0.9, False, 0.3,
                    expected("mc.exact.constant_alpha"), _exact_label(mdp, DETERMINISTIC_POLICY, 13, 0.9, False, 0.3))


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_mc_constant_alpha_exact(mc, grading_seed):
    """mc_policy_evaluation with a constant alpha (first- and every-visit) on random MDPs

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    rng = cases.case_rng(grading_seed, 207)
    for i, first_visit in enumerate((True, False)):
        mdp = cases.random_mdp(rng, 4 + i, 2, 0.9, 1, episodic=True)
        policy = np.eye(2)[rng.integers(2, size=mdp.n_states)]
        seed, alpha = int(rng.integers(1 << 30)), float(rng.choice([0.1, 0.3, 0.5]))
        data = _exact_expectations(mdp, policy, seed, EXACT_EPISODES, 0.9, first_visit, alpha)
        _judge_exact_mc(mc, "mc_policy_evaluation", mdp, policy, seed, 0.9, first_visit, alpha, data,
                        _exact_label(mdp, policy, seed, 0.9, first_visit, alpha))


@pytest.mark.points(3)
@pytest.mark.visibility("hidden")
@pytest.mark.false_failure(1e-6)
def test_mc_statistical(mc, grading_seed, request):
    """mc_policy_evaluation with a stochastic policy: estimates within a Hoeffding band

    False-failure probability <= 1e-6, half for each of the 2 configurations:
    the states are fixed by the env seed (transitions do not depend on the
    action), the rewards r(s_t, a_t) are independent given them, and the
    estimate is linear in the rewards, so Hoeffding's inequality applies per
    state (Bonferroni over the states).  Derived, not tuned; calibrated in
    benchmarks/calibrate_grader.py.
    """
    from autograder import oracle

    rng = cases.case_rng(grading_seed, 208)
    check = Cases("mc_policy_evaluation")
    delta = declared_delta(request) / 2  # per configuration
    for i, (first_visit, alpha) in enumerate(((True, None), (False, 0.2))):
        S = 5
        mdp = cases.action_independent_mdp(rng, S, 3, stop=0.25)
        policy = np.array([[0.8, 0.1, 0.1], [0.1, 0.1, 0.8], [0.2, 0.6, 0.2], [0.5, 0.0, 0.5], [1 / 3, 1 / 3, 1 / 3]])
        seed, n_episodes, gamma = int(rng.integers(1 << 30)), 200, 0.6
        got = mc.mc_policy_evaluation(cases.env_spec(mdp, seed), policy, gamma, n_episodes,
                                      cases.student_rng(grading_seed, 208, i), first_visit, alpha)
        check_env_trace(mc.last_call.env_trace, "mc_policy_evaluation", n_episodes)
        episodes = cases.replay_episodes(mdp, seed, n_episodes, lambda s: 0)
        est = lambda eps, rows, fv=first_visit, g=gamma: oracle.mc_estimate(eps, S, g, fv, alpha, rows)  # noqa: B023 - called within this iteration
        mean, radius, C, rbar = linear_estimate_band(mdp, policy, episodes, est, delta)
        uniform = np.full_like(policy, 1 / 3)
        mistaken = {
            ("every_visit_instead_of_first" if first_visit else "first_visit_instead_of_every"):
                linear_estimate_mean(mdp, policy, episodes,
                                     lambda eps, rows: oracle.mc_estimate(eps, S, gamma, not first_visit, alpha, rows)),  # noqa: B023 - called within this iteration
            "missing_gamma": linear_estimate_mean(
                mdp, policy, episodes, lambda eps, rows: oracle.mc_estimate(eps, S, 1.0, first_visit, alpha, rows)),  # noqa: B023 - called within this iteration
            "policy_ignored": C @ np.concatenate(cases.reward_rows(mdp, uniform, episodes)[0]),
        }
        if alpha is not None:
            mistaken["alpha_ignored"] = linear_estimate_mean(
                mdp, policy, episodes, lambda eps, rows: oracle.mc_estimate(eps, S, gamma, first_visit, None, rows))  # noqa: B023 - called within this iteration
        label = (f"{cases.describe_mdp(mdp)} (transitions independent of the action), policy {policy.tolist()}, "
                 f"env seed {seed}, {n_episodes} episodes, first_visit={first_visit}, alpha={alpha}")
        judge_statistical(check, "mc_policy_evaluation", label, np.asarray(got, dtype=float), mean, radius,
                          mistaken, delta)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_mc_deterministic(mc):
    """mc_policy_evaluation is reproducible: same seeds, same estimate"""
    mdp = cases.small_fixed_mdp()
    _determinism(lambda: [[mc.mc_policy_evaluation(cases.env_spec(mdp, 21), STOCHASTIC_POLICY, 0.9, 10,
                                                    cases.student_rng(0, 209))] for _ in range(2)],
                 "mc_policy_evaluation", "mc_policy_evaluation(env seed 21, gamma=0.9, 10 episodes) called twice")
