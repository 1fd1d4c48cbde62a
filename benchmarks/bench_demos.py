"""How long each demo's default run takes, as a student starts it: ``course-rl demo NAME``.

    python benchmarks/bench_demos.py [--rounds 3] [NAME ...]

The budget: every demo's default run within a few seconds on a quiet 2-core
machine.  The demos (every ``DEMO`` declaration, ``course_rl.demos.cli``) run
interleaved, one round after another, each as a subprocess of the installed
``course-rl`` on the reference solutions, output discarded; printed per run:
wall time, CPU seconds of the child and the 1-minute load average before it,
then the median per demo, slowest first, with ``course-rl demo --help`` (the
start-up alone) as the yardstick.  Bytecode caching on, as a student has it
(a ``PYTHONDONTWRITEBYTECODE`` here is left out of the children's environment).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))
CHILD_ENV = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}


def timed(args: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s of the child, load average before) of one ``course-rl`` run."""
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run([COURSE_RL, *args], capture_output=True, text=True, cwd=ROOT, env=CHILD_ENV)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"course-rl {' '.join(args)} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), load


def main() -> None:
    from course_rl.demos.cli import declared_demos

    names = list(declared_demos())
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demos", nargs="*", choices=[[], *names], metavar="NAME", default=[])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    chosen = args.demos or names
    commands = {"(start-up: demo --help)": ["demo", "--help"],
                **{name: ["demo", name, "--impl", "solutions"] for name in chosen}}
    subprocess.run([COURSE_RL, "demo", "--help"], capture_output=True, cwd=ROOT, env=CHILD_ENV)  # bytecode cache
    runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name in commands}
    for r in range(args.rounds):
        for name, command in commands.items():
            wall, cpu, load = timed(command)
            runs[name].append((wall, cpu, load))
            print(f"round {r + 1}  {name:24s} wall {wall:6.2f} s  cpu {cpu:6.2f} s  load before {load:5.2f}",
                  flush=True)
    print()
    medians = {name: (statistics.median(w for w, _, _ in rs), statistics.median(c for _, c, _ in rs))
               for name, rs in runs.items()}
    for name, (wall, cpu) in sorted(medians.items(), key=lambda item: -item[1][0]):
        print(f"median   {name:24s} wall {wall:6.2f} s  cpu {cpu:6.2f} s")


if __name__ == "__main__":
    main()
