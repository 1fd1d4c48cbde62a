"""The correct variants, as the project's tests and benchmarks read them: the course's own, by module.

Each module declares its correct variants (its reference with the randomness
drawn another way: inverse CDF, Gumbel-max, rng.uniform comparisons,
pre-drawn batches) in its grading-test file, ``CORRECT_VARIANTS`` inside an
ORACLE region; ``autograder/correct_variants.py`` reads and applies them (the
seed check uses that module directly, never this file).  Here they are
exposed in one dict for ``tests/test_grading_content.py``,
``tests/test_seed_check.py`` and ``benchmarks/calibrate_grader.py``.

Generated from today's references whenever needed, never committed as
copies.  To read them:

    python tests/correct_variants/make_correct.py OUT_DIR   # writes OUT_DIR/<variant>/<module>.py
"""

from __future__ import annotations

from pathlib import Path

from autograder.correct_variants import StaleEdit, course_variants
from autograder.correct_variants import variant_sources as _variant_sources
from autograder.correct_variants import write_variants as _write_variants
from course_rl import registry

ROOT = Path(__file__).resolve().parents[2]

#: variant -> (what it does, {module: [(old, new), ...]}), from the grading-test files' CORRECT_VARIANTS.
VARIANTS = course_variants(ROOT / registry.TESTS_FOLDER, registry.MODULES)

__all__ = ["ROOT", "VARIANTS", "StaleEdit", "variant_sources", "write_variants"]


def variant_sources(folder: Path, project_root: Path = ROOT) -> dict[Path, str]:
    """``folder/<variant>/<module>.py`` -> its text (autograder.correct_variants.variant_sources)."""
    return _variant_sources(folder, project_root, VARIANTS)


def write_variants(folder: Path, project_root: Path = ROOT) -> dict[str, Path]:
    """Write every variant under ``folder``; returns {variant: its folder}."""
    return _write_variants(folder, project_root)


def main() -> None:
    import sys

    if len(sys.argv) != 2:
        raise SystemExit("usage: python tests/correct_variants/make_correct.py OUT_DIR")
    try:
        written = write_variants(Path(sys.argv[1]))
    except StaleEdit as error:
        raise SystemExit(str(error)) from None
    print("written:", ", ".join(f"{name} ({', '.join(sorted(p.name[:-3] for p in folder.glob('*.py')))})"
                                for name, folder in written.items()))


if __name__ == "__main__":
    main()
