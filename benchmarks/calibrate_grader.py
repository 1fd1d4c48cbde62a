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
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COURSE_RL = str(Path(sys.executable).with_name("course-rl"))


INFRA = re.compile(r"did not finish within|timed out|time limit|crashed|killed|worker")


def grade_with_retries(path: str, seed: int, out_dir: Path, retries: int = 2) -> tuple[dict, int]:
    """Grade; regrade (up to ``retries`` times) when the only failures are time-outs or harness trouble."""
    for attempt in range(retries + 1):
        result = grade(path, seed, out_dir)
        failed = [t for t in result["tests"] if t["score"] < t["max_score"]]
        if not failed or not all(INFRA.search(t.get("output", "")) for t in failed):
            return result, attempt
    return result, retries


def grade(path: str, seed: int, out_dir: Path) -> dict:
    out = out_dir / f"seed{seed}.json"
    # Generous limits: on a loaded machine a worker's import (numpy, gymnasium) can
    # exceed the default 10 s; calibration is about the tests' statistics.
    proc = subprocess.run([COURSE_RL, "grade", path, "--seed", str(seed), "--json", str(out), "--quiet",
                           "--time-limit", "120", "--import-time-limit", "120", "--submission-time-limit", "1200"],
                          cwd=ROOT, capture_output=True, text=True, timeout=1800)
    if not out.is_file():  # the grader itself failed: report it as harness trouble, not a test failure
        return {"score": 0, "max_score": 1, "tests": [{"name": "(course-rl grade produced no results.json)",
                                                         "score": 0, "max_score": 1,
                                                         "output": "worker/harness: " + proc.stderr[-300:]}]}
    return json.loads(out.read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", nargs="?", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--path", default="solutions")
    parser.add_argument("--first-seed", type=int, default=1)
    args = parser.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.n)
    failures = collections.Counter()  # test name -> assertion failures (the test judged the reference wrong)
    infra = collections.Counter()  # test name -> time-outs / harness trouble (machine load, not the test's statistics)
    tests = collections.Counter()
    examples = {}
    bad_seeds = []
    retried = 0
    start = time.time()
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.jobs) as pool:
        results = pool.map(lambda s: grade_with_retries(args.path, s, Path(tmp)), seeds)
        for done, (seed, result) in enumerate(zip(seeds, results), 1):
            result, attempts = result
            retried += attempts
            seed_bad = False
            for test in result["tests"]:
                tests[test["name"]] += 1
                if test["score"] < test["max_score"]:
                    text = test.get("output", "")
                    if INFRA.search(text):
                        infra[test["name"]] += 1
                        examples.setdefault("(time-out) " + test["name"], f"seed {seed}: {text[:300]}")
                    else:
                        failures[test["name"]] += 1
                        examples.setdefault(test["name"], f"seed {seed}: {text[:600]}")
                        seed_bad = True
            if seed_bad:
                bad_seeds.append(seed)
            if done % 10 == 0:
                print(f"  ... {done} seeds, {len(bad_seeds)} with an assertion failure, "
                      f"{sum(infra.values())} time-outs ({time.time() - start:.0f} s)", flush=True)
    elapsed = time.time() - start
    print(f"seeds: {args.n} ({seeds.start}..{seeds.stop - 1}), implementation: {args.path}, {elapsed:.0f} s")
    print(f"seeds where a test judged the implementation wrong: {len(bad_seeds)} {bad_seeds[:20]}")
    print(f"time-outs / harness failures (machine load, counted apart): {sum(infra.values())} "
          f"(after {retried} regrading(s) of seeds whose only failures were time-outs)")
    print("per test: assertion failures / time-outs / seeds run")
    for name in sorted(tests):
        print(f"  {failures[name]:4d} {infra[name]:4d} / {tests[name]:4d}   {name[:110]}")
    for name, text in examples.items():
        print(f"\nexample failure of {name}:\n{text}")
    return 0 if not bad_seeds else 1


if __name__ == "__main__":
    raise SystemExit(main())
