"""The registry of exercise modules: the one place that names them.

Every part of the course derives its list of modules from ``EXERCISES``:
the loader (``course_rl.impl``), the notebooks, the grader's fixtures, its
submission reader, results and CLIs, the expected data, the benchmarks and
the project's tests.  Nothing else spells the list out (tests/test_registry.py
checks that).

Adding a module ``m`` means adding one entry below, in its place in the
teaching order, plus its solution file ``solutions/m.py`` (``course-rl build``
generates ``exercises/m.py`` from it) and its grading-test file
``autograder/tests/test_m.py``.  The points live in the grading tests'
markers, not here.

Pure data and stdlib: importing it costs nothing beyond ``course_rl`` itself.
"""

from __future__ import annotations

import re
from dataclasses import dataclass


@dataclass(frozen=True)
class Exercise:
    """One exercise module.

    ``name``  the module's file stem (``solutions/<name>.py``, the grading
              fixture ``<name>``, the notebook ``<name>.ipynb``); a Python
              identifier;
    ``title`` the notebook's heading when the solution's docstring has none.
    """

    name: str
    title: str


#: The exercise modules, in teaching order (the order of every listing and report).
EXERCISES: tuple[Exercise, ...] = (
    Exercise("dp", "Dynamic programming"),
    Exercise("mc", "Monte Carlo policy evaluation"),
    Exercise("td", "Temporal-difference learning: TD(0)"),
    Exercise("q_learning", "Control: Q-learning and SARSA"),
    Exercise("reinforce", "Policy gradient: REINFORCE"),
)

#: The modules' names, in teaching order.
MODULES: tuple[str, ...] = tuple(exercise.name for exercise in EXERCISES)

#: Each module's notebook title.
TITLES: dict[str, str] = {exercise.name: exercise.title for exercise in EXERCISES}


def alternation(modules: tuple[str, ...] = MODULES) -> str:
    """A regular-expression group body matching exactly one module name: ``dp|mc|...`` (escaped).

    Longest names first, so that no name is cut short by another that is its prefix.
    """
    return "|".join(re.escape(m) for m in sorted(modules, key=len, reverse=True))


def _check(exercises: tuple[Exercise, ...]) -> None:
    names = [e.name for e in exercises]
    bad = [n for n in names if not n.isidentifier()]
    if bad or len(set(names)) != len(names):
        raise ValueError(f"course_rl.registry: module names must be distinct identifiers, got {names}")


_check(EXERCISES)
