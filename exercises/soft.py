"""Bounded optimality: soft value iteration with a prior policy, and soft Q-learning.

Conventions
-----------
* ``mdp`` is a ``course_rl.TabularMDP``: ``mdp.P[s, a, s'] = p(s'|s, a)`` (S, A, S),
  ``mdp.R[s, a] = r(s, a)`` (S, A), ``mdp.gamma``, ``mdp.terminal`` (S,) bool.
  ``V`` is (S,), ``Q`` is (S, A), a policy is (S, A) with ``policy[s, a] = pi(a|s)``.
* ``tau > 0`` is the temperature, the lecture's tau = 1/beta.
* ``prior`` is the prior policy pi_0, an (S, A) array whose rows are
  distributions; ``prior=None`` means the uniform prior pi_0(a|s) = 1/A.  An
  action with pi_0(a|s) = 0 is ruled out in s: it gets probability 0 and adds
  nothing to a sum over actions.
* Terminal states are absorbing with zero reward: V(terminal) counts as 0
  whatever an input V holds there, and a backup returns 0 there (as in dp).
* ``env`` is any ``gymnasium.Env`` with Discrete spaces, seeded once by the
  caller; each episode starts with a plain ``env.reset()``.  ``rng`` is a
  ``numpy.random.Generator``, the agent's only randomness.

The math (the lecture's "Bounded optimality" and "Soft Actor-Critic" slides)
----------------------------------------------------------------------------
A bounded optimizer trades value for staying close to a prior pi_0:

    max_pi E[ r(s,a) ] - tau D[pi || pi_0]  =  max_pi E[ r(s,a) - tau log pi(a|s)/pi_0(a|s) ].

Over a whole episode, with discount gamma, the regularised return is
E[ sum_t gamma^t ( r_t - tau log pi(a_t|s_t)/pi_0(a_t|s_t) ) ], and its best
value obeys the lecture's Bellman recursion

    V(s) = max_pi E_{a ~ pi}[ r(s,a) - tau log pi(a|s)/pi_0(a|s) + gamma E_{s'}[ V(s') ] ].

With Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s') (dp's one-step look-ahead),
the inner maximum over the distribution pi(.|s) has a closed form (the Gibbs
variational principle: E_pi[Q] - tau KL(pi || pi_0) is largest for the
tilted prior):

    pi(a|s) = pi_0(a|s) exp(Q(s,a)/tau) / Z(s),     Z(s) = sum_a pi_0(a|s) exp(Q(s,a)/tau),
    V(s)    = tau log Z(s),

the lecture's pi proportional to pi_0 exp(beta Q).  Put back in, every action
allowed by the prior gives the same value,

    V(s) = Q(s,a) - tau log pi(a|s)/pi_0(a|s)     for every a with pi_0(a|s) > 0,

the lecture's identity V = Q - (1/beta) log pi/pi_0 at the optimum.  The soft
backup V <- tau log sum_a pi_0 exp(Q/tau) is monotone and, for gamma < 1, a
gamma-contraction in the max norm (log-sum-exp moves by at most the largest
change of its arguments), so soft value iteration converges from any V.

The two limits: as tau -> 0, tau log Z(s) -> max_a Q(s,a) (over the actions
the prior allows): value iteration, the perfect optimizer.  As tau -> inf,
tau log Z(s) -> sum_a pi_0(a|s) Q(s,a): the backup of the prior, which falls
back to evaluating pi_0.  In between, the policy is stochastic and leans
towards the prior where the values differ little.

Computing tau log sum_a pi_0 exp(Q/tau) as written overflows for small tau
(exp(1000) is inf).  Shifting every exponent by the same constant m changes
nothing, tau log sum_a pi_0 exp(Q/tau) = m tau + tau log sum_a pi_0 exp(Q/tau - m),
and with m the largest Q(s,a)/tau (among the actions the prior allows) every
exp is at most 1 (the log-sum-exp trick).

Soft Q-learning is SAC's critic in a table (beyond the lecture's slide, which
samples a'): after a step (s, a, r, s'), move Q(s,a) towards

    r + gamma V_soft(s'),    V_soft(s') = tau log sum_a' pi_0(a'|s') exp(Q(s',a')/tau)
                                        = E_{a' ~ pi}[ Q(s',a') - tau log pi(a'|s')/pi_0(a'|s') ],

with pi the soft-greedy policy of Q, the expectation the slide's L_phi samples
with one a' computed exactly over the actions (just r when s' is terminal).
SAC's actor "imitates the critic": here it is that policy itself, pi(.|s) =
soft_policy(Q)[s], which the agent acts with.  A time limit (truncated) is not
a terminal state: the target still bootstraps from V_soft(s').

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np

from course_rl.env import discrete_sizes

#: Soft value iteration gives up (RuntimeError) after this many sweeps.
MAX_SWEEPS = 100_000


def _check_tau(tau) -> float:
    tau = float(tau)
    if not (np.isfinite(tau) and tau > 0):
        raise ValueError(f"tau must be a positive number (tau = 1/beta); got {tau}")
    return tau


def _prior(prior, n_states: int, n_actions: int) -> np.ndarray:
    """``prior`` as a float (S, A) array of distributions (uniform for None), or ValueError."""
    if prior is None:
        return np.full((n_states, n_actions), 1.0 / n_actions)
    prior = np.asarray(prior, dtype=float)
    if prior.shape == (n_states, n_actions) and 0.0 <= prior.min() and abs(prior.sum() - n_states) <= 1e-8 * n_states \
            and np.abs(prior.sum(axis=1) - 1.0).max() <= 1e-8:  # the common case, in two passes (called every step)
        return prior
    if prior.shape != (n_states, n_actions):
        raise ValueError(f"prior must have shape (S, A) = {(n_states, n_actions)}; got {prior.shape}")
    if not (np.isfinite(prior).all() and (prior >= 0).all() and np.abs(prior.sum(axis=1) - 1.0).max() <= 1e-8):
        raise ValueError("prior rows must be probability distributions pi_0(.|s) (non-negative, summing to 1)")
    return prior


def _check_values(mdp, V) -> np.ndarray:
    V = np.asarray(V, dtype=float)
    if V.shape != (mdp.n_states,):
        raise ValueError(f"V must have shape (S,) = ({mdp.n_states},); got {V.shape}")
    return V


def soft_backup(mdp, V, tau, prior=None):
    """One synchronous soft Bellman backup; returns a new array.

        Q(s,a)   = r(s,a) + gamma sum_s' p(s'|s,a) V(s')
        V_new(s) = tau log sum_a pi_0(a|s) exp(Q(s,a) / tau)

    Every state from the old ``V`` (not modified); V of a terminal state
    counts as 0 and V_new is 0 there.  Stable for small ``tau`` (no overflow
    however large Q/tau is).
    """
    V = _check_values(mdp, V)
    tau = _check_tau(tau)
    prior = _prior(prior, mdp.n_states, mdp.n_actions)
    raise NotImplementedError(
        "soft_backup: the one-step look-ahead as in dp, then a prior-weighted log-sum-exp over the actions at "
        "temperature tau; traps: a terminal state's V counts as 0, and exp overflows unless the exponents are shifted"
    )


def soft_policy(Q, tau, prior=None):
    """The soft-greedy policy pi(a|s) = pi_0(a|s) exp(Q(s,a)/tau) / Z(s), as an (S, A) array.

    Rows sum to 1; stable for small ``tau``; an action the prior rules out gets 0.
    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2:
        raise ValueError(f"Q must have shape (S, A); got {Q.shape}")
    tau = _check_tau(tau)
    prior = _prior(prior, *Q.shape)
    raise NotImplementedError(
        "soft_policy: the prior tilted by exp(Q/tau) and normalised per state; trap: the same overflow as in "
        "soft_backup, and the same cure (a shift per state cancels in the normalisation)"
    )


def soft_value_iteration(mdp, tau, prior=None, tol=1e-8):
    """The soft-optimal V and policy by iterating ``soft_backup`` from V = 0.

    Stops at the first sweep that changes no state by ``tol`` or more
    (then ||V - V_soft*|| <= tol gamma / (1 - gamma) for gamma < 1) and returns
    that V with its policy ``soft_policy(Q, tau, prior)``,
    Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s') (0 in terminal states).
    Raises RuntimeError after MAX_SWEEPS sweeps.
    """
    tau = _check_tau(tau)
    if not tol > 0:
        raise ValueError(f"tol must be positive; got {tol}")
    prior = _prior(prior, mdp.n_states, mdp.n_actions)
    raise NotImplementedError(
        "soft_value_iteration: like value iteration with the soft backup in place of the max; stop the same way, then "
        "turn the final V into Q with one look-ahead and act soft-greedily on it"
    )


def soft_q_learning_update(Q, s, a, r, s_next, terminated, alpha, gamma, tau, prior=None):
    """One soft Q-learning step, in place: Q[s, a] += alpha * delta; returns delta.

        V_soft(s') = tau log sum_a' pi_0(a'|s') exp(Q(s', a') / tau)
        delta      = r + gamma V_soft(s') - Q(s, a)       (r - Q(s, a) if terminated)

    ``prior`` is the (S, A) prior of the whole table (None: uniform).
    """
    Q_rows = np.asarray(Q)
    tau = _check_tau(tau)
    prior = _prior(prior, *Q_rows.shape)
    raise NotImplementedError(
        "soft_q_learning_update: the target is the reward plus the discounted soft value of the next state (the same "
        "prior-weighted log-sum-exp as in soft_backup, on the next state's row of Q); trap: a terminated step has no "
        "future; compute the error before changing Q, and change Q in place"
    )


def soft_q_learning(env, gamma, alpha, tau, num_episodes, rng, prior=None):
    """Soft Q-learning acting with its own soft-greedy policy: ``(Q, episode_returns)``.

    Q starts at 0.  Each step: a = ``rng.choice(A, p=soft_policy(Q, tau, prior)[s])``
    (a fresh draw at every step, from the Q of that moment;
    ``soft_policy(Q[s:s+1], tau, prior[s:s+1])[0]``, the row of s alone, gives
    the same numbers), step, ``soft_q_learning_update``
    (bootstrap on truncation, never on termination), add r to the episode's
    return (undiscounted), until terminated or truncated.
    """
    n_states, n_actions = discrete_sizes(env)
    tau = _check_tau(tau)
    prior = _prior(prior, n_states, n_actions)
    if num_episodes < 0:
        raise ValueError(f"num_episodes must be >= 0; got {num_episodes}")
    raise NotImplementedError(
        "soft_q_learning: from an all-zero Q, per episode: reset, then draw each action from the current soft-greedy "
        "policy of Q (one rng draw per step), step, update, and add up the episode's rewards, until terminated or "
        "truncated"
    )


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/soft.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)
    from course_rl import textviz
    from course_rl.envs import make_mdp

    def show(*blocks):
        print("\n".join(textviz.side_by_side(blocks)))

    # Sutton & Barto Example 6.6 (the short path runs along the cliff), discounted here: gamma 0.9 keeps the
    # soft values finite and the sweeps few even where the policy is close to the uniform prior.
    mdp = make_mdp("CliffWalking-v0").with_gamma(0.9)
    start = int(np.argmax(mdp.initial))

    # %% try soft_backup
    V1 = soft_backup(mdp, np.zeros(mdp.n_states), 1.0)   # one backup from V = 0: tau log mean_a exp(r(s,a))
    print(np.round(V1[:12], 3))

    # %% try soft_policy
    print(np.round(soft_policy(np.array([[1.0, 2.0, 0.0], [1000.0, 1000.0, 999.0]]), 1.0), 3))

    # %% try soft_value_iteration
    for tau in [10.0, 1.0, 0.1]:
        V, policy = soft_value_iteration(mdp, tau)
        print(f"tau {tau:>4}: V(start) = {V[start]:8.2f}")
    show(textviz.policy_grid(mdp, soft_value_iteration(mdp, 1.0)[1], "soft-optimal, tau 1"),
         textviz.policy_grid(mdp, soft_value_iteration(mdp, 0.1)[1], "soft-optimal, tau 0.1"))

    # %% try soft_q_learning_update
    Q = np.zeros((2, 2))
    print(soft_q_learning_update(Q, 0, 1, -1.0, 1, False, 0.5, 0.9, 1.0), Q)   # V_soft(1) = log 1 = 0

    # %% try soft_q_learning
    env = gym.make("course_rl/CliffWalking-v0")
    env.reset(seed=0)
    Q_soft, returns = soft_q_learning(env, 0.9, 0.5, 1.0, 200, np.random.default_rng([0, 1]))
    print("soft Q-learning, mean return of the last 50 episodes:", np.mean(returns[-50:]))

    # %% demo
    import matplotlib.pyplot as plt
    taus = np.geomspace(0.05, 50, 25)
    values = [soft_value_iteration(mdp, tau, tol=1e-6)[0][start] for tau in taus]
    plt.semilogx(taus, values, marker="o")
    plt.xlabel("tau (= 1/beta)")
    plt.ylabel("soft value V(start)")
    plt.title("Your soft value iteration on the cliff:\nfrom the prior (large tau) to V* (small tau)")
    plt.show()
