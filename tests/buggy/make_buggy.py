"""The buggy variants: the reference solution with exactly one realistic mistake each.

Each variant is one textual edit of ``solutions/<module>.py`` (asserted to
apply exactly once), so every file is a full module differing from the
reference in one place.  ``EXPECTED_NAME`` is the mistake name (its module's
MISTAKES, or autograder/mistakes.py's shared CATALOG) the feedback should give, or None when the mistake
is only expected to lose points.  The variants are generated from today's references whenever they are needed
(tests/test_grading_content.py, benchmarks/bench_grading.py), so they cannot
go stale and are not committed as copies. To read them:

    python tests/buggy/make_buggy.py OUT_DIR      # writes OUT_DIR/<module>/<variant>.py
"""

from __future__ import annotations

from pathlib import Path

from course_rl.registry import MODULES

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

# module -> variant -> (old, new, expected mistake name)
VARIANTS = {
    "dp": {
        "missing_gamma": ("Q = mdp.R + mdp.gamma * mdp.P.dot(V_next)", "Q = mdp.R + mdp.P.dot(V_next)",
                          "missing_gamma"),
        "in_place_sweep": ("    Q = q_from_v(mdp, V)\n    V_new = np.sum(policy * Q, axis=1)",
                           "    V_new = V.copy()\n    for s in range(mdp.n_states):\n"
                           "        V_new[s] = np.sum(policy[s] * q_from_v(mdp, V_new)[s])", "in_place_sweep"),
        "max_instead_of_expectation": ("V_new = np.sum(policy * Q, axis=1)", "V_new = Q.max(axis=1)",
                                       "max_instead_of_expectation"),
        "ties_to_highest": ("policy[np.arange(Q.shape[0]), np.argmax(Q, axis=1)] = 1.0",
                            "policy[np.arange(Q.shape[0]), Q.shape[1] - 1 - np.argmax(Q[:, ::-1], axis=1)] = 1.0",
                            "ties_to_highest"),
        "never_improves": ("        if np.array_equal(new_policy, policy):\n            return V, policy",
                           "        if True:\n            return V, policy", "evaluation_only"),
        "modifies_input": ("    V_new[mdp.terminal] = 0.0\n    return V_new",
                           "    V_new[mdp.terminal] = 0.0\n    V[:] = V_new\n    return V", "modified_input"),
        # exact_policy_evaluation (its mistakes also reach policy_iteration, which calls it)
        "exact_pe_missing_gamma": ("A = np.eye(int(live.sum())) - mdp.gamma * P_pi[np.ix_(live, live)]",
                                   "A = np.eye(int(live.sum())) - P_pi[np.ix_(live, live)]", "missing_gamma"),
        "exact_pe_terminal_states_in_solve": ("    live = ~mdp.terminal\n",
                                              "    live = np.ones(mdp.n_states, dtype=bool)\n",
                                              "terminal_states_in_solve"),
        "exact_pe_transposed": ('    P_pi = np.einsum("sa,sat->st", policy, mdp.P)',
                                '    P_pi = np.einsum("sa,sat->ts", policy, mdp.P)', "transposed_transition_matrix"),
    },
    "mc": {
        "every_visit_always": ("            if first_visit and s in seen:\n                continue\n", "",
                               "every_visit_instead_of_first"),
        "missing_gamma": ("future = rewards[t] + gamma * future", "future = rewards[t] + future", "missing_gamma"),
        "alpha_ignored": ("step = 1.0 / visits[s] if alpha is None else alpha", "step = 1.0 / visits[s]",
                          "alpha_ignored"),
        "reset_with_seed": ("    s, _ = env.reset()\n", "    s, _ = env.reset(seed=0)\n", "reset_with_seed"),
        "global_rng": ("a = int(rng.choice(n_actions, p=policy[s]))",
                       "a = int(np.random.choice(n_actions, p=policy[s]))", "global_rng"),
        "gamma_t_in_returns": ("        G[t] = future\n", "        G[t] = future * gamma ** t\n",
                               "gamma_power_from_episode_start"),
        # the off-by-one that coincides with "return_excludes_current_reward" on a one-step episode
        "last_reward_dropped": ("    for t in reversed(range(len(rewards))):\n",
                                "    for t in reversed(range(len(rewards) - 1)):\n", "last_reward_dropped"),
    },
    "td": {
        "terminal_bootstrap": ("target = r if terminated else r + gamma * V[s_next]", "target = r + gamma * V[s_next]",
                               "terminal_bootstrap"),
        "missing_gamma": ("target = r if terminated else r + gamma * V[s_next]",
                          "target = r if terminated else r + V[s_next]", "missing_gamma"),
        "alpha_ignored": ("    V[s] += alpha * delta\n    return float(delta)",
                          "    V[s] += delta\n    return float(delta)", "alpha_ignored"),
        "no_bootstrap_on_truncation": (
            "            td0_update(V, s, r, s_next, terminated, alpha, gamma)\n",
            "            td0_update(V, s, r, s_next, terminated or truncated, alpha, gamma)\n",
            "no_bootstrap_on_truncation"),
        "delta_after_update": ("    V[s] += alpha * delta\n    return float(delta)",
                               "    V[s] += alpha * delta\n    return float(target - V[s])", "delta_after_update"),
        "global_rng": ("a = int(rng.choice(n_actions, p=policy[s]))",
                       "a = int(np.random.choice(n_actions, p=policy[s]))", "global_rng"),
    },
    "q_learning": {
        "no_random_tie_break": ("return int(best_actions[rng.integers(len(best_actions))])",
                                "return int(best_actions[0])", "no_random_tie_break"),
        "greedy_excluded_from_exploration": (
            "        return int(rng.integers(len(q_values)))",
            "        others = np.flatnonzero(q_values != q_values.max())\n"
            "        return int(rng.choice(others)) if len(others) else int(rng.integers(len(q_values)))",
            "greedy_excluded_from_exploration"),
        "sarsa_with_max": ("target = r if terminated else r + gamma * Q[s_next, a_next]",
                           "target = r if terminated else r + gamma * np.max(Q[s_next])", "sarsa_with_max"),
        "terminal_bootstrap": ("target = r if terminated else r + gamma * np.max(Q[s_next])",
                               "target = r + gamma * np.max(Q[s_next])", "terminal_bootstrap"),
        "softmax_overflow": ("    z = z - z.max()", "    z = z", "softmax_overflow"),
        "epsilon_inverted": ("    if rng.random() < epsilon:\n        return",
                             "    if rng.random() > epsilon:\n        return", "epsilon_inverted"),
        "q_truncation_as_termination": (
            "            q_learning_update(Q, s, a, r, s_next, terminated, alpha, gamma)\n",
            "            q_learning_update(Q, s, a, r, s_next, terminated or truncated, alpha, gamma)\n",
            "no_bootstrap_on_truncation"),
        "sarsa_truncation_as_termination": (
            "            sarsa_update(Q, s, a, r, s_next, a_next, terminated, alpha, gamma)\n",
            "            sarsa_update(Q, s, a, r, s_next, a_next, terminated or truncated, alpha, gamma)\n",
            "no_bootstrap_on_truncation"),
        "q_ignores_truncation": ("            if terminated or truncated:\n                break\n"
                                 "            s = s_next\n",
                                 "            if terminated:\n                break\n            s = s_next\n",
                                 "episode_not_ended_at_truncation"),
    },
    "reinforce": {
        "missing_minus_pi": ("grad[s] = -softmax_policy(theta)[s]", "grad[s] = 0.0", "missing_minus_pi"),
        "softmax_overflow": ("z = theta - theta.max(axis=1, keepdims=True)", "z = theta", "softmax_overflow"),
        "reward_to_go_swapped": ("    if reward_to_go:\n        psi = reward_to_go_values",
                                 "    if not reward_to_go:\n        psi = reward_to_go_values", "reward_to_go_ignored"),
        "baseline_added": ("weights = psi - baseline", "weights = psi + baseline", "baseline_added"),
        "descent": ("theta += learning_rate * reinforce_gradient(", "theta -= learning_rate * reinforce_gradient(",
                    "descent_instead_of_ascent"),
        "gamma_t_factor": ("weights = psi - baseline", "weights = (psi - baseline) * gamma ** np.arange(len(rewards))",
                           "gamma_t_factor"),
        # acting with the wrong policy: pi computed once, before the first update
        "policy_not_updated": ("    for episode in range(num_episodes):\n        pi = softmax_policy(theta)\n",
                               "    pi = softmax_policy(theta)\n    for episode in range(num_episodes):\n",
                               "policy_not_updated"),
        "greedy_actions": ("a = int(rng.choice(n_actions, p=pi[s]))", "a = int(np.argmax(pi[s]))",
                           "greedy_instead_of_sampling"),
        # REINFORCE has no value to bootstrap from: at a time limit the episode just ends, so
        # "truncation treated as termination" changes nothing; the truncation bug it can have is this one.
        "ignores_truncation": ("            if terminated or truncated:\n                break",
                               "            if terminated:\n                break", "episode_not_ended_at_truncation"),
    },
    "ppo": {
        "log_softmax_overflow": ("    shifted = theta - theta.max(axis=1, keepdims=True)\n", "    shifted = theta\n",
                                 "log_softmax_overflow"),
        "ratio_inverted": ("return np.exp(log_softmax_policy(theta)[states, actions] - "
                           "log_softmax_policy(theta_old)[states, actions])",
                           "return np.exp(log_softmax_policy(theta_old)[states, actions] - "
                           "log_softmax_policy(theta)[states, actions])", "ratio_inverted"),
        "max_instead_of_min": ("np.mean(np.minimum(rho * advantages, clipped * advantages))",
                               "np.mean(np.maximum(rho * advantages, clipped * advantages))", "max_instead_of_min"),
        "clip_binds_on_both_sides": (
            "    binds = ((advantages > 0) & (rho > 1.0 + clip_epsilon)) | ((advantages < 0) & "
            "(rho < 1.0 - clip_epsilon))",
            "    binds = (rho > 1.0 + clip_epsilon) | (rho < 1.0 - clip_epsilon)", "clip_without_min"),
        "no_clipping": (
            "    binds = ((advantages > 0) & (rho > 1.0 + clip_epsilon)) | ((advantages < 0) & "
            "(rho < 1.0 - clip_epsilon))",
            "    binds = np.zeros(len(states), dtype=bool)", "no_clipping"),
        "gradient_without_ratio": ("weights = np.where(binds, 0.0, advantages * rho) / len(states)",
                                   "weights = np.where(binds, 0.0, advantages) / len(states)",
                                   "gradient_without_ratio"),
        "gradient_batch_sum": ("weights = np.where(binds, 0.0, advantages * rho) / len(states)",
                               "weights = np.where(binds, 0.0, advantages * rho)", "batch_sum_instead_of_mean"),
        "kl_reversed": ("per_state = np.sum(np.exp(log_old) * (log_old - log_new), axis=1)",
                        "per_state = np.sum(np.exp(log_new) * (log_new - log_old), axis=1)", "kl_reversed"),
        "kl_gradient_sign_flipped": ("return share[:, None] * (pi_new - pi_old)",
                                     "return share[:, None] * (pi_old - pi_new)", "kl_gradient_sign_flipped"),
        "kl_penalty_added": ("step = step - kl_coef * kl_gradient(", "step = step + kl_coef * kl_gradient(",
                             "kl_penalty_added"),
        "theta_old_refreshed_each_epoch": ("        for _ in range(int(epochs)):\n",
                                           "        for _ in range(int(epochs)):\n"
                                           "            theta_old = theta.copy()\n",
                                           "theta_old_refreshed_each_epoch"),
        "epochs_ignored": ("        for _ in range(int(epochs)):\n", "        for _ in range(1):\n", "epochs_ignored"),
        "gae_lambda_dropped": ("advantage = deltas[t] + gamma * lam * advantage",
                               "advantage = deltas[t] + gamma * advantage", "gae_lambda_dropped"),
        "no_bootstrap_on_truncation": ("value_after = 0.0 if terminated else V[s_next]", "value_after = 0.0",
                                       "no_bootstrap_on_truncation"),
        "critic_fit_to_lambda_returns": ("batch_targets.append(targets)",
                                         "batch_targets.append(advantages + V[states])",
                                         "critic_fit_to_lambda_returns"),
        "greedy_actions": ("a = int(rng.choice(n_actions, p=pi[s]))", "a = int(np.argmax(pi[s]))",
                           "batch_collected_greedily"),
    },
}


def variant_sources(folder: Path) -> dict[Path, str]:
    """``folder/<module>/<variant>.py`` -> its text: the current reference with its one edit."""
    unknown = sorted(set(VARIANTS) - set(MODULES))
    if unknown:
        raise SystemExit(f"tests/buggy/make_buggy.py: {unknown[0]!r} is not an exercise module (course_rl/registry.py)")
    sources = {}
    for module, variants in VARIANTS.items():
        source = (ROOT / "solutions" / f"{module}.py").read_text()
        for name, (old, new, _) in variants.items():
            count = source.count(old)
            if count != 1:
                raise SystemExit(f"{module}/{name}: the edit matches {count} places in solutions/{module}.py")
            header = f"# BUGGY VARIANT (tests/buggy/make_buggy.py): {module}/{name}: one deliberate mistake.\n"
            sources[Path(folder) / module / f"{name}.py"] = header + source.replace(old, new)
    return sources


def write_variants(folder: Path) -> dict[Path, str]:
    """Write every variant under ``folder``; returns what was written."""
    sources = variant_sources(folder)
    for path, text in sources.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return sources


def main() -> None:
    import sys

    if len(sys.argv) != 2:
        raise SystemExit("usage: python tests/buggy/make_buggy.py OUT_DIR")
    print("written:", len(write_variants(Path(sys.argv[1]))), "variants")


if __name__ == "__main__":
    main()
