"""The known mistakes: each module declares its own in its grading-test file, the shared ones are few.

``autograder.mistakes.catalog()`` is the shared ``CATALOG`` plus every
module's ``MISTAKES`` literal (read with ast).  These tests check the
declarations of the course as it is (every name a grading test, a buggy
variant or the shared feedback code uses is declared exactly once, the shared
catalog holds only what several modules use) and the reader's one-line errors.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from autograder import mistakes
from course_rl import registry

ROOT = Path(__file__).resolve().parents[1]
SHARED_CODE = [ROOT / "autograder" / "feedback.py", ROOT / "autograder" / "tests" / "grading_cases.py"]


def _string_constants(path: Path) -> set[str]:
    return {node.value for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(node, ast.Constant) and isinstance(node.value, str)}


def test_every_module_declares_its_mistakes_and_names_are_unique():
    merged = mistakes.catalog()
    declared = {e.name: mistakes.declared_mistakes(e.source) for e in registry.EXERCISES}
    total = len(mistakes.CATALOG) + sum(len(d) for d in declared.values())
    assert len(merged) == total, "a name is declared twice (catalog() should have refused it)"
    for module, own in declared.items():
        assert not set(own) & set(mistakes.CATALOG), (module, set(own) & set(mistakes.CATALOG))


def test_the_shared_catalog_holds_only_mistakes_several_places_use():
    """A shared entry is used by two modules' test files or by the shared feedback code (else it moves home)."""
    users: dict[str, set[str]] = {name: set() for name in mistakes.CATALOG}
    for exercise in registry.EXERCISES:
        strings = set().union(*(_string_constants(p) for p in exercise.source.parent.glob(f"test_{exercise.name}*.py")
                                if registry.module_of_test_file(p.name) == exercise.name))
        for name in users:
            if name in strings:
                users[name].add(exercise.name)
    shared_code = set().union(*(_string_constants(p) for p in SHARED_CODE))
    # modified_input is generic (any function that must leave an argument alone), kept shared on purpose.
    lonely = {name: sorted(modules) for name, modules in users.items()
              if len(modules) < 2 and name not in shared_code and name != "modified_input"}
    assert not lonely, f"shared mistakes used by one module only (declare them in its MISTAKES): {lonely}"


def test_every_mistake_a_grading_file_or_buggy_variant_names_is_declared():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_buggy", ROOT / "tests" / "buggy" / "make_buggy.py")
    assert spec is not None and spec.loader is not None
    make_buggy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_buggy)
    expected = {name for variants in make_buggy.VARIANTS.values() for *_, name in variants.values() if name}
    missing = sorted(expected - set(mistakes.catalog()))
    assert not missing, f"buggy variants expect mistakes nobody declares: {missing}"
    # The keys of the dicts the oracle regions' mistaken_* functions build (their answers' names).
    seen = 0
    for exercise in registry.EXERCISES:
        source = exercise.source.read_text(encoding="utf-8")
        start, end = source.find("### BEGIN ORACLE"), source.find("### END ORACLE")
        keys = _mistake_keys(source[start:end]) if start >= 0 else set()
        unknown = sorted(keys - set(mistakes.catalog()))
        assert not unknown, f"{exercise.source.name}: mistaken answers under undeclared names {unknown}"
        seen += len(keys)
    assert seen >= 20, "the textual read of the mistaken_* functions found (almost) nothing: it is broken"


def _mistake_keys(region: str) -> set[str]:
    """The string keys of the dicts returned by the region's ``mistaken_*`` functions (a coarse, textual read)."""
    keys: set[str] = set()
    tree = ast.parse(region.replace("### BEGIN ORACLE", ""))
    for function in (n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name.startswith("mistaken_")):
        for node in ast.walk(function):
            if isinstance(node, ast.Dict):
                keys |= {k.value for k in node.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)}
    return keys


@pytest.mark.parametrize("text, error", [
    ('MISTAKES = {"a b": ("t", "h")}\n', "not a Python identifier"),
    ('MISTAKES = {"x": ("t",)}\n', "(title, hint) pair"),
    ('MISTAKES = {"x": ("t", "two\\nlines")}\n', "(title, hint) pair"),
    ('MISTAKES = {"x": ("t", HINT)}\n', "literals only"),
    ('MISTAKES = [("x", "t", "h")]\n', "literal dict"),
    ('MISTAKES = {}\nMISTAKES = {}\n', "assigned 2 times"),
])
def test_a_malformed_declaration_is_one_line_naming_the_file(tmp_path, text, error):
    path = tmp_path / "test_toy.py"
    path.write_text('EXERCISE = {"order": 1000, "title": "Toy"}\n' + text, encoding="utf-8")
    with pytest.raises(mistakes.MistakeDeclarationError, match=re.escape(error)) as caught:
        mistakes.declared_mistakes(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_a_well_formed_declaration_is_read_without_importing(tmp_path):
    path = tmp_path / "test_toy.py"
    path.write_text('import no_such_module\nEXERCISE = {"order": 1000, "title": "Toy"}\n'
                    'MISTAKES = {\n    "sum_unweighted": ("gamma left out", "discount each step."),\n}\n',
                    encoding="utf-8")
    assert mistakes.declared_mistakes(path) == {
        "sum_unweighted": mistakes.Mistake("gamma left out", "discount each step.")}
    path.write_text('EXERCISE = {"order": 1000, "title": "Toy"}\n', encoding="utf-8")
    assert mistakes.declared_mistakes(path) == {}


def test_a_module_may_not_redeclare_a_shared_name(tmp_path, monkeypatch):
    own = tmp_path / "test_toy.py"
    own.write_text('EXERCISE = {"order": 1000, "title": "Toy"}\nMISTAKES = {"missing_gamma": ("t", "h")}\n',
                   encoding="utf-8")
    monkeypatch.setattr(registry, "EXERCISES", (registry.Exercise("toy", "Toy", 1000, own),), raising=False)
    monkeypatch.setattr(mistakes, "_CATALOG_CACHE", None)
    with pytest.raises(mistakes.MistakeDeclarationError, match="'missing_gamma' is already declared in"):
        mistakes.catalog()
