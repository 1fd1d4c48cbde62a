"""The course-rl autograder: grading tests of student code and the engine that runs them.

From a notebook cell or a script::

    import autograder
    autograder.check(["dp"])                  # your exercises/ against the tests
    autograder.check(path="my_folder")        # another folder of dp.py, mc.py, ...

``check`` prints the same report as ``course-rl check`` and returns its exit
code (0 all passed, 1 some failed, 2 usage error).  It runs the check in a
fresh process, so it always sees the current version of your files.

The pieces: ``autograder.harness`` (the engine: workers, protocol, sandbox,
pytest plugin), ``autograder/tests`` (the grading tests), ``cli_check`` and
``cli_grade`` (the commands).
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["check"]


def check(modules=None, path: str = "exercises", *, tests: str | None = None, seed: int | None = None) -> int:
    """Run ``course-rl check`` on ``modules`` (a name, a list, or None for all); print; return the exit code."""
    if isinstance(modules, str):
        modules = [modules]
    command = [sys.executable, "-m", "course_rl.cli", "check", *(modules or []), "--path", str(path)]
    if tests is not None:
        command += ["--tests", str(tests)]
    if seed is not None:
        command += ["--seed", str(int(seed))]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert process.stdout is not None  # stdout=PIPE
    for line in process.stdout:  # stream, so a notebook shows progress
        print(line, end="")
    return process.wait()
