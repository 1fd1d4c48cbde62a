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
from course_rl.registry import MODULES, module_of_test_file

TESTS_DIR = Path(__file__).resolve().parent.parent / "tests"


def test_modules() -> list[str]:
    """The grading-test modules of every exercise module, in teaching order: ``test_<m>.py``, ``test_<m>_*.py``."""
    files = sorted(TESTS_DIR.glob("test_*.py"))
    return [path.stem for module in MODULES for path in files if module_of_test_file(path.name) == module]


def compute() -> dict:
    builders = {}
    for name in test_modules():
        builders.update(feedback.expected_builders(importlib.import_module(f"autograder.tests.{name}")))
    return {key: feedback.encode(function()) for key, function in sorted(builders.items())}


def main() -> None:
    data = compute()
    Path(feedback.DATA_FILE).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(data)} entries to {feedback.DATA_FILE}")


if __name__ == "__main__":
    main()
