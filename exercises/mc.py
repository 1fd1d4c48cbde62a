"""Monte Carlo policy evaluation: estimate V_pi from sampled episodes, no model.

Conventions
-----------
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces (ours, or Gymnasium's FrozenLake-v1 / CliffWalking-v1 unchanged).  The
  caller seeds it once (``env.reset(seed=...)``); every episode here starts
  with a plain ``env.reset()``, so a seeded env gives a reproducible stream.
* ``policy`` is an array (S, A), ``policy[s, a] = pi(a|s)``; ``V`` is (S,).
* ``rng`` is a ``numpy.random.Generator``: the agent's only randomness (the
  action draws).  Never the global ``np.random`` or ``random``.
* An episode ends when ``env.step`` says ``terminated`` (a terminal state: its
  value is 0) or ``truncated`` (a time limit), or after ``max_steps`` steps.
  A cut episode (truncated, or stopped by ``max_steps``) has returns that stop
  at the cut: Monte Carlo then estimates the expected *truncated* return, not
  V_pi, wherever cuts happen.  TD(0) (``td.py``) bootstraps from V(s') at a
  truncation instead, and so still aims at V_pi.
* Terminal states are never updated, so they keep V = 0; so do states no
  episode visits.

The math (the lecture's notation)
---------------------------------
An episode xi = (s_0, a_0, r_0, s_1, a_1, r_1, ..., s_{T-1}, a_{T-1}, r_{T-1})
has the discounted reward-to-go from each time t

    R_>=t = sum_{k=0}^{T-1-t} gamma^k r_{t+k},      R_>=t = r_t + gamma R_>=t+1,

(computed backwards from R_>=T = 0 in one pass), and R(xi) = R_>=0.  Since
V_pi(s) = E_pi[R_>=t | s_t = s], Monte Carlo moves V(s_t) towards the
R_>=t observed in s.  The lecture's "version 2" updates V(s_t) -> R_>=t for
all t >= 0: every visit counts.  Here, after each episode, for
t = 0, 1, ..., T-1 in that order:

* every-visit (``first_visit=False``, the lecture's version 2): every t
  counts.  The returns of one episode from repeated visits of a state are
  dependent (they share the rest of the episode), so the sample average is
  biased after finitely many episodes but consistent: it converges to V_pi(s)
  as the number of episodes grows (Singh & Sutton, 1996).  For example, a
  state that repeats itself with probability 1/2, reward 1 per step and
  gamma = 1, has V = 2, while the every-visit average from one episode has
  expectation 1.5;
* first-visit (``first_visit=True``, the default; beyond the lecture): only
  the first t with s_t = s in the episode counts, so the samples of one
  state are i.i.d. across episodes: the sample average is unbiased and
  converges to V_pi(s) (law of large numbers).  Same limit, one sample per
  episode and state.  The lecture's "the MC estimator is unbiased" is about
  R(xi) as an estimate of J_pi or V_pi(s_0), one return per episode from its
  start: the first visit of s_0, which first-visit MC extends to every state;
* sample average (``alpha=None``, the default; beyond the lecture, whose MC
  rule is the constant step below): N(s) += 1; V(s) += (R_>=t - V(s)) / N(s),
  which is exactly the running mean of the returns seen so far;
* constant step (``alpha``, the lecture's learning rate):
  V(s) += alpha (R_>=t - V(s)), an exponentially weighted mean that forgets
  old episodes (useful when pi changes); where the returns vary it keeps
  fluctuating around V_pi instead of converging (step sizes with
  sum alpha = inf and sum alpha^2 < inf, such as 1/N(s), converge).

The lecture's return has 0 <= gamma < 1; gamma = 1 is allowed here when
every episode ends (the random walk, cliff walking).

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np


def _check_policy_for_env(env, policy) -> np.ndarray:
    """``policy`` as a float (S, A) array matching the env's spaces, or ValueError."""
    n_states, n_actions = int(env.observation_space.n), int(env.action_space.n)
    policy = np.asarray(policy, dtype=float)
    if policy.shape != (n_states, n_actions):
        raise ValueError(f"policy must have shape (S, A) = {(n_states, n_actions)} for this env; got {policy.shape}")
    if not np.all(np.isfinite(policy)) or (policy < 0).any() or not np.allclose(policy.sum(axis=1), 1.0, atol=1e-8):
        raise ValueError("policy rows must be probability distributions pi(.|s) (non-negative, summing to 1)")
    return policy


def discounted_returns(rewards, gamma):
    """R_>=t = sum_k gamma^k r_{t+k} for every t, as a float array of len(rewards).

    One backward pass: R_>=T-1 = r_{T-1}, R_>=t = r_t + gamma R_>=t+1.
    """
    rewards = np.asarray(rewards, dtype=float)
    if rewards.ndim != 1:
        raise ValueError(f"rewards must be a 1-D sequence; got shape {rewards.shape}")
    raise NotImplementedError(
        "discounted_returns: work backwards from the last reward: each R_>=t is r_t plus gamma times the one after it"
    )


def generate_episode(env, policy, rng, max_steps=None):
    """Run one episode of ``policy``: ``(states, actions, rewards)``, arrays of one length T.

    Starts with ``env.reset()``; at each step draws a_t ~ pi(.|s_t) with
    ``rng.choice(A, p=policy[s_t])``, records (s_t, a_t, r_t) and stops when the
    env says ``terminated`` or ``truncated``, or after ``max_steps`` steps.
    The terminal state itself is not recorded (nothing happens there).
    """
    policy = _check_policy_for_env(env, policy)
    if max_steps is not None and max_steps < 0:
        raise ValueError(f"max_steps must be None or >= 0; got {max_steps}")
    n_actions = policy.shape[1]
    raise NotImplementedError(
        "generate_episode: reset once, then draw each action from rng with the current state's row of the policy (as "
        "the docstring says) and record (s, a, r) until terminated, truncated or max_steps; the state reached last is "
        "not recorded"
    )


def mc_policy_evaluation(env, policy, gamma, num_episodes, rng, first_visit=True, alpha=None):
    """Monte Carlo estimate of V_pi from ``num_episodes`` episodes, first- or every-visit.

    ``first_visit=False`` is the lecture's version 2 (every visit);
    ``first_visit=True`` (the default) keeps only each state's first visit.
    After each episode, for t = 0..T-1 in order (first visits only if
    ``first_visit``): with ``alpha=None`` the sample average
    V(s_t) += (R_>=t - V(s_t)) / N(s_t), else V(s_t) += alpha (R_>=t - V(s_t)).
    Unvisited states keep V = 0.

    The order is part of the contract: with a constant ``alpha`` and
    every-visit updates, a state met twice in one episode ends with another
    value if its updates run backwards, t = T-1..0, as in Sutton & Barto's
    pseudocode (whose loop runs backwards to accumulate the return).  Compute
    all the R_>=t first (``discounted_returns``), then update forwards; the
    grader checks this order exactly.
    """
    policy = _check_policy_for_env(env, policy)
    if num_episodes < 0:
        raise ValueError(f"num_episodes must be >= 0; got {num_episodes}")
    raise NotImplementedError(
        "mc_policy_evaluation: per episode: its returns R_>=t, then move each visited state's V towards them in time "
        "order (only a state's first visit if first_visit), by the sample-average step 1/N(s) or by alpha"
    )


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/mc.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)
    from course_rl.envs import make_mdp
    from course_rl.policies import uniform_random

    mdp = make_mdp("RandomWalk-v0")     # Sutton & Barto Example 6.2: states A..E between two ends
    policy = uniform_random(mdp.n_states, mdp.n_actions)
    # The true values under the uniform policy are 1/6, ..., 5/6 for A..E (Sutton & Barto, Example 6.2).
    true_values = np.array([0, 1, 2, 3, 4, 5, 0]) / 6
    env = gym.make("course_rl/RandomWalk-v0")
    env.reset(seed=0)                   # the caller seeds the env once
    rng = np.random.default_rng([0, 1]) # the agent's own stream (not the env's seed)

    # %% try discounted_returns
    print(discounted_returns(np.array([0.0, 0.0, 1.0]), 0.9))   # by hand: [0.81, 0.9, 1.0]

    # %% try generate_episode
    states, actions, rewards = generate_episode(env, policy, rng)
    print("states ", [mdp.state_names[s] for s in states])
    print("actions", [mdp.action_names[a] for a in actions])
    print("rewards", rewards)

    # %% try mc_policy_evaluation
    V_mc = mc_policy_evaluation(env, policy, 1.0, 300, rng)
    for s in range(1, 6):
        print(f"{mdp.state_names[s]}: MC {V_mc[s]:.3f}   true {true_values[s]:.3f}")

    # %% demo
    import matplotlib.pyplot as plt
    env.reset(seed=1)
    for n in [1, 10, 100, 1000]:
        V = mc_policy_evaluation(env, policy, 1.0, n, rng)
        plt.plot(range(1, 6), V[1:6], marker="o", label=f"after {n} episode{'s' if n > 1 else ''}")
    plt.plot(range(1, 6), true_values[1:6], "k--", label="true V (1/6 ... 5/6)")
    plt.xticks(range(1, 6), mdp.state_names[1:6])
    plt.xlabel("state")
    plt.ylabel("V(s), estimated")
    plt.legend()
    plt.title("Your MC estimates on the random walk")
    plt.show()
