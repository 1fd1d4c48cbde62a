"""The parent side: worker processes, the pool that owns them, and the module proxies tests use.

``WorkerPool`` keeps at most one live worker per exercise module (reused
across that module's tests, replaced after a crash or a time-out), enforces
the time limits from outside (a deadline on every read; SIGKILL to the
worker's whole process group, and under root to its whole uid, on expiry) and
turns everything that can go wrong into a ``StudentFailure`` with a clear
message.  ``ModuleProxy`` is what the ``dp``/``mc``/... fixtures return:
``dp.policy_evaluation(mdp, policy)`` sends the call to the dp worker and
returns its answer as plain data.

Whose time is it?  Every limit charges the student only for the student's own
code, never for the grader's overhead:

* start-up (interpreter, rlimits, the trusted preload of numpy & co., the
  privilege drop) ends with the worker's ``ready`` message, which it sends
  before any student code has run.  It has its own generous limit
  (``startup_limit``, 60 s); missing it is a grader error, not the student's.
* the import of the student's module is timed from ``ready`` (the worker's
  own timestamp in that message, trusted because no student code has run
  yet), so a worker started early whose answer waits unread in the socket
  is never late;
* a call is timed by the parent alone, from the moment its request is
  sent to the moment the answer has arrived: nothing the worker says (no
  "started" message, no reported seconds) moves that clock, because code
  at the top level of the student's file can rewrite the worker's own call
  path.  Only what the parent measures itself is left out (encoding the
  arguments, checking the answer); the worker's rebuilding of the arguments
  (MDP copies, generators, ``gym.make`` with gymnasium preloaded) is
  milliseconds and counts as the call's;
* what a worker sends is the student's answer or the student's failure,
  never a grader error: only the parent declares one (``_harness_reply``);
* the per-test limit is a budget of student seconds (the sum of the test's
  calls), so the time the test itself spends in the parent (oracle code,
  pytest) is not counted; the submission's budget likewise sums the student
  seconds of all calls and of the imports the grading had to wait for.
"""

from __future__ import annotations

import ast
import contextlib
import json
import os
import re
import select
import signal
import socket
import stat
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autograder.harness import protocol, sandbox
from autograder.harness.envspec import encode_arguments
from autograder.harness.failures import (  # printable: escaping of what a worker says
    BadOutput,
    HarnessError,
    ImportFailed,
    WorkerStartFailed,
    MissingFunction,
    NotImplementedByStudent,
    StudentCrash,
    StudentException,
    StudentFailure,
    StudentTimeout,
    printable,
)
from course_rl import registry

MODULES = registry.MODULES  # the exercise modules, in teaching order
#: Largest student source file copied into a worker's scratch folder.
MAX_SOURCE_BYTES = 2 * 2**20
#: Seconds the import of the student's module may take, counted from the worker's ``ready``.
DEFAULT_IMPORT_LIMIT = 10.0
#: Seconds a worker may take to start (interpreter, preload, privilege drop): the grader's time.
DEFAULT_STARTUP_LIMIT = 60.0
#: Seconds the parent waits to hand a request to a worker that does not read it (then the call's own limit).
SEND_LIMIT = 30.0
#: Characters kept of any text field a worker sends (messages, code lines, function names): the rest is cut.
MAX_FIELD_CHARS = 600
#: Most frames of a traceback a worker may name (``_where``), and most function names it may list.
MAX_FRAMES = 3
MAX_FUNCTIONS = 10_000
#: CPU seconds a worker gets beyond the submission's budget (its preload and argument building).
CPU_ALLOWANCE = 30.0
DEFAULT_TEST_LIMIT = 10.0
DEFAULT_SUBMISSION_LIMIT = 300.0
#: What the fork server imports when a submission mentions matplotlib (see WorkerPool._extra_preload).
MATPLOTLIB_PRELOAD = ("matplotlib", "matplotlib.pyplot")
#: The signal on which a worker dumps its stack (faulthandler) so a time-out can say where the code was.
STACK_DUMP_SIGNAL = signal.SIGUSR1
#: Seconds the parent waits for that dump before killing the worker.
STACK_DUMP_WAIT = 0.5
#: A frame of faulthandler's dump: '  File "/path/td.py", line 42 in td0_evaluation'.
_DUMP_FRAME = re.compile(r'^\s*File "([^"\n]+)", line (\d+) in (\S+)', re.MULTILINE)
#: Characters of a failing call's own output quoted in its feedback.
QUOTED_OUTPUT_CHARS = 800
#: Most calls one ``call_batch`` may carry (its request is also bounded by protocol.MAX_MESSAGE_BYTES).
MAX_BATCH_CALLS = 10_000

_SIGNAL_MEANING: dict[int, str] = {
    signal.SIGSEGV: "a segmentation fault",
    signal.SIGBUS: "a bus error",
    signal.SIGABRT: "an abort (SIGABRT)",
    signal.SIGFPE: "a floating-point exception (SIGFPE)",
    signal.SIGILL: "an illegal instruction",
    signal.SIGKILL: "SIGKILL (possibly out of memory)",
    signal.SIGXCPU: "the CPU-time limit",
    signal.SIGXFSZ: "the file-size limit (too much output written)",
    signal.SIGTERM: "SIGTERM",
}


@dataclass
class CallRecord:
    """What one call returned and did (``proxy.last_call``)."""

    function: str
    value: Any = None
    stdout: str = ""
    seconds: float = 0.0
    env_traces: list = field(default_factory=list)
    failure: StudentFailure | None = None

    @property
    def env_trace(self) -> list:
        """(seed, steps) per episode of the first env argument: entry 0 is the harness's seeded reset."""
        return self.env_traces[0] if self.env_traces else []


def _read_source(path: Path) -> bytes | None:
    """A student's file as bytes, refusing symlinks, non-regular files and giants."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_SOURCE_BYTES:
            return None
        with os.fdopen(fd, "rb", closefd=False) as handle:
            return handle.read(MAX_SOURCE_BYTES + 1)
    finally:
        os.close(fd)


class _ForkedProcess:
    """What ``Worker`` uses of ``subprocess.Popen`` (pid, returncode, wait) for a worker forked by the zygote."""

    def __init__(self, zygote: Zygote, pid: int) -> None:
        self.zygote = zygote
        self.pid = pid
        self.returncode: int | None = None

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            limit = 5.0 if timeout is None else timeout
            code = self.zygote.reap(self.pid, limit)
            if code is None:
                raise subprocess.TimeoutExpired("course-rl worker", limit)
            self.returncode = code
        return self.returncode


class Zygote:
    """The session's fork server (``worker.zygote``): one interpreter start-up and preload for all workers.

    Starting a worker as a fresh ``python -I worker.py`` costs ~0.3 s of CPU
    (interpreter, numpy, gymnasium, course_rl), once per module of a submission;
    forking it from this process costs a few milliseconds.  The forked
    worker is set up exactly as a started one (session, stdio, cwd,
    environment, limits, hidden files, uid).  If the zygote fails, workers
    are started directly again (``WorkerPool.zygote`` returns None).
    """

    def __init__(self, box: sandbox.Sandbox, extra_preload: list[str] | tuple = ()) -> None:
        parent_sock, child_sock = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.sock = parent_sock
        log = sandbox.private_log(box.root / "zygote.log")  # closed in the finally below, once the child holds it
        config = {"preload": [*box.zygote_preload_modules(), *extra_preload]}
        command = [sys.executable, "-I", str(box.runtime / "worker.py"), "--zygote", str(child_sock.fileno()),
                   json.dumps(config)]
        try:
            self.process = subprocess.Popen(
                command, stdin=subprocess.DEVNULL, stdout=log, stderr=log, cwd=box.root,
                env=box.environment(box.root), pass_fds=(child_sock.fileno(),), start_new_session=True,
                umask=0o077,
            )
        finally:
            child_sock.close()
            log.close()

    def _ask(self, message: dict, timeout: float, fds=()) -> dict:
        data = json.dumps(message).encode()
        self.sock.settimeout(max(0.05, timeout))
        try:
            if fds:
                socket.send_fds(self.sock, [data], list(fds))
            else:
                self.sock.send(data)
            reply = self.sock.recv(1 << 16)
        except OSError as error:  # socket.timeout included
            raise HarnessError(f"the worker fork server did not answer ({type(error).__name__})") from None
        finally:
            self.sock.settimeout(None)
        try:
            answer = json.loads(reply) if reply else None
        except ValueError:
            answer = None
        if not isinstance(answer, dict):
            raise HarnessError("the worker fork server stopped")
        return answer

    def spawn(self, config: dict, cwd: Path, env: dict, sock_fd: int, log_fd: int, timeout: float) -> _ForkedProcess:
        answer = self._ask({"op": "spawn", "config": config, "cwd": str(cwd), "env": env}, timeout, (sock_fd, log_fd))
        if answer.get("op") != "spawned" or type(answer.get("pid")) is not int:
            raise HarnessError("the worker fork server could not fork")
        return _ForkedProcess(self, answer["pid"])

    def reap(self, pid: int, timeout: float) -> int | None:
        try:
            answer = self._ask({"op": "reap", "pid": pid, "timeout": timeout}, timeout + 5)
        except HarnessError:
            return None
        code = answer.get("code")
        return code if type(code) is int else None

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
        sandbox.kill_group(self.process.pid)
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL does not wait
            pass


class Worker:
    """One child process serving one student module."""

    def __init__(self, pool: WorkerPool, module: str) -> None:
        self.pool = pool
        self.module = module
        self.functions: set[str] | None = None
        self.ready_at: float | None = None
        self.alive = False
        self.calls = 0
        self._buffer = b""
        self._start()

    # ------------------------------------------------------------ process
    def _start(self) -> None:
        box = self.pool.sandbox
        self.uid = box.new_identity()
        self.scratch = box.new_scratch(self.module, self.uid)
        # The whole submission, so td.py may import a helper from dp.py or the student's own helper.py.
        for name, data in {**self.pool.helpers, **self.pool.sources}.items():
            target = self.scratch / f"{name}.py"
            target.write_bytes(data)
            if self.uid is not None:
                os.chown(target, self.uid, self.uid)
        self.path = str(self.scratch / f"{self.module}.py")
        parent_sock, child_sock = socket.socketpair()
        self.sock = parent_sock
        self.log_path = box.root / f"{self.scratch.name}.log"
        log = sandbox.private_log(self.log_path)  # closed in the finally below, once the child holds it
        config = {"limits": box.limits(cpu_seconds=self.pool.submission_limit + CPU_ALLOWANCE), "uid": self.uid,
                  "preload": box.preload_modules(), "hide": box.worker_hide_spec(),
                  "readable": sandbox.readable_check() if self.uid is not None else None}
        self.started = time.monotonic()  # the start-up limit covers waiting for the fork server too
        self.process: subprocess.Popen | _ForkedProcess | None = None
        try:
            zygote = self.pool.zygote()
            if zygote is not None:
                try:
                    self.process = zygote.spawn(config, self.scratch, box.environment(self.scratch),
                                                child_sock.fileno(), log.fileno(), self.pool.startup_limit)
                except HarnessError:
                    self.pool.zygote_failed()  # from now on workers start directly
            if self.process is None:
                command = [sys.executable, "-I", str(box.runtime / "worker.py"), str(child_sock.fileno()),
                           json.dumps(config)]
                self.process = subprocess.Popen(
                    command, stdin=subprocess.DEVNULL, stdout=log, stderr=log, cwd=self.scratch,
                    env=box.environment(self.scratch), pass_fds=(child_sock.fileno(),),
                    start_new_session=True, umask=0o077,
                )
        except OSError as error:
            raise HarnessError(f"cannot start a worker process: {error}") from None
        finally:
            child_sock.close()
            log.close()
        self.alive = True
        self._send({"op": "load", "module": self.module, "path": self.path})

    def kill(self) -> None:
        """SIGKILL the worker's process group (and uid) before reaping it: nothing survives."""
        process = getattr(self, "process", None)
        if process is None:
            return
        sandbox.kill_group(process.pid)
        sandbox.kill_uid(self.uid)
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL does not wait
            pass
        self.alive = False
        try:
            self.sock.close()
        except OSError:
            pass

    def where_stuck(self) -> str:
        """Where the student's code is now: '' or ' while running td.py line 42, in td0_evaluation'.

        The worker registered faulthandler on SIGUSR1 (its log is its stderr):
        the dump is written from the signal handler itself, so it comes even
        from a pure-Python endless loop.  The innermost frame in one of the
        submission's files is quoted; the student's code could fake or block
        it, which only changes this courtesy line, never a score.
        """
        process = getattr(self, "process", None)
        if process is None or process.returncode is not None:
            return ""
        try:
            start = os.path.getsize(self.log_path)
            os.kill(process.pid, STACK_DUMP_SIGNAL)
        except OSError:
            return ""
        deadline = time.monotonic() + STACK_DUMP_WAIT
        text = ""
        while time.monotonic() < deadline:
            time.sleep(0.02)
            try:
                with open(self.log_path, "rb") as handle:
                    handle.seek(start)
                    text = handle.read(64 * 1024).decode("utf-8", "replace")
            except OSError:
                return ""
            if "most recent call first" in text and text.rstrip().count("\n") >= 1 and text.endswith("\n"):
                break
        prefix = str(self.scratch) + os.sep
        for match in _DUMP_FRAME.finditer(text):
            path, line, function = match.groups()
            if path.startswith(prefix) and os.sep not in path[len(prefix):]:
                return f" while running {os.path.basename(path)} line {line}, in {function}"
        return ""

    def _log_tail(self) -> str:
        try:
            with open(self.log_path, "rb") as handle:
                handle.seek(max(0, os.path.getsize(self.log_path) - 400))
                return handle.read().decode("utf-8", "replace").strip()
        except OSError:
            return ""

    def _death_message(self) -> str:
        """Why the worker died, after kill() reaped it."""
        code = self.process.returncode if self.process is not None else None
        tail = self._log_tail()
        if code is None:
            return "the process stopped answering"
        if code < 0:
            meaning = _SIGNAL_MEANING.get(
                -code, signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}")
            text = f"the process was killed by {meaning}"
        else:
            text = f"the process exited with status {code} (os._exit or a crash)"
        if "Fatal Python error" in tail or "MemoryError" in tail:
            text += f"; its last words: {tail[-300:]}"
        return text

    # ------------------------------------------------------------ messages
    def _send(self, message: dict, deadline: float | None = None) -> None:
        self._send_frame(protocol.frame(message), deadline)

    def _send_frame(self, data: bytes, deadline: float | None = None) -> None:
        self.sock.settimeout(30 if deadline is None else max(0.05, deadline - time.monotonic()))
        try:
            self.sock.sendall(data)
        except OSError:
            pass  # a dead worker: the next read reports it
        finally:
            self.sock.settimeout(None)

    def _recv(self, deadline: float) -> dict:
        """One message, or TimeoutError at the deadline, EOFError if the worker died, ProtocolError."""
        needed = None
        while True:
            if needed is None and len(self._buffer) >= 4:
                needed = protocol.parse_length(self._buffer[:4])
            if needed is not None and len(self._buffer) >= 4 + needed:
                payload, self._buffer = self._buffer[4:4 + needed], self._buffer[4 + needed:]
                return protocol.parse_payload(payload)
            # Past the deadline, still look (without waiting) at what has already arrived:
            # a worker started early may have answered long before anyone asked.
            remaining = max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self.sock], [], [], remaining)
            if not ready:
                raise TimeoutError
            try:
                chunk = self.sock.recv(1 << 20)
            except OSError:  # e.g. ECONNRESET: the worker died with our message unread
                raise EOFError from None
            if not chunk:
                raise EOFError
            self._buffer += chunk

    # ------------------------------------------------------------ operations
    def _wait_ready(self) -> None:
        """Wait for ``ready``: the end of the worker's start-up, before any student code ran."""
        if self.ready_at is not None:
            return
        limit = self.pool.startup_limit
        label = f"{self.module}.py"
        try:
            reply = self._recv(self.started + limit)
        except TimeoutError:
            self.kill()
            raise WorkerStartFailed(
                f"the worker process for {label} did not start within {limit:g} s (its start-up runs none "
                "of the student's code: the grading machine is overloaded or broken)"
            ) from None
        except EOFError:
            self.kill()
            said = self._log_tail().splitlines()
            raise WorkerStartFailed(
                f"the worker process for {label} died while starting, before any of the student's code ran: "
                f"{self._death_message()}" + (f" ({said[-1][:300]})" if said else "")
            ) from None
        except protocol.ProtocolError as error:
            self.kill()
            raise WorkerStartFailed(f"the worker process for {label} sent garbage while starting ({error})") from None
        now = time.monotonic()
        if reply.get("op") != "ready":
            self.kill()
            raise WorkerStartFailed(f"the worker process for {label} did not say ready (it sent {reply.get('op')!r})")
        stamp = reply.get("t")
        # Its own clock (CLOCK_MONOTONIC is system-wide), clamped to what the parent saw.
        self.ready_at = min(now, max(self.started, stamp)) if type(stamp) is float else now

    def ensure_loaded(self) -> None:
        """Wait for the import of the student's module (once per worker).

        The import limit counts from the worker's ``ready`` (start-up is the
        grader's time); the submission's budget is charged only for the part
        of the import the grading actually waited for.
        """
        if self.functions is not None:
            return
        self._wait_ready()
        assert self.ready_at is not None  # set by _wait_ready
        waiting_since = time.monotonic()
        deadline = self.ready_at + self.pool.import_limit
        label = f"{self.module}.py"
        try:
            try:
                reply = self._recv(deadline)
            finally:
                self.pool.charge(time.monotonic() - max(self.ready_at, waiting_since), to_test=False)
        except TimeoutError:
            where = self.where_stuck()
            self.kill()
            raise ImportFailed(
                f"importing {label} did not finish within {self.pool.import_limit:g} s "
                "(code at the top level of the file runs on import: an endless loop there?)" + where
            ) from None
        except EOFError:
            self.kill()
            raise ImportFailed(f"importing {label} failed: {self._death_message()}") from None
        except protocol.ProtocolError as error:
            self.kill()
            raise ImportFailed(f"importing {label} failed: the worker sent garbage "
                               f"({printable(str(error))[:MAX_FIELD_CHARS]})") from None
        op = reply.get("op")
        if op == "loaded" and isinstance(reply.get("functions"), list):
            self.functions = {f for f in reply["functions"][:MAX_FUNCTIONS] if isinstance(f, str) and len(f) < 200}
            return
        self.kill()
        if op == "load_failed":
            kind = reply.get("kind")
            message = _field(reply.get("message", ""), MAX_FIELD_CHARS)
            if kind == "syntax":
                line = _field(reply.get("line") or "")
                raise ImportFailed(f"{label} has a {message}" + (f": {line}" if line else ""))
            where = _where(reply.get("where"), label)
            if "No module named" in message and self.pool.helper_warnings:  # say why a helper file is not there
                where += " (" + "; ".join(self.pool.helper_warnings) + ")"
            raise ImportFailed(f"importing {label} failed: {message}{where}")
        raise ImportFailed(f"importing {label} failed: unexpected answer from the worker")

    def call(self, name: str, args: tuple, kwargs: dict) -> CallRecord:
        """Run one call; its student seconds (from sending the request to the answer) are charged to the pool."""
        label = f"{self.module}.{name}"
        assert self.functions is not None  # WorkerPool.worker loaded the module
        if name not in self.functions:
            raise MissingFunction(f"{self.module}.py has no function {name}")
        encoded_args, encoded_kwargs = encode_arguments(args, kwargs)
        self.calls += 1
        call_id = self.calls
        data = protocol.frame({"op": "call", "id": call_id, "name": name, "args": encoded_args,
                               "kwargs": encoded_kwargs})
        sent = time.monotonic()  # the student's clock starts here (the parent's own encoding is not counted)
        self._send_frame(data, sent + SEND_LIMIT)
        reply, arrived = self._wait_answer(label, sent)
        record = CallRecord(function=label, seconds=arrived - sent)
        with self._untrusted_reply(label):
            self._fill_record(record, reply, call_id, args, kwargs)
        return record

    @contextlib.contextmanager
    def _untrusted_reply(self, label: str):
        """Reading a worker's reply: anything but a StudentFailure or the parent's own HarnessError it raises
        (a malformed field, a value of a wrong type: KeyError, TypeError, RecursionError...) is the student's
        BadOutput, and the worker is killed (its stream can no longer be trusted)."""
        try:
            yield
        except (StudentFailure, HarnessError):
            raise
        except Exception as error:  # noqa: BLE001 - whatever a hostile reply makes the parent's checks raise
            self.kill()
            detail = error if isinstance(error, protocol.ProtocolError) else f"{type(error).__name__}: {error}"
            raise BadOutput(f"{label} returned something the grader cannot read: "
                            f"{printable(str(detail))[:MAX_FIELD_CHARS]}") from None

    def call_batch(self, name: str, calls: list[tuple[tuple, dict]],
                   actions_below: int | None = None) -> list[CallRecord]:
        """Run ``calls`` of one function in order, one request, one answer per call (``call_batch``).

        Each record is what ``call`` would have returned for that call; the
        first failure raises as ``call`` would (the worker runs no later
        call).  A call that changed an array argument in place ends the
        batch after its copy-back: fewer records come back, and the caller
        (``WorkerPool.call_batch``) makes the remaining calls one by one, so
        they see the change as separate calls would.
        """
        label = f"{self.module}.{name}"
        assert self.functions is not None  # WorkerPool.worker loaded the module
        if name not in self.functions:
            raise MissingFunction(f"{self.module}.py has no function {name}")
        records: list[CallRecord] = []
        encoded = [list(encode_arguments(args, kwargs, batch=True)) for args, kwargs in calls]
        self.calls += 1
        call_id = self.calls
        try:
            data = protocol.frame({"op": "batch", "id": call_id, "name": name, "calls": encoded,
                                   "actions_below": actions_below})
        except protocol.ProtocolError as error:
            raise HarnessError(f"{label}: a batch of {len(calls)} calls is too large to send ({error}); "
                               "make smaller batches") from None
        since = time.monotonic()  # as for call: from sending the request, each answer charged as it arrives
        self._send_frame(data, since + SEND_LIMIT)
        try:
            for index, (args, kwargs) in enumerate(calls):
                reply, arrived = self._wait_answer(label, since)
                record = CallRecord(function=label, seconds=arrived - since)
                since = arrived
                with self._untrusted_reply(label):
                    if reply.get("index") != index:
                        raise protocol.ProtocolError("an answer out of order")
                    self._fill_record(record, reply, call_id, args, kwargs)
                records.append(record)
                self.pool.answers += 1
                if reply.get("inplace") or not is_action(record.value, actions_below):
                    break  # the worker stopped after this call
        except StudentFailure as failure:
            failure.batch_values = [r.value for r in records]
            raise
        return records

    def _wait_answer(self, label: str, since: float) -> tuple[dict, float]:
        """A call's answer while the student's code runs; (reply, when), the seconds since ``since`` charged."""
        seconds_left, limit_text = self.pool.budget()
        try:
            try:
                reply = self._recv(since + seconds_left)
            finally:
                arrived = time.monotonic()
                self.pool.charge(arrived - since)
        except TimeoutError:
            where = self.where_stuck()
            self.kill()
            raise StudentTimeout(f"{label} did not finish within {limit_text}; it was stopped{where}") from None
        except EOFError:
            self.kill()
            raise StudentCrash(f"{label} crashed: {self._death_message()} instead of returning") from None
        except protocol.ProtocolError as error:
            self.kill()
            raise BadOutput(f"{label}: the answer could not be read ({printable(str(error))[:MAX_FIELD_CHARS]})") \
                from None
        return reply, arrived

    def _harness_reply(self, label: str, reply: dict, args: tuple, kwargs: dict) -> None:
        """A worker says it could not rebuild the arguments (its "harness" reply): only the parent may call that
        a grader error, so it rebuilds the same arguments itself, as the worker does.  If that fails here too,
        the grader is at fault (HarnessError); if it works, the student's code broke its worker: StudentCrash."""
        from autograder.harness import worker as worker_code  # the worker's own decoding, run in the parent

        encoded_args, encoded_kwargs = encode_arguments(args, kwargs)
        rebuilder = worker_code.Worker(None, protocol)
        try:
            protocol.decode_plain(encoded_args, extra=rebuilder._decode_arg)
            for value in encoded_kwargs.values():
                protocol.decode_plain(value, extra=rebuilder._decode_arg)
        except Exception as error:  # noqa: BLE001 - the grader's own arguments do not rebuild: its fault
            raise HarnessError(f"{label}: the grader cannot rebuild its own arguments ({type(error).__name__}: "
                               f"{error})") from None
        self.kill()
        said = printable(str(reply.get("message", "")))[:200]
        raise StudentCrash(f"{label} failed in its worker process before returning (it reported: {said}); the "
                           "grader rebuilt the same arguments without a problem, so the student's code changed "
                           "the worker (code at the top level of the file runs inside it)")

    def _fill_record(self, record: CallRecord, reply: dict, call_id: int, args: tuple, kwargs: dict) -> None:
        label = record.function
        if reply.get("id") != call_id or reply.get("op") not in ("result", "error"):
            raise protocol.ProtocolError("an answer to another request")
        stdout = reply.get("stdout", "")
        # (record.seconds stays the parent's own measurement: the worker's "seconds" is not trusted.)
        record.stdout = _capped_output(stdout) if isinstance(stdout, str) else ""
        traces = protocol.decode_plain(reply.get("env_traces", []))
        if not isinstance(traces, list):
            raise protocol.ProtocolError("malformed env trace")
        record.env_traces = [[(entry[0], entry[1]) for entry in trace if isinstance(entry, list) and len(entry) == 2]
                             for trace in traces if isinstance(trace, list)]
        if reply["op"] == "error":
            if reply.get("kind") == "harness":
                self._harness_reply(label, reply, args, kwargs)
            raise_failure(reply, label, record.stdout, self.pool.sandbox)
        record.value = protocol.decode_plain(reply.get("value"))
        inplace = reply.get("inplace") or {}
        if not isinstance(inplace, dict):
            raise protocol.ProtocolError("malformed in-place arrays")
        targets = {str(i): a for i, a in enumerate(args)}
        targets.update({str(k): v for k, v in kwargs.items()})
        for key, encoded in inplace.items():
            original = targets.get(key)
            if not isinstance(original, np.ndarray) or not isinstance(encoded, dict):
                continue
            final = protocol.decode_array(encoded)
            if final.shape != original.shape:
                raise BadOutput(f"{label} changed the shape of an array argument "
                                f"from {original.shape} to {final.shape}")
            if original.flags.writeable:
                np.copyto(original, final, casting="unsafe")


def _field(value: Any, limit: int = 200) -> str:
    """A text field of a worker's reply: a string, cut to ``limit`` characters, control characters escaped."""
    text = value if isinstance(value, str) else str(value) if isinstance(value, (int, float)) else ""
    text = printable(text)
    return text if len(text) <= limit else text[:limit] + "..."


def _capped_output(stdout: str) -> str:
    """A call's captured output as the worker sent it, cut to what the worker's own cap keeps."""
    from autograder.harness.worker import MAX_CAPTURED_CHARS

    return stdout if len(stdout) <= MAX_CAPTURED_CHARS + 200 else stdout[-(MAX_CAPTURED_CHARS + 200):]


def _where(frames, label: str) -> str:
    if not isinstance(frames, list) or not frames:
        return ""
    lines = []
    for frame in frames[-MAX_FRAMES:]:
        if isinstance(frame, list) and len(frame) == 3:
            lineno, function, code = frame
            function = _field(function, 80)
            place = f"line {_field(lineno, 12)}" + (f", in {function}" if function != "<module>" else "")
            lines.append(f"\n  at {label.split('.')[0]}.py {place}: {_field(code)}")
    return "".join(lines)


def quote_output(stdout: str) -> str:
    """The end of a call's output for its feedback: its last whole lines, saying when it was cut."""
    text = stdout.strip()
    if not text:
        return ""
    if len(text) <= QUOTED_OUTPUT_CHARS:
        return f"\n  (it printed: {text})"
    tail = text[-QUOTED_OUTPUT_CHARS:]
    if "\n" in tail:
        tail = tail[tail.index("\n") + 1:]
    lines = tail.count("\n") + 1
    return f"\n  (its output was long; its last {lines} line(s):)\n{tail}"


def raise_failure(reply: dict, label: str, stdout: str, box: sandbox.Sandbox) -> None:
    kind = reply.get("kind")
    message = _field(reply.get("message", ""), 800)
    module = label.split(".")[0]
    quoted = ""
    if stdout.strip():
        quoted = quote_output(stdout)
    if kind == "not_implemented":
        where = _field(reply.get("where"), 80) or label.split(".", 1)[1]
        called = label.split(".", 1)[1]
        if where != called:
            raise NotImplementedByStudent(
                f"{label} is not implemented yet ({module}.{where}, which it calls, still raises NotImplementedError)"
            )
        raise NotImplementedByStudent(f"{label} is not implemented yet")
    if kind == "exit":
        raise StudentException(f"{label} {message} instead of returning its answer", stdout=stdout)
    if kind == "exception":
        hint = ""
        message = message.rstrip(": ")
        if message.startswith("MemoryError") and box.address_space:
            hint = f" (the memory limit is {box.address_space / 2**30:.1f} GiB)"
        elif message.startswith("BlockingIOError") and box.privilege_drop:
            hint = f" (too many processes: the limit is {box.processes})"
        raise StudentException(f"{label} raised {message}{hint}{_where(reply.get('where'), module + '.py')}{quoted}",
                               stdout=stdout)
    if kind == "missing":
        raise MissingFunction(f"{module}.py has no function {label.split('.', 1)[1]}")
    if kind == "bad_output":
        raise BadOutput(f"{label} returned something the grader cannot accept: {message}")
    # Any other kind (a worker whose code the student changed): the student's failure, never a grader error.
    raise StudentCrash(f"{label} failed in its worker process with an answer the grader does not know "
                       f"({_field(kind, 40)}: {message[:200]})")


def _mentions_at_import(data: bytes, name: bytes) -> bool:
    """Whether a module's source names ``name`` outside its top-level ``if __name__ == "__main__":`` blocks.

    Such a block does not run when the grader imports the module (the
    solutions' and the stubs' try-it and demo cells live there, plotting with
    matplotlib), so it must not make the fork server preload anything.  A file
    that does not parse is judged by all its bytes.
    """
    if name not in data:
        return False
    from autograder.submission import parse_untrusted  # (never takes the grader down on a hostile file)

    try:
        tree = parse_untrusted(data)
    except SyntaxError:
        return True
    lines = data.splitlines(keepends=True)
    for node in tree.body:
        test = node.test if isinstance(node, ast.If) else None
        if (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
                and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq)
                and len(test.comparators) == 1 and isinstance(test.comparators[0], ast.Constant)
                and test.comparators[0].value == "__main__"):
            for number in range(node.lineno - 1, node.end_lineno or node.lineno):
                lines[number] = b"\n"
    return name in b"".join(lines)


class WorkerPool:
    """The workers of one grading session and its clocks (per test and per submission)."""

    def __init__(self, impl_dir: str | os.PathLike | None, *, test_limit: float = DEFAULT_TEST_LIMIT,
                 submission_limit: float = DEFAULT_SUBMISSION_LIMIT, import_limit: float = DEFAULT_IMPORT_LIMIT,
                 startup_limit: float = DEFAULT_STARTUP_LIMIT, fork_server: bool = True,
                 sandbox_box: sandbox.Sandbox | None = None, missing_reasons: dict | None = None) -> None:
        self.impl_dir = Path(impl_dir) if impl_dir is not None else None
        self.test_limit = test_limit
        self.submission_limit = submission_limit
        self.import_limit = import_limit
        self.startup_limit = startup_limit
        self._zygote: Zygote | None = None
        self._zygote_usable = fork_server and sys.platform.startswith("linux")
        self.sandbox = sandbox_box or sandbox.Sandbox()
        self.missing_reasons = dict(missing_reasons or {})
        self.sources: dict[str, bytes] = {}
        if self.impl_dir is not None:
            for name in MODULES:
                data = _read_source(self.impl_dir / f"{name}.py")
                if data is not None:
                    self.sources[name] = data
        # The student's own .py files the modules import (autograder.submission: same rule and limits as grade).
        self.helpers: dict[str, bytes] = {}
        self.helper_warnings: list[str] = []
        if self.impl_dir is not None and self.sources:
            try:
                from autograder import submission
            except ImportError:  # pragma: no cover - the submission module ships with the autograder
                submission = None  # type: ignore[assignment]
            if submission is not None:
                self.helpers, self.helper_warnings = submission.helper_sources(self.impl_dir, self.sources)
        self.workers: dict[str, Worker] = {}
        self.import_failures: dict[str, Exception] = {}  # ImportFailed, or WorkerStartFailed
        self.order: list[str] = []  # modules in the order their tests run (prestart)
        self.current_test_limit = test_limit
        self.test_used = 0.0  # student seconds of the current test
        self.submission_used = 0.0  # student seconds of the whole submission
        self.answers = 0  # calls of the current test that returned a value (see plugin.classify)
        self.timeouts = 0
        self.crashes = 0

    # ------------------------------------------------------------ clocks
    def _extra_preload(self) -> list[str]:
        """Heavy packages the submission's files name, imported once by the fork server (grader time).

        matplotlib's first import in a fresh HOME builds its font cache (~1 s,
        several under load), which would otherwise be charged to the student's
        import limit in every worker.
        """
        if any(_mentions_at_import(data, b"matplotlib") for data in [*self.sources.values(), *self.helpers.values()]):
            return list(MATPLOTLIB_PRELOAD)
        return []

    def start_test(self, limit: float | None = None) -> None:
        """A new test: a fresh per-test budget of student seconds."""
        self.current_test_limit = self.test_limit if limit is None else float(limit)
        self.test_used = 0.0
        self.answers = 0

    def charge(self, seconds: float, *, to_test: bool = True) -> None:
        """Count ``seconds`` of student time against the test's (unless ``to_test`` is false) and the
        submission's budgets.  An import is not the test's: it has its own limit, and would otherwise
        eat the budget of whichever test happens to use the module first."""
        seconds = max(0.0, float(seconds))
        if to_test:
            self.test_used += seconds
        self.submission_used += seconds

    def budget(self) -> tuple[float, str]:
        """(student seconds left, the limit that binds, as the feedback names it)."""
        test_left = self.current_test_limit - self.test_used
        submission_left = self.submission_limit - self.submission_used
        if submission_left <= test_left:
            return max(0.0, submission_left), f"the submission's total time budget of {self.submission_limit:g} s"
        return max(0.0, test_left), f"this test's time limit of {self.current_test_limit:g} s"

    # ------------------------------------------------------------ workers
    def zygote(self) -> Zygote | None:
        """The session's fork server (started on first use), or None when it is off or failed."""
        if not self._zygote_usable:
            return None
        if self._zygote is None:
            try:
                self._zygote = Zygote(self.sandbox, extra_preload=self._extra_preload())
            except OSError:
                self._zygote_usable = False
                return None
        return self._zygote

    def zygote_failed(self) -> None:
        self._zygote_usable = False
        if self._zygote is not None:
            self._zygote.close()

    def prestart(self, modules: Iterable[str]) -> None:
        """Record the order in which modules' tests run and start the first module's worker now.

        Workers start lazily after that: when a module's worker is first
        used, the next module's worker is started, so at most two start-ups
        (interpreter + preload) run at once and a module whose tests never
        run (or that the submission lacks) costs nothing.
        """
        self.order = [m for m in modules if m in MODULES]
        for module in self.order:
            if self._start_early(module):
                break

    def _start_early(self, module: str) -> bool:
        if module in self.sources and module not in self.workers and module not in self.import_failures:
            self.workers[module] = Worker(self, module)
            return True
        return False

    def _start_next_after(self, module: str) -> None:
        if module in self.order:
            for later in self.order[self.order.index(module) + 1:]:
                if later in self.workers or later in self.import_failures or later not in self.sources:
                    continue
                self._start_early(later)
                return

    def worker(self, module: str) -> Worker:
        if module not in MODULES:
            raise HarnessError(f"unknown exercise module {module!r}")
        if module not in self.sources:
            reason = self.missing_reasons.get(module)
            where = f" in {self.impl_dir}" if self.impl_dir is not None else ""
            raise MissingFunction(reason or f"the submission has no {module}.py{where}: its tests score 0")
        if module in self.import_failures:
            raise self.import_failures[module]
        worker = self.workers.get(module)
        first_use = worker is None
        if worker is None or not worker.alive:
            worker = self.workers[module] = Worker(self, module)
        if first_use or worker.functions is None:
            self._start_next_after(module)  # its start-up overlaps this module's tests
        try:
            worker.ensure_loaded()
        except (ImportFailed, WorkerStartFailed) as failure:
            self.import_failures[module] = failure  # the same file fails the same way: do not retry per test
            raise
        return worker

    def _worker_with_time_left(self, module: str, name: str) -> Worker:
        """The module's worker, or StudentTimeout when the submission's or the test's budget is used up."""
        if self.submission_used >= self.submission_limit:
            raise StudentTimeout(
                f"{module}.{name} was not run: the submission used up its total time budget of "
                f"{self.submission_limit:g} s"
            )
        worker = self.worker(module)
        seconds_left, limit_text = self.budget()
        if seconds_left <= 0:
            self.timeouts += 1
            raise StudentTimeout(f"{module}.{name} was not run: earlier calls used up {limit_text}")
        return worker

    @contextlib.contextmanager
    def _counting_failures(self):
        """Count a time-out or crash of the calls inside (plugin.classify reads the counts), and re-raise it."""
        try:
            yield
        except StudentTimeout:
            self.timeouts += 1
            raise
        except StudentCrash:
            self.crashes += 1
            raise

    def call(self, module: str, name: str, args: tuple, kwargs: dict) -> CallRecord:
        worker = self._worker_with_time_left(module, name)
        with self._counting_failures():
            record = worker.call(name, args, kwargs)
        self.answers += 1
        return record

    def call_batch(self, module: str, name: str, calls: list[tuple[tuple, dict]],
                   actions_below: int | None = None) -> list[CallRecord]:
        """``call`` for many calls of one function at once (see ``call_batch`` at the end of this file)."""
        if not calls:
            return []
        worker = self._worker_with_time_left(module, name)
        with self._counting_failures():
            records = worker.call_batch(name, calls, actions_below)  # (it counts self.answers, call by call)
        # Stopped early by an in-place change of an array argument: the rest one by one, from the updated
        # arrays (re-sending them as one batch after each change would cost n^2 encodings for a function
        # that changes its argument on every call).
        try:
            for args, kwargs in calls[len(records):]:
                if records and not is_action(records[-1].value, actions_below):
                    break  # stopped by the check, not by an in-place change
                records.append(self.call(module, name, args, kwargs))
        except StudentFailure as failure:
            failure.batch_values = [r.value for r in records]
            raise
        return records

    def close(self) -> None:
        for worker in self.workers.values():
            worker.kill()  # (reaped through the zygote: before it goes)
        self.workers.clear()
        if self._zygote is not None:
            self._zygote.close()
            self._zygote = None

    def cleanup(self) -> None:
        self.close()
        self.sandbox.cleanup()


class ModuleProxy:
    """The student's module as tests see it: ``dp.policy_evaluation(mdp, policy)`` runs in the dp worker.

    ``last_call`` is the ``CallRecord`` of the latest call (value, stdout,
    seconds, env_trace), None after a call that failed.  Failures raise
    ``StudentFailure`` subclasses.
    """

    # Set through object.__setattr__ (the proxy refuses assignments); declared for readers and mypy.
    _pool: WorkerPool
    _module: str
    last_call: CallRecord | None

    def __init__(self, pool: WorkerPool, module: str) -> None:
        object.__setattr__(self, "_pool", pool)
        object.__setattr__(self, "_module", module)
        object.__setattr__(self, "last_call", None)

    def __getattr__(self, name: str) -> Callable[..., Any]:
        if name.startswith("__"):
            raise AttributeError(name)
        pool, module = self._pool, self._module

        def call(*args, **kwargs):
            record = None
            try:
                record = pool.call(module, name, args, kwargs)
                return record.value
            finally:
                object.__setattr__(self, "last_call", record)

        call.__name__ = name
        call.__qualname__ = f"{module}.{name}"
        return call

    def has_function(self, name: str) -> bool:
        """Whether the student's module defines ``name`` (imports the module if needed)."""
        try:
            functions = self._pool.worker(self._module).functions  # loaded by worker()
            return functions is not None and name in functions
        except StudentFailure:
            return False

    def __setattr__(self, name, value):
        raise AttributeError("the student's module cannot be modified from a test")

    def __repr__(self) -> str:
        return f"<student module {self._module} (runs in a worker process)>"


def is_action(value: Any, actions_below: int | None) -> bool:
    """Whether ``value`` is an action index in 0..actions_below-1 (always true without a bound).

    The check of ``call_batch(..., actions_below=n)``; the worker makes the same one (protocol.py's copy).
    """
    return protocol.is_action(value, actions_below)


def call_batch(proxy: ModuleProxy, name: str, calls: Iterable[tuple[tuple, dict]], *,
               actions_below: int | None = None) -> list:
    """The values of ``getattr(proxy, name)(*args, **kwargs)`` for each ``(args, kwargs)`` of ``calls``, in order.

    Exactly what the same calls made one by one would return, but in one
    request to the worker, which rebuilds every call's arguments (a Generator
    travels as its own state per call) and runs the calls in order in the
    same process: thousands of tiny calls (epsilon_greedy on 500 fresh rngs)
    cost one round trip instead of one each.  A plain function, not a method
    of the proxy, so it can never hide a student's function of that name.

    The same rules as single calls: the student seconds of all the calls count
    against the test's and the submission's limits (a batch running past the
    limit is stopped there: ``StudentTimeout`` naming where it was); the first
    call that fails raises the ``StudentFailure`` it would raise alone (no
    later call runs; the values of the calls before it are the failure's
    ``batch_values``, for a caller that checks them in order); an array
    argument changed in place is copied back, and the later calls see the
    change.  ``proxy.last_call`` is then the record of
    the last call, its ``stdout`` the prints of the whole batch (capped like a
    single call's); None after a failure.  ``EnvSpec`` arguments are refused
    (``HarnessError``), as are more than ``MAX_BATCH_CALLS`` calls.

    ``actions_below=n``: the caller checks each value for an action index in
    0..n-1 and stops at the first that is not; the batch stops right after
    it too (its value is the last one returned), so no call runs that
    one-by-one calls checked in order would not have made.  Any
    other proxy-like object (the budget benchmark's in-process one) is simply
    called once per call.
    """
    calls = list(calls)
    if not isinstance(proxy, ModuleProxy):  # e.g. the budget benchmark's in-process proxy: one call at a time
        values: list = []
        function = getattr(proxy, name)
        try:
            for args, kwargs in calls:
                if values and not is_action(values[-1], actions_below):
                    break
                values.append(function(*args, **kwargs))
        except StudentFailure as failure:
            failure.batch_values = values
            raise
        return values
    label = f"{proxy._module}.{name}"
    if len(calls) > MAX_BATCH_CALLS:
        raise HarnessError(f"call_batch({label}): {len(calls)} calls; at most {MAX_BATCH_CALLS} per batch")
    for item in calls:
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], tuple)
                and isinstance(item[1], dict)):
            raise HarnessError(f"call_batch({label}): each call must be an (args tuple, kwargs dict) pair; "
                               f"got {type(item).__name__}")
    object.__setattr__(proxy, "last_call", None)
    if actions_below is not None and type(actions_below) is not int:
        raise HarnessError(f"call_batch({label}): actions_below must be an int; got {actions_below!r}")
    records = proxy._pool.call_batch(proxy._module, name, calls, actions_below)
    if records:
        from autograder.harness.worker import CappedWriter  # the worker's own cap, for the joined output

        joined = CappedWriter()
        for record in records:
            joined.write(record.stdout)
        last = records[-1]
        object.__setattr__(proxy, "last_call", CallRecord(function=last.function, value=last.value,
                                                          stdout=joined.getvalue(), seconds=last.seconds,
                                                          env_traces=last.env_traces))
    return [record.value for record in records]
