"""The correct variants: each module's reference with its randomness drawn another way (same contract, same law).

A grading seed is checked with them (``autograder/seed_check.py``), and the
project's tests grade them at the default seed: the grader must give every
one full marks at every seed it is used with, so a test that passes only the
reference's exact random stream is caught.

They belong to the course, module by module.  Each module declares its own in
its grading-test file, inside an ORACLE region (the edits quote the solution,
so public copies leave them out), as a top-level literal read with ``ast``
(never imported)::

    ### BEGIN ORACLE
    CORRECT_VARIANTS = {
        "inverse_cdf": ("inverse CDF on rng.random()",
                        [("<the reference's line that draws the action>",
                          "a = _cv_inverse_cdf(<its probabilities>, rng.random())")]),
    }
    ### END ORACLE

``variant -> (what it does, [(old, new), ...])``: each edit is a textual
replacement in ``solutions/<m>.py`` that must match exactly once, so a variant
is a full, correct implementation that consumes its ``rng`` differently.  The
samplers ``SAMPLERS`` (``_cv_inverse_cdf``, ``_cv_gumbel``, ``_cv_sequential``,
``_CvUniforms``) are appended to every edited module.  A variant name shared by
several modules is one implementation folder holding each of their edited
modules (graded as one submission).

What the exercise contract pins, and so what every variant keeps: the env's
stream (the caller seeds the env once; each episode starts with one plain
``env.reset()``; the same ``env.step`` calls), that ``rng`` is the agent's only
randomness, and the law of every draw.  What it does not pin is how the
Generator is consumed: the variants differ exactly there.  A sampler with
another law or another env stream is not correct and does not belong here.

Generated from today's references whenever needed, never committed as copies.
This module imports nothing of the project's tests: the variants are the
course's, read from its grading-test files.
"""

from __future__ import annotations

import ast
from pathlib import Path

#: The top-level name a grading-test file declares its correct variants under.
DECLARATION = "CORRECT_VARIANTS"

#: The samplers, appended to every edited module (names prefixed _cv_ so they never clash).
SAMPLERS = '''

# ---- samplers of the correct variants (autograder/correct_variants.py) ----
def _cv_inverse_cdf(p, u):
    """The action whose interval of the cumulative distribution holds u * sum(p), u uniform in [0, 1)."""
    p = np.asarray(p, dtype=float)
    c = np.cumsum(p)
    i = int(np.searchsorted(c, u * c[-1], side="right"))
    if i >= len(p) or p[i] <= 0:  # u * c[-1] rounded onto the very end
        i = int(np.flatnonzero(p > 0)[-1])
    return i


def _cv_gumbel(p, rng):
    """Gumbel-max: argmax_a log p(a) + G_a with G_a i.i.d. standard Gumbel is distributed as p."""
    p = np.asarray(p, dtype=float)
    logits = np.where(p > 0, np.log(np.maximum(p, 1e-300)), -np.inf)
    return int(np.argmax(logits + rng.gumbel(size=len(p))))


def _cv_sequential(p, rng):
    """One rng.uniform() comparison per action: take a with probability p(a) / (mass of a and the actions after it)."""
    p = np.asarray(p, dtype=float)
    positive = np.flatnonzero(p > 0)
    rest = float(p[positive].sum())
    for a in positive[:-1]:
        if rng.uniform() * rest < p[a]:
            return int(a)
        rest -= p[a]
    return int(positive[-1])


class _CvUniforms:
    """Uniforms pre-drawn from rng in batches of 16 (one batch per call of the function that made it)."""

    def __init__(self, rng):
        self.rng, self.left = rng, []

    def next(self):
        if not self.left:
            self.left = list(self.rng.random(16))[::-1]
        return self.left.pop()
'''

#: variant -> (what it does, {module: [(old, new), ...]}): the course's variants, as ``course_variants`` gives them.
Variants = dict[str, tuple[str, dict[str, list[tuple[str, str]]]]]


class StaleEdit(Exception):
    """A declaration that cannot be used (an edit no longer matches the reference once, a malformed literal, a
    declaration outside the ORACLE region); the message says where, in one line."""


def _oracle_lines(source: str, filename: str) -> set[int]:
    from autograder.publish import oracle_regions

    return {line for first, last in oracle_regions(source, filename) for line in range(first, last + 1)}


def declared(test_file: Path) -> dict[str, tuple[str, list[tuple[str, str]]]]:
    """The ``CORRECT_VARIANTS`` one grading-test file declares ({} if none), checked for shape and place."""
    test_file = Path(test_file)
    source = test_file.read_text(encoding="utf-8")
    if DECLARATION not in source:
        return {}
    tree = ast.parse(source, filename=str(test_file))
    statements = [s for s in tree.body if isinstance(s, ast.Assign)
                  and any(isinstance(t, ast.Name) and t.id == DECLARATION for t in s.targets)]
    if not statements:
        return {}
    if len(statements) > 1:
        raise StaleEdit(f"{test_file.name}: {DECLARATION} is assigned {len(statements)} times; declare it once")
    (statement,) = statements
    where = f"{test_file.name} line {statement.lineno}"
    inside = _oracle_lines(source, str(test_file))
    if not set(range(statement.lineno, (statement.end_lineno or statement.lineno) + 1)) <= inside:
        raise StaleEdit(f"{where}: {DECLARATION} quotes the solution, so it goes inside an ORACLE region "
                        "(public copies leave it out)")
    try:
        value = ast.literal_eval(statement.value)
    except ValueError:
        raise StaleEdit(f"{where}: {DECLARATION} must be a literal (strings, tuples, lists, a dict)") from None
    ok = isinstance(value, dict) and all(
        isinstance(name, str) and isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], str)
        and isinstance(entry[1], list) and entry[1]
        and all(isinstance(e, tuple) and len(e) == 2 and all(isinstance(x, str) for x in e) for e in entry[1])
        for name, entry in value.items())
    if not ok:
        raise StaleEdit(f'{where}: {DECLARATION} must be {{"variant": ("what it does", [("old", "new"), ...])}}')
    return value


def course_variants(tests_folder: Path, modules) -> Variants:
    """Every module's declared variants, grouped by variant name (first appearance in teaching order)."""
    variants: Variants = {}
    for module in modules:
        path = Path(tests_folder) / f"test_{module}.py"
        for name, (what, edits) in (declared(path) if path.is_file() else {}).items():
            variants.setdefault(name, (what, {}))[1][module] = list(edits)
    return variants


def variant_sources(folder: Path, project_root: Path, variants: Variants) -> dict[Path, str]:
    """``folder/<variant>/<module>.py`` -> its text: today's reference with the variant's edits and the samplers."""
    sources = {}
    for name, (what, edits) in variants.items():
        for module, items in edits.items():
            source = (Path(project_root) / "solutions" / f"{module}.py").read_text(encoding="utf-8")
            for old, new in items:
                count = source.count(old)
                if count != 1:
                    raise StaleEdit(f"correct variant {name}/{module}: an edit matches {count} places in "
                                    f"solutions/{module}.py (update {DECLARATION} in test_{module}.py): {old[:50]!r}")
                source = source.replace(old, new)
            header = f"# CORRECT VARIANT (autograder/correct_variants.py): {name}: {what}.\n"
            sources[Path(folder) / name / f"{module}.py"] = header + source + SAMPLERS
    return sources


def write_variants(folder: Path, project_root: Path, modules=None) -> dict[str, Path]:
    """Write the course's variants (of ``modules``, default all of the course's) under ``folder``: {variant: folder}.

    The modules are the course repository's own (``registry.discover`` of its
    ``autograder/tests``), not the running package's.
    """
    from course_rl import registry

    tests = Path(project_root) / registry.TESTS_FOLDER
    if modules is None:
        modules = [exercise.name for exercise in registry.discover(tests)]
    variants = course_variants(tests, modules)
    for path, text in variant_sources(folder, project_root, variants).items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return {name: Path(folder) / name for name in variants}
