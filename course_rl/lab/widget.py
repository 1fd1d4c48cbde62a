"""The notebook widget: an anywidget holding a ``LabModel``; the front end draws its view, clicks come back."""

from __future__ import annotations

from collections.abc import Mapping
import time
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
    #: Everything else the front end draws (``LabModel.view()`` less the layout), sent after every click.
    view = traitlets.Dict().tag(sync=True)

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
        """Sync ``full`` (a ``LabModel.view()``): the layout only when it changed, both in one message."""
        layout = {key: full.pop(key) for key in LAYOUT_KEYS}
        if arrived is not None:  # wall-clock stamps (ms since the epoch, this machine's clock as the browser's)
            full["kernel_in"], full["kernel_out"] = 1000.0 * arrived, 1000.0 * time.time()
        with self.hold_sync():  # one comm message per click
            if layout["cells"] is not self.layout.get("cells") and layout != self.layout:  # same list: same map
                self.layout = layout
            self.view = full

    def _on_message(self, _widget: Any, content: Any, _buffers: Any) -> None:
        if isinstance(content, dict) and content.get("type") == "action":
            arrived = time.time()
            self.model.handle(content)
            self._show(self.model.view(), arrived)

    def click(self, name: str, **fields: Any) -> None:
        """Do what a click on ``name`` does (for scripts and tests): ``lab.click("sweep")``."""
        self._on_message(self, {"type": "action", "name": name, **fields}, [])
