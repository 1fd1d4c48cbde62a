"""solutions/imitation.py against the truths its docstring claims, each checked by an independent computation.

* The MARWIL slides' Proposition, exactly: on random MDPs and policies, with
  A^pi from a linear solve, pi~ = advantage_weighted_policy(pi, A^pi, beta)
  has V^pi~ >= V^pi in every state, with equality exactly where every state
  pi~ can reach has A^pi = 0 on pi's support (the performance difference
  lemma: V^pi~(s) - V^pi(s) = sum_t gamma^t E_pi~[sum_a pi~(a|s_t) A^pi(s_t, a)],
  each term >= 0).
* Behaviour cloning is consistent (the clone of many expert episodes has the
  expert's value), and with few demonstrations on the slippery lake its
  error grows with the horizon (finite-horizon values by backward recursion).
* DAgger closes most of the gap between a one-iteration clone and the expert.
* MARWIL on noisy historical data: the learned policy's value increases with
  beta over 0..1 and every beta > 0 beats behaviour cloning (beta = 0).
* Every function works on Gymnasium's own FrozenLake-v1 and CliffWalking-v1.

The sample-based claims run on fixed seeds (so these tests are deterministic);
each docstring gives the calibration over other seeds and the resulting chance
that the claim would fail on fresh seeds.  Values V_pi come from a linear
solve written here, never from solutions/dp.py.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit

from autograder.tests import grading_cases as cases
from course_rl import TabularMDP
from course_rl.env import TabularEnv
from course_rl.envs import make_mdp
from course_rl.impl import load_module

im = load_module("solutions", "imitation")


def values(mdp, policy) -> np.ndarray:
    """V_pi by the linear solve (I - gamma P_pi) V = r_pi on the non-terminal states (0 on terminal ones)."""
    live = ~np.asarray(mdp.terminal, dtype=bool)
    P_pi = np.einsum("sa,sat->st", policy, mdp.P)[np.ix_(live, live)]
    r_pi = np.sum(policy * mdp.R, axis=1)[live]
    V = np.zeros(mdp.n_states)
    V[live] = np.linalg.solve(np.eye(int(live.sum())) - mdp.gamma * P_pi, r_pi)
    return V


def start_value(mdp, policy) -> float:
    return float(np.asarray(mdp.initial) @ values(mdp, policy))


def optimal_policy(mdp, sweeps: int = 5000) -> np.ndarray:
    """Greedy in Q* from value iteration written here (ties to the lowest action)."""
    V = np.zeros(mdp.n_states)
    for _ in range(sweeps):
        Q = mdp.R + mdp.gamma * np.einsum("sat,t->sa", mdp.P, V)
        V_new = np.where(mdp.terminal, 0.0, Q.max(axis=1))
        if np.max(np.abs(V_new - V)) < 1e-12:
            break
        V = V_new
    return np.eye(mdp.n_actions)[np.argmax(Q, axis=1)]


def env_of(mdp, seed, limit=100):
    env = TimeLimit(TabularEnv(mdp), max_episode_steps=limit)
    env.reset(seed=seed)
    return env


def rollouts(env, policy, n, rng):
    """n episodes of ``policy`` drawn with rng: [(states, actions, rewards)]."""
    out = []
    for _ in range(n):
        s, _ = env.reset()
        states, actions, rewards, done = [], [], [], False
        while not done:
            a = int(rng.choice(policy.shape[1], p=policy[s]))
            s_next, r, terminated, truncated, _ = env.step(a)
            states.append(int(s))
            actions.append(a)
            rewards.append(float(r))
            s, done = s_next, terminated or truncated
        out.append((states, actions, rewards))
    return out


# ------------------------------------------------------------------ the Proposition


def reachable(P_pi, start) -> np.ndarray:
    seen = np.zeros(P_pi.shape[0], dtype=bool)
    seen[start] = True
    while True:
        grown = seen | (P_pi[seen] > 0).any(axis=0)
        if (grown == seen).all():
            return seen
        seen = grown


@pytest.mark.parametrize("beta", [0.1, 1.0, 5.0, 50.0])
def test_advantage_weighting_improves_every_state_exactly_as_the_proposition_says(beta):
    rng = np.random.default_rng([24, int(beta * 10)])
    strict_margins = []
    for i in range(30):
        mdp = cases.random_mdp(rng, 4 + i % 5, 2 + i % 3, [0.5, 0.9, 0.99][i % 3], 1)
        pi = cases.random_policy(rng, mdp.n_states, mdp.n_actions)
        V = values(mdp, pi)
        A = mdp.R + mdp.gamma * np.einsum("sat,t->sa", mdp.P, V) - V[:, None]
        tilde = im.advantage_weighted_policy(pi, A, beta)
        gain = values(mdp, tilde) - V
        assert np.all(gain >= -1e-10), (i, gain)
        # equality exactly where every state pi~ can reach has A = 0 on pi's support
        flat = np.all((np.abs(A) < 1e-12) | (pi == 0), axis=1) | mdp.terminal
        P_tilde = np.einsum("sa,sat->st", tilde, mdp.P)
        for s in range(mdp.n_states):
            if reachable(P_tilde, s)[~flat].any():
                strict_margins.append(gain[s])
                assert gain[s] > 1e-12, (i, s, gain[s])
            else:
                assert abs(gain[s]) < 1e-10, (i, s, gain[s])
    assert len(strict_margins) > 50  # the strict case is the common one; equality cases occur too


def test_beta_zero_gives_the_policy_back_and_large_beta_the_greedy_action():
    pi = np.array([[0.2, 0.3, 0.5], [0.0, 0.5, 0.5]])
    A = np.array([[1.0, -2.0, 0.1], [9.0, -1.0, 1.0]])
    assert np.allclose(im.advantage_weighted_policy(pi, A, 0.0), pi, atol=1e-15)
    big = im.advantage_weighted_policy(pi, A, 1e4)
    assert np.allclose(big, [[1, 0, 0], [0, 0, 1]])  # the best action pi can take (pi(0|1) = 0 stays 0)


# ------------------------------------------------------------- behaviour cloning


def test_cloning_many_expert_episodes_gives_the_experts_value():
    """BC is consistent: with 300 expert episodes of the slippery lake every state the expert can reach is
    demonstrated, so the clone is the expert on its support and has its value (to round-off), seeds 0-9.

    Calibration: over seeds 0-199, 300 episodes left a reachable state undemonstrated in none; the rarest
    reachable state is visited in 10% of the expert's episodes, so it stays unseen with probability
    0.9^300 < 1e-13 per seed.
    """
    mdp = make_mdp("FrozenLake4x4-v0")
    expert = optimal_policy(mdp)
    for seed in range(10):
        clone = im.dagger(env_of(mdp, seed), expert, 1, 300)
        assert abs(start_value(mdp, clone) - start_value(mdp, expert)) < 1e-9, seed


def horizon_values(mdp, policy, horizons):
    """V_H(start) = E sum_{t<H} gamma^t r_t by backward recursion V_h = r_pi + gamma P_pi V_{h-1}."""
    P_pi, r_pi = np.einsum("sa,sat->st", policy, mdp.P), np.sum(policy * mdp.R, axis=1)
    live = ~np.asarray(mdp.terminal)
    V, out = np.zeros(mdp.n_states), {}
    for h in range(1, max(horizons) + 1):
        V = np.where(live, r_pi + mdp.gamma * P_pi @ V, 0.0)
        if h in horizons:
            out[h] = float(np.asarray(mdp.initial) @ V)
    return out


HORIZONS = (20, 50, 100, 200)


def test_clone_of_few_demonstrations_falls_behind_more_the_longer_the_horizon(capsys):
    """The lecture's compounding error: clones of 3 demonstrations of the slippery lake, seeds 0-39; the mean
    gap V*_H - V^clone_H (the first H steps from the start) grows with the horizon H = 20, 50, 100, 200, and
    the demo's forward computation of it (course_rl/demos/imitation.py) agrees with the backward one here.

    Calibration over seeds 0-199: mean gaps 0.0006, 0.0053, 0.0209, 0.0289; per seed the steps between
    consecutive horizons have mean 0.0047, 0.0156, 0.0080 and s.d. 0.0086, 0.0099, 0.0046, so a mean over 40
    fresh seeds fails to grow with probability about 3e-4 (normal approximation; the first step dominates).
    Below H = 20 the gap is 0 to round-off: the goal is at least 6 steps away, and a clone acting at random
    in an undemonstrated state sometimes gets there sooner than the careful expert.
    """
    from course_rl.demos.imitation import horizon_table, never_demonstrated

    mdp = make_mdp("FrozenLake4x4-v0")
    expert = optimal_policy(mdp)
    ours = horizon_values(mdp, expert, HORIZONS)
    gaps, off = [], []
    for seed in range(40):
        clone = im.dagger(env_of(mdp, seed), expert, 1, 3)
        theirs = horizon_values(mdp, clone, HORIZONS)
        gaps.append([ours[H] - theirs[H] for H in HORIZONS])
        demo_expert, demo_clone = horizon_table(mdp, expert, clone, never_demonstrated(clone) & ~mdp.terminal,
                                                HORIZONS)
        assert np.allclose([demo_clone[H][0] for H in HORIZONS], [theirs[H] for H in HORIZONS], atol=1e-12)
        assert np.allclose([demo_expert[H][0] for H in HORIZONS], [ours[H] for H in HORIZONS], atol=1e-12)
        off.append([demo_clone[H][1] for H in HORIZONS])
    mean_gap, mean_off = np.mean(gaps, axis=0), np.mean(off, axis=0)
    with capsys.disabled():
        print("\nBC of 3 demonstrations, FrozenLake4x4, mean over 40 seeds: H, expert V_H, gap, P(off the data)")
        for H, g, o in zip(HORIZONS, mean_gap, mean_off):
            print(f"  {H:4d}  {ours[H]:.4f}  {g:.4f}  {o:.3f}")
    assert np.all(np.diff(mean_gap) > 0), mean_gap
    assert np.all(np.diff(mean_off) >= 0), mean_off


def test_dagger_closes_most_of_the_gap():
    """FrozenLake8x8: a clone of 2 expert episodes (about 144 labels) against DAgger with 8 iterations of 2
    episodes (about 1100 labels), seeds 0-29: DAgger closes at least 60% of the gap to the expert.

    Calibration over seeds 0-209: V(start) of the clone 0.315 (s.d. 0.062), of DAgger 0.402 (s.d. 0.008),
    expert 0.415: 88% of the gap closed (84-90% in the seven blocks of 30 seeds).  Per seed,
    x = V_dagger - 0.6 V* - 0.4 V_clone (the claim is mean x >= 0) has mean 0.0275 and s.d. 0.0263, so a mean
    over 30 fresh seeds fails with probability about 5e-9 (z = 5.7, normal approximation).  Cloning as many
    expert episodes (16, about 1140 labels) does as well (0.405): in a table the learner copies the expert
    exactly wherever it has data, so DAgger's labels of the learner's own detours buy no more than the
    expert's.
    """
    mdp = make_mdp("FrozenLake8x8-v0")
    expert = optimal_policy(mdp)
    V_star = start_value(mdp, expert)
    clone, dagger = [], []
    for seed in range(30):
        clone.append(start_value(mdp, im.dagger(env_of(mdp, seed, 200), expert, 1, 2)))
        dagger.append(start_value(mdp, im.dagger(env_of(mdp, seed, 200), expert, 8, 2)))
    closed = (np.mean(dagger) - np.mean(clone)) / (V_star - np.mean(clone))
    assert closed >= 0.6, (np.mean(clone), np.mean(dagger), V_star)


# ----------------------------------------------------------------------- MARWIL


BETAS = (0.0, 0.25, 0.5, 0.75, 1.0, 2.0)


def test_marwil_on_noisy_data_improves_with_beta(capsys):
    """Gridworld5x5 (S&B Ex. 3.5), 20 episodes of 100 steps from pi = 0.3 expert + 0.7 uniform, seeds 0-3:
    V(start) of marwil(..., beta) increases over beta = 0, .25, .5, .75, 1 on every seed, and every beta > 0
    beats behaviour cloning (beta = 0).

    Calibration over seeds 0-199: every seed was increasing over 0..1 and beat beta = 0; the smallest step,
    beta .75 -> 1, had mean 1.06 and minimum 0.55 (beta 1 -> 2 went down on 3% of the seeds, so 2 is
    not claimed).  Means over the 200 seeds: 4.22, 8.92, 12.73, 14.90, 15.96, 16.95 (behaviour policy 4.22,
    expert 17.33), the slides' TORCS shape.
    """
    mdp = make_mdp("Gridworld5x5-v0")
    expert = optimal_policy(mdp)
    noisy = 0.3 * expert + 0.7 / mdp.n_actions
    table = []
    for seed in range(4):
        data = rollouts(env_of(mdp, seed), noisy, 20, np.random.default_rng([seed, 1]))
        table.append([start_value(mdp, im.marwil(data, mdp.n_states, mdp.n_actions, mdp.gamma, b)) for b in BETAS])
    table = np.array(table)
    with capsys.disabled():
        print("\nMARWIL, Gridworld5x5, noisy data, V(start) per beta (rows: seeds 0-3)")
        print("  beta  " + "  ".join(f"{b:6g}" for b in BETAS))
        for row in table:
            print("        " + "  ".join(f"{v:6.3f}" for v in row))
    assert np.all(np.diff(table[:, :5], axis=1) > 0), table
    assert np.all(table[:, 1:] > table[:, :1]), table


def test_marwil_at_beta_zero_is_cloning_bit_for_bit():
    mdp = make_mdp("Gridworld5x5-v0")
    data = rollouts(env_of(mdp, 7), np.full((25, 4), 0.25), 5, np.random.default_rng(7))
    states = np.concatenate([s for s, _, _ in data])
    actions = np.concatenate([a for _, a, _ in data])
    assert np.array_equal(im.marwil(data, 25, 4, 0.9, 0.0), im.behavior_cloning(states, actions, 25, 4))


def test_in_a_table_a_per_state_baseline_cancels():
    """Weighting by exp(beta R_>=t) instead of exp(beta A^_t) gives the same tabular fit: V^(s_t) is one factor
    per state, which each state's normalisation removes (why the grader cannot tell them apart)."""
    rng = np.random.default_rng(3)
    episodes = [(rng.integers(4, size=6), rng.integers(3, size=6), rng.normal(size=6)) for _ in range(5)]
    shifted = [(s, a, r) for s, a, r in episodes]
    fit = im.marwil(shifted, 4, 3, 0.9, 1.5)
    states = np.concatenate([s for s, _, _ in episodes])
    actions = np.concatenate([a for _, a, _ in episodes])
    to_go = np.concatenate([[sum(0.9 ** k * r[t + k] for k in range(len(r) - t)) for t in range(len(r))]
                            for _, _, r in episodes])
    weights = np.zeros((4, 3))
    np.add.at(weights, (states, actions), np.exp(1.5 * to_go))
    assert np.allclose(fit, weights / weights.sum(axis=1, keepdims=True), atol=1e-12)


# ----------------------------------------------------------- Gymnasium's own envs


@pytest.mark.parametrize("env_id, limit", [("FrozenLake-v1", None), ("CliffWalking-v1", 200)])
def test_every_function_on_gymnasiums_envs(env_id, limit):
    env = gym.make(env_id) if limit is None else gym.make(env_id, max_episode_steps=limit)
    mdp = TabularMDP.from_gymnasium(env, 0.95)
    S, A = mdp.n_states, mdp.n_actions
    expert = optimal_policy(mdp)
    env.reset(seed=1)
    learner = im.dagger(env, expert, 3, 2)
    assert learner.shape == (S, A) and np.allclose(learner.sum(axis=1), 1.0)
    demonstrated = ~np.all(np.isclose(learner, 1.0 / A), axis=1)
    assert demonstrated.any()
    assert np.array_equal(np.argmax(learner[demonstrated], axis=1), np.argmax(expert[demonstrated], axis=1))
    noisy = 0.5 * expert + 0.5 / A
    env.reset(seed=2)
    data = rollouts(env, noisy, 5, np.random.default_rng(2))
    states = np.concatenate([s for s, _, _ in data])
    actions = np.concatenate([a for _, a, _ in data])
    clone = im.behavior_cloning(states, actions, S, A)
    assert np.array_equal(im.marwil(data, S, A, mdp.gamma, 0.0), clone)
    fit = im.marwil(data, S, A, mdp.gamma, 2.0)
    assert fit.shape == (S, A) and np.all(np.isfinite(fit)) and np.allclose(fit.sum(axis=1), 1.0)
    V = values(mdp, noisy)
    Adv = mdp.R + mdp.gamma * np.einsum("sat,t->sa", mdp.P, V) - V[:, None]
    assert np.all(values(mdp, im.advantage_weighted_policy(noisy, Adv, 1.0)) >= V - 1e-9)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("call, message", [
    (lambda: im.behavior_cloning([0, 5], [0, 1], 3, 2), "states must lie in 0..2"),
    (lambda: im.behavior_cloning([0, 1], [0], 3, 2), "one length"),
    (lambda: im.behavior_cloning([0.5], [0], 3, 2), "integer indices"),
    (lambda: im.behavior_cloning([0], [0], 0, 2), "n_states must be a positive integer"),
    (lambda: im.advantage_weighted_policy([[0.5, 0.6]], [[0, 0]], 1.0), "probability distributions"),
    (lambda: im.advantage_weighted_policy([[0.5, 0.5]], [[0, 0, 0]], 1.0), "the policy's shape"),
    (lambda: im.advantage_weighted_policy([[0.5, 0.5]], [[0, np.inf]], 1.0), "finite"),
    (lambda: im.advantage_weighted_policy([[0.5, 0.5]], [[0, 0]], -1.0), "beta must be"),
    (lambda: im.marwil([([0], [0])], 2, 2, 0.9, 1.0), "(states, actions, rewards)"),
    (lambda: im.marwil([([0], [0], [1.0, 2.0])], 2, 2, 0.9, 1.0), "rewards must be"),
    (lambda: im.marwil([], 2, 2, 1.5, 1.0), "gamma must be"),
    (lambda: im.marwil("abc", 2, 2, 0.9, 1.0), "list of"),
])
def test_bad_input_is_one_clear_error(call, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        call()


def test_dagger_refuses_a_policy_of_the_wrong_shape_and_zero_iterations():
    env = env_of(cases.small_fixed_mdp(), 0)
    with pytest.raises(ValueError, match="expert_policy must have shape"):
        im.dagger(env, np.full((3, 2), 0.5), 1, 1)
    with pytest.raises(ValueError, match="num_iterations must be a positive integer"):
        im.dagger(env, np.full((4, 2), 0.5), 0, 1)


def test_empty_data_gives_the_uniform_policy():
    assert np.array_equal(im.behavior_cloning([], [], 2, 4), np.full((2, 4), 0.25))
    assert np.array_equal(im.marwil([], 2, 4, 0.9, 1.0), np.full((2, 4), 0.25))


@pytest.mark.parametrize("pattern, name", [(r"expert = np\.eye\(A\)\[(\[[\d, ]+\])\]", "FrozenLake4x4-v0"),
                                           (r"grid_expert = np\.eye\(4\)\[(\[[\d, ]+\])\]", "Gridworld5x5-v0")])
def test_the_notebooks_written_out_experts_are_optimal(pattern, name):
    """The notebook cells give their experts as action lists (no dp code in the stub): each is optimal."""
    import ast
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "solutions" / "imitation.py").read_text()
    actions = ast.literal_eval(re.search(pattern, text).group(1))
    mdp = make_mdp(name)
    written = np.eye(mdp.n_actions)[actions]
    assert np.allclose(values(mdp, written), values(mdp, optimal_policy(mdp)), atol=1e-9)
