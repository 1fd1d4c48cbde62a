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


def test_policy_arrows_draw_one_arrow_per_positive_probability():
    mdp, policy = catalog.policy_evaluation_example()
    fig = plotting.policy_arrows(mdp, policy)
    live = int((~mdp.terminal).sum())
    assert len(fig.axes[0].patches) == live * mdp.n_actions  # every action has probability > 0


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
