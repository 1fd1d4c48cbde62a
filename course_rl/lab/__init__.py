"""The grid-world lab: a notebook widget that runs the student's own functions on an editable grid world.

>>> from course_rl.lab import GridLab
>>> GridLab("exercises", env_id="PolicyEvaluation-v0")        # in a notebook cell: the widget
>>> open_lab(globals(), "dp")                                  # the notebooks' "play with it" line

What it shows (every number from the loaded implementation, never from
course_rl): V as colour and number per cell, the policy as arrows (as long as
their probabilities), Q as four triangles per cell where there is a Q,
terminal cells grey and hatched as the plots draw them; DP buttons (one sweep
of ``bellman_expectation_backup``, ``policy_evaluation``, one improvement
``greedy_policy(q_from_v(...))``, ``value_iteration``, reset); an agent (one
step, one episode, N episodes of TD(0), SARSA or Q-learning with the
exercises' update functions and ``epsilon_greedy``; ε and α sliders; its
position, last transition and learning curve); an edit mode (click a cell:
empty / wall / pit / goal, or its reward; γ and slip), each edit rebuilt with
``gridworld_from_ascii`` and validated, a bad one refused in one line.

Beside the reference (``reference=``, default "auto": the course's
``solutions/`` where this install sees them, loaded by path as any source):
every click is done on both sides, on the same model, the agents with their
own env and Generator seeded alike; the reference's values are drawn in a
second grid, the cells that differ outlined, with one line "max |V_you −
V_ref| = ..." (and where the two agents' runs stopped drawing the same
numbers).  Without a reference one line says where it appears.

The parts: ``code`` (which functions, called how), ``grid`` (the editable
map), ``model`` (the lab as plain Python: ``LabModel``, tested without a
browser), ``frontend`` (the ES module), ``widget`` (``GridLab``, the only part
that imports anywidget: ``pip install -e ".[notebook]"``).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from course_rl.lab.code import Code, StudentError
from course_rl.lab.grid import GridMap, catalog_map
from course_rl.lab.model import LabModel

__all__ = ["GridLab", "LabModel", "Code", "GridMap", "StudentError", "catalog_map", "open_lab"]

#: What the notebooks' "play with it" cell prints where the widget cannot open.
NO_ANYWIDGET = ('the grid-world lab needs anywidget: pip install -e ".[notebook]" (then restart the kernel); '
                "nothing else in this notebook needs it")
NOT_IN_A_NOTEBOOK = "the grid-world lab opens in a notebook (JupyterLab, Notebook 7, VS Code): run this cell there"


def __getattr__(name: str) -> Any:
    if name == "GridLab":  # imported on use: anywidget is the notebook extra's, not a core dependency
        from course_rl.lab.widget import GridLab

        return GridLab
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def open_lab(namespace: Mapping[str, Any] | None = None, module: str | None = None, *, source: Any = "exercises",
             **options: Any) -> Any:
    """Show the lab in this notebook on the code of ``namespace`` (its ``globals()``) for ``module``.

    The other modules come from ``source`` (default: the student's
    exercises/); ``reference`` (in ``options``, default "auto") is drawn
    beside it where present.  Returns the widget, or None after one line saying why it
    cannot open here (anywidget not installed; not in a notebook; a bad
    option), so a notebook runs on without it.
    """
    import importlib.util

    if importlib.util.find_spec("anywidget") is None:
        print(NO_ANYWIDGET)
        return None
    shell = sys.modules.get("IPython")
    ipython = shell.get_ipython() if shell is not None else None
    if ipython is None or not hasattr(ipython, "kernel"):
        print(NOT_IN_A_NOTEBOOK)
        return None
    from IPython.display import display

    from course_rl.lab.widget import GridLab

    namespaces = {module: namespace} if namespace is not None and module is not None else None
    try:
        widget = GridLab(source, namespaces=namespaces, **options)
    except ValueError as problem:
        print(f"the grid-world lab cannot open: {problem}")
        return None
    display(widget)
    return widget
