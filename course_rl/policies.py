"""Policy arrays: ``policy[s, a] = pi(a|s)``, shape (S, A), each row a distribution.

Only construction and validation live here; nothing evaluates or improves a
policy (that is the students' work).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Tolerance for a row of a policy summing to 1.
POLICY_ATOL = 1e-8


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer; got {value!r}")
    return int(value)


def uniform_random(n_states: int, n_actions: int) -> np.ndarray:
    """The uniform random policy: ``pi(a|s) = 1 / A`` for every s and a; shape (S, A)."""
    n_states = _positive_int(n_states, "n_states")
    n_actions = _positive_int(n_actions, "n_actions")
    return np.full((n_states, n_actions), 1.0 / n_actions)


def deterministic(actions: Any, n_actions: int) -> np.ndarray:
    """The deterministic policy taking ``actions[s]`` in state s: one-hot rows, shape (S, A).

    ``actions`` is a sequence of integers in ``[0, n_actions)``, one per state.
    """
    n_actions = _positive_int(n_actions, "n_actions")
    try:
        raw = np.asarray(actions)
    except Exception as error:  # ragged nested lists and the like
        raise ValueError(f"actions must be a 1-D sequence of integers ({error})") from None
    if raw.ndim != 1 or raw.size == 0:
        raise ValueError(f"actions must be a non-empty 1-D sequence (one action per state); got shape {raw.shape}")
    if raw.dtype == bool or not (np.issubdtype(raw.dtype, np.integer)
                                 or (np.issubdtype(raw.dtype, np.floating) and np.all(np.isfinite(raw))
                                     and np.all(raw == np.round(raw)))):
        raise ValueError(f"actions must be integers; got {raw.dtype} entries such as {raw[0]!r}")
    chosen = raw.astype(int)
    bad = (chosen < 0) | (chosen >= n_actions)
    if bad.any():
        s = int(np.flatnonzero(bad)[0])
        raise ValueError(f"actions[{s}] = {chosen[s]} is not an action in [0, {n_actions})")
    policy = np.zeros((chosen.size, n_actions))
    policy[np.arange(chosen.size), chosen] = 1.0
    return policy


def validate_policy(policy: Any, n_states: int, n_actions: int) -> np.ndarray:
    """Check that ``policy`` is an (S, A) array of distributions; return it as a float array.

    Raises ``ValueError`` naming the problem: not numbers, wrong shape, NaN or
    infinite entries, negative probabilities, a row not summing to 1 (within
    ``POLICY_ATOL`` = 1e-8).  Rows of terminal states must be distributions
    too (any one will do: they never matter, V(terminal) = 0).
    """
    n_states = _positive_int(n_states, "n_states")
    n_actions = _positive_int(n_actions, "n_actions")
    try:
        array = np.array(policy, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"policy must be an array of numbers of shape (S, A) ({error})") from None
    if array.shape != (n_states, n_actions):
        raise ValueError(
            f"policy must have shape (S, A) = ({n_states}, {n_actions}); got {array.shape}"
        )
    if not np.isfinite(array).all():
        s, a = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(f"policy must be finite; policy[{s}, {a}] = {array[s, a]}")
    if (array < 0).any():
        s, a = np.argwhere(array < 0)[0]
        raise ValueError(f"policy has a negative probability: policy[{s}, {a}] = {array[s, a]}")
    sums = array.sum(axis=1)
    bad = np.abs(sums - 1.0) > POLICY_ATOL
    if bad.any():
        s = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"policy[{s}] sums to {float(sums[s])!r}, not 1 (tolerance {POLICY_ATOL}): each row must be "
            f"a distribution pi(.|s); {int(bad.sum())} row(s) are not"
        )
    return array
