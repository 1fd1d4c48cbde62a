"""``case_rng`` tags: no two grading tests of the course draw their random cases from the same stream.

A hidden test draws its cases from ``grading_cases.case_rng(grading_seed, tag)``
with a tag of its own (docs/ADDING_AN_EXERCISE.md, "Fixed and random cases").
Two tests sharing a tag would get the same random numbers: their cases would
be correlated, silently.  The tags are picked by hand, so this file checks them
by reading every grading-test file with ``ast`` (never importing it):

* a tag is written where the stream is made: an int literal, or ``literal +
  offset`` (a computed offset, 0 <= offset < 10: the literal reserves ten tags),
  in a call of ``case_rng`` or of a helper that passes its own ``tag`` parameter
  on to ``case_rng`` (``dp_random_cases(grading_seed, 101)``, a file's
  ``_tree(grading_seed, 411)``): the call site is what counts;
* no two functions (tests, or helpers that pick a tag themselves) use one tag;
* each module's tags lie in one block of a hundred of its own (dp 100-199, mc
  200-299, ..., the new modules the blocks the coordination board reserved),
  so two modules written at once cannot collide.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

from course_rl import registry

#: The function that makes a test's stream, and the position of its tag argument.
STREAM = "case_rng"
#: How many tags ``literal + offset`` reserves.
OFFSET_SPAN = 10


@dataclass(frozen=True)
class TagUse:
    """One tag (or range of tags) written at a call site: ``first`` .. ``last`` in ``user`` of ``module``."""

    module: str
    user: str       # the top-level function that writes it (a test, or a helper that picks its own tag)
    first: int
    last: int
    line: int
    file: str


def _call_name(call: ast.Call) -> str | None:
    func = call.func
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None


def _tag_argument(call: ast.Call, position: int, name: str) -> ast.expr | None:
    for keyword in call.keywords:
        if keyword.arg == name:
            return keyword.value
    return call.args[position] if len(call.args) > position else None


def _tag_sinks(trees: list[ast.Module]) -> dict[str, tuple[int, str]]:
    """{function name: (position, parameter name) of its tag}: case_rng and every function passing a parameter to it."""
    sinks = {STREAM: (1, "tag")}
    functions = [node for tree in trees for node in tree.body if isinstance(node, ast.FunctionDef)]
    changed = True
    while changed:  # a helper of a helper of case_rng is a sink too
        changed = False
        for function in functions:
            if function.name in sinks:
                continue
            parameters = [argument.arg for argument in function.args.args]
            for call in (n for n in ast.walk(function) if isinstance(n, ast.Call)):
                sink = sinks.get(_call_name(call) or "")
                expression = _tag_argument(call, *sink) if sink else None
                if isinstance(expression, ast.Name) and expression.id in parameters:
                    sinks[function.name] = (parameters.index(expression.id), expression.id)
                    changed = True
                    break
    return sinks


def tag_uses(folder: Path, shared: Path | None = None) -> tuple[list[TagUse], list[str]]:
    """The tags the grading-test files of ``folder`` write, and the problems found reading them (one line each)."""
    files = sorted(folder.glob("test_*.py"))
    trees = {path: ast.parse(path.read_text(encoding="utf-8"), filename=str(path)) for path in files}
    shared_trees = [ast.parse(shared.read_text(encoding="utf-8"))] if shared is not None and shared.is_file() else []
    modules = tuple(e.name for e in registry.discover(folder))
    uses, problems = [], []
    for path, tree in trees.items():
        module = registry.module_of_test_file(path.name, modules)
        if module is None:
            continue
        sinks = _tag_sinks([*shared_trees, tree])
        for function in (node for node in tree.body if isinstance(node, ast.FunctionDef)):
            own = sinks.get(function.name)
            for call in (n for n in ast.walk(function) if isinstance(n, ast.Call)):
                sink = sinks.get(_call_name(call) or "")
                expression = _tag_argument(call, *sink) if sink else None
                if expression is None:
                    continue
                if own is not None and isinstance(expression, ast.Name) and expression.id == own[1]:
                    continue  # passed on: its callers write the tag
                where = f"{path.name}:{call.lineno}"
                if isinstance(expression, ast.Constant) and type(expression.value) is int:
                    first = last = expression.value
                elif (isinstance(expression, ast.BinOp) and isinstance(expression.op, ast.Add)
                      and isinstance(expression.left, ast.Constant) and type(expression.left.value) is int):
                    first, last = expression.left.value, expression.left.value + OFFSET_SPAN - 1
                else:
                    problems.append(f"{where}: the case_rng tag {ast.unparse(expression)!r} is neither an int "
                                    f"literal nor 'literal + offset' (0 <= offset < {OFFSET_SPAN})")
                    continue
                uses.append(TagUse(module, function.name, first, last, call.lineno, path.name))
    return uses, problems


def tag_clashes(uses: list[TagUse]) -> list[str]:
    """One line per clash: a tag two functions use, or a module whose tags leave its block or share another's."""
    problems = []
    by_user: dict[tuple[str, str], list[TagUse]] = {}
    for use in uses:
        by_user.setdefault((use.module, use.user), []).append(use)
    owners: dict[int, TagUse] = {}
    for use in sorted(uses, key=lambda u: (u.first, u.file, u.line)):
        for tag in range(use.first, use.last + 1):
            other = owners.setdefault(tag, use)
            if (other.module, other.user) != (use.module, use.user):
                problems.append(f"{use.file}:{use.line} ({use.user}) uses case_rng tag {tag}, which "
                                f"{other.file}:{other.line} ({other.user}) uses too: give each test its own")
                break
    blocks: dict[int, str] = {}
    for module in dict.fromkeys(use.module for use in uses):
        mine = [use for use in uses if use.module == module]
        spanned = sorted({tag // 100 for use in mine for tag in (use.first, use.last)})
        if len(spanned) > 1:
            problems.append(f"{module}: its case_rng tags lie in several blocks of a hundred "
                            f"({', '.join(f'{b * 100}-{b * 100 + 99}' for b in spanned)}): keep them in one")
        for block in spanned:
            if blocks.setdefault(block, module) != module:
                problems.append(f"{module} and {blocks[block]} both use case_rng tags in {block * 100}-"
                                f"{block * 100 + 99}: each module keeps a block of its own")
    return problems


def test_the_courses_case_rng_tags_are_unique():
    folder = registry.tests_folder()
    uses, problems = tag_uses(folder, folder / "grading_cases.py")
    assert not problems, "\n".join(problems)
    assert not tag_clashes(uses), "\n".join(tag_clashes(uses))
    # The check sees the tags of every module that has random cases (it read the files it should).
    assert {use.module for use in uses} >= {m for m in registry.MODULES
                                            if STREAM in (folder / f"test_{m}.py").read_text(encoding="utf-8")}


def _write(folder: Path, files: dict[str, str]) -> Path:
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    return folder


HELPERS = "def dp_random_cases(grading_seed, tag, count=6):\n    return case_rng(grading_seed, tag)\n"


B_FILE = "def test_z(b, grading_seed):\n    case_rng(grading_seed, 201)\n"


@pytest.mark.parametrize("a_text, b_text, words", [
    # the same literal in two tests of a module
    ("def test_x(a, grading_seed):\n    case_rng(grading_seed, 101)\n"
     "def test_y(a, grading_seed):\n    case_rng(grading_seed, 101)\n", B_FILE, "uses case_rng tag 101"),
    # through a file's helper, and through a shared helper
    ("def _tree(grading_seed, tag):\n    return case_rng(grading_seed, tag)\n"
     "def test_x(a, grading_seed):\n    _tree(grading_seed, 105)\n"
     "def test_y(a, grading_seed):\n    dp_random_cases(grading_seed, tag=105)\n", B_FILE, "uses case_rng tag 105"),
    # a computed offset reserves ten tags
    ("def test_x(a, grading_seed, i):\n    case_rng(grading_seed, 100 + i)\n"
     "def test_y(a, grading_seed):\n    case_rng(grading_seed, 109)\n", B_FILE, "uses case_rng tag 109"),
    # two modules in one block, one module over two blocks
    ("def test_x(a, grading_seed):\n    case_rng(grading_seed, 101)\n",
     "def test_y(b, grading_seed):\n    case_rng(grading_seed, 150)\n", "b and a both use case_rng tags in 100-199"),
    ("def test_x(a, grading_seed):\n    case_rng(grading_seed, 101)\n",
     "def test_y(b, grading_seed):\n    case_rng(grading_seed, 201)\n    case_rng(grading_seed, 301)\n",
     "b: its case_rng tags lie in several blocks of a hundred (200-299, 300-399)"),
])
def test_a_clash_is_named_with_both_places(tmp_path, a_text, b_text, words):
    folder = _write(tmp_path / "tests", {
        "test_a.py": 'EXERCISE = {"order": 10, "title": "A"}\n' + a_text,
        "test_b.py": 'EXERCISE = {"order": 20, "title": "B"}\n' + b_text})
    (tmp_path / "grading_cases.py").write_text(HELPERS, encoding="utf-8")
    uses, problems = tag_uses(folder, tmp_path / "grading_cases.py")
    assert not problems
    clashes = tag_clashes(uses)
    assert len(clashes) == 1 and words in clashes[0], clashes
    if "uses case_rng tag" in words:  # both places named
        assert clashes[0].startswith("test_a.py:") and "which test_a.py:" in clashes[0], clashes


def test_distinct_tags_and_the_same_tag_within_one_test_are_fine(tmp_path):
    folder = _write(tmp_path / "tests", {
        "test_a.py": 'EXERCISE = {"order": 10, "title": "A"}\n'
                     "def test_x(a, grading_seed):\n    case_rng(grading_seed, 101)\n    case_rng(0, 101)\n"
                     "def test_y(a, grading_seed, i):\n    case_rng(grading_seed, 110 + i)\n",
        "test_b.py": 'EXERCISE = {"order": 20, "title": "B"}\n'
                     "def test_z(b, grading_seed):\n    case_rng(grading_seed, 201)\n"})
    uses, problems = tag_uses(folder)
    assert not problems and not tag_clashes(uses)
    assert sorted((u.user, u.first, u.last) for u in uses) == [
        ("test_x", 101, 101), ("test_x", 101, 101), ("test_y", 110, 119), ("test_z", 201, 201)]


def test_a_tag_that_is_not_written_where_it_is_used_is_refused(tmp_path):
    folder = _write(tmp_path / "tests", {
        "test_a.py": 'EXERCISE = {"order": 10, "title": "A"}\nTAG = 3\n'
                     "def test_x(a, grading_seed):\n    case_rng(grading_seed, TAG)\n"})
    uses, problems = tag_uses(folder)
    assert not uses and problems == ["test_a.py:4: the case_rng tag 'TAG' is neither an int literal nor "
                                     "'literal + offset' (0 <= offset < 10)"]
