"""Isolation of the worker processes: limits, unprivileged users, protected paths, clean kills.

Design (why it holds)
---------------------
* Every worker starts in its own session (``setsid()`` in the fork server's
  child, ``start_new_session=True`` when started directly), so its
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
    read nothing that ``protect()`` hides: the grader's package, tests,
    committed data and solutions.  One list says what that is
    (``protected``), with, per entry, what each of the two ways of hiding
    closes.  Preferred, and non-invasive: each worker gets a private mount
    namespace in which those paths are covered by empty read-only mounts
    (``worker.hide_paths``), so the files keep their permissions and every
    other process sees them as before.  Only where the kernel refuses mount
    namespaces (a container without CAP_SYS_ADMIN, or with
    COURSE_RL_NO_MOUNT_NAMESPACE=1) does ``protect()`` fall back to removing
    group/other permissions, and then only from what must be hidden (a
    checkout's secret entries, not the whole checkout); ``describe()`` says
    which.  The same namespace step gives each worker, where the kernel allows
    (``isolation_features``), an empty network namespace, a /proc with
    hidepid=2 and private /tmp, /var/tmp, /dev/shm; the chmod fallback has none.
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
    #: None: hide with mount namespaces when the kernel allows it (probed once), else chmod;
    #: True: namespaces without the probe; False: chmod only (so does COURSE_RL_NO_MOUNT_NAMESPACE=1).
    namespaces: bool | None = None
    #: After protect(): "namespace", "chmod" or "none".
    hiding: str = "none"
    #: What each worker hides (worker.hide_paths), in namespace mode.
    hide_spec: dict | None = None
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
        # gymnasium and course_rl's models always: a call's clock runs from the parent's request, so the
        # first env a worker builds must not pay for gymnasium's import.
        if not self.privilege_drop or _readable_by_others(Path(os.__file__).parent):
            return ["numpy", "gymnasium", "gymnasium.envs.toy_text", "gymnasium.wrappers", "course_rl.mdp",
                    "course_rl.env", "course_rl.envs"]
        return ["numpy", "gymnasium", "gymnasium.envs.toy_text", "gymnasium.wrappers", "course_rl",
                "course_rl.env", "course_rl.envs", *COMMON_STDLIB]

    def fork_server_preload_modules(self) -> list[str]:
        """What the fork server imports once for all workers: everything a worker may need.

        Paid once per grading session instead of once per worker, so it
        includes what ``preload_modules`` leaves to the worker's own import
        (gymnasium, course_rl, common standard modules).
        """
        return ["numpy", "gymnasium", "gymnasium.envs.toy_text", "gymnasium.wrappers", "course_rl",
                "course_rl.mdp", "course_rl.env", "course_rl.envs", *COMMON_STDLIB]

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
        """Hide the grader's files from the workers' uids (root only; idempotent).

        Both ways hide ``protected(extra)``.  With mount namespaces (the
        default where the kernel allows them): nothing is changed on disk;
        every worker covers ``protected_paths(extra)`` in its own namespace
        before any student code runs.  Otherwise (``namespaces=False`` or
        COURSE_RL_NO_MOUNT_NAMESPACE=1 too): removes group/other permissions
        (not undone) from ``chmod_protected_paths(extra)``, skipping symlinks
        and what does not exist.  Returns what is hidden.
        """
        if not self.privilege_drop:
            return []
        if self._namespaces_wanted():
            paths = protected_paths(extra)
            resolved = []
            for path in paths:
                real = os.path.realpath(path)
                if real not in resolved:
                    resolved.append(real)
            self.hide_spec = self._namespace_spec(resolved)
            self.hiding = "namespace"
            self.protected = paths
            return paths
        self.hiding = "chmod"
        done = []
        for path in chmod_protected_paths(extra):
            try:
                mode = path.lstat().st_mode
            except OSError:
                continue
            if stat.S_ISLNK(mode):
                continue
            os.chmod(path, stat.S_IMODE(mode) & 0o700)
            done.append(path)
        self.protected = done
        return done

    def _namespaces_wanted(self) -> bool:
        if os.environ.get("COURSE_RL_NO_MOUNT_NAMESPACE") or self.namespaces is False:
            return False
        return bool(self.namespaces) or mount_namespaces_work()

    def _namespace_spec(self, hidden: list[str]) -> dict:
        """worker.hide_paths's spec: cover ``hidden``, and make the Python installation reachable.

        A folder above the installation that others cannot pass (pyenv's Python
        under /root, mode 0700) is covered too, by a passable tmpfs with the
        installation bound back inside (read-only): the worker imports whatever
        the grading Python has installed, and sees nothing else of that folder.
        """
        keep = keep_paths(self.root)
        paths = list(hidden)
        for folder in impassable_ancestors([*interpreter_paths(), *keep]):
            if str(folder) not in paths:
                paths.append(str(folder))
        paths.sort(key=lambda p: p.count("/"))  # outermost first
        blank = self.root / "hidden-file"
        if not blank.exists():
            blank.touch(mode=0o000)
            os.chmod(blank, 0o000)
        features = isolation_features()
        return {"paths": paths, "keep": sorted({str(p) for p in [*keep, *interpreter_paths()]}),
                "blank_file": str(blank), "network": features["network"], "proc": features["proc"],
                "private_temp": [d for d in PRIVATE_TEMP_DIRS if os.path.isdir(d)] if features["private_temp"] else [],
                "private_temp_size": PRIVATE_TEMP_SIZE}

    def worker_hide_spec(self) -> dict | None:
        """What each worker covers: the protected paths after ``protect()``; before it (or without
        it) at least the reachability of the Python installation, where mount namespaces work."""
        if self.hide_spec is not None or not self.privilege_drop:
            return self.hide_spec
        if not self._namespaces_wanted():
            return None
        spec = self._namespace_spec([])
        return spec if spec["paths"] or spec["network"] or spec["proc"] or spec["private_temp"] else None

    def describe(self) -> str:
        if self.privilege_drop:
            text = ("isolation: student code runs in child processes as an unprivileged uid of its own, "
                    "with memory/CPU/process/file limits; ")
            if self.hiding == "chmod":
                return text + (
                    "mount namespaces are not available here, so the grader made its files, tests and "
                    "solutions unreadable to it by removing group/other permissions from: "
                    + ", ".join(str(p) for p in self.protected)
                    + " (no network isolation, shared /tmp, other processes visible in /proc)"
                )
            spec = self.hide_spec or {}
            extras = [text for key, text in (("network", "no network"), ("proc", "only its own processes in /proc"),
                                             ("private_temp", "a private /tmp, /var/tmp and /dev/shm"))
                      if spec.get(key)]
            return text + ("grader files, tests and solutions are hidden from it (a private mount namespace "
                           "per worker; their permissions are untouched)"
                           + (f"; {', '.join(extras)}" if extras else ""))
        if is_root():
            return "isolation: child processes with resource limits (privilege drop disabled)"
        return (
            "isolation: child processes with resource limits (not running as root: student code runs "
            "as your own user, without file isolation)"
        )

    def cleanup(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


def private_log(path: Path):
    """A worker's log file, opened for writing, readable by the grader only (0600, root's under root): the
    worker writes it through the descriptor it inherits, and no other worker can read one student's output."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), 0o600)
    os.fchmod(fd, 0o600)
    return os.fdopen(fd, "wb")


#: Folders every process may write, given each worker as a fresh empty tmpfs of its own (namespace mode):
#: what one worker leaves there is gone when it ends, and no other worker sees it.
PRIVATE_TEMP_DIRS = ("/tmp", "/var/tmp", "/dev/shm")
#: Size of each private temp folder (tmpfs pages are memory: the address-space limit does not count them).
PRIVATE_TEMP_SIZE = 64 * 2**20


def isolation_features() -> dict:
    """Which extra isolation this kernel gives a worker beyond hidden paths (probed once, root only):
    ``network`` (an empty network namespace: no interface but a down loopback), ``proc`` (a /proc of its
    own mounted with hidepid=2, so no other user's processes, and so no grader command line, can be seen),
    ``private_temp`` (fresh /tmp, /var/tmp, /dev/shm).  Each is tried in a forked child."""
    global _FEATURES
    if _FEATURES is not None:
        return _FEATURES
    _FEATURES = {"network": False, "proc": False, "private_temp": False}
    if not is_root() or not sys.platform.startswith("linux"):
        return _FEATURES
    from autograder.harness.worker import hide_paths

    for feature in list(_FEATURES):
        pid = os.fork()
        if pid == 0:  # the probe: only ours, exits at once
            code = 1
            try:
                hide_paths({feature: True} if feature != "private_temp" else {"private_temp": ["/tmp"]})
                code = 0
            except BaseException:  # in a forked child: any failure is the answer
                code = 1
            os._exit(code)
        _, status = os.waitpid(pid, 0)
        _FEATURES[feature] = os.waitstatus_to_exitcode(status) == 0
    return _FEATURES


_FEATURES: dict | None = None


def mount_namespaces_work() -> bool:
    """Whether this kernel lets root give a process a private mount namespace (probed once).

    A forked child runs the worker's own ``hide_paths`` on a scratch tree and
    checks that the hidden file is gone and the kept folder is still there.
    """
    global _NAMESPACES_WORK
    if _NAMESPACES_WORK is not None:
        return _NAMESPACES_WORK
    if not is_root() or not sys.platform.startswith("linux"):
        _NAMESPACES_WORK = False
        return False
    from autograder.harness.worker import hide_paths

    probe = Path(tempfile.mkdtemp(prefix="course-rl-mount-probe-"))
    try:
        (probe / "secret" / "kept").mkdir(parents=True)
        (probe / "secret" / "data.txt").write_text("x")
        (probe / "kept.txt").write_text("x")
        blank = probe / "blank"
        blank.touch(mode=0o000)
        pid = os.fork()
        if pid == 0:  # the probe: only ours, exits at once
            code = 1
            try:
                hide_paths({"paths": [str(probe / "secret"), str(probe / "kept.txt")],
                            "keep": [str(probe / "secret" / "kept")], "blank_file": str(blank)})
                ok = (not (probe / "secret" / "data.txt").exists() and (probe / "secret" / "kept").is_dir()
                      and (probe / "kept.txt").stat().st_size == 0)
                code = 0 if ok else 1
            except BaseException:  # in a forked child: any failure is the answer
                code = 1
            os._exit(code)
        _, status = os.waitpid(pid, 0)
        _NAMESPACES_WORK = os.waitstatus_to_exitcode(status) == 0 and (probe / "secret" / "data.txt").exists()
    except OSError:
        _NAMESPACES_WORK = False
    finally:
        shutil.rmtree(probe, ignore_errors=True)
    return _NAMESPACES_WORK


_NAMESPACES_WORK: bool | None = None


def interpreter_paths() -> list[Path]:
    """The grading Python's own folders: its prefixes and every ``sys.path`` folder inside them.

    The standard library, lib-dynload and site-packages (of the venv and of
    the base installation): what a student's ``import csv`` or ``import
    matplotlib.pyplot`` reads.  The worker checks, after the privilege drop,
    that it can read each of them (``readable_check``).
    """
    prefixes = {Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve()}
    found = set(prefixes)
    for entry in sys.path:
        if entry and os.path.isabs(entry) and os.path.isdir(entry):
            real = Path(entry).resolve()
            if any(_is_within(real, prefix) for prefix in prefixes):
                found.add(real)
    return sorted(found)


def impassable_ancestors(paths) -> list[Path]:
    """For each path, its outermost ancestor that other users cannot pass (no o+x): e.g. /root for
    /root/.pyenv/versions/3.11.7 (mode 0700).  The path itself is not included: a folder that is
    itself unreadable cannot be shown by a bind mount (``readable_check`` reports it)."""
    found = []
    for path in paths:
        path = Path(path).resolve()
        for ancestor in reversed(path.parents):  # outermost first
            try:
                mode = ancestor.stat().st_mode
            except OSError:
                break
            if not mode & stat.S_IXOTH:
                if ancestor not in found:
                    found.append(ancestor)
                break
    return found


def readable_check() -> dict:
    """What a worker checks after dropping privileges, before it says ready (see worker.check_readable).

    ``folders``: the interpreter's folders (must be listable and passable);
    ``files``: standard modules that are never preloaded (``csv.py``,
    ``gzip.py``), so the check proves that a student's ``import csv`` will work, not only that the
    folder opens.
    """
    stdlib = Path(os.__file__).resolve().parent
    files = [str(stdlib / name) for name in ("csv.py", "gzip.py") if (stdlib / name).is_file()]
    return {"folders": [str(p) for p in interpreter_paths()], "files": files}


def keep_paths(sandbox_root: Path) -> list[Path]:
    """Folders a worker needs even when they lie inside a hidden one: course_rl, the interpreter's
    prefixes, numpy's and gymnasium's site-packages, the virtual environments at the top of the
    folder holding course_rl/, and the sandbox root (its scratch folders and blank file)."""
    import importlib.util

    from course_rl.impl import PROJECT_ROOT

    keep = {Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve(), (PROJECT_ROOT / "course_rl").resolve(),
            Path(sandbox_root).resolve()}
    for name in ("numpy", "gymnasium"):
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin:
            keep.add(Path(spec.origin).resolve().parent.parent)  # its site-packages folder
    if PROJECT_ROOT.is_dir():
        for entry in PROJECT_ROOT.iterdir():
            if (entry / "pyvenv.cfg").exists():
                keep.add(entry.resolve())
    return sorted(keep)


#: The entries of a checkout the chmod fallback closes (besides the autograder package): .git (whose
#: history holds the solutions), the solutions, the project's tests (buggy variants, hostile cases)
#: and the benchmarks.  The rest of the checkout (course_rl/ above all) must stay readable.
CHECKOUT_SECRETS = (".git", "solutions", "tests", "benchmarks")


@dataclass(frozen=True)
class Protected:
    """One thing the workers must not see, and how each way of hiding closes it.

    ``path`` is what a worker's mount namespace covers (``worker.hide_paths``:
    the whole folder or file, with ``keep_paths`` bound back inside);
    ``chmod`` is what the fallback without namespaces makes root-only
    instead: ``(path,)``, except for a checkout, where only its
    ``CHECKOUT_SECRETS`` are closed (the workers need its ``course_rl/``,
    and a chmod cannot bind anything back).
    """

    path: Path
    chmod: tuple[Path, ...]


def is_checkout(root: Path) -> bool:
    """Whether the folder holding ``course_rl/`` is a project folder to hide, not site-packages.

    A checkout, a handout and an unpacked Gradescope bundle (``$ROOT/source``
    on ``PYTHONPATH``) have a pyproject.toml; a clone has .git even without
    it.  Deliberately not ``course_rl.impl.local_project()``: that answers
    "where are this project's exercises" and says None for the bundle (no
    solutions/, no handout marker) and for a clone whose solutions/ is
    absent, whose .git history still holds the solutions: hiding must not
    depend on the solutions being there.
    """
    return (root / "pyproject.toml").exists() or (root / ".git").exists()


def protected(extra=(), project_root: Path | None = None) -> list[Protected]:
    """The one list of what workers must not see, under root (``Sandbox.protect`` hides it one way or the other).

    * the ``autograder`` package (tests, oracle, mistakes catalog, committed data)
      and ``solutions`` wherever they are installed;
    * a checkout (``is_checkout``: the folder holding ``course_rl/``,
      ``project_root`` in tests): with mount namespaces the whole folder (the
      worker sees only ``course_rl/`` and virtual environments inside it, see
      ``keep_paths``; the folder itself becomes passable but not listable);
      with chmod its ``CHECKOUT_SECRETS`` (.git, solutions/, tests/,
      benchmarks/) only;
    * ``extra`` (the tests folder in use, ``--protect``) and the
      ``COURSE_RL_PROTECT`` entries (the Gradescope results folder and script).
    """
    from course_rl.impl import PROJECT_ROOT

    whole = _grader_paths()
    root = PROJECT_ROOT if project_root is None else Path(project_root)
    checkout = [Protected(root, tuple(root / name for name in CHECKOUT_SECRETS))] if is_checkout(root) else []
    return ([Protected(p, (p,)) for p in whole] + checkout
            + [Protected(p, (p,)) for p in [*(Path(p) for p in extra), *_environment_paths()]])


def protected_paths(extra=(), project_root: Path | None = None) -> list[Path]:
    """What each worker covers in its mount namespace (nothing changes on disk): ``protected``'s paths."""
    return _unique(entry.path for entry in protected(extra, project_root))


def chmod_protected_paths(extra=(), project_root: Path | None = None) -> list[Path]:
    """What the chmod fallback (no mount namespaces) closes: only what must be hidden (``protected``'s
    ``chmod`` paths); everything else keeps its permissions."""
    return _unique(path for entry in protected(extra, project_root) for path in entry.chmod)


def _grader_paths() -> list[Path]:
    import importlib.util

    paths: list[Path] = [HARNESS_DIR.parent]
    for name in ("solutions",):
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            paths.extend(Path(p) for p in spec.submodule_search_locations)
    return paths


def _environment_paths() -> list[Path]:
    return [Path(item) for item in os.environ.get("COURSE_RL_PROTECT", "").split(os.pathsep) if item]


def _unique(paths) -> list[Path]:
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
    being forked at that moment).  The /proc scan comes first: a uid with no
    process (a new worker's, or one whose worker was the only process) costs
    no fork of this, the grader's large, process.
    """
    if uid is None or not is_root():
        return
    for _ in range(20):
        if not processes_of_uid(uid):
            return
        pid = os.fork()
        if pid == 0:  # the helper: only system calls between fork and _exit
            try:
                os.setgroups([])
                os.setgid(uid)
                os.setuid(uid)
                os.kill(-1, signal.SIGKILL)
            except BaseException:  # in a forked child: any failure is the answer
                os._exit(1)
            os._exit(0)
        os.waitpid(pid, 0)


def processes_of_uid(uid: int) -> list[int]:
    """Live (non-zombie) processes whose real uid is ``uid`` (scans /proc)."""
    found: list[int] = []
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
