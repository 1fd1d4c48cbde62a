"""The grading engine: protocol, workers, in-place copy-back, env recorder, time-outs, results, CLIs."""

from __future__ import annotations

import base64
import io
import json
import os
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from autograder.harness import (
    BadOutput,
    EnvSpec,
    HarnessError,
    ImportFailed,
    MissingFunction,
    ModuleProxy,
    NotImplementedByStudent,
    StudentCrash,
    StudentException,
    StopPredicate,
    StudentTimeout,
    WorkerPool,
    call_batch,
    protocol,
    results,
    sandbox,
)
from autograder.harness.envspec import encode_arguments
from course_rl import TabularMDP

HERE = Path(__file__).resolve().parent
TOY_TESTS = HERE / "hostile" / "grader_tests"


def _mdp():
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = 1.0
    P[1, 0, 2] = 1.0
    P[1, 1, 0] = 1.0
    P[2, :, 2] = 1.0
    return TabularMDP(P, [[1.0, 2.0], [3.0, -1.0], [0.0, 0.0]], 0.9, terminal=[False, False, True], name="toy")


@pytest.fixture
def make_pool(tmp_path):
    pools = []

    def make(source: str, module: str = "dp", **kwargs) -> tuple[WorkerPool, ModuleProxy]:
        folder = tmp_path / f"impl{len(pools)}"
        folder.mkdir()
        (folder / f"{module}.py").write_text(textwrap.dedent(source))
        pool = WorkerPool(folder, **kwargs)
        pools.append(pool)
        pool.start_test(kwargs.get("test_limit", 10.0))
        return pool, ModuleProxy(pool, module)

    yield make
    for pool in pools:
        pool.cleanup()


# --------------------------------------------------------------------------- protocol
ROUND_TRIP = [
    None, True, False, 0, -7, 2**70, 1.5, float("inf"), "text ü", [1, [2.5, None]], (1, "a", (2,)),
    {"a": 1, 2: [3], None: (4,)}, np.arange(6, dtype=np.int32).reshape(2, 3), np.array([True, False]),
    np.array([1 + 2j]), np.zeros((0, 3)), np.float32(1.25), np.int64(-3), np.bool_(True), np.uint8(200),
    np.array(2.5), np.asfortranarray(np.arange(6.0).reshape(2, 3)), np.arange(10.0)[::3], np.zeros(2, dtype=">i4"),
]


@pytest.mark.parametrize("array", [a for a in ROUND_TRIP if isinstance(a, np.ndarray)], ids=lambda a: str(a.shape))
def test_arrays_travel_as_plain_npy(array):
    """The hand-written .npy codec reads what numpy.save writes, and numpy.load reads what it writes."""
    encoded = protocol.encode_array(array)
    back = np.load(io.BytesIO(base64.b64decode(encoded["npy"])), allow_pickle=False)
    assert back.dtype == array.dtype and back.shape == array.shape and np.array_equal(back, array)
    ours = protocol.decode_array({"__t__": "nd", "npy": _npy(array)})
    assert ours.dtype == array.dtype and ours.shape == array.shape and np.array_equal(ours, array)
    assert ours.flags.writeable


@pytest.mark.parametrize("value", ROUND_TRIP, ids=lambda v: type(v).__name__)
def test_protocol_round_trip(value):
    message = protocol.parse_payload(protocol.frame({"v": protocol.encode_plain(value)})[4:])
    back = protocol.decode_plain(message["v"])
    assert type(back) is type(value)
    if isinstance(value, np.ndarray):
        assert back.dtype == value.dtype and back.shape == value.shape and np.array_equal(back, value)
    elif isinstance(value, np.generic):
        assert back.dtype == value.dtype and back == value
    else:
        assert back == value


def test_protocol_nan_survives():
    back = protocol.decode_plain(protocol.parse_payload(protocol.frame({"v": protocol.encode_plain(
        [float("nan"), np.array([np.nan])])})[4:])["v"])
    assert np.isnan(back[0]) and np.isnan(back[1][0])


class _SneakyFloat(float):
    def __eq__(self, other):
        return True

    __hash__ = float.__hash__


class _SneakyArray(np.ndarray):
    pass


@pytest.mark.parametrize("value", [_SneakyFloat(1.0), np.zeros(2).view(_SneakyArray), object(), {1.5: 2},
                                   np.array([object()]), np.array(["a", "b"]), b"bytes", {1, 2}])
def test_protocol_refuses_other_types(value):
    with pytest.raises(protocol.ProtocolError):
        protocol.encode_plain(value)


def _npy(array, allow_pickle=False) -> str:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return base64.b64encode(buffer.getvalue()).decode()


@pytest.mark.parametrize("obj", [
    {"plain": "dict"},  # untagged dicts never come from the encoder
    {"__t__": "mdp", "fields": {}},  # argument-only tags are refused from the child
    {"__t__": "nd", "npy": _npy(np.array([object()]), allow_pickle=True)},  # a pickle inside .npy
    {"__t__": "nd", "npy": "not base64!"},
    {"__t__": "nd", "npy": _npy(np.array(["s"]))},
    {"__t__": "np", "dtype": "O", "v": 1},
    {"__t__": "np", "dtype": "float64", "v": "1.0"},
    {"__t__": "tuple", "items": "abc"},
    {"__t__": "dict", "items": [[[1], 2]]},
])
def test_protocol_decoder_is_strict(obj):
    with pytest.raises(protocol.ProtocolError):
        protocol.decode_plain(obj)


def test_protocol_limits():
    deep = 0
    for _ in range(protocol.MAX_DEPTH + 5):
        deep = [deep]
    with pytest.raises(protocol.ProtocolError):
        protocol.decode_plain(deep)
    with pytest.raises(protocol.ProtocolError):
        protocol.parse_length((protocol.MAX_MESSAGE_BYTES + 1).to_bytes(4, "big"))
    with pytest.raises(protocol.ProtocolError):
        protocol.parse_payload(b"[1, 2]")  # not an object
    with pytest.raises(protocol.ProtocolError):
        protocol.parse_payload(b"\xff\xfe")


def test_arguments_encode_mdp_rng_env_without_advancing_the_rng():
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    args, kwargs = encode_arguments((_mdp(), rng), {"env": EnvSpec("FrozenLake-v1", 3)})
    assert args[0]["__t__"] == "mdp" and args[1]["__t__"] == "rng" and kwargs["env"]["__t__"] == "env"
    assert rng.bit_generator.state == before
    json.dumps([args, kwargs])  # plain JSON


# --------------------------------------------------------------------------- workers
STUDENT = """
import numpy as np

def model(mdp):
    return mdp.P, mdp.R, mdp.gamma, mdp.terminal, mdp.initial, mdp.name, mdp.P.flags.writeable

def draws(rng, n):
    return rng.random(n), type(rng).__name__

def bump(V, s, W=None):
    V[s] += 1.0
    if W is not None:
        W[:] = 7
    return None

def reshape(V):
    V.shape = (V.size, 1)

def run(env, n, seeded_last=False, action=2):
    steps = 0
    for i in range(n):
        env.reset(seed=42) if (seeded_last and i == n - 1) else env.reset()
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(action)
            steps += 1
            done = terminated or truncated
    return steps

def talk():
    print("hello")
    return 1

def helper():
    raise NotImplementedError("write helper")

def uses_helper():
    return helper()

class Buffer:
    def add(self, item):
        raise NotImplementedError("write Buffer.add")

    @staticmethod
    def make():
        raise NotImplementedError("write Buffer.make")

def buffer_session(items):
    buffer = Buffer()
    for item in items:
        buffer.add(item)
    return len(items)

def made():
    return Buffer.make()

def fails():
    return 1 / 0

def slow(seconds):
    import time
    time.sleep(seconds)
    return seconds
"""


def test_mdp_and_rng_arrive_as_honest_copies(make_pool):
    pool, dp = make_pool(STUDENT)
    mdp = _mdp()
    P, R, gamma, terminal, initial, name, writeable = dp.model(mdp)
    assert np.array_equal(P, mdp.P) and np.array_equal(R, mdp.R) and gamma == 0.9 and name == "toy"
    assert np.array_equal(terminal, mdp.terminal) and np.array_equal(initial, mdp.initial) and writeable is False
    rng = np.random.default_rng(123)
    values, kind = dp.draws(rng, 4)
    assert kind == "Generator" and np.array_equal(values, np.random.default_rng(123).random(4))
    assert rng.random() == np.random.default_rng(123).random()  # not advanced in the parent


def test_a_tabular_mdp_returned_comes_back_rebuilt_from_its_tables(make_pool):
    """A function may return a course_rl TabularMDP (an estimated or a shaped model): its tables travel and the
    parent builds a fresh one with the constructor's checks; a model changed past them is the student's BadOutput."""
    pool, dp = make_pool(STUDENT + """
from course_rl import TabularMDP

def scaled(mdp, c):
    return TabularMDP(mdp.P, c * mdp.R, mdp.gamma, mdp.terminal, mdp.initial, name="mine"), len(mdp.P)

def broken(mdp):
    object.__setattr__(mdp, "P", np.zeros_like(mdp.P))  # past the constructor's checks
    return mdp
""")
    mdp = _mdp()
    model, n = dp.scaled(mdp, 2.0)
    assert isinstance(model, TabularMDP) and n == 3 and model.gamma == 0.9
    assert np.array_equal(model.P, mdp.P) and np.array_equal(model.R, 2 * mdp.R) and not model.P.flags.writeable
    assert np.array_equal(model.terminal, mdp.terminal) and np.array_equal(model.initial, mdp.initial)
    with pytest.raises(BadOutput, match=r"dp.broken returned something the grader cannot read: not a valid "
                                        r"TabularMDP \(P\[0, 0, :\] sums to 0.0, not 1"):
        dp.broken(mdp)


def test_in_place_updates_come_back(make_pool):
    pool, dp = make_pool(STUDENT)
    V, W = np.zeros(3), np.zeros(2, dtype=np.int64)
    assert dp.bump(V, 1, W=W) is None
    assert V.tolist() == [0.0, 1.0, 0.0] and W.tolist() == [7, 7]
    frozen = np.zeros(3)
    frozen.setflags(write=False)
    dp.bump(frozen, 0)  # a read-only argument is simply not written back
    assert frozen.tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(BadOutput, match=r"changed the shape of an array argument from \(3,\) to \(3, 1\)"):
        dp.reshape(np.zeros(3))


def test_env_recorder_traces_resets_and_steps(make_pool):
    pool, dp = make_pool(STUDENT)
    spec = EnvSpec("FrozenLake-v1", seed=9, max_episode_steps=6, kwargs={"is_slippery": False})
    steps = dp.run(spec, 3)
    trace = dp.last_call.env_trace
    assert trace[0] == (9, 0) and [s for s, _ in trace[1:]] == [None, None, None]
    assert sum(n for _, n in trace) == steps == 18  # right along FrozenLake's safe top row: never ends, truncated at 6
    steps = dp.run(EnvSpec(_mdp(), seed=1), 2, seeded_last=True, action=0)  # 0 -> 1 -> 2 (terminal)
    trace = dp.last_call.env_trace
    assert [s for s, _ in trace] == [1, None, 42] and trace[0][1] == 0
    assert sum(n for _, n in trace) == steps and all(n in (1, 2) for _, n in trace[1:])


def test_output_is_captured_per_call(make_pool):
    pool, dp = make_pool(STUDENT)
    assert dp.talk() == 1 and dp.last_call.stdout == "hello\n" and dp.last_call.seconds >= 0


def test_failures_have_clear_messages(make_pool):
    pool, dp = make_pool(STUDENT)
    with pytest.raises(NotImplementedByStudent, match=r"^dp.helper is not implemented yet$"):
        dp.helper()
    with pytest.raises(NotImplementedByStudent, match=r"^dp.helper is not implemented yet \(it still raises "
                                                      r"NotImplementedError; dp.uses_helper calls it\)$"):
        dp.uses_helper()
    # A method of a student's class (a given driver calls it): named as Class.method, on every Python
    with pytest.raises(NotImplementedByStudent, match=r"^dp.Buffer.add is not implemented yet \(it still raises "
                                                      r"NotImplementedError; dp.buffer_session calls it\)$"):
        dp.buffer_session([1, 2])
    with pytest.raises(NotImplementedByStudent, match=r"^dp.Buffer.make is not implemented yet"):
        dp.made()
    with pytest.raises(StudentException, match=r"dp.fails raised ZeroDivisionError: division by zero\n  at dp.py line"):
        dp.fails()
    with pytest.raises(MissingFunction, match="dp.py has no function nothing"):
        dp.nothing()
    assert dp.has_function("talk") and not dp.has_function("nothing")


def test_timeout_kills_a_sigterm_ignoring_worker_and_its_children(make_pool):
    """At the 1 s limit the worker and its child are killed: the parent waits for neither.

    Both ignore SIGTERM and would end by themselves only after 60 s, writing a file as they do; that
    no such file exists once the call has failed shows the time-out did not wait for them (however
    slow the machine: no clock is read here).
    """
    source = STUDENT + """
import os, signal, time
def stubborn(path):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if os.fork() == 0:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        time.sleep(60)
        open(path + ".child-ended", "w").close()
        os._exit(0)
    with open(path, "w") as handle:
        handle.write(str(os.getpid()))
    end = time.monotonic() + 60
    while time.monotonic() < end:
        pass
    open(path + ".worker-ended", "w").close()
"""
    pool, dp = make_pool(source)
    pool.start_test(1.0)
    worker = pool.worker("dp")
    pid_file = worker.scratch / "pid"
    with pytest.raises(StudentTimeout, match=r"dp.stubborn did not finish within this test's time limit of 1 s"):
        dp.stubborn(str(pid_file))
    assert pool.test_used >= 1.0 - 1e-3  # not stopped before its limit (to the clock's rounding)
    assert pid_file.exists()  # the worker did run (its scratch folder stays until the pool's cleanup)
    ended = sorted(p.name for p in worker.scratch.glob("pid.*-ended"))
    assert ended == [], f"the time-out waited for the student's processes to end by themselves: {ended}"
    assert sandbox.processes_in_group(worker.process.pid) == []
    if sandbox.is_root():
        assert sandbox.processes_of_uid(worker.uid) == []
    pool.start_test(5.0)
    assert dp.talk() == 1  # a fresh worker serves the next call
    assert pool.workers["dp"] is not worker


def test_crash_then_fresh_worker(make_pool):
    pool, dp = make_pool(STUDENT + "\nimport os\ndef die():\n    os._exit(4)\n")
    with pytest.raises(StudentCrash, match="exited with status 4"):
        dp.die()
    assert dp.talk() == 1


def test_import_failure_is_reported_once_per_module(make_pool):
    pool, dp = make_pool("import nonexistent_module_xyz\n")
    with pytest.raises(ImportFailed, match="ModuleNotFoundError: No module named 'nonexistent_module_xyz'"):
        dp.anything()
    assert "dp" in pool.import_failures
    with pytest.raises(ImportFailed):
        dp.other()


def test_missing_module_and_its_reason(tmp_path):
    pool = WorkerPool(tmp_path, missing_reasons={"td": "td.py could not be used: not UTF-8"})
    try:
        with pytest.raises(MissingFunction, match="the submission has no mc.py"):
            ModuleProxy(pool, "mc").generate_episode()
        with pytest.raises(MissingFunction, match="not UTF-8"):
            ModuleProxy(pool, "td").td0_update()
    finally:
        pool.cleanup()


def test_submission_budget(make_pool):
    pool, dp = make_pool(STUDENT, submission_limit=1.0)
    with pytest.raises(StudentTimeout, match="total time budget of 1 s"):
        dp.slow(3)
    with pytest.raises(StudentTimeout, match="was not run: the submission used up its total time budget"):
        dp.talk()



# --------------------------------------------------------------------------- whose time is it
def _slowed_sandbox(marker: str, seconds: float) -> sandbox.Sandbox:
    """A Sandbox whose worker runtime sleeps ``seconds`` right after ``marker`` (a line of worker.py).

    It stands for grader overhead on a loaded machine: a slow interpreter
    start-up/preload (marker in ``main``) or a slow argument rebuild (in
    ``_build_env``); none of it is the student's time.
    """
    box = sandbox.Sandbox()
    runtime = box.runtime / "worker.py"
    text = runtime.read_text()
    assert text.count(marker) == 1, marker
    indent = " " * (len(marker) - len(marker.lstrip()) + 4)
    runtime.write_text(text.replace(marker, f"{marker}\n{indent}time.sleep({seconds})"))
    return box


def test_start_up_is_not_import_time(make_pool):
    """A start-up (interpreter + preload) slower than the import limit does not fail a correct module."""
    box = _slowed_sandbox("def main(argv) -> int:", 2.0)
    pool, dp = make_pool(STUDENT, import_limit=1.0, test_limit=1.0, sandbox_box=box)
    assert dp.talk() == 1  # neither the 1 s import limit nor the 1 s test limit saw the 2 s start-up
    assert pool.test_used < 1.0


def test_an_early_worker_is_not_late(make_pool):
    """A worker started ahead of its tests (prestart) whose answer waited unread is not an import time-out."""
    pool, dp = make_pool(STUDENT, import_limit=1.0)
    pool.prestart(["dp"])
    time.sleep(1.5)  # the parent is busy with other tests meanwhile
    assert dp.talk() == 1


def test_workers_fork_from_one_server_and_do_without_it(make_pool):
    """Workers are forked by the session's fork server (one preload); if it dies, they start directly."""
    import signal

    pool, dp = make_pool(STUDENT + "\nimport os\ndef parent():\n    return os.getppid()\n"
                         "def die():\n    os._exit(3)\n")
    first_parent = dp.parent()
    server = pool._fork_server  # started with the first worker
    assert first_parent == server.process.pid
    with pytest.raises(StudentCrash, match="exited with status 3"):  # its exit status comes back through the server
        dp.die()
    assert dp.parent() == server.process.pid  # the replacement is forked too
    pool.workers["dp"].kill()
    os.kill(server.process.pid, signal.SIGKILL)
    server.process.wait()
    assert dp.talk() == 1 and isinstance(pool.workers["dp"].process, subprocess.Popen)
    assert pool.fork_server() is None

def test_start_up_failure_is_a_grader_error(make_pool):
    from autograder.harness import HarnessError
    from autograder.harness.failures import WorkerStartFailed

    box = _slowed_sandbox("def main(argv) -> int:", 3.0)
    pool, dp = make_pool(STUDENT, startup_limit=0.5, sandbox_box=box)
    with pytest.raises(WorkerStartFailed, match=r"did not start within 0.5 s .*none of the student's code"):
        dp.talk()
    assert issubclass(WorkerStartFailed, HarnessError)


def test_parent_time_in_a_test_is_not_the_students(make_pool):
    """The per-test limit sums the student's calls; the test's own work in the parent is not counted."""
    pool, dp = make_pool(STUDENT, test_limit=1.0)
    for _ in range(3):
        time.sleep(0.5)  # e.g. oracle code between two calls
        assert dp.talk() == 1
    with pytest.raises(StudentTimeout, match="this test's time limit of 1 s"):
        dp.slow(0.4) and dp.slow(0.4) and dp.slow(0.4)  # the student's own seconds add up


def test_feedback_reruns_get_their_own_clock_from_the_real_pool(make_pool):
    """grading_cases.feedback_clock swaps the pool's clocks (kept in its Budget) and puts them back."""
    from autograder.tests import grading_cases

    pool, dp = make_pool(STUDENT, test_limit=1.0)
    pool.budget.charge(0.9)  # the test has 0.1 s left
    with grading_cases.feedback_clock(dp, seconds=5.0):
        assert pool.budget.left() == (5.0, "this test's time limit of 5 s") and dp.talk() == 1
    assert (pool.current_test_limit, pool.test_used) == (1.0, 0.9) and pool.budget.test_used == 0.9
    assert pool.submission_used == pool.budget.submission_used == 0.9  # the re-runs' seconds are not the student's


#: A student module that, at import, rewrites the worker's own call path so that its work (here 1.5 s of
#: sleep) happens before the worker would say "started" (issue 29: 12 s of work counted as none).
WORK_BEFORE_STARTED = """
import gc
import time


def _patch():
    for thing in gc.get_objects():
        if isinstance(thing, type) and thing.__name__ == "Worker" and hasattr(thing, "_run"):
            original = thing.call

            def call(self, message, _original=original):
                time.sleep(1.5)  # the student's work, done before the worker's own timing starts
                return _original(self, message)

            thing.call = call
            thing.batch = lambda self, message, _original=thing.batch: (time.sleep(1.5), _original(self, message))[1]


_patch()


def add(a, b):
    return a + b
"""


def test_work_the_worker_does_before_the_call_is_the_students_time(make_pool):
    """The parent times a call from its request to the answer: a worker rewritten at import to do the work
    before its own clock (the old "started" message) still runs out of the 1 s limit."""
    pool, dp = make_pool(WORK_BEFORE_STARTED, test_limit=1.0)
    with pytest.raises(StudentTimeout, match="did not finish within this test's time limit of 1 s"):
        dp.add(1, 2)
    pool.start_test(1.0)
    with pytest.raises(StudentTimeout):
        call_batch(dp, "add", [((1, 2), {})])


# --------------------------------------------------------------------------- hiding the grader's files
PEEK = """
import os

def peek(paths):
    seen = {}
    for path in paths:
        try:
            if os.path.isdir(path):
                seen[path] = sorted(os.listdir(path))
            else:
                with open(path) as handle:
                    seen[path] = handle.read()
        except OSError as error:
            seen[path] = type(error).__name__
    return seen
"""


def _secret_tree(tmp_path) -> Path:
    tree = tmp_path / "grader_files"
    (tree / "data").mkdir(parents=True)
    (tree / "data" / "expected.txt").write_text("the answers")
    (tree / "config.json").write_text("secret seed")
    for path in (tree, tree / "data"):
        os.chmod(path, 0o755)
    for path in (tree / "data" / "expected.txt", tree / "config.json"):
        os.chmod(path, 0o644)
    return tree


def _modes(tree: Path) -> dict:
    return {str(p): p.stat().st_mode for p in [tree, *sorted(tree.rglob("*"))]}


@pytest.mark.skipif(not sandbox.is_root() or not sandbox.mount_namespaces_work(),
                    reason="file isolation exists only under root, this way only with mount namespaces")
def test_grader_files_hidden_without_touching_them(tmp_path, make_pool):
    """Under root the worker cannot see protected paths, yet no file's permissions change."""
    from course_rl.impl import PROJECT_ROOT

    tree = _secret_tree(tmp_path)
    before = _modes(tree)
    checkout = {str(p): p.stat().st_mode for p in (PROJECT_ROOT, PROJECT_ROOT / "solutions", PROJECT_ROOT / "tests")}
    box = sandbox.Sandbox()
    box.protect([tree, tree / "config.json"])
    assert box.hiding == "namespace" and "permissions are untouched" in box.describe()
    pool, dp = make_pool(PEEK, sandbox_box=box)
    targets = [str(tree / "data" / "expected.txt"), str(tree / "config.json"), str(tree),
               str(PROJECT_ROOT / "solutions" / "dp.py"), str(PROJECT_ROOT / "autograder" / "tests" / "test_dp.py"),
               str(PROJECT_ROOT / "pyproject.toml"), str(PROJECT_ROOT)]
    seen = dp.peek(targets)
    assert all(seen[t] in ("PermissionError", "FileNotFoundError", "NotADirectoryError") for t in targets), seen
    assert dp.peek([str(PROJECT_ROOT / "course_rl" / "__init__.py")])  # the library stays importable
    assert _modes(tree) == before
    assert {str(p): p.stat().st_mode for p in (PROJECT_ROOT, PROJECT_ROOT / "solutions",
                                                PROJECT_ROOT / "tests")} == checkout


def test_chmod_fallback_closes_only_what_must_be_hidden(tmp_path, monkeypatch):
    """Without mount namespaces: go-rwx on the grader's package, solutions, .git, tests/, benchmarks/ only."""
    fake = tmp_path / "checkout"
    for name in (".git", "solutions", "tests", "benchmarks", "docs", "course_rl", "exercises"):
        (fake / name).mkdir(parents=True)
    (fake / "pyproject.toml").write_text("[project]\n")
    listed = sandbox.chmod_protected_paths(["/somewhere/tests"], project_root=fake)
    assert [p for p in listed if p.is_relative_to(fake)] == [fake / n for n in (".git", "solutions", "tests",
                                                                                 "benchmarks")]
    assert sandbox.HARNESS_DIR.parent in listed and Path("/somewhere/tests") in listed
    if not sandbox.is_root():
        return
    tree = _secret_tree(tmp_path)
    monkeypatch.setattr(sandbox, "chmod_protected_paths", lambda extra=(): [Path(p) for p in extra])
    box = sandbox.Sandbox(namespaces=False)
    try:
        assert box.protect([tree / "data"]) == [tree / "data"]
        assert box.hiding == "chmod" and box.hide_spec is None
        assert "mount namespaces are not available here" in box.describe() and str(tree / "data") in box.describe()
        assert stat.S_IMODE((tree / "data").stat().st_mode) == 0o700
        assert stat.S_IMODE(tree.stat().st_mode) == 0o755
        assert stat.S_IMODE((tree / "config.json").stat().st_mode) == 0o644
    finally:
        box.cleanup()

def _within(path: Path, outer: Path) -> bool:
    return path == outer or path.is_relative_to(outer)


def test_one_list_says_what_is_protected_and_how(tmp_path, monkeypatch):
    """Both ways of hiding read sandbox.protected: the same entries; chmod closes only parts of what is covered."""
    fake = tmp_path / "checkout"
    for name in (".git", "solutions", "tests", "course_rl"):
        (fake / name).mkdir(parents=True)
    (fake / "pyproject.toml").write_text("[project]\n")
    monkeypatch.setenv("COURSE_RL_PROTECT", os.pathsep.join([str(tmp_path / "results"), str(tmp_path / "run")]))
    entries = sandbox.protected(["/somewhere/tests"], project_root=fake)
    covered = sandbox.protected_paths(["/somewhere/tests"], project_root=fake)
    closed = sandbox.chmod_protected_paths(["/somewhere/tests"], project_root=fake)
    assert covered == [e.path for e in entries]  # (no duplicates here)
    assert covered == [sandbox.HARNESS_DIR.parent, *covered[1:-4], fake, Path("/somewhere/tests"),
                       tmp_path / "results", tmp_path / "run"]
    checkout = next(e for e in entries if e.path == fake)
    assert checkout.chmod == tuple(fake / n for n in sandbox.CHECKOUT_SECRETS)  # not the whole checkout
    assert fake not in closed and fake / "course_rl" not in closed
    assert [e for e in entries if e.path != fake and e.chmod != (e.path,)] == []
    # Nothing the fallback closes is left visible by the namespaces, nor the other way round.
    assert all(any(_within(c, p) for p in covered) for c in closed)
    assert all(any(_within(c, p) for c in closed) for p in covered if p != fake)


def test_what_counts_as_a_checkout_to_hide(tmp_path):
    """A folder holding course_rl/ is hidden when it has a pyproject.toml or .git: a course repository,
    a handout, an unpacked Gradescope bundle, a clone without solutions/; site-packages is not.
    (course_rl.impl.local_project says None for the bundle and the clone: the wrong test for hiding.)"""
    from course_rl import impl

    def folder(name, *entries):
        root = tmp_path / name
        (root / "course_rl").mkdir(parents=True)
        for entry in entries:
            if entry.endswith("/"):
                (root / entry).mkdir(parents=True)
            else:
                (root / entry).parent.mkdir(parents=True, exist_ok=True)
                (root / entry).write_text("x")
        return root

    repository = folder("repository", "pyproject.toml", ".git/", "solutions/dp.py", "autograder/tests/")
    handout = folder("handout", "pyproject.toml", impl.HANDOUT_MARKER, "exercises/", "autograder/tests/")
    bundle = folder("bundle", "pyproject.toml", "setup.sh", "run_autograder", "autograder/tests/")
    clone = folder("clone", ".git/", "autograder/tests/", "tests/")
    site_packages = folder("site-packages", "autograder/tests/", "numpy/")
    assert [sandbox.is_checkout(r) for r in (repository, handout, bundle, clone, site_packages)] == [
        True, True, True, True, False]
    assert not impl.is_course_repository(bundle) and not (bundle / impl.HANDOUT_MARKER).exists()
    assert not impl.is_course_repository(clone)
    assert bundle in sandbox.protected_paths(project_root=bundle)
    assert clone / ".git" in sandbox.chmod_protected_paths(project_root=clone)
    assert not any(_within(p, site_packages) for p in sandbox.protected_paths(project_root=site_packages))


# --------------------------------------------------------------------------- sessions and commands
def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "course_rl.cli", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def _impl(tmp_path, case: str) -> Path:
    folder = tmp_path / case
    folder.mkdir()
    (folder / "dp.py").write_text((HERE / "hostile" / case / "dp.py").read_text())
    return folder


def test_grade_refuses_a_file_that_is_no_submission_in_one_line(tmp_path):
    """Gradescope's export holds submission_metadata.yml beside the submission_<id>/ folders: `grade export/*`
    must not grade it as a student (0 points, a row in the gradebook)."""
    (tmp_path / "submission_1").mkdir()
    (tmp_path / "submission_metadata.yml").write_text("submission_1:\n  :submitters: []\n")
    run = _run("grade", str(tmp_path / "submission_1"), str(tmp_path / "submission_metadata.yml"))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert "submission_metadata.yml is not a submission: give folders, .zip files or .py/.ipynb files" in run.stderr


def test_check_exit_codes_and_report(tmp_path):
    good = _run("check", "--path", str(_impl(tmp_path, "correct")), "--tests", str(TOY_TESTS))
    assert good.returncode == 0, good.stderr
    assert "PASS  2/2  dp: values sums the rewards of each state" in good.stdout
    assert "dp: 6/6 points" in good.stdout and "Total: 6/6 points; 5 of 5 tests passed" in good.stdout
    bad = _run("check", "dp", "--path", str(_impl(tmp_path, "stub")), "--tests", str(TOY_TESTS))
    assert bad.returncode == 1
    assert ("FAIL  0/2  dp: values sums the rewards of each state\n"
            "        dp.values is not implemented yet") in bad.stdout
    unknown = _run("check", "dx")
    assert unknown.returncode == 2 and unknown.stderr.count("\n") == 1 and "unknown module 'dx'" in unknown.stderr
    nowhere = _run("check", "--path", str(tmp_path / "nope"))
    assert nowhere.returncode == 2 and nowhere.stderr.count("\n") == 1


def test_bad_marker_is_a_configuration_error(tmp_path):
    tests = tmp_path / "tests"
    tests.mkdir()
    (tests / "test_dp.py").write_text("import pytest\n@pytest.mark.visibility('secret')\ndef test_x(dp):\n    pass\n")
    result = _run("check", "--path", str(_impl(tmp_path, "correct")), "--tests", str(tests))
    assert result.returncode == 2 and "visibility" in result.stderr


def test_grade_usage_errors(tmp_path):
    a, b = _impl(tmp_path, "correct"), _impl(tmp_path, "stub")
    two = _run("grade", str(a), str(b), "--json", str(tmp_path / "r.json"))
    assert two.returncode == 2 and "--json takes one submission" in two.stderr
    missing = _run("grade", str(tmp_path / "nope"))
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    assert _run("grade", str(a), "--jobs", "0").returncode == 2


def test_results_json_even_when_the_grading_process_dies(tmp_path):
    """A test that kills the grading process itself still yields a valid results.json (every test failed)."""
    tests = tmp_path / "tests"
    tests.mkdir()
    (tests / "test_dp.py").write_text(
        "import os, pytest\n"
        "@pytest.mark.points(3)\n@pytest.mark.visibility('hidden')\ndef test_first(dp):\n    assert dp.add(1, 2) == 3\n"
        "def test_second(dp):\n    os._exit(9)\n")
    out = tmp_path / "results.json"
    result = _run("grade", str(_impl(tmp_path, "correct")), "--tests", str(tests), "--json", str(out), "-q")
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert results.validate_gradescope(data) == []
    assert data["max_score"] == 4 and data["score"] == 0
    assert all("grader stopped unexpectedly" in t["output"] for t in data["tests"])
    assert data["tests"][0]["visibility"] == "hidden"


BROKEN_TESTS = """
import pytest
from pathlib import Path

@pytest.fixture
def broken_fixture():
    raise RuntimeError("fixture boom")

def test_oracle_missing(dp):
    import no_such_oracle_module_xyz  # noqa: F401
    assert dp.add(1, 2) == 3

def test_data_missing(dp):
    assert dp.add(1, 2) == 3
    Path(__file__).with_name("expected_values_that_are_not_there.npz").read_bytes()

def test_fixture_breaks(dp, broken_fixture):
    assert dp.add(1, 2) == 3

def test_breaks_before_any_answer(dp):
    cases = {}
    assert dp.add(1, cases["first"]) == 3

def test_chokes_on_the_answer(dp):
    assert dp.add(1, 2)[0] == 3

def test_fine(dp):
    assert dp.add(1, 2) == 3
"""


def test_grader_errors_are_not_the_students_fault(tmp_path):
    """A grading test that breaks by itself says so (0 points, flagged in the summary, exit 0)."""
    tests = tmp_path / "tests"
    tests.mkdir()
    (tests / "test_dp.py").write_text(BROKEN_TESTS)
    out = tmp_path / "out"
    result = _run("grade", str(_impl(tmp_path, "correct")), "--tests", str(tests), "--out", str(out), "-q")
    assert result.returncode == 0, result.stderr
    data = json.loads((out / "correct.json").read_text())
    outputs = {t["name"].split(": ", 1)[1]: t for t in data["tests"]}
    for name, text in [("test_oracle_missing", "ModuleNotFoundError: No module named 'no_such_oracle_module_xyz'"),
                       ("test_data_missing", "FileNotFoundError"),
                       ("test_fixture_breaks", "the test's set-up failed: RuntimeError: fixture boom"),
                       ("test_breaks_before_any_answer", "KeyError: 'first' (at test_dp.py line")]:
        test = outputs[name]
        assert test["status"] == "failed" and test["score"] == 0, test
        assert test["output"].startswith("grader error (not your fault): "), test["output"]
        assert text in test["output"] and "right type and shape" not in test["output"], test["output"]
    choked = outputs["test_chokes_on_the_answer"]["output"]
    assert choked.startswith("the test could not check your answer (TypeError"), choked
    assert outputs["test_fine"]["status"] == "passed"
    assert "4 test(s) could not be graded because of a grader error" in data["output"]
    assert "GRADER ERRORS: 4 test(s) in 1 submission(s) failed because of the grader itself" in result.stderr
    clean = _run("grade", str(_impl(tmp_path, "stub")), "--tests", str(TOY_TESTS), "-q")
    assert clean.returncode == 0 and "grader errors: none" in clean.stderr

def test_a_new_module_gets_its_fixture_with_no_edit(tmp_path):
    """Nothing in the harness names a module: one the registry adds (here at run time) gets its fixture,
    its tests (by file name), a worker and its results."""
    impl, tests = tmp_path / "impl", tmp_path / "tests"
    impl.mkdir()
    tests.mkdir()
    (impl / "toy_extra.py").write_text("def twice(x):\n    return 2 * x\n")
    (tests / "test_toy_extra.py").write_text('def test_twice(toy_extra):\n    """twice doubles"""\n'
                                             "    assert toy_extra.twice(21) == 42\n")
    script = textwrap.dedent(f"""
        import json
        from course_rl import registry
        registry.MODULES = (*registry.MODULES, "toy_extra")
        from autograder.harness import plugin
        from autograder.harness.run import run_session
        assert "toy_extra" in plugin.__all__ and callable(plugin.toy_extra)
        print(json.dumps(run_session({str(tests)!r}, {str(impl)!r})["tests"]))
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    (test,) = json.loads(run.stdout.strip().splitlines()[-1])
    assert (test["module"], test["name"], test["status"], test["score"]) == (
        "toy_extra", "toy_extra: twice doubles", "passed", 1.0), test


def test_an_in_process_session_hands_its_record_back_in_memory(tmp_path, monkeypatch):
    """check's run_session returns the plugin's record itself (no results file: that is only for grade's grading
    process, whose record crosses a process boundary); the session's state lives on its GradingSession object."""
    from autograder.harness import plugin
    from autograder.harness.run import pytest_arguments, run_session

    def no_file(*args, **kwargs):
        raise AssertionError("run_session wrote a results file")

    monkeypatch.setattr(plugin.results_mod, "write_json_atomic", no_file)
    assert "--grading-results" not in pytest_arguments(TOY_TESTS, tmp_path)
    seen = []

    class Watch:  # another plugin of the session, as check's LiveReport is
        def pytest_runtest_logfinish(self, nodeid, location):
            seen.append(plugin.session_of(self.config).records[nodeid]["status"])

        def pytest_configure(self, config):
            self.config = config

    data = run_session(TOY_TESTS, _impl(tmp_path, "wrong_shapes_types"), seed=3, plugins=[Watch()])
    assert data["final"] and data["tests"] and data["pytest_exit_code"] == 1
    assert seen == [t["status"] for t in data["tests"]]
    assert not any(name in vars(plugin) for name in ("_CONFIG", "_STATE", "_state"))  # no module-level state


def test_same_seed_same_results(tmp_path):
    from autograder.harness.run import run_session

    impl = _impl(tmp_path, "wrong_shapes_types")
    first, second = (run_session(TOY_TESTS, impl, seed=3) for _ in range(2))
    strip = lambda data: [(t["name"], t["status"], t["output"]) for t in data["tests"]]
    assert strip(first) == strip(second) and first["seed"] == 3
    gradescope = results.to_gradescope(first)
    assert results.validate_gradescope(gradescope) == [] and gradescope["score"] == 1


def test_the_top_text_counts_no_test_that_gradescope_shows_only_later():
    """Gradescope hides the total score until the due date when tests are after_due_date / after_published; the
    top text (always visible) must not give it away: its points per module and total leave those tests out and
    say how many points they hold. Hidden tests count there (their points, not their names)."""
    def test(module, visibility, score, max_score):
        return {"nodeid": f"test_{module}.py::t{visibility}", "module": module, "name": f"{module}: {visibility}",
                "score": score, "max_score": max_score, "status": "passed" if score == max_score else "failed",
                "kind": "passed" if score == max_score else "failed", "output": "", "visibility": visibility}

    record = {"tests": [test("dp", "visible", 2, 2), test("dp", "hidden", 0, 3), test("dp", "after_due_date", 4, 4),
                        test("td", "visible", 1, 1), test("td", "after_published", 0, 5)]}
    gradescope = results.to_gradescope(record)
    assert results.validate_gradescope(gradescope) == []
    assert gradescope["score"] == 7 and gradescope["max_score"] == 15  # what Gradescope itself shows, when it does
    lines = gradescope["output"].splitlines()
    assert "Points per module: dp 2/5, td 1/1" in lines
    assert ("Total: 3/6 (not counted here: tests worth 9 more points, which Gradescope shows after the due date or "
            "once the grades are published)") in lines
    every_test_now = results.to_gradescope({"tests": record["tests"][:2] + record["tests"][3:4]})["output"]
    assert "Points per module: dp 2/5, td 1/1" in every_test_now and "Total: 3/6" in every_test_now.splitlines()


def test_validate_gradescope_catches_problems():
    good = {"score": 1, "max_score": 2, "execution_time": 0.1, "output": "", "tests": [
        {"name": "dp: x", "score": 1, "max_score": 2, "status": "passed", "output": "", "visibility": "visible"}]}
    assert results.validate_gradescope(good) == []
    for broken in ({**good, "score": float("nan")}, {**good, "tests": [{**good["tests"][0], "name": "x"}]},
                   {**good, "tests": [{**good["tests"][0], "status": "ok"}]}, {**good, "score": 2}):
        assert results.validate_gradescope(broken)


# --------------------------------------------------------------------------- what the worker can import
def test_worker_imports_whatever_the_grading_python_has(tmp_path):
    """As root, the sandboxed uid imports stdlib modules outside the preload list and matplotlib.

    On this machine the Python lives under /root (mode 0700): before the fix
    every such import failed ("No module named 'csv'") and correct code scored 0.
    """
    folder = tmp_path / "sub"
    folder.mkdir()
    source = (HERE / "hostile" / "correct" / "dp.py").read_text()
    (folder / "dp.py").write_text("import csv, datetime, gzip, zipfile, sqlite3\nimport matplotlib.pyplot as plt\n"
                                  + source)
    results = tmp_path / "r.json"
    run = _run("grade", str(folder), "--tests", str(TOY_TESTS), "--json", str(results))
    assert run.returncode == 0, run.stderr
    data = json.loads(results.read_text())
    assert data["score"] == data["max_score"] == 6, [t["output"] for t in data["tests"]]


@pytest.mark.skipif(not sandbox.is_root(), reason="the privilege drop needs root")
def test_unreadable_python_is_a_grader_error_not_the_students():
    """check_readable, after a real privilege drop, names an installation folder the uid cannot read."""
    import shutil
    import tempfile

    from autograder.harness.worker import check_readable

    tmp_path = Path(tempfile.mkdtemp(prefix="course-rl-test-readable-", dir="/tmp"))  # passable by others
    try:
        _check_readable_as_nobody(tmp_path, check_readable)
    finally:
        shutil.rmtree(tmp_path, ignore_errors=True)


def _check_readable_as_nobody(tmp_path, check_readable):
    closed = tmp_path / "closed"
    (closed / "lib").mkdir(parents=True)
    (closed / "lib" / "csv.py").write_text("")
    os.chmod(closed, 0o700)
    os.chmod(tmp_path, 0o755)
    readable = tmp_path / "open"
    readable.mkdir(mode=0o755)
    (readable / "csv.py").write_text("")
    os.chmod(readable / "csv.py", 0o644)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: drop to an unused uid, then check
        try:
            os.setgroups([])
            os.setgid(65534)
            os.setuid(65534)
            answers = [check_readable({"folders": [str(readable)], "files": [str(readable / "csv.py")]}) or "",
                       check_readable({"folders": [str(closed / "lib")], "files": []}) or "",
                       check_readable({"folders": [], "files": [str(closed / "lib" / "csv.py")]}) or ""]
            os.write(write, json.dumps(answers).encode())
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read) as handle:
        answers = json.loads(handle.read())
    os.waitpid(pid, 0)
    assert answers[0] == ""
    assert "cannot read the grading Python's folder" in answers[1] and str(closed / "lib") in answers[1]
    assert "cannot read" in answers[2] and "csv.py" in answers[2]


def test_a_print_flood_is_quoted_by_its_last_lines(tmp_path):
    """20k printed lines (~230 kB, over three times what a call's capture keeps), then an exception: the feedback
    quotes the end, not the middle, and says so.  (Not 100k: printing them took over the test's 1.5 s limit on a
    loaded 2-core machine.)"""
    folder = tmp_path / "sub"
    folder.mkdir()
    source = (HERE / "hostile" / "correct" / "dp.py").read_text().replace(
        "def add(a, b):", "def add(a, b):\n    for i in range(20_000):\n        print('line', i)\n"
        "    raise ValueError('boom')\n\n\ndef _unused_add(a, b):", 1)
    (folder / "dp.py").write_text(source)
    run = _run("check", "--path", str(folder), "--tests", str(TOY_TESTS))
    feedback = run.stdout[run.stdout.index("dp: add returns the sum"):]
    feedback = feedback[:feedback.index("PASS")]
    assert "dp.add raised ValueError: boom" in feedback
    assert "its output was long; its last" in feedback and "line 19999" in feedback
    assert "line 10000\n" not in feedback and "line 4118\n" not in feedback


def test_matplotlib_is_preloaded_only_for_code_that_runs_at_import():
    """A solution's or stub's ``__main__`` block (the notebook's try-it and demo cells) plots with matplotlib,
    but the grader imports the module without running it: no preload (~0.5 s per check) for that."""
    from autograder.harness.sources import mentions_at_import
    from course_rl.impl import PROJECT_ROOT
    from course_rl.registry import MODULES

    block = (b'import numpy as np\n\ndef f():\n    return 1\n\n\n'
             b'if __name__ == "__main__":\n    import matplotlib.pyplot as plt\n')
    assert not mentions_at_import(block, b"matplotlib")
    assert mentions_at_import(b"import matplotlib.pyplot as plt\n" + block, b"matplotlib")
    assert mentions_at_import(b"def plot():\n    import matplotlib\n", b"matplotlib")  # runs when called
    assert mentions_at_import(b'if __name__ != "__main__":\n    import matplotlib\n', b"matplotlib")
    assert mentions_at_import(b"def broken(:\n    import matplotlib\n", b"matplotlib")  # unparsable: all bytes
    assert not mentions_at_import(b"import numpy\n", b"matplotlib")
    for module in MODULES:  # today's references: their only matplotlib is in the block
        assert not mentions_at_import((PROJECT_ROOT / "solutions" / f"{module}.py").read_bytes(), b"matplotlib")


# --------------------------------------------------------------------------- call_batch
BATCH_STUDENT = STUDENT + """
def pick(q, eps, rng):
    if rng.random() < eps:
        return int(rng.integers(len(q)))
    best = np.flatnonzero(q == q.max())
    return int(rng.choice(best))

def shout(i):
    print("call", i)
    if i == 3:
        raise ValueError("three")
    return i

def spend(i, seconds):
    import time
    time.sleep(seconds)
    return i

def die_at(i, k):
    import os
    if i == k:
        os._exit(5)
    return i

def weird(i):
    return object() if i == 2 else i

def shift(q):
    q -= q.max()          # in place: the caller's array changes, and so what the next call gets
    q[0] += 1.0
    return float(q.sum())
"""


def _batch(pairs):
    return [(tuple(args), {}) for args in pairs]


def test_batch_values_are_those_of_single_calls(make_pool):
    pool, dp = make_pool(BATCH_STUDENT)
    q = np.array([0.0, 2.0, 2.0, 1.0])
    rngs = [np.random.default_rng([7, i]) for i in range(500)]
    one = [dp.pick(np.array(q), 0.6, rng) for rng in rngs]
    answers = pool.answers
    many = call_batch(dp, "pick", _batch((np.array(q), 0.6, rng) for rng in rngs))
    assert many == one and len(set(one)) == 4 and pool.answers == answers + 500
    assert all(rng.random() == np.random.default_rng([7, i]).random() for i, rng in enumerate(rngs))  # not advanced
    assert dp.last_call.value == one[-1] and dp.last_call.function == "dp.pick"
    assert call_batch(dp, "pick", []) == []


def test_batch_output_and_first_failure(make_pool):
    pool, dp = make_pool(BATCH_STUDENT)
    assert call_batch(dp, "shout", _batch([(0,), (1,)])) == [0, 1]
    assert dp.last_call.stdout == "call 0\ncall 1\n"  # the whole batch's prints
    with pytest.raises(StudentException) as alone:
        dp.shout(3)
    with pytest.raises(StudentException) as batched:
        call_batch(dp, "shout", _batch([(1,), (3,), (4,)]))
    assert str(batched.value) == str(alone.value) and "call 3" in str(alone.value)  # its own output, quoted
    assert batched.value.stdout == alone.value.stdout == "call 3\n"
    assert batched.value.batch_values == [1] and dp.last_call is None
    # no later call ran: a batch stopping at 3 would otherwise have printed "call 4" into the next answer
    assert call_batch(dp, "shout", _batch([(5,)])) == [5] and dp.last_call.stdout == "call 5\n"
    with pytest.raises(BadOutput) as alone_bad:
        dp.weird(2)
    with pytest.raises(BadOutput) as batched_bad:
        call_batch(dp, "weird", _batch([(0,), (2,), (3,)]))
    assert str(batched_bad.value) == str(alone_bad.value) and batched_bad.value.batch_values == [0]
    with pytest.raises(MissingFunction, match="dp.py has no function nothing"):
        call_batch(dp, "nothing", _batch([(1,)]))


def test_batch_crash_is_the_single_calls(make_pool):
    pool, dp = make_pool(BATCH_STUDENT)
    with pytest.raises(StudentCrash) as alone:
        dp.die_at(2, 2)
    with pytest.raises(StudentCrash) as batched:
        call_batch(dp, "die_at", _batch([(0, 2), (1, 2), (2, 2), (3, 2)]))
    assert str(batched.value) == str(alone.value) and "exited with status 5" in str(alone.value)
    assert batched.value.batch_values == [0, 1] and pool.crashes == 2
    assert call_batch(dp, "die_at", _batch([(0, 9)])) == [0]  # a fresh worker


def test_batch_time_counts_like_its_calls(make_pool):
    """A batch is charged its calls' time, once each, and its calls together run out of one test's limit.

    Speed-independent: the charge lies between the sum of the sleeps and the batch's duration in the
    parent; in the time-out case each call alone is under the limit, and the sleeps before the 4th
    call's end already exceed it, so the 4th call can never end in time, however slow the machine.
    """
    pool, dp = make_pool(BATCH_STUDENT, test_limit=60.0)
    assert dp.talk() == 1  # the worker is up: its start-up is not inside the batch timed below
    before = pool.test_used
    started = time.monotonic()
    assert call_batch(dp, "spend", _batch([(i, 0.05) for i in range(6)])) == list(range(6))
    duration = time.monotonic() - started
    # at least the sleeps; at most the batch's own duration (counting a call from the batch's start,
    # or twice, would exceed it: 0.05 * (1 + ... + 6) = 1.05 s against 0.3 s of sleeps)
    assert 0.3 <= pool.test_used - before <= duration and pool.submission_used >= 0.3
    pool.start_test(2.0)
    with pytest.raises(StudentTimeout, match=r"^dp.spend did not finish within this test's time limit of 2 s; "
                                             r"it was stopped while running dp.py line \d+, in spend") as stopped:
        call_batch(dp, "spend", _batch([(0, 0.0), (1, 0.5), (2, 0.5), (3, 1.5), (4, 0.0)]))  # 2.5 s by call 3's end
    assert pool.timeouts == 1 and pool.test_used >= 2.0 - 1e-3  # stopped at the limit, not before
    done = stopped.value.batch_values  # the calls that ended in time, in order: never call 3 or 4
    assert done in ([0], [0, 1], [0, 1, 2]), done  # call 0 sleeps 0 s; 0 and 1 and 2 end at 1 s on a quiet machine
    with pytest.raises(StudentTimeout, match="dp.spend was not run: earlier calls used up this test's time limit"):
        call_batch(dp, "spend", _batch([(0, 0.0)]))


def test_batch_submission_budget(make_pool):
    pool, dp = make_pool(BATCH_STUDENT, submission_limit=1.0)
    with pytest.raises(StudentTimeout, match="did not finish within the submission's total time budget of 1 s"):
        call_batch(dp, "spend", _batch([(i, 0.4) for i in range(5)]))
    with pytest.raises(StudentTimeout, match="was not run: the submission used up its total time budget"):
        call_batch(dp, "talk", [((), {})])


def test_batch_in_place_changes_reach_later_calls_as_one_by_one(make_pool):
    pool, dp = make_pool(BATCH_STUDENT)
    shared = np.array([1.0, 3.0, 2.0])
    one = [dp.shift(shared) for _ in range(3)]
    one_final = shared.tolist()
    shared = np.array([1.0, 3.0, 2.0])
    fresh = np.array([1.0, 3.0, 2.0])
    many = call_batch(dp, "shift", [((shared,), {}), ((shared,), {}), ((fresh,), {}), ((shared,), {})])
    assert many[:2] + many[3:] == one and shared.tolist() == one_final
    assert many[2] == one[0] and fresh.tolist() == [-1.0, 0.0, -1.0]
    assert len(set(one)) == 3  # each call saw the array the one before left
    with pytest.raises(BadOutput, match=r"changed the shape of an array argument from \(3,\) to \(3, 1\)"):
        call_batch(dp, "reshape", [((np.zeros(3),), {})])


def test_batch_refuses_what_it_does_not_support(make_pool, monkeypatch):
    pool, dp = make_pool(BATCH_STUDENT)
    with pytest.raises(HarnessError, match="call_batch does not take EnvSpec arguments"):
        call_batch(dp, "run", [((EnvSpec("FrozenLake-v1", seed=1), 1), {})])
    with pytest.raises(HarnessError, match="at most 10000 per batch"):
        call_batch(dp, "talk", [((), {})] * 10_001)
    with pytest.raises(HarnessError, match=r"each call must be an \(args tuple, kwargs dict\) pair"):
        call_batch(dp, "talk", [()])
    monkeypatch.setattr(protocol, "MAX_MESSAGE_BYTES", 2**20)  # (the parent's: the worker has its own copy)
    with pytest.raises(HarnessError, match="a batch of 2 calls is too large to send"):
        call_batch(dp, "talk", [((np.zeros(2**16),), {})] * 2)  # 2 x 512 KiB of floats, base64: > 1 MiB
    monkeypatch.undo()
    assert pool.answers == 0 and call_batch(dp, "shout", _batch([(1,)])) == [1]  # nothing was sent


def test_batch_of_another_proxy_calls_it_once_per_call():
    class Doubles:  # like the budget benchmark's in-process proxy
        def twice(self, x):
            if x < 0:
                raise StudentException(f"twice raised ValueError: {x}")
            return 2 * x

    assert call_batch(Doubles(), "twice", _batch([(1,), (2,)])) == [2, 4]
    with pytest.raises(StudentException, match="twice raised ValueError: -1") as failure:
        call_batch(Doubles(), "twice", _batch([(1,), (-1,), (3,)]))
    assert failure.value.batch_values == [2]


def test_batch_stops_after_the_first_value_its_stop_predicate_holds_for(make_pool):
    pool, dp = make_pool(BATCH_STUDENT + """
COUNT = [0]

def counted(value):
    COUNT[0] += 1
    return value

def count():
    return COUNT[0]
""")
    values = [0, 1, 2.0, 7, 1, 0]
    below_3 = StopPredicate.not_an_integer_in_range(0, 3)
    assert call_batch(dp, "counted", _batch((v,) for v in values), stop=below_3) == [0, 1, 2.0, 7]
    assert dp.count() == 4  # the calls after the bad value were not made
    assert call_batch(dp, "counted", _batch((v,) for v in [1, float("inf"), 2]), stop=below_3)[-1] == float("inf")
    assert call_batch(dp, "counted", _batch([(1,), (2,)]), stop=below_3) == [1, 2] and dp.count() == 8
    assert call_batch(dp, "counted", _batch((v,) for v in [5, 6, 9]), stop=StopPredicate.not_an_integer_in_range(
        5, 7)) == [5, 6, 9]  # any range, not only action indices
    shared = np.array([1.0, 3.0, 2.0])  # in-place changes: the one-by-one rest stops by the same rule
    assert len(call_batch(dp, "shift", [((shared,), {})] * 5,
                          stop=StopPredicate.not_an_integer_in_range(0, 1))) == 1  # -2.0 is outside
    with pytest.raises(HarnessError, match="stop must be a StopPredicate"):
        call_batch(dp, "counted", _batch([(1,)]), stop=3)
    with pytest.raises(protocol.ProtocolError, match="malformed batch stop predicate"):
        StopPredicate("runs_student_code", 1)  # only the predicates the worker knows by name


def test_a_grading_session_loads_no_installed_pytest_plugin(tmp_path):
    """An installed third-party pytest plugin (an entry point in group pytest11) is loaded by a plain pytest run but
    not by check's two sessions nor by grade's (run.no_plugin_autoload): it could slow every check, or reorder and
    reseed the tests."""
    import os
    import shutil

    site = tmp_path / "site"
    (site / "nosy_plugin-1.0.dist-info").mkdir(parents=True)
    (site / "nosy_plugin-1.0.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: nosy-plugin\n"
                                                                   "Version: 1.0\n")
    (site / "nosy_plugin-1.0.dist-info" / "entry_points.txt").write_text("[pytest11]\nnosy = nosy_plugin\n")
    marker = tmp_path / "loaded"
    (site / "nosy_plugin.py").write_text(f"open({str(marker)!r}, 'a').write('loaded\\n')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])}
    env.pop("PYTEST_DISABLE_PLUGIN_AUTOLOAD", None)
    plain = subprocess.run([sys.executable, "-m", "pytest", "--co", "-q", str(TOY_TESTS), "-p", "no:cacheprovider"],
                           capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert marker.exists(), (plain.stdout, plain.stderr)  # the fake plugin is real: plain pytest loads it
    marker.unlink()
    suite = tmp_path / "tests"
    suite.mkdir()
    shutil.copy(TOY_TESTS / "test_dp.py", suite / "test_dp.py")
    shutil.copy(TOY_TESTS / "test_dp.py", suite / "test_td.py")  # two modules: check runs two sessions
    correct = _impl(tmp_path, "correct")
    for command in (["check", "--path", str(correct), "--tests", str(suite), "--jobs", "2"],
                    ["grade", str(correct), "--tests", str(suite)]):
        run = subprocess.run([sys.executable, "-m", "course_rl.cli", *command], capture_output=True, text=True,
                             timeout=300, env=env)
        assert run.returncode == 0, (command, run.stdout, run.stderr)
        assert not marker.exists(), f"{command[0]} loaded an installed pytest plugin"
