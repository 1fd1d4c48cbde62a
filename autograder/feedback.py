"""Assertion helpers whose messages teach: smallest failing case, expected vs got, hint, named mistake.

A grading test compares the student's answers with the right ones case by
case.  For one case, :func:`assert_close` raises the ``AssertionError`` at
once (it fits ``pytest.mark.parametrize``).  For many cases of one test,
:class:`Cases` records each comparison (``compare``) and ``done()`` raises one
``AssertionError`` about the *smallest* failing case (cases carry an
``order``): how many failed, what was expected, what came back, where they
differ, a hint, and the name of a catalogued mistake (``autograder.mistakes``)
that explains the failure: the output matches that mistake's answer on
*every* failing case of the test (:func:`explained_by`), not merely on the one
shown.  A test gives the known mistakes' answers for a case as
``mistaken_answers={catalog name: answer}``.

Expected data of *visible* tests comes through the ``expected_data`` fixture
(:func:`expected_for`): built by the test file's ``expected_<test name>()``
function (in its oracle region) when the file has it (the course repository,
the Gradescope bundle), else read from ``autograder/data/expected.json``
under ``"<module>::<test name>"`` (a public copy: the wheel, the student
handout, whose test files have no oracle region).
``course-rl build`` writes that file (``autograder.expected_data``).

This module imports the catalog (``autograder.mistakes``); the catalog imports
nothing of the grader.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from autograder import mistakes as catalog

DATA_FILE = Path(__file__).resolve().parent / "data" / "expected.json"
#: What DATA_FILE was computed from (``autograder.expected_data.sources``): only where the oracle is.
SOURCES_FILE = DATA_FILE.with_name("expected_sources.json")


# ------------------------------------------------------------- formatting


def fmt(value: Any, digits: int = 6) -> str:
    """A compact, readable rendering of a number, array or structure."""
    if isinstance(value, np.ndarray) or isinstance(value, (list, tuple)) and value and _numeric(value):
        try:
            arr = np.asarray(value, dtype=float)
            return np.array2string(arr, precision=digits, suppress_small=True, separator=", ",
                                   max_line_width=100, threshold=60)
        except (TypeError, ValueError):
            pass
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.{digits}g}"
    text = repr(value)
    return text if len(text) < 300 else text[:300] + "..."


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
        return True
    except (TypeError, ValueError):
        return False


def as_array(got: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``got`` as a float array of ``shape``, or an AssertionError saying what came back instead."""
    try:
        arr = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        raise AssertionError(f"{what} should be a numeric array of shape {shape}; got {fmt(got)}") from None
    if arr.shape != tuple(shape):
        raise AssertionError(f"{what} should have shape {tuple(shape)}; got shape {arr.shape}: {fmt(got)}")
    return arr


def is_close(got, expected, atol: float, rtol: float) -> bool:
    got = np.asarray(got, dtype=float)
    expected = np.asarray(expected, dtype=float)
    if got.shape != expected.shape:
        return False
    return bool(np.all(np.abs(got - expected) <= atol + rtol * np.abs(expected)))


def where_differs(got, expected, atol: float, rtol: float) -> str:
    """'at index (2, 1): expected 0.5, got 0.45' for the largest difference."""
    try:
        got = np.asarray(got, dtype=float)
        expected = np.asarray(expected, dtype=float)
    except (TypeError, ValueError):  # not numbers: the message shows what came back
        return ""
    if got.shape != expected.shape or got.ndim == 0:
        return ""
    gap = np.abs(got - expected) - rtol * np.abs(expected)
    gap = np.where(np.isnan(gap), np.inf, gap)
    idx = np.unravel_index(int(np.argmax(gap)), gap.shape)
    index = idx[0] if len(idx) == 1 else tuple(int(i) for i in idx)
    return f"largest difference at index {index}: expected {fmt(expected[idx])}, got {fmt(got[idx])}"


# --------------------------------------------------------------- checking


@dataclass
class Failure:
    """One failing case: its message (without mistake names and hint) and what it says about the known mistakes.

    ``order`` ranks the cases: the report shows the failing case of lowest
    order (the smallest input, the earliest step).  ``matches`` maps a
    catalogued mistake to whether the output matched that mistake's answer on
    this case (only mistakes whose answer could be computed; an answer equal to
    the right one counts as *not* matched, since that mistake would have passed
    the case).  ``known_mistakes`` lists mistakes the test established for this
    case by its own means.  ``refutes_all``: the failure is of a kind no
    catalogued mistake produces (a wrong shape, a non-numeric answer), so it
    rules every name out.
    """

    order: float
    message: str
    hint: str = ""
    matches: dict[str, bool] = field(default_factory=dict)
    known_mistakes: list[str] = field(default_factory=list)
    refutes_all: bool = False


def explained_by(failures: list[Failure]) -> list[str]:
    """The catalogued mistakes that explain *every* failing case (catalog order).

    A mistake is named only when it explains the failure: it matched at least
    one failing case (or the test named it there), and no failing case refutes
    it, i.e. on every failing case where its answer is known the output matched
    that answer.  A case on which two mistakes give the same answer cannot tell
    them apart; a second failing case that separates them decides.  So the
    off-by-one that drops the last reward is not called "reward of step t left
    out of G_t" because the two coincide on a one-step episode: on a longer
    episode the output does not match the latter.
    """
    if not failures or any(f.refutes_all for f in failures):
        return []
    names = ({n for f in failures for n in f.known_mistakes}
             | {n for f in failures for n, hit in f.matches.items() if hit})
    explained = []
    for name in names:
        refuted = any(f.matches.get(name) is False and name not in f.known_mistakes for f in failures)
        if not refuted:
            explained.append(name)
    order = list(catalog.catalog())
    return sorted(explained, key=lambda n: order.index(n) if n in order else len(order))


def case_matches(got: Any, mistaken_answers: dict[str, Any] | None, expected: Any, *, atol: float = 1e-9,
                 rtol: float = 1e-7) -> dict[str, bool]:
    """``{name: did got match that mistake's answer}`` for one case (None answers left out; see Failure)."""
    out = {}
    for name, value in (mistaken_answers or {}).items():
        if value is None:
            continue
        try:
            out[name] = bool(is_close(got, value, atol, rtol) and not is_close(value, expected, atol, rtol))
        except (TypeError, ValueError):
            continue
    return out


@dataclass
class Cases:
    """The cases of one grading test of ``function``: each compared, one report about the smallest failing one.

    ``function`` names what is tested ("bellman_expectation_backup"), as the
    report's first words.  The known mistake the report names is one that
    explains every failing case of the test (:func:`explained_by`), not
    merely the smallest one.
    """

    function: str
    failures: list[Failure] = field(default_factory=list, init=False)
    n_cases: int = field(default=0, init=False)

    def compare(self, case: str, got: Any, expected: Any, *, order: float = 0, atol: float = 1e-8,
                rtol: float = 1e-8, hint: str = "", mistaken_answers: dict[str, Any] | None = None,
                shape: tuple[int, ...] | None = None, output: str = "the result", detail: str = "") -> bool:
        """Record whether ``got`` matches ``expected`` (within ``atol + rtol |expected|``); True if it does.

        ``case`` describes the inputs ("policy_evaluation(mdp=..., tol=1e-10)");
        ``output`` names what is compared ("V after the call"); ``shape`` the
        shape the answer must have (default: the expected one's);
        ``mistaken_answers`` maps mistake names (keys of
        ``mistakes.catalog()``) to the answer that mistake gives on this case;
        ``detail``: more lines for the report if the case fails (e.g. the
        episode where a sample-based answer first goes wrong).
        """
        self.n_cases += 1
        expected_arr = np.asarray(expected, dtype=float)
        shape = expected_arr.shape if shape is None else shape
        try:
            got_arr = as_array(got, shape, f"{self.function}: {output}")
        except AssertionError as error:
            message = f"case {case}:\n  {error}" + (f"\n  {detail}" if detail else "")
            self.failures.append(Failure(order, message, refutes_all=True))
            return False
        if is_close(got_arr, expected_arr, atol, rtol):
            return True
        self.fail(case, got_arr, expected_arr, order=order, atol=atol, rtol=rtol, hint=hint,
                  mistaken_answers=mistaken_answers, output=output, detail=detail)
        return False

    def fail(self, case: str, got: Any, expected: Any, *, order: float = 0, atol: float = 1e-8, rtol: float = 1e-8,
             hint: str = "", mistaken_answers: dict[str, Any] | None = None, output: str = "the result",
             detail: str = "", known_mistakes: list[str] | None = None) -> None:
        """Record a failing case whose answer ``got`` differs from ``expected`` (the test compared them itself)."""
        lines = [f"case {case}:",
                 f"  expected {output}: {fmt(expected)}",
                 f"  got:      {fmt(got)}"]
        where = where_differs(got, expected, atol, rtol)
        if where:
            lines.append(f"  {where}")
        if detail:
            lines.append(f"  {detail}")
        matches = case_matches(got, mistaken_answers, expected, atol=max(atol, 1e-9), rtol=max(rtol, 1e-7))
        self.failures.append(Failure(order, "\n".join(lines), hint=hint, matches=matches,
                                     known_mistakes=list(known_mistakes or [])))

    def add(self, message: str, order: float = 0, *, hint: str = "", matches: dict[str, bool] | None = None,
            known_mistakes: list[str] | None = None) -> None:
        """Record a failure whose message the test wrote itself (``matches``/``known_mistakes`` as in Failure)."""
        self.n_cases += 1
        self.failures.append(Failure(order, message, hint=hint, matches=dict(matches or {}),
                                     known_mistakes=list(known_mistakes or [])))

    def replace_failures(self, case: str, got: Any, expected: Any, **fail_arguments: Any) -> None:
        """Report this one failure instead of those recorded so far: a finer diagnosis of the same wrong answer.

        E.g. a sample-based function whose final answer is wrong, shown at the
        first episode where it leaves the reference
        (``grading_cases.first_diverging_prefix``).  Arguments as :meth:`fail`.
        """
        self.failures.clear()
        self.fail(case, got, expected, **fail_arguments)

    def report(self) -> str | None:
        """The feedback for the smallest failing case (None if nothing failed)."""
        if not self.failures:
            return None
        names = explained_by(self.failures)
        # Show the smallest case that separates the named mistake(s) from the other known ones
        # (on a case where two mistakes coincide, the student could not tell which one it is).
        hits = lambda f: {n for n, hit in f.matches.items() if hit} | set(f.known_mistakes)
        separating = [f for f in self.failures if names and hits(f) and hits(f) <= set(names)]
        smallest = min(separating or self.failures, key=lambda f: f.order)
        lines = [smallest.message] + catalog.describe(names)
        if smallest.hint and not names:
            lines.append(f"  hint: {smallest.hint}")
        total = max(self.n_cases, len(self.failures))
        which = ("the smallest failing case" if smallest.order <= min(f.order for f in self.failures)
                 else "the smallest failing case that tells the known mistakes apart")
        head = (f"{self.function}: {len(self.failures)} of {total} case(s) wrong; {which}:"
                if total > 1 else f"{self.function} is wrong:")
        return head + "\n" + "\n".join(lines)

    def done(self) -> None:
        """Raise the report as an AssertionError if any case failed."""
        message = self.report()
        if message is not None:
            raise AssertionError(message)


def assert_close(got: Any, expected: Any, *, function: str, case: str, **compare_arguments: Any) -> None:
    """One case: an AssertionError with the teaching message unless ``got`` matches ``expected``.

    For a test parametrized over its cases (``pytest.mark.parametrize``);
    arguments as :meth:`Cases.compare`.
    """
    cases = Cases(function)
    cases.compare(case, got, expected, **compare_arguments)
    cases.done()


def matching_mistakes(got: Any, mistaken_answers: dict[str, Any], expected: Any, *, atol: float = 1e-9,
                      rtol: float = 1e-7) -> list[str]:
    """Names of the catalogued mistakes whose answer ``got`` matches (and the right answer does not)."""
    if is_close(got, expected, atol, rtol):
        return []
    return [name for name, hit in case_matches(got, mistaken_answers, expected, atol=atol, rtol=rtol).items() if hit]


def first_divergence(expected_steps: list, got_steps: list, atol: float = 1e-8, rtol: float = 1e-8) -> int | None:
    """Index of the first step whose values differ (None if all agree)."""
    for i, (e, g) in enumerate(zip(expected_steps, got_steps)):
        try:
            if not is_close(g, e, atol, rtol):
                return i
        except (TypeError, ValueError):
            return i
    if len(expected_steps) != len(got_steps):
        return min(len(expected_steps), len(got_steps))
    return None


def check_env_trace(trace, function: str, num_episodes: int | None = None,
                    max_episode_steps: int | None = None) -> None:
    """Fail (naming the mistake) if episodes were reset with a seed, counted wrong, or run past the time limit.

    ``trace`` is ``proxy.last_call.env_trace``: ``(seed, steps)`` per reset,
    the first entry being the harness's own ``reset(seed=...)`` before the call,
    each later one a reset made by the student's code (seed None when plain).
    With ``max_episode_steps`` (the env's time limit), an episode with more
    steps than that was not ended when the env said truncated.
    """
    if not trace:
        return
    episodes = [_trace_entry(e) for e in trace][1:]
    seeded = [i for i, (seed, _) in enumerate(episodes) if seed is not None]
    if seeded:
        i = seeded[0]
        raise AssertionError(
            f"{function}: episode {i} started with env.reset(seed={episodes[i][0]!r})\n"
            + "\n".join(catalog.describe(["reset_with_seed"])))
    if num_episodes is not None and len(episodes) != num_episodes:
        raise AssertionError(
            f"{function}: asked for {num_episodes} episode(s), your code called env.reset() "
            f"{len(episodes)} time(s) (each episode starts with exactly one plain env.reset())")
    if max_episode_steps is not None:
        long = [(i, steps) for i, (_, steps) in enumerate(episodes) if steps > max_episode_steps]
        if long:
            i, steps = long[0]
            raise AssertionError(
                f"{function}: episode {i + 1} took {steps} steps, but the env has a time limit of {max_episode_steps} "
                f"steps: at step {max_episode_steps} it returned truncated=True and the episode was over\n"
                + "\n".join(catalog.describe(["episode_not_ended_at_truncation"])))


def _trace_entry(entry) -> tuple[Any, int]:
    if isinstance(entry, dict):
        return entry.get("seed"), int(entry.get("steps", 0))
    seed, steps = entry[0], entry[1]
    return seed, int(steps)


# ------------------------------------------- expected data of visible tests

#: The prefix of a test file's functions that build a visible test's expected data.
EXPECTED_PREFIX = "expected_"


def data_key(test_module: ModuleType | str, test_name: str) -> str:
    """The key of ``test_name``'s data in expected.json: ``"td::test_td0_update_fixed"``.

    ``test_module``: the test file's module (or its file name) ``test_<m>.py``.
    """
    filename = test_module if isinstance(test_module, str) else str(test_module.__file__)
    stem = Path(filename).stem
    return f"{stem[len('test_'):] if stem.startswith('test_') else stem}::{test_name}"


def expected_builders(test_module: ModuleType) -> dict[str, Callable[[], Any]]:
    """``{data key: builder}`` of a test file's ``expected_<test name>()`` functions (none in a public copy)."""
    return {data_key(test_module, name[len(EXPECTED_PREFIX):]): function
            for name, function in sorted(vars(test_module).items())
            if name.startswith(EXPECTED_PREFIX + "test") and callable(function)}


def expected_for(test_module: ModuleType, test_name: str) -> Any:
    """The expected data of the visible test ``test_name``: the committed data where it is current, else live.

    The builder is ``expected_<test_name>()`` in the test file's oracle region:
    present in the course repository and the Gradescope bundle, cut from every
    public copy, which reads ``autograder/data/expected.json`` instead.  Where
    the builder is present, the committed data is used when it was computed
    from exactly these sources (``committed_data_is_current``: the same
    hashes of the test file and of every module the builders import, the same
    library versions), else the builder runs.
    """
    builder = getattr(test_module, EXPECTED_PREFIX + test_name, None)
    key = data_key(test_module, test_name)
    if builder is not None:
        if committed_data_is_current(str(test_module.__file__)):
            data = _committed_data()
            if key in data:
                return decode(data[key])
        return builder()
    if expected_builders(test_module):  # the file has its oracle region, but no builder for this test
        raise LookupError(f"{key}: the test asks for expected_data but its file has no "
                          f"{EXPECTED_PREFIX}{test_name}() in its oracle region")
    data = _committed_data()
    if key not in data:
        raise LookupError(f"no expected data for {key} in {DATA_FILE.name} (regenerate it: "
                          "course-rl build)")
    return decode(data[key])


def committed_data_is_current(test_file: str) -> bool:
    """Whether expected.json's entries of ``test_file`` were computed from the sources loaded here.

    True when expected_sources.json records this test file's hash, the hash
    of every module the builders imported (as this process would import
    them), and the library versions it records are the ones installed.
    """
    recorded = _recorded_sources()
    prefix = Path(test_file).stem[len("test_"):]
    try:
        return (_shared_sources_are_current()
                and recorded["tests"].get(prefix) == source_hash(test_file))
    except (KeyError, TypeError, AttributeError, OSError):
        return False


@functools.lru_cache(maxsize=1)
def _recorded_sources() -> dict[str, Any]:
    try:
        with open(SOURCES_FILE) as handle:
            recorded = json.load(handle)
    except (OSError, ValueError):
        return {}
    return recorded if isinstance(recorded, dict) else {}


@functools.lru_cache(maxsize=1)
def _shared_sources_are_current() -> bool:
    """The versions and the non-test modules' hashes of expected_sources.json, checked once per process."""
    import importlib.util
    import sys

    recorded = _recorded_sources()
    try:
        if recorded["versions"] != library_versions():
            return False
        for name, digest in recorded["modules"].items():
            loaded = sys.modules.get(name)
            origin = getattr(loaded, "__file__", None) if loaded is not None else None
            if origin is None:  # not imported yet here: where it would be imported from
                spec = importlib.util.find_spec(name)
                origin = spec.origin if spec is not None else None
            if origin is None or source_hash(origin) != digest:
                return False
    except (KeyError, TypeError, AttributeError, OSError, ImportError, ValueError):
        return False
    return True


def source_hash(path: str | Path) -> str:
    """The hash expected_sources.json records per source file (sha256 of its bytes, 16 hex digits)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def library_versions() -> dict[str, str]:
    """The versions of the libraries the builders' answers could depend on (random streams, env tables)."""
    import gymnasium

    return {"numpy": np.__version__, "gymnasium": gymnasium.__version__}


@functools.lru_cache(maxsize=1)
def _committed_data() -> dict[str, Any]:
    """autograder/data/expected.json, read once per process (a read-only file that ships with the grader)."""
    with open(DATA_FILE) as handle:
        return json.load(handle)


def encode(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [encode(v) for v in value]
    return value


def decode(value: Any) -> Any:
    if isinstance(value, dict):
        if "__array__" in value:
            return np.array(value["__array__"], dtype=value["dtype"])
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    return value
