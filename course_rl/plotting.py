"""Pictures of value functions, policies and learning curves (matplotlib, headless).

Every function returns a ``matplotlib.figure.Figure`` and, given ``path=``,
also writes it as a PNG.  Figures are made with ``matplotlib.figure.Figure``
directly, not through ``pyplot``: no global figure registry, no backend
switch (saving uses matplotlib's Agg renderer), so the functions work the
same in a script, a test, a headless CI box and a notebook (``display(fig)``).

matplotlib is imported on first use only: ``import course_rl`` stays cheap.

* ``value_heatmap(mdp, V)``: V_pi(s) (or any per-state numbers) on the grid,
  numbers written in; a row of cells for MDPs without a grid.
* ``policy_arrows(mdp, policy)``: pi(a|s) as arrows, each as long as its
  probability; glyphs for non-directional actions.
* ``learning_curves({label: runs})``: mean over seeds and a band
  (standard deviation, standard error or min-max), several labelled curves.
* ``error_curves({label: errors})``: error against iterations/episodes,
  log scale by default (e.g. max_s |V_k(s) - V_pi(s)|).
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

import numpy as np

from course_rl.mdp import TabularMDP

#: Unit vectors (dx, dy) in plot coordinates (y up) of the arrow glyphs the catalog uses.
_ARROW_VECTORS = {"←": (-1.0, 0.0), "→": (1.0, 0.0), "↑": (0.0, 1.0), "↓": (0.0, -1.0)}


def _figure(figsize: tuple[float, float]):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, dpi=100, layout="constrained")


def _finish(fig, path: str | os.PathLike | None):
    if path is not None:
        fig.savefig(os.fspath(path), format="png")
    return fig


def _cells(mdp: TabularMDP):
    """(n_rows, n_cols, cells, walls, labels) of the grid, or one row of states."""
    if mdp.grid is None:
        return 1, mdp.n_states, [(0, s) for s in range(mdp.n_states)], frozenset(), {}
    grid = mdp.grid
    return grid.n_rows, grid.n_cols, list(grid.cells), grid.walls, dict(grid.labels or {})


def _state_values(values: Any, mdp: TabularMDP, name: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of numbers of shape (S,) ({error})") from None
    if array.shape != (mdp.n_states,):
        raise ValueError(f"{name} must have shape (S,) = ({mdp.n_states},); got {array.shape}")
    return array


def _format(fmt: str, value: float) -> str:
    text = fmt.format(value)
    # "-0.00" for a value that rounds to zero (e.g. -1e-17 from a solve) reads as a bug.
    if text.startswith("-") and text.strip("-0.") == "":
        text = text[1:]
    return text


def _draw_grid_lines(ax, n_rows: int, n_cols: int) -> None:
    ax.set_xticks(np.arange(-0.5, n_cols, 1.0), minor=True)
    ax.set_yticks(np.arange(-0.5, n_rows, 1.0), minor=True)
    ax.grid(which="minor", color="white", linewidth=2)
    ax.tick_params(which="both", length=0)


def value_heatmap(
    mdp: TabularMDP,
    V: Any,
    *,
    title: str | None = None,
    fmt: str = "{:.2f}",
    cmap: str = "RdYlGn",
    path: str | os.PathLike | None = None,
):
    """A heatmap of ``V`` (shape (S,)) on ``mdp.grid``, each cell's number written in.

    Walls are dark grey; cells with a label (G, H, S, ...) show it in a
    corner.  Values of mixed sign get a colour scale centred on 0.  An MDP
    without a grid is drawn as one row of cells named by ``mdp.state_names``.
    """
    values = _state_values(V, mdp, "V")
    n_rows, n_cols, cells, walls, labels = _cells(mdp)
    image = np.full((n_rows, n_cols), np.nan)
    for s, (row, col) in enumerate(cells):
        image[row, col] = values[s]
    finite = values[np.isfinite(values)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if low < 0 < high:  # centre the diverging scale on 0
        low, high = -max(-low, high), max(-low, high)
    if low == high:
        low, high = low - 1.0, high + 1.0

    row_only = mdp.grid is None or n_rows == 1
    fig = _figure((max(3.0, 1.1 * n_cols + 1.5), 2.4 if row_only else 0.9 * n_rows + 0.9))
    ax = fig.add_subplot()
    ax.set_facecolor((0.25, 0.25, 0.25))  # walls and unplaced cells
    mesh = ax.imshow(np.ma.masked_invalid(image), cmap=cmap, vmin=low, vmax=high)
    if not row_only:  # a one-row strip has its numbers written in; a colour bar would be a sliver
        fig.colorbar(mesh, ax=ax, shrink=0.8)
    for s, (row, col) in enumerate(cells):
        level = (values[s] - low) / (high - low) if np.isfinite(values[s]) else 0.5
        colour = "white" if abs(level - 0.5) > 0.38 else "black"
        ax.text(col, row, _format(fmt, values[s]), ha="center", va="center", fontsize=9, color=colour)
        if (row, col) in labels:
            ax.text(col - 0.42, row - 0.42, labels[(row, col)], ha="left", va="top", fontsize=7,
                    color=colour, fontweight="bold")
    _draw_grid_lines(ax, n_rows, n_cols)
    if mdp.grid is None:
        ax.set_xticks(range(n_cols), [str(name) for name in mdp.state_names], rotation=30, ha="right")
        ax.set_yticks([])
    else:
        ax.set_xticks(range(n_cols))
        ax.set_yticks(range(n_rows))
    ax.set_title(title if title is not None else f"{mdp.name}: V(s)")
    return _finish(fig, path)


def policy_arrows(
    mdp: TabularMDP,
    policy: Any,
    *,
    V: Any = None,
    title: str | None = None,
    path: str | os.PathLike | None = None,
):
    """Draw ``policy[s, a] = pi(a|s)`` (shape (S, A)) on the grid.

    With directional actions (``mdp.action_arrows`` among ← ↓ → ↑) each action
    is an arrow from the cell centre as long as its probability; otherwise the
    most probable action's glyph (or name) is written in.  Terminal states get
    no arrows.  ``V`` (optional, shape (S,)) colours the cells underneath.
    """
    from course_rl.policies import validate_policy

    pi = validate_policy(policy, mdp.n_states, mdp.n_actions)
    values = None if V is None else _state_values(V, mdp, "V")
    n_rows, n_cols, cells, walls, labels = _cells(mdp)
    glyphs = list(mdp.action_arrows or mdp.action_names)
    directional = all(glyph in _ARROW_VECTORS for glyph in glyphs)

    fig = _figure((max(3.0, 1.0 * n_cols + 1.0), max(1.6, 0.9 * n_rows + 0.9)))
    ax = fig.add_subplot()
    ax.set_facecolor((0.25, 0.25, 0.25))
    image = np.full((n_rows, n_cols), np.nan)
    for s, (row, col) in enumerate(cells):
        image[row, col] = values[s] if values is not None else (0.75 if mdp.terminal[s] else 0.92)
    if values is not None:
        mesh = ax.imshow(np.ma.masked_invalid(image), cmap="RdYlGn")
        fig.colorbar(mesh, ax=ax, shrink=0.8)
    else:
        ax.imshow(np.ma.masked_invalid(image), cmap="Greys_r", vmin=0.0, vmax=1.0)
    for s, (row, col) in enumerate(cells):
        if (row, col) in labels:
            ax.text(col - 0.42, row - 0.42, labels[(row, col)], ha="left", va="top", fontsize=7,
                    fontweight="bold")
        if mdp.terminal[s]:
            continue
        if directional:
            for a, glyph in enumerate(glyphs):
                if pi[s, a] <= 1e-9:
                    continue
                dx, dy = _ARROW_VECTORS[glyph]
                length = 0.45 * pi[s, a]
                ax.arrow(col, row, dx * length, -dy * length, width=0.02 + 0.03 * pi[s, a],
                         head_width=0.05 + 0.15 * pi[s, a], head_length=0.4 * length,
                         length_includes_head=True, color="black")
        else:
            best = int(np.argmax(pi[s]))
            text = glyphs[best] if pi[s, best] > 0.999 else f"{glyphs[best]}\n{pi[s, best]:.2f}"
            ax.text(col, row, text, ha="center", va="center", fontsize=9)
    _draw_grid_lines(ax, n_rows, n_cols)
    if mdp.grid is None:
        ax.set_xticks(range(n_cols), [str(name) for name in mdp.state_names], rotation=30, ha="right")
        ax.set_yticks([])
    else:
        ax.set_xticks(range(n_cols))
        ax.set_yticks(range(n_rows))
    ax.set_title(title if title is not None else f"{mdp.name}: pi(a|s)")
    return _finish(fig, path)


def _runs(values: Any, label: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"curve {label!r} must be numbers of shape (n_points,) or (n_seeds, n_points) ({error})") from None
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] == 0:
        raise ValueError(f"curve {label!r} must have shape (n_points,) or (n_seeds, n_points); got {array.shape}")
    return array


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` points (shorter at the start)."""
    if window <= 1:
        return y
    cumulative = np.cumsum(np.insert(y, 0, 0.0, axis=-1), axis=-1)
    idx = np.arange(1, y.shape[-1] + 1)
    start = np.maximum(idx - window, 0)
    return (cumulative[..., idx] - cumulative[..., start]) / (idx - start)


def learning_curves(
    curves: Mapping[str, Any],
    *,
    x: Sequence[float] | None = None,
    band: str = "std",
    smooth: int = 1,
    xlabel: str = "episode",
    ylabel: str = "return",
    title: str | None = None,
    logy: bool = False,
    path: str | os.PathLike | None = None,
):
    """Mean over seeds with a band, one labelled line per entry of ``curves``.

    ``curves[label]`` has shape (n_seeds, n_points) (or (n_points,) for a
    single run).  ``band``: ``"std"`` (mean +- one standard deviation over
    seeds), ``"sem"`` (+- one standard error, std / sqrt(n_seeds)),
    ``"minmax"`` (the range over seeds) or ``"none"``.  ``smooth``: a trailing
    moving-average window applied to each run first.  ``x``: the x values
    (default 1..n_points).
    """
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError("curves must be a non-empty mapping {label: array (n_seeds, n_points)}")
    if band not in ("std", "sem", "minmax", "none"):
        raise ValueError(f"band must be 'std', 'sem', 'minmax' or 'none'; got {band!r}")
    if isinstance(smooth, bool) or not isinstance(smooth, (int, np.integer)) or smooth < 1:
        raise ValueError(f"smooth must be a positive integer window; got {smooth!r}")
    fig = _figure((6.4, 4.0))
    ax = fig.add_subplot()
    for label, values in curves.items():
        runs = _smooth(_runs(values, label), int(smooth))
        n_seeds, n_points = runs.shape
        xs = np.arange(1, n_points + 1) if x is None else np.asarray(x, dtype=float)
        if xs.shape != (n_points,):
            raise ValueError(f"x has {xs.shape[0] if xs.ndim else 0} values but curve {label!r} has {n_points} points")
        mean = runs.mean(axis=0)
        (line,) = ax.plot(xs, mean, label=f"{label}" + (f" ({n_seeds} seeds)" if n_seeds > 1 else ""))
        if n_seeds > 1 and band != "none":
            if band == "minmax":
                lower, upper = runs.min(axis=0), runs.max(axis=0)
            else:
                spread = runs.std(axis=0, ddof=1)
                if band == "sem":
                    spread = spread / np.sqrt(n_seeds)
                lower, upper = mean - spread, mean + spread
            ax.fill_between(xs, lower, upper, color=line.get_color(), alpha=0.2, linewidth=0)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return _finish(fig, path)


def error_curves(
    errors: Mapping[str, Any],
    *,
    x: Sequence[float] | None = None,
    xlabel: str = "iteration",
    ylabel: str = "error  max_s |V(s) - V_pi(s)|",
    title: str | None = None,
    logy: bool = True,
    band: str = "std",
    path: str | os.PathLike | None = None,
):
    """Error against iterations (or episodes), one line per method, log scale by default.

    ``errors[label]``: shape (n_points,) or (n_seeds, n_points), e.g. the
    sup-norm error of iterative policy evaluation after each sweep, or the
    RMS error of TD(0) after each episode over several seeds.  With a log
    scale, zero errors are drawn at the bottom of the axis (not dropped).
    """
    if logy:
        cleaned = {}
        for label, values in errors.items():
            runs = _runs(values, label)
            if (runs < 0).any():
                raise ValueError(f"errors {label!r} must be non-negative for a log scale (pass logy=False)")
            positive = runs[runs > 0]
            floor = positive.min() / 10 if positive.size else 1e-16
            cleaned[label] = np.maximum(runs, floor)
        errors = cleaned
    return learning_curves(errors, x=x, band=band, xlabel=xlabel, ylabel=ylabel, title=title,
                           logy=logy, path=path)
