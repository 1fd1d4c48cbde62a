"""Where the lab's numbers come from: the exercise functions of one implementation, called by name.

The lab computes nothing an exercise asks for.  Every backup, value, greedy
policy, action choice and update it shows is the return value of a function
of the *loaded implementation*, reached through :class:`Code`:

* a source folder, loaded by path as the demos and the grader load it
  (``"solutions"``, ``"exercises"`` or a student's folder: ``course_rl.impl``);
* or, per module, a namespace: the globals of the notebook the student works
  in (``Code("exercises", namespaces={"dp": globals()})``), read at every call,
  so a cell run again is the code the next click uses.

Two kinds of trouble, each one line (the demos' words):

* ``impl.NotImplementedYet``: the function is a stub ("policy_evaluation in
  exercises/dp.py is not implemented yet"), a file or function is missing;
  :meth:`Code.unwritten` says so *before* a call, from the function's source
  (a top-level ``raise NotImplementedError`` in its body), so the widget can
  grey out the buttons that need it;
* :class:`StudentError`: the code raised, or answered with the wrong shape;
  the message names the function and the line ("td0_update in exercises/td.py
  raised IndexError: index 11 is out of bounds (at line 73)").

The reference beside the student's code (``reference_code``): a second
``Code``, loaded by path the same way, never imported by name.  By default
the course's ``solutions/`` where this install can see them (a course
repository, for instructors and course authors; a handout into which the
instructor copied ``solutions/`` after the due date), else none.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
import types
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from course_rl import impl


#: The ``reference=`` default: the course's solutions where present, else none.
AUTO = "auto"
#: The one line the lab shows where no reference is present (not an error).
NO_REFERENCE = "no reference values here: they appear beside your grid where the course's solutions/ are present"


class StudentError(Exception):
    """The implementation's code failed (raised, or returned something unusable); the message is one line."""


#: Label of a module whose functions come from a notebook's namespace.
NOTEBOOK_LABEL = "this notebook"


class Code:
    """The exercise modules the lab calls: ``source`` for every module, ``namespaces`` for some.

    ``source`` is what ``course_rl.impl.resolve_source`` accepts (None: the
    course repository's solutions, else the exercises).  ``namespaces[m]`` is
    a mapping (a notebook's ``globals()``) or a module object whose functions
    stand for module ``m``.
    """

    def __init__(self, source: str | Path | None = "exercises",
                 namespaces: Mapping[str, Mapping[str, Any] | types.ModuleType] | None = None) -> None:
        self.source = source
        self.namespaces = dict(namespaces or {})
        unknown = sorted(set(self.namespaces) - set(impl.MODULES))
        if unknown:
            raise ValueError(f"unknown exercise module {unknown[0]!r}; choose from {', '.join(impl.MODULES)}")
        self._modules: dict[str, Any] = {}
        self._load_errors: dict[str, impl.ImplementationError] = {}
        self._labels: dict[str, str] = {}  # a folder's file names (found on disk once: every call names its file)

    # ------------------------------------------------------------------ finding
    def reload(self) -> None:
        """Forget the loaded files: the next call reads them again (a student saved a change)."""
        self._modules.clear()
        self._load_errors.clear()
        self._labels.clear()

    def label(self, module: str) -> str:
        """How messages name the module: ``exercises/dp.py``, a path, or "this notebook"."""
        if module in self.namespaces:
            namespace = self._namespace(module)
            path = getattr(namespace, "__file__", None)
            return impl.display_path(Path(path).parent, module) if path and Path(path).stem == module \
                else str(path) if path else NOTEBOOK_LABEL
        if module not in self._labels:
            try:
                self._labels[module] = impl.display_path(self.source, module)
            except impl.ImplementationError:
                return f"{self.source}/{module}.py"
        return self._labels[module]

    def describe(self) -> str:
        """One line: where each module's code comes from."""
        try:
            folder = impl.resolve_source(self.source)
            if folder.name in ("solutions", "exercises"):
                where = f"{folder.name}/"
            else:  # a student's folder: as the notebook's own folder names it, where it is inside that
                where = f"{folder.relative_to(Path.cwd())}/" if folder.is_relative_to(Path.cwd()) else str(folder)
        except impl.ImplementationError:
            where = str(self.source)
        extra = ", ".join(f"{module} from {self.label(module)}" for module in self.namespaces)
        return where + (f" ({extra})" if extra else "")

    def _namespace(self, module: str) -> Any:
        found = self.namespaces[module]
        return types.SimpleNamespace(**found) if isinstance(found, Mapping) else found

    def _module(self, module: str) -> Any:
        if module in self.namespaces:
            return self._namespace(module)  # read afresh: a re-run cell is the next call's code
        if module in self._load_errors:
            raise self._load_errors[module]
        if module not in self._modules:
            try:
                self._modules[module] = impl.load_module(self.source, module)
            except impl.ImplementationError as error:
                self._load_errors[module] = error
                raise
        return self._modules[module]

    def function(self, module: str, name: str) -> Any:
        """The function ``module.name``, or ``impl.NotImplementedYet`` / ``ImplementationError`` (one line)."""
        target = getattr(self._module(module), name, None)
        if not callable(target):
            raise impl.NotImplementedYet(f"{self.label(module)} has no function {name}")
        return target

    def unwritten(self, module: str, name: str) -> str | None:
        """Why ``module.name`` cannot run yet (one line), or None when it looks written.

        "Looks written": the function exists and its body has no top-level
        ``raise NotImplementedError`` (what every stub of the course is).  A
        file that fails to import gives its own one line.
        """
        try:
            target = self.function(module, name)
        except impl.ImplementationError as error:
            return str(error)
        return f"{name} in {self.label(module)} is not implemented yet" if is_stub(target) else None

    # ------------------------------------------------------------------ calling
    def call(self, module: str, name: str, *args: Any) -> Any:
        """``module.name(*args)``: a stub is ``NotImplementedYet``, any other exception a ``StudentError``."""
        loaded = self._module(module)
        label = self.label(module)
        try:
            return impl.call(loaded, name, *args, source_label=label)
        except impl.ImplementationError:
            raise
        except Exception as error:  # the implementation's own failure: one line naming function and line
            raise StudentError(f"{name} in {label} raised {type(error).__name__}: {_one_line(error)}"
                               f"{_where(error, name, self._files(loaded))}") from None

    def _files(self, loaded: Any) -> set[str]:
        """The source files of the implementation's own code (a module's file; a notebook's cells)."""
        files = set()
        path = getattr(loaded, "__file__", None)
        if path:
            files.add(str(path))
        for value in vars(loaded).values():
            code = getattr(value, "__code__", None)
            if code is not None and getattr(value, "__module__", None) in (None, "__main__", getattr(
                    loaded, "__name__", None)):
                files.add(code.co_filename)
        return files


#: is_stub's answers per function object (a cell run again makes a new one): the view asks at every redraw.
_STUB_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def is_stub(function: Any) -> bool:
    """Whether ``function``'s body raises NotImplementedError at its top level (a stub not written yet)."""
    try:
        return _STUB_CACHE[function]
    except (KeyError, TypeError):  # not asked yet, or not weakly referable (a builtin)
        pass
    answer = _reads_as_stub(function)
    try:
        _STUB_CACHE[function] = answer
    except TypeError:
        pass
    return answer


def _reads_as_stub(function: Any) -> bool:
    try:
        source = textwrap.dedent(inspect.getsource(function))
        tree = ast.parse(source)
    except (OSError, TypeError, SyntaxError):  # no source to read (a builtin, a lambda in a REPL): call it and see
        return False
    definition = next((node for node in tree.body if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))),
                      None)
    if definition is None:
        return False
    for statement in definition.body:
        if isinstance(statement, ast.Raise) and statement.exc is not None:
            raised = statement.exc.func if isinstance(statement.exc, ast.Call) else statement.exc
            if isinstance(raised, ast.Name) and raised.id == "NotImplementedError":
                return True
    return False


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return text if len(text) <= 200 else text[:197] + "..."


def _where(error: BaseException, called: str, files: set[str]) -> str:
    """`` (at line 42)`` or `` (at line 7, in q_from_v)``: the traceback's last line in the implementation's code."""
    line, function = None, None
    frame = error.__traceback__
    while frame is not None:
        if frame.tb_frame.f_code.co_filename in files:
            line, function = frame.tb_lineno, frame.tb_frame.f_code.co_name
        frame = frame.tb_next
    if line is None:
        return ""
    return f" (at line {line})" if function == called else f" (at line {line}, in {function})"


# ---------------------------------------------------------------------------- the reference
def _has_solution_files(folder: Path) -> bool:
    return folder.is_dir() and any(path.name != "__init__.py" for path in folder.glob("*.py"))


def default_reference(cwd: str | Path | None = None) -> Path | None:
    """The course's reference ``solutions/`` folder where this install can see it, else None.

    The course repository in use (``impl.find_course_repository``: the
    current folder or a parent, else the checkout course_rl runs from); else
    a handout (the folder holding ``impl.HANDOUT_MARKER``: the one course_rl
    runs from, or the current folder or a parent) whose ``solutions/`` the
    instructor filled in; else None (a student's handout before that).
    """
    course = impl.find_course_repository(cwd)
    if course is not None:
        return (course / "solutions").resolve()
    here = (Path.cwd() if cwd is None else Path(cwd)).expanduser().resolve()
    roots = [root for root in (impl.local_project(), here, *here.parents) if root is not None]
    for root in roots:
        if (root / impl.HANDOUT_MARKER).is_file() and _has_solution_files(root / "solutions"):
            return (root / "solutions").resolve()
    return None


def _folder(code: Code) -> Path | None:
    try:
        return impl.resolve_source(code.source)
    except impl.ImplementationError:
        return None


def reference_code(student: Code, reference: Any = AUTO) -> tuple[Code | None, str, str]:
    """``(code, status, line)``: the reference to run beside ``student`` (or None), and the one line about it.

    ``status``: "shown" (a second grid), "none" (no reference here: the line
    says where it appears), "same" (the student's own source), "off"
    (``reference=None``: nothing said).

    ``reference``: ``"auto"`` (the course's solutions where present:
    ``default_reference``), a source (``"solutions"``, a folder), a ``Code``,
    or None / False (no reference, nothing said).  No second grid where the
    reference is the student's own source (``GridLab("solutions")``): the
    line says so.  A source that cannot be found is a ValueError (one line).
    """
    if reference is None or reference is False:
        return None, "off", ""
    if isinstance(reference, Code):
        code = reference
    elif isinstance(reference, str) and reference == AUTO:
        folder = default_reference()
        if folder is None:
            return None, "none", NO_REFERENCE
        code = Code(folder)
    elif isinstance(reference, (str, Path)):
        try:
            impl.resolve_source(reference)
        except impl.ImplementationError as error:
            raise ValueError(f"reference: {error}") from None
        code = Code(reference)
    else:
        raise ValueError(f"reference must be a folder, 'solutions', 'auto' or None; got {reference!r}")
    mine, theirs = _folder(student), _folder(code)
    if not student.namespaces and not code.namespaces and mine is not None and mine == theirs:
        return None, "same", (f"reference: {code.describe()} is your code's own source, so there is no second "
                              "grid to compare with")
    return code, "shown", f"reference: {code.describe()}"
