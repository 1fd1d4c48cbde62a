"""The demos' ``--plot`` figures (matplotlib, headless Agg backend, imported only here).

Display code only: every number drawn was computed by the loaded
implementation (or is an error measured against its exact column).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # headless: a demo writes a file, it opens no window
    import matplotlib.pyplot as plt

    return plt


def _grid_image(mdp, V) -> tuple[np.ndarray, list[tuple[int, int, str]]]:
    """V laid out on the grid (NaN on walls) and the text of each cell."""
    if mdp.grid is None:
        image = np.asarray(V, dtype=float)[None, :]
        texts = [(0, s, f"{V[s]:.2f}") for s in range(mdp.n_states)]
        return image, texts
    grid = mdp.grid
    labels = dict(grid.labels or {})
    image = np.full((grid.n_rows, grid.n_cols), np.nan)
    texts = []
    for s, (row, col) in enumerate(grid.cells):
        image[row, col] = V[s]
        label = labels.get((row, col))
        text = label if (mdp.terminal[s] and label) else f"{V[s]:.2f}"
        texts.append((row, col, text))
    return image, texts


def heatmap(ax, mdp, V, title: str, vmin: float, vmax: float):
    """A value heatmap with the numbers written in (walls blank)."""
    image, texts = _grid_image(mdp, np.asarray(V, dtype=float))
    shown = ax.imshow(image, cmap="viridis", vmin=vmin, vmax=vmax)
    for row, col, text in texts:
        value = image[row, col]
        light = np.isfinite(value) and (value - vmin) < 0.5 * (vmax - vmin)
        ax.text(col, row, text, ha="center", va="center", fontsize=8, color="white" if light else "black")
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    return shown


def save(fig, path) -> None:
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _pyplot().close(fig)


def policy_evaluation_figure(path, mdp, exact, results, labels, curves) -> None:
    """Top: value heatmaps (exact and each method); bottom: error against sweeps / episodes."""
    plt = _pyplot()
    panels = [("exact (DP, tol 1e-10)", exact)] + [(labels[m], V) for m, V in results.items()]
    all_values = np.concatenate([np.asarray(V, dtype=float) for _, V in panels])
    vmin, vmax = float(all_values.min()), float(all_values.max())
    fig = plt.figure(figsize=(3.0 * len(panels), 5.6))
    spec = fig.add_gridspec(2, max(len(panels), 2), height_ratios=[1.0, 1.1])
    top = [fig.add_subplot(spec[0, i]) for i in range(len(panels))]
    for ax, (title, V) in zip(top, panels):
        shown = heatmap(ax, mdp, V, title, vmin, vmax)
    fig.colorbar(shown, ax=top, shrink=0.8, location="right", label="V(s)")
    sampled = [m for m in ("mc", "td") if m in curves]
    bottom = []
    if "dp" in curves:
        ax = fig.add_subplot(spec[1, : max(1, len(panels) // 2)])
        sweeps, errors = curves["dp"]
        ax.semilogy(sweeps, np.maximum(errors, 1e-16), marker=".", color="C0")
        ax.set_xlabel("sweep k")
        ax.set_ylabel("RMS error of V_k")
        ax.set_title("DP: error against sweeps", fontsize=9)
        bottom.append(ax)
    if sampled:
        start = max(1, len(panels) // 2) if "dp" in curves else 0
        ax = fig.add_subplot(spec[1, start:])
        for colour, method in zip(("C1", "C2"), sampled):
            episodes, errors = curves[method]
            ax.loglog(episodes, errors, marker="o", color=colour, label=labels[method])
        ax.set_xlabel("episodes")
        ax.set_ylabel("RMS error")
        ax.set_title("MC and TD: error against episodes", fontsize=9)
        ax.legend(fontsize=8)
        bottom.append(ax)
    for ax in bottom:
        ax.grid(True, which="both", alpha=0.3)
    save(fig, path)


def curves_figure(path, title: str, xlabel: str, ylabel: str, series, *, logx: bool = False,
                  logy: bool = False) -> None:
    """Learning curves: ``series`` is a list of (label, x, mean, spread or None) drawn as lines with bands."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for i, (label, x, mean, spread) in enumerate(series):
        colour = f"C{i % 10}"
        ax.plot(x, mean, label=label, color=colour)
        if spread is not None:
            ax.fill_between(x, np.asarray(mean) - spread, np.asarray(mean) + spread, color=colour, alpha=0.15)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, path)
