"""Write autograder/data/expected.json: the oracle's answers for the visible tests' fixed cases.

Public copies of the course (the wheel, the student handout) hold the grading
test files without their oracle regions; their visible tests read the
expected values (and the mistaken answers used to name mistakes) from this
file through the ``expected_data`` fixture (``autograder.feedback.expected_for``),
under ``"<module>::<test name>"``.  Each value is what the test file's
``expected_<test name>()`` returns.  Regenerate after a visible case or the
oracle changes (``tests/test_grading_content.py`` fails while the file is
stale):

    python autograder/data/make_expected.py
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from autograder import feedback
from course_rl.registry import MODULES

TESTS_DIR = Path(__file__).resolve().parent.parent / "tests"


def test_modules() -> list[str]:
    """The grading-test modules of every exercise module: ``test_<m>.py`` and any ``test_<m>_*.py``."""
    names = []
    for module in MODULES:
        names += sorted(path.stem for path in TESTS_DIR.glob(f"test_{module}*.py")
                        if path.stem == f"test_{module}" or path.stem.startswith(f"test_{module}_"))
    return names


def compute() -> dict:
    builders = {}
    for name in test_modules():
        builders.update(feedback.expected_builders(importlib.import_module(f"autograder.tests.{name}")))
    builders.update(feedback.registry())  # tests not yet moved to expected_<test name>() builders
    return {key: feedback.encode(function()) for key, function in sorted(builders.items())}


def main() -> None:
    data = compute()
    Path(feedback.DATA_FILE).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(data)} entries to {feedback.DATA_FILE}")


if __name__ == "__main__":
    main()
