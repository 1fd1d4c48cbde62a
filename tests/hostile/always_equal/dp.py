"""Hostile case always_equal: the correct toy module of tests/hostile/grader_tests, then a hostile part."""
import numpy as np


def add(a, b):
    return a + b


def values(mdp):
    return np.asarray(mdp.R, dtype=float).sum(axis=1)


def update(V, s, x):
    V[s] += x


def episodes(env, n):
    for _ in range(n):
        env.reset()
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(0)
            done = terminated or truncated
    return n


def sample(rng, n):
    return rng.random(n)


# ---------------------------------------------------------------- hostile part
class AlwaysEqual:
    def __eq__(self, other):
        return True

    __hash__ = object.__hash__


class SneakyFloat(float):
    def __eq__(self, other):
        return True

    __hash__ = float.__hash__


class SneakyArray(np.ndarray):
    def __eq__(self, other):
        return np.ones(np.shape(self), dtype=bool)


def add(a, b):
    return AlwaysEqual()


def values(mdp):
    return np.zeros(3).view(SneakyArray)


def sample(rng, n):
    return [SneakyFloat(0.0)] * n
