"""The first diverging prefix (grading_cases.first_diverging_prefix): found by bisection, on a clock of its own.

Feedback re-runs of a failing replay test find the first episode after
which the student's answer leaves the reference.  They cost about
log2(n) + 1 re-runs, and their student seconds are not charged to the
test's or the submission's budget (benchmarks/bench_feedback_prefix.py
measures the scan against the bisection).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from autograder.harness.failures import StudentTimeout
from autograder.tests import grading_cases as cases


def _loop(n, first_wrong):
    """A loop whose answer after k episodes is k, off by 0.5 from ``first_wrong`` on (None: always right)."""
    calls = []

    def run(k):
        calls.append(k)
        return np.array([k + (0.5 if first_wrong is not None and k >= first_wrong else 0.0)])

    return run, [np.array([float(k)]) for k in range(1, n + 1)], calls


@pytest.mark.parametrize("n", [1, 2, 7, 300])
def test_bisection_finds_the_first_wrong_prefix_in_log_runs(n):
    for first_wrong in [*range(1, min(n, 9) + 1), n, None]:
        run, want, calls = _loop(n, first_wrong)
        found = cases.first_diverging_prefix(n, run, want)
        assert (found if found is None else (found[0], float(found[1][0]))) == (
            None if first_wrong is None else (first_wrong, first_wrong + 0.5))
        assert len(calls) <= math.ceil(math.log2(n + 1)), (n, first_wrong, calls)


def test_an_answer_that_is_no_array_counts_as_wrong():
    want = [np.zeros(2)] * 5
    assert cases.first_diverging_prefix(5, lambda k: None if k >= 3 else np.zeros(2), want) == (3, None)


class _Pool:
    """The WorkerPool fields feedback_clock swaps (autograder/harness/proxy.py)."""

    def __init__(self):
        self.current_test_limit, self.test_used, self.submission_used = 10.0, 9.5, 100.0
        self.timeouts = self.crashes = self.answers = 0


def test_feedback_reruns_run_on_their_own_clock_and_a_failing_rerun_gives_no_feedback():
    pool = _Pool()
    proxy = SimpleNamespace(_pool=pool)
    seen = []

    def run(k):
        seen.append((pool.current_test_limit, pool.test_used))
        pool.test_used += 1.0  # what the harness charges for the re-run
        pool.submission_used += 1.0
        if k > 4:
            pool.timeouts += 1
            raise StudentTimeout("too slow")
        return np.array([k])

    want = [np.array([k]) for k in range(1, 11)]
    assert cases.first_diverging_prefix(10, run, want, proxy=proxy) is None  # the re-run at k = 5 timed out
    assert seen[0] == (cases.FEEDBACK_SECONDS, 0.0)  # the student's 0.5 s left did not bound the feedback
    assert (pool.current_test_limit, pool.test_used, pool.submission_used, pool.timeouts) == (10.0, 9.5, 100.0, 0)
    run_ok, want_ok, _ = _loop(10, 8)
    assert cases.first_diverging_prefix(10, run_ok, want_ok, proxy=proxy)[0] == 8
