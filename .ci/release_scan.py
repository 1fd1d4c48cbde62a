"""Scan distributions for course secrets, and say what each holds (called by .ci/release-check).

    python .ci/release_scan.py --course REPO [--secret-free] TARGET ...

A TARGET is a wheel (.whl), an sdist (.tar.gz), a zip, or a folder.  For
each it prints its top-level names, file count and size.  With
``--secret-free`` it also fails (exit 1) when a target holds

* a distinctive line of any reference function: for every function of
  ``REPO/solutions/<m>.py`` that holds a solution block
  (``course_rl.build.split_solution``), the longest line of its solution that
  the module's stub (``make_stub``) does not contain;
* a hidden grading test of ``REPO/autograder/tests`` (``def``/``class`` of
  the name ``autograder.publish.hidden_test_names`` lists);
* the oracle: a ``def``/``class`` of the oracle region of a grading-test file
  (``autograder.publish.oracle_regions``) in a file under
  ``autograder/tests/`` of the target (elsewhere such names are legitimate:
  ``def q_from_v`` is a stub in exercises/dp.py), or an oracle marker line;
* a secret path (``autograder.publish.SECRET``: solutions/, the oracle, the
  expected-data generator).

As a control, every distinctive line must be found in ``REPO/solutions`` by
the same search, and every hidden test name in ``REPO/autograder/tests``:
a search that finds nothing there would prove nothing here.

Runs with the installed wheel's interpreter: it imports course_rl and
autograder.publish from the distribution under test.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tarfile
import zipfile
from pathlib import Path

from autograder import publish
from course_rl.build import make_stub, split_solution


def members(target: Path) -> dict[str, bytes]:
    """Relative name -> bytes; an sdist's top folder (``course_rl-X.Y/``) is stripped."""
    files: dict[str, bytes] = {}
    if target.is_dir():
        for path in sorted(target.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                files[path.relative_to(target).as_posix()] = path.read_bytes()
    elif target.name.endswith(".tar.gz"):
        with tarfile.open(target) as archive:
            for info in archive.getmembers():
                if info.isfile():
                    handle = archive.extractfile(info)
                    assert handle is not None
                    files[info.name.split("/", 1)[1] if "/" in info.name else info.name] = handle.read()
    else:
        with zipfile.ZipFile(target) as archive:
            for name in archive.namelist():
                if not name.endswith("/"):
                    files[name] = archive.read(name)
    return files


def as_text(name: str, data: bytes) -> str:
    """A file's text; a notebook's as its cells' sources (in JSON a quote would be escaped)."""
    text = data.decode("utf-8", errors="replace")
    if name.endswith(".ipynb"):
        try:
            cells = json.loads(text)["cells"]
        except (ValueError, KeyError, TypeError):
            return text
        return "\n".join("".join(c["source"]) if isinstance(c["source"], list) else c["source"] for c in cells)
    return text


def distinctive_lines(solutions: Path) -> dict[str, str]:
    """``module.function`` -> the longest line of its solution block that its stub does not have."""
    found: dict[str, str] = {}
    for path in sorted(solutions.glob("*.py")):
        if path.name == "__init__.py":
            continue
        source = path.read_text(encoding="utf-8")
        stub = make_stub(source, str(path))  # what students get: a line found in it distinguishes nothing
        for segment in split_solution(source, str(path)):
            if not segment.has_solution:
                continue
            candidates = [line.strip() for line in segment.source.splitlines()
                          if line.strip() and not line.strip().startswith("#") and line.strip() not in stub]
            if candidates:
                found[f"{path.stem}.{segment.name}"] = max(candidates, key=len)
    return found


def hidden_tests(tests: Path) -> dict[str, list[str]]:
    """Test file name -> its hidden tests' names."""
    return {path.name: publish.hidden_test_names(path.read_text(encoding="utf-8"), str(path))
            for path in sorted(tests.rglob("test_*.py"))}


def oracle_definitions(tests: Path) -> dict[str, list[str]]:
    """Test file name -> the top-level definitions inside its oracle region(s)."""
    import ast

    found: dict[str, list[str]] = {}
    for path in sorted(tests.rglob("test_*.py")):
        source = path.read_text(encoding="utf-8")
        regions = publish.oracle_regions(source, str(path))
        found[path.name] = [node.name for node in ast.parse(source).body
                            if isinstance(node, (ast.FunctionDef, ast.ClassDef))
                            and any(first < node.lineno < last for first, last in regions)]
    return found


def describe(target: Path, files: dict[str, bytes]) -> str:
    tops = sorted({name.split("/")[0] for name in files})
    size = target.stat().st_size if target.is_file() else sum(len(d) for d in files.values())
    return f"{target.name}: {len(files)} files, {size / 1024:.0f} kB; top level: {', '.join(tops)}"


def leaks(files: dict[str, bytes], lines: dict[str, str], hidden: dict[str, list[str]],
          oracle: dict[str, list[str]] | None = None) -> list[str]:
    texts = {name: as_text(name, data) for name, data in files.items()}
    found = [f"secret file {name}" for name in files if publish.is_secret(name)]
    grading_tests = {name: text for name, text in texts.items()
                     if name.endswith(".py") and "autograder/tests/" in f"/{name}"}
    for test_file, names in (oracle or {}).items():
        for definition in names:
            pattern = re.compile(rf"^(?:async\s+)?(?:def|class)\s+{re.escape(definition)}\b", re.MULTILINE)
            found += [f"oracle function {definition} ({test_file}) in {name}" for name, text in grading_tests.items()
                      if pattern.search(text)]
    found += [f"an oracle region in {name}" for name, text in grading_tests.items()
              if re.search(rf"^{re.escape(publish.ORACLE_BEGIN)}\s*$", text, re.MULTILINE)]
    for function, line in lines.items():
        found += [f"{function}'s line {line!r} in {name}" for name, text in texts.items() if line in text]
    for test_file, names in hidden.items():
        for test in names:
            pattern = re.compile(rf"^\s*(?:async\s+)?(?:def|class)\s+{re.escape(test)}\b", re.MULTILINE)
            found += [f"hidden test {test} ({test_file}) in {name}" for name, text in texts.items()
                      if name.endswith(".py") and pattern.search(text)]
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="release_scan.py")
    parser.add_argument("--course", required=True, type=Path,
                        help="the course repository (solutions/, autograder/tests/)")
    parser.add_argument("--secret-free", action="store_true", help="fail if a target holds a secret")
    parser.add_argument("targets", nargs="+", type=Path)
    args = parser.parse_args(argv)

    lines = distinctive_lines(args.course / "solutions")
    hidden = hidden_tests(args.course / "autograder" / "tests")
    oracle = oracle_definitions(args.course / "autograder" / "tests")
    control = {"solutions": members(args.course / "solutions"), "tests": members(args.course / "autograder" / "tests")}
    missed = [f for f, line in lines.items() if not any(line in as_text(n, d) for n, d in control["solutions"].items())]
    missed += [t for names in hidden.values() for t in names
               if not any(re.search(rf"(?:def|class)\s+{re.escape(t)}\b", as_text(n, d))
                          for n, d in control["tests"].items())]
    missed += [o for names in oracle.values() for o in names
               if not any(re.search(rf"(?:def|class)\s+{re.escape(o)}\b", as_text(n, d))
                          for n, d in control["tests"].items())]
    if not lines or not any(hidden.values()) or not any(oracle.values()) or missed:
        print(f"release-scan: the search is broken (nothing to look for, or not found at the source: {missed[:3]})")
        return 1
    if args.secret_free:
        print(f"release-scan: looking for {len(lines)} reference functions' distinctive lines and "
              f"{sum(map(len, hidden.values()))} hidden tests and {sum(map(len, oracle.values()))} oracle functions")
    status = 0
    for target in args.targets:
        files = members(target)
        print("  " + describe(target, files))
        if args.secret_free:
            found = leaks(files, lines, hidden, oracle)
            for problem in found[:10]:
                print(f"    LEAK: {problem}")
            if found:
                status = 1
                print(f"    {len(found)} leak(s) in {target.name}")
            else:
                print("    no solution line, no hidden test, no oracle, no secret file")
    return status


if __name__ == "__main__":
    sys.exit(main())
