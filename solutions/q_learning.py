"""Control with exploration: Q-learning (off-policy) and SARSA (on-policy).

Conventions
-----------
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces (ours, or Gymnasium's FrozenLake-v1 / CliffWalking-v1 unchanged).  The
  caller seeds it once (``env.reset(seed=...)``); every episode here starts
  with a plain ``env.reset()``.
* ``Q`` is an array (S, A); it starts at 0.  Terminal states are never
  updated, so Q(terminal, .) stays 0.
* ``rng`` is a ``numpy.random.Generator``: the agent's only randomness
  (exploration and tie-breaking).
* Bootstrap on truncation, never on termination: ``terminated`` means s' is
  terminal (its value is 0, the target is r alone); ``truncated`` (a time
  limit) does not, and the target still uses Q(s', .).
* ``episode_returns[i]`` is the undiscounted sum of the rewards of episode i
  (what the agent earned while learning, "online" performance), not the
  lecture's discounted return R(xi).

The math (the lecture's notation)
---------------------------------
Exploration (the lecture's "Exploration policies").  epsilon-greedy: with
probability epsilon an action uniformly at random among all A, else a greedy
action argmax_a Q(s,a) (ties broken uniformly at random, so that an all-zero
Q does not always pick action 0).  Boltzmann (softmax) with inverse
temperature beta: pi(a|s) = exp(beta Q(s,a)) / sum_b exp(beta Q(s,b)),
computed after subtracting max_b beta Q(s,b) so that exp never overflows.

Both algorithms move Q(s,a) towards a bootstrapped target with step alpha:

    delta = target - Q(s,a),    Q(s,a) <- Q(s,a) + alpha delta

* Q-learning (the lecture's; off-policy): target = r + gamma max_a' Q(s',a')
  (r if s' is terminal).  It aims at Q*, the optimal action-value function
  (Q*(s,a) = max over policies of Q_pi(s,a)), whatever the behaviour; a
  policy greedy in Q* is optimal.  For gamma < 1 and bounded rewards,
  Q -> Q* with probability 1 (Watkins & Dayan, 1992) when every pair (s, a)
  is tried infinitely often and the step sizes of each pair satisfy the
  Robbins-Monro conditions sum alpha = inf, sum alpha^2 < inf (e.g.
  alpha = 1/N(s,a)).  At gamma = 1, as on cliff walking, the
  stochastic-shortest-path version applies instead (Tsitsiklis, 1994; Yu &
  Bertsekas, 2013): it also needs a proper policy (one that ends with
  probability 1 from every state) and every improper one to have value
  -infinity somewhere, which holds there since every step costs.  With a
  constant alpha, as the exercises use, Q keeps moving where transitions or
  rewards are random: on slippery FrozenLake4x4-v0 (gamma 0.99), even
  started at Q* itself, one update with alpha = 0.5 can move a Q-value by
  0.26 (Q* itself lies between 0 and 1); on a deterministic task such as
  cliff walking no update moves Q*.
* SARSA (beyond the lecture; on-policy): target = r + gamma Q(s',a') with a'
  the action the behaviour policy actually takes next.  It learns the value
  of the epsilon-greedy policy it follows, exploration included (it
  converges to Q* when epsilon, too, decays to 0 while every pair is still
  tried infinitely often, with Robbins-Monro steps: Singh et al., 2000).

On cliff walking (Sutton & Barto, Example 6.6) this is visible: Q-learning's
greedy path runs along the cliff edge (optimal, but its epsilon-greedy
behaviour falls off now and then), SARSA's goes around, further from the
edge, and SARSA earns more per episode while learning.

The lecture's return has 0 <= gamma < 1; gamma = 1 is allowed here when
every episode ends (cliff walking).

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np

from course_rl.env import discrete_sizes


def epsilon_greedy(q_values, epsilon, rng):
    """An action index: uniform over all actions with probability epsilon, else greedy.

    Greedy ties are broken uniformly at random.  Draws: ``rng.random()`` decides
    explore/exploit, then one ``rng.integers`` picks the action.
    """
    q_values = np.asarray(q_values, dtype=float)
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1]; got {epsilon}")
    ### BEGIN SOLUTION: explore with probability epsilon (uniform over all actions, the greedy ones included),
    ### else exploit; traps: break ties among equal best values at random, and draw in the docstring's order
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values)))
    best_actions = np.flatnonzero(q_values == q_values.max())
    return int(best_actions[rng.integers(len(best_actions))])
    ### END SOLUTION


def boltzmann(q_values, beta, rng):
    """An action index drawn from softmax(beta * q_values), stable for large values."""
    q_values = np.asarray(q_values, dtype=float)
    ### BEGIN SOLUTION: a softmax of beta times the values, sampled once with rng;
    ### trap: exp overflows on large values, and shifting every value by the same constant changes no probability
    z = beta * q_values
    z = z - z.max()  # exp(z) <= 1: no overflow; the shift cancels in the ratio
    p = np.exp(z)
    p /= p.sum()
    return int(rng.choice(len(q_values), p=p))
    ### END SOLUTION


def q_learning_update(Q, s, a, r, s_next, terminated, alpha, gamma):
    """One Q-learning step, in place: target r + gamma max_a' Q(s',a') (r if terminated); returns delta."""
    ### BEGIN SOLUTION: off-policy: the target bootstraps from the best action in the next state,
    ### whatever is taken next; update in place and return the TD error; trap: a terminated step has no future
    target = r if terminated else r + gamma * np.max(Q[s_next])
    delta = target - Q[s, a]
    Q[s, a] += alpha * delta
    return float(delta)
    ### END SOLUTION


def sarsa_update(Q, s, a, r, s_next, a_next, terminated, alpha, gamma):
    """One SARSA step, in place: target r + gamma Q(s',a') (r if terminated); returns delta."""
    ### BEGIN SOLUTION: on-policy: the target bootstraps from the action the behaviour takes next (given),
    ### not the best one; update in place and return the TD error; trap: a terminated step has no future
    target = r if terminated else r + gamma * Q[s_next, a_next]
    delta = target - Q[s, a]
    Q[s, a] += alpha * delta
    return float(delta)
    ### END SOLUTION


def q_learning(env, gamma, alpha, epsilon, num_episodes, rng):
    """Q-learning with epsilon-greedy behaviour: ``(Q, episode_returns)``.

    Q starts at 0.  Each step: a = epsilon_greedy(Q[s]), step, q_learning_update.
    """
    n_states, n_actions = discrete_sizes(env)
    ### BEGIN SOLUTION: from an all-zero Q, per episode: reset, then choose epsilon-greedily, step, update,
    ### and add r to the episode's return, until terminated or truncated
    Q = np.zeros((n_states, n_actions))
    episode_returns = np.zeros(num_episodes)
    for episode in range(num_episodes):
        s, _ = env.reset()
        while True:
            a = epsilon_greedy(Q[s], epsilon, rng)
            s_next, r, terminated, truncated, _ = env.step(a)
            q_learning_update(Q, s, a, r, s_next, terminated, alpha, gamma)
            episode_returns[episode] += r
            if terminated or truncated:
                break
            s = s_next
    return Q, episode_returns
    ### END SOLUTION


def sarsa(env, gamma, alpha, epsilon, num_episodes, rng):
    """SARSA with epsilon-greedy behaviour: ``(Q, episode_returns)``.

    Q starts at 0.  a is chosen before the step; after it, a' = epsilon_greedy(Q[s'])
    (not drawn when s' is terminal), sarsa_update(Q, s, a, r, s', a'), then (s, a) = (s', a').
    """
    n_states, n_actions = discrete_sizes(env)
    ### BEGIN SOLUTION: choose the first action before the first step; after each step choose the next action first,
    ### update with it, then take it; trap: no next action is drawn after a terminal state
    Q = np.zeros((n_states, n_actions))
    episode_returns = np.zeros(num_episodes)
    for episode in range(num_episodes):
        s, _ = env.reset()
        a = epsilon_greedy(Q[s], epsilon, rng)
        while True:
            s_next, r, terminated, truncated, _ = env.step(a)
            # a' is the action the behaviour will really take next (no a' after a terminal state).
            a_next = 0 if terminated else epsilon_greedy(Q[s_next], epsilon, rng)
            sarsa_update(Q, s, a, r, s_next, a_next, terminated, alpha, gamma)
            episode_returns[episode] += r
            if terminated or truncated:
                break
            s, a = s_next, a_next
    return Q, episode_returns
    ### END SOLUTION


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/q_learning.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)

    env = gym.make("course_rl/CliffWalking-v0")   # Sutton & Barto Example 6.6
    env.reset(seed=0)
    rng = np.random.default_rng([0, 1])

    # %% try epsilon_greedy
    draws = [epsilon_greedy(np.array([1.0, 2.0, 2.0, 0.0]), 0.1, rng) for _ in range(2000)]
    print("action counts (two greedy actions, epsilon 0.1):", np.bincount(draws, minlength=4))

    # %% try boltzmann
    draws = [boltzmann(np.array([1000.0, 1001.0]), 1.0, rng) for _ in range(2000)]
    print("counts for Q = [1000, 1001], beta 1:", np.bincount(draws, minlength=2), "(expect about 27% / 73%)")

    # %% try q_learning_update
    Q = np.zeros((2, 2))
    print(q_learning_update(Q, 0, 1, -1.0, 1, False, 0.5, 1.0), Q)

    # %% try sarsa_update
    Q = np.zeros((2, 2))
    print(sarsa_update(Q, 0, 1, -1.0, 1, 0, False, 0.5, 1.0), Q)

    # %% try q_learning
    Q_q, returns_q = q_learning(env, 1.0, 0.5, 0.1, 300, rng)
    print("Q-learning, mean return of the last 50 episodes:", np.mean(returns_q[-50:]))

    # %% try sarsa
    Q_s, returns_s = sarsa(env, 1.0, 0.5, 0.1, 300, rng)
    print("SARSA, mean return of the last 50 episodes:", np.mean(returns_s[-50:]))

    # %% demo
    import matplotlib.pyplot as plt
    window = 10   # each point: the mean return of the `window` episodes ending there
    smooth = lambda x: np.convolve(x, np.ones(window) / window, mode="valid")
    episodes = np.arange(window, len(returns_q) + 1)
    plt.plot(episodes, smooth(returns_s), label="SARSA")
    plt.plot(episodes, smooth(returns_q), label="Q-learning")
    plt.ylim(-150, 0)
    plt.xlabel("episode")
    plt.ylabel(f"return (mean of the last {window} episodes)")
    plt.legend()
    plt.title("Online returns on the cliff (epsilon 0.1, alpha 0.5)")
    plt.show()

    # %% play
    # The grid-world lab on your functions: SARSA or Q-learning with your updates and epsilon_greedy, a step or
    # an episode at a time, with the ε and α sliders. Where the course's reference solutions are present, their
    # run on the same seeds is drawn beside yours: if your epsilon_greedy draws as the docstring says, the two
    # runs agree draw for draw, else the lab says from which step they drew differently.
    # It needs the notebook extra (pip install -e ".[notebook]"); elsewhere the cell says so in one line.
    from course_rl.lab import open_lab
    lab = open_lab(globals(), "q_learning", env_id="CliffWalking-v0")
