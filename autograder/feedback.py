"""Assertion helpers whose messages teach: smallest failing case, expected vs got, hint, named mistake.

A test collects its cases with a :class:`Checker`; each ``compare`` records a
failure instead of stopping, and ``done()`` raises one ``AssertionError``
about the *smallest* failing case (cases carry a size), saying how many
failed, what was expected, what came back, where they differ, a hint, and the
name of a catalogued mistake (``autograder.mistakes``) whose answer the
student's output matches.

For sequential updates, :func:`first_divergence` finds the first step at
which a student's values leave the reference.

Expected values of *visible* tests go through :func:`expected`: computed by
``autograder.oracle`` when it is present (a checkout, the grader bundle), read
from ``autograder/data/expected.json`` when it is not (the student handout,
which ships no oracle).  ``autograder/data/make_expected.py`` writes that file.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autograder import mistakes as catalog

DATA_FILE = Path(__file__).resolve().parent / "data" / "expected.json"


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
    got = np.asarray(got, dtype=float)
    expected = np.asarray(expected, dtype=float)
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
    size: float
    message: str


@dataclass
class Checker:
    """Collects failures over many cases and reports the smallest one.

    ``what`` names the function under test ("bellman_expectation_backup").
    """

    what: str
    failures: list[Failure] = field(default_factory=list)
    n_cases: int = 0

    def compare(self, case: str, got: Any, expected: Any, *, size: float = 0, atol: float = 1e-8,
                rtol: float = 1e-8, hint: str = "", candidates: dict[str, Any] | None = None,
                shape: tuple[int, ...] | None = None, output_name: str = "the result") -> bool:
        """Record whether ``got`` matches ``expected``; on a mismatch, build the feedback.

        ``candidates`` maps mistake names (keys of ``mistakes.CATALOG``) to
        the answer that mistake would give on this case.
        """
        self.n_cases += 1
        expected_arr = np.asarray(expected, dtype=float)
        shape = expected_arr.shape if shape is None else shape
        try:
            got_arr = as_array(got, shape, f"{self.what}: {output_name}")
        except AssertionError as error:
            self.failures.append(Failure(size, f"case {case}:\n  {error}"))
            return False
        if is_close(got_arr, expected_arr, atol, rtol):
            return True
        self.fail(case, got_arr, expected_arr, size=size, atol=atol, rtol=rtol, hint=hint,
                  candidates=candidates, output_name=output_name)
        return False

    def fail(self, case: str, got: Any, expected: Any, *, size: float = 0, atol: float = 1e-8, rtol: float = 1e-8,
             hint: str = "", candidates: dict[str, Any] | None = None, output_name: str = "the result",
             detail: str = "", named: list[str] | None = None) -> None:
        lines = [f"case {case}:",
                 f"  expected {output_name}: {fmt(expected)}",
                 f"  got:      {fmt(got)}"]
        where = where_differs(got, expected, atol, rtol)
        if where:
            lines.append(f"  {where}")
        if detail:
            lines.append(f"  {detail}")
        named = list(named or []) + catalog.match(got, candidates or {}, expected, atol=max(atol, 1e-9),
                                                  rtol=max(rtol, 1e-7))
        lines.extend(catalog.describe(named))
        if hint and not named:
            lines.append(f"  hint: {hint}")
        self.failures.append(Failure(size, "\n".join(lines)))

    def add(self, message: str, size: float = 0) -> None:
        """Record a failure whose message the test wrote itself."""
        self.n_cases += 1
        self.failures.append(Failure(size, message))

    def done(self) -> None:
        if not self.failures:
            return
        smallest = min(self.failures, key=lambda f: f.size)
        total = max(self.n_cases, len(self.failures))
        head = (f"{self.what}: {len(self.failures)} of {total} case(s) wrong; the smallest failing case:"
                if total > 1 else f"{self.what} is wrong:")
        raise AssertionError(head + "\n" + smallest.message)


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


def check_env_trace(trace, function: str, num_episodes: int | None = None) -> None:
    """Fail (naming the mistake) if episodes were reset with a seed, or counted wrong.

    ``trace`` is ``proxy.last_call.env_trace``: ``(seed, steps)`` per reset,
    the first entry being the harness's own ``reset(seed=...)`` before the call,
    each later one a reset made by the student's code (seed None when plain).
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


def _trace_entry(entry) -> tuple[Any, int]:
    if isinstance(entry, dict):
        return entry.get("seed"), int(entry.get("steps", 0))
    seed, steps = entry[0], entry[1]
    return seed, int(steps)


# ------------------------------------------- expected data of visible tests

_REGISTRY: dict[str, Callable[[], Any]] = {}


def expectation(key: str):
    """Register a zero-argument function computing (with the oracle) the data of a visible test."""
    def decorator(function):
        _REGISTRY[key] = function
        return function
    return decorator


def oracle_available() -> bool:
    try:
        import autograder.oracle  # noqa: F401
    except ImportError:
        return False
    return True


def expected(key: str) -> Any:
    """The registered data for ``key``: live from the oracle, else from the committed file."""
    if oracle_available():
        return _REGISTRY[key]()
    with open(DATA_FILE) as handle:
        return decode(json.load(handle)[key])


def registry() -> dict[str, Callable[[], Any]]:
    return dict(_REGISTRY)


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
