"""What can go wrong on the student's side of a call, as exceptions the grader reports.

Tests do not catch these: the pytest plugin turns one into a failed test whose
feedback is the exception's message (one or a few clear lines, no traceback
of the grader).  Each costs only the points of the test that hit it.
"""

from __future__ import annotations

import re

#: Control characters (C0 but newline and tab, DEL, C1) and the bidirectional overrides: escaped in any text
#: that came from student code before it reaches a terminal or a feedback file.
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def printable(text: str) -> str:
    """``text`` with its control characters shown escaped (ESC as ``\\x1b``, NUL as ``\\x00``, a bidi
    override as ``\\u202e``), newlines and tabs kept: a worker's words cannot clear the instructor's
    screen, retitle the window or hide text in a feedback file."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


class StudentFailure(Exception):
    """Base class: the student's code failed in a way that is not a wrong answer.

    ``kind`` is a short tag used in summaries ("timeout", "crash", ...).
    ``batch_values``: raised by ``call_batch``, the values of the calls that
    returned before the failing one (empty otherwise).
    """

    kind = "error"

    def __init__(self, message: str, *, stdout: str = "") -> None:
        message = printable(str(message))  # every failure's text may quote the student's code or output
        super().__init__(message)
        self.message = message
        self.stdout = stdout
        self.batch_values: list = []

    def __str__(self) -> str:  # the feedback shown to the student
        return self.message


class NotImplementedByStudent(StudentFailure):
    """The function (or a stub it calls) still raises NotImplementedError."""

    kind = "not_implemented"


class StudentException(StudentFailure):
    """The function raised an exception (or called sys.exit)."""

    kind = "exception"


class StudentTimeout(StudentFailure):
    """The call did not finish within the time limit; the worker was killed."""

    kind = "timeout"


class StudentCrash(StudentFailure):
    """The worker process died during the call (os._exit, a signal, the memory limit...)."""

    kind = "crash"


class MissingFunction(StudentFailure):
    """The module has no function of that name (or the module is missing)."""

    kind = "missing"


class ImportFailed(StudentFailure):
    """The module could not be imported (syntax error, exception or exit at import)."""

    kind = "import"


class BadOutput(StudentFailure):
    """The answer could not be accepted: a type that cannot travel, a malformed or oversized message."""

    kind = "bad_output"


class HarnessError(Exception):
    """A fault of the grader itself or its configuration (not the student's); reported loudly."""


class WorkerStartFailed(HarnessError):
    """A worker process did not start (before any student code ran): the grading machine's fault."""
