"""TabularEnv: its samples follow the model, the Gymnasium API details, rendering."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from course_rl import TabularEnv, TabularMDP
from course_rl import envs as catalog

#: Family-wise false-failure probability of one frequency check (all cells of one MDP together).
FAMILY_ALPHA = 1e-3
SAMPLES_PER_PAIR = 4000


def chi_square_sf(x: float, dof: int) -> float:
    """P(X >= x) for X ~ chi-square(dof), exact closed forms for integer dof.

    Even dof: exp(-x/2) * sum_{i < dof/2} (x/2)^i / i!.  Odd dof:
    erfc(sqrt(x/2)) + sqrt(2/pi) exp(-x/2) * sum_{i=1}^{(dof-1)/2} x^{i-1/2} / (1*3*...*(2i-1)).
    """
    if x <= 0:
        return 1.0
    if dof % 2 == 0:
        term, total = 1.0, 1.0
        for i in range(1, dof // 2):
            term *= (x / 2) / i
            total += term
        return math.exp(-x / 2) * total
    total, term = 0.0, math.sqrt(x)
    for i in range(1, (dof - 1) // 2 + 1):
        if i > 1:
            term *= x / (2 * i - 1)
        total += term
    return math.erfc(math.sqrt(x / 2)) + math.sqrt(2 / math.pi) * math.exp(-x / 2) * total


def test_chi_square_sf_known_values():
    # Standard table values: the 5% critical points of chi-square(1), (2), (3), (10).
    for dof, critical in ((1, 3.841459), (2, 5.991465), (3, 7.814728), (10, 18.307038)):
        assert chi_square_sf(critical, dof) == pytest.approx(0.05, rel=1e-5)


def frequency_tests(env: TabularEnv, P: np.ndarray, seed: int, n: int = SAMPLES_PER_PAIR):
    """Sample ``n`` steps from every (s, a) of ``env``; test the next-state counts against ``P``.

    Returns ``(impossible, p_values)``: the (s, a) pairs where an outcome with
    p = 0 occurred (an exact check), and per (s, a) the p-value of a Pearson
    chi-square goodness-of-fit test (cells with an expected count below 5
    pooled, so the chi-square approximation holds).
    """
    n_states, n_actions, _ = P.shape
    env.reset(seed=seed)
    impossible, p_values = [], {}
    for s in range(n_states):
        for a in range(n_actions):
            counts = np.zeros(n_states)
            for _ in range(n):
                env.s = s  # place the agent; TabularEnv's state is its public attribute
                s_next, *_ = env.step(a)
                counts[s_next] += 1
            if ((P[s, a] == 0) & (counts > 0)).any():
                impossible.append((s, a))
                continue
            expected = n * P[s, a]
            big = expected >= 5
            observed_bins, expected_bins = list(counts[big]), list(expected[big])
            if (~big & (P[s, a] > 0)).any():
                observed_bins.append(counts[~big].sum())
                expected_bins.append(expected[~big].sum())
            dof = len(expected_bins) - 1
            if dof > 0:  # a single possible outcome is checked exactly above
                statistic = sum((o - e) ** 2 / e for o, e in zip(observed_bins, expected_bins))
                p_values[(s, a)] = chi_square_sf(statistic, dof)
    return impossible, p_values


def frequency_failures(env: TabularEnv, P: np.ndarray, seed: int, n: int = SAMPLES_PER_PAIR,
                       alpha: float = FAMILY_ALPHA) -> list[str]:
    """The failures of ``frequency_tests`` (empty: pass).

    Each chi-square test is at level alpha / K (Bonferroni over the K = S * A
    pairs), so a correct env fails with probability at most about ``alpha``.
    """
    impossible, p_values = frequency_tests(env, P, seed, n)
    level = alpha / P.shape[0] / P.shape[1]
    failures = [f"P[{s}, {a}]: an outcome with probability 0 was sampled" for s, a in impossible]
    failures += [f"P[{s}, {a}]: chi-square p = {p:.2e} < {level:.1e}" for (s, a), p in p_values.items() if p < level]
    return failures


def _random_mdp(seed: int, n_states: int = 5, n_actions: int = 3) -> TabularMDP:
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(n_states, 2.0), size=(n_states, n_actions))
    return TabularMDP(P, rng.normal(size=(n_states, n_actions)), 0.9)


FREQUENCY_MDPS = {
    "FrozenLake4x4-v0": lambda: catalog.make_mdp("FrozenLake4x4-v0"),
    "PolicyEvaluation-v0": lambda: catalog.make_mdp("PolicyEvaluation-v0"),
    "Commute-v0": lambda: catalog.make_mdp("Commute-v0"),
    "random dense 5x3": lambda: _random_mdp(7),
}


@pytest.mark.parametrize("name", list(FREQUENCY_MDPS))
def test_transition_frequencies_match_P(name):
    """Empirical next-state frequencies match p(s'|s, a); false-failure probability <= ~1e-3 per MDP.

    Calibration (not a tuned seed): ``python tests/test_env.py`` runs the
    check over seeds 0..99 for each of these MDPs and reports the failures
    and how uniform the per-(s, a) p-values are; see CALIBRATION below.
    """
    mdp = FREQUENCY_MDPS[name]()
    assert frequency_failures(TabularEnv(mdp), mdp.P, seed=12345) == []


def test_the_frequency_check_can_fail():
    """Power: an env whose table is off by 0.05 in one row is caught (the check is not vacuous)."""
    mdp = catalog.make_mdp("FrozenLake4x4-v0")
    P = np.array(mdp.P)
    s, a = 0, 1  # slippery: 1/3 each to states 0, 1 and 4
    assert np.count_nonzero(P[s, a]) == 3
    wrong = P.copy()
    wrong[s, a, np.flatnonzero(P[s, a])[:2]] += [0.05, -0.05]
    failures = frequency_failures(TabularEnv(mdp), wrong, seed=12345)
    assert len(failures) == 1 and failures[0].startswith("P[0, 1]")


def test_reset_draws_the_start_from_initial():
    """Start-state frequencies over 14 equally likely starts (Gridworld4x4); false failure 1e-3."""
    mdp = catalog.make_mdp("Gridworld4x4-v0")
    env = TabularEnv(mdp)
    env.reset(seed=3)
    n = 14_000
    counts = np.zeros(mdp.n_states)
    for _ in range(n):
        s, info = env.reset()
        counts[s] += 1
        assert info["prob"] == pytest.approx(mdp.initial[s])
    assert counts[mdp.terminal].sum() == 0
    expected = n * mdp.initial[~mdp.terminal]
    statistic = float(((counts[~mdp.terminal] - expected) ** 2 / expected).sum())
    assert chi_square_sf(statistic, int((~mdp.terminal).sum()) - 1) > 1e-3


def test_step_pays_the_outcome_reward_reports_prob_and_terminates_on_entering_terminal():
    mdp = catalog.make_mdp("FrozenLake4x4-v0")
    env = TabularEnv(mdp)
    rewards = mdp.reward_table()
    s, _ = env.reset(seed=0)
    seen_terminated = 0
    for _ in range(3000):
        a = int(env.np_random.integers(mdp.n_actions))
        s_next, reward, terminated, truncated, info = env.step(a)
        assert type(s_next) is int and type(reward) is float and type(terminated) is bool
        assert reward == rewards[s, a, s_next]
        assert info["prob"] == pytest.approx(mdp.P[s, a, s_next])
        assert terminated == bool(mdp.terminal[s_next]) and truncated is False
        s = s_next
        if terminated:
            seen_terminated += 1
            s, _ = env.reset()
    assert seen_terminated > 10


def test_same_seed_same_trajectory():
    mdp = catalog.make_mdp("PolicyEvaluation-v0")

    def trajectory(seed):
        env = TabularEnv(mdp)
        out = [env.reset(seed=seed)[0]]
        for t in range(200):
            s, r, terminated, _, _ = env.step(t % 4)
            out.append((s, r))
            if terminated:
                out.append(env.reset()[0])
        return out

    assert trajectory(5) == trajectory(5)
    assert trajectory(5) != trajectory(6)


def test_numpy_integer_actions_work_and_bad_actions_are_clear_errors():
    env = TabularEnv(catalog.make_mdp("RandomWalk-v0"))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    assert env.step(np.int64(1))[0] == 4  # C -> D
    for bad in (2, -1):
        with pytest.raises(ValueError, match=r"not in Discrete\(2\)"):
            env.step(bad)
    for bad in (1.0, "1", None):
        with pytest.raises(ValueError, match="must be an integer"):
            env.step(bad)


def test_constructor_errors():
    with pytest.raises(TypeError, match="TabularMDP"):
        TabularEnv("FrozenLake")
    with pytest.raises(ValueError, match="unknown render_mode"):
        TabularEnv(catalog.make_mdp("RandomWalk-v0"), render_mode="human")


def test_gymnasium_make_applies_the_time_limit():
    env = gym.make("course_rl/Gridworld5x5-v0")  # continuing: only the time limit ends an episode
    env.reset(seed=0)
    limit = catalog.max_episode_steps("Gridworld5x5-v0")
    for t in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(t % 4)
        assert not terminated
        assert truncated == (t == limit)
    assert isinstance(env.unwrapped, TabularEnv)


# ---------------------------------------------------------------- rendering
def test_render_ansi_draws_the_grid_with_the_agent():
    env = TabularEnv(catalog.make_mdp("FrozenLake4x4-v0"), render_mode="ansi")
    env.reset(seed=0)
    assert env.render() == "@...\n.H.H\n...H\nH..G\n"
    env.step(2)
    text = env.render()
    assert text.splitlines()[0] == "  (right)" and text.count("@") == 1


def test_render_ansi_without_a_grid_names_the_state():
    env = TabularEnv(catalog.make_mdp("Commute-v0"), render_mode="ansi")
    env.reset(seed=0)
    assert "home (morning)" in env.render()


def test_render_rgb_array():
    mdp = catalog.make_mdp("CliffWalking-v0")
    env = TabularEnv(mdp, render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.dtype == np.uint8 and image.shape == (4 * 32, 12 * 32, 3)
    agent_pixel = image[3 * 32 + 16, 0 * 32 + 16]  # the start cell's centre
    assert agent_pixel.tolist() == [220, 40, 40]
    assert len({tuple(p) for p in image.reshape(-1, 3)}) >= 4  # free, cliff, goal, agent at least


def test_render_without_render_mode_warns_and_returns_none():
    env = TabularEnv(catalog.make_mdp("RandomWalk-v0"))
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


# Result of `python tests/test_env.py` (the calibration run), pasted:
CALIBRATION = """0 failed checks in 400 (seeds 0..99 x 4 MDPs); 9900 chi-square p-values:
fraction < 0.05 = 0.0476, < 0.01 = 0.0084, < 0.001 = 0.0009"""  # uniform p-values, as they should be


if __name__ == "__main__":  # calibration over many seeds
    failed, all_p = 0, []
    for build in FREQUENCY_MDPS.values():
        mdp = build()
        for seed in range(100):
            impossible, p_values = frequency_tests(TabularEnv(mdp), mdp.P, seed=seed)
            level = FAMILY_ALPHA / mdp.n_states / mdp.n_actions
            failed += bool(impossible) or any(p < level for p in p_values.values())
            all_p.extend(p_values.values())
    all_p = np.array(all_p)
    print(f"{failed} failed checks in {100 * len(FREQUENCY_MDPS)} (seeds 0..99 x {len(FREQUENCY_MDPS)} MDPs); "
          f"{all_p.size} chi-square p-values: fraction < 0.05 = {np.mean(all_p < 0.05):.4f}, "
          f"< 0.01 = {np.mean(all_p < 0.01):.4f}, < 0.001 = {np.mean(all_p < 0.001):.4f}")


def test_discrete_sizes_reads_a_tabular_envs_spaces_and_names_any_other():
    """course_rl.env.discrete_sizes: (S, A) of a wrapped or bare tabular env; a Box space is one ValueError."""
    import gymnasium

    from course_rl.env import discrete_sizes

    assert discrete_sizes(gymnasium.make("course_rl/CliffWalking-v0")) == (48, 4)
    assert discrete_sizes(gymnasium.make("FrozenLake-v1")) == (16, 4)
    with pytest.raises(ValueError, match=r"^env must have Discrete observation and action spaces \(a tabular env\); "
                                         r"got observation_space Box"):
        discrete_sizes(gymnasium.make("CartPole-v1"))
    with pytest.raises(ValueError, match="got observation_space None"):
        discrete_sizes(object())
