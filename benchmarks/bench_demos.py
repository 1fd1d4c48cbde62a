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
import statistics

from timing import timed, warm_up  # (benchmarks/timing.py: the script's folder is on the path)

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
    warm_up(["demo", "--help"])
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
