"""What one module costs `course-rl check --path solutions`: the whole course with and without it, side by side.

    python benchmarks/bench_module_check.py MODULE [--rounds 5]

Per round, interleaved (so that a change of the machine's load hits all three
alike): ``check MODULE`` alone, ``check`` of every module, and ``check`` of
every module but MODULE; each as a subprocess of the installed command line,
wall-clock, with the 1-minute load average before it.  Prints every run, then
the medians and best times, and the module's share: (all) - (all but it).
Budgets of issue 23: one module's check <= 2 s, its share <= 0.5 s.  Run on a
quiet machine: on a loaded one every figure is pessimistic.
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
sys.path.insert(0, str(ROOT))
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))


def timed(modules: list[str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the command and all its processes) of one check."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run([COURSE_RL, "check", *modules, "--path", "solutions", "--quiet"], cwd=ROOT,
                          capture_output=True, text=True)
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"check {' '.join(modules)} failed:\n{proc.stdout}{proc.stderr}")
    return seconds, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    from course_rl.registry import MODULES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("module", choices=list(MODULES))
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    others = [m for m in MODULES if m != args.module]
    runs: dict[str, list[float]] = {"alone": [], "all": [], "all but it": []}
    cpu: dict[str, list[float]] = {label: [] for label in runs}
    for r in range(args.rounds):
        for label, modules in (("alone", [args.module]), ("all", list(MODULES)), ("all but it", others)):
            load = os.getloadavg()[0]
            wall, seconds = timed(modules)
            runs[label].append(wall)
            cpu[label].append(seconds)
            print(f"round {r + 1}: {label:<11} wall {wall:6.2f} s, CPU {seconds:6.2f} s  (load before {load:.2f})",
                  flush=True)
    print(f"\n{'':<12}{'wall median':>12}{'wall best':>10}{'CPU median':>12}")
    for label, values in runs.items():
        print(f"{label:<12}{statistics.median(values):12.2f}{min(values):10.2f}{statistics.median(cpu[label]):12.2f}")
    share = [a - b for a, b in zip(runs["all"], runs["all but it"])]
    cpu_share = [a - b for a, b in zip(cpu["all"], cpu["all but it"])]
    print(f"{args.module}'s share of the whole check: wall median {statistics.median(share):.2f} s, best-vs-best "
          f"{min(runs['all']) - min(runs['all but it']):.2f} s, CPU median {statistics.median(cpu_share):.2f} s "
          f"(budget 0.5 s wall); alone: wall median {statistics.median(runs['alone']):.2f} s (budget 2 s)")


if __name__ == "__main__":
    main()
