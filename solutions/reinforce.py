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
* ``episode_returns[i]`` is the undiscounted sum of the rewards of episode i
  (what the agent earned while learning), not the lecture's discounted R(xi).

The math (the lecture's notation)
---------------------------------
Softmax: the lecture's categorical policy, pi_theta(a|s) = softmax_a of the
logits theta[s, .].  Subtracting max_b theta[s, b] from a row changes nothing
in pi but keeps exp from overflowing.  Its score function is

    d log pi(a|s) / d theta[s', b] = 1[s' = s] (1[b = a] - pi(b|s)),

non-zero only in row s.

The objective is J(theta) = E_xi[R(xi)], the expected discounted return of an
episode xi = (s_0, a_0, r_0, ..., s_{T-1}, a_{T-1}, r_{T-1}) with
R(xi) = sum_t gamma^t r_t (the lecture's return; the PPO tutorial writes
R(tau) = sum_t r_t, undiscounted: the two agree at gamma = 1).  The lecture's log-derivative / score-function /
REINFORCE trick, with grad log p_theta(xi) = sum_t grad log pi(a_t|s_t) (the
dynamics do not depend on theta), gives

    grad J = E_xi[ R(xi) sum_t grad log pi(a_t|s_t) ],

and the lecture's REINFORCE estimates it from one episode by
g = R(xi) sum_t grad log pi(a_t|s_t): an unbiased estimate of grad J for
every gamma.  ``reinforce_gradient`` computes the family

    g = sum_t (Psi_t - b) grad log pi(a_t|s_t)        (no gamma^t in front):

* Psi_t = R(xi) for every t (``reward_to_go=False``, the default): the
  lecture's REINFORCE, unbiased for every gamma.
* Psi_t = R_>=t = sum_{k>=t} gamma^(k-t) r_k (``reward_to_go=True``).  The
  lecture's REINFORCE slide does not use it, but its advantage actor-critic
  slide does: step t weighed by R_>=t(xi) - V_phi(s_t), with no gamma^t in
  front and 0 <= gamma < 1, which is the biased form described here; the PPO
  tutorial's "reward-to-go" trick (its Trick 2) is the same weight.  Rewards
  before t do not depend on a_t, and
  R(xi) = (sum_{k<t} gamma^k r_k) + gamma^t R_>=t, so dropping the past
  leaves gamma^t R_>=t grad log pi(a_t|s_t), with the same expectation and
  usually, not always, a lower variance.  (Not always: two steps, gamma = 1,
  the uniform policy, r_0 = 5 a_0 and r_1 = -5 a_0 + a_1 with actions 0 or 1;
  the total variance of g, summed over its entries, is 0.44 with the whole
  return and 5.44 with reward-to-go, because R(xi) = a_1 is small while
  r_1 alone is not.)  Without the gamma^t in front the estimate is unbiased
  for gamma = 1 only; for gamma < 1 it is biased (the lecture's actor-critic
  slide, the PPO tutorial, and most code).  The unbiased reward-to-go form
  would be sum_t gamma^t (R_>=t - b) grad log pi(a_t|s_t); it is not the one
  asked here.
* b, a baseline that does not depend on a_t or on anything after it (it may
  depend on s_t and on the past), keeps the expectation for every gamma,
  since E[grad log pi(a|s)] = sum_a grad pi(a|s) = 0, and can lower the
  variance.

What the biased form estimates, for 0 < gamma < 1.  Its expectation is
sum_s d(s) sum_a pi(a|s) Q_pi(s,a) grad log pi(a|s), with d(s) the expected
number of visits to s in an episode, while grad J is the same sum with the
discounted visits d_gamma(s) = sum_t gamma^t P(s_t = s) (the policy gradient
theorem).  With this tabular softmax the term of state s lives in row s
alone, so row s of the biased expectation is row s of grad J times
d(s) / d_gamma(s) >= 1: each state's row scaled by its own positive factor.
It is still an ascent direction (its inner product with grad J is positive
unless grad J = 0) with the same stationary points.  With function
approximation (parameters shared by several states) the rows mix and this
is lost: the biased direction can point downhill.  (The course's own tests
check all of this by enumerating every episode of a small MDP, against
finite differences of the exact J.)

``reinforce`` performs gradient *ascent*, one step per episode:
theta <- theta + learning_rate * g, from theta = 0 (the uniform policy).  With
``baseline=True`` b is the mean of the discounted returns R(xi) of all earlier
episodes (0 for the first one): the PPO tutorial's baseline b = E[R(tau)]
estimated from the past (with the discounted R(xi) here), beyond the
lecture, whose actor-critic subtracts a learned V_phi(s_t) instead.

Why the defaults are ``reward_to_go=False`` and ``baseline=False``: called
with its defaults, ``reinforce`` is the lecture's REINFORCE,
g = R(xi) sum_t grad log pi(a_t|s_t); each trick is a switch you turn on.

The lecture's return has 0 <= gamma < 1; gamma = 1 is allowed here on
episodic tasks whose episodes end with probability 1 (the return stays
finite).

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
    ### BEGIN SOLUTION: row by row: shift the logits by the row's largest one before exponentiating (same probabilities,
    ### no overflow), then normalise
    z = theta - theta.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)
    ### END SOLUTION


def log_policy_gradient(theta, s, a):
    """grad_theta log pi(a|s), an (S, A) array: row s is onehot(a) - pi(.|s), other rows 0."""
    theta = np.asarray(theta, dtype=float)
    ### BEGIN SOLUTION: differentiate log pi(a|s) by hand: only the logits of row s move pi(.|s),
    ### so every other row of the gradient is zero
    grad = np.zeros_like(theta)
    grad[s] = -softmax_policy(theta)[s]
    grad[s, a] += 1.0
    return grad
    ### END SOLUTION


def reinforce_gradient(theta, states, actions, rewards, gamma, reward_to_go=False, baseline=0.0):
    """One-episode estimate g = sum_t (Psi_t - b) grad log pi(a_t|s_t), shape (S, A).

    Psi_t = R(xi) for every t (the default: the lecture's REINFORCE), or
    R_>=t (the discounted reward-to-go) if ``reward_to_go``; b = ``baseline``;
    no gamma^t factor.
    """
    theta = np.asarray(theta, dtype=float)
    states = np.asarray(states, dtype=int)
    actions = np.asarray(actions, dtype=int)
    rewards = np.asarray(rewards, dtype=float)
    if not (states.shape == actions.shape == rewards.shape) or states.ndim != 1:
        raise ValueError(
            "states, actions and rewards must be 1-D of one length; "
            f"got {states.shape}, {actions.shape}, {rewards.shape}"
        )
    ### BEGIN SOLUTION: every R_>=t in one backward pass; Psi_t is R_>=t or the whole return R(xi) at every t;
    ### weigh each step's score by Psi_t - b, with no gamma^t in front; a state visited twice gets both terms added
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


def reinforce(env, gamma, learning_rate, num_episodes, rng, reward_to_go=False, baseline=False):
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
    ### BEGIN SOLUTION: from all-zero logits (the uniform policy), per episode: roll it out with the current policy
    ### (theta fixed meanwhile, actions drawn as the conventions say), then one ascent step;
    ### the baseline is the mean discounted return of the earlier episodes only; record the undiscounted return
    theta = np.zeros((n_states, n_actions))
    episode_returns = np.zeros(num_episodes)
    mean_return = 0.0  # running mean of R(xi) over earlier episodes: the baseline
    for episode in range(num_episodes):
        pi = softmax_policy(theta)
        states, actions, rewards = [], [], []
        s, _ = env.reset()
        while True:
            a = int(rng.choice(n_actions, p=pi[s]))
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


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/reinforce.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)
    from course_rl.envs import make_mdp

    mdp = make_mdp("LectureCommute-v0")   # the lecture's commute: routes 1/3 to work, 2/4 home; reward = -minutes
    env = gym.make("course_rl/LectureCommute-v0")
    env.reset(seed=0)
    rng = np.random.default_rng([0, 1])

    # %% try softmax_policy
    print(softmax_policy(np.array([[0.0, 1.0, 1000.0], [0.0, 0.0, 0.0]])))   # no overflow

    # %% try log_policy_gradient
    print(log_policy_gradient(np.zeros((2, 3)), 0, 2))   # row 0: 1[b = a] - 1/3

    # %% try reinforce_gradient
    # The lecture's day 1: route 1 to work (40 minutes), route 2 home (10 minutes).
    g = reinforce_gradient(np.zeros((mdp.n_states, mdp.n_actions)), np.array([0, 1]), np.array([0, 0]),
                           np.array([-40.0, -10.0]), 1.0)
    print(g)

    # %% try reinforce
    theta, returns = reinforce(env, 1.0, 0.001, 300, rng)
    print("mean return, first / last 50 episodes:", np.mean(returns[:50]), np.mean(returns[-50:]))

    # %% demo
    import matplotlib.pyplot as plt
    window = 20   # each point: the mean return of the `window` episodes ending there
    plt.plot(np.arange(window, len(returns) + 1), np.convolve(returns, np.ones(window) / window, mode="valid"))
    plt.xlabel("episode")
    plt.ylabel(f"return (mean of the last {window} episodes)")
    plt.title("Your REINFORCE on the lecture's commute")
    plt.show()
    print(np.round(softmax_policy(theta), 2))
