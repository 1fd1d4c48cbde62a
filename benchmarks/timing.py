"""What the benchmarks that run ``course-rl`` as a student does share: the command, its environment, one timed run.

The children run with Python's bytecode cache on, as a student's do: a
``PYTHONDONTWRITEBYTECODE`` in the caller's environment (which recompiles every
project file on each run, about 0.7 s) is left out of theirs.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))
CHILD_ENV = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}


def timed(args: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s of the child and its children, 1-minute load average before) of one ``course-rl`` run."""
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run([COURSE_RL, *args], capture_output=True, text=True, cwd=ROOT, env=CHILD_ENV)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"course-rl {' '.join(args)} failed (exit {proc.returncode}):\n{proc.stdout[-2000:]}"
                         f"{proc.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), load


def warm_up(args: list[str]) -> None:
    """One untimed run: writes the bytecode cache, outside the figures."""
    subprocess.run([COURSE_RL, *args], capture_output=True, cwd=ROOT, env=CHILD_ENV)
