"""The worker: the child process that imports one student module and serves calls.

Run from a private runtime copy of this file and ``protocol.py``
(``Sandbox.runtime``, so it never reads the autograder package), with a
clean environment, its own session (process group), a scratch directory as
cwd, and under root an unprivileged uid of its own.  It starts one of two
ways (``worker_process.WorkerProcess._start``):

* forked by the grading session's fork server (``fork_server``: started once by
  ``fork_server.ForkServer`` as ``python -I <runtime>/worker.py --fork-server <control fd>
  <config json>`` with the grader's privileges, it imports numpy, gymnasium,
  course_rl and common standard modules once; ``_forked_worker`` then gives the child its
  own session, stdio, cwd and environment), so a worker costs milliseconds;
* directly, as ``python -I <runtime>/worker.py <socket fd> <config json>``
  (``main``), when the fork server is off (not Linux, ``fork_server=False``)
  or failed.

Either way it then becomes a worker the same way (``_become_worker``):

1. applies the resource limits (address space, CPU time, file size, number of
   processes, open files, no core dumps) before any student code runs and,
   when given a hide spec (under root, with mount namespaces), hides the
   grader's files in a private mount namespace (``hide_paths``; if it
   cannot, it exits before ready: fail closed);
2. imports the trusted preload (numpy & co.; already loaded when forked),
   then, under root, drops to its uid, re-arms the parent-death signal and
   checks that the uid can read the Python installation (``check_readable``;
   if not, it exits before ready);
3. says ``ready`` (with its monotonic clock: start-up is the grader's time);
   on ``load`` imports ``<scratch>/<module>.py`` and answers with the names
   of its functions (or why the import failed);
4. on each ``call`` rebuilds the arguments (a fresh read-only TabularMDP, an
   honest Generator from a bit-generator state, an env built and reset by the
   harness and wrapped in a recorder), calls the student's function with its
   prints captured (size-capped), and answers with the return value encoded as
   plain data, the final contents of the array arguments (in-place updates),
   the captured output and the env traces.  The parent times the call itself
   (from its request to this answer); the ``seconds`` sent are a courtesy it
   does not use.

On SIGUSR1 it writes its stack to its log (faulthandler), so a time-out can
say where the student's code was.

The worker is the student's process: anything here can be subverted by the
student's code.  That is fine, because the parent trusts nothing it says
beyond "this is the answer": it decodes strictly, checks everything itself
and enforces the time limits from outside.
"""

from __future__ import annotations

import faulthandler
import importlib.util
import json
import os
import resource
import signal
import socket
import sys
import time
import traceback
import types
from typing import Any

#: Output kept per call (characters); the rest is counted and dropped.
MAX_CAPTURED_CHARS = 64 * 1024


def _apply_limits(limits: dict) -> None:
    def limit(kind, value):
        if value is None:
            return
        hard = resource.getrlimit(kind)[1]
        value = int(value)
        if hard != resource.RLIM_INFINITY:
            value = min(value, hard)
        try:
            resource.setrlimit(kind, (value, value if kind != resource.RLIMIT_CPU else value + 1))
        except (ValueError, OSError):
            resource.setrlimit(kind, (value, hard))

    limit(resource.RLIMIT_CORE, 0)
    limit(resource.RLIMIT_AS, limits.get("address_space"))
    limit(resource.RLIMIT_CPU, limits.get("cpu_seconds"))
    limit(resource.RLIMIT_FSIZE, limits.get("file_size"))
    limit(resource.RLIMIT_NOFILE, limits.get("open_files"))
    limit(resource.RLIMIT_NPROC, limits.get("processes"))


def _die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process if the grader dies (Linux only)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except Exception:  # best effort
        pass


def _load_protocol():
    here = os.path.dirname(os.path.abspath(__file__))
    spec = importlib.util.spec_from_file_location("_course_rl_protocol", os.path.join(here, "protocol.py"))
    assert spec is not None and spec.loader is not None  # a .py path always has a source loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class CappedWriter:
    """A text stream keeping the start and the end of what was written, MAX_CAPTURED_CHARS in all.

    The first quarter is kept from the start, the rest is a rolling window on
    the end: the feedback quotes a print flood's LAST lines (where the code
    was when it failed), and ``getvalue`` marks the cut in the middle.
    """

    HEAD = MAX_CAPTURED_CHARS // 4
    TAIL = MAX_CAPTURED_CHARS - HEAD

    def __init__(self) -> None:
        self.head: list[str] = []
        self.head_kept = 0
        self.tail: list[str] = []
        self.tail_kept = 0
        self.dropped = 0

    def write(self, text) -> int:
        text = str(text)
        written = len(text)
        room = self.HEAD - self.head_kept
        if room > 0:
            self.head.append(text[:room])
            self.head_kept += min(room, len(text))
            text = text[room:]
        if text:
            self.tail.append(text)
            self.tail_kept += len(text)
            if self.tail_kept > 2 * self.TAIL:  # trim now and then, not on every write
                joined = "".join(self.tail)
                self.dropped += len(joined) - self.TAIL
                self.tail, self.tail_kept = [joined[-self.TAIL:]], self.TAIL
        return written

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    def getvalue(self) -> str:
        tail = "".join(self.tail)
        if len(tail) > self.TAIL:
            self.dropped += len(tail) - self.TAIL
            tail = tail[-self.TAIL:]
            self.tail, self.tail_kept = [tail], len(tail)
        if not self.dropped:
            return "".join(self.head) + tail
        cut = f"\n[... {self.dropped} characters of output cut here ...]\n"
        return "".join(self.head) + cut + tail


class Worker:
    def __init__(self, sock, protocol) -> None:
        self.sock = sock
        self.p = protocol
        self.module: types.ModuleType | None = None
        self.module_name: str | None = None
        self.path: str | None = None
        self._traces: list[list] = []
        self._last_value: Any = None  # the latest call's value, for a batch's stop rule
        # Bind what we need before student code can patch module attributes.
        self._send = protocol.send_message
        self._recv = protocol.recv_message
        self._perf = time.perf_counter

    # ------------------------------------------------------------ arguments
    def _decode_arg(self, tag, obj, depth):
        if tag == "mdp":
            return self._build_mdp(obj)
        if tag == "rng":
            import numpy as np

            bitgen_class = getattr(np.random, str(obj["bitgen"]))
            bitgen = bitgen_class()
            bitgen.state = self.p.decode_plain(obj["state"])
            return np.random.Generator(bitgen)
        if tag == "env":
            return self._build_env(obj)
        raise self.p.ProtocolError(f"unknown argument tag {tag!r}")

    def _build_mdp(self, obj):
        from course_rl.mdp import GridLayout, TabularMDP

        fields = self.p.decode_plain(obj["fields"], extra=self._decode_arg)
        grid = fields.pop("grid", None)
        if grid is not None:
            grid = GridLayout(
                grid["n_rows"], grid["n_cols"], tuple(tuple(c) for c in grid["cells"]),
                frozenset(tuple(w) for w in grid["walls"]),
                {(r, c): label for r, c, label in grid["labels"]} if grid["labels"] is not None else None,
            )
        P, R, gamma = fields.pop("P"), fields.pop("R"), fields.pop("gamma")
        terminal, initial = fields.pop("terminal"), fields.pop("initial")
        return TabularMDP(P, R, gamma, terminal, initial, grid=grid, **fields)

    def _encode_result(self, value):
        """A ``course_rl`` TabularMDP in a return value, as its model's tables (the parent rebuilds a fresh
        one); None for any other type (refused as before).  Names and layout do not travel: they are no answer."""
        kind = type(value)
        if kind.__name__ != "TabularMDP" or kind.__module__ != "course_rl.mdp":
            return None
        import numpy as np

        fields = {"P": np.array(value.P, dtype=float), "R": np.array(value.R, dtype=float),
                  "gamma": float(value.gamma), "terminal": np.array(value.terminal, dtype=bool),
                  "initial": np.array(value.initial, dtype=float),
                  "outcome_rewards": None if value.outcome_rewards is None
                  else np.array(value.outcome_rewards, dtype=float)}
        return {"__t__": "mdp", "fields": self.p.encode_plain(fields)}

    def _build_env(self, obj):
        import gymnasium as gym

        spec = self.p.decode_plain(obj["spec"], extra=self._decode_arg)
        target, seed, max_steps, kwargs = spec["target"], spec["seed"], spec["max_episode_steps"], spec["kwargs"]
        if isinstance(target, str):
            import course_rl.envs  # noqa: F401 - registers course_rl/... ids

            make_kwargs = dict(kwargs)
            if max_steps is not None:
                make_kwargs["max_episode_steps"] = max_steps
            env = gym.make(target, **make_kwargs)
        else:
            from course_rl.env import TabularEnv

            env = TabularEnv(target, **kwargs)
            if max_steps is not None:
                env = gym.wrappers.TimeLimit(env, max_episode_steps=max_steps)
        env.reset(seed=seed)
        trace = [[seed, 0]]
        self._traces.append(trace)
        return _recording_wrapper(gym)(env, trace)

    # ------------------------------------------------------------ operations
    def load(self, message) -> dict:
        self.module_name = str(message["module"])
        self.path = str(message["path"])
        folder = os.path.dirname(self.path)
        if folder not in sys.path:
            sys.path.append(folder)  # lets td.py import a helper from dp.py of the same submission
        spec = importlib.util.spec_from_file_location(self.module_name, self.path)
        assert spec is not None and spec.loader is not None  # a .py path always has a source loader
        module = importlib.util.module_from_spec(spec)
        sys.modules[self.module_name] = module
        capture = CappedWriter()
        old = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = capture
        try:
            spec.loader.exec_module(module)
        except SyntaxError as error:
            return {"op": "load_failed", "kind": "syntax",
                    "message": f"syntax error at line {error.lineno}: {error.msg}",
                    "line": (error.text or "").strip()[:200], "stdout": capture.getvalue()}
        except SystemExit as error:
            return {"op": "load_failed", "kind": "exit", "message": f"called sys.exit({error.code!r})",
                    "stdout": capture.getvalue()}
        except BaseException as error:  # report any import-time failure
            return {"op": "load_failed", "kind": "exception",
                    "message": f"{type(error).__name__}: {_short(error)}",
                    "where": self._student_frames(error), "stdout": capture.getvalue()}
        finally:
            sys.stdout, sys.stderr = old
        self.module = module
        functions = sorted(name for name, value in vars(module).items() if callable(value) and not name.startswith("_"))
        return {"op": "loaded", "functions": functions, "stdout": capture.getvalue()}

    def call(self, message) -> dict:
        call_id = message.get("id")
        name = str(message["name"])
        self._traces = []
        target = getattr(self.module, name, None) if self.module is not None else None
        if target is None or not callable(target):
            return {"op": "error", "id": call_id, "kind": "missing", "message": f"no function {name}"}
        try:
            args = self.p.decode_plain(message["args"], extra=self._decode_arg)
            kwargs = {str(k): self.p.decode_plain(v, extra=self._decode_arg) for k, v in message["kwargs"].items()}
        except Exception as error:  # a harness bug, reported as such
            return {"op": "error", "id": call_id, "kind": "harness", "message": f"{type(error).__name__}: {error}"}
        return self._run(call_id, target, name, args, kwargs)

    def batch(self, message) -> dict | None:
        """Many calls of one function, answered one message per call (``proxy.call_batch``).

        All the calls' arguments are rebuilt first, then the calls run in
        order, each answered as ``call``
        would answer it, plus its ``index``.  The batch stops after the first
        call that fails, and after the first call that changed one of its
        array arguments in place (the parent copies it back and makes the
        remaining calls one by one, so they see the change as they would),
        and after the first value its stop predicate holds for (``stop``, as
        named in ``protocol.STOP_PREDICATES``: the caller stops there).
        No EnvSpec arguments (the parent refuses them).
        """
        call_id = message.get("id")
        name = str(message["name"])
        self._traces = []
        target = getattr(self.module, name, None) if self.module is not None else None
        if target is None or not callable(target):
            return {"op": "error", "id": call_id, "index": 0, "kind": "missing", "message": f"no function {name}"}
        try:
            encoded_calls = message["calls"]
            stop = message.get("stop")
            self.p.check_stop(stop)
            if type(encoded_calls) is not list or not all(type(c) is list and len(c) == 2 for c in encoded_calls):
                raise self.p.ProtocolError("malformed batch")
            calls = [(self.p.decode_plain(args, extra=self._decode_arg),
                      {str(k): self.p.decode_plain(v, extra=self._decode_arg) for k, v in kwargs.items()})
                     for args, kwargs in encoded_calls]
        except Exception as error:  # a harness bug, reported as such
            return {"op": "error", "id": call_id, "index": 0, "kind": "harness",
                    "message": f"{type(error).__name__}: {error}"}
        for index, (args, kwargs) in enumerate(calls):
            self._traces = []
            reply = self._run(call_id, target, name, args, kwargs)
            reply["index"] = index
            changed = False
            if reply["op"] == "result":
                sent = encoded_calls[index]
                originals = {str(i): a for i, a in enumerate(sent[0])}
                originals.update(sent[1])
                # Only the arrays the call changed travel back (an unchanged one's copy-back is a no-op).
                reply["inplace"] = {key: final for key, final in reply["inplace"].items()
                                    if not isinstance(originals.get(key), dict)
                                    or originals[key].get("npy") != final.get("npy")}
                changed = bool(reply["inplace"])
            try:
                self._send(self.sock, reply)
            except self.p.ProtocolError as error:  # e.g. an answer above the size limit
                self._send(self.sock, {"op": "error", "id": call_id, "index": index, "kind": "bad_output",
                                       "message": str(error)})
                return None
            if reply["op"] == "error" or changed or self.p.stops_after(self._last_value, stop):
                return None
        return None

    def _run(self, call_id, target, name: str, args, kwargs) -> dict:
        """Call the student's function with its prints captured; the answer (value, arrays, output, time)."""
        capture = CappedWriter()
        old = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = capture
        start = self._perf()
        self._last_value = None
        try:
            value = target(*args, **kwargs)
            self._last_value = value
            error_reply: dict[str, Any] | None = None
        except NotImplementedError as error:
            error_reply = {"kind": "not_implemented", "where": self._raised_in(error, name), "message": _short(error)}
        except SystemExit as error:
            error_reply = {"kind": "exit", "message": f"called sys.exit({error.code!r})"}
        except BaseException as error:  # anything the student raised
            error_reply = {"kind": "exception", "message": f"{type(error).__name__}: {_short(error)}",
                           "where": self._student_frames(error)}
        finally:
            seconds = self._perf() - start
            sys.stdout, sys.stderr = old
        common = {"id": call_id, "stdout": capture.getvalue(), "stdout_dropped": capture.dropped,
                  "seconds": seconds, "env_traces": self._traces}
        if error_reply is not None:
            return {"op": "error", **common, **error_reply}
        try:
            encoded = self.p.encode_plain(value, extra=self._encode_result)
            inplace = {}
            for position, arg in enumerate(args):
                if type(arg).__name__ == "ndarray":
                    inplace[str(position)] = self.p.encode_array(arg)
            for key, arg in kwargs.items():
                if type(arg).__name__ == "ndarray":
                    inplace[key] = self.p.encode_array(arg)
        except Exception as error:  # e.g. an object that cannot travel
            return {"op": "error", **common, "kind": "bad_output", "message": str(error)}
        return {"op": "result", **common, "value": encoded, "inplace": inplace}

    # ------------------------------------------------------------ messages
    def _student_frames(self, error) -> list:
        frames: list[list] = []
        for frame in traceback.extract_tb(error.__traceback__):
            if self.path and os.path.abspath(frame.filename) == self.path:
                frames.append([frame.lineno, frame.name, (frame.line or "").strip()[:200]])
        return frames[-4:]

    def _raised_in(self, error, called: str) -> str:
        """The student's function that raised ``error``: a module function's name, a method's "Class.name"
        (found by its code object: co_qualname is Python 3.11+), else ``called``."""
        code: Any = None
        tb = error.__traceback__
        while tb is not None:  # the innermost frame in the student's file
            if self.path and os.path.abspath(tb.tb_frame.f_code.co_filename) == self.path:
                code = tb.tb_frame.f_code
            tb = tb.tb_next
        module = self.module
        if code is None or code.co_name == "<module>" or module is None:
            return called
        name = str(code.co_name)
        if getattr(getattr(module, name, None), "__code__", None) is code:
            return name
        for class_name, value in vars(module).items():
            if isinstance(value, type) and value.__module__ == module.__name__:
                for attribute, member in vars(value).items():
                    function = getattr(member, "__func__", member)  # (a staticmethod's or classmethod's)
                    if getattr(function, "__code__", None) is code:
                        return f"{class_name}.{attribute}"
        return name if callable(getattr(module, name, None)) else called  # (a decorated one)

    def serve(self) -> None:
        self._traces = []
        # Start-up is over (limits, preload, privilege drop) and no student code has run: the
        # parent times the import from this moment (CLOCK_MONOTONIC is system-wide).
        self._send(self.sock, {"op": "ready", "pid": os.getpid(), "t": time.monotonic()})
        while True:
            try:
                message = self._recv(self.sock)
            except EOFError:
                return
            op = message.get("op")
            reply: dict | None
            if op == "load":
                reply = self.load(message)
            elif op == "call":
                reply = self.call(message)
            elif op == "batch":
                reply = self.batch(message)  # (it sent its answers itself; None unless it failed first)
            elif op == "exit":
                return
            else:
                reply = {"op": "error", "kind": "harness", "message": f"unknown op {op!r}"}
            if reply is None:
                continue
            try:
                self._send(self.sock, reply)
            except self.p.ProtocolError as error:  # e.g. an answer above the size limit
                self._send(self.sock, {"op": "error", "id": message.get("id"), "kind": "bad_output",
                                       "message": str(error)})


def _short(error, limit: int = 500) -> str:
    text = str(error)
    return text if len(text) <= limit else text[:limit] + "..."


_WRAPPER_CLASS = None


def _recording_wrapper(gym):
    """A gymnasium.Wrapper recording, per episode, the seed given to reset and the step count."""
    global _WRAPPER_CLASS
    if _WRAPPER_CLASS is None:

        class RecordingEnv(gym.Wrapper):  # type: ignore[name-defined]  # gymnasium is passed in, imported on use
            def __init__(self, env, trace):
                super().__init__(env)
                self._course_rl_trace = trace

            def reset(self, *, seed=None, options=None):
                self._course_rl_trace.append([seed if type(seed) is int else (None if seed is None else repr(seed)), 0])
                return self.env.reset(seed=seed, options=options)

            def step(self, action):
                self._course_rl_trace[-1][1] += 1
                return self.env.step(action)

        _WRAPPER_CLASS = RecordingEnv
    return _WRAPPER_CLASS


# Linux mount(2)/unshare(2) flags (<sys/mount.h>, <sched.h>).
CLONE_NEWNS = 0x00020000
CLONE_NEWNET = 0x40000000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC = 1, 2, 4, 8
MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = 32, 4096, 16384, 1 << 18


def hide_paths(spec: dict) -> None:
    """Cover the grader's files in a private mount namespace (root, before any student code).

    ``spec``: ``paths`` (absolute, outermost first) to hide, ``keep`` (folders
    inside them the worker needs: course_rl, the interpreter, its own scratch
    root) and ``blank_file`` (an empty root-only file).  This process gets a
    mount namespace of its own whose mounts propagate nowhere; there each
    hidden folder is covered by an empty read-only tmpfs (mode 0000, or 0711
    when a kept folder inside must stay reachable: it is bind-mounted back at
    its place, passable but not listable), each hidden file by the blank
    file; a path that is gone (inside a folder covered before) or a symlink
    (its target is listed itself) is skipped.  The files themselves, and what
    every other process sees, are untouched.  Raises OSError if the kernel refuses (the caller then fails
    closed).  Also used by ``sandbox.mount_namespaces_work`` and ``sandbox.isolation_features`` to probe.

    Optional keys (``sandbox.isolation_features`` says which work here): ``network`` (also a network
    namespace of its own: no interface up, no connection even to 127.0.0.1), ``proc`` (/proc mounted
    again with hidepid=2: after the privilege drop no other user's process, so no grader command line,
    is visible), ``private_temp`` (folders such as /tmp given a fresh writable tmpfs of
    ``private_temp_size`` bytes, kept folders inside bound back: nothing another worker left there is
    seen, nothing left there outlives the worker).
    """
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.mount.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_ulong, ctypes.c_char_p]
    libc.unshare.argtypes = [ctypes.c_int]

    def check(result: int, what: str) -> None:
        if result != 0:
            errno = ctypes.get_errno()
            raise OSError(errno, f"{what}: {os.strerror(errno)}")

    # An empty network namespace (only a loopback that is down): no connection anywhere, 127.0.0.1 included.
    check(libc.unshare(CLONE_NEWNS | (CLONE_NEWNET if spec.get("network") else 0)), "unshare")
    check(libc.mount(b"none", b"/", None, MS_REC | MS_PRIVATE, None), "making the mount tree private")
    keeps = [os.path.realpath(k) for k in spec.get("keep", [])]
    blank = os.fsencode(spec.get("blank_file", ""))
    old_umask = os.umask(0o022)

    def bring_back(handles) -> None:
        for kept, handle in handles:
            os.makedirs(kept, mode=0o711, exist_ok=True)
            check(libc.mount(f"/proc/self/fd/{handle}".encode(), os.fsencode(kept), None, MS_BIND | MS_REC, None),
                  f"bringing back {kept}")

    try:
        if spec.get("proc"):  # a /proc of its own where, after the privilege drop, only its own uid's processes show
            check(libc.mount(b"proc", b"/proc", b"proc", MS_NOSUID | MS_NODEV | MS_NOEXEC, b"hidepid=2"),
                  "mounting /proc with hidepid=2")
        size = int(spec.get("private_temp_size", 64 * 2**20))
        for folder in spec.get("private_temp", []):  # fresh, writable, empty: nothing of anyone else's
            inside = [k for k in keeps if (k + "/").startswith(folder.rstrip("/") + "/") and os.path.isdir(k)]
            handles = [(k, os.open(k, os.O_PATH | os.O_DIRECTORY)) for k in inside]
            try:
                check(libc.mount(b"tmpfs", os.fsencode(folder), b"tmpfs", MS_NOSUID | MS_NODEV,
                                 f"size={size},mode=1777".encode()), f"a private {folder}")
                bring_back(handles)
            finally:
                for _, handle in handles:
                    os.close(handle)
        for target in spec.get("paths", []):
            if not os.path.lexists(target) or os.path.islink(target):
                continue  # gone already (inside a folder hidden before) or a link (its target is listed itself)
            encoded = os.fsencode(target)
            if not os.path.isdir(target):
                check(libc.mount(blank, encoded, None, MS_BIND, None), f"covering {target}")
                continue
            inside = [k for k in keeps if k.startswith(target.rstrip("/") + "/") and os.path.isdir(k)]
            handles = [(k, os.open(k, os.O_PATH | os.O_DIRECTORY)) for k in inside]  # before they disappear
            mode = b"0711" if handles else b"0000"
            try:
                check(libc.mount(b"tmpfs", encoded, b"tmpfs", MS_NOSUID | MS_NODEV | MS_NOEXEC,
                                 b"size=64k,mode=" + mode), f"covering {target}")
                bring_back(handles)
            finally:
                for _, handle in handles:
                    os.close(handle)
            check(libc.mount(None, encoded, None, MS_REMOUNT | MS_RDONLY | MS_NOSUID | MS_NODEV | MS_NOEXEC, None),
                  f"making the cover of {target} read-only")
    finally:
        os.umask(old_umask)


def check_readable(spec) -> str | None:
    """After the privilege drop: can this uid read the Python installation?  None if so, else why not.

    ``spec`` = ``sandbox.readable_check()``: folders that must be listable and
    passable, and standard-module files that must be readable.  Without this,
    a Python the unprivileged uid cannot read (pyenv's under /root, where mount
    namespaces are refused) would fail a student's ``import csv`` as if the
    student's code were wrong.
    """
    if not spec:
        return None
    for folder in spec.get("folders", []):
        try:
            os.stat(folder)
        except FileNotFoundError:  # (not EACCES: a folder the uid cannot reach is the problem itself)
            continue
        except OSError:
            pass
        if not os.access(folder, os.R_OK | os.X_OK):
            return (f"the sandboxed uid cannot read the grading Python's folder {folder}, so student code could "
                    "not import the standard library or installed packages; make the installation readable by "
                    "other users (or grade as a non-root user)")
    for name in spec.get("files", []):
        if not os.access(name, os.R_OK):
            return (f"the sandboxed uid cannot read {name} of the grading Python, so student code could not "
                    "import the standard library; make the installation readable by other users "
                    "(or grade as a non-root user)")
    return None


def _drop_privileges(uid: int) -> None:
    """Become ``uid`` for good (root only): no supplementary groups, real = effective = saved ids."""
    os.setgroups([])
    os.setgid(uid)
    os.setuid(uid)
    if os.getuid() != uid or os.geteuid() != uid or os.getegid() != uid:
        raise SystemExit("course-rl worker: privilege drop failed")
    try:
        os.setuid(0)
    except PermissionError:
        return
    raise SystemExit("course-rl worker: privilege drop did not stick")


def _become_worker(fd: int, config: dict) -> int:
    """Limits, hiding, trusted imports, privilege drop, then serve (the same for both ways to start)."""
    _apply_limits(config.get("limits", {}))
    if config.get("hide"):
        try:
            hide_paths(config["hide"])
        except OSError as error:  # fail closed: never run student code with the grader's files in view
            sys.stderr.write(f"course-rl worker: cannot hide the grader's files: {error}\n")
            sys.stderr.flush()
            os._exit(70)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the grader's to handle
    sock = socket.socket(fileno=fd)
    protocol = _load_protocol()
    # Trusted imports before the student's code (and before the privilege drop,
    # when the interpreter's own files are not readable by the unprivileged uid).
    # Forked from the fork server, these are already loaded: nothing to do.
    for name in config.get("preload", ["numpy"]):
        try:
            importlib.import_module(name)
        except Exception:  # an optional convenience
            pass
    if config.get("uid") is not None:
        parent = os.getppid()
        _drop_privileges(int(config["uid"]))
        # The kernel clears the parent-death signal when the uid changes: arm it again, or a worker
        # whose grader was killed (SIGTERM of check/grade) would spin on as an orphan.
        _die_with_parent()
        if os.getppid() != parent:  # the parent died before the signal was armed again
            os._exit(0)
        problem = check_readable(config.get("readable"))
        if problem:  # fail closed: a grader error naming the cause, never the student's import failure
            sys.stderr.write(f"course-rl worker: {problem}\n")
            sys.stderr.flush()
            os._exit(71)
    # On SIGUSR1 (the parent, at a time-out) dump the stack to the log: the time-out then says where the
    # student's code was.  Written from the signal handler itself, so it works in a pure-Python loop.
    assert sys.__stderr__ is not None  # the log the parent opened for this process
    faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=False)
    Worker(sock, protocol).serve()
    return 0


def fork_server(control_fd: int, config: dict) -> int:
    """The fork server of one grading session: pay the interpreter start-up and preload once.

    Started by ``fork_server.ForkServer`` (with the grader's privileges, root under
    root; clean environment; no student code ever runs in it).  On a
    SOCK_SEQPACKET control socket it takes ``{"op": "spawn", "config", "cwd",
    "env"}`` with two file descriptors (the new worker's socket and log file)
    and answers ``{"op": "spawned", "pid": n}``; the forked child becomes a
    worker exactly as ``main`` would make one (own session, stdio to the log,
    cwd, environment, limits, hiding, privilege drop).  ``{"op": "reap",
    "pid", "timeout"}`` waits for a worker the parent has killed and answers
    ``{"op": "reaped", "code": c}``, its exit code (negative: the signal, as
    subprocess gives it; None if it did not end in time).  Anything else is
    answered ``{"op": "error"}``.  It exits when the parent closes the socket.
    """
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in config.get("preload", ["numpy"]):
        try:
            importlib.import_module(name)
        except Exception:  # a preload is an optimisation: the worker imports what it lacks
            pass
    _load_protocol()
    control = socket.socket(fileno=control_fd)
    while True:
        try:
            data, fds, _flags, _address = socket.recv_fds(control, 1 << 20, 2)
        except OSError:
            return 0
        if not data:
            return 0
        try:
            request = json.loads(data)
            op = request.get("op")
        except ValueError:
            op = None
        if op == "spawn" and len(fds) == 2:
            pid = os.fork()
            if pid == 0:
                code = 70
                try:
                    control.close()
                    code = _forked_worker(fds, request)
                except BaseException:  # say why in the worker's log, then die
                    traceback.print_exc()
                finally:
                    try:
                        sys.stdout.flush()
                        sys.stderr.flush()
                    finally:
                        os._exit(code)
            for fd in fds:
                os.close(fd)
            reply = {"op": "spawned", "pid": pid}
        elif op == "reap":
            reply = {"op": "reaped", "code": _reap(int(request["pid"]), float(request.get("timeout", 5)))}
        else:
            for fd in fds:
                os.close(fd)
            reply = {"op": "error", "message": "unknown request"}
        try:
            control.send(json.dumps(reply).encode())
        except OSError:
            return 0


def _reap(pid: int, timeout: float):
    deadline = time.monotonic() + timeout
    while True:
        try:
            done, status = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            return None
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.002)


def _forked_worker(fds, request) -> int:
    """In the fork server's child: become the worker ``main`` would have started."""
    sock_fd, log_fd = fds
    os.setsid()  # its own session and process group, as start_new_session gives
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    os.dup2(log_fd, 1)
    os.dup2(log_fd, 2)
    os.close(log_fd)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update({str(k): str(v) for k, v in request["env"].items()})
    import tempfile

    tempfile.tempdir = None  # recomputed from the worker's TMPDIR
    os.umask(0o077)
    sys.argv = [sys.argv[0], str(sock_fd), "{}"]
    _die_with_parent()
    return _become_worker(sock_fd, request["config"])


def main(argv) -> int:
    if len(argv) > 1 and argv[1] == "--fork-server":
        return fork_server(int(argv[2]), json.loads(argv[3]) if len(argv) > 3 else {})
    fd = int(argv[1])
    config = json.loads(argv[2]) if len(argv) > 2 else {}
    _die_with_parent()
    return _become_worker(fd, config)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
