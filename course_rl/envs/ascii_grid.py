"""Grid worlds from an ASCII map: the one place where grid dynamics are written.

Every grid entry of the catalog that has ordinary grid moves (our
reconstruction of the lecture's policy-evaluation example, Sutton & Barto's
5x5 and 4x4 grid worlds) is built here, and instructors can build their own
with :func:`gridworld_from_ascii`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from course_rl.mdp import GridLayout, TabularMDP

#: Action order, as in Gymnasium's FrozenLake: 0 left, 1 down, 2 right, 3 up.
ACTION_NAMES = ("left", "down", "right", "up")
ACTION_ARROWS = ("←", "↓", "→", "↑")
#: (d_row, d_col) of each action.
MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))

FREE_CHARS = ".F"  # "F" is FrozenLake's spelling of a free (frozen) cell
START_CHAR = "S"
GOAL_CHAR = "G"
PIT_CHARS = "HX"
WALL_CHAR = "#"
_KNOWN = FREE_CHARS + START_CHAR + GOAL_CHAR + PIT_CHARS + WALL_CHAR


def finite_number(value: Any, label: str) -> float:
    """``value`` as a float, or a ValueError naming ``label`` (None, text, NaN and infinities refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{label} must be a number; got {value!r}")
    if not np.isfinite(float(value)):
        raise ValueError(f"{label} must be finite; got {value}")
    return float(value)


def flag(value: Any, label: str) -> bool:
    """``value`` if it is a bool, else a ValueError (a string such as "no" would be silently true)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{label} must be True or False; got {value!r}")
    return bool(value)


def gridworld_from_ascii(
    text: str,
    *,
    slip: float = 0.0,
    step_reward: float = 0.0,
    goal_reward: float = 1.0,
    pit_reward: float = -1.0,
    bump_reward: float | None = None,
    gamma: float = 0.9,
    teleports: Mapping[str, tuple[str, float]] | None = None,
    uniform_start: bool = False,
    require_goal: bool = True,
    name: str = "AsciiGridworld",
) -> TabularMDP:
    """Build a grid-world ``TabularMDP`` from an ASCII map.

    Map
    ---
    One line per grid row, one character per cell (leading/trailing blank
    lines and indentation are ignored, so a triple-quoted string works)::

        S   start cell (several S: the start is uniform over them)
        .   free cell (F is accepted too, FrozenLake's spelling)
        #   wall: not a state; moving into it is a bump
        G   goal: terminal
        H   pit (X too): terminal
        any other letter: only as a key or target of ``teleports``

    States
    ------
    The non-wall cells in row-major order: state ``s`` sits at
    ``mdp.grid.cells[s] = (row, col)``.  G, H and X cells are terminal
    (absorbing, zero reward, V = 0).

    Actions
    -------
    ``0 left, 1 down, 2 right, 3 up`` (Gymnasium's FrozenLake order).

    Dynamics
    --------
    The agent moves in the chosen direction with probability ``1 - slip`` and
    in each of the two perpendicular directions with probability ``slip / 2``
    (FrozenLake's slippery ice is ``slip = 2/3``).  A move off the grid or into
    a wall leaves the agent where it is (a *bump*).  From a teleport cell
    ``X`` with ``teleports={"X": ("y", r)}`` every action moves the agent to
    the (unique) cell ``y`` with reward ``r`` (Sutton & Barto's A -> A').

    Rewards
    -------
    Paid on arrival: entering G pays ``goal_reward``, entering a pit
    ``pit_reward``, a bump ``bump_reward`` (default: ``step_reward``), any
    other move ``step_reward``.  The expected reward is
    ``r(s, a) = sum_s' p(s'|s, a) * reward(s, a, s')``.

    Start and episode end
    ---------------------
    Uniform over the S cells (or, with ``uniform_start=True``, over all
    non-terminal cells).  An episode ends on entering G, H or X.  With
    ``require_goal=False`` a map may have no goal (a continuing task: then use
    gamma < 1 and a time limit).

    Raises
    ------
    ValueError
        for a bad map (empty, ragged rows, an unknown character with its
        position, no start, no goal, bad teleports) or bad parameters.
    """
    if not isinstance(text, str):
        raise ValueError(f"the map must be a string; got {type(text).__name__}")
    rows = [line.strip() for line in text.strip("\n").splitlines()]
    while rows and not rows[0]:
        rows.pop(0)
    while rows and not rows[-1]:
        rows.pop()
    if not rows:
        raise ValueError("the map is empty")
    n_cols = len(rows[0])
    for r, line in enumerate(rows):
        if len(line) != n_cols:
            raise ValueError(
                f"ragged map: row {r} has {len(line)} cells but row 0 has {n_cols}; "
                "every row must have the same length"
            )
    is_number = isinstance(slip, (int, float, np.integer, np.floating)) and not isinstance(slip, (bool, np.bool_))
    if not (is_number and 0.0 <= float(slip) <= 1.0):  # NaN fails the comparison too
        raise ValueError(f"slip must be a probability in [0, 1]; got {slip!r}")
    slip = float(slip)
    step_reward = finite_number(step_reward, "step_reward")
    goal_reward = finite_number(goal_reward, "goal_reward")
    pit_reward = finite_number(pit_reward, "pit_reward")
    bump_reward = step_reward if bump_reward is None else finite_number(bump_reward, "bump_reward")

    if teleports is not None and not isinstance(teleports, Mapping):
        raise ValueError(f"teleports must be a mapping {{source_char: (target_char, reward)}}; got {teleports!r}")
    teleports = dict(teleports or {})
    uniform_start, require_goal = flag(uniform_start, "uniform_start"), flag(require_goal, "require_goal")
    teleport_letters: set[str] = set()
    for source, pair in teleports.items():
        if not (isinstance(source, str) and len(source) == 1 and source not in _KNOWN):
            raise ValueError(
                f"teleport source {source!r} must be one character other than {' '.join(_KNOWN)}"
            )
        if not (isinstance(pair, tuple) and len(pair) == 2 and isinstance(pair[0], str)
                and len(pair[0]) == 1):
            raise ValueError(f"teleports[{source!r}] must be (target_char, reward); got {pair!r}")
        teleport_letters.update((source, pair[0]))

    for r, line in enumerate(rows):
        for c, char in enumerate(line):
            if char not in _KNOWN and char not in teleport_letters:
                raise ValueError(
                    f"unknown character {char!r} at row {r}, column {c}; use "
                    f"S (start) . (free) # (wall) G (goal) H/X (pit), or a letter named in teleports"
                )

    cells = [(r, c) for r, line in enumerate(rows) for c, ch in enumerate(line) if ch != WALL_CHAR]
    if not cells:
        raise ValueError("the map has only walls: there are no states")
    index = {cell: s for s, cell in enumerate(cells)}
    char_of = [rows[r][c] for r, c in cells]
    n_states, n_actions = len(cells), len(MOVES)

    terminal = np.array([ch == GOAL_CHAR or ch in PIT_CHARS for ch in char_of])
    if require_goal and GOAL_CHAR not in char_of:
        raise ValueError("the map has no goal 'G' (pass require_goal=False for a continuing task)")
    starts = [s for s, ch in enumerate(char_of) if ch == START_CHAR]
    if uniform_start:
        starts = [s for s in range(n_states) if not terminal[s]]
        if not starts:
            raise ValueError("every cell of the map is terminal: there is nowhere to start")
    elif not starts:
        raise ValueError("the map has no start 'S' (or pass uniform_start=True)")

    jump: dict[int, tuple[int, float]] = {}
    for source, (target, reward) in teleports.items():
        sources = [s for s, ch in enumerate(char_of) if ch == source]
        targets = [s for s, ch in enumerate(char_of) if ch == target]
        if not sources:
            raise ValueError(f"teleport source {source!r} does not appear in the map")
        if len(targets) != 1:
            raise ValueError(f"teleport target {target!r} must appear exactly once in the map; "
                             f"it appears {len(targets)} times")
        reward = finite_number(reward, f"the teleport reward for {source!r}")
        for s in sources:
            jump[s] = (targets[0], reward)

    P = np.zeros((n_states, n_actions, n_states))
    rewards = np.zeros((n_states, n_actions, n_states))
    for s, (r, c) in enumerate(cells):
        if terminal[s]:
            P[s, :, s] = 1.0  # absorbing, zero reward
            continue
        if s in jump:
            s_target, reward = jump[s]
            P[s, :, s_target] = 1.0
            rewards[s, :, s_target] = reward
            continue
        for a in range(n_actions):
            # intended direction, then the two perpendicular ones
            for direction, prob in ((a, 1.0 - slip), ((a + 1) % 4, slip / 2), ((a - 1) % 4, slip / 2)):
                if prob == 0.0:
                    continue
                dr, dc = MOVES[direction]
                s_next = index.get((r + dr, c + dc))
                if s_next is None:  # off the grid or a wall
                    s_next, reward = s, bump_reward
                elif char_of[s_next] == GOAL_CHAR:
                    reward = goal_reward
                elif char_of[s_next] in PIT_CHARS:
                    reward = pit_reward
                else:
                    reward = step_reward
                # Two directions reaching the same s' are both bumps (same reward).
                P[s, a, s_next] += prob
                rewards[s, a, s_next] = reward
    R = (P * rewards).sum(axis=2)
    initial = np.zeros(n_states)
    initial[starts] = 1.0 / len(starts)

    labels = {cell: ch for cell, ch in zip(cells, char_of) if ch not in FREE_CHARS}
    grid = GridLayout(
        n_rows=len(rows), n_cols=n_cols, cells=tuple(cells),
        walls=frozenset((r, c) for r, line in enumerate(rows) for c, ch in enumerate(line) if ch == WALL_CHAR),
        labels=labels,
    )
    return TabularMDP(
        P, R, gamma, terminal, initial, outcome_rewards=rewards,
        state_names=[f"({r},{c})" for r, c in cells], action_names=ACTION_NAMES,
        action_arrows=ACTION_ARROWS, grid=grid, name=name,
    )
