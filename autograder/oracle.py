"""The grader's own answers: independent oracle code for every exercise function.

Nothing here is imported from ``solutions/`` or ``course_rl`` answers; it is
written differently from the reference on purpose (linear solves instead of
sweeps, closed forms instead of loops) so that a shared bug is unlikely.
This file is *excluded from the student handout*: visible tests read the
answers they need from ``autograder/data/expected.json`` (generated from this
file by ``autograder/data/make_expected.py``) when it is absent.

Contents
--------
* DP: exact V_pi by a linear solve, Q from V, the synchronous backup, V* and
  optimality of a policy (judged by its exact value, so any optimal policy
  passes);
* returns and the sample-based estimators replayed on recorded trajectories
  (MC first/every visit, sample average/constant alpha, TD(0)), written so
  that rewards may be *vectors*: passing the identity as the rewards gives the
  coefficients of the estimate as a linear function of the rewards, which the
  statistical tests use for exact Hoeffding bounds;
* exploration distributions (epsilon-greedy, Boltzmann), tabular updates;
* softmax policy gradients (the score function and the REINFORCE estimate);
* replays of Q-learning / SARSA / REINFORCE given the actions an agent took.
"""

from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------- DP


def transition_matrix(mdp, policy):
    """P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) and r_pi[s] = sum_a pi(a|s) r(s,a)."""
    policy = np.asarray(policy, dtype=float)
    P_pi = np.einsum("sa,sat->st", policy, np.asarray(mdp.P))
    r_pi = np.einsum("sa,sa->s", policy, np.asarray(mdp.R))
    return P_pi, r_pi


def policy_values(mdp, policy, gamma=None):
    """V_pi exactly: solve (I - gamma P_pi) V = r_pi on the non-terminal states; V(terminal) = 0.

    ``gamma`` overrides ``mdp.gamma`` (the mistakes catalog uses gamma = 1).
    Returns None when the system is singular (gamma = 1 and a policy that
    never ends).
    """
    gamma = mdp.gamma if gamma is None else gamma
    P_pi, r_pi = transition_matrix(mdp, policy)
    live = ~np.asarray(mdp.terminal)
    A = np.eye(int(live.sum())) - gamma * P_pi[np.ix_(live, live)]
    V = np.zeros(mdp.n_states)
    try:
        if np.linalg.cond(A) > 1e12:
            return None
        V[live] = np.linalg.solve(A, r_pi[live])
    except np.linalg.LinAlgError:
        return None
    return V


def q_from_v(mdp, V, gamma=None):
    """Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'), with V(terminal) and Q(terminal, .) = 0."""
    gamma = mdp.gamma if gamma is None else gamma
    terminal = np.asarray(mdp.terminal)
    V = np.where(terminal, 0.0, np.asarray(V, dtype=float))
    Q = np.asarray(mdp.R) + gamma * np.einsum("sat,t->sa", np.asarray(mdp.P), V)
    Q[terminal] = 0.0
    return Q


def backup(mdp, policy, V, gamma=None):
    """One synchronous Bellman expectation sweep (terminal states stay 0)."""
    Q = q_from_v(mdp, V, gamma)
    out = np.einsum("sa,sa->s", np.asarray(policy, dtype=float), Q)
    out[np.asarray(mdp.terminal)] = 0.0
    return out


def greedy_onehot(Q):
    """One-hot argmax per row, ties to the lowest index."""
    Q = np.asarray(Q, dtype=float)
    out = np.zeros_like(Q)
    for s in range(Q.shape[0]):
        best = Q[s].max()
        out[s, int(np.flatnonzero(Q[s] == best)[0])] = 1.0
    return out


def optimal_values(mdp):
    """V* by policy iteration with exact linear solves (then checked against T*).

    Policy iteration on the deterministic policies; a switch needs a gain above
    1e-12 so that ties cannot cycle.  Starts from the policy that is greedy in
    r(s, a); the grader's random MDPs make every policy end (gamma = 1) so each
    evaluation is a regular system.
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


def value_iteration_exact_steps(mdp, V, sweeps):
    """``sweeps`` Bellman optimality sweeps from V (used by the mistakes catalog)."""
    for _ in range(sweeps):
        V = q_from_v(mdp, V).max(axis=1)
    return V


# ------------------------------------------------------------ returns, MC, TD


def discounted_returns(rewards, gamma):
    """G_t = sum_k gamma^k r_{t+k}, as a matrix product (not a backward loop)."""
    r = np.asarray(rewards, dtype=float)
    T = len(r)
    if T == 0:
        return np.zeros(0)
    k = np.arange(T)
    exponent = k[None, :] - k[:, None]  # k - t
    weights = np.where(exponent >= 0, float(gamma) ** np.clip(exponent, 0, None), 0.0)
    return weights @ r


def _returns_rows(rewards, gamma):
    """Discounted reward-to-go for rewards given as rows (T, K): G (T, K)."""
    rewards = np.asarray(rewards, dtype=float)
    G = np.zeros_like(rewards)
    future = np.zeros(rewards.shape[1:])
    for t in range(len(rewards) - 1, -1, -1):
        future = rewards[t] + gamma * future
        G[t] = future
    return G


def mc_estimate(episodes, n_states, gamma, first_visit=True, alpha=None, reward_rows=None, returns_variant=None):
    """The lecture's MC version 2 replayed on recorded episodes.

    ``episodes``: list of dicts with ``states`` (T,) (the visited s_t, the
    terminal state excluded) and ``rewards`` (T,).  If ``reward_rows`` is given
    it is a list (per episode) of arrays (T, K) used instead of the rewards:
    the result is then (S, K), linear in them.  ``returns_variant``
    ("gamma_t": G_t gamma^t) replays a catalog mistake.
    """
    K = None if reward_rows is None else reward_rows[0].shape[1]
    V = np.zeros(n_states) if K is None else np.zeros((n_states, K))
    N = np.zeros(n_states)
    for i, ep in enumerate(episodes):
        states = np.asarray(ep["states"], dtype=int)
        rows = (np.asarray(ep["rewards"], dtype=float)[:, None] if reward_rows is None
                else np.asarray(reward_rows[i], dtype=float))
        G = _returns_rows(rows, gamma)
        if returns_variant == "gamma_t":
            G = G * (gamma ** np.arange(len(G)))[:, None]
        if K is None:
            G = G[:, 0]
        seen = set()
        for t, s in enumerate(states):
            if first_visit and s in seen:
                continue
            seen.add(int(s))
            N[s] += 1
            step = 1.0 / N[s] if alpha is None else alpha
            V[s] = V[s] + step * (G[t] - V[s])
    return V


def td0_estimate(episodes, n_states, gamma, alpha, reward_rows=None, bootstrap_on_truncation=True,
                 bootstrap_on_termination=False, V0=None):
    """TD(0) replayed on recorded episodes (online, in order).

    Each episode dict has ``states`` (T,), ``rewards`` (T,), ``next_states`` (T,)
    and ``terminated`` (T,) bool (True where s_{t+1} is terminal).  Rewards may
    be rows (T, K) through ``reward_rows`` (then V is (S, K), linear in them).
    The two ``bootstrap_*`` switches exist for the mistakes catalog.
    """
    K = None if reward_rows is None else reward_rows[0].shape[1]
    if V0 is not None:
        V = np.array(V0, dtype=float)
    else:
        V = np.zeros(n_states) if K is None else np.zeros((n_states, K))
    for i, ep in enumerate(episodes):
        rows = (np.asarray(ep["rewards"], dtype=float) if reward_rows is None
                else np.asarray(reward_rows[i], dtype=float))
        T = len(ep["states"])
        for t in range(T):
            s, s2 = int(ep["states"][t]), int(ep["next_states"][t])
            terminated = bool(ep["terminated"][t])
            truncated_end = (t == T - 1) and not terminated
            if terminated:
                use_next = bootstrap_on_termination
            elif truncated_end:
                use_next = bootstrap_on_truncation
            else:
                use_next = True
            target = rows[t] + (gamma * V[s2] if use_next else 0.0)
            V[s] = V[s] + alpha * (target - V[s])
    return V


def td0_step(V, s, r, s_next, terminated, alpha, gamma):
    """One TD(0) update on a copy: returns (V_new, delta)."""
    V = np.array(V, dtype=float)
    target = r + (0.0 if terminated else gamma * V[s_next])
    delta = target - V[s]
    V[s] += alpha * delta
    return V, float(delta)


def q_learning_step(Q, s, a, r, s_next, terminated, alpha, gamma):
    Q = np.array(Q, dtype=float)
    target = r + (0.0 if terminated else gamma * Q[s_next].max())
    delta = target - Q[s, a]
    Q[s, a] += alpha * delta
    return Q, float(delta)


def sarsa_step(Q, s, a, r, s_next, a_next, terminated, alpha, gamma):
    Q = np.array(Q, dtype=float)
    target = r + (0.0 if terminated else gamma * Q[s_next, a_next])
    delta = target - Q[s, a]
    Q[s, a] += alpha * delta
    return Q, float(delta)


# -------------------------------------------------------------- exploration


def epsilon_greedy_probabilities(q_values, epsilon):
    """P(a) = epsilon/A + (1 - epsilon) 1[a greedy] / |greedy set|."""
    q = np.asarray(q_values, dtype=float)
    greedy = q == q.max()
    return epsilon / len(q) + (1.0 - epsilon) * greedy / greedy.sum()


def boltzmann_probabilities(q_values, beta):
    """softmax(beta q) computed in log space."""
    z = beta * np.asarray(q_values, dtype=float)
    z = z - np.max(z)
    w = np.exp(z)
    return w / w.sum()


# ---------------------------------------------------------- policy gradient


def softmax(theta):
    """Row-wise softmax via log-sum-exp."""
    theta = np.asarray(theta, dtype=float)
    m = theta.max(axis=1, keepdims=True)
    log_z = m + np.log(np.exp(theta - m).sum(axis=1, keepdims=True))
    return np.exp(theta - log_z)


def score(theta, s, a):
    """grad_theta log pi(a|s): row s = onehot(a) - pi(.|s), zeros elsewhere."""
    theta = np.asarray(theta, dtype=float)
    g = np.zeros_like(theta)
    g[s] = np.eye(theta.shape[1])[a] - softmax(theta)[s]
    return g


def reinforce_gradient(theta, states, actions, rewards, gamma, reward_to_go=True, baseline=0.0,
                       gamma_t_factor=False):
    """g = sum_t (Psi_t - b) grad log pi(a_t|s_t) (``gamma_t_factor`` adds gamma^t, a catalog mistake)."""
    theta = np.asarray(theta, dtype=float)
    rewards = np.asarray(rewards, dtype=float)
    G = discounted_returns(rewards, gamma)
    psi = G if reward_to_go else np.full(len(rewards), G[0] if len(rewards) else 0.0)
    g = np.zeros_like(theta)
    for t, (s, a) in enumerate(zip(states, actions)):
        w = psi[t] - baseline
        if gamma_t_factor:
            w *= gamma ** t
        g += w * score(theta, int(s), int(a))
    return g


# ------------------------------------------------ replays of learning agents


def replay_control(n_states, n_actions, episodes, gamma, alpha, rule="q_learning", mistake=None):
    """Replay tabular Q-learning or SARSA on recorded episodes; returns (Q, Q_seen).

    ``episodes``: list of lists of steps (s, a, r, s_next, terminated); the
    SARSA target uses the action of the next step of the same episode (on a
    truncated last step, which these replays never have, the greedy one).
    ``Q_seen[i][t]`` is the row Q[s_t] the behaviour policy saw when choosing
    a_t (for the exploration test).  ``mistake`` replays a catalog mistake
    instead: "no_gamma", "terminal_bootstrap", "alpha_ignored", "sarsa_max"
    (SARSA with a max), "q_with_next_action" (Q-learning with SARSA's target).
    """
    Q = np.zeros((n_states, n_actions))
    seen = []
    g = 1.0 if mistake == "no_gamma" else gamma
    step = 1.0 if mistake == "alpha_ignored" else alpha
    use_max = (rule == "q_learning") != (mistake in ("sarsa_max", "q_with_next_action"))
    for steps in episodes:
        seen_ep = []
        # SARSA chooses a' before updating Q(s,a); in these replays s' != s, so
        # the order does not change what the behaviour saw.
        for t, (s, a, r, s2, term) in enumerate(steps):
            seen_ep.append(Q[s].copy())
            if term and mistake != "terminal_bootstrap":
                target = r
            elif use_max:
                target = r + g * Q[s2].max()
            else:
                a2 = steps[t + 1][1] if t + 1 < len(steps) else int(np.argmax(Q[s2]))
                target = r + g * Q[s2, a2]
            Q[s, a] += step * (target - Q[s, a])
        seen.append(seen_ep)
    return Q, seen


def replay_reinforce(n_states, n_actions, episodes, gamma, learning_rate, reward_to_go=True, baseline=False,
                     variant=None):
    """Replay REINFORCE on recorded episodes (lists of (s, a, r)); returns (theta, pis_seen).

    ``pis_seen[i]`` is the policy the agent sampled episode i from.  ``variant``
    names a catalog mistake to replay instead ("descent", "baseline_added", ...).
    """
    theta = np.zeros((n_states, n_actions))
    pis = []
    returns: list[float] = []
    for steps in episodes:
        pis.append(softmax(theta))
        s = [x[0] for x in steps]
        a = [x[1] for x in steps]
        r = np.array([x[2] for x in steps], dtype=float)
        b = float(np.mean(returns)) if (baseline and returns) else 0.0
        if variant == "baseline_added":
            b = -b
        rtg = reward_to_go if variant != "reward_to_go_ignored" else (not reward_to_go)
        g = reinforce_gradient(theta, s, a, r, gamma, rtg, b, gamma_t_factor=(variant == "gamma_t"))
        sign = -1.0 if variant == "descent" else 1.0
        theta = theta + sign * learning_rate * g
        returns.append(float(np.sum(r * gamma ** np.arange(len(r)))))
    return theta, pis
