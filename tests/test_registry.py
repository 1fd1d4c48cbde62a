"""The exercise modules are named in one place: course_rl/registry.py.

Every other part derives its list from ``course_rl.registry.MODULES``; these
tests keep the copies from coming back (a spelled-out tuple, a regex
alternation of the names, a docstring listing them all) and check that the
parts which read the registry agree with it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from course_rl import registry

ROOT = Path(__file__).resolve().parents[1]
REGISTRY = ROOT / "course_rl" / "registry.py"
#: The folders whose sources must not spell out the module list (a test may name a few modules).
SCANNED = ("course_rl", "autograder", "benchmarks", "tests")
#: Consecutive lines read together.
WINDOW = 3


def _spells_out_the_list(text: str, modules: tuple[str, ...]) -> bool:
    """True if ``text`` names every module as a word, or as ``test_<m>`` (a tuple, a regex alternation
    ``dp|mc|...``, a prose list, a list of grading-test modules)."""
    return all(re.search(rf"(?:(?<![A-Za-z0-9_])|(?<=test_)){re.escape(m)}(?![A-Za-z0-9_])", text) for m in modules)


def _alternation_of_three(line: str, modules: tuple[str, ...]) -> bool:
    """True if ``line`` holds a regex alternation of three or more module names (``dp|mc|td``)."""
    names = "|".join(re.escape(m) for m in sorted(modules, key=len, reverse=True))
    return re.search(rf"(?:(?<![A-Za-z0-9_])(?:{names})\|){{2,}}(?:{names})(?![A-Za-z0-9_])", line) is not None


def _sources() -> list[Path]:
    files = []
    for folder in SCANNED:
        files += [p for p in sorted((ROOT / folder).rglob("*")) if p.suffix in (".py", ".sh", ".toml", ".json", ".md")
                  and p.is_file() and "__pycache__" not in p.parts and p.name != "expected.json"]
    return files


def _offences(modules: tuple[str, ...], files: list[Path]) -> list[str]:
    """``file:line: text`` of each place in ``files`` (but the registry) that spells out ``modules``."""
    found: list[tuple[Path, int, str]] = []
    for path in files:
        if path == REGISTRY:
            continue
        lines = path.read_text(errors="replace").splitlines()
        for number in range(len(lines)):
            # Three lines at a time: a list wrapped over two or three lines of a docstring is a copy too.
            window = " ".join(lines[number:number + WINDOW])
            if _spells_out_the_list(window, modules) and not (found and found[-1][0] == path
                                                              and found[-1][1] >= number + 1 - WINDOW):
                found.append((path, number + 1, window.strip()))
    return [f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}:{number}-{number + WINDOW - 1}: {text}"
            for path, number, text in found]


def test_no_other_source_spells_out_the_module_list():
    offences = _offences(registry.MODULES, _sources())
    assert not offences, ("the module list is written out outside course_rl/registry.py (read "
                          "course_rl.registry.MODULES instead):\n" + "\n".join(offences))


def test_the_scan_finds_a_copy(tmp_path):
    """The scan is not vacuous: a copied tuple, a regex and a prose list are each caught, a partial list is not."""
    m = registry.MODULES
    assert _spells_out_the_list(f"MODULES = {m!r}", m)
    assert _spells_out_the_list("r'^test_(" + "|".join(m) + r")\.py$'", m)
    assert _spells_out_the_list("fixtures " + ", ".join(f"``{x}``" for x in m), m)
    assert not _spells_out_the_list(repr(m[:-1]), m)
    assert not _spells_out_the_list("q_learning_rate and dp_table", ("q_learning", "dp"))  # names inside words
    assert _spells_out_the_list(repr([f"test_{x}" for x in m]), m)
    copy = tmp_path / "copy.py"
    copy.write_text(f'"""Fixtures ``{m[0]}``, ``{m[1]}``,\n' + ", ".join(f"``{x}``" for x in m[2:]) + '."""\n')
    assert len(_offences(m, [copy])) == 1, _offences(m, [copy])  # a list wrapped over two lines, reported once
    assert _alternation_of_three("(policy-evaluation: " + "|".join(m[:3]) + "|all)", m)


def test_no_source_holds_a_regex_alternation_of_module_names():
    """``dp|mc|td|...`` in a regex is a copy of the list too, even when it leaves some modules out."""
    found = []
    for path in _sources():
        if path == REGISTRY:
            continue
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if _alternation_of_three(line, registry.MODULES) and "re." in line:
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not found, "\n".join(found)


def test_the_registry_is_well_formed():
    names = registry.MODULES
    assert names == tuple(e.name for e in registry.EXERCISES)
    assert len(set(names)) == len(names) and all(n.isidentifier() for n in names)
    assert set(registry.TITLES) == set(names) and all(registry.TITLES.values())
    # Each registered module has its two files, and no other grading-test or solution file is unregistered.
    assert sorted(p.stem for p in (ROOT / "solutions").glob("*.py") if p.stem != "__init__") == sorted(names)
    grading = {re.sub(r"^test_", "", p.stem) for p in (ROOT / "autograder" / "tests").glob("test_*.py")}
    assert grading == set(names)


def test_the_parts_read_the_registry():
    from autograder import submission
    from autograder.data import make_expected
    from autograder.harness import plugin, proxy, results
    from course_rl import impl, notebooks

    for part in (impl, submission, proxy, results):
        assert part.MODULES == registry.MODULES, part.__name__
    assert make_expected.test_modules() == [f"test_{m}" for m in registry.MODULES]
    for m in registry.MODULES:
        assert m in plugin.__all__ and callable(getattr(plugin, m))
        assert plugin._FILE_MODULE.match(f"test_{m}.py").group(1) == m
        assert plugin._FILE_MODULE.match(f"test_{m}_extra.py").group(1) == m
        assert submission._match(f"{m}.py") == (m, ".py")
        assert submission._match(f"01_{m.replace('_', '-').upper()} (2).ipynb") == (m, ".ipynb")
    assert notebooks.TITLES is registry.TITLES


@pytest.mark.parametrize("bad", [("dp", "dp"), ("dp", "not-an-identifier")])
def test_a_bad_registry_is_refused_in_one_line(bad):
    with pytest.raises(ValueError, match="distinct identifiers"):
        registry._check(tuple(registry.Exercise(name, "t") for name in bad))

