"""What one module adds to `course-rl check --path solutions`: the whole course, the course without it, it alone.

    python benchmarks/bench_module_check.py MODULE [--rounds 3]

The budget of a new module: at most 0.5 s added
to the whole course's check and at most 2 s for its own check, on a quiet
2-core machine.  The three commands run interleaved (all, without, alone; all,
without, alone; ...) ``--rounds`` times, each as a subprocess of the installed
``course-rl``, exactly as a student runs it.  Printed per run: wall time, CPU
seconds of the child processes and the 1-minute load average before the run;
then the medians and the difference "all - without" (what the module adds).
A load average above ~0.5 makes the figures pessimistic: run it on a quiet
machine.

``check`` grades in two sessions at once on two cores or more (``--jobs``,
default 2): the figures are what a student sees; "all --jobs 1" is the same
check in one session, for comparison.  The children run with Python's
bytecode cache on, as a student's do: a ``PYTHONDONTWRITEBYTECODE`` in the
caller's environment (which recompiles every project file on each run, about
0.7 s) is left out, and the script says so.
"""

from __future__ import annotations

import argparse
import os
import statistics

from timing import timed, warm_up  # (benchmarks/timing.py: the script's folder is on the path)

def main() -> None:
    from course_rl.registry import MODULES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("module", choices=list(MODULES))
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    others = [m for m in MODULES if m != args.module]
    if "PYTHONDONTWRITEBYTECODE" in os.environ:
        print("(PYTHONDONTWRITEBYTECODE is set here: left out of the children's environment, as a student's has it)")
    warm_up(["check", "dp", "--path", "solutions", "-q"])
    commands = {"all": ["check", "--path", "solutions", "-q"],
                "all --jobs 1": ["check", "--path", "solutions", "-q", "--jobs", "1"],
                "without": ["check", *others, "--path", "solutions", "-q"],
                "alone": ["check", args.module, "--path", "solutions", "-q"]}
    runs: dict[str, list[tuple[float, float, float]]] = {name: [] for name in commands}
    for r in range(args.rounds):
        for name, command in commands.items():
            wall, cpu, load = timed(command)
            runs[name].append((wall, cpu, load))
            print(f"round {r + 1}  {name:12s} wall {wall:6.2f} s  cpu {cpu:6.2f} s  load before {load:5.2f}")
    median = {name: (statistics.median(w for w, _, _ in rs), statistics.median(c for _, c, _ in rs))
              for name, rs in runs.items()}
    for name, (wall, cpu) in median.items():
        print(f"median   {name:12s} wall {wall:6.2f} s  cpu {cpu:6.2f} s")
    print(f"{args.module} adds {median['all'][0] - median['without'][0]:+.2f} s wall "
          f"({median['all'][1] - median['without'][1]:+.2f} s cpu) to the whole course's check "
          f"(budget +0.5 s); its own check: {median['alone'][0]:.2f} s wall (budget 2 s)")


if __name__ == "__main__":
    main()
