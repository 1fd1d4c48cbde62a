"""``TabularEnv``: a real ``gymnasium.Env`` that simulates any ``TabularMDP``.

Observation and action spaces are ``Discrete(S)`` and ``Discrete(A)``.

* ``reset(seed=None)`` draws s_0 ~ ``mdp.initial``; ``info = {"prob": p(s_0)}``.
* ``step(a)`` draws s' ~ p(.|s, a), pays ``outcome_rewards[s, a, s']`` (or
  ``r(s, a)`` when the model has none), and returns
  ``(s', reward, terminated, truncated=False, info)`` with ``terminated`` True on
  entering a terminal state and ``info = {"prob": p(s'|s, a)}``.  Time limits
  come from Gymnasium's ``TimeLimit`` wrapper (``gymnasium.make`` adds it from
  each catalog entry's ``max_episode_steps``).
* All randomness comes from ``self.np_random``, seeded by ``reset(seed=...)``.

A step is a table lookup and one categorical sample: the cumulative transition
table is precomputed, and a uniform draw is located in it by a search on a
row of at most S numbers (a Python list, so no numpy scalar overhead).  A
transition or start with a single possible outcome consumes no random draw.
``benchmarks/bench_env_step.py`` compares a step with Gymnasium's own envs.
"""

from __future__ import annotations

import operator
from bisect import bisect_right
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from course_rl.mdp import TabularMDP


class TabularEnv(gym.Env):
    """Simulator of a ``TabularMDP``; see the module docstring."""

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, mdp: TabularMDP, render_mode: str | None = None) -> None:
        if not isinstance(mdp, TabularMDP):
            raise TypeError(f"TabularEnv needs a TabularMDP; got {type(mdp).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; choose from {self.metadata['render_modes']} or None"
            )
        self.mdp = mdp
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(mdp.n_states)
        self.action_space = spaces.Discrete(mdp.n_actions)
        # Precomputed tables, one row per (s, a) at flat index k = s * A + a,
        # over the outcomes with p > 0 only: cumulative probabilities (for a
        # bisect on a uniform draw), next states, rewards, probabilities.  Plain
        # Python lists and floats: indexing them is several times cheaper than
        # numpy scalar indexing, and a step is ~10 list lookups.
        rewards = mdp.reward_table()
        self._outcomes: list[tuple[list[float], list[int], list[float], list[float]]] = []
        for s in range(mdp.n_states):
            for a in range(mdp.n_actions):
                nexts = np.flatnonzero(mdp.P[s, a])
                probs = mdp.P[s, a, nexts]
                cumulative = np.cumsum(probs)
                cumulative[-1] = 1.0  # guard: a draw u < 1 always lands inside the row
                self._outcomes.append((
                    cumulative.tolist(), nexts.tolist(),
                    rewards[s, a, nexts].astype(float).tolist(), probs.astype(float).tolist(),
                ))
        self._n_actions = mdp.n_actions
        self._terminal = mdp.terminal.tolist()
        starts = np.flatnonzero(mdp.initial)
        initial_cumulative = np.cumsum(mdp.initial[starts])
        initial_cumulative[-1] = 1.0
        self._initial = (initial_cumulative.tolist(), starts.tolist(), mdp.initial[starts].astype(float).tolist())
        self.s: int | None = None
        self.last_action: int | None = None

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        cumulative, starts, probs = self._initial
        # One categorical draw (none needed when the start is certain).
        i = 0 if len(starts) == 1 else bisect_right(cumulative, self.np_random.random())
        self.s = starts[i]
        self.last_action = None
        return self.s, {"prob": probs[i]}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        s = self.s
        if s is None:
            raise RuntimeError("call reset() before step()")
        try:
            a = action if action.__class__ is int else operator.index(action)
        except TypeError:
            raise ValueError(f"action must be an integer in Discrete({self._n_actions}); got {action!r}") from None
        if not 0 <= a < self._n_actions:
            raise ValueError(f"action {action!r} is not in Discrete({self._n_actions})")
        cumulative, nexts, rewards, probs = self._outcomes[s * self._n_actions + a]
        # One categorical sample: bisect a uniform draw into the cumulative row
        # (no draw at all for a deterministic transition).  ``self.np_random``
        # is Gymnasium's property; after reset() it is the ``_np_random`` below.
        i = 0 if len(nexts) == 1 else bisect_right(cumulative, (self._np_random or self.np_random).random())
        s_next = nexts[i]
        self.s = s_next
        self.last_action = a
        return s_next, rewards[i], self._terminal[s_next], False, {"prob": probs[i]}

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='ansi' or 'rgb_array'")
            return None
        if self.render_mode == "ansi":
            return render_text(self.mdp, self.s, self.last_action)
        return render_rgb(self.mdp, self.s)


# ---------------------------------------------------------------- rendering
def discrete_sizes(env) -> tuple[int, int]:
    """``(S, A)``, the sizes of a tabular env's ``Discrete`` observation and action spaces.

    For the exercises' env loops (a Q table is ``np.zeros((S, A))``); works on
    any Gymnasium env, wrapped or not, whose two spaces have an ``n``.  Another
    space (a ``Box``: not a tabular env) is a ``ValueError`` naming it.
    """
    try:
        return int(env.observation_space.n), int(env.action_space.n)
    except (AttributeError, TypeError, ValueError):
        spaces_seen = (f"observation_space {getattr(env, 'observation_space', None)!r}, "
                       f"action_space {getattr(env, 'action_space', None)!r}")
        raise ValueError(f"env must have Discrete observation and action spaces (a tabular env); got {spaces_seen}"
                         ) from None


def render_text(mdp: TabularMDP, state: int | None, last_action: int | None = None) -> str:
    """A text picture: the grid with the agent as ``@`` (or a state line without a grid)."""
    lines = []
    if last_action is not None:
        lines.append(f"  ({mdp.action_names[last_action]})")
    if mdp.grid is None:
        lines.append(f"state {state if state is not None else '-'}: "
                     f"{mdp.state_names[state] if state is not None else '(not reset)'}")
        return "\n".join(lines) + "\n"
    grid = mdp.grid
    labels = dict(grid.labels or {})
    for row in range(grid.n_rows):
        chars = []
        for col in range(grid.n_cols):
            s = grid.state_at(row, col)
            if (row, col) in grid.walls or s is None:
                chars.append("#")
            elif s == state:
                chars.append("@")
            else:
                chars.append(labels.get((row, col), "."))
        lines.append("".join(chars))
    return "\n".join(lines) + "\n"


def render_rgb(mdp: TabularMDP, state: int | None, cell_pixels: int = 32) -> np.ndarray:
    """An RGB image (H, W, 3) uint8: cells coloured by kind, the agent as a red square."""
    colours = {"wall": (60, 60, 60), "free": (235, 235, 235), "terminal": (120, 200, 120),
               "H": (70, 110, 200), "X": (70, 110, 200), "C": (150, 100, 60),
               "S": (250, 230, 150), "agent": (220, 40, 40)}
    if mdp.grid is None:  # a row of cells, one per state
        n_rows, n_cols = 1, mdp.n_states
        cells = [(0, s) for s in range(mdp.n_states)]
        walls: frozenset = frozenset()
        labels: dict = {}
    else:
        n_rows, n_cols = mdp.grid.n_rows, mdp.grid.n_cols
        cells, walls, labels = list(mdp.grid.cells), mdp.grid.walls, dict(mdp.grid.labels or {})
    image = np.zeros((n_rows * cell_pixels, n_cols * cell_pixels, 3), dtype=np.uint8)
    image[:] = colours["wall"]

    def fill(row, col, colour, margin=1):
        y0, x0 = row * cell_pixels + margin, col * cell_pixels + margin
        image[y0:y0 + cell_pixels - 2 * margin, x0:x0 + cell_pixels - 2 * margin] = colour

    for s, (row, col) in enumerate(cells):
        if (row, col) in walls:
            continue
        kind = "terminal" if mdp.terminal[s] else "free"
        if labels.get((row, col)) in ("H", "X", "C", "S"):
            kind = labels[(row, col)]
        fill(row, col, colours[kind])
    if state is not None:
        row, col = cells[state]
        fill(row, col, colours["agent"], margin=cell_pixels // 4)
    return image
