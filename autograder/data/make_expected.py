"""Write autograder/data/expected.json: the oracle's answers for the visible tests' fixed cases.

The student handout ships without autograder/oracle.py; its visible tests
read their expected values (and the mistaken answers used to name mistakes)
from this file through ``autograder.feedback.expected``.  Regenerate after a
visible case or the oracle changes:

    python autograder/data/make_expected.py
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from autograder import feedback
from course_rl.registry import MODULES

#: The grading-test modules whose functions register expected data: one per exercise module.
TEST_MODULES = [f"test_{module}" for module in MODULES]


def compute() -> dict:
    for name in TEST_MODULES:
        importlib.import_module(f"autograder.tests.{name}")
    return {key: feedback.encode(function()) for key, function in sorted(feedback.registry().items())}


def main() -> None:
    data = compute()
    Path(feedback.DATA_FILE).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(data)} entries to {feedback.DATA_FILE}")


if __name__ == "__main__":
    main()
