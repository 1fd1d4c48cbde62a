"""The demos' ``--plot`` figures: which panels each demo shows, drawn by ``course_rl.plotting``.

Display code only: every number drawn was computed by the loaded
implementation (or is an error measured against its exact column).  The
drawing itself (heatmaps, arrows, curves with bands over runs) lives in
``course_rl.plotting``; this module only picks the panels and writes the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from collections.abc import Sequence

import numpy as np

from course_rl import plotting
from course_rl.demos.common import DemoError, plural
from course_rl.plotting import CurvePanel, PolicyPanel, ValuePanel


def write(path, figure_of_path) -> None:
    """Call ``figure_of_path(path)`` (a plotting function writing the PNG); a bad path is one line."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        figure_of_path(path)
    except OSError as problem:
        raise DemoError(f"--plot {path}: {problem.strerror or problem}") from None


#: Distinct hues per family: cool for the first (TD, epsilon-greedy), warm for the second (MC, Boltzmann).
COOL = ("tab:blue", "tab:cyan", "tab:green", "tab:purple", "tab:olive")
WARM = ("tab:orange", "tab:red", "tab:brown", "tab:pink", "gold")


def family_colours(labels, families: dict[str, Sequence[str]], key=None) -> dict[str, Any]:
    """A colour per label: each family (labels starting with a key of ``families``) in its own palette.

    E.g. ``{"TD": COOL, "MC": WARM}``: the TD curves in cool hues, the MC ones
    in warm hues, each curve a hue of its own (shades of one hue are too alike
    to tell four curves apart), in the order of ``key(label)`` (default: as given).
    """
    colours = {}
    for prefix, palette in families.items():
        members = sorted((label for label in labels if label.startswith(prefix)), key=key)
        for i, label in enumerate(members):
            colours[label] = palette[i % len(palette)]
    return colours


def policy_evaluation_figure(path, mdp, exact, results, labels, curves, exact_label: str) -> None:
    """Top: value heatmaps (exact and each method); bottom: error against sweeps / episodes.

    ``curves[method] = (x, RMS errors)``: sweeps for ``"dp"``, episodes for ``"mc"``/``"td"``.
    ``exact`` may be None (the implementation's policy_evaluation not written):
    then the estimates alone, and no error curves.
    """
    grids = ([ValuePanel(exact_label, exact)] if exact is not None else []) + \
        [ValuePanel(labels[m], V) for m, V in results.items()]
    below = []
    if "dp" in curves:
        sweeps, errors = curves["dp"]
        below.append(CurvePanel({"DP": errors}, x=sweeps, xlabel="sweep k", ylabel="RMS error of V_k",
                                title="DP: error against sweeps", logy=True, marker=".", legend="none"))
    sampled = [m for m in ("mc", "td") if m in curves]
    if sampled:
        episodes = curves[sampled[0]][0]
        below.append(CurvePanel({labels[m]: curves[m][1] for m in sampled}, x=episodes, xlabel="episodes",
                                ylabel="RMS error", title="From episodes: error against episodes",
                                logx=True, logy=True, marker="o"))
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, below, title=f"Policy evaluation on {mdp.name}, gamma {mdp.gamma:g}: V_pi(s)", path=p))


def value_iteration_figure(path, mdp, snapshots, V_star, pi_star, changes) -> None:
    """V_k for a few k, V* with its greedy policy, and max |V_k+1 - V_k| against k.

    What a part of the demo could not compute is left out: no ``snapshots``
    and ``changes`` without the view, no ``V_star``/``pi_star`` (None) without
    the implementation's value_iteration.
    """
    grids: list[ValuePanel | PolicyPanel] = [ValuePanel(title, V) for title, V in snapshots]
    if V_star is not None:
        grids += [ValuePanel("V* (your value_iteration)", V_star), PolicyPanel("its greedy policy", pi_star)]
    curves = [CurvePanel({"max |V_k+1 - V_k|": changes}, x=np.arange(1, len(changes) + 1), xlabel="iteration k",
                         ylabel="max |V_k+1 - V_k|", title="Value iteration: change per iteration", logy=True,
                         legend="none")
              ] if len(changes) else []
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, curves, title=f"Value iteration on {mdp.name}, gamma {mdp.gamma:g}", path=p))


def policy_iteration_figure(path, mdp, values, policies, start_values, V_star=None, pi_star=None) -> None:
    """V of pi_0, ..., the last policy's arrows, and the start value of each pi_i.

    Without the view (``values`` empty: its code not written yet), the
    implementation's ``policy_iteration`` result (``V_star``, ``pi_star``) instead.
    """
    shown = list(range(len(values))) if len(values) <= 4 else [0, 1, len(values) - 2, len(values) - 1]
    grids: list[ValuePanel | PolicyPanel] = [ValuePanel(f"V of pi_{i}", values[i]) for i in shown]
    curves: list[CurvePanel] = []
    if values:
        grids.append(PolicyPanel(f"pi_{len(policies) - 1} (stable)", policies[-1]))
        curves.append(CurvePanel({"sum_s initial(s) V_pi_i(s)": start_values}, x=np.arange(len(start_values)),
                                 xlabel="improvement i", ylabel="value of pi_i from the start", marker="o",
                                 title="Policy iteration: each improvement is at least as good", legend="none"))
    elif V_star is not None:
        grids += [ValuePanel("V (your policy_iteration)", V_star), PolicyPanel("its policy", pi_star)]
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, curves, title=f"Policy iteration on {mdp.name}, gamma {mdp.gamma:g}", path=p))


def _last_number(label: str) -> float:
    """The parameter at the end of a label such as "TD alpha 0.15" or "epsilon 0.1"."""
    return float(label.split()[-1])


def mc_vs_td_figure(path, env_name: str, points, errors, runs: int, reference: str) -> None:
    """RMS error against episodes, mean over runs ± one standard error, one line per method and alpha.

    ``errors[label]`` (runs, checkpoints); labels starting "MC" are dashed in
    warm hues, TD solid in cool hues.  The legend sits outside the axes: seven
    curves with bands leave no free corner.
    """
    styles = {label: "--" if label.startswith("MC") else "-" for label in errors}
    panel = CurvePanel(errors, x=points, band="sem", xlabel="episodes", ylabel="RMS error of V (non-terminal states)",
                       title=f"TD(0) solid, constant-alpha MC dashed; V_pi: {reference}", linestyles=styles,
                       colors=family_colours(errors, {"TD": COOL, "MC": WARM}, key=_last_number),
                       legend="outside")
    write(path, lambda p: plotting.multi_panel(
        None, (), [panel], title=f"MC vs TD(0) on {env_name}: mean of {runs} runs (band: ± 1 s.e.)", path=p))


def cliff_figure(path, mdp, returns, paths, window: int, ylim) -> None:
    """Greedy paths of the learned Q on the grid, and the online returns (moving average, band over runs).

    ``paths[label] = (states, {state: action})``, the actions the
    implementation chose along the path; drawn as arrows on those states only.
    """
    grids = []
    for label, (states, actions) in paths.items():
        arrows = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)  # off the path: not drawn
        for s, a in actions.items():
            arrows[s] = np.eye(mdp.n_actions)[a]
        steps = plural(len(states) - 1, "step") + ("" if mdp.terminal[states[-1]] else ", no goal: a loop")
        grids.append(PolicyPanel(f"{label}: greedy path ({steps})", arrows, states=list(actions)))
    curve = CurvePanel(returns, smooth=window, band="sem", ylabel=f"return per episode (mean of last {window})",
                       title="Online returns of the epsilon-greedy agents (band: +- 1 s.e. over runs)", ylim=ylim,
                       legend="outside")  # noisy returns with bands fill every corner (FrozenLake)
    # The letters on the grid, explained (when there is a grid panel to read them on).
    labels = set(dict(mdp.grid.labels or {}).values()) if mdp.grid is not None and grids else set()
    legend = ", ".join(text for letter, text in (("S", "S start"), ("G", "G goal"), ("C", "C cliff"))
                       if letter in labels)
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, [curve], title=f"Q-learning vs SARSA on {mdp.name}" + (f" ({legend})" if legend else ""),
        path=p))


def exploration_figure(path, minutes, chose_best, window: int, runs: int) -> None:
    """Minutes per drive and share of drives on the faster route, moving average, band over runs.

    Both panels draw the same rules in the same colours (epsilon-greedy solid
    in cool hues, Boltzmann dashed in warm hues), so one legend, outside the
    right panel, serves both.
    """
    colours = family_colours(minutes, {"epsilon": COOL, "beta": WARM}, key=_last_number)
    styles = {label: "--" if label.startswith("beta") else "-" for label in minutes}
    panels = [CurvePanel(minutes, smooth=window, band="sem", xlabel="drive", ylabel=f"minutes (mean of last {window})",
                         title="Minutes per drive", colors=colours, linestyles=styles, legend="none"),
              CurvePanel(chose_best, smooth=window, band="sem", xlabel="drive",
                         ylabel=f"P(route 2) (mean of last {window})", title="Share of drives on route 2 (faster)",
                         colors=colours, linestyles=styles, legend="outside")]
    write(path, lambda p: plotting.multi_panel(
        None, (), panels, title=f"Exploration on the lecture's two routes ({runs} runs; band: +- 1 s.e.)", path=p))


def reinforce_figure(path, mdp, curves, policy, policy_label: str, window: int, runs: int) -> None:
    """Learning curves of the four variants; on a grid world also the final policy of one of them.

    (A model without a grid, like the commutes, has state names too long for a
    strip of cells: the text output prints its policy as a table instead.)
    """
    curve = CurvePanel(curves, smooth=window, band="sem", ylabel=f"return (mean of last {window} episodes)",
                       title=f"Online returns, {runs} runs (band: ± 1 s.e.)", legend="outside")
    grids = ([PolicyPanel(f"final pi_theta, run 1, {policy_label}", policy)]
             if mdp.grid is not None and policy is not None else [])
    write(path, lambda p: plotting.multi_panel(mdp, grids, [curve], title=f"REINFORCE on {mdp.name}", path=p))


def soft_figure(path, mdp, policies, taus, values, limits, learning, window: int) -> None:
    """The soft-optimal policies per tau (arrows as long as their probabilities), V(start) against tau, learning."""
    grids = [PolicyPanel(f"soft-optimal, tau {tau:g}", policy) for tau, policy in policies.items()] \
        if mdp.grid is not None else []
    curves = []
    if values is not None:
        lines = {"V(start), your soft_value_iteration": np.asarray(values)}
        if limits is not None:
            lines["tau 0.001: the optimizer (V*)"] = np.full(len(taus), limits[0])
            lines["tau 100000: the prior's value"] = np.full(len(taus), limits[1])
        curves.append(CurvePanel(lines, x=np.asarray(taus), logx=True, xlabel="tau (= 1/beta)", ylabel="V(start)",
                                 title="From the prior (large tau) to the optimizer (small tau)", band="none"))
    if learning is not None:
        curves.append(CurvePanel({"soft Q-learning, tau 1": learning}, smooth=window, band="sem",
                                 ylabel=f"return (mean of last {window} episodes)",
                                 title=f"Online returns, {len(learning)} runs (band: ± 1 s.e.)"))
    write(path, lambda p: plotting.multi_panel(mdp, grids, curves, title=f"Bounded optimality on {mdp.name}", path=p))
