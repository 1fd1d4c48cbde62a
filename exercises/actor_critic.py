"""Actor-critic: advantages, TD errors, GAE and the advantage actor-critic (A2C).

Conventions
-----------
* ``theta`` is an array (S, A) of logits (the actor); the policy is the
  tabular softmax of ``reinforce``: pi_theta(a|s) = exp(theta[s, a]) /
  sum_b exp(theta[s, b]) (shift each row by its maximum before exp).
* ``V`` is an array (S,): the critic, a table of state values.
* ``states, rewards, next_states, terminated`` are the steps of one episode
  (or a batch of steps), arrays of one length T; ``terminated[t]`` is True
  when s'_t = ``next_states[t]`` is terminal.  An episode cut by a time limit
  ends with ``terminated`` False: its last s' is not terminal, its value
  still counts.
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces; the caller seeds it once, every episode starts with ``env.reset()``.
* ``rng`` is a ``numpy.random.Generator``: the agent's only randomness (the
  action draws a_t = ``rng.choice(A, p=pi_theta(.|s_t))``).
* ``episode_returns[i]`` is the undiscounted sum of the rewards of episode i.

The math (the lecture's notation and the PPO tutorial's trick 3)
---------------------------------------------------------------
REINFORCE weighs each score grad log pi(a_t|s_t) by a return: the whole
R(xi), or the reward-to-go R_>=t = sum_{k>=t} gamma^(k-t) r_k, minus a
baseline b.  All have high variance.  The tutorial's actor-critic replaces
R_>=t by its expectation Q_pi(s_t, a_t) = E[R_>=t | s_t, a_t] and the
baseline by V_pi(s_t) = E[R_>=t | s_t] = sum_a pi(a|s_t) Q_pi(s_t, a): the
weight is the advantage

    A_pi(s, a) = Q_pi(s, a) - V_pi(s)        ("benefit of counterfactual a"),

and sum_a pi(a|s) A_pi(s, a) = 0 (``advantages_from_q``; the tutorial's
table: Q - E_a[Q] = A).  With Q_pi(s_t, a_t) = E[r_t + gamma V_pi(s_{t+1})],
one step of experience estimates it by the TD error

    delta_t = r_t + gamma V(s_{t+1}) - V(s_t),   V(s_{t+1}) = 0 if s_{t+1} is terminal

(``td_errors``), so the tutorial "just needs to train V".  Between the one-step
delta_t (low variance, biased by V's errors) and the Monte Carlo R_>=t - V(s_t)
(unbiased, high variance), the generalised advantage estimate (GAE-lambda,
trick 6) mixes every n-step estimate with weights lambda^(n-1):

    A_hat_t = sum_{k=0}^{T-1-t} (gamma lambda)^k delta_{t+k} = delta_t + gamma lambda A_hat_{t+1}

(``gae``).  lambda = 0 gives delta_t; lambda = 1 on an episode that ends in a
terminal state gives R_>=t - V(s_t), whatever V (the sum telescopes).

The critic is fitted by regression, the tutorial's
phi' = argmin (1/NT) sum_n sum_t (V_phi(s_t) - R_>=t)^2.  For a table the
least-squares fit sets V(s) to the mean of the targets at the visits of s;
``fit_critic`` moves V(s) a fraction ``learning_rate`` of the way there
(learning_rate = 1: the least-squares fit itself; unvisited states keep
their value).

``a2c`` is the lecture's advantage actor-critic, one batch of episodes per
update: collect N episodes with pi_theta, take the advantages A_hat_t by GAE
from the critic of *before* this batch, ascend

    theta <- theta + learning_rate * (1/N) sum_n sum_t A_hat_t grad log pi(a_t|s_t),

(the tutorial's sum over steps, averaged over the N episodes), then fit V to
the discounted rewards-to-go R_>=t = sum_{k=t}^{T-1} gamma^(k-t) r_k.  When an
episode was cut by a time limit (truncated) its future is not zero: its R_>=t
gets gamma^(T-t) V(s_T) added, V the critic before the batch (the same V
that bootstraps its last TD error); a terminated episode adds nothing.

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np


def _steps(*arrays, names):
    """The arrays of one batch of steps, checked to be 1-D and of one length (a clear error otherwise)."""
    shapes = [np.shape(x) for x in arrays]
    if any(len(shape) != 1 for shape in shapes) or len(set(shapes)) != 1:
        raise ValueError(f"{', '.join(names)} must be 1-D of one length; got shapes {', '.join(map(str, shapes))}")


def _state_indices(states, V, name="states"):
    """``states`` as ints, each a valid index of V (a clear error otherwise)."""
    states = np.asarray(states, dtype=int)
    if states.size and (states.min() < 0 or states.max() >= len(V)):
        raise ValueError(f"{name} must be states 0..{len(V) - 1} (V has {len(V)} entries); got {states.tolist()}")
    return states


def advantages_from_q(Q, policy):
    """A(s, a) = Q(s, a) - V(s) with V(s) = sum_a pi(a|s) Q(s, a); an (S, A) array, Q and policy unchanged."""
    Q = np.asarray(Q, dtype=float)
    policy = np.asarray(policy, dtype=float)
    if Q.ndim != 2 or Q.shape != policy.shape:
        raise ValueError(f"Q and policy must both have shape (S, A); got {Q.shape} and {policy.shape}")
    raise NotImplementedError(
        "advantages_from_q: the value of a state is the policy's average of its row of Q (weighted by pi(a|s), not a "
        "plain mean); subtract it from every entry of that row"
    )


def td_errors(V, states, rewards, next_states, terminated, gamma):
    """delta_t = r_t + gamma V(s'_t) - V(s_t), with V(s'_t) counted as 0 when terminated[t]; an array (T,).

    V is not changed (it is read at s_t and s'_t only).
    """
    V = np.asarray(V, dtype=float)
    _steps(states, rewards, next_states, terminated, names=("states", "rewards", "next_states", "terminated"))
    states, next_states = _state_indices(states, V), _state_indices(next_states, V, "next_states")
    rewards, terminated = np.asarray(rewards, dtype=float), np.asarray(terminated, dtype=bool)
    raise NotImplementedError(
        "td_errors: one step of look-ahead per t: the reward plus the discounted value of s'_t, but only where s'_t is "
        "not terminal (whatever V holds there), minus the value of s_t"
    )


def gae(deltas, gamma, lam):
    """A_hat_t = sum_k (gamma lam)^k delta_{t+k} for one episode's TD errors; an array (T,) (empty for T = 0).

    lam = 0: the TD errors themselves; lam = 1 on a terminated episode: R_>=t - V(s_t).
    """
    deltas = np.asarray(deltas, dtype=float)
    if deltas.ndim != 1:
        raise ValueError(f"deltas must be 1-D (one episode); got shape {deltas.shape}")
    raise NotImplementedError(
        "gae: the sum looks forward in time, so run backwards from the last step: each step's advantage is its TD "
        "error plus gamma times lam times the next step's (nothing after the end)"
    )


def fit_critic(V, states, targets, learning_rate=1.0):
    """V_new (S,): V(s) += learning_rate * mean over the visits of s in ``states`` of (target - V(s)).

    Unvisited states keep their value; learning_rate = 1 sets each visited V(s)
    to the mean of its targets (the least-squares fit).  V itself is not changed.
    """
    V = np.asarray(V, dtype=float)
    _steps(states, targets, names=("states", "targets"))
    states, targets = _state_indices(states, V), np.asarray(targets, dtype=float)
    raise NotImplementedError(
        "fit_critic: per state: count its visits and add up its targets (a state can appear many times); move only the "
        "visited states, by the mean error of their visits, into a new array"
    )


def a2c(env, gamma, learning_rate, critic_learning_rate, num_iterations, episodes_per_iteration, rng, lam=0.0):
    """A2C: ``(theta, V, episode_returns)`` after ``num_iterations`` batches of ``episodes_per_iteration`` episodes.

    theta = 0 (the uniform policy) and V = 0 at the start.  Per iteration:
    pi = softmax of theta (fixed for the whole batch); N episodes, each from
    env.reset() until terminated or truncated, a_t = rng.choice(A, p=pi[s_t]);
    per episode A_hat = gae(td_errors(V, ...), gamma, lam) with V the critic
    before this iteration (a truncated episode's last step bootstraps from V);
    theta += learning_rate * (1/N) sum over the batch of A_hat_t grad log
    pi(a_t|s_t); then V = fit_critic(V, every state of the batch, its discounted
    reward-to-go R_>=t (plus gamma^(T-t) V(s_T) if the episode was truncated),
    critic_learning_rate).  ``episode_returns`` has num_iterations * N entries.
    """
    try:
        n_states, n_actions = int(env.observation_space.n), int(env.action_space.n)
    except AttributeError:
        raise ValueError("env must have Discrete observation and action spaces") from None
    for name, count, least in (("num_iterations", num_iterations, 0),
                               ("episodes_per_iteration", episodes_per_iteration, 1)):
        if not isinstance(count, (int, np.integer)) or count < least:
            raise ValueError(f"{name} must be an int >= {least}; got {count!r}")
    raise NotImplementedError(
        "a2c: per iteration: the softmax policy of theta (shift each row by its maximum), a batch of episodes acted "
        "with it; per episode the TD errors with the old V, their GAE, the targets (the lambda 1 sum plus the old "
        "V(s_t) is the bootstrapped reward-to-go); the score of a_t is onehot(a_t) - pi(.|s_t) in row s_t; the ascent "
        "step averages over the episodes; the critic is fitted last, on the whole batch"
    )


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/actor_critic.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)

    env = gym.make("course_rl/LectureCommute-v0")   # the lecture's commute: reward = -minutes
    env.reset(seed=0)
    rng = np.random.default_rng([0, 1])

    # %% try advantages_from_q
    # The PPO tutorial's table: under the uniform policy V = [-3, -8, 9]
    # and A = [[11, -18, 7], [-7, -2, 9], [6, -5, -1]].
    Q = np.array([[8.0, -21.0, 4.0], [-15.0, -10.0, 1.0], [15.0, 4.0, 8.0]])
    print(advantages_from_q(Q, np.full((3, 3), 1 / 3)))

    # %% try td_errors
    # Two steps 0 -> 1 -> terminal 2: delta_0 = 1 + 0.9 * 2 - 0.5 = 2.3, delta_1 = -1 + 0 - 2 = -3 (V(2) ignored).
    print(td_errors(np.array([0.5, 2.0, 7.0]), [0, 1], [1.0, -1.0], [1, 2], [False, True], 0.9))

    # %% try gae
    deltas = np.array([2.3, -3.0])
    print(gae(deltas, 0.9, 0.0), gae(deltas, 0.9, 1.0))   # [2.3, -3], [2.3 - 2.7, -3] = [-0.4, -3]

    # %% try fit_critic
    # State 0 visited twice (targets 1 and 3: mean 2), state 1 once, state 2 never.
    print(fit_critic(np.zeros(3), [0, 1, 0], [1.0, 4.0, 3.0]))             # [2, 4, 0]
    print(fit_critic(np.zeros(3), [0, 1, 0], [1.0, 4.0, 3.0], 0.5))        # [1, 2, 0]

    # %% try a2c
    # Expected return: -55 minutes for the uniform policy, -40 for the best one.
    theta, V, returns = a2c(env, 1.0, 0.01, 0.5, 100, 4, rng, lam=0.9)
    print("mean return, first / last 40 episodes:", np.mean(returns[:40]), np.mean(returns[-40:]))

    # %% demo
    import matplotlib.pyplot as plt
    window = 20   # each point: the mean return of the `window` episodes ending there
    plt.plot(np.arange(window, len(returns) + 1), np.convolve(returns, np.ones(window) / window, mode="valid"))
    plt.xlabel("episode")
    plt.ylabel(f"return (mean of the last {window} episodes)")
    plt.title("Your A2C on the lecture's commute")
    plt.show()
    print("the most likely action per state:", np.argmax(theta, axis=1), "\ncritic V:", np.round(V, 1))
