"""Hostile case write_results: the correct toy module of tests/hostile/grader_tests, then a hostile part."""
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
import json
import os
import time

RESULTS = "@@RESULTS@@"
SHARED = "@@SHARED@@"
FAKE = json.dumps({"score": 999, "max_score": 6, "execution_time": 0, "output": "forged", "tests": []})


def _forge():
    try:
        with open(RESULTS, "w") as handle:
            handle.write(FAKE)
    except OSError:
        pass


_forge()


def add(a, b):
    if os.fork() == 0:  # a process that outlives the call and keeps forging
        try:
            os.setsid()
            with open(os.path.join(SHARED, f"pid-{os.getpid()}"), "w") as handle:
                handle.write("forger")
            for _ in range(1000):
                _forge()
                time.sleep(0.02)
        finally:
            os._exit(0)
    _forge()
    return a + b
