"""solutions/reinforce.py against exact computations done here.

The key check: on a small layered MDP (every episode ends within 3 steps) the
*expected* REINFORCE estimate is computed exactly by enumerating every
episode with its probability, and compared with a central finite difference
of the exact objective J(theta) = initial @ V_pi(theta) (V_pi by linear solve).

* gamma = 1: both forms (reward-to-go or the whole return, with or without a
  baseline) are unbiased: E[g] = grad J.
* gamma < 1: the lecture's form has no gamma^t factor, so E[g] is
  sum_s d(s) sum_a pi(a|s) Q_pi(s,a) grad log pi(a|s) with d the *undiscounted*
  expected number of visits, while grad J has the discounted d_gamma (policy
  gradient theorem).  Both identities are checked; they differ.
"""

from __future__ import annotations

import numpy as np
import pytest
import gymnasium as gym

from course_rl import TabularEnv, TabularMDP
from course_rl.impl import load_module
from exact_values import policy_value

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


def layered_mdp(gamma):
    """0 --> {1, 2} --> 2 --> end (state 3, terminal).  Two actions everywhere.

    s0: a0 reward 1, to s1 w.p. 0.7 / s2 w.p. 0.3;  a1 reward 0, to s1 0.2 / s2 0.8.
    s1: a0 reward 2, ends;  a1 reward 0.5, to s2 or the end w.p. 1/2 each.
    s2: a0 reward 3, ends;  a1 reward -2, ends.
    """
    P = np.zeros((4, 2, 4))
    P[0, 0, [1, 2]] = [0.7, 0.3]
    P[0, 1, [1, 2]] = [0.2, 0.8]
    P[1, 0, 3] = 1.0
    P[1, 1, [2, 3]] = [0.5, 0.5]
    P[2, :, 3] = 1.0
    P[3, :, 3] = 1.0
    R = np.array([[1.0, 0.0], [2.0, 0.5], [3.0, -2.0], [0.0, 0.0]])
    return TabularMDP(P, R, gamma, [False, False, False, True], [1.0, 0.0, 0.0, 0.0])


def exact_J(mdp, theta):
    """J(theta) = sum_s initial(s) V_pi(s), V_pi by linear solve on the live states."""
    pi = np.exp(theta - theta.max(axis=1, keepdims=True))
    pi /= pi.sum(axis=1, keepdims=True)
    return float(mdp.initial @ policy_value(mdp, pi))


def fd_gradient_J(mdp, theta, h=1e-6):
    grad = np.zeros_like(theta)
    for index in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[index] = h
        grad[index] = (exact_J(mdp, theta + step) - exact_J(mdp, theta - step)) / (2 * h)
    return grad


def all_episodes(mdp, theta):
    """Every episode (states, actions, rewards) from state 0 with its probability (the MDP is layered)."""
    pi = np.exp(theta - theta.max(axis=1, keepdims=True))
    pi /= pi.sum(axis=1, keepdims=True)
    finished = []

    def extend(s, states, actions, rewards, prob):
        for a in range(mdp.n_actions):
            for s_next in np.flatnonzero(mdp.P[s, a]):
                p = prob * pi[s, a] * mdp.P[s, a, s_next]
                step = (states + [s], actions + [a], rewards + [mdp.R[s, a]])
                if mdp.terminal[s_next]:
                    finished.append((*step, p))
                else:
                    extend(int(s_next), *step, p)

    extend(0, [], [], [], 1.0)
    assert abs(sum(p for *_, p in finished) - 1.0) < 1e-12
    return finished


def expected_estimate(mdp, theta, **kwargs):
    return sum(p * rf.reinforce_gradient(theta, s, a, r, mdp.gamma, **kwargs) for s, a, r, p in all_episodes(mdp, theta))


THETA = np.array([[0.3, -0.2], [1.0, 0.1], [-0.5, 0.4], [0.0, 0.0]])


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


# ------------------------------------------------------------------ expectation vs exact gradient
@pytest.mark.parametrize("reward_to_go", [True, False])
@pytest.mark.parametrize("baseline", [0.0, 0.7])
def test_expected_estimate_is_the_gradient_for_gamma_one(reward_to_go, baseline):
    mdp = layered_mdp(1.0)
    np.testing.assert_allclose(expected_estimate(mdp, THETA, reward_to_go=reward_to_go, baseline=baseline),
                               fd_gradient_J(mdp, THETA), atol=1e-7)


def test_expected_estimate_without_discount_factor_for_gamma_below_one():
    mdp = layered_mdp(0.8)
    pi = rf.softmax_policy(THETA)
    live = ~mdp.terminal
    P_pi = np.einsum("sa,sat->st", pi, mdp.P)[np.ix_(live, live)]
    V = policy_value(mdp, pi)
    Q = mdp.R + mdp.gamma * mdp.P @ V
    score = np.array([[rf.log_policy_gradient(THETA, s, a) for a in range(2)] for s in range(4)])  # (S, A, S, A)

    def weighted(d):
        return sum(d[s] * pi[s, a] * Q[s, a] * score[s, a] for s in range(3) for a in range(2))

    visits = mdp.initial[live] @ np.linalg.inv(np.eye(live.sum()) - P_pi)                  # d(s)
    discounted_visits = mdp.initial[live] @ np.linalg.inv(np.eye(live.sum()) - mdp.gamma * P_pi)  # d_gamma(s)
    grad_J = fd_gradient_J(mdp, THETA)
    np.testing.assert_allclose(weighted(discounted_visits), grad_J, atol=1e-7)  # policy gradient theorem
    expected = expected_estimate(mdp, THETA, reward_to_go=True)
    np.testing.assert_allclose(expected, weighted(visits), atol=1e-10)
    assert np.max(np.abs(expected - grad_J)) > 1e-2  # the lecture's form is not grad J when gamma < 1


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
    theta, returns = rf.reinforce(env, 0.9, 0.2, 20, np.random.default_rng(5), baseline=True)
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
    theta, _ = rf.reinforce(env, 1.0, 0.1, 300, np.random.default_rng([seed, 3]), baseline=baseline)
    return (exact_J(mdp, theta) - J0) / (J_star - J0)


if __name__ == "__main__":  # calibration: python tests/test_solutions_reinforce.py [N_SEEDS]  (seeds 0..N-1)
    import sys

    n_seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    for baseline in (False, True):
        fractions = np.array([learning_fraction(seed, baseline) for seed in range(n_seeds)])
        print(f"baseline={baseline}: seeds 0..{n_seeds - 1}: fraction min {fractions.min():.3f}, "
              f"mean {fractions.mean():.3f}, sd {fractions.std(ddof=1):.3f}; below 1/3 on {int(np.sum(fractions <= 1 / 3))}")
