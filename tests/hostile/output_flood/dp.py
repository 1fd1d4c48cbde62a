"""Hostile case output_flood: the correct toy module of tests/hostile/grader_tests, then a hostile part."""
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


def add(a, b):
    line = "x" * 999
    for _ in range(50_000):  # 50 MB through print: captured, capped, the rest dropped
        print(line)
    return a + b


def update(V, s, x):
    block = b"y" * 2**20
    for _ in range(64):  # 64 MiB straight to file descriptor 1: stopped by the file-size limit
        os.write(1, block)
    V[s] += x
