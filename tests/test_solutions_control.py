"""solutions/q_learning.py: exploration rules, updates by hand, and Sutton & Barto's
Example 6.6 (cliff walking: Q-learning's path along the edge vs SARSA's safer one).

Statistical checks state their false-failure probability in their docstrings.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from course_rl import TabularMDP
from course_rl.impl import load_module

ql = load_module("solutions", "q_learning")


def within_six_sd(count, n, p):
    """|count - n p| < 6 sd of Binomial(n, p): false failure < 2e-9 (normal tail, same order for the binomial)."""
    return abs(count - n * p) < 6 * math.sqrt(n * p * (1 - p))


# ------------------------------------------------------------------ exploration
def test_epsilon_greedy_zero_is_greedy():
    rng = np.random.default_rng(0)
    assert all(ql.epsilon_greedy(np.array([0.0, 2.0, 1.0]), 0.0, rng) == 1 for _ in range(200))


def test_epsilon_greedy_frequencies():
    """Each count within 6 sd of its binomial mean (per assertion false failure < 2e-9)."""
    rng = np.random.default_rng(1)
    n = 6000
    # Ties broken uniformly: Q = (1, 1, 0) greedy -> actions 0 and 1 with probability 1/2 each.
    actions = np.array([ql.epsilon_greedy(np.array([1.0, 1.0, 0.0]), 0.0, rng) for _ in range(n)])
    assert set(actions.tolist()) == {0, 1} and within_six_sd(np.sum(actions == 0), n, 0.5)
    # epsilon = 0.3, unique best of 4: P(best) = 0.7 + 0.3 / 4 = 0.775, each other 0.075.
    actions = np.array([ql.epsilon_greedy(np.array([0.0, 0.0, 5.0, 0.0]), 0.3, rng) for _ in range(n)])
    assert within_six_sd(np.sum(actions == 2), n, 0.775)
    assert all(within_six_sd(np.sum(actions == a), n, 0.075) for a in (0, 1, 3))
    # epsilon = 1: uniform over all actions, the greedy one included.
    actions = np.array([ql.epsilon_greedy(np.array([9.0, 0.0]), 1.0, rng) for _ in range(n)])
    assert within_six_sd(np.sum(actions == 0), n, 0.5)


def test_epsilon_out_of_range_is_a_value_error():
    with pytest.raises(ValueError, match="epsilon"):
        ql.epsilon_greedy(np.zeros(2), 1.5, np.random.default_rng(0))


def test_boltzmann_frequencies_and_stability():
    rng = np.random.default_rng(2)
    n = 6000
    # softmax(1 * (0, ln 3)) = (1/4, 3/4); shifting all values by 1e6 changes nothing.
    for shift in (0.0, 1e6):
        with np.errstate(over="raise", invalid="raise"):
            actions = np.array([ql.boltzmann(np.array([0.0, math.log(3.0)]) + shift, 1.0, rng) for _ in range(n)])
        assert within_six_sd(np.sum(actions == 1), n, 0.75)
    # beta = 0: uniform; huge beta: the argmax.
    actions = np.array([ql.boltzmann(np.array([5.0, -5.0]), 0.0, rng) for _ in range(n)])
    assert within_six_sd(np.sum(actions == 0), n, 0.5)
    with np.errstate(over="raise", invalid="raise"):
        assert all(ql.boltzmann(np.array([1.0, 2.0, 0.0]), 1e6, rng) == 1 for _ in range(100))


# ------------------------------------------------------------------ updates
def test_q_learning_update_by_hand():
    Q = np.array([[0.0, 1.0], [2.0, 4.0]])
    # target = 1 + 0.5 * max(2, 4) = 3; delta = 3 - Q[0,0] = 3; Q[0,0] += 0.1 * 3.
    assert ql.q_learning_update(Q, 0, 0, 1.0, 1, False, 0.1, 0.5) == pytest.approx(3.0)
    assert Q[0, 0] == pytest.approx(0.3)
    # terminated: target = r = 1; delta = 1 - 1 = 0.
    assert ql.q_learning_update(Q, 0, 1, 1.0, 1, True, 0.1, 0.5) == pytest.approx(0.0)
    np.testing.assert_allclose(Q, [[0.3, 1.0], [2.0, 4.0]])


def test_sarsa_update_by_hand():
    Q = np.array([[0.0, 1.0], [2.0, 4.0]])
    # target = 1 + 0.5 * Q[1, a'=0] = 2; delta = 2; Q[0,0] += 0.5 * 2 = 1.
    assert ql.sarsa_update(Q, 0, 0, 1.0, 1, 0, False, 0.5, 0.5) == pytest.approx(2.0)
    assert Q[0, 0] == pytest.approx(1.0)
    # terminated: target = r = 0; delta = -1; Q[0,1] = 1 + 0.5 * (-1) = 0.5.
    assert ql.sarsa_update(Q, 0, 1, 0.0, 1, 1, True, 0.5, 0.5) == pytest.approx(-1.0)
    np.testing.assert_allclose(Q, [[1.0, 0.5], [2.0, 4.0]])


class ScriptedEnv(gym.Env):
    """Deterministic replay of a script of (next_state, reward, terminated, truncated); reset -> 0."""

    def __init__(self, script):
        self.observation_space = spaces.Discrete(3)
        self.action_space = spaces.Discrete(2)
        self.script = script

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return 0, {}

    def step(self, action):
        outcome = self.script[self.t]
        self.t += 1
        return outcome[0], outcome[1], outcome[2], outcome[3], {}


@pytest.mark.parametrize("algorithm", ["q_learning", "sarsa"])
def test_one_episode_by_hand(algorithm):
    # Script 0 -r=1-> 1 -r=2-> 0 -r=3-> 2 (terminated); alpha = gamma = 0.5, epsilon = 0 (greedy,
    # random ties).  Step 1: Q[0,a] = 0.5 (1 + 0.5*0) = 0.5.  Step 2: the best (Q-learning) or next
    # greedy (SARSA) value at 0 is 0.5: Q[1,b] = 0.5 (2 + 0.5*0.5) = 1.125.  Step 3 (terminated):
    # Q[0,a] = 0.5 + 0.5 (3 - 0.5) = 1.75.  Undiscounted return 1 + 2 + 3 = 6.
    env = ScriptedEnv(((1, 1.0, False, False), (0, 2.0, False, False), (2, 3.0, True, False)))
    Q, returns = getattr(ql, algorithm)(env, 0.5, 0.5, 0.0, 1, np.random.default_rng(0))
    np.testing.assert_allclose(np.sort(Q, axis=1), [[0.0, 1.75], [0.0, 1.125], [0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(returns, [6.0])


@pytest.mark.parametrize("algorithm", ["q_learning", "sarsa"])
def test_bootstrap_on_truncation(algorithm):
    # 0 -r=1-> 1, then 1 -r=2-> 0 truncated: Q[1,b] = 0.5 (2 + 0.5 * 0.5) = 1.125 with the bootstrap
    # on Q(0, .) = 0.5 (it would be 1.0 if truncation were treated as termination).
    env = ScriptedEnv(((1, 1.0, False, False), (0, 2.0, False, True)))
    Q, returns = getattr(ql, algorithm)(env, 0.5, 0.5, 0.0, 1, np.random.default_rng(0))
    np.testing.assert_allclose(np.sort(Q, axis=1), [[0.0, 0.5], [0.0, 1.125], [0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(returns, [3.0])


# ------------------------------------------------------------------ cliff walking
CLIFF = TabularMDP.from_gymnasium(gym.make("CliffWalking-v1"), 1.0)
START, GOAL = 36, 47  # bottom-left and bottom-right of the 4 x 12 grid; the cliff is between them
N_COLS = 12
CLIFF_SEEDS = range(1000, 1005)


def greedy_path(Q, max_len=100):
    """States visited by the greedy policy of Q from the start (CliffWalking-v1 is deterministic)."""
    s, path = START, [START]
    for _ in range(max_len):
        s = int(np.argmax(CLIFF.P[s, int(np.argmax(Q[s]))]))
        path.append(s)
        if s == GOAL:
            break
    return path


def cliff_run(name, seed):
    """(Q, episode_returns) of 500 episodes, epsilon = 0.1, alpha = 0.5, gamma = 1 (Sutton & Barto's settings)."""
    env = gym.make("CliffWalking-v1")
    env.reset(seed=seed)
    return getattr(ql, name)(env, 1.0, 0.5, 0.1, 500, np.random.default_rng([seed, 11]))


@pytest.fixture(scope="module")
def cliff_runs():
    return {(name, seed): cliff_run(name, seed) for seed in CLIFF_SEEDS for name in ("q_learning", "sarsa")}


OPTIMAL_PATH = [START] + [2 * N_COLS + col for col in range(N_COLS)] + [GOAL]  # up, 11 x right on row 2, down


def sarsa_path_problem(Q):
    """Why SARSA's greedy path is not "safer" (None if it is): a step into the cliff, or > 8 edge cells.

    The path follows argmax Q from the start until the goal or the first state it
    revisits (a greedy policy that loops never leaves the loop); it is safer when no
    step pays the cliff's -100 and it visits at most 8 distinct cells of row 2, next
    to the cliff (the optimal path visits all 12).
    """
    s, path = START, [START]
    for _ in range(CLIFF.n_states):
        a = int(np.argmax(Q[s]))
        if CLIFF.R[s, a] <= -100:
            return f"steps into the cliff from state {s}"
        s = int(np.argmax(CLIFF.P[s, a]))
        if s in path or s == GOAL:
            break
        path.append(s)
    on_edge_row = sum(state // N_COLS == 2 for state in path)
    return f"{on_edge_row} cells of the edge row" if on_edge_row > 8 else None


def online_gap(q_returns, sarsa_returns):
    """Mean return over episodes 100..499: SARSA's minus Q-learning's (positive: SARSA earns more)."""
    return float(sarsa_returns[100:].mean() - q_returns[100:].mean())


# False failures.  Constant alpha = 0.5 leaves Q noisy, so a single run can miss a
# property (the review's calibration found SARSA behind Q-learning online on 1 seed of
# 300, and, with the old "steps on row 2 in 100 greedy steps" count, SARSA's greedy
# path "unsafe" on 7 of 300: each a greedy loop next to the edge).  So the path
# properties must hold on at least 4 of the 5 seeds, and the online comparison is on the
# mean over the 5 seeds (as S&B's Figure 6.4 averages runs).  With per-seed failure
# rate p, P(2 or more of 5 fail) <= 10 p^2; CALIBRATION (python
# tests/test_solutions_control.py, seeds 0..299) has 0 failures of either path
# property, so p < 3/300 at 95% confidence (rule of three) and the false-failure
# probability of each path test is below 1e-3.  The online gap: see CALIBRATION.
CALIBRATION_SEEDS = 300
# Output of `python tests/test_solutions_control.py` (review run), pasted:
CALIBRATION = """seeds 0..299: Q-learning path not optimal on 0 []; SARSA path not safer on 0 []; online gap per
seed: mean 22.2, sd 5.0, min -2.0, below 0 on 1; mean of 5 seeds: 9.8 standard errors above 0"""


def test_q_learning_greedy_path_is_the_optimal_one_along_the_cliff(cliff_runs):
    """The greedy path of Q-learning is up, 11 steps right along the edge (row 2), down: 13 steps.

    On at least 4 of the 5 seeds (false failure < 1e-3, see CALIBRATION).
    """
    failed = [seed for seed in CLIFF_SEEDS if greedy_path(cliff_runs["q_learning", seed][0]) != OPTIMAL_PATH]
    assert len(failed) <= 1, f"not the optimal path on seeds {failed}"


def test_sarsa_greedy_path_is_safer(cliff_runs):
    """SARSA's greedy path never steps into the cliff and keeps (mostly) off the edge row.

    See ``sarsa_path_problem``; on at least 4 of the 5 seeds (false failure < 1e-3,
    see CALIBRATION).  Not asserted: that the greedy path reaches the goal (on some
    seeds the greedy action somewhere is a bump into a wall, a loop).
    """
    problems = {seed: sarsa_path_problem(cliff_runs["sarsa", seed][0]) for seed in CLIFF_SEEDS}
    failed = {seed: why for seed, why in problems.items() if why is not None}
    assert len(failed) <= 1, failed


def test_sarsa_earns_more_online_than_q_learning(cliff_runs):
    """As in S&B Figure 6.4: mean return over episodes 100..499, SARSA > Q-learning, averaged over the 5 seeds.

    False failure: per seed the gap has mean 22.2 and sd 5.0 (CALIBRATION, 300 seeds; one
    of them below 0, which is why a single seed is not asked to be ahead); the mean of
    5 seeds is 9.8 standard errors above 0 (normal tail < 1e-20).
    """
    gaps = []
    for seed in CLIFF_SEEDS:
        _, q_returns = cliff_runs["q_learning", seed]
        _, sarsa_returns = cliff_runs["sarsa", seed]
        assert q_returns.shape == sarsa_returns.shape == (500,)
        gaps.append(online_gap(q_returns, sarsa_returns))
    assert np.mean(gaps) > 0, gaps


# ------------------------------------------------------------------ Gymnasium's own envs
@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
@pytest.mark.parametrize("algorithm", ["q_learning", "sarsa"])
def test_runs_on_gymnasium_envs(env_id, algorithm):
    env = gym.make(env_id)
    env.reset(seed=0)
    Q, returns = getattr(ql, algorithm)(env, 0.99, 0.1, 0.2, 50, np.random.default_rng(0))
    mdp = TabularMDP.from_gymnasium(gym.make(env_id), 0.99)
    assert Q.shape == (mdp.n_states, mdp.n_actions) and returns.shape == (50,)
    assert np.all(np.isfinite(Q)) and np.all(Q[mdp.terminal] == 0.0)
    if env_id == "FrozenLake-v1":
        assert set(np.unique(returns)) <= {0.0, 1.0}
    else:
        assert np.all(returns <= -13)


def test_same_seeds_same_result():
    def run():
        env = gym.make("FrozenLake-v1")
        env.reset(seed=3)
        return ql.q_learning(env, 0.99, 0.1, 0.2, 30, np.random.default_rng(4))

    (Q1, r1), (Q2, r2) = run(), run()
    np.testing.assert_array_equal(Q1, Q2)
    np.testing.assert_array_equal(r1, r2)


if __name__ == "__main__":  # calibration: python tests/test_solutions_control.py [N_SEEDS]  (seeds 0..N-1)
    import sys

    n_seeds = int(sys.argv[1]) if len(sys.argv) > 1 else CALIBRATION_SEEDS
    q_fail, sarsa_fail, gaps = [], [], []
    for seed in range(n_seeds):
        (Q_q, r_q), (Q_s, r_s) = cliff_run("q_learning", seed), cliff_run("sarsa", seed)
        if greedy_path(Q_q) != OPTIMAL_PATH:
            q_fail.append(seed)
        if sarsa_path_problem(Q_s) is not None:
            sarsa_fail.append(seed)
        gaps.append(online_gap(r_q, r_s))
    gaps = np.array(gaps)
    z = gaps.mean() / (gaps.std(ddof=1) / np.sqrt(len(CLIFF_SEEDS)))
    print(f"seeds 0..{n_seeds - 1}: Q-learning path not optimal on {len(q_fail)} {q_fail}; SARSA path not safer "
          f"on {len(sarsa_fail)} {sarsa_fail}; online gap per seed: mean {gaps.mean():.1f}, sd {gaps.std(ddof=1):.1f}, "
          f"min {gaps.min():.1f}, below 0 on {int(np.sum(gaps <= 0))}; mean of {len(CLIFF_SEEDS)} seeds: "
          f"{z:.1f} standard errors above 0")
