"""What the demos share: the loaded implementation, the environments, stepping, progress, errors.

A demo computes nothing that an exercise asks for.  Every number that an
exercise defines (a backup, a value function, a greedy policy, an update...)
comes from the *loaded implementation* (``solutions/``, ``exercises/`` or a
student's folder, see ``course_rl.impl``) through :class:`Implementation`; the
demo only schedules the calls, measures errors and draws the results.

A demo shows what is written.  Each thing it shows that needs the student's
code (a method, a greedy path, a final policy...) runs as a *part*
(:meth:`Session.part`): a part whose code is not written yet (a stub, a
missing file or function) or fails (an exception, an answer of the wrong
shape) is left out with one line saying why, and the demo goes on to the
others, prints its summary of what it could show and writes its plot.  The
exit status (:meth:`Session.exit_status`) is 0 when everything not shown is
merely not written yet and something was shown; 1 when some code failed
(each failure repeated on stderr) or nothing could be shown at all.  A demo
calls only the functions of the exercise modules it shows.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

from course_rl import impl, textviz


class DemoError(Exception):
    """A problem the user can fix, reported as one line on stderr (exit 1)."""


@dataclass(frozen=True)
class NotShown:
    """A part of a demo left out: ``what`` (e.g. "MC"), the one-line ``reason``, and whether the code ``failed``.

    ``failed`` is False when the code is merely not written yet
    (``impl.NotImplementedYet``), True for an exception, a failed import or a
    wrong answer.
    """

    what: str
    reason: str
    failed: bool


class Part:
    """``with session.part("MC") as mc: ...``: run one part; if the code is not there or fails, say so and go on.

    Catches ``impl.ImplementationError`` and ``DemoError`` only (a bug of the
    demo itself still raises); afterwards ``mc.ok`` says whether the part ran.
    """

    def __init__(self, session: Session, what: str, note: str | None = None) -> None:
        self.session, self.what, self.note, self.ok = session, what, note, True

    def __enter__(self) -> Part:
        return self

    def __exit__(self, kind, error, traceback) -> bool:
        if error is None:
            self.session.shown += 1
            return False
        if isinstance(error, (impl.ImplementationError, DemoError)):
            self.ok = False
            self.session.leave_out(self.what, error, self.note)
            return True
        return False


def fail(message: str):
    """``error`` for a demo's checks at run time (the CLI passes ``parser.error`` before)."""
    raise DemoError(message)


class Implementation:
    """The exercise modules of one source, loaded on first use.

    ``Implementation("exercises").module("dp").policy_evaluation(mdp, pi)`` calls
    the student's function through ``course_rl.impl.call``, so a stub that is
    not written yet raises ``NotImplementedYet`` with the one-line message
    "policy_evaluation in exercises/dp.py is not implemented yet".
    """

    def __init__(self, source: str | None) -> None:
        self.source = source
        self.folder = impl.resolve_source(source)  # ImplementationError if missing
        self._modules: dict[str, _Module] = {}

    def module(self, name: str) -> _Module:
        """The module ``name`` (loaded on its first call, so a missing or broken file fails that call)."""
        if name not in self._modules:
            self._modules[name] = _Module(self.folder, name)
        return self._modules[name]

    def describe(self) -> str:
        """The folder, as a user would name it (``solutions/``, ``exercises/``, a path, relative when below here)."""
        from pathlib import Path

        for name in ("solutions", "exercises"):
            if self.folder == (impl.PROJECT_ROOT / name).resolve():
                return f"{name}/"
        try:
            return f"{self.folder.relative_to(Path.cwd().resolve())}/"
        except ValueError:
            return str(self.folder)


class _Module:
    """Attribute access returns a caller that goes through ``impl.call``.

    The file is imported on the first call, not before: a demo part that
    needs a module which is missing or does not import fails alone (see
    :class:`Part`), and the other parts still run.
    """

    def __init__(self, folder, name: str) -> None:
        self._folder, self._name = folder, name
        self._label = impl.display_path(folder, name)
        self._loaded: Any = None
        self._load_error: impl.ImplementationError | None = None

    def _load(self):
        if self._loaded is None:
            if self._load_error is not None:  # tried before: the same one line, without importing again
                raise self._load_error
            try:
                self._loaded = impl.load_module(self._folder, self._name)
            except impl.ImplementationError as error:
                self._load_error = error
                raise
        return self._loaded

    def __getattr__(self, function: str):
        if function.startswith("_"):
            raise AttributeError(function)

        def caller(*args, **kwargs):
            module = self._load()
            try:
                return impl.call(module, function, *args, source_label=self._label, **kwargs)
            except impl.ImplementationError:
                raise
            except Exception as error:  # the implementation's own failure: one line naming where
                raise DemoError(f"{function} in {self._label} raised {type(error).__name__}: {error}"
                                f"{_where(error, module)}") from None

        caller.__name__ = function
        return caller


def _where(error: BaseException, module) -> str:
    """`` (at dp.py line 42)``: the last line of the implementation's file in the traceback."""
    source = getattr(module, "__file__", None)
    line = None
    frame = error.__traceback__
    while frame is not None:
        if frame.tb_frame.f_code.co_filename == source:
            line = frame.tb_lineno
        frame = frame.tb_next
    return f" (at line {line})" if line is not None else ""


# ------------------------------------------------------------- environments
def catalog_names() -> list[str]:
    from course_rl import envs

    return list(envs.names())


def normalise_env_name(name: str) -> str:
    """``"course_rl/CliffWalking-v0"`` or ``"CliffWalking-v0"`` -> ``"CliffWalking-v0"``."""
    return name.split("/", 1)[1] if name.startswith("course_rl/") else name


def make_mdp(name: str, gamma: float | None = None):
    """The catalog model ``name``, with its discount replaced by ``gamma`` if given."""
    from course_rl import envs

    mdp = envs.make_mdp(normalise_env_name(name))
    return mdp if gamma is None else mdp.with_gamma(gamma)


def make_env(mdp, name: str | None, seed: int | None):
    """A simulator of ``mdp`` with the catalog's time limit for ``name``, reset with ``seed``.

    The env is seeded once here (``env.reset(seed=seed)``); the exercise code
    then starts each episode with a plain ``env.reset()``, as the contract says.
    """
    from gymnasium.wrappers import TimeLimit

    from course_rl import envs
    from course_rl.env import TabularEnv

    max_steps = 1000
    if name is not None and normalise_env_name(name) in envs.names():
        max_steps = envs.max_episode_steps(normalise_env_name(name))
    env = TimeLimit(TabularEnv(mdp), max_episode_steps=max_steps)
    env.reset(seed=seed)
    return env


def check_catalog_mdp(args, error, gamma: float | None = None):
    """The ``--env`` model with ``gamma`` (default ``args.gamma``), or a one-line usage error via ``error``."""
    gamma = getattr(args, "gamma", None) if gamma is None else gamma
    try:
        return make_mdp(args.env, gamma)
    except ValueError as problem:
        error(f"--gamma {gamma:g} on {normalise_env_name(args.env)}: {problem}")


def episodic_mdp(args, error, demo: str, why: str):
    """The ``--env`` model if it has terminal states (episodes can end), else a one-line usage error."""
    mdp = check_catalog_mdp(args, error)
    if not np.any(mdp.terminal):
        error(f"demo {demo} needs an episodic model (terminal states): {normalise_env_name(args.env)} has none, "
              f"so {why}")
    return mdp


def episodes_end_surely(mdp, policy) -> bool:
    """Whether every episode under ``policy`` ends (reaches a terminal state) with probability 1.

    In a finite chain that holds iff a terminal state can be reached from every
    state along transitions of positive probability under pi (a graph search on
    P_pi, not an evaluation).  It is what makes V_pi finite with gamma = 1, and
    what a Monte Carlo return needs.
    """
    P_pi = np.einsum("sa,sat->st", np.asarray(policy, dtype=float), mdp.P) > 0
    reaches = np.asarray(mdp.terminal, dtype=bool).copy()
    while True:
        grown = reaches | (P_pi & reaches[None, :]).any(axis=1)
        if (grown == reaches).all():
            return bool(reaches.all())
        reaches = grown


def contraction(mdp, policy) -> float:
    """rho = gamma * (spectral radius of P_pi on the non-terminal states): what a sweep multiplies an error by."""
    live = ~np.asarray(mdp.terminal, dtype=bool)
    if not live.any():
        return 0.0
    P_pi = np.einsum("sa,sat->st", np.asarray(policy, dtype=float), mdp.P)[np.ix_(live, live)]
    return mdp.gamma * float(np.max(np.abs(np.linalg.eigvals(P_pi))))


def sweeps_to_converge(mdp, policy, tol: float = 1e-10) -> float:
    """About how many sweeps V_k+1 = r_pi + gamma P_pi V_k from V_0 = 0 take until no state changes by ``tol``.

    Sweep k changes V by (gamma P_pi)^(k-1) r_pi (on the non-terminal states),
    which for large k is about c rho^(k-1) v: rho the dominant eigenvalue of
    gamma P_pi (``contraction``), v its eigenvector and c the share of r_pi
    along it (from the left eigenvector u: c = u.r_pi / u.v).  Hence about
    log(tol / (|c| max|v|)) / log(rho) sweeps (``inf`` when rho >= 1).  A model
    property, for refusing hopeless runs and for warning of slow ones (on
    cliff walking under the uniform policy, within 1% of the real counts,
    about 133,000 sweeps at tol 1e-8 and 160,000 at 1e-10).
    """
    live = ~np.asarray(mdp.terminal, dtype=bool)
    policy = np.asarray(policy, dtype=float)
    r_pi = np.sum(policy * mdp.R, axis=1)[live]
    if not live.any() or np.max(np.abs(r_pi)) < tol:
        return 1.0
    rho = contraction(mdp, policy)
    if rho >= 1.0 - 1e-12:
        return float("inf")
    if rho == 0:
        return 1.0
    gamma_P_pi = mdp.gamma * np.einsum("sa,sat->st", policy, mdp.P)[np.ix_(live, live)]
    values, right = np.linalg.eig(gamma_P_pi)
    left_values, left = np.linalg.eig(gamma_P_pi.T)
    v, u = right[:, np.argmax(np.abs(values))], left[:, np.argmax(np.abs(left_values))]
    size = abs(u @ r_pi) / abs(u @ v) * np.max(np.abs(v)) if abs(u @ v) > 1e-12 else 0.0
    if not size > tol:  # r_pi (almost) without a component along v: its own size is the bound
        size = float(np.max(np.abs(r_pi)))
    return float(max(1.0, 1.0 + np.log(tol / size) / np.log(rho)))


def share_cut_by_time_limit(mdp, policy, max_steps: int) -> float:
    """P(an episode from ``mdp.initial`` under pi has not ended after ``max_steps`` steps).

    The state distribution d_{t+1} = d_t P_pi with the mass on terminal states
    removed; what is left after ``max_steps`` steps is the chance the time limit
    cuts the episode (then a Monte Carlo return is a truncated sum: biased).
    """
    P_pi = np.einsum("sa,sat->st", np.asarray(policy, dtype=float), mdp.P)
    live = ~np.asarray(mdp.terminal, dtype=bool)
    d = np.asarray(mdp.initial, dtype=float) * live
    for _ in range(max_steps):
        d = (d @ P_pi) * live
    return float(d.sum())


def time_limit(name: str) -> int:
    """The catalog's episode time limit for ``name`` (what ``make_env`` wraps the env with)."""
    from course_rl import envs

    return int(envs.max_episode_steps(normalise_env_name(name)))


def agent_rng(seed: int | None) -> np.random.Generator:
    """The agent's generator for ``--seed seed``: ``np.random.default_rng([seed, 1])``.

    Why not ``default_rng(seed)``: Gymnasium seeds ``env.np_random`` exactly
    that way, so with one seed for both the agent's draws and the env's draws
    would be the *same* stream, and actions would be correlated with outcomes
    (on the policy-evaluation example this biases MC and TD by ~0.15).  The
    entropy ``[seed, 1]`` gives an independent stream, still fixed by ``seed``.
    """
    return np.random.default_rng(None if seed is None else [seed, 1])


# ------------------------------------------------------------------ errors
def rms_and_max(estimate: np.ndarray, exact: np.ndarray, mask: np.ndarray | None = None) -> tuple[float, float]:
    """RMS and max of |estimate - exact| over the states in ``mask`` (default: all)."""
    diff = np.abs(np.asarray(estimate, dtype=float) - np.asarray(exact, dtype=float))
    if mask is not None:
        diff = diff[mask]
    if diff.size == 0:
        return 0.0, 0.0
    return float(np.sqrt(np.mean(diff**2))), float(diff.max())


def checkpoints(total: int, start: int = 1) -> list[int]:
    """Episode counts 1, 3, 10, 30, 100, ... below ``total``, then ``total`` (a log scale)."""
    points, base = [], 1
    while True:
        for factor in (1, 3):
            n = base * factor
            if start <= n < total:
                points.append(n)
        if base * 3 >= total:
            break
        base *= 10
    return points + [total]


def block_edges(episodes: int, blocks: int = 5) -> list[int]:
    """Episode boundaries 0 = e_0 < e_1 < ... < e_k = episodes of (at most) ``blocks`` equal blocks."""
    size = max(1, episodes // blocks)
    return list(range(0, episodes, size))[:blocks] + [episodes]


def block_table(first_header: str, curves: dict[str, np.ndarray], edges: list[int]) -> list[str]:
    """A table row per ``curves[label]`` (runs, episodes): the mean return in each block of episodes."""
    from course_rl import textviz

    blocks = list(zip(edges[:-1], edges[1:]))
    headers = [first_header] + [f"ep {a + 1}-{b}" for a, b in blocks]
    rows = [[label] + [f"{runs[:, a:b].mean():.1f}" for a, b in blocks] for label, runs in curves.items()]
    return textviz.table(headers, rows)


# ------------------------------------------------------------- the session
#: Seconds a demo runs before it starts showing progress (quick runs stay quiet).
PROGRESS_AFTER = 1.0

@dataclass
class Session:
    """Where a demo writes, and the ``--step`` pauses.

    With ``step`` on, :meth:`pause` waits for Enter on ``stdin``; at the end of
    input (Ctrl-D, or no terminal) stepping stops and the demo runs to the end.
    Progress of long runs goes to ``err`` (overwritten in place on a terminal).
    """

    out: IO[str] = field(default_factory=lambda: sys.stdout)
    err: IO[str] = field(default_factory=lambda: sys.stderr)
    stdin: IO[str] = field(default_factory=lambda: sys.stdin)
    step: bool = False
    #: The parts left out so far, and how many parts ran (see :meth:`part`).
    not_shown: list = field(default_factory=list)
    shown: int = 0
    _progress_open: bool = False
    _started: float = field(default_factory=time.monotonic)

    def print(self, *lines: Any) -> None:
        self.end_progress()
        for line in lines:
            if isinstance(line, (list, tuple)):
                for sub in line:
                    self.out.write(f"{sub}\n")
            else:
                self.out.write(f"{line}\n")
        self.out.flush()

    def part(self, what: str, note: str | None = None) -> Part:
        """A context in which one part of the demo runs (see :class:`Part`); ``note``: printed if it is left out."""
        return Part(self, what, note)

    def leave_out(self, what: str, error: BaseException, note: str | None = None) -> None:
        """Record and print, in one line, that ``what`` is not shown and why (then ``note``, if given)."""
        entry = NotShown(what, str(error), failed=not isinstance(error, impl.NotImplementedYet))
        self.not_shown.append(entry)
        self.print(f"{what} not shown: {entry.reason}", *([note] if note else []), "")

    def exit_status(self) -> int:
        """0, or 1 with the reasons on stderr: some code failed, or nothing at all could be shown."""
        failures = [entry for entry in self.not_shown if entry.failed]
        if failures:
            for entry in failures:
                self.err.write(f"{entry.reason}\n")
        elif self.not_shown and not self.shown:
            self.err.write(f"{self.not_shown[0].reason}\n")
        else:
            return 0
        self.err.flush()
        return 1

    def pause(self, what: str = "next step") -> None:
        if not self.step:
            return
        self.err.write(f"  [Enter: {what}; Ctrl-D: run to the end] ")
        self.err.flush()
        line = self.stdin.readline()
        if line == "":  # end of input: stop stepping, finish without pauses
            self.step = False
            self.err.write("\n")

    def progress(self, message: str, phase: object = None) -> None:
        """One progress message; on a terminal it overwrites the previous one.

        Nothing is shown during the first ``PROGRESS_AFTER`` seconds of the demo,
        so a quick run stays quiet.  Off a terminal (a log, a pipe) only the
        first message shown of each ``phase`` is written.
        """
        if time.monotonic() - self._started < PROGRESS_AFTER:
            return
        if _is_tty(self.err):
            self.err.write("\r" + message[:79].ljust(79))
            self._progress_open = True
        elif phase is None or phase != getattr(self, "_last_phase", object()):
            self.err.write(message + "\n")
            self._last_phase = phase
        self.err.flush()

    def end_progress(self) -> None:
        if self._progress_open:
            self.err.write("\r" + " " * 79 + "\r")
            self.err.flush()
            self._progress_open = False


def print_header(session: Session, title: str, implementation: Implementation, *lines: str) -> None:
    """The demo's title rule, whose code runs, and the lines that say what it computes."""
    session.print(textviz.rule(title), f"Implementation: {implementation.describe()}", *lines, "")


def _is_tty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def plural(n: int, noun: str) -> str:
    """``"1 episode"``, ``"3 episodes"``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def format_error(value: float) -> str:
    """An error for a table: fixed point while readable, scientific when tiny."""
    if value == 0.0:
        return "0"
    if abs(value) < 1e-3:
        return f"{value:.1e}"
    return f"{value:.4f}"


def value_and_policy(result, mdp, function: str) -> tuple[np.ndarray, np.ndarray]:
    """A solver's ``(V, policy)`` as float arrays of shapes (S,) and (S, A), or a one-line DemoError."""
    try:
        V, policy = result
        V, policy = np.asarray(V, dtype=float), np.asarray(policy, dtype=float)
    except (TypeError, ValueError):
        raise DemoError(f"{function} returned {type(result).__name__}; expected (V, policy) arrays") from None
    if V.shape != (mdp.n_states,) or policy.shape != (mdp.n_states, mdp.n_actions):
        raise DemoError(f"{function} returned shapes {V.shape}, {policy.shape}; expected "
                        f"({mdp.n_states},), ({mdp.n_states}, {mdp.n_actions})")
    return V, policy
