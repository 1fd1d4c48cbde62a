"""course_rl.plotting: each picture is a Figure and writes a non-empty PNG; matplotlib is lazy."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from course_rl import envs as catalog
from course_rl import plotting
from course_rl.policies import uniform_random

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG_MAGIC and len(data) > 1000


def test_import_course_rl_does_not_import_matplotlib():
    code = ("import sys, course_rl, course_rl.envs, course_rl.policies, course_rl.plotting\n"
            "from course_rl import TabularEnv\n"
            "print('matplotlib' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


@pytest.mark.parametrize("name", ["PolicyEvaluation-v0", "Commute-v0", "RandomWalk-v0"])
def test_value_heatmap_and_policy_arrows_write_pngs(tmp_path, name):
    from matplotlib.figure import Figure

    mdp = catalog.make_mdp(name)
    V = np.linspace(-1.0, 1.0, mdp.n_states)
    fig = plotting.value_heatmap(mdp, V, path=tmp_path / "v.png")
    assert isinstance(fig, Figure) and _is_png(tmp_path / "v.png")
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "-1.00" in texts and "1.00" in texts  # the numbers are written in
    policy = uniform_random(mdp.n_states, mdp.n_actions)
    fig = plotting.policy_arrows(mdp, policy, V=V, path=tmp_path / "p.png")
    assert isinstance(fig, Figure) and _is_png(tmp_path / "p.png")


def arrows(ax) -> list:
    from matplotlib.patches import FancyArrow

    return [patch for patch in ax.patches if isinstance(patch, FancyArrow)]


def test_policy_arrows_draw_one_arrow_per_positive_probability():
    mdp, policy = catalog.policy_evaluation_example()
    fig = plotting.policy_arrows(mdp, policy)
    live = int((~mdp.terminal).sum())
    assert len(arrows(fig.axes[0])) == live * mdp.n_actions  # every action has probability > 0


def test_learning_and_error_curves_write_pngs(tmp_path):
    rng = np.random.default_rng(0)
    fig = plotting.learning_curves(
        {"MC": rng.normal(size=(5, 40)), "TD(0)": rng.normal(size=(5, 40)), "one run": rng.normal(size=40)},
        band="sem", smooth=3, path=tmp_path / "l.png",
    )
    assert _is_png(tmp_path / "l.png")
    assert len(fig.axes[0].get_lines()) == 3 and len(fig.axes[0].collections) == 2  # bands for multi-seed only
    fig = plotting.error_curves({"DP": 0.9 ** np.arange(50), "exact": np.zeros(50)}, path=tmp_path / "e.png")
    assert _is_png(tmp_path / "e.png") and fig.axes[0].get_yscale() == "log"


def test_smoothing_is_a_trailing_mean():
    np.testing.assert_allclose(plotting._smooth(np.array([1.0, 3.0, 5.0, 7.0]), 2), [1.0, 2.0, 4.0, 6.0])


@pytest.mark.parametrize("call, message", [
    (lambda mdp: plotting.value_heatmap(mdp, np.zeros(3)), r"V must have shape \(S,\) = \(11,\)"),
    (lambda mdp: plotting.policy_arrows(mdp, np.zeros((11, 4))), "sums to 0.0"),
    (lambda mdp: plotting.learning_curves({}), "non-empty mapping"),
    (lambda mdp: plotting.learning_curves({"a": [1, 2]}, band="iqr"), "band must be"),
    (lambda mdp: plotting.learning_curves({"a": [1, 2]}, smooth=0), "smooth must be a positive integer"),
    (lambda mdp: plotting.learning_curves({"a": [1, 2]}, x=[1, 2, 3]), "x has 3 values"),
    (lambda mdp: plotting.learning_curves({"a": np.zeros((2, 2, 2))}), "must have shape"),
    (lambda mdp: plotting.error_curves({"a": [-1.0, 1.0]}), "non-negative for a log scale"),
])
def test_bad_inputs_are_clear_errors(call, message):
    mdp = catalog.make_mdp("PolicyEvaluation-v0")
    with pytest.raises(ValueError, match=message):
        call(mdp)


def test_multi_panel_shares_one_colour_scale_and_draws_curves_below(tmp_path):
    """Equal colours mean equal values across panels: every heatmap gets the range of all of them."""
    mdp, policy = catalog.policy_evaluation_example()
    low_values, high_values = np.zeros(mdp.n_states), np.linspace(-2.0, 3.0, mdp.n_states)
    fig = plotting.multi_panel(
        mdp,
        [plotting.ValuePanel("a", low_values), plotting.ValuePanel("b", high_values),
         plotting.PolicyPanel("pi", policy)],
        [plotting.CurvePanel({"DP": 0.9 ** np.arange(20)}, logy=True),
         plotting.CurvePanel({"MC": np.ones((3, 5)), "TD": np.ones((3, 5))}, x=[1, 3, 10, 30, 100], logx=True)],
        title="t", path=tmp_path / "m.png")
    assert _is_png(tmp_path / "m.png")
    heatmaps = [ax for ax in fig.get_axes() if ax.get_title() in ("a", "b")]
    assert len(heatmaps) == 2
    # value_range centres mixed signs on 0: (-3, 3) for values in [-2, 3].
    assert [ax.images[0].get_clim() for ax in heatmaps] == [(-3.0, 3.0), (-3.0, 3.0)]
    assert sum(ax.get_ylabel() == "V(s)" for ax in fig.get_axes()) == 1  # one colour bar for the row
    curve_axes = [ax for ax in fig.get_axes() if ax.get_lines()]
    assert [len(ax.get_lines()) for ax in curve_axes] == [1, 2]


def test_policy_panel_states_limits_the_arrows():
    mdp, policy = catalog.policy_evaluation_example()
    path = [8, 4, 0, 1]  # any non-terminal states of the example
    assert not mdp.terminal[path].any()
    fig = plotting.multi_panel(mdp, [plotting.PolicyPanel("path", policy, states=path)])
    assert len(arrows(fig.axes[0])) == len(path) * mdp.n_actions


def test_value_heatmaps_is_a_panel_per_entry():
    mdp = catalog.make_mdp("Gridworld4x4-v0")
    fig = plotting.value_heatmaps(mdp, {"x": np.zeros(16), "y": np.arange(16.0), "z": -np.arange(16.0)})
    assert {ax.get_title() for ax in fig.get_axes()} >= {"x", "y", "z"}
    with pytest.raises(ValueError, match="non-empty mapping"):
        plotting.value_heatmaps(mdp, {})
    with pytest.raises(ValueError, match=r"V of panel 'x' must have shape"):
        plotting.value_heatmaps(mdp, {"x": np.zeros(3)})
    with pytest.raises(ValueError, match="at least one"):
        plotting.multi_panel(mdp)


def test_draw_value_heatmap_on_a_pyplot_axes_formats_large_numbers_shorter():
    from matplotlib.figure import Figure

    mdp = catalog.make_mdp("Gridworld4x4-v0")
    ax = Figure().add_subplot()
    plotting.draw_value_heatmap(ax, mdp, np.full(16, -123.456), vmin=-200, vmax=0)
    assert "-123" in [t.get_text() for t in ax.texts]  # "{:.0f}" past 100: fits a cell
    assert ax.images[0].get_clim() == (-200.0, 0.0)


# ------------------------------------------------------------------ what a reader sees
FIGURE_MODELS = list(catalog.names())
KINDS = ("value_heatmap", "policy_arrows", "policy_arrows with V", "value_heatmaps with curves")


def _figure(kind: str, name: str | None):
    """A figure of one plotting function (on catalog model ``name`` where it takes one), with long titles."""
    rng = np.random.default_rng(0)
    if name is None:
        if kind == "seven curves, legend outside":
            seven = {f"{'TD' if i < 3 else 'MC'} alpha {a:g}": 0.5 * np.exp(-np.linspace(0, 3, 10) * a * 20)
                     + 0.02 * rng.normal(size=(10, 10))
              for i, a in enumerate((0.15, 0.1, 0.05, 0.01, 0.02, 0.03, 0.04))}
            return plotting.multi_panel(None, (), [plotting.CurvePanel(
                seven, x=np.arange(10) * 10, band="sem", legend="outside", xlabel="episodes", ylabel="RMS error",
                title="MC (dashed) vs TD(0) (solid): a title long enough to need a second line at this width")],
                title="RandomWalk-v0: MC vs TD(0), mean over 10 runs (band: ± 1 s.e.), a long figure title")
        if kind == "learning_curves":
            return plotting.learning_curves({"a": rng.normal(size=(5, 40)), "b": rng.normal(size=40)}, smooth=3,
                                            title="two curves")
        return plotting.error_curves({"DP": 0.9 ** np.arange(50)}, title="DP: error against sweeps")
    mdp = catalog.make_mdp(name)
    V = np.where(mdp.terminal, 0.0, rng.normal(size=mdp.n_states) * 10)
    pi = uniform_random(mdp.n_states, mdp.n_actions)
    if kind == "value_heatmap":
        return plotting.value_heatmap(mdp, V)
    if kind == "policy_arrows":
        return plotting.policy_arrows(mdp, pi)
    if kind == "policy_arrows with V":
        return plotting.policy_arrows(mdp, pi, V=V)
    return plotting.value_heatmaps(
        mdp, {"exact (DP, tol 1e-10)": V, "MC, 1000 episodes": V + 0.1, "TD(0), 1000 ep., alpha 0.02": V - 0.1},
        curves=[plotting.CurvePanel({"MC": np.abs(rng.normal(size=(3, 7))), "TD(0)": np.abs(rng.normal(size=(3, 7)))},
                                    x=[1, 3, 10, 30, 100, 300, 1000], logx=True, logy=True, band="sem",
                                    xlabel="episodes", ylabel="RMS error", title="error against episodes")],
        title=f"Policy evaluation on {name}: a long title that says what the panels show")


@pytest.mark.parametrize("kind, name", [(k, n) for k in KINDS for n in FIGURE_MODELS]
                         + [(k, None) for k in ("seven curves, legend outside", "learning_curves", "error_curves")])
def test_every_figure_keeps_its_text_on_the_canvas(kind, name):
    """No text leaves the canvas or runs into another; no legend over the data (tests/figure_checks.py)."""
    import figure_checks

    assert figure_checks.problems(_figure(kind, name)) == []


def test_terminal_cells_show_their_label_not_a_zero():
    """G and H of the lecture's grid: grey, hatched, labelled; not '0.00' coloured like a value."""
    mdp, _ = catalog.policy_evaluation_example()
    V = np.where(mdp.terminal, 0.0, 0.5)
    ax = plotting.value_heatmap(mdp, V).axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert texts.count("0.50") == int((~mdp.terminal).sum()) and "0.00" not in texts
    assert {"G", "H"} <= set(texts)
    hatched = [p for p in ax.patches if p.get_hatch()]
    assert len(hatched) == int(mdp.terminal.sum())
    # A non-zero value on a terminal state (a bug in V) is drawn as a number, so that it shows.
    V_bad = V.copy()
    V_bad[np.flatnonzero(mdp.terminal)[0]] = 0.25
    ax = plotting.value_heatmap(mdp, V_bad).axes[0]
    assert "0.25" in [t.get_text() for t in ax.texts]
    assert len([p for p in ax.patches if p.get_hatch()]) == int(mdp.terminal.sum()) - 1
