"""TabularMDP: validation, read-only arrays, and from_gymnasium against Gymnasium's own tables."""

from __future__ import annotations

import numpy as np
import pytest

from course_rl import GridLayout, TabularMDP


def _two_state(**overrides):
    """A valid 2-state, 2-action MDP (state 1 terminal); ``overrides`` replace constructor arguments."""
    P = np.zeros((2, 2, 2))
    P[0, 0] = [0.5, 0.5]
    P[0, 1] = [0.0, 1.0]
    P[1, :, 1] = 1.0
    arguments = dict(P=P, R=np.array([[1.0, 2.0], [0.0, 0.0]]), gamma=0.9,
                     terminal=np.array([False, True]), initial=np.array([1.0, 0.0]))
    arguments.update(overrides)
    return arguments


def _build(**overrides):
    arguments = _two_state(**overrides)
    P, R, gamma = arguments.pop("P"), arguments.pop("R"), arguments.pop("gamma")
    return TabularMDP(P, R, gamma, **arguments)


def test_valid_model_and_attributes():
    mdp = _build()
    assert (mdp.n_states, mdp.n_actions) == (2, 2)
    assert mdp.gamma == 0.9
    assert mdp.terminal.tolist() == [False, True]
    assert mdp.state_names == ("0", "1") and mdp.action_names == ("0", "1")
    np.testing.assert_allclose(mdp.reward_table()[0, 0], [1.0, 1.0])  # R broadcast over outcomes


def _bad_P(kind):
    P = _two_state()["P"].copy()
    if kind == "nan":
        P[0, 0, 0] = np.nan
    elif kind == "negative":
        P[0, 0] = [-0.5, 1.5]
    elif kind == "sum":
        P[0, 0] = [0.5, 0.4]
    return P


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(P=np.ones((2, 2))), "P must have shape"),
        (dict(P=np.ones((2, 2, 3)) / 3), "P must have shape"),
        (dict(P=np.zeros((0, 2, 0))), "P must have shape"),
        (dict(P=[["a"]]), "P must be an array of numbers"),
        (dict(P=_bad_P("nan")), "NaN"),
        (dict(P=_bad_P("negative")), "negative probability"),
        (dict(P=_bad_P("sum")), r"P\[0, 0, :\] sums to 0.9"),
        (dict(R=np.zeros(2)), "R must have shape"),
        (dict(R=np.array([[np.inf, 0.0], [0.0, 0.0]])), "R must be finite"),
        (dict(R=np.array([[np.nan, 0.0], [0.0, 0.0]])), "R must be finite"),
        (dict(outcome_rewards=np.zeros((2, 2))), "outcome_rewards must have the shape"),
        (dict(outcome_rewards=np.full((2, 2, 2), np.nan)), "outcome_rewards must be finite"),
        (dict(outcome_rewards=np.zeros((2, 2, 2))), "not the expectation of outcome_rewards"),
        (dict(gamma=1.5), r"gamma must be in \[0, 1\]"),
        (dict(gamma=-0.1), r"gamma must be in \[0, 1\]"),
        (dict(gamma="high"), "gamma must be a number"),
        (dict(gamma=1.0, terminal=None, initial=None, P=np.full((2, 2, 2), 0.5),
              R=np.zeros((2, 2))), "gamma = 1 needs terminal states"),
        (dict(terminal=np.array([True, False])), "terminal state 0 is not absorbing"),
        (dict(R=np.array([[1.0, 2.0], [0.0, 3.0]])), "terminal state 1 must have zero reward"),
        (dict(terminal=np.array([False, True, False])), "terminal must be a bool mask of shape"),
        (dict(terminal=np.array([0, 2])), "terminal must be a bool mask"),
        (dict(initial=np.array([1.0])), "initial must have shape"),
        (dict(initial=np.array([1.5, -0.5])), "initial must be non-negative"),
        (dict(initial=np.array([0.5, 0.4])), "initial must sum to 1"),
        (dict(state_names=["only one"]), "state_names must have 2 entries"),
        (dict(action_names=["a", "b", "c"]), "action_names must have 2 entries"),
        (dict(action_arrows=["<"]), "action_arrows must have 2 entries"),
        (dict(grid=GridLayout(1, 1, ((0, 0),))), "grid must place all 2 states"),
        (dict(grid="a 2x1 grid"), "grid must be a course_rl.GridLayout"),
        (dict(state_names=3), "state_names must be a sequence of 2 strings"),
        (dict(state_names="ab"), "state_names must be a sequence of 2 strings"),
        # numpy would silently drop the imaginary part (with only a ComplexWarning).
        (dict(P=_two_state()["P"].astype(complex)), "P must be an array of real numbers"),
        (dict(R=np.array([[1.0, 2.0j], [0.0, 0.0]])), "R must be an array of real numbers"),
    ],
    ids=lambda value: value if isinstance(value, str) else "",
)
def test_each_validation_error_names_the_problem(overrides, message):
    with pytest.raises(ValueError, match=message):
        _build(**overrides)


def test_every_state_terminal_has_nowhere_to_start():
    P = np.zeros((1, 1, 1))
    P[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="nowhere to start"):
        TabularMDP(P, np.zeros((1, 1)), 0.9, terminal=[True])


def test_outcome_rewards_consistent_with_R_are_accepted():
    outcome = np.zeros((2, 2, 2))
    outcome[0, 0] = [0.0, 2.0]  # 0.5 * 0 + 0.5 * 2 = 1 = R[0, 0]
    outcome[0, 1, 1] = 2.0
    mdp = _build(outcome_rewards=outcome)
    np.testing.assert_array_equal(mdp.reward_table(), outcome)


def test_arrays_are_read_only_copies():
    arguments = _two_state()
    P = arguments["P"]
    mdp = _build(P=P)
    P[0, 0] = [1.0, 0.0]  # the caller's array changes; the model must not
    assert mdp.P[0, 0, 0] == 0.5
    for name in ("P", "R", "terminal", "initial"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(mdp, name)[0] = 0


def test_with_gamma_keeps_everything_else():
    mdp = _build(state_names=["start", "end"])
    other = mdp.with_gamma(0.5)
    assert other.gamma == 0.5 and mdp.gamma == 0.9
    np.testing.assert_array_equal(other.P, mdp.P)
    assert other.state_names == ("start", "end")


def test_default_initial_is_uniform_over_non_terminal_states():
    mdp = _build(initial=None)
    np.testing.assert_array_equal(mdp.initial, [1.0, 0.0])


# ----------------------------------------------------------- from_gymnasium
def _gym_tables(env):
    """Gymnasium's P[s][a] as dense arrays (probabilities, prob-weighted rewards) and its terminal set."""
    table = env.unwrapped.P
    n_states, n_actions = len(table), len(table[0])
    P = np.zeros((n_states, n_actions, n_states))
    reward_mass = np.zeros_like(P)
    entered_on_termination = set()
    for s in range(n_states):
        for a in range(n_actions):
            for prob, s_next, reward, done in table[s][a]:
                P[s, a, s_next] += prob
                reward_mass[s, a, s_next] += prob * reward
                if done:
                    entered_on_termination.add(int(s_next))
    return P, reward_mass, entered_on_termination


@pytest.mark.parametrize("env_id, kwargs", [
    ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": True}),
    ("FrozenLake-v1", {"map_name": "8x8", "is_slippery": True}),
    ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": False}),
    ("CliffWalking-v1", {}),
])
def test_from_gymnasium_matches_gymnasiums_tables(env_id, kwargs):
    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    mdp = TabularMDP.from_gymnasium(env, 0.95)
    P, reward_mass, terminal_set = _gym_tables(env)
    assert terminal_set, "these envs have terminal states"
    assert set(np.flatnonzero(mdp.terminal).tolist()) == terminal_set
    non_terminal = ~mdp.terminal
    # Non-terminal rows: exactly Gymnasium's probabilities and rewards.
    np.testing.assert_allclose(mdp.P[non_terminal], P[non_terminal], atol=1e-12)
    np.testing.assert_allclose((mdp.P * mdp.reward_table())[non_terminal], reward_mass[non_terminal], atol=1e-12)
    np.testing.assert_allclose(mdp.R[non_terminal], reward_mass[non_terminal].sum(axis=2), atol=1e-12)
    # Terminal rows: absorbing with zero reward, whatever Gymnasium's table says.
    for t in np.flatnonzero(mdp.terminal):
        np.testing.assert_array_equal(mdp.P[t, :, t], 1.0)
        np.testing.assert_array_equal(mdp.R[t], 0.0)
    np.testing.assert_allclose(mdp.initial, env.unwrapped.initial_state_distrib)
    assert mdp.gamma == 0.95


def test_cliffwalking_goal_is_absorbing_in_our_model_though_not_in_gymnasiums_table():
    import gymnasium as gym

    env = gym.make("CliffWalking-v1")
    goal = 47
    gym_row = env.unwrapped.P[goal][0]  # "up" from the goal, in Gymnasium's own table
    assert [(p, int(s)) for p, s, _, _ in gym_row] != [(1.0, goal)], "Gymnasium's goal row is not absorbing"
    mdp = TabularMDP.from_gymnasium(env, 1.0)
    assert mdp.terminal[goal] and mdp.terminal.sum() == 1
    np.testing.assert_array_equal(mdp.P[goal, :, goal], 1.0)
    np.testing.assert_array_equal(mdp.R[goal], 0.0)


def test_from_gymnasium_merges_duplicate_outcomes():
    class Fake:
        # state 0, action 0: two entries for next state 1 (rewards 1 and 3, prob 0.25 each)
        P = {0: {0: [(0.25, 1, 1.0, False), (0.25, 1, 3.0, False), (0.5, 0, 0.0, False)]},
             1: {0: [(1.0, 1, 0.0, False)]}}

    mdp = TabularMDP.from_gymnasium(Fake(), 0.9)
    np.testing.assert_allclose(mdp.P[0, 0], [0.5, 0.5])
    assert mdp.reward_table()[0, 0, 1] == pytest.approx(2.0)
    assert mdp.R[0, 0] == pytest.approx(1.0)


def test_from_gymnasium_without_a_table_is_a_clear_error():
    with pytest.raises(ValueError, match="no transition table"):
        TabularMDP.from_gymnasium(object(), 0.9)
