"""Calibrate the grader: the reference solutions must get full marks on every grading seed.

Runs ``course-rl grade solutions --seed K`` for K = 1..N (default 200) and
prints the number of seeds, the failures per test, and the time.  Not part
of the CI suite (CI runs two seeds in tests/test_grading_content.py).

    python benchmarks/calibrate_grader.py [N] [--jobs J] [--path DIR]

Each statistical test is designed for a false-failure probability <= 1e-5
(derived bounds: exact binomial regions, Hoeffding/Azuma); with N seeds the
expected number of false failures per test is <= N * 1e-5, so any failure
here is a bug in the test, not bad luck.
"""

from __future__ import annotations

import argparse
import collections
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))


def grade(path: str, seed: int, out_dir: Path) -> dict:
    out = out_dir / f"seed{seed}.json"
    subprocess.run([COURSE_RL, "grade", path, "--seed", str(seed), "--json", str(out), "--quiet"],
                   cwd=ROOT, capture_output=True, text=True, timeout=600)
    return json.loads(out.read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", nargs="?", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--path", default="solutions")
    parser.add_argument("--first-seed", type=int, default=1)
    args = parser.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.n)
    failures = collections.Counter()
    tests = collections.Counter()
    bad_seeds = []
    start = time.time()
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.jobs) as pool:
        for seed, result in zip(seeds, pool.map(lambda s: grade(args.path, s, Path(tmp)), seeds)):
            for test in result["tests"]:
                tests[test["name"]] += 1
                if test["score"] < test["max_score"]:
                    failures[test["name"]] += 1
            if result["score"] < result["max_score"]:
                bad_seeds.append(seed)
    elapsed = time.time() - start
    print(f"seeds: {args.n} ({seeds.start}..{seeds.stop - 1}), implementation: {args.path}, {elapsed:.0f} s")
    print(f"seeds with less than full marks: {len(bad_seeds)} {bad_seeds[:20]}")
    width = max(len(n) for n in tests)
    for name in sorted(tests):
        print(f"  {failures[name]:4d} / {tests[name]:4d} failed   {name[:110]}")
    return 0 if not bad_seeds else 1


if __name__ == "__main__":
    raise SystemExit(main())
