"""Temporal-difference learning: TD(0) policy evaluation, updating after every step.

Conventions
-----------
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces (ours, or Gymnasium's FrozenLake-v1 / CliffWalking-v1 unchanged).  The
  caller seeds it once (``env.reset(seed=...)``); every episode here starts
  with a plain ``env.reset()``.
* ``policy`` is an array (S, A), ``policy[s, a] = pi(a|s)``; ``V`` is (S,).
* ``rng`` is a ``numpy.random.Generator``: the agent's only randomness (the
  action draws, a_t = ``rng.choice(A, p=policy[s_t])``).
* Bootstrap on truncation, never on termination: ``terminated`` means s' is
  terminal and V(s') = 0, so the target is r alone; ``truncated`` (a time
  limit) says nothing about s', so the target still uses V(s').
* Terminal states are never updated: they keep V = 0.

The math (the lecture's notation)
---------------------------------
Monte Carlo moves V(s_t) towards the sampled return R_>=t, which needs the end
of the episode.  TD(0), the lecture's "DP + MC", replaces R_>=t by the
one-step *bootstrapped* target

    r_t + gamma V(s_{t+1})        (just r_t if s_{t+1} is terminal),

an unbiased estimate of V_pi(s_t) once V = V_pi, since
V_pi(s) = E_pi[r_t + gamma V_pi(s_{t+1}) | s_t = s] (the value recursion).  With
the TD error

    delta_t = r_t + gamma V(s_{t+1}) - V(s_t),

the update is V(s_t) <- V(s_t) + alpha delta_t, done online after every step.
With a constant alpha, V keeps fluctuating around V_pi where transitions or
rewards are random (variance of order alpha); step sizes with
sum alpha = inf and sum alpha^2 < inf (the Robbins-Monro conditions, e.g.
alpha = 1/N(s)) converge to V_pi, with every state visited infinitely often.

Where episodes are cut by a time limit, Monte Carlo's returns stop at the cut
(it estimates a truncated return), while TD(0) bootstraps from V(s') at the
cut and still aims at V_pi.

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


def td0_update(V, s, r, s_next, terminated, alpha, gamma):
    """One TD(0) step, in place: V[s] += alpha * delta; returns delta.

        delta = r + gamma V(s_next) - V(s)      (delta = r - V(s) if terminated)
    """
    raise NotImplementedError(
        "td0_update: move V(s) a step alpha towards the one-step bootstrapped target, in place, and return the TD "
        "error; trap: a terminated step has no next state to bootstrap from (its value is 0)"
    )


def td0_policy_evaluation(env, policy, gamma, alpha, num_episodes, rng):
    """TD(0) estimate of V_pi from ``num_episodes`` episodes, starting from V = 0.

    Each episode: s = env.reset(); repeat a ~ pi(.|s) (``rng.choice``), step,
    ``td0_update``, until terminated or truncated.
    """
    policy = _check_policy_for_env(env, policy)
    if num_episodes < 0:
        raise ValueError(f"num_episodes must be >= 0; got {num_episodes}")
    n_actions = policy.shape[1]
    raise NotImplementedError(
        "td0_policy_evaluation: from an all-zero V, per episode: reset, then act with the policy (one draw from rng "
        "per step, as the conventions say), step, and update after every step, not at the episode's end, until "
        "terminated or truncated"
    )


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/td.py`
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
    env.reset(seed=0)
    rng = np.random.default_rng([0, 1])

    # %% try td0_update
    V = np.zeros(3)
    delta = td0_update(V, 0, 1.0, 1, False, 0.5, 0.9)   # target 1 + 0.9 * 0, so delta = 1 and V[0] = 0.5
    print(delta, V)

    # %% try td0_policy_evaluation
    V_td = td0_policy_evaluation(env, policy, 1.0, 0.1, 300, rng)
    for s in range(1, 6):
        print(f"{mdp.state_names[s]}: TD(0) {V_td[s]:.3f}   true {true_values[s]:.3f}")

    # %% demo
    import matplotlib.pyplot as plt
    env.reset(seed=1)
    for n in [1, 10, 100]:
        V = td0_policy_evaluation(env, policy, 1.0, 0.1, n, rng)
        plt.plot(range(1, 6), V[1:6], marker="o", label=f"after {n} episode{'s' if n > 1 else ''}")
    plt.plot(range(1, 6), true_values[1:6], "k--", label="true V (1/6 ... 5/6)")
    plt.xticks(range(1, 6), mdp.state_names[1:6])
    plt.xlabel("state")
    plt.ylabel("V(s), estimated")
    plt.legend()
    plt.title("Your TD(0) estimates on the random walk (alpha 0.1)")
    plt.show()

    # %% play
    # The grid-world lab on your functions: TD(0) with your td0_update, a step or an episode at a time, on the
    # policy drawn; edit the grid with the mouse. Where the course's reference solutions are present, their run
    # on the same draws is drawn beside yours and the cells that differ outlined.
    # It needs the notebook extra (pip install -e ".[notebook]"); elsewhere the cell says so in one line.
    from course_rl.lab import open_lab
    lab = open_lab(globals(), "td", env_id="PolicyEvaluation-v0", algorithm="td0")
