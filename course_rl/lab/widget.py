"""The notebook widget: an anywidget holding a ``LabModel``; the front end draws its view, clicks come back."""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import anywidget
import traitlets

from course_rl.lab.code import AUTO, Code
from course_rl.lab.frontend import CSS, ESM
from course_rl.lab.grid import GridMap
from course_rl.lab.model import LabModel


#: The parts of ``LabModel.view()`` that change only with the map.
LAYOUT_KEYS = ("n_rows", "n_cols", "cells", "arrows")
#: The tables of ``LabModel.view()`` (and of its "reference" block), each in a trait of its own: a click
#: sends only those that changed (a sweep changes V, not the policy). Measured in the browser test's
#: probe: each KB a click sends costs about half a millisecond to a millisecond on its way to the page.
TABLES = ("values", "q", "policy")
#: A reference table equal to the student's is sent as this word, not again.
YOURS = "yours"


class GridLab(anywidget.AnyWidget):
    """A grid world in the notebook that runs the student's own functions (see ``course_rl.lab``).

    ``GridLab("exercises", env_id="PolicyEvaluation-v0")``; ``namespaces={"dp": globals()}`` takes
    the dp functions from the notebook instead; ``map="..."`` an ASCII map of your own.
    ``reference``: the implementation drawn in a second grid beside it, every click done on both
    ("auto": the course's solutions/ where present, else none and one line says where it appears;
    a folder; None: none), the cells where they differ outlined.
    ``widget.model`` is the plain Python model (``LabModel``) the widget draws.
    """

    _esm = ESM
    _css = CSS
    #: The map (rows, columns, cells, action glyphs): sent again only when an edit changed it.
    layout = traitlets.Dict().tag(sync=True)
    #: Everything else the front end draws (``LabModel.view()`` less the layout and the tables), every click.
    view = traitlets.Dict().tag(sync=True)
    #: The student's tables (V, Q, policy) and the reference's (or "yours" where equal to the student's).
    values = traitlets.Any(None).tag(sync=True)
    q = traitlets.Any(None).tag(sync=True)
    policy = traitlets.Any(None).tag(sync=True)
    ref_values = traitlets.Any(None).tag(sync=True)
    ref_q = traitlets.Any(None).tag(sync=True)
    ref_policy = traitlets.Any(None).tag(sync=True)

    def __init__(self, impl: str | Path | Code | None = "exercises", env_id: str = "PolicyEvaluation-v0", *,
                 namespaces: Mapping[str, Any] | None = None, map: GridMap | str | None = None,
                 gamma: float | None = None, slip: float | None = None, policy: Any = None, seed: int = 0,
                 max_episode_steps: int | None = None, algorithm: str = "q_learning", reference: Any = AUTO,
                 **kwargs: Any) -> None:
        code = impl if isinstance(impl, Code) else Code(impl, namespaces)
        self.model = LabModel(code, env_id, grid_map=map, gamma=gamma, slip=slip, policy=policy, seed=seed,
                              max_episode_steps=max_episode_steps, algorithm=algorithm, reference=reference)
        super().__init__(**kwargs)
        self._show(self.model.view())
        self.on_msg(self._on_message)

    def _show(self, full: dict[str, Any], arrived: float | None = None) -> None:
        """Sync ``full`` (a ``LabModel.view()``) in one message: the layout and each table only when changed.

        Each trait holds its whole current value (a second view of the widget gets all of them), so
        leaving out what did not change needs no history on the page.
        """
        layout = {key: full.pop(key) for key in LAYOUT_KEYS}
        tables = {key: full.pop(key) for key in TABLES}
        reference = full.get("reference") or {}
        theirs = {key: reference.pop(key) for key in TABLES if key in reference}
        theirs = {key: YOURS if value is not None and value == tables[key] else value for key, value in theirs.items()}
        if arrived is not None:  # wall-clock stamps (ms since the epoch, this machine's clock as the browser's)
            full["kernel_in"], full["kernel_out"] = 1000.0 * arrived, 1000.0 * time.time()
        with self.hold_sync():  # one comm message per click, holding only the traits that changed
            if layout["cells"] is not self.layout.get("cells") and layout != self.layout:  # same list: same map
                self.layout = layout
            for key in TABLES:
                setattr(self, key, tables[key])  # an equal value is no change: not sent
                setattr(self, f"ref_{key}", theirs.get(key))
            self.view = full

    def full_view(self) -> dict[str, Any]:
        """``LabModel.view()`` as the page puts it together from the traits (what the tests compare)."""
        full = {**self.view, **self.layout, **{key: getattr(self, key) for key in TABLES}}
        full.pop("kernel_in", None)
        full.pop("kernel_out", None)
        if full.get("reference", {}).get("status") == "shown":
            full["reference"] = {**full["reference"], **{
                key: full[key] if getattr(self, f"ref_{key}") == YOURS else getattr(self, f"ref_{key}")
                for key in TABLES}}
        return full

    def _on_message(self, _widget: Any, content: Any, _buffers: Any) -> None:
        if isinstance(content, dict) and content.get("type") == "action":
            arrived = time.time()
            self.model.handle(content)
            self._show(self.model.view(), arrived)

    def click(self, name: str, **fields: Any) -> None:
        """Do what a click on ``name`` does (for scripts and tests): ``lab.click("sweep")``."""
        self._on_message(self, {"type": "action", "name": name, **fields}, [])
