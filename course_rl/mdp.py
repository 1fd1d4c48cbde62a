"""The explicit tabular model of a finite Markov decision process.

Notation (the lecture's): states s in {0..S-1}, actions a in {0..A-1},

* ``P[s, a, s'] = p(s' | s, a)``         transition probabilities, shape (S, A, S);
* ``R[s, a]     = r(s, a) = E[r | s, a]`` expected immediate reward, shape (S, A);
* ``gamma``     discount in [0, 1];
* ``terminal``  bool mask (S,) of terminal states;
* ``initial``   start distribution (S,).

Optionally ``outcome_rewards[s, a, s']`` is the reward received on the transition
s --a--> s'.  It is what a simulator pays out (e.g. Gymnasium's tables reward
*arriving* somewhere), and its expectation must equal ``R``:
``R[s, a] = sum_s' P[s, a, s'] * outcome_rewards[s, a, s']``.  Without it, a
transition pays ``R[s, a]`` whatever the outcome.

Terminal states
---------------
A terminal state is absorbing with zero reward: ``P[t, a, t] = 1`` and
``R[t, a] = 0`` for every action.  Hence ``V(t) = 0`` and ``Q(t, a) = 0`` by
definition, for every policy.  This is what lets gamma = 1 be used on episodic
problems: the return is a finite sum because every episode ends.  An episode in
a simulator ends (``terminated=True``) on *entering* a terminal state.

Validation
----------
The constructor checks everything and raises ``ValueError`` naming the problem:
shapes, NaN/negative probabilities, rows of ``P`` that do not sum to 1 (within
``PROB_ATOL`` = 1e-8 per row), non-finite rewards, gamma outside [0, 1], gamma = 1
without terminal states, terminal states that are not absorbing with zero
reward, an initial distribution that is not a distribution.  Rows of ``P`` are
renormalised after the check so that sampling code sees exact distributions.

All arrays are stored as read-only copies: code under test cannot corrupt a
model that is shared with the checks that judge it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Tolerance for probability vectors (rows of P, the initial distribution).
PROB_ATOL = 1e-8
#: Tolerance for ``R == E[outcome_rewards]``.
REWARD_ATOL = 1e-8


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class GridLayout:
    """Where states sit on a rectangular grid, for display only.

    ``cells[s] = (row, col)`` for each state; ``walls`` are (row, col) cells that
    are not states; ``labels`` maps (row, col) to a one-character tag drawn in
    renderings (``"G"`` goal, ``"H"`` hole/pit, ``"S"`` start...).
    """

    n_rows: int
    n_cols: int
    cells: tuple[tuple[int, int], ...]
    walls: frozenset[tuple[int, int]] = frozenset()
    labels: Mapping[tuple[int, int], str] | None = None

    def state_at(self, row: int, col: int) -> int | None:
        for s, cell in enumerate(self.cells):
            if cell == (row, col):
                return s
        return None


class TabularMDP:
    """A finite MDP given by its tables; see the module docstring for the math.

    Parameters
    ----------
    P : array (S, A, S)
        ``P[s, a, s'] = p(s'|s, a)``.
    R : array (S, A)
        Expected immediate reward ``r(s, a)``.
    gamma : float in [0, 1]
    terminal : bool array (S,), optional
        Terminal (absorbing, zero-reward) states. Default: none.
    initial : array (S,), optional
        Start distribution. Default: uniform over non-terminal states.
    outcome_rewards : array (S, A, S), optional
        Reward of each outcome, used when sampling; must average to ``R``.
    state_names, action_names : sequences of str, optional
    grid : GridLayout, optional
        For display (text grids, heatmaps, arrows).
    action_arrows : sequence of str, optional
        One glyph per action for drawing policies (e.g. ``"←↓→↑"``).
    name : str, optional
    """

    def __init__(
        self,
        P: Any,
        R: Any,
        gamma: float,
        terminal: Any = None,
        initial: Any = None,
        *,
        outcome_rewards: Any = None,
        state_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
        grid: GridLayout | None = None,
        action_arrows: Sequence[str] | None = None,
        name: str = "TabularMDP",
    ) -> None:
        P = _as_float_array(P, "P")
        if P.ndim != 3 or P.shape[0] != P.shape[2] or P.shape[0] == 0 or P.shape[1] == 0:
            raise ValueError(f"P must have shape (S, A, S) with S, A >= 1; got shape {P.shape}")
        n_states, n_actions = P.shape[0], P.shape[1]
        if np.isnan(P).any():
            s, a, s2 = np.argwhere(np.isnan(P))[0]
            raise ValueError(f"P contains NaN (first at P[{s}, {a}, {s2}])")
        if (P < 0).any():
            s, a, s2 = np.argwhere(P < 0)[0]
            raise ValueError(f"P has a negative probability: P[{s}, {a}, {s2}] = {P[s, a, s2]}")
        row_sums = P.sum(axis=2)
        bad = np.abs(row_sums - 1.0) > PROB_ATOL
        if bad.any():
            s, a = np.argwhere(bad)[0]
            raise ValueError(
                f"P[{s}, {a}, :] sums to {float(row_sums[s, a])!r}, not 1 (tolerance {PROB_ATOL}); "
                f"{int(bad.sum())} row(s) of P are not probability distributions"
            )
        P = P / row_sums[:, :, None]

        R = _as_float_array(R, "R")
        if R.shape != (n_states, n_actions):
            raise ValueError(f"R must have shape (S, A) = {(n_states, n_actions)}; got {R.shape}")
        if not np.isfinite(R).all():
            s, a = np.argwhere(~np.isfinite(R))[0]
            raise ValueError(f"R must be finite; R[{s}, {a}] = {R[s, a]}")

        if outcome_rewards is not None:
            outcome_rewards = _as_float_array(outcome_rewards, "outcome_rewards")
            if outcome_rewards.shape != P.shape:
                raise ValueError(
                    f"outcome_rewards must have the shape of P {P.shape}; got {outcome_rewards.shape}"
                )
            if not np.isfinite(outcome_rewards).all():
                raise ValueError("outcome_rewards must be finite")
            expected = (P * outcome_rewards).sum(axis=2)
            gap = np.abs(expected - R)
            if (gap > REWARD_ATOL * np.maximum(1.0, np.abs(R))).any():
                s, a = np.unravel_index(int(np.argmax(gap)), gap.shape)
                raise ValueError(
                    f"R[{s}, {a}] = {float(R[s, a])!r} is not the expectation of outcome_rewards "
                    f"over P[{s}, {a}, :] (which is {float(expected[s, a])!r})"
                )

        try:
            gamma = float(gamma)
        except (TypeError, ValueError):
            raise ValueError(f"gamma must be a number in [0, 1]; got {gamma!r}") from None
        if not (0.0 <= gamma <= 1.0):
            raise ValueError(f"gamma must be in [0, 1]; got {gamma}")

        if terminal is None:
            terminal = np.zeros(n_states, dtype=bool)
        else:
            terminal = np.asarray(terminal)
            if terminal.shape != (n_states,):
                raise ValueError(f"terminal must be a bool mask of shape ({n_states},); got {terminal.shape}")
            if terminal.dtype != bool:
                if not np.isin(terminal, (0, 1)).all():
                    raise ValueError("terminal must be a bool mask (True/False or 0/1 entries)")
                terminal = terminal.astype(bool)
        for t in np.flatnonzero(terminal):
            if not np.allclose(P[t, :, t], 1.0, atol=PROB_ATOL):
                raise ValueError(
                    f"terminal state {t} is not absorbing: P[{t}, a, {t}] must be 1 for every action"
                )
            if not np.all(R[t] == 0.0):
                raise ValueError(f"terminal state {t} must have zero reward: R[{t}] = {R[t].tolist()}")
            if outcome_rewards is not None and not np.all(outcome_rewards[t, :, t] == 0.0):
                raise ValueError(f"terminal state {t} must have zero outcome reward")
        if gamma == 1.0 and not terminal.any():
            raise ValueError(
                "gamma = 1 needs terminal states (an undiscounted return is only finite "
                "when episodes end); use gamma < 1 or mark terminal states"
            )

        if initial is None:
            if terminal.all():
                raise ValueError("every state is terminal: there is nowhere to start")
            initial = (~terminal).astype(float)
            initial /= initial.sum()
        else:
            initial = _as_float_array(initial, "initial")
            if initial.shape != (n_states,):
                raise ValueError(f"initial must have shape ({n_states},); got {initial.shape}")
            if np.isnan(initial).any() or (initial < 0).any():
                raise ValueError("initial must be non-negative with no NaN")
            if abs(initial.sum() - 1.0) > PROB_ATOL:
                raise ValueError(f"initial must sum to 1 (tolerance {PROB_ATOL}); it sums to {float(initial.sum())!r}")
            initial = initial / initial.sum()

        for label, names, count in (("state_names", state_names, n_states), ("action_names", action_names, n_actions),
                                    ("action_arrows", action_arrows, n_actions)):
            if names is None:
                continue
            # A plain string is only a shorthand for glyphs ("←↓→↑"); names need one string each.
            if isinstance(names, str) and label != "action_arrows" or not hasattr(names, "__len__"):
                raise ValueError(f"{label} must be a sequence of {count} strings; got {names!r}")
            if len(names) != count:
                raise ValueError(f"{label} must have {count} entries; got {len(names)}")
        if grid is not None and not isinstance(grid, GridLayout):
            raise ValueError(f"grid must be a course_rl.GridLayout; got {type(grid).__name__}")
        if grid is not None and len(grid.cells) != n_states:
            raise ValueError(f"grid must place all {n_states} states; it places {len(grid.cells)}")

        self.P = _readonly(P)
        self.R = _readonly(R)
        self.outcome_rewards = None if outcome_rewards is None else _readonly(outcome_rewards)
        self.gamma = gamma
        self.terminal = _readonly(terminal)
        self.initial = _readonly(initial)
        self.n_states = n_states
        self.n_actions = n_actions
        self.state_names = tuple(state_names) if state_names is not None else tuple(str(s) for s in range(n_states))
        self.action_names = (
            tuple(action_names) if action_names is not None else tuple(str(a) for a in range(n_actions))
        )
        self.action_arrows = tuple(action_arrows) if action_arrows is not None else None
        self.grid = grid
        self.name = name

    # ------------------------------------------------------------------ helpers
    def with_gamma(self, gamma: float) -> TabularMDP:
        """The same MDP with another discount."""
        return TabularMDP(
            self.P, self.R, gamma, self.terminal, self.initial,
            outcome_rewards=self.outcome_rewards, state_names=self.state_names,
            action_names=self.action_names, grid=self.grid,
            action_arrows=self.action_arrows, name=self.name,
        )

    def reward_table(self) -> np.ndarray:
        """Reward of each outcome (S, A, S): ``outcome_rewards``, or ``R`` broadcast."""
        if self.outcome_rewards is not None:
            return self.outcome_rewards
        table = np.broadcast_to(self.R[:, :, None], self.P.shape).copy()
        table.setflags(write=False)
        return table

    def __repr__(self) -> str:
        return (
            f"TabularMDP(name={self.name!r}, n_states={self.n_states}, n_actions={self.n_actions}, "
            f"gamma={self.gamma}, terminal={np.flatnonzero(self.terminal).tolist()})"
        )

    # ------------------------------------------------------------ construction
    @classmethod
    def from_gymnasium(cls, env: Any, gamma: float, *, name: str | None = None, **kwargs: Any) -> TabularMDP:
        """Build the model from an env exposing Gymnasium's ``env.unwrapped.P``.

        ``P[s][a]`` is a list of ``(prob, next_state, reward, terminated)``
        tuples (FrozenLake, CliffWalking, Taxi).  Duplicate outcomes are merged
        (probabilities added; their rewards averaged with those weights).  Any
        state that a transition flagged ``terminated`` enters is made terminal:
        absorbing with zero reward, whatever Gymnasium's own table says there
        (its CliffWalking goal row is not absorbing, but an episode never takes it).
        """
        base = getattr(env, "unwrapped", env)
        table = getattr(base, "P", None)
        if not isinstance(table, (dict, list)) or len(table) == 0:
            raise ValueError(
                f"{type(base).__name__} has no transition table env.unwrapped.P "
                "(a dict or list: P[s][a] = [(prob, next_state, reward, terminated), ...])"
            )
        n_states = len(table)
        n_actions = len(table[0])
        P = np.zeros((n_states, n_actions, n_states))
        reward_mass = np.zeros((n_states, n_actions, n_states))  # sum of prob * reward per outcome
        terminal = np.zeros(n_states, dtype=bool)
        for s in range(n_states):
            if len(table[s]) != n_actions:
                raise ValueError(f"P[{s}] has {len(table[s])} actions, P[0] has {n_actions}")
            for a in range(n_actions):
                for outcome in table[s][a]:
                    prob, s_next, reward, done = outcome[:4]
                    P[s, a, s_next] += prob
                    reward_mass[s, a, s_next] += prob * reward
                    if done:
                        terminal[s_next] = True
        with np.errstate(invalid="ignore", divide="ignore"):
            outcome_rewards = np.where(P > 0, reward_mass / np.where(P > 0, P, 1.0), 0.0)
        for t in np.flatnonzero(terminal):
            P[t] = 0.0
            P[t, :, t] = 1.0
            outcome_rewards[t] = 0.0
        R = (P * outcome_rewards).sum(axis=2)
        initial = getattr(base, "initial_state_distrib", None)
        if initial is None:
            initial = getattr(base, "initial_state_distribution", None)
        return cls(
            P, R, gamma, terminal, initial, outcome_rewards=outcome_rewards,
            name=name or type(base).__name__, **kwargs,
        )


def _as_float_array(value: Any, name: str) -> np.ndarray:
    if np.iscomplexobj(value):  # numpy would drop the imaginary part with a mere warning
        raise ValueError(f"{name} must be an array of real numbers; got complex entries")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of numbers ({error})") from None
    return array
