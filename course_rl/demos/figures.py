"""What the demos' ``--plot`` figures share: writing the file, the colour families, a label's parameter.

Each demo picks its own panels in its own file (its ``_figure``: the
algorithm's printout and its figure read in one place).  Display code only:
every number drawn was computed by the loaded implementation (or is an error
measured against its exact column); the drawing itself (heatmaps, arrows,
curves with bands over runs) lives in ``course_rl.plotting``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from course_rl.demos.common import DemoError


def write(path, figure_of_path) -> None:
    """Call ``figure_of_path(path)`` (a plotting function writing the PNG); a bad path is one line."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        figure_of_path(path)
    except OSError as problem:
        raise DemoError(f"--plot {path}: {problem.strerror or problem}") from None


#: Distinct hues per family: cool for the first (TD, epsilon-greedy), warm for the second (MC, Boltzmann).
COOL = ("tab:blue", "tab:cyan", "tab:green", "tab:purple", "tab:olive")
WARM = ("tab:orange", "tab:red", "tab:brown", "tab:pink", "gold")


def family_colours(labels, families: dict[str, Sequence[str]], key=None) -> dict[str, Any]:
    """A colour per label: each family (labels starting with a key of ``families``) in its own palette.

    E.g. ``{"TD": COOL, "MC": WARM}``: the TD curves in cool hues, the MC ones
    in warm hues, each curve a hue of its own (shades of one hue are too alike
    to tell four curves apart), in the order of ``key(label)`` (default: as given).
    """
    colours = {}
    for prefix, palette in families.items():
        members = sorted((label for label in labels if label.startswith(prefix)), key=key)
        for i, label in enumerate(members):
            colours[label] = palette[i % len(palette)]
    return colours


def last_number(label: str) -> float:
    """The parameter at the end of a label such as "TD alpha 0.15" or "epsilon 0.1"."""
    return float(label.split()[-1])


