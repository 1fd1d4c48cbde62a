"""Load an implementation of the exercise modules by path, as a plug-in.

Demos, notebooks and the grader never import ``solutions`` or ``exercises`` by
name: they are given a *source* and load ``<source>/<module>.py`` from it.

* ``"solutions"``  the reference solutions next to this checkout (course authors);
* ``"exercises"``  the student stubs next to this checkout (the default in a handout);
* any directory     a student's folder holding some of ``dp.py``, ``mc.py``, ...

Each file is loaded under a private module name, so two implementations can
be loaded side by side and neither shadows an installed package.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

#: The exercise modules, in teaching order.
MODULES = ("dp", "mc", "td", "q_learning", "reinforce")

#: The checkout (or handout) root: the folder holding course_rl/.
PROJECT_ROOT = Path(__file__).resolve().parent.parent


class ImplementationError(Exception):
    """An implementation could not be found or loaded; the message says why in one line."""


class NotImplementedYet(ImplementationError):
    """Code that is not written yet: a stub called before the student wrote it, or a missing file or function.

    Demos show what is written and say in one line what is not yet (not an
    error); every other ``ImplementationError`` (a syntax error, an import
    that fails) is a failure of the code.
    """


def resolve_source(source: str | Path | None) -> Path:
    """The folder named by ``source``: "solutions", "exercises", or a path.

    ``None`` means the default: solutions when they are present (a checkout),
    else the student's exercises (a handout).
    """
    if source is None:
        source = "solutions" if (PROJECT_ROOT / "solutions" / "dp.py").is_file() else "exercises"
    if str(source) in ("solutions", "exercises"):
        path = PROJECT_ROOT / str(source)
        if not path.is_dir() and Path(str(source)).is_dir():
            path = Path(str(source))
    else:
        path = Path(source)
    path = path.expanduser().resolve()
    if not path.is_dir():
        raise ImplementationError(f"implementation folder {source} not found ({path} is not a directory)")
    return path


def load_module(source: str | Path | None, module: str) -> ModuleType:
    """Import ``<source>/<module>.py`` under a private name and return it."""
    if module not in MODULES:
        raise ImplementationError(f"unknown exercise module {module!r}; choose from {', '.join(MODULES)}")
    folder = resolve_source(source)
    path = folder / f"{module}.py"
    if not path.is_file():
        raise NotImplementedYet(f"{path} not found: the implementation has no {module}.py")
    unique = f"_course_rl_impl_{abs(hash(str(path)))}_{module}"
    spec = importlib.util.spec_from_file_location(unique, path)
    if spec is None or spec.loader is None:
        raise ImplementationError(f"cannot load {path}")
    loaded = importlib.util.module_from_spec(spec)
    sys.modules[unique] = loaded
    try:
        spec.loader.exec_module(loaded)
    except SyntaxError as error:
        del sys.modules[unique]
        raise ImplementationError(f"{path} has a syntax error at line {error.lineno}: {error.msg}") from None
    except Exception as error:  # a student's import-time failure, reported in one line
        del sys.modules[unique]
        raise ImplementationError(f"importing {path} failed: {type(error).__name__}: {error}") from None
    return loaded


def display_path(source: str | Path | None, module: str) -> str:
    """How to name the file in a message: ``exercises/dp.py`` or the student's path."""
    folder = resolve_source(source)
    try:
        return str((folder / f"{module}.py").relative_to(Path.cwd()))
    except ValueError:
        try:
            return str((folder / f"{module}.py").relative_to(PROJECT_ROOT))
        except ValueError:
            return str(folder / f"{module}.py")


def call(module: ModuleType, function: str, *args, source_label: str | None = None, **kwargs):
    """Call ``module.function``; a stub's NotImplementedError becomes one clear line.

    Raises ``NotImplementedYet("policy_evaluation in exercises/dp.py is not
    implemented yet")`` so a demo can print it instead of a traceback.
    """
    label = source_label or getattr(module, "__file__", module.__name__)
    target = getattr(module, function, None)
    if target is None:
        raise NotImplementedYet(f"{label} has no function {function}")
    try:
        return target(*args, **kwargs)
    except NotImplementedError as error:
        # Name the stub that raised (it may be a helper the called function uses).
        frame = error.__traceback__
        while frame.tb_next is not None:
            frame = frame.tb_next
        raised_in = frame.tb_frame.f_code.co_name
        if raised_in == "<module>" or not hasattr(module, raised_in):
            raised_in = function
        raise NotImplementedYet(f"{raised_in} in {label} is not implemented yet") from None
