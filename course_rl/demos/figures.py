"""The demos' ``--plot`` figures: which panels each demo shows, drawn by ``course_rl.plotting``.

Display code only: every number drawn was computed by the loaded
implementation (or is an error measured against its exact column).  The
drawing itself (heatmaps, arrows, curves with bands over runs) lives in
``course_rl.plotting``; this module only picks the panels and writes the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from course_rl import plotting
from course_rl.demos.common import DemoError
from course_rl.plotting import CurvePanel, PolicyPanel, ValuePanel


def write(path, figure_of_path) -> None:
    """Call ``figure_of_path(path)`` (a plotting function writing the PNG); a bad path is one line."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        figure_of_path(path)
    except OSError as problem:
        raise DemoError(f"--plot {path}: {problem.strerror or problem}") from None


def policy_evaluation_figure(path, mdp, exact, results, labels, curves, exact_label: str) -> None:
    """Top: value heatmaps (exact and each method); bottom: error against sweeps / episodes.

    ``curves[method] = (x, RMS errors)``: sweeps for ``"dp"``, episodes for ``"mc"``/``"td"``.
    """
    grids = [ValuePanel(exact_label, exact)] + [ValuePanel(labels[m], V) for m, V in results.items()]
    below = []
    if "dp" in curves:
        sweeps, errors = curves["dp"]
        below.append(CurvePanel({"DP": errors}, x=sweeps, xlabel="sweep k", ylabel="RMS error of V_k",
                                title="DP: error against sweeps", logy=True, marker="."))
    sampled = [m for m in ("mc", "td") if m in curves]
    if sampled:
        episodes = curves[sampled[0]][0]
        below.append(CurvePanel({labels[m]: curves[m][1] for m in sampled}, x=episodes, xlabel="episodes",
                                ylabel="RMS error", title="From episodes: error against episodes",
                                logx=True, logy=True, marker="o"))
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, below, title=f"Policy evaluation on {mdp.name}, gamma {mdp.gamma:g}: V_pi(s)", path=p))


def value_iteration_figure(path, mdp, snapshots, V_star, pi_star, changes) -> None:
    """V_k for a few k, V* with its greedy policy, and max |V_k+1 - V_k| against k."""
    grids: list[ValuePanel | PolicyPanel] = [ValuePanel(title, V) for title, V in snapshots]
    grids += [ValuePanel("V* (your value_iteration)", V_star), PolicyPanel("its greedy policy", pi_star)]
    curve = CurvePanel({"max |V_k+1 - V_k|": changes}, x=np.arange(1, len(changes) + 1), xlabel="iteration k",
                       ylabel="max |V_k+1 - V_k|", title="Value iteration: change per iteration", logy=True)
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, [curve], title=f"Value iteration on {mdp.name}, gamma {mdp.gamma:g}", path=p))


def policy_iteration_figure(path, mdp, values, policies, start_values) -> None:
    """V of pi_0, ..., the last policy's arrows, and the start value of each pi_i."""
    shown = list(range(len(values))) if len(values) <= 4 else [0, 1, len(values) - 2, len(values) - 1]
    grids: list[ValuePanel | PolicyPanel] = [ValuePanel(f"V of pi_{i}", values[i]) for i in shown]
    grids.append(PolicyPanel(f"pi_{len(policies) - 1} (stable)", policies[-1]))
    curve = CurvePanel({"sum_s initial(s) V_pi_i(s)": start_values}, x=np.arange(len(start_values)),
                       xlabel="improvement i", ylabel="value of pi_i from the start", marker="o",
                       title="Policy iteration: each improvement is at least as good")
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, [curve], title=f"Policy iteration on {mdp.name}, gamma {mdp.gamma:g}", path=p))


def mc_vs_td_figure(path, env_name: str, points, errors, runs: int) -> None:
    """RMS error against episodes, mean over runs +- one standard error, one line per method and alpha.

    ``errors[label]`` (runs, checkpoints); labels starting "MC" are dashed, TD solid.
    """
    styles = {label: "--" if label.startswith("MC") else "-" for label in errors}
    panel = CurvePanel(errors, x=points, band="sem", xlabel="episodes", ylabel="RMS error over the non-terminal states",
                       title=f"{env_name}: MC (dashed) vs TD(0) (solid), mean over {runs} runs (band: +- 1 s.e.)",
                       linestyles=styles)
    write(path, lambda p: plotting.multi_panel(None, (), [panel], path=p))


def cliff_figure(path, mdp, returns, paths, window: int, ylim) -> None:
    """Greedy paths of the learned Q on the grid, and the online returns (moving average, band over runs)."""
    grids = [PolicyPanel(f"{label}: greedy path ({len(states) - 1} steps)", greedy, states=states)
             for label, (greedy, states) in paths.items()]
    curve = CurvePanel(returns, smooth=window, band="sem", ylabel=f"return per episode (mean of last {window})",
                       title="Online returns of the epsilon-greedy agents (band: +- 1 s.e. over runs)", ylim=ylim)
    labels = set(dict(mdp.grid.labels or {}).values()) if mdp.grid is not None else set()
    legend = ", ".join(text for letter, text in (("S", "S start"), ("G", "G goal"), ("C", "C cliff"))
                       if letter in labels)
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, [curve], title=f"Q-learning vs SARSA on {mdp.name}" + (f" ({legend})" if legend else ""),
        path=p))


def exploration_figure(path, minutes, chose_best, window: int, runs: int) -> None:
    """Minutes per drive and share of drives on the faster route, moving average, band over runs."""
    panels = [CurvePanel(minutes, smooth=window, band="sem", xlabel="drive", ylabel=f"minutes (mean of last {window})",
                         title="Minutes per drive"),
              CurvePanel(chose_best, smooth=window, band="sem", xlabel="drive",
                         ylabel=f"P(route 2) (mean of last {window})", title="Share of drives on route 2 (faster)")]
    write(path, lambda p: plotting.multi_panel(
        None, (), panels, title=f"Exploration on the lecture's two routes ({runs} runs; band: +- 1 s.e.)", path=p))


def reinforce_figure(path, mdp, curves, policy, policy_label: str, window: int, runs: int) -> None:
    """Learning curves of the four variants; on a grid world also the final policy of one of them.

    (A model without a grid, like the commutes, has state names too long for a
    strip of cells: the text output prints its policy as a table instead.)
    """
    curve = CurvePanel(curves, smooth=window, band="sem", ylabel=f"return (mean of last {window} episodes)",
                       title=f"Online returns, {runs} runs (band: +- 1 s.e.)")
    grids = [PolicyPanel(f"final pi_theta, run 1, {policy_label}", policy)] if mdp.grid is not None else []
    write(path, lambda p: plotting.multi_panel(mdp, grids, [curve], title=f"REINFORCE on {mdp.name}", path=p))
