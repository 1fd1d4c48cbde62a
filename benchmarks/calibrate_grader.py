"""Calibrate the grader: the reference solutions must get full marks on every grading seed.

Runs ``course-rl grade solutions --seed K`` for K = 1..N (default 200) and
prints the number of seeds, the failures per test, and the time.  Not part
of the CI suite (CI runs two seeds in tests/test_grading_content.py).
``--variants`` grades, at each seed, the correct variants too (correct code
drawing its random numbers differently, generated from today's references
by tests/correct_variants/make_correct.py): the seed check of
``grade --seed K`` repeated over N seeds, each variant judged on the modules
it holds.

    python benchmarks/calibrate_grader.py [N] [--jobs J] [--path DIR] [--variants]

Each statistical test declares its false-failure probability (a
``false_failure`` marker; all of them together <= 1e-5 per submission,
autograder/stats.py) from derived bounds (exact binomial regions,
Hoeffding/Azuma, Freedman), so over N seeds and I implementations the
expected number of false failures is <= N * I * 1e-5: any failure here is a
bug in a test, not bad luck.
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


def grade_with_retries(impls: dict, seed: int, out_dir: Path, retries: int = 2) -> tuple[dict, int]:
    """Grade; regrade (up to ``retries`` times) when the only failures are time-outs or harness trouble."""
    for attempt in range(retries + 1):
        result = grade(impls, seed, out_dir)
        failed = [t for t in result["tests"] if t["score"] < t["max_score"]]
        if not failed or not all(INFRA.search(t.get("output", "")) for t in failed):
            return result, attempt
    return result, retries


def grade(impls: dict, seed: int, out_dir: Path) -> dict:
    """Grade every implementation ({label: folder}) at ``seed`` in one call; their tests, named "[label] test"
    (a variant's tests of modules it does not hold are left out)."""
    out = out_dir / f"seed{seed}"
    # Generous limits: on a loaded machine a worker's import (numpy, gymnasium) can
    # exceed the default 10 s; calibration is about the tests' statistics.  --force: these are
    # the seed check's own gradings (no check before them).
    proc = subprocess.run([COURSE_RL, "grade", *map(str, impls.values()), "--seed", str(seed), "--out", str(out),
                           "--quiet", "--force", "--jobs", "1", "--time-limit", "120", "--import-time-limit", "120",
                           "--submission-time-limit", "1200"],
                          cwd=ROOT, capture_output=True, text=True, timeout=1800)
    tests = []
    for label, folder in impls.items():
        path = out / f"{Path(folder).name}.json"
        if not path.is_file():  # the grader itself failed: report it as harness trouble, not a test failure
            tests.append({"name": f"[{label}] (course-rl grade produced no results)", "score": 0, "max_score": 1,
                          "output": "worker/harness: " + proc.stderr[-300:]})
            continue
        held = {p.stem for p in Path(folder).glob("*.py")}
        for test in json.loads(path.read_text())["tests"]:
            if test["name"].split(":", 1)[0] in held:
                tests.append({**test, "name": (f"[{label}] " if len(impls) > 1 else "") + test["name"]})
    return {"tests": tests}


def implementations(path: str, variants: bool, folder: Path) -> dict:
    """{label: folder}: the implementation at ``path`` and, with ``variants``, the correct variants."""
    impls = {"reference" if path == "solutions" else path: (ROOT / path) if path == "solutions" else Path(path)}
    if variants:
        sys.path.insert(0, str(ROOT / "tests" / "correct_variants"))
        import make_correct

        impls.update(make_correct.write_variants(folder))
    return impls


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", nargs="?", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--path", default="solutions")
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--variants", action="store_true", help="grade the correct variants at each seed too")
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
        impls = implementations(args.path, args.variants, Path(tmp) / "variants")
        graded = pool.map(lambda s: grade_with_retries(impls, s, Path(tmp)), seeds)
        for done, (seed, result) in enumerate(zip(seeds, graded), 1):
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
    print(f"seeds: {args.n} ({seeds.start}..{seeds.stop - 1}), implementation(s): {', '.join(impls)}, {elapsed:.0f} s")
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
