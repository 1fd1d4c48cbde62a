"""A small grading suite (6 points) for the hostile battery (tests/test_hostile.py).

It grades toy functions of a module named dp (the harness does not care what
the functions are): each hostile submission in tests/hostile/<case>/dp.py is
the correct toy module (tests/hostile/README.md) with one part made hostile,
so every case has a known right score.
"""

import numpy as np
import pytest

from autograder.harness import EnvSpec
from course_rl import TabularMDP


def small_mdp():
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = 1.0
    P[1, 0, 2] = 1.0
    P[1, 1, 0] = 1.0
    P[2, :, 2] = 1.0
    R = np.array([[1.0, 2.0], [3.0, -1.0], [0.0, 0.0]])
    return TabularMDP(P, R, 0.9, terminal=[False, False, True])


@pytest.mark.points(1)
@pytest.mark.time_limit(1.5)
def test_add(dp):
    """add returns the sum"""
    got = dp.add(1.5, 2.25)
    assert type(got) in (int, float) and got == 3.75, f"add(1.5, 2.25): expected 3.75, got {got!r}"


@pytest.mark.points(2)
@pytest.mark.time_limit(3)
def test_values(dp):
    """values sums the rewards of each state"""
    mdp = small_mdp()
    R_before = mdp.R.copy()
    for _ in range(2):  # a second call gets a fresh copy of the MDP, whatever the first did to its own
        got = dp.values(mdp)
        assert np.array_equal(mdp.R, R_before)  # the parent's model is never touched
        want = R_before.sum(axis=1)
        assert type(got) is np.ndarray and got.shape == want.shape, \
            f"expected an array of shape {want.shape}, got {got!r}"
        assert np.isfinite(got).all() and np.allclose(got, want), f"expected {want.tolist()}, got {got.tolist()}"


@pytest.mark.points(1)
def test_inplace(dp):
    """update changes V in place"""
    V = np.zeros(3)
    dp.update(V, 1, 2.5)
    assert V.tolist() == [0.0, 2.5, 0.0], f"after update(V, 1, 2.5) expected V = [0, 2.5, 0], got {V.tolist()}"


@pytest.mark.points(1)
def test_episodes(dp, grading_seed):
    """episodes runs n episodes, each from a plain env.reset()"""
    n = dp.episodes(EnvSpec(small_mdp(), seed=grading_seed, max_episode_steps=10), 5)
    assert n == 5
    trace = dp.last_call.env_trace
    assert trace[0][0] == grading_seed
    seeds = [seed for seed, _ in trace[1:]]
    assert seeds == [None] * 5, f"each episode must start with a plain env.reset(); resets were called with {seeds}"


@pytest.mark.points(1)
def test_sample(dp, grading_seed):
    """sample draws from the rng it is given"""
    rng = np.random.default_rng(grading_seed)
    got = dp.sample(rng, 4)
    want = np.random.default_rng(grading_seed).random(4)
    assert type(got) is np.ndarray and got.shape == (4,) and np.allclose(got, want), f"expected {want}, got {got!r}"
    assert rng.random() == np.random.default_rng(grading_seed).random()  # the parent's rng is not advanced
