# CORRECT VARIANT (tests/correct_variants/make_variants.py): other sampling, same contract.
"""Policy gradient: REINFORCE with a tabular softmax policy.

Conventions
-----------
* ``theta`` is an array (S, A) of logits; the policy is
  pi_theta(a|s) = exp(theta[s, a]) / sum_b exp(theta[s, b]).
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces; the caller seeds it once, every episode starts with ``env.reset()``.
* ``rng`` is a ``numpy.random.Generator``: the agent's only randomness (the
  action draws a_t = ``rng.choice(A, p=pi_theta(.|s_t))``).
* ``states, actions, rewards`` are one episode, arrays of one length T
  (as returned by ``mc.generate_episode``).
* ``episode_returns[i]`` is the undiscounted sum of the rewards of episode i.

The math (the lecture's notation)
---------------------------------
Softmax. Subtracting max_b theta[s, b] from a row changes nothing in pi but
keeps exp from overflowing.  Its score function is

    d log pi(a|s) / d theta[s', b] = 1[s' = s] (1[b = a] - pi(b|s)),

non-zero only in row s.

The objective is J(theta) = E_xi[R(xi)], the expected discounted return of an
episode xi = (s_0, a_0, r_0, ..., s_{T-1}, a_{T-1}, r_{T-1}) with
R(xi) = sum_t gamma^t r_t.  The likelihood-ratio trick gives

    grad J = E_xi[ sum_t Psi_t grad log pi(a_t|s_t) ],

estimated from one episode by the lecture's form (no gamma^t factor in front):

    g = sum_t (Psi_t - b) grad log pi(a_t|s_t),

* Psi_t = R(xi) for every t (``reward_to_go=False``): unbiased for gamma = 1;
* Psi_t = R_>=t = sum_{k>=t} gamma^(k-t) r_k (``reward_to_go=True``): rewards
  before t do not depend on a_t, so dropping them keeps the expectation and
  lowers the variance;
* b, a baseline that does not depend on a_t, keeps the expectation since
  E[grad log pi(a|s)] = sum_a grad pi(a|s) = 0, and can lower the variance.

For gamma = 1 both forms are unbiased estimates of grad J.  For gamma < 1 the
exact gradient of J carries a factor gamma^t on each term; the lecture (and
most code) leaves it out, which estimates a slightly different direction that
still improves the policy in practice.

``reinforce`` performs gradient *ascent*, one step per episode:
theta <- theta + learning_rate * g, from theta = 0 (the uniform policy).  With
``baseline=True`` b is the mean of the discounted returns R(xi) of all earlier
episodes (0 for the first one).

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np


def softmax_policy(theta):
    """pi(a|s) = exp(theta[s,a]) / sum_b exp(theta[s,b]) as an (S, A) array, stable for large logits."""
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 2:
        raise ValueError(f"theta must have shape (S, A); got {theta.shape}")
    ### BEGIN SOLUTION: subtract each row's max, exponentiate, divide by the row sums
    z = theta - theta.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)
    ### END SOLUTION


def log_policy_gradient(theta, s, a):
    """grad_theta log pi(a|s), an (S, A) array: row s is onehot(a) - pi(.|s), other rows 0."""
    theta = np.asarray(theta, dtype=float)
    ### BEGIN SOLUTION: zeros like theta; row s = -softmax_policy(theta)[s], then add 1 at [s, a]
    grad = np.zeros_like(theta)
    grad[s] = -softmax_policy(theta)[s]
    grad[s, a] += 1.0
    return grad
    ### END SOLUTION


def reinforce_gradient(theta, states, actions, rewards, gamma, reward_to_go=True, baseline=0.0):
    """One-episode estimate g = sum_t (Psi_t - b) grad log pi(a_t|s_t), shape (S, A).

    Psi_t = R_>=t (discounted reward-to-go) if ``reward_to_go`` else R(xi) for
    every t; b = ``baseline``; no gamma^t factor.
    """
    theta = np.asarray(theta, dtype=float)
    states = np.asarray(states, dtype=int)
    actions = np.asarray(actions, dtype=int)
    rewards = np.asarray(rewards, dtype=float)
    if not (states.shape == actions.shape == rewards.shape) or states.ndim != 1:
        raise ValueError(
            f"states, actions and rewards must be 1-D of one length; got {states.shape}, {actions.shape}, {rewards.shape}"
        )
    ### BEGIN SOLUTION: G_t = discounted reward-to-go (backwards pass); Psi = G or G[0] for all t; g = sum_t (Psi_t - baseline) * log_policy_gradient(theta, s_t, a_t)
    reward_to_go_values = np.zeros(len(rewards))
    future = 0.0
    for t in reversed(range(len(rewards))):
        future = rewards[t] + gamma * future
        reward_to_go_values[t] = future
    if reward_to_go:
        psi = reward_to_go_values
    else:
        psi = np.full(len(rewards), reward_to_go_values[0] if len(rewards) else 0.0)
    weights = psi - baseline
    # sum_t w_t (onehot(a_t) - pi(.|s_t)) in row s_t, vectorised: np.add.at accumulates
    # repeated visits of the same state (a plain g[states] += ... would keep only one).
    pi = softmax_policy(theta)
    g = np.zeros_like(theta)
    np.add.at(g, states, -weights[:, None] * pi[states])
    np.add.at(g, (states, actions), weights)
    return g
    ### END SOLUTION


def reinforce(env, gamma, learning_rate, num_episodes, rng, reward_to_go=True, baseline=False):
    """REINFORCE: ``(theta, episode_returns)`` after ``num_episodes`` gradient-ascent steps.

    theta starts at 0.  Per episode: sample it with pi_theta (theta fixed during
    the episode), g = reinforce_gradient(..., baseline=b), theta += learning_rate * g.
    With ``baseline=True``, b = mean of the discounted returns R(xi) of the
    earlier episodes (0 for the first); else b = 0.
    """
    try:
        n_states, n_actions = int(env.observation_space.n), int(env.action_space.n)
    except AttributeError:
        raise ValueError("env must have Discrete observation and action spaces") from None
    ### BEGIN SOLUTION: theta = 0; per episode: pi = softmax_policy(theta), run the episode drawing a = rng.choice(n_actions, p=pi[s]), g = reinforce_gradient(...), theta += learning_rate * g; update the running mean of R(xi)
    theta = np.zeros((n_states, n_actions))
    episode_returns = np.zeros(num_episodes)
    mean_return = 0.0  # running mean of R(xi) over earlier episodes: the baseline
    for episode in range(num_episodes):
        pi = softmax_policy(theta)
        states, actions, rewards = [], [], []
        s, _ = env.reset()
        while True:
            a = int(min(np.searchsorted(np.cumsum(pi[s]), rng.random() * np.sum(pi[s]), side='right'), n_actions - 1))
            s_next, r, terminated, truncated, _ = env.step(a)
            states.append(s)
            actions.append(a)
            rewards.append(r)
            if terminated or truncated:
                break
            s = s_next
        b = mean_return if baseline else 0.0
        theta += learning_rate * reinforce_gradient(theta, states, actions, rewards, gamma, reward_to_go, b)
        episode_returns[episode] = np.sum(rewards)
        discounted_return = np.sum(np.asarray(rewards) * gamma ** np.arange(len(rewards)))
        mean_return += (discounted_return - mean_return) / (episode + 1)
    return theta, episode_returns
    ### END SOLUTION
