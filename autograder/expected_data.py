"""autograder/data/expected.json: the oracle's answers for the visible tests' fixed cases (``course-rl build``).

Public copies of the course (the wheel, the student handout) hold the grading
test files without their oracle regions; their visible tests read the
expected values (and the mistaken answers used to name mistakes) from this
file through the ``expected_data`` fixture (``autograder.feedback.expected_for``),
under ``"<module>::<test name>"``.  Each value is what the test file's
``expected_<test name>()`` returns.

``course-rl build`` regenerates the file with the stubs, and ``course-rl
build --check`` names it when it is stale (a visible case or the oracle
changed).  It runs ``python -m autograder.expected_data`` with the course
repository first on the path, so the course's own grading tests and oracle
compute it, whichever course-rl is installed.  In a public copy there is no
oracle: nothing to compute (``compute`` gives {}).

Values are compared with a tolerance of 1e-12 (``stale_entries``): an entry
whose numbers moved only in their last bits (another BLAS, another machine) is
not stale, so the committed file does not churn.

Beside it, ``autograder/data/expected_sources.json`` records what the data
was computed from (``sources``): a hash of every course_rl and autograder
module the builders imported, of each grading-test file, and the numpy and
gymnasium versions.  Where the oracle is (the course repository, the
Gradescope bundle), a visible test reads its committed data instead of
running its builder when all of these are unchanged
(``autograder.feedback.expected_for``): the builders are pure functions of
them, and a few re-run whole training loops (two seconds of a whole check).
Any edit to such a file makes its tests build live again, until the next
``course-rl build``; ``build --check`` names the file when the hashes are out
of date (a version difference alone makes the data live, not stale: CI may
install newer releases than the committed ones).
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from autograder import feedback
from course_rl.registry import MODULES, module_of_test_file

TESTS_DIR = Path(__file__).resolve().parent / "tests"
#: Absolute tolerance of the comparison of a committed value with a live one.
ATOL = 1e-12


def test_modules() -> list[str]:
    """The grading-test modules of every exercise module, in teaching order: ``test_<m>.py``, ``test_<m>_*.py``."""
    files = sorted(TESTS_DIR.glob("test_*.py"))
    return [path.stem for module in MODULES for path in files if module_of_test_file(path.name) == module]


def compute() -> dict:
    """``{data key: encoded value}`` of every ``expected_<test>()`` builder of the grading tests."""
    builders = {}
    for name in test_modules():
        builders.update(feedback.expected_builders(importlib.import_module(f"autograder.tests.{name}")))
    return {key: feedback.encode(function()) for key, function in sorted(builders.items())}


def sources() -> dict:
    """What the data computed in this process depends on (call after ``compute``).

    ``{"versions": feedback.library_versions(), "modules": {dotted name: hash},
    "tests": {data-key prefix: hash}}``: ``modules`` every course_rl /
    autograder module imported so far except the grading-test files, which
    are under ``tests`` by the prefix of their data keys (``"dp"`` for
    test_dp.py), so that an edit to one module's tests leaves the others'
    data current.
    """
    modules, tests = {}, {}
    for name, module in sorted(sys.modules.items()):
        origin = getattr(module, "__file__", None)
        if not origin or not origin.endswith(".py") or name.split(".")[0] not in ("course_rl", "autograder"):
            continue
        if name.startswith("autograder.tests.test_"):
            tests[name.rsplit(".", 1)[1][len("test_"):]] = feedback.source_hash(origin)
        else:
            modules[name] = feedback.source_hash(origin)
    return {"versions": feedback.library_versions(), "modules": modules, "tests": tests}


def stale_sources(committed: dict, live: dict) -> bool:
    """Whether the committed sources record differs from the live one in a hash (versions aside)."""
    return any(committed.get(part) != live.get(part) for part in ("modules", "tests"))


def text(data: dict) -> str:
    """The file's text for ``data``, as committed."""
    return json.dumps(data, indent=1, sort_keys=True) + "\n"


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        try:
            return bool(np.shape(a) == np.shape(b) and np.allclose(np.asarray(a, dtype=float),
                                                                    np.asarray(b, dtype=float),
                                                                    atol=ATOL, rtol=0.0, equal_nan=True))
        except (TypeError, ValueError):
            return False
    return bool(a == b)


def stale_entries(committed: dict, live: dict) -> list[str]:
    """The keys whose committed value is missing, gone or differs from the live one (beyond ``ATOL``)."""
    keys = sorted(set(committed) | set(live))
    return [key for key in keys if key not in committed or key not in live
            or not _same(feedback.decode(committed[key]), feedback.decode(live[key]))]


def _committed(path: Path) -> dict:
    try:
        committed = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return committed if isinstance(committed, dict) else {}


def main() -> int:
    """Print one JSON line for ``course-rl build``: the data file's and the sources file's state.

    ``{"path", "stale": [keys], "text", "sources_path", "sources_stale": bool, "sources_differ": bool,
    "sources_text"}``: ``sources_stale`` a hash differs (``build --check`` names the file), ``sources_differ``
    anything does, versions included (``build`` rewrites it).
    """
    live = compute()
    live_sources = sources()
    path, sources_path = Path(feedback.DATA_FILE), Path(feedback.SOURCES_FILE)
    stale = stale_entries(_committed(path), live)
    committed_sources = _committed(sources_path)
    sys.stdout.write(json.dumps({
        "path": str(path), "stale": stale, "text": text(live),
        "sources_path": str(sources_path), "sources_stale": stale_sources(committed_sources, live_sources),
        "sources_differ": committed_sources != live_sources,
        "sources_text": text(live_sources),
    }) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
