"""Pictures of value functions, policies and learning curves (matplotlib, headless).

Every figure function returns a ``matplotlib.figure.Figure`` and, given
``path=``, also writes it as a PNG.  Figures are made with
``matplotlib.figure.Figure`` directly, not through ``pyplot``: no global figure
registry, no backend switch (saving uses matplotlib's Agg renderer), so the
functions work the same in a script, a test, a headless CI box and a notebook
(``%matplotlib inline`` once, then ``display(fig)``: without the inline backend
IPython shows only the figure's text repr).

matplotlib is imported on first use only: ``import course_rl`` stays cheap.

Figures:

* ``value_heatmap(mdp, V)``: V_pi(s) (or any per-state numbers) on the grid,
  numbers written in; a row of cells for MDPs without a grid.
* ``policy_arrows(mdp, policy)``: pi(a|s) as arrows, each as long as its
  probability; glyphs for non-directional actions.
* ``learning_curves({label: runs})``: mean over seeds and a band
  (standard deviation, standard error or min-max), several labelled curves.
* ``error_curves({label: errors})``: error against iterations/episodes,
  log scale by default (e.g. max_s |V_k(s) - V_pi(s)|).
* ``value_heatmaps(mdp, {title: V})`` and, more generally,
  ``multi_panel(mdp, grids=[ValuePanel | PolicyPanel ...], curves=[CurvePanel ...])``:
  several grids side by side on one colour scale (e.g. V_pi by DP, MC and TD),
  with a row of curve panels underneath (e.g. their errors).

Axes-level drawers, for a layout of your own (``fig, axes = plt.subplots(...)``):
``draw_value_heatmap(ax, mdp, V, vmin=..., vmax=...)``, ``draw_policy_arrows(ax,
mdp, policy)``, ``draw_curves(ax, CurvePanel(...))``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from course_rl.mdp import TabularMDP

if TYPE_CHECKING:  # matplotlib is imported on use, not with this module
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

#: Unit vectors (dx, dy) in plot coordinates (y up) of the arrow glyphs the catalog uses.
_ARROW_VECTORS = {"←": (-1.0, 0.0), "→": (1.0, 0.0), "↑": (0.0, 1.0), "↓": (0.0, -1.0)}
#: Widest a multi-panel figure gets before its grid panels wrap to another row (inches).
_MAX_WIDTH = 15.0
_BANDS = ("std", "sem", "minmax", "none")
_LEGENDS = ("best", "outside", "none")
#: Light grey, hatched: a terminal cell whose value is 0 by definition (its label written in, not "0.00").
_TERMINAL_FACE = (0.86, 0.86, 0.86)
#: Font sizes: numbers in cells, cell labels (S, A...), state names under a strip.
_CELL_FONT, _LABEL_FONT, _TICK_FONT = 9, 8, 9


# ------------------------------------------------------------------ panels
@dataclass(frozen=True)
class ValuePanel:
    """A grid panel of ``multi_panel``: V (shape (S,)) as a heatmap with its numbers."""

    title: str
    V: Any


@dataclass(frozen=True)
class PolicyPanel:
    """A grid panel of ``multi_panel``: pi(a|s) (shape (S, A)) as arrows.

    ``states``: draw arrows only in these states (e.g. a greedy path); default all.
    """

    title: str
    policy: Any
    states: Sequence[int] | None = None


@dataclass(frozen=True)
class CurvePanel:
    """A curve panel: one line per ``curves[label]`` (shape (n_points,) or (n_seeds, n_points)).

    Several seeds are drawn as their mean and a band: ``"std"`` (mean +- one
    standard deviation over seeds), ``"sem"`` (+- one standard error,
    std / sqrt(n_seeds)), ``"minmax"`` (the range) or ``"none"``.  ``smooth``:
    a trailing moving-average window applied to each run first.  ``x``: the x
    values shared by all curves (default 1..n_points).  With ``logy`` values
    must be non-negative; zeros are drawn at the bottom of the axis (a tenth
    of the smallest positive value), not dropped.  ``ylim`` (low, high) clips
    the view (e.g. a cliff's rare -100 episodes).  ``linestyles[label]``
    (``"-"``, ``"--"``, ``":"``...) and ``colors[label]`` (any matplotlib
    colour) tell families of curves apart.  ``legend``: ``"best"`` (inside,
    where it covers the least), ``"outside"`` (right of the axes: for many
    curves with bands, which leave no free corner) or ``"none"`` (e.g. a
    single curve that the title or axis label names).  When
    every curve has the same number of seeds, the legend's title says so once.
    """

    curves: Mapping[str, Any]
    x: Sequence[float] | np.ndarray | None = None
    xlabel: str = "episode"
    ylabel: str = "return"
    title: str | None = None
    band: str = "std"
    smooth: int = 1
    logx: bool = False
    logy: bool = False
    ylim: tuple[float, float] | None = None
    marker: str | None = None
    linestyles: Mapping[str, str] | None = None
    colors: Mapping[str, Any] | None = None
    legend: str = "best"


# ---------------------------------------------------------------- plumbing
def _figure(figsize: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, dpi=100, layout="constrained")


def _finish(fig: Figure, path: str | os.PathLike | None) -> Figure:
    if path is not None:
        fig.savefig(os.fspath(path), format="png")
    return fig


def _cells(mdp: TabularMDP):
    """(n_rows, n_cols, cells, walls, labels) of the grid, or one row of states."""
    if mdp.grid is None:
        return 1, mdp.n_states, [(0, s) for s in range(mdp.n_states)], frozenset(), {}
    grid = mdp.grid
    return grid.n_rows, grid.n_cols, list(grid.cells), grid.walls, dict(grid.labels or {})


#: Inches per character of the state names under a strip (font _TICK_FONT - 1), and per line of them.
_NAME_CHAR, _NAME_LINE = 0.075, 0.16


def _state_name_labels(mdp: TabularMDP) -> tuple[list[str], float, int]:
    """The state names of a grid-less MDP, wrapped at spaces: (labels, cell width in inches, lines).

    Names such as "highway jam (morning)" do not fit a cell on one line, and
    rotated they run into the panel below; wrapped to the longest word, each
    sits under its own cell, which is made wide enough for that word.
    """
    import textwrap

    names = [str(name) for name in mdp.state_names]
    longest_word = max((len(word) for name in names for word in name.split()), default=1)
    wrap = max(8, longest_word)
    labels = [textwrap.fill(name, wrap) for name in names]
    lines = max(label.count("\n") + 1 for label in labels)
    return labels, max(0.62, _NAME_CHAR * wrap + 0.15), lines


def _is_strip(mdp: TabularMDP) -> bool:
    """One row of cells: its numbers are written in, a colour bar would be a sliver."""
    return mdp.grid is None or mdp.grid.n_rows == 1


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


def _auto_format(values: np.ndarray) -> str:
    """Two decimals while the numbers are small, fewer once they would not fit a cell."""
    finite = np.abs(values[np.isfinite(values)])
    largest = float(finite.max()) if finite.size else 0.0
    return "{:.2f}" if largest < 10 else "{:.1f}" if largest < 100 else "{:.0f}"


def value_range(*arrays: Any) -> tuple[float, float]:
    """The colour scale (low, high) shared by ``arrays``: centred on 0 for mixed signs."""
    finite = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays]) if arrays else np.zeros(0)
    finite = finite[np.isfinite(finite)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if low < 0 < high:  # centre the diverging scale on 0
        low, high = -max(-low, high), max(-low, high)
    if low == high:
        low, high = low - 1.0, high + 1.0
    return low, high


def _grid_axes(ax: Axes, mdp: TabularMDP, title: str) -> None:
    """White lines between cells; no row/column indices (they name nothing); a strip's cells carry state names."""
    n_rows, n_cols = _cells(mdp)[:2]
    ax.set_xticks(np.arange(-0.5, n_cols, 1.0), minor=True)
    ax.set_yticks(np.arange(-0.5, n_rows, 1.0), minor=True)
    ax.grid(which="minor", color="white", linewidth=2)
    ax.set_axisbelow(False)  # the white lines over the (hatched) terminal cells too: each cell its own
    ax.tick_params(which="both", length=0, labelleft=False, labelbottom=mdp.grid is None)
    # Major ticks at the cell centres, unlabelled: automatic ones could fall on the cell edges,
    # and matplotlib drops minor ticks (the white lines) where a major tick is.
    ax.set_yticks(range(n_rows))
    if mdp.grid is None:  # a row of states without a layout: name each cell
        ax.set_xticks(range(n_cols), _state_name_labels(mdp)[0], fontsize=_TICK_FONT - 1)
    else:
        ax.set_xticks(range(n_cols))
    ax.set_title(title, fontsize=10)


def _marked_terminal(mdp: TabularMDP, values: np.ndarray) -> np.ndarray:
    """(S,) bool: terminal states drawn as such (grey, hatched, their label) instead of as a number.

    Only where the value is 0, as the conventions make it: a non-zero value on
    a terminal state (a bug, or numbers that are not values) is drawn as a
    number, so that it shows.
    """
    return np.asarray(mdp.terminal, dtype=bool) & (np.abs(values) < 1e-12)


def _draw_terminal_cell(ax, row: int, col: int, label: str | None) -> None:
    from matplotlib.patches import Rectangle

    ax.add_patch(Rectangle((col - 0.5, row - 0.5), 1.0, 1.0, facecolor=_TERMINAL_FACE, edgecolor=(0.6, 0.6, 0.6),
                           hatch="//", linewidth=0))
    ax.text(col, row, label or "end", ha="center", va="center", fontsize=11 if label else _CELL_FONT,
            fontweight="bold", color=(0.25, 0.25, 0.25))


# ------------------------------------------------------- axes-level drawers
def draw_value_heatmap(ax: Axes, mdp: TabularMDP, V: Any, *, vmin: float | None = None, vmax: float | None = None,
                       title: str | None = None, fmt: str | None = None, cmap: str = "RdYlGn") -> AxesImage:
    """Draw ``V`` (shape (S,)) on ``ax`` as a heatmap with each cell's number; returns the image.

    Walls are dark grey; cells with a label (S, A, ...) show it in a
    corner.  Terminal states (value 0 by definition) are light grey and
    hatched, with their label (G, H, ...) or "end" written in instead of a
    number, and do not count for the colour scale; a terminal state with a
    non-zero value is drawn as a number, so that it shows.
    ``vmin``/``vmax`` fix the colour scale (to share it between panels, see
    ``value_range``); by default it is V's own, centred on 0 for mixed signs.
    ``fmt`` (e.g. ``"{:.2f}"``): default two decimals, fewer for large
    numbers.
    """
    values = _state_values(V, mdp, "V")
    marked = _marked_terminal(mdp, values)
    low, high = value_range(np.where(marked, np.nan, values))
    low, high = (low if vmin is None else float(vmin)), (high if vmax is None else float(vmax))
    if not high > low:
        raise ValueError(f"vmax must be above vmin; got vmin {low}, vmax {high}")
    fmt = fmt or _auto_format(np.where(marked, np.nan, values))
    n_rows, n_cols, cells, walls, labels = _cells(mdp)
    image = np.full((n_rows, n_cols), np.nan)
    for s, (row, col) in enumerate(cells):
        if not marked[s]:
            image[row, col] = values[s]
    ax.set_facecolor((0.25, 0.25, 0.25))  # walls and unplaced cells
    mesh = ax.imshow(np.ma.masked_invalid(image), cmap=cmap, vmin=low, vmax=high)
    size = _CELL_FONT if n_cols <= 8 else _CELL_FONT - 1
    for s, (row, col) in enumerate(cells):
        if marked[s]:
            _draw_terminal_cell(ax, row, col, labels.get((row, col)))
            continue
        level = (values[s] - low) / (high - low) if np.isfinite(values[s]) else 0.5
        colour = "white" if abs(level - 0.5) > 0.38 else "black"  # dark ends of RdYlGn
        ax.text(col, row, _format(fmt, values[s]), ha="center", va="center", fontsize=size, color=colour)
        if (row, col) in labels:
            ax.text(col - 0.45, row - 0.45, labels[(row, col)], ha="left", va="top", fontsize=_LABEL_FONT,
                    color=colour, fontweight="bold")
    _grid_axes(ax, mdp, title if title is not None else f"{mdp.name}: V(s)")
    return mesh


def draw_policy_arrows(ax: Axes, mdp: TabularMDP, policy: Any, *, V: Any = None, states: Sequence[int] | None = None,
                       title: str | None = None) -> AxesImage:
    """Draw ``policy[s, a] = pi(a|s)`` (shape (S, A)) on ``ax``; returns the image underneath.

    With directional actions (``mdp.action_arrows`` among ← ↓ → ↑) each action
    is an arrow from the cell centre as long as its probability (a sure
    action's arrow centred in its cell); otherwise the most probable action's
    glyph (or name) and its probability are written in (all of them, when
    several are equally likely).  Terminal states get
    no arrows, nor do states outside ``states`` (when given); terminal cells
    are light grey and hatched with their label (G, H...) or "end".  ``V``
    (optional, shape (S,)) colours the other cells underneath.
    """
    from course_rl.policies import validate_policy

    pi = validate_policy(policy, mdp.n_states, mdp.n_actions)
    values = None if V is None else _state_values(V, mdp, "V")
    n_rows, n_cols, cells, walls, labels = _cells(mdp)
    glyphs = list(mdp.action_arrows or mdp.action_names)
    directional = all(glyph in _ARROW_VECTORS for glyph in glyphs)
    shown = set(range(mdp.n_states)) if states is None else {int(s) for s in states}

    ax.set_facecolor((0.25, 0.25, 0.25))
    terminal = np.asarray(mdp.terminal, dtype=bool) if values is None else _marked_terminal(mdp, values)
    image = np.full((n_rows, n_cols), np.nan)
    for s, (row, col) in enumerate(cells):
        if not terminal[s]:
            image[row, col] = values[s] if values is not None else 0.92
    if values is not None:
        low, high = value_range(np.where(terminal, np.nan, values))
        mesh = ax.imshow(np.ma.masked_invalid(image), cmap="RdYlGn", vmin=low, vmax=high)
    else:
        mesh = ax.imshow(np.ma.masked_invalid(image), cmap="Greys_r", vmin=0.0, vmax=1.0)
    for s, (row, col) in enumerate(cells):
        if terminal[s]:
            _draw_terminal_cell(ax, row, col, labels.get((row, col)))
            continue
        without_arrows = bool(mdp.terminal[s]) or s not in shown
        if (row, col) in labels:
            if without_arrows:  # the cliff's C, a cell off the path: the cell's own name, in the middle
                ax.text(col, row, labels[(row, col)], ha="center", va="center", fontsize=10,
                        fontweight="bold", color=(0.3, 0.3, 0.3))
            else:
                ax.text(col - 0.45, row - 0.45, labels[(row, col)], ha="left", va="top", fontsize=_LABEL_FONT,
                        fontweight="bold")
        if without_arrows:
            continue
        if directional:
            # One sure action: its arrow centred in the cell (from the centre, the arrows of two
            # neighbours pointing at each other would meet at their common edge, "→←").
            single = int(np.sum(pi[s] > 1e-9)) == 1
            for a, glyph in enumerate(glyphs):
                if pi[s, a] <= 1e-9:
                    continue
                dx, dy = _ARROW_VECTORS[glyph]
                # A floor on the length keeps the four arrows of a near-uniform policy apart.
                length = 0.12 + 0.3 * pi[s, a]
                x0, y0 = (col - dx * length / 2, row + dy * length / 2) if single else (col, row)
                ax.arrow(x0, y0, dx * length, -dy * length, width=0.015 + 0.035 * pi[s, a],
                         head_width=0.06 + 0.14 * pi[s, a], head_length=min(0.45 * length, 0.05 + 0.1 * pi[s, a]),
                         length_includes_head=True, color="black")
        else:
            best = int(np.argmax(pi[s]))
            # Several equally likely actions: all of them ("H/B 0.50 each"), not the first alone.
            tied = [glyphs[a] for a in range(mdp.n_actions) if pi[s, a] >= pi[s, best] - 1e-9]
            text = (glyphs[best] if pi[s, best] > 0.999 else
                    f"{'/'.join(tied)}\n{pi[s, best]:.2f}" + (" each" if len(tied) > 1 else ""))
            ax.text(col, row, text, ha="center", va="center", fontsize=9)
    _grid_axes(ax, mdp, title if title is not None else f"{mdp.name}: pi(a|s)")
    return mesh


def _runs(values: Any, label: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"curve {label!r} must be numbers of shape (n_points,) or (n_seeds, n_points) "
                         f"({error})") from None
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


def _check_curve_panel(panel: CurvePanel) -> None:
    if not isinstance(panel.curves, Mapping) or not panel.curves:
        raise ValueError("curves must be a non-empty mapping {label: array (n_seeds, n_points)}")
    if panel.band not in _BANDS:
        raise ValueError(f"band must be 'std', 'sem', 'minmax' or 'none'; got {panel.band!r}")
    if panel.legend not in _LEGENDS:
        raise ValueError(f"legend must be 'best', 'outside' or 'none'; got {panel.legend!r}")
    smooth = panel.smooth
    if isinstance(smooth, bool) or not isinstance(smooth, (int, np.integer)) or smooth < 1:
        raise ValueError(f"smooth must be a positive integer window; got {smooth!r}")


def _readable_log_ticks(ax: Axes) -> None:
    """Within two decades, label 1, 2, 5 x 10^k as plain numbers (0.02, 0.05, 0.1) instead of 2x10^-2."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    low, high = ax.get_ylim()
    if low > 0 and high / low < 100:
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())


def draw_curves(ax: Axes, panel: CurvePanel) -> None:
    """Draw a ``CurvePanel`` on ``ax``: per label the mean over seeds and its band."""
    _check_curve_panel(panel)
    seeds = {_runs(values, label).shape[0] for label, values in panel.curves.items()}
    # The same number of seeds everywhere: said once, in the legend's title, not after every label.
    common_seeds = seeds.pop() if len(seeds) == 1 else None
    for label, values in panel.curves.items():
        runs = _smooth(_runs(values, label), int(panel.smooth))
        if panel.logy:
            if (runs < 0).any():
                raise ValueError(f"curve {label!r} must be non-negative for a log scale (pass logy=False)")
            positive = runs[runs > 0]
            runs = np.maximum(runs, positive.min() / 10 if positive.size else 1e-16)
        n_seeds, n_points = runs.shape
        xs = np.arange(1, n_points + 1) if panel.x is None else np.asarray(panel.x, dtype=float)
        if xs.shape != (n_points,):
            raise ValueError(f"x has {xs.shape[0] if xs.ndim else 0} values but curve {label!r} has {n_points} points")
        mean = runs.mean(axis=0)
        style = (panel.linestyles or {}).get(label, "-")
        colour = (panel.colors or {}).get(label)
        (line,) = ax.plot(xs, mean, marker=panel.marker, markersize=4, linestyle=style, color=colour,
                          label=f"{label}" + (f" ({n_seeds} runs)" if n_seeds > 1 and common_seeds is None else ""))
        if n_seeds > 1 and panel.band != "none":
            if panel.band == "minmax":
                lower, upper = runs.min(axis=0), runs.max(axis=0)
            else:
                spread = runs.std(axis=0, ddof=1)
                if panel.band == "sem":
                    spread = spread / np.sqrt(n_seeds)
                lower, upper = mean - spread, mean + spread
                if panel.logy:  # a band below zero has no place on a log axis
                    lower = np.maximum(lower, mean / 10)
            ax.fill_between(xs, lower, upper, color=line.get_color(), alpha=0.2, linewidth=0)
    if panel.logx:
        ax.set_xscale("log")
    if panel.logy:
        ax.set_yscale("log")
        _readable_log_ticks(ax)
    if panel.x is not None and np.allclose(panel.x, np.round(panel.x)):
        from matplotlib.ticker import MaxNLocator

        if not panel.logx:  # sweeps, improvements: no "0.2 of an iteration"
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    ax.set_xlabel(panel.xlabel)
    ax.set_ylabel(panel.ylabel)
    if panel.title is not None:
        ax.set_title(panel.title, fontsize=10)
    if panel.legend != "none":
        title = f"mean of {common_seeds} runs" if common_seeds and common_seeds > 1 else None
        if panel.legend == "outside":
            ax.legend(fontsize=8, title=title, title_fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                      borderaxespad=0.0)
        else:
            ax.legend(fontsize=8, title=title, title_fontsize=8)
    ax.grid(alpha=0.3, which="both" if (panel.logx or panel.logy) else "major")


# ------------------------------------------------------------------ figures
def _single_panel_size(mdp: TabularMDP, cell: float, colorbar: bool) -> tuple[float, float]:
    """(width, height) in inches of a figure with one grid panel of ``cell``-inch cells (and a colour bar)."""
    n_rows, n_cols = _cells(mdp)[:2]
    names = 0.0
    if mdp.grid is None:
        _, name_cell, lines = _state_name_labels(mdp)
        cell, names = max(cell, name_cell + 0.1), _NAME_LINE * lines
    width = max(3.0, cell * n_cols + (1.5 if colorbar else 0.5))
    return width, max(1.6, (0.9 if n_rows == 1 else 0.9 * n_rows) + 0.9 + names)


def value_heatmap(
    mdp: TabularMDP,
    V: Any,
    *,
    title: str | None = None,
    fmt: str | None = None,
    cmap: str = "RdYlGn",
    path: str | os.PathLike | None = None,
) -> Figure:
    """A heatmap of ``V`` (shape (S,)) on ``mdp.grid``, each cell's number written in.

    Walls are dark grey; cells with a label (G, H, S, ...) show it in a
    corner.  Values of mixed sign get a colour scale centred on 0.  An MDP
    without a grid is drawn as one row of cells named by ``mdp.state_names``.
    """
    values = _state_values(V, mdp, "V")
    n_rows, n_cols = _cells(mdp)[:2]
    strip = _is_strip(mdp)
    fig = _figure(_single_panel_size(mdp, 1.1, colorbar=not strip))
    ax = fig.add_subplot()
    mesh = draw_value_heatmap(ax, mdp, values, title=title, fmt=fmt, cmap=cmap)
    if not strip:
        fig.colorbar(mesh, ax=ax, shrink=0.8)
    return _finish(fig, path)


def policy_arrows(
    mdp: TabularMDP,
    policy: Any,
    *,
    V: Any = None,
    title: str | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Draw ``policy[s, a] = pi(a|s)`` (shape (S, A)) on the grid (see ``draw_policy_arrows``).

    ``V`` (optional, shape (S,)) colours the cells underneath, with a colour bar.
    """
    fig = _figure(_single_panel_size(mdp, 1.0, colorbar=V is not None))
    ax = fig.add_subplot()
    mesh = draw_policy_arrows(ax, mdp, policy, V=V, title=title)
    if V is not None:
        fig.colorbar(mesh, ax=ax, shrink=0.8)
    return _finish(fig, path)


def learning_curves(
    curves: Mapping[str, Any],
    *,
    x: Sequence[float] | None = None,
    band: str = "std",
    smooth: int = 1,
    xlabel: str = "episode",
    ylabel: str = "return",
    title: str | None = None,
    logx: bool = False,
    logy: bool = False,
    ylim: tuple[float, float] | None = None,
    marker: str | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Mean over seeds with a band, one labelled line per entry of ``curves``.

    ``curves[label]`` has shape (n_seeds, n_points) (or (n_points,) for a
    single run).  ``band``: ``"std"`` (mean +- one standard deviation over
    seeds), ``"sem"`` (+- one standard error, std / sqrt(n_seeds)),
    ``"minmax"`` (the range over seeds) or ``"none"``.  ``smooth``: a trailing
    moving-average window applied to each run first.  ``x``: the x values
    (default 1..n_points).  See ``CurvePanel`` for the rest.
    """
    panel = CurvePanel(curves, x=x, xlabel=xlabel, ylabel=ylabel, title=title, band=band, smooth=smooth,
                       logx=logx, logy=logy, ylim=ylim, marker=marker)
    _check_curve_panel(panel)
    fig = _figure((6.4, 4.0))
    draw_curves(fig.add_subplot(), panel)
    return _finish(fig, path)


def error_curves(
    errors: Mapping[str, Any],
    *,
    x: Sequence[float] | None = None,
    xlabel: str = "iteration",
    ylabel: str = "error  max_s |V(s) - V_pi(s)|",
    title: str | None = None,
    logx: bool = False,
    logy: bool = True,
    band: str = "std",
    path: str | os.PathLike | None = None,
) -> Figure:
    """Error against iterations (or episodes), one line per method, log scale by default.

    ``errors[label]``: shape (n_points,) or (n_seeds, n_points), e.g. the
    sup-norm error of iterative policy evaluation after each sweep, or the
    RMS error of TD(0) after each episode over several seeds.  With a log
    scale, zero errors are drawn at the bottom of the axis (not dropped).
    """
    return learning_curves(errors, x=x, band=band, xlabel=xlabel, ylabel=ylabel, title=title,
                           logx=logx, logy=logy, path=path)


def multi_panel(
    mdp: TabularMDP | None,
    grids: Sequence[ValuePanel | PolicyPanel] = (),
    curves: Sequence[CurvePanel] = (),
    *,
    title: str | None = None,
    fmt: str | None = None,
    cmap: str = "RdYlGn",
    colorbar_label: str = "V(s)",
    path: str | os.PathLike | None = None,
) -> Figure:
    """Grid panels of ``mdp`` side by side (wrapping when wide), then a row of curve panels.

    Every ``ValuePanel`` shares one colour scale (``value_range`` of all of
    them) and one colour bar, so that equal colours mean equal values across
    panels (e.g. the exact V_pi next to MC's and TD's estimates).  ``fmt`` is
    shared too (default: by the largest number).  ``mdp`` may be None when
    there are only curve panels.
    """
    grids, curves = list(grids), list(curves)
    if not grids and not curves:
        raise ValueError("multi_panel needs at least one grid or curve panel")
    for panel in grids:
        if not isinstance(panel, (ValuePanel, PolicyPanel)):
            raise ValueError(f"grid panels must be ValuePanel or PolicyPanel; got {type(panel).__name__}")
    for curve in curves:
        if not isinstance(curve, CurvePanel):
            raise ValueError(f"curve panels must be CurvePanel; got {type(curve).__name__}")
        _check_curve_panel(curve)
    if grids and mdp is None:
        raise ValueError("grid panels need the mdp")

    value_arrays = [_state_values(p.V, mdp, f"V of panel {p.title!r}")
                    for p in grids if isinstance(p, ValuePanel)] if mdp is not None else []
    # Terminal cells drawn as such (value 0 by definition) do not stretch the shared scale.
    scaled = [np.where(_marked_terminal(mdp, V), np.nan, V) for V in value_arrays] if mdp is not None else []
    low, high = value_range(*scaled) if value_arrays else (0.0, 1.0)
    fmt = fmt or (_auto_format(np.concatenate(scaled)) if value_arrays else None)

    if grids:
        assert mdp is not None  # grid panels need the mdp (checked above)
        n_rows, n_cols = _cells(mdp)[:2]
        strip = _is_strip(mdp)
        cell = 0.62 if n_cols <= 8 else 0.5
        names = 0.0  # the height of the state names under a grid-less strip
        if mdp.grid is None:
            _, name_cell, lines = _state_name_labels(mdp)
            cell, names = max(cell, name_cell), _NAME_LINE * lines + 0.1
        panel_width = cell * n_cols + 0.6
        # Titles wrapped to the panel's width (about 0.08 in per character at size 10).
        titles = [textwrap.fill(panel.title, max(12, int(panel_width / 0.08))) for panel in grids]
        title_lines = max(t.count("\n") for t in titles)
        # A strip: one row of cells, its title (and the names under it); a grid: its rows and title.
        panel_height = ((cell + 0.45 + names) if strip else cell * n_rows + 0.6) + 0.17 * title_lines
        per_row = max(1, min(len(grids), int((_MAX_WIDTH - 1.0) // panel_width)))
        grid_rows = math.ceil(len(grids) / per_row)
        grids_width = per_row * panel_width + (0.0 if strip or not value_arrays else 1.3)
        grids_height = grid_rows * panel_height
    else:
        grids_width = grids_height = 0.0
    # A legend outside its axes needs room of its own (about 2.4 in for labels like "TD alpha 0.15").
    extra = sum(2.4 for panel in curves if panel.legend == "outside")
    curves_width, curves_height = (min(_MAX_WIDTH, 5.2 * len(curves) + extra), 3.6) if curves else (0.0, 0.0)
    width = max(grids_width, curves_width, 4.0)
    # Titles wrapped to what they span (about 0.08 in per character at size 10, 0.1 at the title's 12),
    # so that none runs off the figure.
    curves = [dataclasses.replace(panel, title=textwrap.fill(panel.title, max(12, int(
        (width / len(curves) - (2.4 if panel.legend == "outside" else 0.0)) / 0.08))))
        if panel.title else panel for panel in curves]
    curves_height += 0.17 * max([panel.title.count("\n") for panel in curves if panel.title] + [0])
    title = textwrap.fill(title, max(20, int(width / 0.1))) if title else title
    fig = _figure((width, grids_height + curves_height + (0.2 + 0.2 * (title.count("\n") + 1) if title else 0.0)))
    if grids and curves:
        top, bottom = fig.subfigures(2, 1, squeeze=False, height_ratios=[grids_height, curves_height])[:, 0]
    else:
        top = bottom = fig

    if grids:
        assert mdp is not None
        axes = list(np.ravel(top.subplots(grid_rows, per_row, squeeze=False)))
        value_meshes = []
        for ax, panel, panel_title in zip(axes, grids, titles):
            if isinstance(panel, ValuePanel):
                value_meshes.append(draw_value_heatmap(ax, mdp, panel.V, vmin=low, vmax=high, title=panel_title,
                                                       fmt=fmt, cmap=cmap))
            else:
                draw_policy_arrows(ax, mdp, panel.policy, states=panel.states, title=panel_title)
        for ax in axes[len(grids):]:
            ax.set_visible(False)
        if value_meshes and not strip:
            top.colorbar(value_meshes[0], ax=axes[: len(grids)], shrink=0.8, label=colorbar_label)
    if curves:
        for ax, curve in zip(np.ravel(bottom.subplots(1, len(curves), squeeze=False)), curves):
            draw_curves(ax, curve)
    if title:
        fig.suptitle(title)
    return _finish(fig, path)


def value_heatmaps(
    mdp: TabularMDP,
    values: Mapping[str, Any],
    *,
    curves: Sequence[CurvePanel] = (),
    title: str | None = None,
    fmt: str | None = None,
    cmap: str = "RdYlGn",
    path: str | os.PathLike | None = None,
) -> Figure:
    """One heatmap per ``values[panel title]`` (shape (S,)) on a shared colour scale, curves below.

    E.g. ``value_heatmaps(mdp, {"exact": V, "MC": V_mc, "TD(0)": V_td},
    curves=[CurvePanel({"MC": err_mc, "TD(0)": err_td}, x=episodes, logy=True)])``.
    """
    if not isinstance(values, Mapping) or not values:
        raise ValueError("values must be a non-empty mapping {panel title: V (S,)}")
    return multi_panel(mdp, [ValuePanel(t, V) for t, V in values.items()], curves, title=title, fmt=fmt, cmap=cmap,
                       path=path)
