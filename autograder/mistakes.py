"""The catalog of known mistakes: the names, titles and hints the feedback gives.

A mistake is recognised by *computing the mistaken answer* on the very inputs
of a failing case and comparing it with the student's output: each grading
test file computes its known mistakes' answers in its oracle region
(``mistaken_<what>(...) -> {mistake name: answer}``, see
docs/ADDING_AN_EXERCISE.md) and passes them to ``autograder.feedback``.  The
feedback names a mistake (and gives its hint) only when it explains the
failure: the output matches that mistake's answer on every failing case of
the test where its answer is known and differs from the right one
(``feedback.explained_by``); a case on which two mistakes coincide does not
decide between them.  Statistical tests compare the student's estimate with
the *expectation* of the mistaken estimator instead.

Where a mistake is declared:

* a module's own mistakes are declared in its grading-test file
  ``autograder/tests/test_<m>.py``, next to its EXERCISE, as a literal::

      MISTAKES = {
          "sarsa_with_max": ("SARSA with a max", "SARSA's target uses the action actually taken next ..."),
      }

  (name -> (title, hint); outside the ORACLE region, so that public copies
  keep it: the names and hints are what students read).  The file is read
  with ``ast`` (``course_rl.registry.declaration``), never imported;
* ``CATALOG`` below keeps only the mistakes that several modules (or the
  shared feedback code) use.

``catalog()`` is the two together; a name is unique course-wide (a module may
not redeclare a shared name or another module's).  A malformed declaration is
a ``MistakeDeclarationError`` naming the file and line, in one line.

This module is public (it ships in every copy of the course) and imports
nothing of the grader.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Mistake:
    title: str
    hint: str


CATALOG: dict[str, Mistake] = {
    # -- values and backups
    "missing_gamma": Mistake("a missing gamma", "the future value is discounted: multiply it by gamma."),
    "modified_input": Mistake("the input array was modified", "return a new array and leave the argument unchanged."),
    "policy_ignored": Mistake("the policy is ignored (uniform actions)",
                              "weight each action by pi(a|s) = policy[s, a]."),
    # -- Monte Carlo
    "alpha_ignored": Mistake("alpha ignored", "move by alpha times the error: V += alpha (target - V)."),
    "reset_with_seed": Mistake(
        "resetting the env with the same seed every episode",
        "the caller seeds the env once; each episode starts with a plain env.reset() (no seed), "
        "otherwise every episode is the same."),
    # -- TD and control
    "terminal_bootstrap": Mistake(
        "bootstrapping from a terminal state", "when terminated is True the target is r alone: V(terminal) = 0."),
    "no_bootstrap_on_truncation": Mistake(
        "no bootstrap on truncation",
        "a time limit (truncated) is not a terminal state: the target still uses gamma V(s')."),
    "episode_not_ended_at_truncation": Mistake(
        "the episode not ended at the time limit",
        "an episode ends when the env says terminated OR truncated; after truncated=True start the next "
        "episode with env.reset() instead of stepping on."),
    "delta_after_update": Mistake(
        "the TD error returned after the update",
        "compute delta = target - V(s) before changing V(s) and return that."),
    "not_in_place": Mistake("the table was not updated in place", "write the new value into the array you were given."),
    # -- exploration
    "softmax_overflow": Mistake(
        "softmax overflow", "subtract the maximum (of beta*q, of each row of theta) before exp: exp(1000) is inf."),
    "greedy_instead_of_sampling": Mistake("the most likely action instead of a sample",
                                          "draw the action with rng.choice(A, p=probabilities)."),
    # -- policy gradient
    "global_rng": Mistake(
        "the global random generator used",
        "draw every random number from the rng argument (rng.random(), rng.choice(...)), "
        "never np.random.* or random.*."),
}


#: How a module's declaration reads, for the messages.
DECLARATION = 'MISTAKES = {"<name>": ("<title>", "<hint>"), ...}'


class MistakeDeclarationError(ValueError):
    """A module's MISTAKES cannot be read; the message names the file and line and says why, in one line."""


def declared_mistakes(path: Path) -> dict[str, Mistake]:
    """The mistakes a grading-test file declares in its top-level ``MISTAKES`` literal ({} if it has none).

    Read with ``ast``, never imported (as the registry reads EXERCISE).  Each
    entry is ``"name": ("title", "hint")``: a name that is a Python identifier,
    a title and a hint that are one non-empty line each.
    """
    from course_rl import registry

    try:
        source = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise MistakeDeclarationError(f"{path}: cannot read it to find its MISTAKES: {error}") from None
    try:
        statement = registry.declaration(source, str(path), name="MISTAKES")
    except registry.RegistryError as error:
        raise MistakeDeclarationError(str(error)) from None
    if statement is None:
        return {}
    where = f"{path} line {statement.lineno}"
    try:
        value = ast.literal_eval(statement.value) if statement.value is not None else None
    except ValueError:
        raise MistakeDeclarationError(f"{where}: MISTAKES must hold literals only (no names, calls or "
                                      f"expressions): {DECLARATION}") from None
    if not isinstance(value, dict):
        raise MistakeDeclarationError(f"{where}: MISTAKES must be a literal dict: {DECLARATION}")
    found: dict[str, Mistake] = {}
    for name, entry in value.items():
        if not (isinstance(name, str) and name.isidentifier()):
            raise MistakeDeclarationError(f"{where}: the mistake name {name!r} is not a Python identifier")
        if not (isinstance(entry, tuple) and len(entry) == 2
                and all(isinstance(text, str) and text.strip() and "\n" not in text for text in entry)):
            raise MistakeDeclarationError(f"{where}: MISTAKES[{name!r}] must be a (title, hint) pair of "
                                          f"one-line strings: {DECLARATION}")
        found[name] = Mistake(*entry)
    return found


_CATALOG_CACHE: dict[str, Mistake] | None = None


def catalog() -> dict[str, Mistake]:
    """Every known mistake of the course: the shared ``CATALOG``, then each module's own, in teaching order.

    Read once per process from the registry's grading-test files.  A module
    that redeclares a shared name or another module's is a
    ``MistakeDeclarationError`` naming both files.
    """
    global _CATALOG_CACHE
    if _CATALOG_CACHE is None:
        from course_rl import registry

        merged = dict(CATALOG)
        owner = dict.fromkeys(CATALOG, "autograder/mistakes.py (the shared CATALOG)")
        for exercise in registry.EXERCISES:
            for name, mistake in declared_mistakes(exercise.source).items():
                if name in merged:
                    raise MistakeDeclarationError(
                        f"{exercise.source}: the mistake {name!r} is already declared in {owner[name]}; "
                        "a mistake name is unique in the course (use the shared one, or another name)")
                merged[name] = mistake
                owner[name] = exercise.source.name
        _CATALOG_CACHE = merged
    return _CATALOG_CACHE


def describe(names: list[str]) -> list[str]:
    """Feedback lines naming each mistake and its hint."""
    known = catalog()
    lines = []
    for name in names:
        m = known[name]
        lines.append(f"  this looks like a known mistake: {m.title} [{name}]")
        lines.append(f"  hint: {m.hint}")
    return lines
