"""Exact episode enumeration on a tiny episodic MDP: every episode with its probability.

For the exact truths of the policy-gradient tutorial (the variance table of
REINFORCE with the whole return, reward-to-go, a baseline and the advantage):
an expectation over episodes, E_xi[f(xi)] = sum_xi p(xi) f(xi), is a finite
sum when the episodes can be listed.  With a policy pi (S, A) on a
``TabularMDP`` the probability of an episode xi = (s_0, a_0, r_0, ..., s_{T-1},
a_{T-1}, r_{T-1}) is

    p(xi) = initial(s_0) prod_t pi(a_t|s_t) p(s_{t+1}|s_t, a_t),

and each branch with a positive probability is followed until it enters a
terminal state (or, with ``horizon``, until ``horizon`` steps are taken:
the episode is then cut, as a time limit would).  Library code, not an
exercise: it lists episodes and takes moments of a function of them; it
computes no value function and no gradient.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

#: (states, actions, rewards, probability) of one episode; the arrays have one length T.
Episode = tuple[np.ndarray, np.ndarray, np.ndarray, float]

#: Enumeration stops with an error beyond this many episodes (the MDP is not tiny).
MAX_EPISODES = 200_000


def enumerate_episodes(mdp, policy, horizon: int | None = None) -> list[Episode]:
    """Every episode of ``policy`` on ``mdp`` with a positive probability, as (states, actions, rewards, p).

    ``policy`` is an (S, A) array of probabilities pi(a|s).  The reward of a
    step is ``mdp.reward_table()[s, a, s']`` (what a simulator pays on that
    transition).  Without ``horizon`` every episode must end in a terminal
    state: a state met twice in one episode means the episodes are not
    finitely many, and is a ``ValueError`` (pass ``horizon``).  With
    ``horizon`` episodes still running after that many steps are cut there.
    The probabilities sum to 1.
    """
    pi = np.asarray(policy, dtype=float)
    S, A = mdp.n_states, mdp.n_actions
    if pi.shape != (S, A):
        raise ValueError(f"policy must have shape {(S, A)}; got {pi.shape}")
    if horizon is not None and (isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1):
        raise ValueError(f"horizon must be a positive int or None; got {horizon!r}")
    P, rewards_of = np.asarray(mdp.P), np.asarray(mdp.reward_table())
    terminal = np.asarray(mdp.terminal, dtype=bool)
    out: list[Episode] = []

    def grow(states: list[int], actions: list[int], rewards: list[float], prob: float) -> None:
        s = states[-1]
        for a in np.flatnonzero(pi[s] > 0):
            for s_next in np.flatnonzero(P[s, a] > 0):
                p = prob * pi[s, a] * P[s, a, s_next]
                step = (actions + [int(a)], rewards + [float(rewards_of[s, a, s_next])])
                if terminal[s_next] or (horizon is not None and len(step[0]) == horizon):
                    out.append((np.array(states), np.array(step[0]), np.array(step[1]), float(p)))
                    if len(out) > MAX_EPISODES:
                        raise ValueError(f"more than {MAX_EPISODES} episodes: the MDP is too large to enumerate")
                elif horizon is None and int(s_next) in states:
                    raise ValueError(f"state {int(s_next)} can be met twice in one episode, so the episodes are "
                                     "not finitely many: pass horizon")
                else:
                    grow(states + [int(s_next)], *step, p)

    for s0 in np.flatnonzero(np.asarray(mdp.initial) > 0):
        if terminal[s0]:
            raise ValueError(f"the initial state {int(s0)} is terminal: its episode has no step")
        grow([int(s0)], [], [], float(mdp.initial[s0]))
    return out


def moments(episodes: list[Episode], estimate: Callable[[np.ndarray, np.ndarray, np.ndarray], Any]):
    """(mean, total variance) of a one-episode estimate, exactly: E[g] and E ||g - E[g]||^2.

    ``estimate(states, actions, rewards)`` returns a number or an array (e.g.
    a gradient estimate (S, A)); the total variance is the sum of the
    variances of its entries (the trace of its covariance).
    """
    values = [np.asarray(estimate(s, a, r), dtype=float) for s, a, r, _ in episodes]
    p = np.array([prob for *_, prob in episodes])
    mean = sum(w * v for w, v in zip(p, values))
    variance = float(sum(w * np.sum((v - mean) ** 2) for w, v in zip(p, values)))
    return mean, variance
