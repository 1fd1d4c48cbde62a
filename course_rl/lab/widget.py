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
        self.view = self.model.view()
        self.on_msg(self._on_message)

    def _on_message(self, _widget: Any, content: Any, _buffers: Any) -> None:
        if isinstance(content, dict) and content.get("type") == "action":
            arrived = time.time()
            self.model.handle(content)
            view = self.model.view()
            # Wall-clock stamps (ms since the epoch; the browser's clock is this machine's): where a click's time goes.
            view["kernel_in"], view["kernel_out"] = 1000.0 * arrived, 1000.0 * time.time()
            self.view = view

    def click(self, name: str, **fields: Any) -> None:
        """Do what a click on ``name`` does (for scripts and tests): ``lab.click("sweep")``."""
        self._on_message(self, {"type": "action", "name": name, **fields}, [])
