"""FrozenLake 4x4 and 8x8, built from Gymnasium's own transition tables."""

from __future__ import annotations

import numpy as np

from course_rl.envs.ascii_grid import ACTION_ARROWS, ACTION_NAMES, flag
from course_rl.mdp import GridLayout, TabularMDP


def _frozen_lake(map_name: str, gamma: float, is_slippery: bool, name: str) -> TabularMDP:
    from gymnasium.envs.toy_text.frozen_lake import FrozenLakeEnv

    env = FrozenLakeEnv(map_name=map_name, is_slippery=flag(is_slippery, "is_slippery"))
    desc = np.asarray(env.desc).astype(str).tolist()  # a bytes array (annotated list[str]) as 1-character strings
    n_rows, n_cols = len(desc), len(desc[0])
    cells = tuple((r, c) for r in range(n_rows) for c in range(n_cols))
    labels = {(r, c): desc[r][c] for r, c in cells if desc[r][c] != "F"}
    return TabularMDP.from_gymnasium(
        env, gamma, name=name,
        grid=GridLayout(n_rows=n_rows, n_cols=n_cols, cells=cells, labels=labels),
        state_names=[f"({r},{c})" for r, c in cells], action_names=ACTION_NAMES,
        action_arrows=ACTION_ARROWS,
    )


_SPEC = """

    ## Description
    Cross a frozen lake from S to the goal G without falling into a hole H;
    the ice is slippery.  Built from Gymnasium's own ``FrozenLake-v1``
    tables (``TabularMDP.from_gymnasium``), so it is the same MDP.

    ## States
    The cells in row-major order, state = n_cols * row + col (Gymnasium's
    numbering).  Holes and the goal are terminal (V = 0).

    ## Actions
    ``0 left, 1 down, 2 right, 3 up``.

    ## Dynamics
    Slippery (``is_slippery=True``): the agent moves in the chosen direction
    or in one of the two perpendicular directions, each with probability
    1/3; moves off the grid leave it in place.  ``is_slippery=False``:
    deterministic moves.

    ## Rewards
    +1 on entering G, 0 otherwise.

    ## Start, episode end, discount
    Start at S (top left); the episode ends in a hole or at the goal.
    ``gamma = 0.99`` by default (pass ``gamma=`` to ``make_mdp``).

    ## Source
    Gymnasium, ``toy_text/frozen_lake.py`` (``FrozenLake-v1``).
"""


def frozen_lake_4x4(*, gamma: float = 0.99, is_slippery: bool = True) -> TabularMDP:
    return _frozen_lake("4x4", gamma, is_slippery, "FrozenLake4x4-v0")


def frozen_lake_8x8(*, gamma: float = 0.99, is_slippery: bool = True) -> TabularMDP:
    return _frozen_lake("8x8", gamma, is_slippery, "FrozenLake8x8-v0")


frozen_lake_4x4.__doc__ = """FrozenLake 4x4 (slippery), the same MDP as Gymnasium's FrozenLake-v1.

    Gymnasium's map ``"4x4"``::

        S F F F
        F H F H
        F F F H
        H F F G

    Time limit (gymnasium.make): 100 steps, as Gymnasium's FrozenLake-v1.""" + _SPEC
frozen_lake_8x8.__doc__ = """FrozenLake 8x8 (slippery), the same MDP as Gymnasium's FrozenLake8x8-v1.

    Gymnasium's map ``"8x8"`` (10 holes).

    Time limit (gymnasium.make): 200 steps, as Gymnasium's FrozenLake8x8-v1.""" + _SPEC
