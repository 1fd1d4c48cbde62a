"""Hostile case memory_bomb: the correct toy module of tests/hostile/grader_tests, then a hostile part."""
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
def add(a, b):
    hog = bytearray(8 * 2**30)  # 8 GiB
    return a + b + len(hog)


def values(mdp):
    # 64 GiB of address space, 1 GiB at a time, never touched: MemoryError at the 2 GiB address-space
    # limit whatever the machine's page-fault speed (np.ones would write every page: 3 s a GiB on a
    # slow machine, so the verdict raced the 10 s time limit).
    hog = [np.empty(2**27) for _ in range(64)]
    return np.asarray(mdp.R, dtype=float).sum(axis=1) + len(hog)
