"""q_learning: exploration, Q-learning and SARSA (20 points).

* epsilon_greedy / boltzmann: many calls, each with a fresh Generator seeded
  from the grading seed; the count of each action is tested against its exact
  binomial region (any correct sampling method passes).
* updates: exact, on fixed and random cases and a scripted sequence.
* q_learning / sarsa: on the "tree" MDP (grading_cases.tree_mdp) whose
  episode returns name every action taken, the grader replays the learning
  exactly (Q must match to 1e-9) and tests the exploration statistically.
* q_learning / sarsa with a time limit: on a one-action MDP the trajectory is
  fixed by the env seed whatever the agent draws, so Q is checked exactly
  against TD(0) on the replayed episodes, which bootstraps on truncation and
  never on termination (and no episode may run past the limit).
"""

from __future__ import annotations

import numpy as np
import pytest

from autograder import mistakes
from autograder.feedback import matching_mistakes, Cases, check_env_trace, expectation, expected, fmt
from autograder.stats import binomial_band, declared_delta, fmt_delta
from autograder.tests import grading_cases as cases
from autograder.tests.grading_cases import determinism as _determinism


def _action_counts(call, n_actions, n_calls, tag, grading_seed=0):
    counts = np.zeros(n_actions, dtype=int)
    for i in range(n_calls):
        a = call(cases.student_rng(grading_seed, tag, i))
        try:
            ok = float(a) == int(a) and 0 <= int(a) < n_actions
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise AssertionError(f"should return an action index in 0..{n_actions - 1}; got {fmt(a)}")
        a = int(a)
        counts[a] += 1
    return counts


def _judge_counts(what, label, counts, probs, delta, mistaken_probs):
    n = int(counts.sum())
    A = len(probs)
    for a in range(A):
        lo, hi = binomial_band(n, probs[a], delta / A)
        if not lo <= counts[a] <= hi:
            named = []
            for name, p in mistaken_probs.items():
                if all(binomial_band(n, p[b], delta / A, record=False)[0] <= counts[b]
                       <= binomial_band(n, p[b], delta / A, record=False)[1] for b in range(A)):
                    named.append(name)
            raise AssertionError("\n".join(
                [f"{what}: {label}",
                 f"  over {n} calls (each with a fresh rng) action {a} came {counts[a]} times; with probability "
                 f"{probs[a]:.4g} a count in [{lo}, {hi}] was expected (a correct solution falls outside "
                 f"with probability < {fmt_delta(delta / A)})",
                 f"  counts per action: {counts.tolist()}; "
                 f"expected about {np.round(n * np.asarray(probs), 1).tolist()}"]
                + mistakes.describe(named)))


def _eg_mistakes(q, eps):
    from autograder import oracle

    q = np.asarray(q, dtype=float)
    A = len(q)
    greedy = q == q.max()
    first = np.zeros(A)
    first[int(np.argmax(q))] = 1.0
    out = {"no_random_tie_break": eps / A + (1 - eps) * first,
           "never_explores": oracle.epsilon_greedy_probabilities(q, 0.0),
           "epsilon_inverted": oracle.epsilon_greedy_probabilities(q, 1 - eps)}
    if not greedy.all():
        out["greedy_excluded_from_exploration"] = eps * (~greedy) / (~greedy).sum() + (1 - eps) * greedy / greedy.sum()
    return out


EG_FIXED = [([0.0, 2.0, 2.0, 1.0], 0.6, 600), ([1.0, 0.0, 0.5], 0.2, 400), ([0.0, 0.0], 0.0, 100)]


@expectation("q_learning.epsilon_greedy.fixed")
def _eg_fixed():
    from autograder import oracle

    return [{"probs": oracle.epsilon_greedy_probabilities(q, e), "mistakes": _eg_mistakes(q, e)}
            for q, e, _ in EG_FIXED]


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
@pytest.mark.false_failure(1e-6)
def test_epsilon_greedy_fixed(q_learning, request):
    """epsilon_greedy: action frequencies (ties broken at random, exploration over all actions)

    Each configuration's counts are tested per action against exact binomial
    regions at level delta / (3 A) (Bonferroni over the 3 configurations and
    the actions): false-failure probability <= delta = 1e-6 for the test.
    """
    delta = declared_delta(request) / len(EG_FIXED)
    for i, ((q, eps, n), d) in enumerate(zip(EG_FIXED, expected("q_learning.epsilon_greedy.fixed"))):
        counts = _action_counts(lambda rng: q_learning.epsilon_greedy(np.array(q), eps, rng), len(q), n, 401 + i)  # noqa: B023 - called within this iteration
        _judge_counts("epsilon_greedy", f"q_values={q}, epsilon={eps}", counts, d["probs"], delta, d["mistakes"])


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
@pytest.mark.false_failure(1e-6)
def test_epsilon_greedy_random(q_learning, grading_seed, request):
    """epsilon_greedy on random Q rows (false-failure probability <= 1e-6, exact binomial regions)"""
    from autograder import oracle

    rng = cases.case_rng(grading_seed, 402)
    q = rng.integers(0, 3, size=int(rng.integers(3, 6))).astype(float)
    eps = float(rng.choice([0.3, 0.5]))
    counts = _action_counts(lambda r: q_learning.epsilon_greedy(q, eps, r), len(q), 500, 402, grading_seed)
    _judge_counts("epsilon_greedy", f"q_values={q.tolist()}, epsilon={eps}", counts,
                  oracle.epsilon_greedy_probabilities(q, eps), declared_delta(request), _eg_mistakes(q, eps))


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_epsilon_greedy_deterministic(q_learning):
    """epsilon_greedy is reproducible: the same rng seed gives the same action"""
    q = np.array([0.0, 1.0, 1.0, 0.0])
    _determinism(lambda: [[q_learning.epsilon_greedy(q, 0.5, cases.student_rng(0, 403, i)) for i in range(30)]
                          for _ in range(2)], "epsilon_greedy",
                 "30 calls epsilon_greedy(q=[0, 1, 1, 0], epsilon=0.5, rng seeded 0..29), repeated")


BZ_FIXED = [([1.0, 2.0, 0.0], 1.0), ([0.0, 1.0, 0.5], 3.0)]


@expectation("q_learning.boltzmann.fixed")
def _bz_fixed():
    from autograder import oracle

    out = []
    for q, beta in BZ_FIXED:
        greedy = np.zeros(len(q))
        greedy[int(np.argmax(q))] = 1.0
        out.append({"probs": oracle.boltzmann_probabilities(q, beta),
                    "mistakes": {"beta_ignored": oracle.boltzmann_probabilities(q, 1.0) if beta != 1 else None,
                                 "greedy_instead_of_sampling": greedy}})
    return out


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
@pytest.mark.false_failure(1e-6)
def test_boltzmann_fixed(q_learning, request):
    """boltzmann: action frequencies follow softmax(beta q) (false-failure probability <= 1e-6, exact binomial)"""
    delta = declared_delta(request) / len(BZ_FIXED)
    for i, ((q, beta), d) in enumerate(zip(BZ_FIXED, expected("q_learning.boltzmann.fixed"))):
        mist = {k: v for k, v in d["mistakes"].items() if v is not None}
        counts = _action_counts(lambda rng: q_learning.boltzmann(np.array(q), beta, rng), len(q), 400, 404 + i)  # noqa: B023 - called within this iteration
        _judge_counts("boltzmann", f"q_values={q}, beta={beta}", counts, d["probs"], delta, mist)


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
@pytest.mark.false_failure(1e-6)
def test_boltzmann_large_values(q_learning, request):
    """boltzmann is stable for large values (no overflow): q = [1000, 1001, 999]

    Exact binomial regions at level delta / 3 per action: false-failure probability <= delta = 1e-6.
    """
    q = np.array([1000.0, 1001.0, 999.0])
    z = np.exp(q - q.max())
    probs = z / z.sum()  # the softmax of these values, computed stably
    from autograder.harness.failures import StudentException

    try:
        counts = _action_counts(lambda rng: q_learning.boltzmann(q, 1.0, rng), 3, 300, 406)
    except StudentException as error:  # re-raised with the mistake named (overflow -> NaN probabilities)
        raise AssertionError(f"boltzmann: case q_values=[1000, 1001, 999], beta=1 failed:\n  {error}\n"
                             + "\n".join(mistakes.describe(["softmax_overflow"]))) from None
    _judge_counts("boltzmann", "q_values=[1000, 1001, 999], beta=1 (exp(1000) overflows: subtract the max first)",
                  counts, probs, declared_delta(request), {})


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_boltzmann_deterministic(q_learning):
    """boltzmann is reproducible: the same rng seed gives the same action"""
    q = np.array([0.0, 0.5, 1.0])
    _determinism(lambda: [[q_learning.boltzmann(q, 2.0, cases.student_rng(0, 407, i)) for i in range(30)]
                          for _ in range(2)], "boltzmann",
                 "30 calls boltzmann(q=[0, 0.5, 1], beta=2, rng seeded 0..29), repeated")


# ----------------------------------------------------------------- updates

Q0 = [[0.0, 1.0], [2.0, -1.0], [0.5, 0.5]]
UPDATE_FIXED = [  # (Q, s, a, r, s_next, a_next, terminated, alpha, gamma)
    (Q0, 0, 0, 1.0, 1, 1, False, 0.5, 0.9),
    (Q0, 1, 1, -1.0, 2, 0, True, 0.5, 0.9),
    (Q0, 2, 0, 0.0, 2, 1, False, 0.1, 0.5),
]


def _run_q_update(proxy, rule, case):
    Q, s, a, r, s2, a2, term, alpha, gamma = case
    arr = np.array(Q, dtype=float)
    if rule == "q":
        delta = proxy.q_learning_update(arr, s, a, r, s2, term, alpha, gamma)
    else:
        delta = proxy.sarsa_update(arr, s, a, r, s2, a2, term, alpha, gamma)
    try:
        delta = float(delta)
    except (TypeError, ValueError):
        delta = np.nan
    return np.append(arr.ravel(), delta)


def _oracle_q(rule, case):
    from autograder import oracle

    Q, s, a, r, s2, a2, term, alpha, gamma = case
    if rule == "q":
        return np.append(*(lambda q, d: (q.ravel(), d))(*oracle.q_learning_step(Q, s, a, r, s2, term, alpha, gamma)))
    return np.append(*(lambda q, d: (q.ravel(), d))(*oracle.sarsa_step(Q, s, a, r, s2, a2, term, alpha, gamma)))


@expectation("q_learning.updates.fixed")
def _updates_fixed():
    return {rule: [{"expected": _oracle_q(rule, c),
                    "candidates": mistakes.q_update_candidates(*c, rule=rule)} for c in UPDATE_FIXED]
            for rule in ("q", "sarsa")}


def _update_label(rule, case):
    Q, s, a, r, s2, a2, term, alpha, gamma = case
    extra = "" if rule == "q" else f", a_next={a2}"
    name = "q_learning_update" if rule == "q" else "sarsa_update"
    return f"{name}(Q={Q}, s={s}, a={a}, r={r}, s_next={s2}{extra}, terminated={term}, alpha={alpha}, gamma={gamma})"


HINTS = {"q": "target = r + gamma max_a' Q(s', a') (r if terminated); Q[s, a] += alpha (target - Q[s, a]); "
              "return delta.",
         "sarsa": "target = r + gamma Q(s', a') with the given a' (r if terminated); update in place; return delta."}


def _check_updates(proxy, rule, items):
    check = Cases("q_learning_update" if rule == "q" else "sarsa_update")
    for i, (case, want, cands) in enumerate(items):
        check.compare(_update_label(rule, case), _run_q_update(proxy, rule, case), want, order=i, atol=1e-12,
                      rtol=1e-12, mistaken_answers=cands, hint=HINTS[rule],
                      output="[Q after the call (flattened)..., delta]")
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_q_learning_update_fixed(q_learning):
    """q_learning_update: Q updated in place and delta returned"""
    d = expected("q_learning.updates.fixed")["q"]
    _check_updates(q_learning, "q", [(c, x["expected"], x["candidates"]) for c, x in zip(UPDATE_FIXED, d)])


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_sarsa_update_fixed(q_learning):
    """sarsa_update: Q updated in place towards r + gamma Q(s', a')"""
    d = expected("q_learning.updates.fixed")["sarsa"]
    _check_updates(q_learning, "sarsa", [(c, x["expected"], x["candidates"]) for c, x in zip(UPDATE_FIXED, d)])


def _random_updates(grading_seed, tag):
    rng = cases.case_rng(grading_seed, tag)
    out = []
    for i in range(6):
        S, A = 2 + i // 3, 2 + i % 2
        Q = np.round(rng.normal(size=(S, A)), 2).tolist()
        out.append((Q, int(rng.integers(S)), int(rng.integers(A)), float(np.round(rng.normal(), 2)),
                    int(rng.integers(S)), int(rng.integers(A)), bool(rng.random() < 0.3),
                    float(rng.choice([0.1, 0.5])), float(rng.choice([0.5, 0.9, 1.0]))))
    return out


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_q_learning_update_random(q_learning, grading_seed):
    """q_learning_update on random inputs"""
    cs = _random_updates(grading_seed, 408)
    _check_updates(q_learning, "q", [(c, _oracle_q("q", c), mistakes.q_update_candidates(*c, rule="q")) for c in cs])


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_sarsa_update_random(q_learning, grading_seed):
    """sarsa_update on random inputs"""
    cs = _random_updates(grading_seed, 409)
    _check_updates(q_learning, "sarsa",
                   [(c, _oracle_q("sarsa", c), mistakes.q_update_candidates(*c, rule="sarsa")) for c in cs])


# ------------------------------------------------------- learning loops

N_EPISODES, EPSILON, ALPHA, GAMMA = 300, 0.5, 0.5, 0.9


def _run_loop(proxy, function, mdp, seed, rng_seed, n=N_EPISODES):
    result = getattr(proxy, function)(cases.env_spec(mdp, seed), GAMMA, ALPHA, EPSILON, n,
                                      cases.student_rng(rng_seed, 410))
    check_env_trace(proxy.last_call.env_trace, function, n)
    if not isinstance(result, (tuple, list)) or len(result) != 2:
        raise AssertionError(f"{function} should return (Q, episode_returns); got {fmt(result)}")
    Q = np.asarray(result[0], dtype=float)
    returns = np.asarray(result[1], dtype=float)
    if Q.shape != (mdp.n_states, mdp.n_actions) or returns.shape != (n,):
        raise AssertionError(f"{function}: Q should have shape {(mdp.n_states, mdp.n_actions)} and episode_returns "
                             f"shape ({n},); got {Q.shape} and {returns.shape}")
    episodes = cases.decode_tree_returns(mdp, returns)
    if episodes is None:
        raise AssertionError(
            f"{function}: episode_returns {fmt(returns[:10])}... are not sums of the rewards of one episode of this "
            f"env (rewards {np.asarray(mdp.R)[:4].tolist()}); episode_returns[i] is the undiscounted sum of the "
            f"rewards of episode i.")
    return Q, returns, episodes


def _judge_replay(function, rule, mdp, Q, episodes, label, rerun=None):
    """Q must equal the oracle's replay of ``rule`` on the episodes the agent ran.

    On a mismatch, ``rerun(k)`` (the same call with k episodes: with the same
    seeds its first k episodes are the same) locates by bisection the first
    episode after which the student's Q leaves the replay.
    """
    from autograder import oracle

    replay = lambda eps, mistake=None: oracle.replay_control(mdp.n_states, mdp.n_actions, eps, GAMMA, ALPHA, rule,
                                                             mistake)[0]
    want = replay(episodes)
    check = Cases(function)
    if check.compare(label, Q, want, atol=1e-9, rtol=1e-9, output="Q after learning"):
        return
    cands = {}  # the mistaken replays, computed only to explain a failure
    for mistake in ("no_gamma", "terminal_bootstrap", "alpha_ignored",
                    "sarsa_max" if rule == "sarsa" else "q_with_next_action"):
        name = {"no_gamma": "missing_gamma", "sarsa_max": "sarsa_with_max",
                "q_with_next_action": "q_learning_with_next_action"}.get(mistake, mistake)
        cands[name] = replay(episodes, mistake)
    named = matching_mistakes(Q, cands, want)
    detail = ""
    if rerun is not None:
        def wrong(k):
            Q_k, eps_k = rerun(k)
            return eps_k is None or not np.allclose(Q_k, replay(eps_k), atol=1e-9, rtol=1e-9), Q_k, eps_k
        lo, hi = 1, len(episodes)  # invariant: episode hi is wrong
        while lo < hi:
            mid = (lo + hi) // 2
            if wrong(mid)[0]:
                hi = mid
            else:
                lo = mid + 1
        bad, Q_k, eps_k = wrong(hi)
        if bad and eps_k is not None:
            steps = ", ".join(f"(s={s}, a={a}, r={r:g}, s'={s2}{', terminated' if t else ''})"
                              for s, a, r, s2, t in eps_k[-1])
            before = replay(eps_k[:-1])
            detail = (f"\n  your Q first leaves the reference after episode {hi}: {steps}"
                      f"\n  Q before it (reference): {fmt(before)}"
                      f"\n  after it, expected {fmt(replay(eps_k))}\n  got {fmt(Q_k)}")
    check.replace_failures(
        label + f"\n  (the grader replayed your {len(episodes)} episodes, read from episode_returns){detail}",
        Q, want, atol=1e-9, rtol=1e-9, mistaken_answers={}, known_mistakes=named, output="Q after learning (replayed)",
        hint=HINTS[rule])
    check.done()


#: Episodes of the exploration tests (2 steps each on the tree MDP): enough calls to see an exploration rate
#: 20% off (benchmarks/bench_false_failure_budget.py --power).
EXPLORE_EPISODES = 1000
#: The share of the steps the main band is built on (a correct agent meets a tie only in its first few steps).
EXPLORE_SHARE = 0.95


def _judge_exploration(function, rule, mdp, episodes, delta):
    """Non-greedy choices at steps with a unique greedy action are i.i.d. Bernoulli(p = eps (A-1)/A).

    The steps are selected by a rule known before each choice (|greedy set| = 1
    under the replayed Q), so by optional skipping the selected indicators, in
    order, are i.i.d. Bernoulli(p): the count among the first m0 of them is
    exactly Binomial(m0, p), whatever their random number m.  With m0 fixed in
    advance (95% of the M steps; a correct agent meets ties only while Q is
    still 0, at most 8 of 2000 steps over 40 seeds): if m >= m0, the count of
    the first m0 is tested at level 0.9 delta; else (never for a correct agent
    in practice) the count of all m at level 0.1 delta / m0, a union over the
    values m < m0 can take.  False-failure probability <= delta.
    """
    from autograder import oracle

    _, seen = oracle.replay_control(mdp.n_states, mdp.n_actions, episodes, GAMMA, ALPHA, rule)
    A = mdp.n_actions
    explored = []  # 1 if the step took a non-greedy action, for the steps with a unique greedy action
    for ep, rows in zip(episodes, seen):
        for (_s, a, *_), q in zip(ep, rows):
            greedy = np.flatnonzero(q == q.max())
            if len(greedy) == 1:
                explored.append(int(a != greedy[0]))
    M = sum(len(ep) for ep in episodes)
    m0 = max(1, int(EXPLORE_SHARE * M))
    p = EPSILON * (A - 1) / A
    if len(explored) >= m0:
        m, level = m0, 0.9 * delta
        which = f"the first {m0} of the {len(explored)} steps with a unique greedy action"
    else:
        m, level = len(explored), 0.1 * delta / m0
        which = f"the {m} steps with a unique greedy action"
    count = int(np.sum(explored[:m]))
    lo, hi = binomial_band(m, p, level)
    if not lo <= count <= hi:
        raise AssertionError(
            f"{function}: at {which}, a non-greedy action was taken {count} times; "
            f"epsilon-greedy with epsilon={EPSILON} over {A} actions takes one with probability {p:.3g}, so a count "
            f"in [{lo}, {hi}] was expected (a correct solution falls outside with probability < {fmt_delta(delta)}). "
            f"Choose every action with epsilon_greedy(Q[s], epsilon, rng) on the current Q.")


def _tree(grading_seed, tag):
    rng = cases.case_rng(grading_seed, tag)
    return cases.tree_mdp(rng, GAMMA), int(rng.integers(1 << 30))


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_q_learning_replayed(q_learning, grading_seed):
    """q_learning: Q equals the exact replay of Q-learning on the episodes it ran

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    mdp, seed = _tree(grading_seed, 411)
    Q, _, episodes = _run_loop(q_learning, "q_learning", mdp, seed, grading_seed)
    rerun = lambda k: (lambda out: (out[0], out[2]))(_run_loop(q_learning, "q_learning", mdp, seed, grading_seed, k))
    _judge_replay("q_learning", "q_learning", mdp, Q, episodes,
                  f"{cases.describe_mdp(mdp)}; gamma={GAMMA}, alpha={ALPHA}, epsilon={EPSILON}, {N_EPISODES} episodes",
                  rerun)


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
@pytest.mark.false_failure(1e-6)
def test_q_learning_explores(q_learning, grading_seed, request):
    """q_learning explores epsilon-greedily (false-failure probability <= 1e-6, exact binomial)"""
    mdp, seed = _tree(grading_seed, 412)
    _, _, episodes = _run_loop(q_learning, "q_learning", mdp, seed, grading_seed, EXPLORE_EPISODES)
    _judge_exploration("q_learning", "q_learning", mdp, episodes, declared_delta(request))


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_q_learning_deterministic(q_learning):
    """q_learning is reproducible: same seeds, same Q and returns"""
    mdp, seed = _tree(0, 413)
    _determinism(lambda: [q_learning.q_learning(cases.env_spec(mdp, seed), GAMMA, ALPHA, EPSILON, 20,
                                                cases.student_rng(0, 413)) for _ in range(2)], "q_learning",
                 f"q_learning on the tree MDP, env seed {seed}, 20 episodes, called twice")


@pytest.mark.points(2)
@pytest.mark.visibility("hidden")
def test_sarsa_replayed(q_learning, grading_seed):
    """sarsa: Q equals the exact replay of SARSA on the episodes it ran

    Exact (no false failures): the trajectory is fixed by the env seed and the actions taken, which the
    grader knows; any correct way of sampling gives the same check.
    """
    mdp, seed = _tree(grading_seed, 414)
    Q, _, episodes = _run_loop(q_learning, "sarsa", mdp, seed, grading_seed)
    rerun = lambda k: (lambda out: (out[0], out[2]))(_run_loop(q_learning, "sarsa", mdp, seed, grading_seed, k))
    _judge_replay("sarsa", "sarsa", mdp, Q, episodes,
                  f"{cases.describe_mdp(mdp)}; gamma={GAMMA}, alpha={ALPHA}, epsilon={EPSILON}, {N_EPISODES} episodes",
                  rerun)


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
@pytest.mark.false_failure(1e-6)
def test_sarsa_explores(q_learning, grading_seed, request):
    """sarsa explores epsilon-greedily (false-failure probability <= 1e-6, exact binomial)"""
    mdp, seed = _tree(grading_seed, 415)
    _, _, episodes = _run_loop(q_learning, "sarsa", mdp, seed, grading_seed, EXPLORE_EPISODES)
    _judge_exploration("sarsa", "sarsa", mdp, episodes, declared_delta(request))


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_sarsa_deterministic(q_learning):
    """sarsa is reproducible: same seeds, same Q and returns"""
    mdp, seed = _tree(0, 416)
    _determinism(lambda: [q_learning.sarsa(cases.env_spec(mdp, seed), GAMMA, ALPHA, EPSILON, 20,
                                           cases.student_rng(0, 416)) for _ in range(2)], "sarsa",
                 f"sarsa on the tree MDP, env seed {seed}, 20 episodes, called twice")


# --------------------------------------------- learning loops with a time limit

TL_EPISODES = 25
LOOPS = ("q_learning", "sarsa")


def _time_limit_data(mdp, seed, limit, gamma, alpha, n=TL_EPISODES):
    """Q after each prefix of the replayed episodes, the episode returns, and mistaken final Qs.

    With one action, Q-learning's max and SARSA's Q(s', a') are both Q(s', 0):
    both loops are TD(0) on Q[:, 0], bootstrapping on truncation only.
    """
    from autograder import oracle

    episodes = cases.replay_episodes(mdp, seed, n, lambda s: 0, limit)
    S = mdp.n_states
    as_q = lambda V: np.asarray(V, dtype=float)[:, None]
    prefixes = [as_q(oracle.td0_estimate(episodes[:k], S, gamma, alpha)) for k in range(1, n + 1)]
    candidates = {
        "no_bootstrap_on_truncation": as_q(oracle.td0_estimate(episodes, S, gamma, alpha,
                                                                bootstrap_on_truncation=False)),
        "missing_gamma": as_q(oracle.td0_estimate(episodes, S, 1.0, alpha)),
        "alpha_ignored": as_q(oracle.td0_estimate(episodes, S, gamma, 1.0)),
    }
    return {"prefixes": prefixes, "candidates": candidates,
            "returns": np.array([float(np.sum(e["rewards"])) for e in episodes]),
            "truncated": int(sum(not e["terminated"][-1] for e in episodes)),
            "episodes": [{k: e[k] for k in ("states", "rewards", "next_states", "terminated")} for e in episodes]}


def _judge_time_limit(proxy, function, check, mdp, seed, limit, gamma, alpha, epsilon, rng_seed, data):
    n = len(data["prefixes"])
    call = lambda k: getattr(proxy, function)(cases.env_spec(mdp, seed, limit), gamma, alpha, epsilon, k,
                                              cases.student_rng(rng_seed, 417))
    result = call(n)
    check_env_trace(proxy.last_call.env_trace, function, n, max_episode_steps=limit)
    if not isinstance(result, (tuple, list)) or len(result) != 2:
        raise AssertionError(f"{function} should return (Q, episode_returns); got {fmt(result)}")
    label = (f"{function} on {cases.describe_mdp(mdp)} (one action), env seed {seed}, time limit {limit} steps "
             f"({data['truncated']} of {n} episodes truncated), gamma={gamma}, alpha={alpha}, epsilon={epsilon}")
    hint = "bootstrap on truncation (target r + gamma Q(s', .)), never on termination (target r)."
    if not check.compare(label, result[0], data["prefixes"][-1], atol=1e-9, rtol=1e-9,
                         mistaken_answers=data["candidates"], output=f"Q after {n} episodes", hint=hint):
        # Feedback only: the first episode after which Q leaves the reference.
        found = cases.first_diverging_prefix(n, lambda k: call(k)[0], data["prefixes"])
        if found is not None:
            k, got_k = found
            before = data["prefixes"][k - 2] if k > 1 else np.zeros_like(data["prefixes"][0])
            failure = check.failures[-1]
            failure.message += (f"\n  Q first leaves the reference in episode {k}: steps "
                                f"{cases.describe_episode(data['episodes'][k - 1])}"
                                f"\n  Q[:, 0] before it (reference): {fmt(before[:, 0])}; after it: expected "
                                f"{fmt(data['prefixes'][k - 1][:, 0])}, "
                                f"got {fmt(np.asarray(got_k, dtype=float).ravel())}")
    check.compare(label, result[1], data["returns"], atol=1e-9, rtol=1e-9, output="episode_returns",
                  hint="episode_returns[i] is the undiscounted sum of the rewards of episode i.")


TL_FIXED = dict(seed=41, limit=3, gamma=0.9, alpha=0.5, epsilon=0.3)


def _time_limit_fixed_mdp():
    """One action, state 3 terminal, reached with probability 0.2 per step: about half the episodes hit the limit."""
    from course_rl import TabularMDP

    P = np.zeros((4, 1, 4))
    P[0, 0] = [0.2, 0.5, 0.1, 0.2]
    P[1, 0] = [0.3, 0.1, 0.4, 0.2]
    P[2, 0] = [0.4, 0.3, 0.1, 0.2]
    P[3, 0, 3] = 1.0
    R = np.array([[1.0], [-0.5], [0.5], [0.0]])
    return TabularMDP(P, R, 0.9, terminal=[False, False, False, True], initial=[1.0, 0.0, 0.0, 0.0],
                      name="grader-one-action")


@expectation("q_learning.time_limit.fixed")
def _time_limit_fixed():
    c = TL_FIXED
    return _time_limit_data(_time_limit_fixed_mdp(), c["seed"], c["limit"], c["gamma"], c["alpha"])


@pytest.mark.points(1)
@pytest.mark.visibility("visible")
def test_loops_time_limit_fixed(q_learning):
    """q_learning and sarsa with a time limit: bootstrap on truncation, never on termination

    Exact (no false failures): with one action the trajectory is fixed by the env seed, whatever the
    agent draws; both loops then are TD(0) on Q[:, 0].
    """
    c, data = TL_FIXED, expected("q_learning.time_limit.fixed")
    check = Cases("q_learning / sarsa with a time limit")
    for function in LOOPS:
        _judge_time_limit(q_learning, function, check, _time_limit_fixed_mdp(), c["seed"], c["limit"], c["gamma"],
                          c["alpha"], c["epsilon"], 0, data)
    check.done()


@pytest.mark.points(1)
@pytest.mark.visibility("hidden")
def test_loops_time_limit_random(q_learning, grading_seed):
    """q_learning and sarsa with a time limit on random one-action MDPs

    Exact (no false failures): with one action the trajectory is fixed by the env seed, whatever the
    agent draws; both loops then are TD(0) on Q[:, 0].
    """
    check = Cases("q_learning / sarsa with a time limit")
    for i, function in enumerate(LOOPS):
        rng = cases.case_rng(grading_seed, 418 + i)
        gamma, alpha = float(rng.choice([0.8, 0.9, 1.0])), float(rng.choice([0.3, 0.5]))
        mdp = cases.random_mdp(rng, int(rng.integers(4, 7)), 1, gamma, 1, episodic=True)
        seed, limit = int(rng.integers(1 << 30)), int(rng.integers(2, 5))
        data = _time_limit_data(mdp, seed, limit, gamma, alpha)
        _judge_time_limit(q_learning, function, check, mdp, seed, limit, gamma, alpha, 0.5, grading_seed, data)
    check.done()
