"""The grid-world lab without a browser: its model (``course_rl.lab.LabModel``), edits and step functions.

Expected values are computed here from the reference solutions called
directly (three sweeps, a whole ``q_learning`` run...) or by hand from the
map, never read from the lab.  Stubs are the generated exercises/ and small
student folders written by the tests.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from course_rl import impl
from course_rl.envs import make_mdp, max_episode_steps
from course_rl.lab import NO_ANYWIDGET, NOT_IN_A_NOTEBOOK, Code, GridMap, LabModel, catalog_map, open_lab
from course_rl.lab.code import is_stub
from course_rl.lab.model import AgentState, agent_step, evaluation_problem
from course_rl.policies import uniform_random

PROJECT = Path(__file__).resolve().parent.parent
dp = impl.load_module("solutions", "dp")
td = impl.load_module("solutions", "td")
ql = impl.load_module("solutions", "q_learning")


def reference() -> Code:
    return Code("solutions")


def student(tmp_path: Path, **modules: str) -> Code:
    """A student's folder holding ``modules`` (name -> source): the exercises' stubs for every other module."""
    for name in impl.MODULES:
        source = modules.get(name, (PROJECT / "exercises" / f"{name}.py").read_text())
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
    return Code(tmp_path)


# ------------------------------------------------------------------ the maps
@pytest.mark.parametrize("name", ["PolicyEvaluation-v0", "Gridworld4x4-v0", "Gridworld5x5-v0", "FrozenLake4x4-v0",
                                  "FrozenLake8x8-v0", "DynaMaze-v0"])
def test_each_catalog_recipe_rebuilds_the_catalog_model_exactly(name):
    built, catalog = catalog_map(name).build(), make_mdp(name)
    assert built.grid == catalog.grid or built.grid.cells == catalog.grid.cells
    np.testing.assert_allclose(built.P, catalog.P, atol=1e-12)
    np.testing.assert_allclose(built.R, catalog.R, atol=1e-12)
    np.testing.assert_array_equal(built.terminal, catalog.terminal)
    np.testing.assert_allclose(built.initial, catalog.initial, atol=1e-12)
    assert built.gamma == catalog.gamma


@pytest.mark.parametrize("name", ["CliffWalking-v0", "RandomWalk-v0", "Commute-v0"])
def test_models_that_are_no_ascii_map_have_no_recipe(name):
    assert catalog_map(name) is None


def test_a_click_cycles_empty_wall_pit_goal_and_the_start_stays():
    grid = GridMap.from_text("S..\n..G")
    kinds = [grid.char(0, 1)]
    for _ in range(4):
        grid = grid.cycled(0, 1)
        kinds.append(grid.char(0, 1))
    assert kinds == [".", "#", "H", "G", "."]
    with pytest.raises(ValueError, match=r"cell \(0, 0\) is the start S: it stays"):
        grid.cycled(0, 0)


def test_a_cells_reward_is_paid_on_entering_it_from_another_cell():
    """Entering (0, 0) pays 2: from (0, 1) 'left' goes there with probability 0.8 (slip 0.2), else bumps (0)."""
    grid = catalog_map("PolicyEvaluation-v0").with_cell_reward(0, 0, 2.0)
    mdp = grid.build()
    left, east, corner = 0, mdp.grid.state_at(0, 1), mdp.grid.state_at(0, 0)
    assert mdp.R[east, left] == pytest.approx(0.8 * 2.0)
    assert mdp.R[corner, left] == pytest.approx(0.0)  # a bump in (0, 0) itself is not entering it
    assert mdp.R[mdp.grid.state_at(1, 0), 3] == pytest.approx(0.8 * 2.0)  # from below, 'up'


@pytest.mark.parametrize(("edit", "words"), [
    (lambda g: g.cycled(0, 3), "the map has no goal 'G'"),
    (lambda g: g.with_parameters(gamma=1.0).with_char(0, 2, "#").with_char(1, 2, "#").with_char(2, 2, "#")
     .with_char(1, 3, "."), "at γ = 1 every cell must be able to reach a goal or a pit"),
    (lambda g: g.with_parameters(gamma=1.0).with_cell_reward(0, 0, 1.0), "positive reward between two non-terminal"),
    (lambda g: g.with_parameters(slip=1.5), "slip must be a probability"),
])
def test_a_bad_map_is_refused_in_one_line(edit, words):
    with pytest.raises(ValueError, match=words) as caught:
        edit(catalog_map("PolicyEvaluation-v0")).build()
    assert "\n" not in str(caught.value)


def test_a_refused_edit_leaves_the_lab_as_it_was():
    lab = LabModel(reference())
    lab.handle({"name": "sweep"})
    before_map, before_V = lab.grid_map, lab.V.copy()
    lab.handle({"name": "edit", "row": 0, "col": 3, "tool": "cycle"})  # the only goal would go
    assert lab.message == "edit refused: the map has no goal 'G' (pass require_goal=False for a continuing task)"
    assert lab.message_kind == "error" and lab.grid_map == before_map
    np.testing.assert_array_equal(lab.V, before_V)


def test_a_wall_rebuilds_the_model_with_one_state_less_and_values_start_again():
    lab = LabModel(reference())
    lab.handle({"name": "sweep"})
    lab.handle({"name": "edit", "row": 2, "col": 1, "tool": "cycle"})
    assert lab.message == "cell (2, 1) is now a wall; model rebuilt (10 states), values reset"
    assert lab.mdp.n_states == 10 and lab.sweeps == 0 and not lab.V.any()
    view = lab.view()
    assert {(c["row"], c["col"]) for c in view["cells"] if c["kind"] == "wall"} == {(1, 1), (2, 1)}


def test_gamma_and_slip_rebuild_the_model():
    lab = LabModel(reference())
    lab.handle({"name": "set", "field": "slip", "value": 0.0})
    lab.handle({"name": "set", "field": "gamma", "value": 0.5})
    assert lab.mdp.gamma == 0.5 and lab.grid_map.slip == 0.0
    np.testing.assert_array_equal(lab.mdp.P, catalog_map("PolicyEvaluation-v0").with_parameters(
        slip=0.0, gamma=0.5).build().P)


def test_a_model_not_built_from_a_map_is_drawn_but_not_edited():
    lab = LabModel(reference(), "CliffWalking-v0")
    assert "CliffWalking-v0 is not an ASCII map" in lab.disabled()["edit"]
    lab.handle({"name": "edit", "row": 0, "col": 0, "tool": "cycle"})
    assert lab.message.startswith("edit refused: CliffWalking-v0 is not an ASCII map")


def test_a_model_without_a_grid_is_a_one_line_error():
    with pytest.raises(ValueError, match="the lab draws grid worlds; Commute-v0 has no grid layout"):
        LabModel(reference(), "Commute-v0")


# ------------------------------------------------------------------ DP buttons, with the reference
def test_three_sweeps_are_three_of_the_implementations_backups():
    lab = LabModel(reference())
    mdp, policy = make_mdp("PolicyEvaluation-v0"), uniform_random(11, 4)
    V = np.zeros(11)
    for k in range(1, 4):
        lab.handle({"name": "sweep"})
        V_next = dp.bellman_expectation_backup(mdp, policy, V)
        np.testing.assert_array_equal(lab.V, V_next)
        assert lab.sweeps == k and lab.max_change == pytest.approx(np.abs(V_next - V).max(), abs=0)
        V = V_next
    view = lab.view()
    assert view["values"] == V.tolist() and view["dp"]["sweeps"] == 3
    json.dumps(view, allow_nan=False)


def test_evaluate_improve_and_value_iteration_are_the_implementations():
    lab = LabModel(reference())
    mdp = make_mdp("PolicyEvaluation-v0")
    lab.handle({"name": "evaluate"})
    V_pi = dp.policy_evaluation(mdp, uniform_random(11, 4))
    np.testing.assert_array_equal(lab.V, V_pi)
    lab.handle({"name": "improve"})
    np.testing.assert_array_equal(lab.policy, dp.greedy_policy(dp.q_from_v(mdp, V_pi)))
    assert lab.view()["q"] == dp.q_from_v(mdp, V_pi).tolist()
    lab.handle({"name": "value_iteration"})
    V_star, pi_star = dp.value_iteration(mdp)
    np.testing.assert_array_equal(lab.V, V_star)
    np.testing.assert_array_equal(lab.policy, pi_star)
    lab.handle({"name": "reset"})
    assert not lab.V.any() and lab.sweeps == 0
    np.testing.assert_array_equal(lab.policy, uniform_random(11, 4))


def test_evaluation_of_a_policy_that_never_ends_at_gamma_one_is_refused_before_the_call():
    mdp = make_mdp("Gridworld4x4-v0")  # gamma 1, -1 per step
    always_left = np.zeros((16, 4))
    always_left[:, 0] = 1.0  # bumps for ever in the left column (but the corner)
    assert "never ends from" in evaluation_problem(mdp, always_left)
    assert evaluation_problem(mdp, uniform_random(16, 4)) is None
    lab = LabModel(reference(), "Gridworld4x4-v0", policy=always_left)
    lab.handle({"name": "evaluate"})
    assert lab.message_kind == "error" and "V_pi is infinite" in lab.message


# ------------------------------------------------------------------ stubs and failures
def test_stubs_grey_out_their_buttons_with_the_demos_line():
    lab = LabModel(Code("exercises"))
    disabled = lab.disabled()
    assert disabled["sweep"] == "bellman_expectation_backup in exercises/dp.py is not implemented yet"
    assert disabled["improve"] == "q_from_v in exercises/dp.py is not implemented yet"
    assert disabled["agent_step"] == "epsilon_greedy in exercises/q_learning.py is not implemented yet"
    lab.handle({"name": "sweep"})
    assert lab.message == disabled["sweep"] and lab.message_kind == "missing"
    assert lab.view()["disabled"] == disabled


def test_a_stub_called_by_a_written_function_is_named_and_its_button_greyed():
    """bellman_expectation_backup written, q_from_v (which it calls) still a stub: the message names q_from_v."""
    namespace = {"q_from_v": impl.load_module("exercises", "dp").q_from_v}

    def bellman_expectation_backup(mdp, policy, V):
        return np.sum(policy * namespace["q_from_v"](mdp, V), axis=1)

    namespace["bellman_expectation_backup"] = bellman_expectation_backup
    lab = LabModel(Code("exercises", {"dp": namespace}))
    assert "sweep" not in lab.disabled() and "improve" in lab.disabled()
    lab.handle({"name": "sweep"})
    assert lab.message == "q_from_v in this notebook is not implemented yet"
    assert lab.disabled()["sweep"] == lab.message


def test_an_exception_of_the_students_code_names_function_and_line(tmp_path):
    code = student(tmp_path, dp=(PROJECT / "solutions" / "dp.py").read_text().replace(
        "    V_new = np.sum(policy * Q, axis=1)\n", "    V_new = np.sum(policy * Q, axis=1)\n    V_new[99] = 1.0\n"))
    line = next(number for number, text in enumerate((tmp_path / "dp.py").read_text().splitlines(), 1)
                if "V_new[99]" in text)
    lab = LabModel(code)
    lab.handle({"name": "sweep"})
    assert lab.message_kind == "error"
    assert lab.message.startswith(f"bellman_expectation_backup in {code.label('dp')} raised IndexError: index 99")
    assert lab.message.endswith(f"(at line {line})")
    lab.handle({"name": "evaluate"})  # the widget goes on: the other buttons still work
    assert lab.message_kind == "info"


def test_a_wrong_shape_is_one_line_naming_the_function(tmp_path):
    code = student(tmp_path, dp="""
        import numpy as np
        def bellman_expectation_backup(mdp, policy, V):
            return np.zeros(3)
    """)
    lab = LabModel(code)
    lab.handle({"name": "sweep"})
    assert lab.message == "bellman_expectation_backup returned shape (3,); expected (11,)"


def test_a_file_that_does_not_import_is_one_line_on_every_button_that_needs_it(tmp_path):
    code = student(tmp_path, dp="def q_from_v(mdp, V:\n    pass\n")
    lab = LabModel(code)
    assert "has a syntax error at line 1" in lab.disabled()["sweep"]
    lab.handle({"name": "improve"})
    assert lab.message_kind in ("missing", "error") and "syntax error at line 1" in lab.message


def test_non_finite_values_are_shown_as_text_and_the_view_stays_json(tmp_path):
    code = student(tmp_path, dp="""
        import numpy as np
        def bellman_expectation_backup(mdp, policy, V):
            return np.full(mdp.n_states, np.nan)
    """)
    lab = LabModel(code)
    lab.handle({"name": "sweep"})
    view = lab.view()
    assert view["values"] == ["nan"] * 11
    json.dumps(view, allow_nan=False)


def test_stub_detection_reads_the_body_not_the_docstring():
    def written(x):
        """Never raise NotImplementedError here."""
        return x

    def stub(x):
        x = 2 * x
        raise NotImplementedError("write it")

    assert not is_stub(written) and is_stub(stub)
    assert is_stub(impl.load_module("exercises", "td").td0_update)
    assert not is_stub(td.td0_update)


# ------------------------------------------------------------------ the agent
def _env(name: str, seed: int):
    from gymnasium.wrappers import TimeLimit

    from course_rl.env import TabularEnv

    env = TimeLimit(TabularEnv(make_mdp(name)), max_episode_steps=max_episode_steps(name))
    env.reset(seed=seed)
    return env


@pytest.mark.parametrize("seed", [0, 7])
@pytest.mark.parametrize(("algorithm", "name"), [("td0", "PolicyEvaluation-v0"), ("sarsa", "PolicyEvaluation-v0"),
                                                 ("q_learning", "PolicyEvaluation-v0"), ("sarsa", "CliffWalking-v0"),
                                                 ("q_learning", "CliffWalking-v0")])
def test_the_labs_episodes_are_the_exercises_whole_episode_functions(algorithm, name, seed):
    """From the start, N episodes of the lab's steps = the reference's td0_policy_evaluation / sarsa / q_learning.

    Same env seed and Generator ([seed, 1]): the lab calls the per-step
    functions in the documented order, so the tables and returns are equal, bit for bit.
    """
    episodes, alpha, epsilon = (10 if name == "CliffWalking-v0" else 30), 0.5, 0.1
    lab = LabModel(reference(), name, seed=seed, algorithm=algorithm)
    lab.handle({"name": "set", "field": "alpha", "value": alpha})
    lab.handle({"name": "set", "field": "epsilon", "value": epsilon})
    lab.handle({"name": "agent_episodes", "n": episodes})
    assert lab.message_kind == "info", lab.message
    mdp, rng = make_mdp(name), np.random.default_rng([seed, 1])
    if algorithm == "td0":
        V = td.td0_policy_evaluation(_env(name, seed), uniform_random(mdp.n_states, mdp.n_actions), mdp.gamma,
                                     alpha, episodes, rng)
        np.testing.assert_array_equal(lab.agent.table, V)
    else:
        run = ql.sarsa if algorithm == "sarsa" else ql.q_learning
        Q, returns = run(_env(name, seed), mdp.gamma, alpha, epsilon, episodes, rng)
        np.testing.assert_array_equal(lab.agent.table, Q)
        np.testing.assert_array_equal(lab.agent.returns, returns)
    assert len(lab.agent.returns) == episodes


def test_one_step_shows_the_position_and_the_transition():
    lab = LabModel(reference(), algorithm="q_learning")
    lab.handle({"name": "agent_step"})
    last = lab.agent.last
    assert last.s == 7  # the start S
    view = lab.view()
    assert view["layer"] == "agent" and view["agent"]["steps"] == 1
    assert view["agent"]["position"] == list(lab.mdp.grid.cells[last.s_next])
    assert lab.message.startswith("s = (2,0), a = ") and "δ = " in lab.message
    assert view["show_q"] and view["q"] == lab.agent.table.tolist()


def test_the_agent_values_are_whatever_the_students_update_makes_them(tmp_path):
    """A wrong td0_update (+1, returns 7) shows as such: the lab computes no value of its own."""
    code = student(tmp_path, td="""
        def td0_update(V, s, r, s_next, terminated, alpha, gamma):
            V[s] += 1.0
            return 7
    """)
    lab = LabModel(code, algorithm="td0")
    lab.handle({"name": "agent_step"})
    assert lab.agent.last.delta == 7.0 and lab.agent.table[7] == 1.0 and lab.agent.table.sum() == 1.0


def test_agent_step_is_pure_in_the_state_it_is_given():
    mdp = make_mdp("PolicyEvaluation-v0")
    agent = AgentState.fresh("q_learning", mdp)
    table_before = agent.table.copy()
    env = _env("PolicyEvaluation-v0", 0)
    after = agent_step(reference(), env, np.random.default_rng(0), agent, policy=uniform_random(11, 4),
                       epsilon=0.5, alpha=0.5, gamma=0.9)
    np.testing.assert_array_equal(agent.table, table_before)
    assert agent.s is None and after.steps == 1


def test_a_failing_update_is_one_line_and_the_next_click_starts_a_new_episode(tmp_path):
    code = student(tmp_path, q_learning=(PROJECT / "solutions" / "q_learning.py").read_text().replace(
        "    delta = target - Q[s, a]\n    Q[s, a] += alpha * delta\n    return float(delta)\n"
        "    ### END SOLUTION\n\n\ndef sarsa_update",
        "    raise KeyError('oops')\n    ### END SOLUTION\n\n\ndef sarsa_update"))
    lab = LabModel(code)
    lab.handle({"name": "agent_step"})
    assert lab.message.startswith("q_learning_update in ") and "raised KeyError: 'oops' (at line" in lab.message
    assert lab.agent.s is None
    lab.handle({"name": "set", "field": "algorithm", "value": "sarsa"})
    lab.handle({"name": "agent_episode"})
    assert lab.message_kind == "info" and len(lab.agent.returns) == 1


@pytest.mark.parametrize(("field", "value", "words"), [
    ("epsilon", 1.5, "ε must be in [0, 1]"), ("alpha", 0, "α must be in (0, 1]"),
    ("algorithm", "dqn", "unknown algorithm 'dqn'"), ("episodes", 10**6, "episodes per click must be 1..5000"),
    ("gamma", "x", "γ must be a number"),
])
def test_bad_settings_are_one_line(field, value, words):
    lab = LabModel(reference())
    lab.handle({"name": "set", "field": field, "value": value})
    assert lab.message_kind == "error" and words in lab.message and "\n" not in lab.message


def test_reload_reads_a_changed_file_again(tmp_path):
    code = student(tmp_path)
    lab = LabModel(code)
    assert "sweep" in lab.disabled()
    (tmp_path / "dp.py").write_text((PROJECT / "solutions" / "dp.py").read_text())
    lab.handle({"name": "reload"})
    assert "sweep" not in lab.disabled()
    lab.handle({"name": "sweep"})
    assert lab.message_kind == "info"


def test_a_notebook_namespace_is_read_at_every_call():
    namespace = {"bellman_expectation_backup": lambda mdp, policy, V: np.ones(mdp.n_states)}
    lab = LabModel(Code("exercises", {"dp": namespace}))
    lab.handle({"name": "sweep"})
    assert lab.V.tolist() == [1.0] * 11
    namespace["bellman_expectation_backup"] = lambda mdp, policy, V: np.full(mdp.n_states, 2.0)  # the cell run again
    lab.handle({"name": "sweep"})
    assert lab.V.tolist() == [2.0] * 11
    assert lab.view()["implementation"] == "exercises/ (dp from this notebook)"


# ------------------------------------------------------------------ the notebooks' cell and the widget
def test_open_lab_without_anywidget_or_outside_a_notebook_is_one_line(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "anywidget" else real(name, *a))
    assert open_lab({}, "dp") is None
    assert capsys.readouterr().out == NO_ANYWIDGET + "\n"
    monkeypatch.setattr(importlib.util, "find_spec", real)
    if real("anywidget") is not None:
        assert open_lab({}, "dp") is None
        assert capsys.readouterr().out == NOT_IN_A_NOTEBOOK + "\n"


@pytest.mark.parametrize("module", ["dp", "td", "q_learning"])
def test_the_notebooks_end_with_the_play_with_it_lines(module):
    from course_rl import notebooks

    last = [cell for cell in notebooks.build_notebook(module).cells if cell.cell_type == "code"][-1]
    assert f'lab = open_lab(globals(), "{module}", env_id=' in last.source.splitlines()[-1]


def test_the_widget_holds_the_model_and_redraws_on_a_message():
    pytest.importorskip("anywidget", reason="the widget needs the notebook extra (anywidget)")
    from course_rl.lab import GridLab

    widget = GridLab("solutions")
    sent: list[set] = []  # the traits each click's one message holds
    widget.send_state = lambda key=None: sent.append(set(key) if key is not None else {"all"})
    widget.click("sweep")
    assert widget.view["dp"]["sweeps"] == 1 and widget.full_view() == widget.model.view()
    assert sent == [{"values", "view"}]  # not the map, not the policy: unchanged
    widget._on_message(widget, {"type": "action", "name": "sweep", "id": "c9"}, [])
    assert widget.view["answer_to"] == "c9" and widget.view["seq"] == 2
    widget.click("improve")
    assert sent[-1] == {"policy", "q", "view"}  # improve changes the policy, not V
    widget.click("edit", row=2, col=1, tool="cycle")  # a wall: the new map is sent
    assert "layout" in sent[-1] and len([c for c in widget.layout["cells"] if c["kind"] == "wall"]) == 2
    assert widget.full_view() == widget.model.view()


def test_beside_a_reference_the_widget_sends_a_table_equal_to_the_students_as_one_word(tmp_path):
    pytest.importorskip("anywidget", reason="the widget needs the notebook extra (anywidget)")
    from course_rl.lab import GridLab

    buggy = _solutions_with("dp", "    V_new = np.sum(policy * Q, axis=1)\n", "    V_new = np.max(Q, axis=1)\n")
    widget = GridLab(str(student(tmp_path, dp=buggy).source))
    widget.click("sweep")
    assert widget.ref_policy == "yours" and widget.ref_values != "yours"  # the same uniform policy; other V
    assert widget.full_view() == widget.model.view()


def test_the_play_line_in_a_kernel_shows_the_widget_or_one_line_without_anywidget():
    """In a real kernel: the widget where anywidget is installed, else the one line (the suite's .[test] install)."""
    import importlib.util

    import nbformat
    from nbclient import NotebookClient

    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "from course_rl.lab import open_lab\nlab = open_lab({}, 'dp', source='solutions')")])
    NotebookClient(notebook, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(PROJECT)}}).execute()
    outputs = notebook.cells[0].outputs
    if importlib.util.find_spec("anywidget") is None:
        assert [o.get("text") for o in outputs] == [NO_ANYWIDGET + "\n"]
    else:
        assert [o.output_type for o in outputs] == ["display_data"]
        assert "application/vnd.jupyter.widget-view+json" in outputs[0]["data"]


# ------------------------------------------------------------------ the reference beside the student's code
SOLUTIONS = {name: (PROJECT / "solutions" / f"{name}.py").read_text() for name in ("dp", "td", "q_learning")}


def _solutions_with(module: str, old: str, new: str) -> str:
    assert SOLUTIONS[module].count(old) == 1, old
    return SOLUTIONS[module].replace(old, new)


def paired(code: Code, *args, **options) -> LabModel:
    """The lab on ``code`` with the course's solutions beside it (the widget's default in this checkout)."""
    lab = LabModel(code, *args, reference="auto", **options)
    assert lab.reference_status == "shown" and lab.twin is not None, lab.reference_line
    return lab


def test_the_default_reference_is_the_courses_solutions_and_runs_beside_the_students_code():
    lab = paired(Code("exercises"))
    assert lab.twin.code.describe() == "solutions/" and lab.twin.mdp is lab.mdp
    view = lab.view()
    assert view["reference"]["status"] == "shown" and view["reference"]["line"] == "reference: solutions/"
    json.dumps(view, allow_nan=False)


def test_where_no_reference_is_present_one_line_says_where_it_appears(monkeypatch, tmp_path):
    from course_rl.lab import code as lab_code

    handout = tmp_path / "handout"
    handout.mkdir()
    (handout / impl.HANDOUT_MARKER).write_text("")
    monkeypatch.setattr(impl, "find_course_repository", lambda cwd=None: None)
    monkeypatch.setattr(impl, "local_project", lambda: handout)
    assert lab_code.default_reference() is None  # a student's handout: no solutions/
    lab = LabModel(Code("solutions"), reference="auto")
    assert lab.twin is None and lab.view()["reference"] == {"status": "none", "line": lab_code.NO_REFERENCE}
    lab.handle({"name": "sweep"})
    assert lab.message_kind == "info" and lab.sweeps == 1  # the lab works as before
    (handout / "solutions").mkdir()  # the instructor copies the solutions in after the due date
    (handout / "solutions" / "dp.py").write_text(SOLUTIONS["dp"])
    assert lab_code.default_reference() == (handout / "solutions").resolve()


def test_the_students_own_source_as_reference_is_one_line_and_no_twin():
    lab = LabModel(Code("solutions"), reference="auto")
    assert lab.twin is None and lab.reference_status == "same"
    assert lab.reference_line == ("reference: solutions/ is your code's own source, so there is no second grid "
                                  "to compare with")
    assert LabModel(Code("solutions"), reference=None).view()["reference"] == {"status": "off", "line": ""}


def test_a_reference_folder_that_is_not_there_is_a_one_line_error(tmp_path):
    with pytest.raises(ValueError, match=r"^reference: implementation folder .*nowhere not found") as caught:
        LabModel(Code("solutions"), reference=tmp_path / "nowhere")
    assert "\n" not in str(caught.value)


def test_a_correct_copy_shows_no_difference(tmp_path):
    lab = paired(student(tmp_path, **SOLUTIONS))
    for action in ("sweep", "sweep", "evaluate", "improve", "sweep", "value_iteration"):
        lab.handle({"name": action})
        reference = lab.view()["reference"]
        assert reference["differ"] == [] and "max |V_you − V_ref| = 0" in reference["compare"], reference
    np.testing.assert_array_equal(lab.V, lab.twin.V)


def test_a_backup_that_is_off_shows_where_and_by_how_much(tmp_path):
    """dp.py whose backup forgets the discount on the next state's value: the twin grid shows what it should be."""
    buggy = _solutions_with("dp", "    V_new = np.sum(policy * Q, axis=1)\n",
                            "    V_new = np.sum(policy * Q, axis=1) * 0.99\n")
    lab = paired(student(tmp_path, dp=buggy))
    mdp, policy = make_mdp("PolicyEvaluation-v0"), uniform_random(11, 4)
    V_ref = np.zeros(11)
    for _ in range(3):
        lab.handle({"name": "sweep"})
        V_ref = dp.bellman_expectation_backup(mdp, policy, V_ref)
    reference = lab.view()["reference"]
    assert reference["values"] == V_ref.tolist()  # the reference's own three sweeps, beside the student's
    gap = np.abs(lab.V - V_ref)
    expected = [s for s in range(11) if gap[s] > 1e-6]
    assert expected and reference["differ"] == expected
    assert reference["compare"] == (f"after the same 3 presses: max |V_you − V_ref| = {gap.max():.3g}; "
                                    "policy: the same (outlined where they differ)")


def test_a_stub_on_the_students_side_leaves_the_reference_running_and_says_they_are_not_compared():
    lab = paired(Code("exercises"))
    lab.handle({"name": "sweep"})  # greyed out in the widget; sent anyway
    assert lab.message == "bellman_expectation_backup in exercises/dp.py is not implemented yet"
    reference = lab.view()["reference"]
    assert lab.twin.sweeps == 1 and reference["values"] == lab.twin.V.tolist() and lab.twin.message_kind == "info"
    assert reference["compare"].startswith("not compared: a press failed on one side")
    lab.handle({"name": "reset"})
    assert lab.view()["reference"]["compare"].startswith("max |V_you − V_ref| = 0")


def test_a_reference_that_raises_leaves_the_students_side_running(tmp_path):
    broken = student(tmp_path, dp=_solutions_with("dp", "    V_new = np.sum(policy * Q, axis=1)\n",
                                                  "    raise RuntimeError('broken reference')\n"))
    lab = LabModel(Code("solutions"), reference=broken)
    lab.handle({"name": "sweep"})
    assert lab.message_kind == "info" and lab.sweeps == 1
    reference = lab.view()["reference"]
    assert reference["message_kind"] == "error" and "raised RuntimeError: broken reference" in reference["message"]
    assert reference["compare"].startswith("not compared")


def test_an_edit_is_checked_once_and_the_reference_runs_on_the_same_model(tmp_path):
    lab = paired(student(tmp_path, **SOLUTIONS))
    lab.handle({"name": "edit", "row": 2, "col": 1, "tool": "cycle"})
    assert lab.twin.mdp is lab.mdp and lab.twin.mdp.n_states == 10
    lab.handle({"name": "edit", "row": 0, "col": 3, "tool": "cycle"})  # refused: the only goal
    assert lab.message.startswith("edit refused") and lab.twin.mdp is lab.mdp
    lab.handle({"name": "set", "field": "gamma", "value": 0.5})
    assert lab.twin.mdp is lab.mdp and lab.mdp.gamma == 0.5


@pytest.mark.parametrize("algorithm", ["td0", "sarsa", "q_learning"])
def test_a_correct_agent_agrees_draw_for_draw(tmp_path, algorithm):
    lab = paired(student(tmp_path, **SOLUTIONS), algorithm=algorithm)
    lab.handle({"name": "agent_episodes", "n": 25})
    lab.handle({"name": "agent_step"})
    assert lab.divergence is None and lab.checked_steps == lab.agent.steps > 25
    reference = lab.view()["reference"]
    table = "V" if algorithm == "td0" else "Q"
    assert reference["compare"].startswith(f"the runs agree draw for draw ({lab.agent.steps} steps): "
                                           f"max |{table}_you − {table}_ref| = 0")
    assert reference["differ"] == []


def test_a_wrong_update_is_caught_at_the_step_where_it_wrote_another_number(tmp_path):
    """q_learning_update with the discount left out: same transitions and draws until the first step whose
    target bootstraps from a non-zero Q(s', .); there it writes another value, and the line says so."""
    buggy = _solutions_with("q_learning", "    target = r if terminated else r + gamma * np.max(Q[s_next])\n",
                            "    target = r if terminated else r + np.max(Q[s_next])\n")
    lab = paired(student(tmp_path, q_learning=buggy), gamma=0.9)
    lab.handle({"name": "agent_episodes", "n": 30})
    found = lab.divergence
    assert found is not None and found.kind == "values" and found.mine != found.theirs
    # The twin's own table at that step is the reference's q_learning over the same seeds: recomputed here.
    line = lab.view()["reference"]["compare"]
    assert line.startswith(f"same draws and transitions up to step {found.step} (") and \
        "where your q_learning_update wrote Q = " in line and "max |Q_you − Q_ref| = " in line


def _epsilon_greedy(body: str) -> str:
    start = SOLUTIONS["q_learning"].index("    if rng.random() < epsilon:\n        return int(rng.integers(")
    end = SOLUTIONS["q_learning"].index("    ### END SOLUTION", start)
    return SOLUTIONS["q_learning"][:start] + textwrap.indent(textwrap.dedent(body), "    ") + \
        SOLUTIONS["q_learning"][end:]


def test_an_epsilon_greedy_that_draws_otherwise_is_a_different_sample_not_a_wrong_value(tmp_path):
    """A correct epsilon-greedy that draws in another order (action first, then explore/exploit): the runs are
    different samples from the first step, and the lab says so rather than calling the values wrong."""
    other_order = _epsilon_greedy("""
        explore_action = int(rng.integers(len(q_values)))
        if rng.random() < epsilon:
            return explore_action
        best_actions = np.flatnonzero(q_values == q_values.max())
        return int(best_actions[rng.integers(len(best_actions))])
    """)
    lab = paired(student(tmp_path, q_learning=other_order))
    lab.handle({"name": "agent_episodes", "n": 5})
    assert lab.divergence is not None and lab.divergence.kind == "drew" and lab.divergence.step == 1
    assert lab.view()["reference"]["differ"] == []  # different samples: no cell is outlined as if it were wrong
    assert not np.array_equal(lab.agent.table, lab.twin.agent.table)
    assert lab.view()["reference"]["compare"].startswith(
        "the runs drew differently from step 1 (your epsilon_greedy uses rng otherwise than the reference's): from "
        "there they are different samples, so their values may differ with neither wrong; max |Q_you − Q_ref| = ")


def test_an_epsilon_greedy_that_picks_another_action_from_the_same_draws_is_said_so(tmp_path):
    last_of_ties = _epsilon_greedy("""
        if rng.random() < epsilon:
            return int(rng.integers(len(q_values)))
        best_actions = np.flatnonzero(q_values == q_values.max())[::-1]
        return int(best_actions[rng.integers(len(best_actions))])
    """)
    lab = paired(student(tmp_path, q_learning=last_of_ties))
    lab.handle({"name": "agent_episodes", "n": 5})
    assert lab.divergence is not None and lab.divergence.kind == "chose"
    assert f"from step {lab.divergence.step} your epsilon_greedy chose another action" in \
        lab.view()["reference"]["compare"]


def test_a_failing_agent_click_on_one_side_stops_the_comparison_until_reset(tmp_path):
    lab = paired(Code("exercises"))
    lab.handle({"name": "agent_step"})  # the student's epsilon_greedy is a stub; the reference steps
    assert lab.message_kind == "missing" and lab.twin.agent.steps == 1 and lab.agent.steps == 0
    lab.handle({"name": "set", "field": "layer", "value": "agent"})
    assert lab.view()["reference"]["compare"].startswith("not compared: an agent click failed on one side")
    lab.handle({"name": "agent_reset"})
    assert lab.twin.agent.steps == 0 and not lab.agent_failed
