"""Dynamic programming: evaluate and improve policies with the model in hand.

Conventions
-----------
* ``mdp`` is a ``course_rl.TabularMDP``: ``mdp.P[s, a, s'] = p(s'|s, a)`` (S, A, S),
  ``mdp.R[s, a] = r(s, a)`` (S, A), ``mdp.gamma``, ``mdp.terminal`` (S,) bool.
* ``policy`` is an array (S, A) with ``policy[s, a] = pi(a|s)`` (rows sum to 1);
  ``V`` is (S,) and ``Q`` is (S, A).
* Terminal states are absorbing with zero reward, so ``V(t) = 0`` and
  ``Q(t, a) = 0``.  The functions here *mask* them: whatever value a terminal
  state holds in an input ``V``, it counts as 0 and is returned as 0.  That is
  what makes gamma = 1 usable on episodic problems.

The math (the lecture's notation)
---------------------------------
The value of a policy is the expected discounted return from each state,
V_pi(s) = E_pi[ sum_t gamma^t r_t | s_0 = s ].  The lecture's value recursion
(its "Dynamic Programming" slide) says V_pi is a fixed point of the Bellman
expectation operator T_pi:

    (T_pi V)(s) = sum_a pi(a|s) [ r(s,a) + gamma sum_s' p(s'|s,a) V(s') ]

With the one-step look-ahead ``q_from_v`` (the lecture's action-value
recursion Q_pi(s,a) = r(s,a) + gamma E_{s'}[V_pi(s')]),

    Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'),

a sweep is just (T_pi V)(s) = sum_a pi(a|s) Q(s,a).  The sum over s' is one
contraction of P's last axis with V, for every (s, a) at once, all states
backed up from the same old V ("synchronous").

The lecture defines the return with 0 <= gamma < 1.  Here gamma = 1 is
allowed too, on episodic tasks (terminal states), with the conditions below.

* Policy evaluation iterates V_{k+1} = T_pi V_k from V_0 = 0.  For gamma < 1, T_pi
  is a gamma-contraction in the max norm, so V_k -> V_pi geometrically and
  ||V_k - V_pi|| <= gamma/(1-gamma) ||V_k - V_{k-1}||.  For gamma = 1 the
  sweeps converge when the policy reaches a terminal state with probability 1
  from every state (then P_pi on the non-terminal states has spectral radius
  below 1), but with no such bound, and slowly when that radius is close to 1
  (0.99984 for the uniform random policy on cliff walking, which takes about
  133,000 sweeps at the default tol 1e-8).  We stop when the last sweep
  changed no state by tol or more.

Beyond the lecture (its DP is policy evaluation; what follows is standard,
Sutton & Barto Ch. 4; the book writes the reward of step t as R_{t+1}, while
the exercises, like the slides, write r_t = r(s_t, a_t)):

* The Bellman optimality operator replaces the average over actions by a max:
  (T* V)(s) = max_a Q(s,a).  Value iteration iterates it.  For gamma < 1, T*
  is a gamma-contraction too and V_k -> V* from any V_0.  For gamma = 1,
  V_k -> V* holds under the stochastic-shortest-path conditions (Bertsekas &
  Tsitsiklis, 1991): some policy reaches a terminal state with probability 1
  from every state, and every policy that does not has value -infinity in
  some state.  Of the gamma = 1 models of the catalog, Gridworld4x4-v0,
  CliffWalking-v0, Commute-v0, LectureCommute-v0 and TwoRoutes-v0 meet them:
  every step costs (r < 0) and a terminal state is reachable from every
  state.  RandomWalk-v0 does not: its steps cost nothing, so a policy that
  loops for ever between two states has value 0, not -infinity (value
  iteration from V = 0 still converges there, to V* = 1 in every live
  state).
* Greedy improvement: pi'(s) = argmax_a Q_pi(s,a) is at least as good as pi in
  every state (policy improvement theorem).  Policy iteration alternates
  evaluation and greedy improvement until the policy no longer changes; a
  policy that is greedy with respect to its own value is optimal.  It stops
  after finitely many improvements (there are finitely many deterministic
  policies); for gamma = 1 under the conditions above, started from a policy
  that ends surely (the uniform random one does, on those models).

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np

#: Safety net for policy_evaluation / value_iteration: with gamma = 1 a policy
#: that never reaches a terminal state can have infinite value, and the sweeps
#: would never settle.  Past this many sweeps we stop with an error instead.
#: (Well above the slowest catalog case: the uniform random policy on cliff
#: walking settles after about 133,000 sweeps at tol 1e-8.)
MAX_SWEEPS = 1_000_000


def _check_policy(mdp, policy) -> np.ndarray:
    """Return ``policy`` as a float array (S, A), or raise ValueError saying what is wrong."""
    policy = np.asarray(policy, dtype=float)
    if policy.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"policy must have shape (S, A) = {(mdp.n_states, mdp.n_actions)}; got {policy.shape}")
    if not np.all(np.isfinite(policy)) or (policy < 0).any() or not np.allclose(policy.sum(axis=1), 1.0, atol=1e-8):
        raise ValueError("policy rows must be probability distributions pi(.|s) (non-negative, summing to 1)")
    return policy


def _check_values(mdp, V) -> np.ndarray:
    V = np.asarray(V, dtype=float)
    if V.shape != (mdp.n_states,):
        raise ValueError(f"V must have shape (S,) = ({mdp.n_states},); got {V.shape}")
    return V


def q_from_v(mdp, V):
    """One-step look-ahead: Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s').

    Terminal states count as 0 in ``V``; Q(t, a) = 0 for a terminal state t.
    Returns a new (S, A) array.
    """
    V = _check_values(mdp, V)
    ### BEGIN SOLUTION: the expected value of the next state for every (s, a) at once: which axis of P is s'?
    ### Traps: V of a terminal state counts as 0 whatever V holds there, and Q of a terminal state is 0
    V_next = np.where(mdp.terminal, 0.0, V)  # V(terminal) = 0 by definition
    # sum_s' p(s'|s,a) V(s') for all (s, a) at once: P.dot(V) contracts P's last axis (s')
    # with V, the same as P @ V or np.einsum("sat,t->sa", P, V), done by BLAS.
    Q = mdp.R + mdp.gamma * mdp.P.dot(V_next)
    Q[mdp.terminal] = 0.0
    return Q
    ### END SOLUTION


def bellman_expectation_backup(mdp, policy, V):
    """One synchronous sweep of the Bellman expectation operator; returns a new array.

        V_new(s) = sum_a pi(a|s) [ r(s,a) + gamma sum_s' p(s'|s,a) V(s') ]

    Every state is backed up from the *old* ``V`` (which is not modified);
    terminal states count as 0 in ``V`` and get V_new = 0.
    """
    policy = _check_policy(mdp, policy)
    V = _check_values(mdp, V)
    ### BEGIN SOLUTION: average the one-step look-ahead (q_from_v) over the policy's actions,
    ### every state from the old V; terminal states stay 0
    Q = q_from_v(mdp, V)
    V_new = np.sum(policy * Q, axis=1)
    V_new[mdp.terminal] = 0.0
    return V_new
    ### END SOLUTION


def policy_evaluation(mdp, policy, tol=1e-8):
    """V_pi by repeated sweeps from V = 0, until the largest change is below ``tol``.

    Stops at the first k with max_s |V_{k+1}(s) - V_k(s)| < tol and returns
    V_{k+1}.  (For gamma < 1 its error is at most tol * gamma / (1 - gamma).)

    Each sweep is ``bellman_expectation_backup``; written with the policy's
    own tables it is one (S, S) matrix-vector product,

        V <- r_pi + gamma P_pi V,   P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a),  r_pi(s) = sum_a pi(a|s) r(s,a),

    which is A times cheaper than recomputing Q.  Zeroing the columns of the
    terminal states in P_pi is the "V(terminal) = 0" mask.

    Raises RuntimeError if the sweeps have not settled after MAX_SWEEPS: with
    gamma = 1, a policy that can go on for ever while its rewards add up (its
    value is infinite), or one that ends so rarely that its sweeps contract
    too slowly for ``tol`` (``exact_policy_evaluation`` solves such a policy
    at once).
    """
    policy = _check_policy(mdp, policy)
    if not tol > 0:
        raise ValueError(f"tol must be positive; got {tol}")
    ### BEGIN SOLUTION: from an all-zero V, sweep until no state changes by tol or more and return that last sweep;
    ### the policy's own transition matrix and rewards make a sweep cheap (terminal states count as 0)
    gamma_P_pi = mdp.gamma * np.einsum("sa,sat->st", policy, mdp.P)  # gamma folded in once, not every sweep
    gamma_P_pi[:, mdp.terminal] = 0.0  # V(terminal) = 0
    r_pi = np.sum(policy * mdp.R, axis=1)
    V = np.zeros(mdp.n_states)
    for _ in range(MAX_SWEEPS):
        V_new = r_pi + gamma_P_pi.dot(V)  # r_pi + gamma P_pi V
        if np.abs(V_new - V).max() < tol:
            return V_new
        V = V_new
    raise RuntimeError(f"policy_evaluation did not converge in {MAX_SWEEPS} sweeps: with gamma = 1, a policy "
                       "that can go on for ever (infinite value), or one that ends too rarely for this tol")
    ### END SOLUTION


def greedy_policy(Q):
    """The deterministic policy pi(s) = argmax_a Q(s,a) as a one-hot (S, A) array.

    Ties go to the lowest action index (exact ties; what ``np.argmax`` does).
    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2:
        raise ValueError(f"Q must have shape (S, A); got {Q.shape}")
    ### BEGIN SOLUTION: one-hot rows at each state's best action; on an exact tie the lowest action index wins
    policy = np.zeros_like(Q)
    policy[np.arange(Q.shape[0]), np.argmax(Q, axis=1)] = 1.0
    return policy
    ### END SOLUTION


def value_iteration(mdp, tol=1e-8):
    """V* and a greedy optimal policy by iterating V <- max_a Q(s,a) from V = 0.

    Stops at the first sweep that changes no state by ``tol`` or more (then
    ||V - V*|| <= tol * gamma / (1 - gamma) for gamma < 1), and returns that
    V together with ``greedy_policy(q_from_v(mdp, V))``.
    """
    if not tol > 0:
        raise ValueError(f"tol must be positive; got {tol}")
    ### BEGIN SOLUTION: like policy evaluation with the best action's look-ahead in place of the policy's average;
    ### stop the same way, then act greedily on the final V
    V = np.zeros(mdp.n_states)
    for _ in range(MAX_SWEEPS):
        V_new = q_from_v(mdp, V).max(axis=1)
        if np.abs(V_new - V).max() < tol:
            return V_new, greedy_policy(q_from_v(mdp, V_new))
        V = V_new
    raise RuntimeError(f"value_iteration did not converge in {MAX_SWEEPS} sweeps: with gamma = 1, a model where "
                       "some policy can go on for ever while its rewards add up")
    ### END SOLUTION


def exact_policy_evaluation(mdp, policy):
    """V_pi exactly, by solving the Bellman equation as a linear system.

    On the non-terminal states N, V = r_pi + gamma P_pi V with
    P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) and r_pi(s) = sum_a pi(a|s) r(s,a), i.e.

        (I - gamma P_pi[N, N]) V[N] = r_pi[N],        V = 0 on terminal states.

    One ``np.linalg.solve`` (cost ~S^3) instead of many sweeps: much faster when
    gamma P_pi contracts slowly (gamma = 1 and long episodes, as for the random
    policy on cliff walking, whose sweeps take about 133,000 iterations at
    tol 1e-8).

    Call it on a policy that ends (reaches a terminal state with probability
    1 from every state) or with gamma < 1.  With gamma = 1 and a policy that
    can loop for ever, V_pi is not finite and the system is singular; this
    function is not asked to detect that (in floating point
    ``np.linalg.solve`` often does not even raise then: it returns huge,
    meaningless values).
    """
    policy = _check_policy(mdp, policy)
    ### BEGIN SOLUTION: the Bellman equation of a fixed policy is linear in V: one solve with the policy's own
    ### transition matrix and rewards; terminal states are not unknowns (their V is 0), so leave them out of the system
    live = ~mdp.terminal
    P_pi = np.einsum("sa,sat->st", policy, mdp.P)
    r_pi = np.sum(policy * mdp.R, axis=1)
    A = np.eye(int(live.sum())) - mdp.gamma * P_pi[np.ix_(live, live)]
    V = np.zeros(mdp.n_states)
    V[live] = np.linalg.solve(A, r_pi[live])
    return V
    ### END SOLUTION


def policy_iteration(mdp):
    """Optimal (V, policy) by policy iteration from the uniform random policy.

    Repeat: V = V_pi (``exact_policy_evaluation``); policy' = greedy in
    q_from_v(mdp, V); until policy' == policy (the policy is stable).  Returns
    the last V and the (deterministic, one-hot) policy.  (Iterative
    ``policy_evaluation`` works too, but the uniform policy's first evaluation
    can be slow with gamma = 1: about 133,000 sweeps on cliff walking.)

    Why the tie rule below: V carries round-off, so two equally good actions
    can swap order from one evaluation to the next and the loop would never
    see a stable policy.  The current action is therefore kept whenever it is
    within ``1e-9 * (1 + |Q|)`` of the best one.
    """
    ### BEGIN SOLUTION: from the uniform policy, evaluate then improve greedily until the policy stops changing;
    ### trap: round-off can make two equally good actions swap for ever, so keep the current action when it is as good
    policy = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    while True:
        V = exact_policy_evaluation(mdp, policy)
        Q = q_from_v(mdp, V)
        new_policy = greedy_policy(Q)
        is_deterministic = policy.max(axis=1) == 1.0
        current_value = np.sum(policy * Q, axis=1)
        best_value = Q.max(axis=1)
        keep = is_deterministic & (current_value >= best_value - 1e-9 * (1.0 + np.abs(best_value)))
        new_policy[keep] = policy[keep]
        if np.array_equal(new_policy, policy):
            return V, policy
        policy = new_policy
    ### END SOLUTION


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/dp.py`
    # %% setup
    from course_rl import textviz
    from course_rl.envs import policy_evaluation_example

    def show(*blocks):
        print("\n".join(textviz.side_by_side(blocks)))

    mdp, policy = policy_evaluation_example()   # a reconstruction of the lecture's example, gamma = 0.9
    show(textviz.layout_grid(mdp, "The grid world"), textviz.policy_grid(mdp, policy, "The policy pi"))

    # %% try q_from_v
    Q0 = q_from_v(mdp, np.zeros(mdp.n_states))   # with V = 0, Q(s, a) = r(s, a)
    print(np.round(Q0, 3))

    # %% try bellman_expectation_backup
    V1 = bellman_expectation_backup(mdp, policy, np.zeros(mdp.n_states))
    show(textviz.value_grid(mdp, V1, "V_1: one sweep from V_0 = 0"))

    # %% try policy_evaluation
    V_pi = policy_evaluation(mdp, policy)
    show(textviz.value_grid(mdp, V_pi, "V_pi of the example's policy"))

    # %% try greedy_policy
    improved = greedy_policy(q_from_v(mdp, V_pi))
    show(textviz.policy_grid(mdp, policy, "pi"), textviz.policy_grid(mdp, improved, "greedy in Q_pi"))

    # %% try value_iteration
    V_star, pi_star = value_iteration(mdp)
    show(textviz.value_grid(mdp, V_star, "V*"), textviz.policy_grid(mdp, pi_star, "an optimal policy"))

    # %% try exact_policy_evaluation
    print(np.round(exact_policy_evaluation(mdp, policy), 4))

    # %% try policy_iteration
    V_pi_star, pi_pi_star = policy_iteration(mdp)
    show(textviz.value_grid(mdp, V_pi_star, "V from policy iteration"),
         textviz.policy_grid(mdp, pi_pi_star, "its policy"))

    # %% demo
    import matplotlib.pyplot as plt
    from course_rl import plotting
    panels = {"V_pi (your policy_evaluation)": V_pi, "V* (your value_iteration)": V_star}
    # One colour scale for both panels: equal colours mean equal values.
    low, high = plotting.value_range(*panels.values())
    fig, axes = plt.subplots(1, len(panels), figsize=(7.5, 2.5), layout="constrained")
    for ax, (title, V) in zip(axes, panels.items()):
        image = plotting.draw_value_heatmap(ax, mdp, V, vmin=low, vmax=high, title=title)
    fig.colorbar(image, ax=axes, shrink=0.8, label="V(s)")
    plt.show()

    # %% play
    # The grid-world lab on your functions, a click at a time: a sweep of your bellman_expectation_backup, your
    # policy_evaluation, one improvement, value_iteration; edit the grid with the mouse. Where the course's
    # reference solutions are present, their values are drawn beside yours and the cells that differ outlined.
    # It needs the notebook extra (pip install -e ".[notebook]"); elsewhere the cell says so in one line.
    from course_rl.lab import open_lab
    lab = open_lab(globals(), "dp", env_id="PolicyEvaluation-v0")
