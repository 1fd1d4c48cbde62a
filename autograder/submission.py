"""Turn a student's submission into a clean folder of exercise modules.

A submission arrives in many shapes: a folder (Gradescope's
``/autograder/submission``), a ``.zip`` (often with everything inside one top
folder, as students zip), a single file, ``.py`` modules or the exercise
notebooks (``dp.ipynb``) instead.  ``prepare_submission(path, dest_dir)``
finds the exercise modules (``dp``, ``mc``, ``td``, ``q_learning``,
``reinforce``) in it and writes ``dest_dir/<module>.py`` for each one it can
use, so the grader only ever loads a flat folder of plain Python files.

The submission is untrusted, so this module never extracts an archive: it
reads the names, picks the few members it needs, reads each with a byte cap
and writes the result under a name of its own choosing.  That makes zip-slip
(``../../x``), absolute paths and symlinks harmless by construction; they are
skipped (with a warning when they look like an exercise file).  Zip bombs are
bounded by a cap on the number of entries, on the declared total size and on
the bytes actually read (headers can lie).

Nothing here raises on a bad submission: an unreadable zip, a notebook that
is not JSON, a file that is not UTF-8 are listed in ``SubmissionInfo.errors``
in plain words for the student, and the grader turns them into a graded
result.  Only a bad *call* (a path that does not exist, a non-empty
destination) raises ``ValueError``: that is the instructor's mistake.

Notebooks: the code comes from the code cells (read with nbformat), minus
  * cells tagged as checks or demos (``check``, ``demo``, ``test``, ...; the
    generated notebooks tag their cells) and nbgrader test cells;
  * IPython magics and shell lines (``%matplotlib inline``, ``!pip ...``) and
    whole ``%%`` cell magics;
  * top-level bare expressions and asserts (``display(V)``, ``plt.show()``,
    ``policy_evaluation(mdp, pi)``, ``assert ...``): in a notebook they show or
    test something, in a module they would run at import, slowly or failing.
Definitions, imports and assignments are kept, so helper functions and
constants the student wrote keep working.
"""

from __future__ import annotations

import ast
import io
import os
import re
import stat
import tokenize
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import nbformat

#: The exercise modules, in teaching order (the same tuple as course_rl.impl.MODULES).
MODULES = ("dp", "mc", "td", "q_learning", "reinforce")

# Caps against hostile or accidental giant submissions.  They are far above a
# real submission (five files of a few kB; notebooks with plots of a few MB).
MAX_ENTRIES = 5000  # files (zip members or directory entries) looked at
MAX_DEPTH = 8  # folder nesting searched for exercise files
MAX_DECLARED_TOTAL = 500 * 2**20  # sum of the sizes a zip claims for its members
MAX_PY_BYTES = 2 * 2**20  # one .py file
MAX_NOTEBOOK_BYTES = 50 * 2**20  # one .ipynb file (outputs may hold images)

#: Cell tags that mark code which is not the student's answer (checks, demos).
SKIP_TAGS = frozenset(
    {"check", "checks", "demo", "demos", "test", "tests", "autograder", "autograder-check", "skip-grading", "no-grade"}
)

#: Folders never searched: OS clutter, editor/Jupyter caches, and the
#: library's own packages (a student who zips a whole handout).
IGNORED_DIRS = frozenset({"__MACOSX", "__pycache__", ".ipynb_checkpoints", "course_rl", "autograder", "node_modules"})

# "dp.py", "DP.py", "01_dp.ipynb", "q-learning.py", "td (1).py", "mc copy.py".
_NAME = re.compile(
    r"^(?:\d+[ _.-]*)?(?P<module>dp|mc|td|q[ _-]?learning|reinforce)(?:[ _-]*\(\d+\)|[ _-]copy)?$",
    re.IGNORECASE,
)
_SUFFIXES = (".py", ".ipynb")


@dataclass
class SubmissionInfo:
    """What ``prepare_submission`` found and wrote.

    ``modules``        exercise modules written to ``folder`` (teaching order);
    ``origins``        module -> the file inside the submission it came from;
    ``warnings``       things the student should know (a file taken over another,
                       a renamed file, a skipped symlink), in plain words;
    ``errors``         problems that cost points (unreadable zip, no exercise
                       file, a file that is not text); plain words;
    ``module_errors``  module -> why its file was present but unusable, so the
                       grader can put the reason on that module's tests.
    """

    source: str
    folder: Path
    modules: list[str] = field(default_factory=list)
    origins: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    module_errors: dict[str, str] = field(default_factory=dict)

    @property
    def missing(self) -> list[str]:
        """Modules not in the submission (or unusable), in teaching order."""
        return [m for m in MODULES if m not in self.modules]

    def summary(self) -> str:
        """A few lines for the top of the student's feedback."""
        lines = []
        if self.modules:
            lines.append("Graded files: " + ", ".join(f"{m}.py (from {self.origins[m]})" for m in self.modules) + ".")
        lines += [f"Error: {e}" for e in self.errors]
        lines += [f"Warning: {w}" for w in self.warnings]
        return "\n".join(lines)


@dataclass
class _Candidate:
    module: str
    name: str  # path inside the submission, '/'-separated, for messages
    suffix: str  # ".py" or ".ipynb"
    depth: int
    read: Callable[[], bytes]  # capped; raises _Unreadable


class _Unreadable(Exception):
    """A member could not be read; the message is for the student."""


class _Rejected(Exception):
    """The whole submission is unusable; the message is for the student."""


def prepare_submission(path: str | os.PathLike, dest_dir: str | os.PathLike) -> SubmissionInfo:
    """Find the exercise modules in ``path`` and write them as ``dest_dir/<module>.py``.

    ``path`` is a folder, a ``.zip``, or a single ``.py``/``.ipynb`` file.
    ``dest_dir`` must not exist or be empty; it is created.  Returns a
    ``SubmissionInfo``; never raises on a bad submission (see the module doc).
    Raises ``ValueError`` if ``path`` does not exist or ``dest_dir`` is not empty.
    """
    source = Path(path)
    dest = Path(dest_dir)
    if not os.path.lexists(source):
        raise ValueError(f"submission {source} does not exist")
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise ValueError(f"destination {dest} exists and is not an empty folder")
    dest.mkdir(parents=True, exist_ok=True)
    info = SubmissionInfo(source=str(source), folder=dest)

    zf = None
    try:
        if source.is_symlink():
            raise _Rejected(f"the submission {source.name} is a symbolic link; submit the files themselves")
        if source.is_dir():
            candidates, others = _scan_directory(source, info)
            inner_zip = _only_a_zip_inside(source, candidates, others)
            if inner_zip is not None:
                # Gradescope keeps an uploaded zip as it is: grade what is inside.
                info.warnings.append(f"the files inside {inner_zip.name} were graded")
                candidates, others, zf = _scan_zip(inner_zip, info)
        elif source.is_file() and source.suffix.lower() in _SUFFIXES:
            candidates, others = _scan_single_file(source, info)
        elif source.is_file() and zipfile.is_zipfile(source):
            candidates, others, zf = _scan_zip(source, info)
        elif source.is_file() and source.suffix.lower() == ".zip":
            raise _Rejected(f"{source.name} is not a readable zip file (it may be damaged or not really a zip)")
        else:
            raise _Rejected(
                f"{source.name} is neither a folder, a .zip, nor a .py/.ipynb file; "
                f"submit {', '.join(m + '.py' for m in MODULES)} (any of them)"
            )
        _choose_and_write(candidates, others, info)
    except _Rejected as rejected:
        info.errors.append(str(rejected))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError) as error:
        info.errors.append(f"the submission could not be read ({type(error).__name__}: {error})")
    finally:
        if zf is not None:
            zf.close()
    return info


# --------------------------------------------------------------------------- scanning


def _match(filename: str) -> tuple[str, str] | None:
    """(module, suffix) if ``filename`` names an exercise file, else None."""
    stem, dot, suffix = filename.rpartition(".")
    suffix = "." + suffix.lower()
    if not dot or suffix not in _SUFFIXES:
        return None
    found = _NAME.match(stem.strip())
    if not found:
        return None
    module = re.sub(r"[ -]", "_", found.group("module").lower())
    module = "q_learning" if module.startswith("q") else module
    return module, suffix


def _ignored_part(part: str) -> bool:
    return part in IGNORED_DIRS or part.startswith(".")


def _scan_directory(root: Path, info: SubmissionInfo):
    """Walk ``root`` (no symlinks followed, bounded) and list candidate files."""
    candidates: list[_Candidate] = []
    others: list[str] = []
    seen = 0
    for folder, dirnames, filenames in os.walk(root, followlinks=False):
        relative = Path(folder).relative_to(root)
        depth = len(relative.parts)
        # Prune ignored and too-deep folders; never descend into a symlinked folder.
        kept = []
        for d in sorted(dirnames):
            full = Path(folder, d)
            if full.is_symlink():
                if depth < MAX_DEPTH:
                    others.append(_posix(relative / d) + " (symbolic link, skipped)")
                continue
            if not _ignored_part(d) and depth < MAX_DEPTH:
                kept.append(d)
        dirnames[:] = kept
        for filename in sorted(filenames):
            seen += 1
            if seen > MAX_ENTRIES:
                raise _Rejected(f"the submission holds more than {MAX_ENTRIES} files; submit only your exercise files")
            name = _posix(relative / filename)
            full = Path(folder, filename)
            matched = _match(filename)
            mode = os.lstat(full).st_mode
            if matched and stat.S_ISLNK(mode):
                info.warnings.append(f"{name} is a symbolic link and was skipped; submit the file itself")
                continue
            if matched and not stat.S_ISREG(mode):
                info.warnings.append(f"{name} is not a regular file and was skipped")
                continue
            if matched:
                module, suffix = matched
                candidates.append(_Candidate(module, name, suffix, depth, _file_reader(full, name, suffix)))
            elif not filename.startswith("."):
                others.append(name)
    return candidates, others


def _only_a_zip_inside(root: Path, candidates: list, others: list[str]) -> Path | None:
    """The zip to open when a folder holds no exercise file but zip(s) at its top: the first by name."""
    if candidates:
        return None
    zips = sorted(name for name in others if "/" not in name and name.lower().endswith(".zip"))
    for name in zips:
        path = root / name
        if not path.is_symlink() and path.is_file() and zipfile.is_zipfile(path):
            return path
    return None


def _scan_single_file(path: Path, info: SubmissionInfo):
    matched = _match(path.name)
    if matched is None:
        raise _Rejected(
            f"{path.name} is not one of the exercise files; name it one of "
            f"{', '.join(m + '.py' for m in MODULES)} (or the matching .ipynb)"
        )
    module, suffix = matched
    return [_Candidate(module, path.name, suffix, 0, _file_reader(path, path.name, suffix))], []


def _file_reader(path: Path, name: str, suffix: str):
    cap = MAX_PY_BYTES if suffix == ".py" else MAX_NOTEBOOK_BYTES

    def read() -> bytes:
        # O_NOFOLLOW: the file may have been swapped for a symlink since the scan.
        try:
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
        except OSError as error:
            raise _Unreadable(f"{name} could not be opened ({error.strerror})") from None
        with os.fdopen(fd, "rb") as handle:
            if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                raise _Unreadable(f"{name} is not a regular file")
            return _read_capped(handle, cap, name)

    return read


def _scan_zip(path: Path, info: SubmissionInfo):
    """List candidate members of a zip without extracting anything."""
    try:
        zf = zipfile.ZipFile(path)
        members = zf.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, ValueError) as error:
        raise _Rejected(f"{path.name} is not a readable zip file ({error})") from None
    if len(members) > MAX_ENTRIES:
        zf.close()
        raise _Rejected(f"the zip holds {len(members)} entries; at most {MAX_ENTRIES} are accepted")
    declared = sum(m.file_size for m in members)
    if declared > MAX_DECLARED_TOTAL:
        zf.close()
        raise _Rejected(
            f"the zip would unpack to {declared / 2**20:.0f} MB; at most {MAX_DECLARED_TOTAL // 2**20} MB "
            "are accepted (submit only your exercise files)"
        )
    candidates: list[_Candidate] = []
    others: list[str] = []
    for member in members:
        if member.is_dir():
            continue
        raw = member.filename.replace("\\", "/")  # zips made on Windows
        pure = PurePosixPath(raw)
        matched = _match(pure.name)
        unsafe = raw.startswith("/") or re.match(r"^[A-Za-z]:", raw) or ".." in pure.parts
        if unsafe:
            if matched:
                info.warnings.append(f"{raw} has an unsafe path (absolute or with '..') and was skipped")
            continue
        parts = [p for p in pure.parts if p not in ("", ".")]
        if any(_ignored_part(p) for p in parts[:-1]) or len(parts) - 1 > MAX_DEPTH:
            continue
        is_link = stat.S_ISLNK(member.external_attr >> 16)
        if matched and is_link:
            info.warnings.append(f"{raw} is a symbolic link and was skipped; submit the file itself")
            continue
        if matched:
            module, suffix = matched
            if member.flag_bits & 0x1:
                reader = _failing_reader(f"{raw} is encrypted (password-protected); submit it unencrypted")
            else:
                reader = _zip_reader(zf, member, raw, suffix)
            candidates.append(_Candidate(module, raw, suffix, len(parts) - 1, reader))
        elif not parts[-1].startswith("."):
            others.append(raw + (" (symbolic link, skipped)" if is_link else ""))
    return candidates, others, zf


def _zip_reader(zf: zipfile.ZipFile, member: zipfile.ZipInfo, name: str, suffix: str):
    cap = MAX_PY_BYTES if suffix == ".py" else MAX_NOTEBOOK_BYTES

    def read() -> bytes:
        try:
            with zf.open(member) as handle:
                return _read_capped(handle, cap, name)
        except _Unreadable:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, RuntimeError, NotImplementedError, ValueError) as error:
            # zlib.error is not an OSError subclass; catch it by name below.
            raise _Unreadable(f"{name} could not be read from the zip ({error})") from None
        except Exception as error:  # zlib.error, lzma/bz2 errors on a damaged member
            raise _Unreadable(f"{name} could not be read from the zip ({type(error).__name__}: {error})") from None

    return read


def _failing_reader(message: str):
    def read() -> bytes:
        raise _Unreadable(message)

    return read


def _read_capped(handle, cap: int, name: str) -> bytes:
    """Read at most ``cap`` bytes; more means the file is rejected (headers can lie)."""
    data = handle.read(cap + 1)
    if len(data) > cap:
        raise _Unreadable(f"{name} is larger than {cap // 2**20} MB; that cannot be an exercise file")
    return data


def _posix(path: Path) -> str:
    return PurePosixPath(*path.parts).as_posix() if path.parts else "."


# --------------------------------------------------------------------------- choosing and converting


def _choose_and_write(candidates: list[_Candidate], others: list[str], info: SubmissionInfo) -> None:
    by_module: dict[str, list[_Candidate]] = {}
    for candidate in candidates:
        by_module.setdefault(candidate.module, []).append(candidate)

    for module in MODULES:
        options = by_module.get(module, [])
        if not options:
            continue
        # Prefer a .py over a notebook, then the shallowest, then the exact name, then alphabetical.
        options.sort(key=lambda c: (c.suffix != ".py", c.depth, PurePosixPath(c.name).stem != module, c.name))
        chosen = options[0]
        skipped_notebooks = [c.name for c in options[1:] if c.suffix == ".ipynb" and chosen.suffix == ".py"]
        skipped_same_kind = [c.name for c in options[1:] if c.suffix == chosen.suffix]
        if skipped_notebooks:
            info.warnings.append(
                f"both {chosen.name} and {', '.join(skipped_notebooks)} were submitted; "
                f"{chosen.name} was graded (a .py file is preferred over a notebook)"
            )
        if skipped_same_kind:
            info.warnings.append(
                f"{module} was found more than once ({', '.join([chosen.name] + skipped_same_kind)}); "
                f"{chosen.name} was graded"
            )
        filename = PurePosixPath(chosen.name).name
        if filename != module + chosen.suffix:
            info.warnings.append(f"{chosen.name} was graded as {module}{chosen.suffix}; please use the exact name")
        try:
            data = chosen.read()
            code = (_python_source(data, chosen.name) if chosen.suffix == ".py"
                    else _notebook_code(data, chosen.name, info))
        except _Unreadable as problem:
            info.module_errors[module] = str(problem)
            continue
        (info.folder / f"{module}.py").write_bytes(code)
        info.modules.append(module)
        info.origins[module] = chosen.name

    for message in info.module_errors.values():
        info.errors.append(message)
    if not candidates and not info.module_errors:
        found = ", ".join(others[:10]) + (f" and {len(others) - 10} more" if len(others) > 10 else "")
        info.errors.append(
            "no exercise file was found in the submission; expected any of "
            + ", ".join(m + ".py" for m in MODULES)
            + " (or the matching .ipynb notebooks)"
            + (f"; found: {found}" if others else "; the submission is empty")
        )


def _decode(data: bytes, name: str) -> str:
    """Text of a Python file: UTF-8 (with or without BOM) or its PEP 263 coding cookie."""
    if b"\x00" in data:
        raise _Unreadable(f"{name} contains NUL bytes: it looks like a binary file, not Python source")
    try:
        encoding, _ = tokenize.detect_encoding(io.BytesIO(data).readline)
    except SyntaxError as error:
        if "unknown encoding" in str(error):
            raise _Unreadable(f"{name} declares an unknown encoding ({error}); save it as UTF-8") from None
        encoding = "utf-8"  # no usable cookie and not UTF-8: the decode below says where
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise _Unreadable(
            f"{name} is not valid {encoding.upper()} text (byte 0x{data[error.start]:02x} on line {line}); "
            "save it with UTF-8 encoding"
        ) from None


def _python_source(data: bytes, name: str) -> bytes:
    """A .py file is kept byte for byte once it is known to decode (so a coding cookie stays true)."""
    _decode(data, name)
    return data


_MAGIC_LINE = re.compile(r"^\s*[%!]")


def _notebook_code(data: bytes, name: str, info: SubmissionInfo) -> bytes:
    """The module a notebook defines: its answer cells, minus magics, displays and checks."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise _Unreadable(f"{name} is not a UTF-8 notebook file") from None
    try:
        notebook = nbformat.reads(text, as_version=4)
    except Exception as error:  # nbformat raises json, validation and version errors
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise _Unreadable(f"{name} is not a readable Jupyter notebook ({first_line})") from None

    pieces = [f"# Code taken from the notebook {name} by the course-rl autograder.\n"]
    for index, cell in enumerate(notebook.get("cells", []), start=1):
        if cell.get("cell_type") != "code":
            continue
        metadata = cell.get("metadata", {}) or {}
        tags = {str(t).lower() for t in (metadata.get("tags") or [])}
        nbgrader = metadata.get("nbgrader") or {}
        if tags & SKIP_TAGS or (nbgrader.get("grade") and not nbgrader.get("solution")):
            continue
        source = cell.get("source", "")
        source = "".join(source) if isinstance(source, list) else str(source)
        if source.lstrip().startswith("%%"):
            continue  # a cell magic (%%time, %%capture, %%bash): not Python
        lines = ["" if _MAGIC_LINE.match(line) else line for line in source.splitlines()]
        code = _drop_top_level_effects("\n".join(lines))
        if code is None:
            info.warnings.append(
                f"{name}: code cell {index} is not valid Python and was left out "
                "(if your answer is in it, fix the cell and resubmit)"
            )
            continue
        if code.strip():
            pieces.append(f"\n# --- {name}, code cell {index} ---\n{code}\n")
    return "".join(pieces).encode("utf-8")


def _drop_top_level_effects(code: str) -> str | None:
    """Blank out top-level bare expressions and asserts; None if the code does not parse."""
    try:
        tree = ast.parse(code)
    except (SyntaxError, ValueError):
        return None
    lines = code.splitlines()
    kept_lines: set[int] = set()
    dropped: list[ast.stmt] = []
    for statement in tree.body:
        first = min([statement.lineno] + [d.lineno for d in getattr(statement, "decorator_list", [])])
        span = set(range(first, (statement.end_lineno or statement.lineno) + 1))
        if isinstance(statement, (ast.Expr, ast.Assert)) and not _is_docstring(statement, tree):
            dropped.append(statement)
        else:
            kept_lines |= span
    for statement in dropped:
        own_lines = range(statement.lineno, (statement.end_lineno or statement.lineno) + 1)
        if kept_lines.intersection(own_lines):
            continue  # shares a line with a kept statement (a; b): keep it rather than cut code
        for line in own_lines:
            lines[line - 1] = ""
    return "\n".join(lines)


def _is_docstring(statement: ast.stmt, tree: ast.Module) -> bool:
    return (
        statement is tree.body[0]
        and isinstance(statement, ast.Expr)
        and isinstance(statement.value, ast.Constant)
        and isinstance(statement.value.value, str)
    )
