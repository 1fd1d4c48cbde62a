"""solutions/mc.py and solutions/td.py: hand-computed cases on a scripted env, and
convergence to the exact DP values (a linear solve done here) over many seeds.

Statistical tests and their false-failure probabilities
--------------------------------------------------------
* ``test_first_visit_mc_on_random_walk_hoeffding``: a *derived* bound (Hoeffding,
  conditional on the number of episodes visiting each state), computed in the
  test itself and asserted below 1e-4 per run.
* The ``*_calibrated`` tests: thresholds set from 300 seeds run offline with
  the same settings (seeds 0..299, env.reset(seed=seed), rng =
  default_rng([seed, 7])), at about 1.5 x the largest error seen; the measured
  numbers are in each docstring.  No seed out of 300 came near the threshold,
  so the per-seed false-failure rate is far below 1/300 (the 3/300 = 1% 95%
  upper bound holds at the *observed maximum*, 1/1.5 of the threshold).
  These tests use seeds 1000.., which the calibration did not see.
  Reproduce: ``python tests/test_solutions_mc_td.py [N_SEEDS]`` (seeds 0..N-1);
  the review re-run on 100 seeds is pasted in ``CALIBRATION`` at the end: every
  maximum at or below the recorded one, every threshold >= 5.7 sd above the mean.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from course_rl import TabularEnv, TabularMDP
from course_rl.envs import make_mdp, policy_evaluation_example
from course_rl.impl import load_module
from exact_values import policy_value as exact_policy_value  # (I - gamma P_pi) V = r_pi on the live states

mc = load_module("solutions", "mc")
td = load_module("solutions", "td")


class ScriptedEnv(gym.Env):
    """A deterministic env replaying one script of (next_state, reward, terminated, truncated).

    Observation Discrete(3), action Discrete(2) (actions are ignored); reset -> state 0.
    The default script is the episode  0 -r=1-> 1 -r=2-> 0 -r=3-> 2 (terminal).
    """

    DEFAULT = ((1, 1.0, False, False), (0, 2.0, False, False), (2, 3.0, True, False))

    def __init__(self, script=DEFAULT):
        self.observation_space = spaces.Discrete(3)
        self.action_space = spaces.Discrete(2)
        self.script = script
        self.t = 0
        self.resets = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.resets += 1
        return 0, {}

    def step(self, action):
        assert self.action_space.contains(int(action))
        if self.t < len(self.script):
            outcome = self.script[self.t]
        else:  # past the script: stay in state 0 forever with reward 0
            outcome = (0, 0.0, False, False)
        self.t += 1
        return outcome[0], outcome[1], outcome[2], outcome[3], {}


UNIFORM_3x2 = np.full((3, 2), 0.5)


# ------------------------------------------------------------------ discounted returns
def test_discounted_returns_by_hand():
    # gamma = 0.5, rewards 1, 2, 3: G_2 = 3, G_1 = 2 + 0.5*3 = 3.5, G_0 = 1 + 0.5*3.5 = 2.75.
    np.testing.assert_allclose(mc.discounted_returns([1.0, 2.0, 3.0], 0.5), [2.75, 3.5, 3.0])
    np.testing.assert_allclose(mc.discounted_returns([1.0, 2.0, 3.0], 1.0), [6.0, 5.0, 3.0])
    np.testing.assert_allclose(mc.discounted_returns([1.0, 2.0, 3.0], 0.0), [1.0, 2.0, 3.0])
    assert mc.discounted_returns([], 0.9).shape == (0,)


def test_discounted_returns_long_episode_matches_the_definition():
    rewards = np.random.default_rng(0).normal(size=200)
    gamma = 0.97
    expected = [sum(gamma ** k * rewards[t + k] for k in range(200 - t)) for t in range(200)]
    np.testing.assert_allclose(mc.discounted_returns(rewards, gamma), expected, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ episodes
def test_generate_episode_follows_the_env():
    env = ScriptedEnv()
    states, actions, rewards = mc.generate_episode(env, UNIFORM_3x2, np.random.default_rng(0))
    np.testing.assert_array_equal(states, [0, 1, 0])
    np.testing.assert_array_equal(rewards, [1.0, 2.0, 3.0])
    assert actions.shape == (3,) and set(actions.tolist()) <= {0, 1}
    assert env.resets == 1  # one plain reset per episode


def test_generate_episode_stops_on_truncation_and_max_steps():
    truncating = ScriptedEnv(((1, 1.0, False, False), (0, 2.0, False, True)))
    states, _, rewards = mc.generate_episode(truncating, UNIFORM_3x2, np.random.default_rng(0))
    np.testing.assert_array_equal(states, [0, 1])
    states, actions, rewards = mc.generate_episode(ScriptedEnv(), UNIFORM_3x2, np.random.default_rng(0), max_steps=2)
    assert len(states) == len(actions) == len(rewards) == 2
    states, actions, rewards = mc.generate_episode(ScriptedEnv(), UNIFORM_3x2, np.random.default_rng(0), max_steps=0)
    assert len(states) == len(actions) == len(rewards) == 0


def test_generate_episode_samples_actions_from_the_policy():
    """5000 i.i.d. draws of pi(.|s) = (0.8, 0.2): the count of action 0 is Binomial(5000, 0.8).

    Accept within 6 standard deviations (sd = sqrt(5000 * 0.8 * 0.2) = 28.3): a false
    failure has probability < 2e-9 (normal tail; the binomial's is of the same order).
    """
    policy = np.tile([0.8, 0.2], (3, 1))
    never_ending = ScriptedEnv(script=())
    _, actions, _ = mc.generate_episode(never_ending, policy, np.random.default_rng(1), max_steps=5000)
    assert len(actions) == 5000
    assert abs(np.sum(actions == 0) - 4000) < 6 * math.sqrt(5000 * 0.8 * 0.2)
    deterministic = np.tile([0.0, 1.0], (3, 1))
    _, actions, _ = mc.generate_episode(ScriptedEnv(), deterministic, np.random.default_rng(1))
    np.testing.assert_array_equal(actions, [1, 1, 1])


def test_randomness_only_from_rng_and_env_seed():
    mdp, policy = policy_evaluation_example()

    def run(global_seed):
        np.random.seed(global_seed)  # the global state must not matter
        env = TabularEnv(mdp)
        env.reset(seed=5)
        return [mc.generate_episode(env, policy, np.random.default_rng(3)) for _ in range(5)]

    first, second = run(0), run(1)
    for a, b in zip(first, second):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_policy_shape_mismatch_is_a_value_error():
    with pytest.raises(ValueError, match="policy must have shape"):
        mc.generate_episode(ScriptedEnv(), np.full((4, 2), 0.5), np.random.default_rng(0))
    with pytest.raises(ValueError, match="probability distributions"):
        td.td0_policy_evaluation(ScriptedEnv(), np.full((3, 2), 0.7), 0.9, 0.1, 1, np.random.default_rng(0))


# ------------------------------------------------------------------ MC variants by hand
# The scripted episode: s = (0, 1, 0), r = (1, 2, 3), gamma = 0.5, so G = (2.75, 3.5, 3).
@pytest.mark.parametrize(
    "first_visit, alpha, episodes, expected",
    [
        # first visit, sample average: V0 = G_0 = 2.75, V1 = G_1 = 3.5 (any number of identical episodes).
        (True, None, 1, [2.75, 3.5, 0.0]),
        (True, None, 2, [2.75, 3.5, 0.0]),
        # every visit, sample average: V0 = mean(G_0, G_2) = mean(2.75, 3) = 2.875.
        (False, None, 1, [2.875, 3.5, 0.0]),
        (False, None, 2, [2.875, 3.5, 0.0]),
        # first visit, alpha = 0.5: V0 = 0.5 * 2.75 = 1.375, V1 = 0.5 * 3.5 = 1.75; a second
        # episode: V0 = 1.375 + 0.5 (2.75 - 1.375) = 2.0625, V1 = 1.75 + 0.5 (3.5 - 1.75) = 2.625.
        (True, 0.5, 1, [1.375, 1.75, 0.0]),
        (True, 0.5, 2, [2.0625, 2.625, 0.0]),
        # every visit, alpha = 0.5, updates in time order: V0 = 1.375 (t=0), then
        # V0 = 1.375 + 0.5 (3 - 1.375) = 2.1875 (t=2); V1 = 1.75.
        (False, 0.5, 1, [2.1875, 1.75, 0.0]),
    ],
)
def test_mc_variants_on_the_scripted_env(first_visit, alpha, episodes, expected):
    V = mc.mc_policy_evaluation(ScriptedEnv(), UNIFORM_3x2, 0.5, episodes, np.random.default_rng(0),
                                first_visit=first_visit, alpha=alpha)
    np.testing.assert_allclose(V, expected, rtol=0, atol=1e-12)


def test_mc_zero_episodes_and_unvisited_states_are_zero():
    assert np.all(mc.mc_policy_evaluation(ScriptedEnv(), UNIFORM_3x2, 0.9, 0, np.random.default_rng(0)) == 0)
    # State 2 (terminal) is never updated: stays 0.
    assert mc.mc_policy_evaluation(ScriptedEnv(), UNIFORM_3x2, 0.9, 3, np.random.default_rng(0))[2] == 0.0


# ------------------------------------------------------------------ TD by hand
def test_td0_update_by_hand():
    V = np.array([1.0, 2.0, 5.0])
    # delta = r + gamma V(s') - V(s) = 1 + 0.5 * 2 - 1 = 1; V[0] += 0.1 * 1.
    assert td.td0_update(V, 0, 1.0, 1, False, 0.1, 0.5) == pytest.approx(1.0)
    np.testing.assert_allclose(V, [1.1, 2.0, 5.0])
    # terminated: delta = r - V(s) = 1 - 2 = -1, V(s') = 5 ignored.
    assert td.td0_update(V, 1, 1.0, 2, True, 0.5, 0.5) == pytest.approx(-1.0)
    np.testing.assert_allclose(V, [1.1, 1.5, 5.0])


def test_td0_on_the_scripted_env_by_hand():
    # alpha = 0.5, gamma = 0.5, V = 0:
    #   0 -1-> 1: V0 += 0.5 (1 + 0.5*0 - 0)     -> 0.5
    #   1 -2-> 0: V1 += 0.5 (2 + 0.5*0.5 - 0)   -> 1.125
    #   0 -3-> 2 (terminated): V0 += 0.5 (3 - 0.5) -> 1.75
    V = td.td0_policy_evaluation(ScriptedEnv(), UNIFORM_3x2, 0.5, 0.5, 1, np.random.default_rng(0))
    np.testing.assert_allclose(V, [1.75, 1.125, 0.0], rtol=0, atol=1e-12)


def test_td0_bootstraps_on_truncation():
    # 0 -1-> 1, then 1 -2-> 0 *truncated*: V0 = 0.5, V1 += 0.5 (2 + 0.5 * V0) = 1.125
    # (1.0 if it wrongly treated truncation as termination).
    env = ScriptedEnv(((1, 1.0, False, False), (0, 2.0, False, True)))
    V = td.td0_policy_evaluation(env, UNIFORM_3x2, 0.5, 0.5, 1, np.random.default_rng(0))
    np.testing.assert_allclose(V, [0.5, 1.125, 0.0], rtol=0, atol=1e-12)


# ------------------------------------------------------------------ convergence
def random_walk():
    mdp = make_mdp("RandomWalk-v0")
    return mdp, np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def test_random_walk_truth():
    # Sutton & Barto Example 6.2: V(A..E) = 1/6 .. 5/6.
    mdp, policy = random_walk()
    np.testing.assert_allclose(exact_policy_value(mdp, policy), [0, 1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6, 0], atol=1e-12)


def hitting_probabilities(mdp, policy, start):
    """h(s) = P(the episode from `start` ever visits s), by a linear solve per target state."""
    P_pi = np.einsum("sa,sat->st", policy, mdp.P)
    h = np.zeros(mdp.n_states)
    for target in range(mdp.n_states):
        # x(s) = P(reach target from s): x(target) = 1, x(terminal) = 0, else x = P_pi x.
        free = ~mdp.terminal.copy()
        free[target] = False
        b = P_pi[:, target]
        x = np.zeros(mdp.n_states)
        x[free] = np.linalg.solve(np.eye(free.sum()) - P_pi[np.ix_(free, free)], b[free])
        x[target] = 1.0
        h[target] = x[start]
    return h


N_EPISODES_HOEFFDING = 1000
EPS_HOEFFDING = 0.1


def test_first_visit_mc_on_random_walk_hoeffding():
    """First-visit sample-average MC on the random walk: every state within 0.1 of V_pi.

    Why the bound: given that n_s of the N episodes visit s, the returns after
    the first visits are n_s i.i.d. samples in [0, 1] with mean V_pi(s) (strong
    Markov property), and V(s) is their mean, so by Hoeffding
    P(|V(s) - V_pi(s)| >= eps | n_s) <= 2 exp(-2 n_s eps^2).  With n_s ~ Binomial(N, h_s),
    E[exp(-c n_s)] = (1 - h_s (1 - e^-c))^N.  Summed over the 5 states (h = 0.6,
    0.75, 1, 0.75, 0.6 from C) this is 2.7e-5 per seed for N = 1000, eps = 0.1;
    3 seeds: < 1e-4.  (The env has no time limit here: an episode always ends.)
    """
    mdp, policy = random_walk()
    truth = exact_policy_value(mdp, policy)
    start = int(np.argmax(mdp.initial))
    h = hitting_probabilities(mdp, policy, start)
    live = ~mdp.terminal
    c = 2 * EPS_HOEFFDING ** 2
    bound_per_seed = float(np.sum(2 * (1 - h[live] * (1 - math.exp(-c))) ** N_EPISODES_HOEFFDING))
    assert bound_per_seed < 1e-4
    for seed in range(1000, 1003):
        env = TabularEnv(mdp)
        env.reset(seed=seed)
        V = mc.mc_policy_evaluation(env, policy, 1.0, N_EPISODES_HOEFFDING, np.random.default_rng([seed, 7]))
        assert np.max(np.abs(V - truth)[live]) < EPS_HOEFFDING, (seed, V, truth)


def _mc(env, policy, gamma, rng, **kwargs):
    return mc.mc_policy_evaluation(env, policy, gamma, 1000, rng, **kwargs)


def _td(env, policy, gamma, rng, alpha):
    return td.td0_policy_evaluation(env, policy, gamma, alpha, 1000, rng)


def _examples():
    return {"random_walk": random_walk(), "policy_evaluation": policy_evaluation_example()}


def _checked_states(mdp, policy):
    """The states an episode visits with probability >= 1/2 (all 5 on the random walk; 5 of 9 live
    states of the policy-evaluation example): rarely visited states have too few samples for a tight check."""
    h = hitting_probabilities(mdp, policy, int(np.argmax(mdp.initial)))
    return (~mdp.terminal) & (h >= 0.5)


# (estimator, kwargs, {example: threshold on max_s |V(s) - V_pi(s)| over the checked states}).
# Offline calibration, 300 seeds each (see the module docstring); the largest error seen is in the
# comment; each threshold is about 1.5x that.
CALIBRATED = {
    # random walk: max 0.048 (mean 0.021);  policy evaluation: max 0.046 (mean 0.015)
    "mc-first-visit": (_mc, {"first_visit": True}, {"random_walk": 0.075, "policy_evaluation": 0.07}),
    # random walk: max 0.060 (mean 0.025);  policy evaluation: max 0.054 (mean 0.018)
    "mc-every-visit": (_mc, {"first_visit": False}, {"random_walk": 0.09, "policy_evaluation": 0.08}),
    # random walk: max 0.173 (mean 0.060);  policy evaluation: max 0.128 (mean 0.044)
    "mc-constant-alpha": (_mc, {"first_visit": True, "alpha": 0.02}, {"random_walk": 0.26, "policy_evaluation": 0.19}),
    # random walk: max 0.095 (mean 0.036);  policy evaluation: max 0.113 (mean 0.032)
    "td0-alpha-0.02": (_td, {"alpha": 0.02}, {"random_walk": 0.15, "policy_evaluation": 0.17}),
}
CALIBRATED_SEEDS = range(1000, 1003)


@pytest.mark.parametrize("example", ["random_walk", "policy_evaluation"])
@pytest.mark.parametrize("estimator", list(CALIBRATED))
def test_converges_to_exact_values_calibrated(estimator, example):
    """1000 episodes; every checked state within the calibrated threshold of V_pi, on 3 unseen seeds.

    False failure: no seed of 300 exceeded 1/1.5 of the threshold; a rough normal fit of
    the per-seed maximum error puts every threshold >= 5.7 sd above its mean (normal tail
    < 1e-8 per seed; the true, right-skewed tail is heavier, but 0 of 300 reached even
    2/3 of it).
    """
    function, kwargs, thresholds = CALIBRATED[estimator]
    mdp, policy = _examples()[example]
    truth = exact_policy_value(mdp, policy)
    checked = _checked_states(mdp, policy)
    for seed in CALIBRATED_SEEDS:
        env = TabularEnv(mdp)  # no time limit: every episode of these policies ends
        env.reset(seed=seed)
        V = function(env, policy, mdp.gamma, np.random.default_rng([seed, 7]), **kwargs)
        error = float(np.max(np.abs(V - truth)[checked]))
        assert error < thresholds[example], (estimator, example, seed, error)
        assert np.all(V[mdp.terminal] == 0.0)


# ------------------------------------------------------------------ Gymnasium's own envs
@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "CliffWalking-v1"])
def test_mc_and_td_run_on_gymnasium_envs(env_id):
    """On Gymnasium's envs unchanged; a soft version of the optimal policy keeps CliffWalking episodes short."""
    mdp = TabularMDP.from_gymnasium(gym.make(env_id), 0.99)
    dp = load_module("solutions", "dp")
    _, optimal = dp.value_iteration(mdp)
    policy = 0.7 * optimal + 0.3 / mdp.n_actions
    for run in (
        lambda env, rng: mc.generate_episode(env, policy, rng),
        lambda env, rng: mc.mc_policy_evaluation(env, policy, 0.99, 20, rng, first_visit=False),
        lambda env, rng: mc.mc_policy_evaluation(env, policy, 0.99, 20, rng, alpha=0.1),
        lambda env, rng: td.td0_policy_evaluation(env, policy, 0.99, 0.1, 20, rng),
    ):
        env = gym.make(env_id)
        env.reset(seed=0)
        result = run(env, np.random.default_rng(0))
        if isinstance(result, tuple):
            states, actions, rewards = result
            assert len(states) == len(actions) == len(rewards) > 0
        else:
            assert result.shape == (mdp.n_states,) and np.all(np.isfinite(result))
            assert np.all(result[mdp.terminal] == 0.0)


def calibration_errors(estimator, example, seeds):
    """max_s |V(s) - V_pi(s)| over the checked states, per seed, with the test's settings."""
    function, kwargs, _ = CALIBRATED[estimator]
    mdp, policy = _examples()[example]
    truth = exact_policy_value(mdp, policy)
    checked = _checked_states(mdp, policy)
    errors = []
    for seed in seeds:
        env = TabularEnv(mdp)
        env.reset(seed=seed)
        V = function(env, policy, mdp.gamma, np.random.default_rng([seed, 7]), **kwargs)
        errors.append(float(np.max(np.abs(V - truth)[checked])))
    return np.array(errors)


# Output of `python tests/test_solutions_mc_td.py 100` (review re-run), pasted:
CALIBRATION = """\
mc-first-visit     random_walk        max 0.047 mean 0.022 threshold 0.075 = 1.59 x max = mean + 5.9 sd; 0 of 100 seeds over
mc-first-visit     policy_evaluation  max 0.038 mean 0.015 threshold 0.07 = 1.84 x max = mean + 7.1 sd; 0 of 100 seeds over
mc-every-visit     random_walk        max 0.060 mean 0.027 threshold 0.09 = 1.51 x max = mean + 5.7 sd; 0 of 100 seeds over
mc-every-visit     policy_evaluation  max 0.054 mean 0.019 threshold 0.08 = 1.49 x max = mean + 6.6 sd; 0 of 100 seeds over
mc-constant-alpha  random_walk        max 0.149 mean 0.060 threshold 0.26 = 1.74 x max = mean + 7.8 sd; 0 of 100 seeds over
mc-constant-alpha  policy_evaluation  max 0.123 mean 0.046 threshold 0.19 = 1.54 x max = mean + 6.7 sd; 0 of 100 seeds over
td0-alpha-0.02     random_walk        max 0.078 mean 0.036 threshold 0.15 = 1.94 x max = mean + 7.6 sd; 0 of 100 seeds over
td0-alpha-0.02     policy_evaluation  max 0.100 mean 0.032 threshold 0.17 = 1.70 x max = mean + 7.7 sd; 0 of 100 seeds over
"""  # noqa: E501 - the script's output, pasted as printed


if __name__ == "__main__":  # calibration: python tests/test_solutions_mc_td.py [N_SEEDS]  (seeds 0..N-1)
    import sys

    n_seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    for estimator, (_, _, thresholds) in CALIBRATED.items():
        for example, threshold in thresholds.items():
            errors = calibration_errors(estimator, example, range(n_seeds))
            z = (threshold - errors.mean()) / errors.std(ddof=1)
            print(f"{estimator:18} {example:18} max {errors.max():.3f} mean {errors.mean():.3f} "
                  f"threshold {threshold} = {threshold / errors.max():.2f} x max = mean + {z:.1f} sd; "
                  f"{int(np.sum(errors >= threshold))} of {n_seeds} seeds over")
