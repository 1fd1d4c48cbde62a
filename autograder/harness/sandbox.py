"""Isolation of the worker processes: limits, unprivileged users, protected paths, clean kills.

Design (why it holds)
---------------------
* Every worker starts in its own session (``start_new_session=True``), so its
  pid is its process-group id: ``killpg(pid, SIGKILL)`` kills the worker and
  every process it forked that stayed in the group, SIGTERM handlers or not.
  The group is killed *before* the worker is reaped, so its pid (and group
  id) cannot have been reused by an unrelated process.
* Limits are applied by the worker itself before student code is imported
  (``resource.setrlimit``: address space, CPU seconds, file size, processes,
  open files, no core dumps); they cannot be raised again without privilege.
* Under root (Gradescope, a grading container) each worker runs as a uid of
  its own that no other process has (``UID_BASE + 16 * grader_pid + slot``; the
  uid need not exist in /etc/passwd).  That gives three things:
  - kill-everything: a helper forked as that uid calls ``kill(-1, SIGKILL)``,
    which reaches every process of the uid, including grandchildren that
    called ``setsid()`` to leave the group (a fork bomb included);
  - ``RLIMIT_NPROC`` counts exactly that worker's processes;
  - file isolation: the worker can write only its scratch directory (and
    world-writable places like /tmp, which the grader never reads from), and
    read nothing that ``protect()`` closed: the grader's package, tests,
    committed data and solutions (see ``protected_paths``).
  The worker never needs the autograder package: it runs from a private
  runtime copy of ``worker.py`` and ``protocol.py``; it needs only the
  Python installation, numpy, gymnasium and ``course_rl``.
* Not root (a student running ``course-rl check``): the same processes and
  limits, under the student's own user; no file isolation (there is nothing
  to hide from the student on their own machine) and a forked process that
  leaves its group with ``setsid()`` is not chased.  ``describe()`` says so.
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

#: Default limits for a worker (per process; see worker._apply_limits).
DEFAULT_ADDRESS_SPACE = 2 * 2**30  # bytes of virtual memory
DEFAULT_FILE_SIZE = 16 * 2**20  # bytes per file written
DEFAULT_OPEN_FILES = 256
DEFAULT_PROCESSES = 64  # processes + threads of the worker's own uid (root only)
UID_BASE = 1_000_000
UIDS_PER_GRADER = 16

HARNESS_DIR = Path(__file__).resolve().parent

#: Standard modules a student may import (preloaded when the stdlib is unreadable after the drop).
COMMON_STDLIB = (
    "math", "random", "itertools", "collections", "collections.abc", "functools", "heapq", "bisect",
    "typing", "dataclasses", "copy", "operator", "statistics", "time", "warnings", "enum", "numbers",
    "fractions", "decimal", "string", "re", "json", "io", "abc", "contextlib", "types", "textwrap",
    "pprint", "array", "queue", "logging", "traceback", "inspect", "ctypes", "threading", "multiprocessing",
    "subprocess", "signal", "tempfile", "pathlib", "glob", "shutil", "struct", "hashlib", "pickle",
)


def _readable_by_others(folder: Path) -> bool:
    """Whether a user other than the owner (and not in its group) can reach and read ``folder``."""
    folder = folder.resolve()
    for ancestor in [*reversed(folder.parents), folder]:
        try:
            mode = ancestor.stat().st_mode
        except OSError:
            return False
        if not mode & stat.S_IXOTH:
            return False
    return bool(folder.stat().st_mode & stat.S_IROTH)


def is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


@dataclass
class Sandbox:
    """One grading session's isolation: a private temp root, a runtime copy, uids, protected paths."""

    address_space: int | None = DEFAULT_ADDRESS_SPACE
    file_size: int = DEFAULT_FILE_SIZE
    open_files: int = DEFAULT_OPEN_FILES
    processes: int = DEFAULT_PROCESSES
    privilege_drop: bool = field(default_factory=is_root)
    root: Path = field(init=False)
    runtime: Path = field(init=False)
    protected: list[Path] = field(default_factory=list)
    _slot: int = 0
    _counter: int = 0

    def __post_init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="course-rl-grading-"))
        self.runtime = self.root / "runtime"
        self.runtime.mkdir()
        for name in ("worker.py", "protocol.py"):
            shutil.copyfile(HARNESS_DIR / name, self.runtime / name)
            os.chmod(self.runtime / name, 0o644)
        os.chmod(self.runtime, 0o755)
        if self.privilege_drop:
            os.chmod(self.root, 0o711)  # workers may enter their own scratch dir, not list others

    # ------------------------------------------------------------ workers
    def new_identity(self) -> int | None:
        """A uid for the next worker (root only), unused by any other live process."""
        if not self.privilege_drop:
            return None
        uid = UID_BASE + UIDS_PER_GRADER * os.getpid() + self._slot
        self._slot = (self._slot + 1) % UIDS_PER_GRADER
        kill_uid(uid)  # a reused slot starts empty
        return uid

    def new_scratch(self, label: str, uid: int | None) -> Path:
        self._counter += 1
        scratch = self.root / f"w{self._counter}-{label}"
        scratch.mkdir(mode=0o700)
        if uid is not None:
            os.chown(scratch, uid, uid)
        return scratch

    def limits(self, cpu_seconds: float) -> dict:
        limits = {
            "address_space": self.address_space,
            "cpu_seconds": max(1, int(cpu_seconds) + 1),
            "file_size": self.file_size,
            "open_files": self.open_files,
        }
        if self.privilege_drop:
            limits["processes"] = self.processes
        return limits

    def preload_modules(self) -> list[str]:
        """Modules the worker imports before dropping privileges and loading student code.

        numpy always (its import is not the student's time).  When the
        interpreter's own files are not readable by other users (a Python under
        /root, as pyenv installs it), the worker must import, while still root,
        whatever the student's code may need later: gymnasium and its toy-text
        envs, course_rl, and the standard modules students commonly import.
        """
        if not self.privilege_drop or _readable_by_others(Path(os.__file__).parent):
            return ["numpy"]
        return ["numpy", "gymnasium", "gymnasium.envs.toy_text", "gymnasium.wrappers", "course_rl",
                "course_rl.env", "course_rl.envs", *COMMON_STDLIB]

    def environment(self, scratch: Path) -> dict:
        """The worker's whole environment: nothing of the grader's leaks in."""
        return {
            "PATH": "/usr/local/bin:/usr/bin:/bin",
            "HOME": str(scratch),
            "TMPDIR": str(scratch),
            "LANG": "C.UTF-8",
            "LC_ALL": "C.UTF-8",
            # One BLAS thread: cores are shared with other workers, and threads count as processes.
            "OPENBLAS_NUM_THREADS": "1",
            "OMP_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "MPLBACKEND": "Agg",
        }

    # ------------------------------------------------------------ protection
    def protect(self, extra: list[Path] | tuple = ()) -> list[Path]:
        """Close the grader's files to the workers' uids (root only; idempotent).

        Removes group/other permissions from each of ``protected_paths(extra)``.
        Returns what was protected.
        """
        if not self.privilege_drop:
            return []
        done = []
        for path in protected_paths(extra):
            try:
                mode = path.lstat().st_mode
            except OSError:
                continue
            if stat.S_ISLNK(mode):
                continue
            if path.is_dir() and path in _traverse_only_dirs():
                os.chmod(path, 0o711)  # passable (to reach course_rl, a venv), not listable
            else:
                os.chmod(path, stat.S_IMODE(mode) & 0o700)
            done.append(path)
        self.protected = done
        return done

    def describe(self) -> str:
        if self.privilege_drop:
            return (
                "isolation: student code runs in child processes as an unprivileged uid of its own, "
                "with memory/CPU/process/file limits; grader files, tests and solutions are unreadable to it"
            )
        if is_root():
            return "isolation: child processes with resource limits (privilege drop disabled)"
        return (
            "isolation: child processes with resource limits (not running as root: student code runs "
            "as your own user, without file isolation)"
        )

    def cleanup(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


def _traverse_only_dirs() -> set[Path]:
    """Folders the workers must pass through (to reach course_rl or a venv) but not list."""
    from course_rl.impl import PROJECT_ROOT

    return {PROJECT_ROOT}


def protected_paths(extra=()) -> list[Path]:
    """What workers must not read, under root.

    * the ``autograder`` package (tests, oracle, mistakes catalog, committed data)
      and ``solutions`` wherever they are installed;
    * in a checkout (the folder holding ``course_rl/`` has a pyproject.toml or
      .git): every entry of that folder except ``course_rl`` and virtual
      environments, which the workers need (the folder itself stays
      traversable but not listable) -- that covers .git (whose history holds the
      solutions), tests/, benchmarks/ and the rest;
    * ``extra``: e.g. the tests folder in use, COURSE_RL_PROTECT entries (the
      Gradescope bundle's source folder).
    """
    import importlib.util

    from course_rl.impl import PROJECT_ROOT

    paths: list[Path] = [HARNESS_DIR.parent]
    for name in ("solutions",):
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            paths.extend(Path(p) for p in spec.submodule_search_locations)
    root = PROJECT_ROOT
    if (root / "pyproject.toml").exists() or (root / ".git").exists():
        course_rl_dir = (root / "course_rl").resolve()
        needed = {course_rl_dir}
        for interpreter_root in {Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve()}:
            needed.add(interpreter_root)
        for entry in root.iterdir():
            resolved = entry.resolve()
            if resolved in needed or (entry / "pyvenv.cfg").exists():
                continue
            if any(_is_within(n, resolved) for n in needed):  # e.g. the venv lives inside this entry
                continue
            paths.append(entry)
        paths.append(root)
    for item in extra:
        paths.append(Path(item))
    for item in os.environ.get("COURSE_RL_PROTECT", "").split(os.pathsep):
        if item:
            paths.append(Path(item))
    unique, seen = [], set()
    for p in paths:
        p = Path(os.path.abspath(p))
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return unique


def _is_within(inner: Path, outer: Path) -> bool:
    try:
        inner.relative_to(outer)
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- killing
def kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def kill_uid(uid: int | None) -> None:
    """SIGKILL every process of ``uid`` (root only): a helper becomes that uid and calls kill(-1).

    ``kill(-1, sig)`` sends to every process the caller may signal (those of
    its uid) except itself, in one system call: forked, re-parented and
    ``setsid()`` processes included.  Repeated until none is left (a process
    being forked at that moment).
    """
    if uid is None or not is_root():
        return
    for _ in range(20):
        pid = os.fork()
        if pid == 0:  # the helper: only system calls between fork and _exit
            try:
                os.setgroups([])
                os.setgid(uid)
                os.setuid(uid)
                os.kill(-1, signal.SIGKILL)
            except BaseException:  # noqa: BLE001
                os._exit(1)
            os._exit(0)
        os.waitpid(pid, 0)
        if not processes_of_uid(uid):
            return


def processes_of_uid(uid: int) -> list[int]:
    """Live (non-zombie) processes whose real uid is ``uid`` (scans /proc)."""
    found = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return found
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/status") as handle:
                text = handle.read()
        except OSError:
            continue
        state = uid_line = None
        for line in text.splitlines():
            if line.startswith("State:"):
                state = line.split()[1]
            elif line.startswith("Uid:"):
                uid_line = line.split()
                break
        if uid_line and int(uid_line[1]) == uid and state != "Z":
            found.append(int(entry))
    return found


def processes_in_group(pgid: int) -> list[int]:
    """Live processes whose process group is ``pgid`` (scans /proc; for checks and tests)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                data = handle.read()
        except OSError:
            continue
        fields = data[data.rfind(")") + 2:].split()
        if len(fields) > 2 and int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(entry))
    return found
