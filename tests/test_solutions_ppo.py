"""The reference solutions/ppo.py against independent computations (the project's own tests, not the grader's).

* the clip form equals the lecture's min(rho A, A + |eps A|) on random batches, and the gradient equals
  central finite differences of the lecture's form away from its kinks;
* at theta = theta_old the clipped gradient is the plain policy gradient; beyond 1 +- eps it is zero;
* the issue's claim, on fixed seeds (exact, nothing statistical): with 10 epochs per batch PPO reaches 95% of
  J* within 40 episodes in most runs, while REINFORCE (with a baseline and reward-to-go, at the matched
  per-sample step 0.02 = PPO's 0.2 / (5 episodes x 2 steps)) needs more than 40 in most runs: the median
  PPO run is faster (benchmarks/calibrate_ppo_learning.py measures the whole picture, learning rates too);
* ppo runs on Gymnasium's own FrozenLake-v1 and CliffWalking-v1.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from autograder.tests import grading_cases as cases
from autograder.tests.test_ppo import GAMMA, LEARN, exact_return, learn_mdp, optimal_return
from course_rl.env import TabularEnv
from solutions import ppo as P
from solutions import reinforce as R


def softmax(theta):
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def lecture_objective(theta, theta_old, s, a, A, eps):
    rho = softmax(theta)[s, a] / softmax(theta_old)[s, a]
    return float(np.mean(np.minimum(rho * A, A + np.abs(eps * A))))


def random_batch(rng):
    S, Acts, T = int(rng.integers(2, 5)), int(rng.integers(2, 4)), int(rng.integers(1, 9))
    theta_old = rng.normal(size=(S, Acts))
    theta = theta_old + rng.normal(scale=0.5, size=(S, Acts))
    return theta, theta_old, rng.integers(S, size=T), rng.integers(Acts, size=T), rng.normal(size=T), 0.2


def test_clip_form_equals_the_lectures_form_and_the_gradient_its_finite_differences():
    rng = np.random.default_rng(23)
    checked = 0
    for _ in range(200):
        theta, theta_old, s, a, A, eps = random_batch(rng)
        assert P.clipped_objective(theta, theta_old, s, a, A, eps) == pytest.approx(
            lecture_objective(theta, theta_old, s, a, A, eps), abs=1e-12)
        rho = softmax(theta)[s, a] / softmax(theta_old)[s, a]
        if np.min(np.abs(np.abs(rho - 1) - eps)) < 1e-3:
            continue   # too close to a kink for finite differences
        h, fd = 1e-6, np.zeros_like(theta)
        for index in np.ndindex(theta.shape):
            e = np.zeros_like(theta)
            e[index] = h
            fd[index] = (lecture_objective(theta + e, theta_old, s, a, A, eps)
                         - lecture_objective(theta - e, theta_old, s, a, A, eps)) / (2 * h)
        np.testing.assert_allclose(P.clipped_objective_gradient(theta, theta_old, s, a, A, eps), fd, atol=1e-7)
        checked += 1
    assert checked > 100


def test_at_theta_old_the_plain_policy_gradient_and_beyond_the_band_zero():
    rng = np.random.default_rng(24)
    zero_checked = 0
    for _ in range(50):
        _, theta, s, a, A, eps = random_batch(rng)
        plain = sum(At * R.log_policy_gradient(theta, st, at) for st, at, At in zip(s, a, A)) / len(s)
        np.testing.assert_allclose(P.clipped_objective_gradient(theta, theta, s, a, A, eps), plain, atol=1e-12)
        # push each taken action's logit up (A > 0) or down (A < 0) until every clip binds
        pushed = theta.copy()
        for st, at, At in zip(s, a, A):
            pushed[st, at] += 10.0 * np.sign(At)
        rho = softmax(pushed)[s, a] / softmax(theta)[s, a]
        binds = ((A > 0) & (rho > 1 + eps)) | ((A < 0) & (rho < 1 - eps))
        if binds.all():
            assert not np.any(P.clipped_objective_gradient(pushed, theta, s, a, A, eps))
            zero_checked += 1
    assert zero_checked >= 10


def reinforce_episodes_to(mdp, target, seed, lr, max_episodes):
    """Episodes until REINFORCE (reward-to-go, running-mean baseline) first has J >= target (J exact)."""
    env, rng = TabularEnv(mdp), np.random.default_rng([seed, 1])
    env.reset(seed=seed)
    theta, mean = np.zeros((mdp.n_states, mdp.n_actions)), 0.0
    for episode in range(max_episodes + 1):
        pi = softmax(theta)
        if exact_return(mdp, pi) >= target:
            return episode
        s, _ = env.reset()
        steps = []
        while True:
            a = int(rng.choice(mdp.n_actions, p=pi[s]))
            s2, r, terminated, truncated, _ = env.step(a)
            steps.append((s, a, r))
            if terminated or truncated:
                break
            s = s2
        states, actions, rewards = (list(x) for x in zip(*steps))
        theta = theta + lr * R.reinforce_gradient(theta, states, actions, rewards, GAMMA, True, mean)
        mean += (float(np.sum(np.array(rewards) * GAMMA ** np.arange(len(rewards)))) - mean) / (episode + 1)
    return np.inf


def test_ppo_with_epochs_reaches_95_percent_of_J_star_with_fewer_episodes_than_reinforce_median():
    mdp = learn_mdp()
    target = 0.95 * optimal_return(mdp)
    budget, seeds = 40, range(15)
    ppo_reached = 0
    for seed in seeds:
        env = TabularEnv(mdp)
        env.reset(seed=seed)
        theta, _, _ = P.ppo(env, GAMMA, LEARN["lam"], LEARN["clip_epsilon"], LEARN["learning_rate"], LEARN["epochs"],
                            LEARN["episodes_per_iteration"], budget // LEARN["episodes_per_iteration"],
                            np.random.default_rng([seed, 1]))
        ppo_reached += exact_return(mdp, softmax(theta)) >= target
    reinforce_costs = [reinforce_episodes_to(mdp, target, seed, 0.02, 400) for seed in seeds]
    assert ppo_reached > len(seeds) / 2                                # PPO's median run: <= 40 episodes
    assert np.median(reinforce_costs) > budget                          # REINFORCE's median run: > 40


@pytest.mark.parametrize("env_id, kwargs", [("FrozenLake-v1", {}), ("CliffWalking-v1", {"max_episode_steps": 50})])
def test_ppo_on_gymnasiums_own_envs(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    theta, V, returns = P.ppo(env, 0.99, 0.9, 0.2, 0.1, 3, 4, 3, np.random.default_rng(0))
    S = env.observation_space.n
    assert theta.shape == (S, 4) and V.shape == (S,) and returns.shape == (12,)
    assert np.isfinite(theta).all() and np.isfinite(V).all()
    mdp = cases.TabularMDP.from_gymnasium(gym.make(env_id), 0.99)
    assert np.all(V[np.asarray(mdp.terminal)] == 0.0)   # terminal states are never visited, never fitted
