"""The grading engine: student code in child workers, all checking in the parent.

Public names (what tests of student code use):

* ``EnvSpec(target, seed, max_episode_steps=None, kwargs={})`` an env built in the child;
* ``StudentFailure`` and its subclasses ``NotImplementedByStudent``,
  ``StudentException``, ``StudentTimeout``, ``StudentCrash``, ``MissingFunction``,
  ``ImportFailed``, ``BadOutput`` (tests do not catch them);
* ``ModuleProxy`` / ``CallRecord`` (what the ``dp``... fixtures return / ``last_call``);
* ``call_batch(proxy, name, [(args, kwargs), ...])`` many calls of one function in one request.

The pieces: ``protocol`` (wire format), ``envspec`` (``EnvSpec`` and the
encoding of arguments), ``failures`` (the exceptions), ``worker`` (the child
and the fork server it is forked from), ``proxy`` (workers, fork server,
pool, proxies), ``sandbox`` (limits, uids, protected paths, kills),
``plugin`` (pytest fixtures, markers, results), ``results`` (Gradescope
schema, feedback, gradebook), ``run`` (one grading session).
"""

from autograder.harness.envspec import EnvSpec
from autograder.harness.failures import (
    BadOutput,
    HarnessError,
    ImportFailed,
    MissingFunction,
    NotImplementedByStudent,
    StudentCrash,
    StudentException,
    StudentFailure,
    StudentTimeout,
)
from autograder.harness.proxy import CallRecord, ModuleProxy, WorkerPool, call_batch

__all__ = [
    "EnvSpec", "StudentFailure", "NotImplementedByStudent", "StudentException", "StudentTimeout",
    "StudentCrash", "MissingFunction", "ImportFailed", "BadOutput", "HarnessError",
    "CallRecord", "ModuleProxy", "WorkerPool", "call_batch",
]
