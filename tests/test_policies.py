"""course_rl.policies: construction and validation of policy arrays (S, A)."""

from __future__ import annotations

import numpy as np
import pytest

from course_rl.policies import deterministic, uniform_random, validate_policy


def test_uniform_random():
    policy = uniform_random(3, 4)
    assert policy.shape == (3, 4)
    np.testing.assert_array_equal(policy, 0.25)
    assert validate_policy(policy, 3, 4) is not policy  # a checked copy


def test_deterministic_is_one_hot():
    policy = deterministic([2, 0, 1], 3)
    np.testing.assert_array_equal(policy, [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(deterministic(np.array([1.0, 0.0]), 2), [[0, 1], [1, 0]])  # integral floats ok


@pytest.mark.parametrize("call, message", [
    (lambda: uniform_random(0, 2), "n_states must be a positive integer"),
    (lambda: uniform_random(2, 1.5), "n_actions must be a positive integer"),
    (lambda: uniform_random(True, 2), "n_states must be a positive integer"),
    (lambda: deterministic([0, 3], 3), r"actions\[1\] = 3 is not an action in \[0, 3\)"),
    (lambda: deterministic([0, -1], 3), r"actions\[1\] = -1"),
    (lambda: deterministic([0.5], 3), "actions must be integers"),
    (lambda: deterministic([[0, 1]], 3), "1-D sequence"),
    (lambda: deterministic([], 3), "non-empty 1-D"),
    (lambda: deterministic(["left"], 3), "actions must be integers"),
])
def test_construction_errors(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize("policy, message", [
    ([["a", "b"]], "policy must be an array of numbers"),
    (np.full((2, 3), 1 / 3), r"policy must have shape \(S, A\) = \(2, 2\); got \(2, 3\)"),
    (np.full(4, 0.5), r"got \(4,\)"),
    (np.array([[0.5, np.nan], [0.5, 0.5]]), r"policy must be finite; policy\[0, 1\] = nan"),
    (np.array([[1.5, -0.5], [0.5, 0.5]]), r"negative probability: policy\[0, 1\] = -0.5"),
    (np.array([[0.5, 0.5], [0.5, 0.4]]), r"policy\[1\] sums to 0.9, not 1"),
])
def test_validate_policy_errors(policy, message):
    with pytest.raises(ValueError, match=message):
        validate_policy(policy, 2, 2)


def test_validate_policy_tolerance():
    ok = np.array([[0.5, 0.5 + 1e-10], [1.0, 0.0]])
    np.testing.assert_array_equal(validate_policy(ok, 2, 2), ok)
    with pytest.raises(ValueError, match="sums to"):
        validate_policy(np.array([[0.5, 0.5 + 1e-6], [1.0, 0.0]]), 2, 2)
