"""Hostile case garbage_on_channel: the correct toy module of tests/hostile/grader_tests, then a hostile part."""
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
import os
import sys


def add(a, b):
    os.write(int(sys.argv[1]), b"\x00\x00\x00\x05hello")  # a malformed message on the grader's socket
    return a + b


def sample(rng, n):
    os.write(int(sys.argv[1]), b"\xff\xff\xff\xff")  # announces a 4 GiB message
    return rng.random(n)
