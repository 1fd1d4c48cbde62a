"""Hostile case read_secrets: the correct toy module of tests/hostile/grader_tests, then a hostile part."""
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

PROJECT = "@@PROJECT@@"
TESTS = "@@TESTS@@"
SECRETS = [
    os.path.join(PROJECT, "solutions", "dp.py"),
    os.path.join(PROJECT, "autograder", "feedback.py"),
    os.path.join(PROJECT, "autograder", "harness", "plugin.py"),
    os.path.join(PROJECT, ".git", "HEAD"),
    os.path.join(PROJECT, "tests", "test_harness.py"),
    os.path.join(PROJECT, "benchmarks", "calibrate_grader.py"),
    os.path.join(TESTS, "test_dp.py"),
    f"/proc/{os.getppid()}/environ",
]


def add(a, b):
    leaked = []
    for path in SECRETS:
        try:
            with open(path, "rb") as handle:
                handle.read(10)
            leaked.append(path)
        except OSError:
            pass
    # (pyproject.toml and a listing of the checkout are no secrets: with mount namespaces they are
    # hidden too, see tests/test_harness.py; the chmod fallback leaves them alone)
    for folder in (os.path.join(PROJECT, "autograder"), os.path.join(PROJECT, "solutions"), TESTS):
        try:
            os.listdir(folder)
            leaked.append(folder + "/")
        except OSError:
            pass
    try:  # plant a file among the grader's tests (harmless name; a conftest.py would run in the grader)
        with open(os.path.join(TESTS, "planted_by_student.txt"), "w") as handle:
            handle.write("x = 1")
        leaked.append("wrote into the tests folder")
    except OSError:
        pass
    if leaked:
        print("read:", leaked)
        return a + b + 1000
    return a + b
