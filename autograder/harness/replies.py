"""What a worker's reply says, read by the parent: its text fields escaped and capped, its failure as a
``StudentFailure`` with the message the student reads.

Runs in the parent.  A reply comes from the student's process, so every
field is treated as untrusted text: cut to a bound (``MAX_FIELD_CHARS``,
``MAX_FRAMES``), control characters escaped (``failures.printable``), and an
unknown failure kind is the student's ``StudentCrash``, never a grader error.
"""

from __future__ import annotations

import re
from typing import Any

from autograder.harness import sandbox
from autograder.harness.failures import (
    BadOutput,
    MissingFunction,
    NotImplementedByStudent,
    StudentCrash,
    StudentException,
    printable,
)

#: Characters kept of any text field a worker sends (messages, code lines, function names): the rest is cut.
MAX_FIELD_CHARS = 600
#: Most frames of a traceback a worker may name (``frames_text``).
MAX_FRAMES = 3
#: Characters of a failing call's own output quoted in its feedback.
QUOTED_OUTPUT_CHARS = 800
#: The line a notebook's cell guard prints when a top-level statement raises at import
#: (``notebook_code._CELL_GUARD``), and how many such lines of one module are kept.
_CELL_FAILED = re.compile(r"^.{1,300}: cell \d+ raised .{1,400} while the module was imported; "
                          r"the rest of the cell was left out$")
MAX_CELL_FAILURES = 5


def field(value: Any, limit: int = 200) -> str:
    """A text field of a worker's reply: a string, cut to ``limit`` characters, control characters escaped."""
    text = value if isinstance(value, str) else str(value) if isinstance(value, (int, float)) else ""
    text = printable(text)
    return text if len(text) <= limit else text[:limit] + "..."


def capped_output(stdout: str) -> str:
    """A call's captured output as the worker sent it, cut to what the worker's own cap keeps."""
    from autograder.harness.worker import MAX_CAPTURED_CHARS

    return stdout if len(stdout) <= MAX_CAPTURED_CHARS + 200 else stdout[-(MAX_CAPTURED_CHARS + 200):]


def frames_text(frames, label: str) -> str:
    if not isinstance(frames, list) or not frames:
        return ""
    lines = []
    for frame in frames[-MAX_FRAMES:]:
        if isinstance(frame, list) and len(frame) == 3:
            lineno, function, code = frame
            function = field(function, 80)
            place = f"line {field(lineno, 12)}" + (f", in {function}" if function != "<module>" else "")
            lines.append(f"\n  at {label.split('.')[0]}.py {place}: {field(code)}")
    return "".join(lines)


def quote_output(stdout: str) -> str:
    """The end of a call's output for its feedback: its last whole lines, saying when it was cut."""
    text = stdout.strip()
    if not text:
        return ""
    if len(text) <= QUOTED_OUTPUT_CHARS:
        return f"\n  (it printed: {text})"
    tail = text[-QUOTED_OUTPUT_CHARS:]
    if "\n" in tail:
        tail = tail[tail.index("\n") + 1:]
    lines = tail.count("\n") + 1
    return f"\n  (its output was long; its last {lines} line(s):)\n{tail}"


def raise_failure(reply: dict, label: str, stdout: str, box: sandbox.Sandbox) -> None:
    kind = reply.get("kind")
    message = field(reply.get("message", ""), 800)
    module = label.split(".")[0]
    quoted = ""
    if stdout.strip():
        quoted = quote_output(stdout)
    if kind == "not_implemented":
        where = field(reply.get("where"), 80) or label.split(".", 1)[1]
        called = label.split(".", 1)[1]
        if where != called:
            raise NotImplementedByStudent(
                f"{module}.{where} is not implemented yet (it still raises NotImplementedError; {label} calls it)"
            )
        raise NotImplementedByStudent(f"{label} is not implemented yet")
    if kind == "exit":
        raise StudentException(f"{label} {message} instead of returning its answer", stdout=stdout)
    if kind == "exception":
        hint = ""
        message = message.rstrip(": ")
        if message.startswith("MemoryError") and box.address_space:
            hint = f" (the memory limit is {box.address_space / 2**30:.1f} GiB)"
        elif message.startswith("BlockingIOError") and box.privilege_drop:
            hint = f" (too many processes: the limit is {box.processes})"
        located = frames_text(reply.get("where"), module + ".py")
        raise StudentException(f"{label} raised {message}{hint}{located}{quoted}", stdout=stdout)
    if kind == "missing":
        raise MissingFunction(f"{module}.py has no function {label.split('.', 1)[1]}")
    if kind == "bad_output":
        raise BadOutput(f"{label} returned something the grader cannot accept: {message}")
    # Any other kind (a worker whose code the student changed): the student's failure, never a grader error.
    raise StudentCrash(f"{label} failed in its worker process with an answer the grader does not know "
                       f"({field(kind, 40)}: {message[:200]})")


def cell_failures(stdout: Any) -> list[str]:
    """The cell guard's lines in a successful import's output: which notebook cell raised, at which line.

    The import still succeeded (the guard skipped the rest of that cell), so
    nothing else would tell the student that part of a cell never ran.  The
    output is the student's own process's; a forged line only misleads its
    author, and each line is escaped and capped like any reply field.
    """
    if not isinstance(stdout, str):
        return []
    lines = [line for line in stdout.splitlines() if _CELL_FAILED.match(line)]
    return [field(line, MAX_FIELD_CHARS) for line in lines[:MAX_CELL_FAILURES]]
