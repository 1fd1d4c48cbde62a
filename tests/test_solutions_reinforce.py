"""solutions/reinforce.py against exact computations done here.

One-episode estimates against their definition, the softmax and its score
against finite differences, learning on a small layered MDP against its exact
J(theta) = initial @ V_pi(theta) (V_pi by linear solve), and runs on
Gymnasium's own envs.

The *expected* REINFORCE estimate against the exact gradient, for gamma = 1
and gamma < 1 (whole return unbiased for every gamma, reward-to-go without
gamma^t biased for gamma < 1, the biased rows scaled by d(s) / d_gamma(s)),
is in test_content_claims.py, next to the docstring claims it checks; both
files use the enumeration of tests/policy_gradient_exact.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import gymnasium as gym

from course_rl import TabularEnv
from course_rl.impl import load_module
from policy_gradient_exact import THETA, exact_J, layered_mdp

rf = load_module("solutions", "reinforce")


def log_softmax_fd_gradient(theta, s, a, h=1e-6):
    """d log pi(a|s) / d theta by central differences of log(exp(theta[s,a]) / sum_b exp(theta[s,b]))."""
    def log_pi(t):
        row = t[s] - t[s].max()
        return row[a] - np.log(np.exp(row).sum())

    grad = np.zeros_like(theta)
    for index in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[index] = h
        grad[index] = (log_pi(theta + step) - log_pi(theta - step)) / (2 * h)
    return grad


# ------------------------------------------------------------------ softmax
def test_softmax_policy():
    theta = np.array([[0.0, np.log(3.0)], [1000.0, 0.0], [-1e4, -1e4]])
    with np.errstate(over="raise", invalid="raise"):
        pi = rf.softmax_policy(theta)
    np.testing.assert_allclose(pi, [[0.25, 0.75], [1.0, 0.0], [0.5, 0.5]], atol=1e-15)
    np.testing.assert_allclose(rf.softmax_policy(THETA + 7.0), rf.softmax_policy(THETA), atol=1e-15)


def test_log_policy_gradient_matches_finite_differences():
    for s in range(3):
        for a in range(2):
            np.testing.assert_allclose(rf.log_policy_gradient(THETA, s, a), log_softmax_fd_gradient(THETA, s, a),
                                       atol=1e-8)


@pytest.mark.parametrize("reward_to_go", [True, False])
@pytest.mark.parametrize("baseline", [0.0, 1.3])
def test_reinforce_gradient_one_episode_by_definition(reward_to_go, baseline):
    """g = sum_t (Psi_t - b) grad log pi(a_t|s_t), with repeated states (accumulated, not overwritten)."""
    theta = np.random.default_rng(0).normal(size=(3, 2))
    states, actions, rewards, gamma = [0, 1, 0, 2, 0], [1, 0, 1, 1, 0], [1.0, -2.0, 0.5, 3.0, 1.0], 0.9
    T = len(states)
    to_go = [sum(gamma ** (k - t) * rewards[k] for k in range(t, T)) for t in range(T)]
    psi = to_go if reward_to_go else [to_go[0]] * T
    expected = sum((psi[t] - baseline) * log_softmax_fd_gradient(theta, states[t], actions[t]) for t in range(T))
    got = rf.reinforce_gradient(theta, states, actions, rewards, gamma, reward_to_go=reward_to_go, baseline=baseline)
    np.testing.assert_allclose(got, expected, atol=1e-7)


def test_reinforce_gradient_bad_input_and_empty_episode():
    with pytest.raises(ValueError, match="one length"):
        rf.reinforce_gradient(THETA, [0, 1], [0], [1.0, 2.0], 0.9)
    np.testing.assert_array_equal(rf.reinforce_gradient(THETA, [], [], [], 0.9), np.zeros_like(THETA))


# ------------------------------------------------------------------ learning
LEARNING_SEEDS = range(1000, 1010)


@pytest.mark.parametrize("baseline", [False, True])
def test_reinforce_improves_the_start_value(baseline):
    """J(theta) after 300 episodes (learning rate 0.1, gamma = 1) gains a third of J* - J(0), every seed.

    J(0) = 1.39375 (uniform policy) and J* = 3.3 (best deterministic policy), both exact
    (linear solves below).  Calibration (``python tests/test_solutions_reinforce.py``: seeds
    0..199, same settings, re-run in review): the fraction (J(theta) - J(0)) / (J* - J(0)) was
    at least 0.732 without and 0.935 with the baseline (means 0.963 and 0.982, sd 0.064 and
    0.009), so 1/3 is over 9 sd below the mean; 0 of 400 runs came near it.  With 0 failures
    in 200 seeds the per-seed false-failure rate is below 3/200 at 95% confidence (rule of
    three) even without the margin; the 10 seeds below are not calibration seeds.
    """
    mdp = layered_mdp(1.0)
    # The docstring's J(0), by hand under pi = 1/2: V(s2) = (3 - 2)/2 = 0.5,
    # V(s1) = (2 + 0.5 + 0.5 V(s2))/2 = 1.375, V(s0) = (1 + 0.7 V(s1) + 0.3 V(s2) + 0.2 V(s1) + 0.8 V(s2))/2.
    assert exact_J(mdp, np.zeros((4, 2))) == pytest.approx((1 + 0.9 * 1.375 + 1.1 * 0.5) / 2)
    for seed in LEARNING_SEEDS:
        assert learning_fraction(seed, baseline) > 1 / 3, seed


def test_baseline_is_the_running_mean_of_earlier_returns():
    """Replay reinforce's episodes with the same rng and env seed and rebuild theta step by step."""
    mdp = layered_mdp(0.9)
    env = TabularEnv(mdp)
    env.reset(seed=4)
    theta, returns = rf.reinforce(env, 0.9, 0.2, 20, np.random.default_rng(5), reward_to_go=True, baseline=True)
    # Replay: the same draws give the same episodes while theta is rebuilt by hand.
    env = TabularEnv(mdp)
    env.reset(seed=4)
    rng = np.random.default_rng(5)
    replay = np.zeros((4, 2))
    discounted = []
    for episode in range(20):
        pi = rf.softmax_policy(replay)
        s, _ = env.reset()
        states, actions, rewards = [], [], []
        while True:
            a = int(rng.choice(2, p=pi[s]))
            s_next, r, terminated, truncated, _ = env.step(a)
            states.append(s), actions.append(a), rewards.append(r)
            if terminated or truncated:
                break
            s = s_next
        b = float(np.mean(discounted)) if discounted else 0.0
        replay = replay + 0.2 * rf.reinforce_gradient(replay, states, actions, rewards, 0.9, True, b)
        discounted.append(sum(0.9 ** t * r for t, r in enumerate(rewards)))
        assert returns[episode] == pytest.approx(sum(rewards))
    np.testing.assert_allclose(theta, replay, atol=1e-12)


# ------------------------------------------------------------------ Gymnasium's own envs
@pytest.mark.parametrize("env_id, episodes, learning_rate", [("FrozenLake-v1", 50, 0.1), ("CliffWalking-v1", 2, 1e-5)])
def test_runs_on_gymnasium_envs(env_id, episodes, learning_rate):
    env = gym.make(env_id)
    env.reset(seed=0)
    theta, returns = rf.reinforce(env, 0.99, learning_rate, episodes, np.random.default_rng(0), baseline=True)
    n_states, n_actions = env.observation_space.n, env.action_space.n
    assert theta.shape == (n_states, n_actions) and returns.shape == (episodes,)
    assert np.all(np.isfinite(theta))


def learning_fraction(seed, baseline):
    """(J(theta) - J(0)) / (J* - J(0)) after the test's run on ``seed``: 1 = learned the best policy."""
    mdp = layered_mdp(1.0)
    J0 = exact_J(mdp, np.zeros((4, 2)))
    J_star = max(exact_J(mdp, 50.0 * np.eye(2)[list(actions) + [0]]) for actions in np.ndindex(2, 2, 2))
    env = TabularEnv(mdp)
    env.reset(seed=seed)
    theta, _ = rf.reinforce(env, 1.0, 0.1, 300, np.random.default_rng([seed, 3]), reward_to_go=True,
                            baseline=baseline)
    return (exact_J(mdp, theta) - J0) / (J_star - J0)


if __name__ == "__main__":  # calibration: python tests/test_solutions_reinforce.py [N_SEEDS]  (seeds 0..N-1)
    import sys

    n_seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    for baseline in (False, True):
        fractions = np.array([learning_fraction(seed, baseline) for seed in range(n_seeds)])
        print(f"baseline={baseline}: seeds 0..{n_seeds - 1}: fraction min {fractions.min():.3f}, "
              f"mean {fractions.mean():.3f}, sd {fractions.std(ddof=1):.3f}; "
              f"below 1/3 on {int(np.sum(fractions <= 1 / 3))}")
