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
        # the rules of the docstrings (each RULES entry of autograder/tests/test_dp.py names its variants)
        "q_from_v_terminal_value_used": ("V_next = np.where(mdp.terminal, 0.0, V)  # V(terminal) = 0 by definition",
                                         "V_next = V", "terminal_value_used"),
        "q_from_v_masks_v_in_place": ("V_next = np.where(mdp.terminal, 0.0, V)  # V(terminal) = 0 by definition",
                                      "V_next = V\n    V_next[mdp.terminal] = 0.0", "modified_input"),
        "backup_terminal_value_used": ("    Q = q_from_v(mdp, V)\n    V_new = np.sum(policy * Q, axis=1)",
                                       "    Q = mdp.R + mdp.gamma * mdp.P.dot(V)\n"
                                       "    V_new = np.sum(policy * Q, axis=1)", "terminal_value_used"),
        "evaluation_returns_previous_sweep": ("        if np.abs(V_new - V).max() < tol:\n            return V_new\n",
                                              "        if np.abs(V_new - V).max() < tol:\n            return V\n",
                                              "returns_previous_sweep"),
        "value_iteration_returns_previous_sweep": ("            return V_new, greedy_policy(q_from_v(mdp, V_new))",
                                                   "            return V, greedy_policy(q_from_v(mdp, V))",
                                                   "returns_previous_sweep"),
        "policy_iteration_spreads_ties": ("        new_policy = greedy_policy(Q)\n",
                                          "        best = Q == Q.max(axis=1, keepdims=True)\n"
                                          "        new_policy = best / best.sum(axis=1, keepdims=True)\n",
                                          "uniform_over_ties"),
        "greedy_spreads_ties": ("    policy[np.arange(Q.shape[0]), np.argmax(Q, axis=1)] = 1.0\n",
                                "    best = Q == Q.max(axis=1, keepdims=True)\n"
                                "    policy = best / best.sum(axis=1, keepdims=True)\n", "uniform_over_ties"),
        "value_iteration_averages": ("V_new = q_from_v(mdp, V).max(axis=1)", "V_new = q_from_v(mdp, V).mean(axis=1)",
                                     "expectation_instead_of_max"),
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
        "generate_episode_ignores_truncation": (
            "        if terminated or truncated:\n            break\n        s = s_next\n",
            "        if terminated:\n            break\n        s = s_next\n", "episode_not_ended_at_truncation"),
        # the step count tested after the step: max_steps=0 still takes one step (and then runs to the end)
        "max_steps_checked_after_step": (
            "    while max_steps is None or len(states) < max_steps:\n",
            "    while True:\n        if max_steps is not None and len(states) == max_steps and len(states) > 0:\n"
            "            break\n", "max_steps_checked_after_step"),
        "terminal_state_recorded": ("        states.append(s)\n", "        states.append(s_next)\n", None),
        "updates_backwards": ("        for t, s in enumerate(states):\n",
                              "        for t, s in reversed(list(enumerate(states))):\n", None),
        "default_every_visit": ("first_visit=True, alpha=None):", "first_visit=False, alpha=None):",
                                "every_visit_instead_of_first"),
        "values_start_at_one": ("    V = np.zeros(policy.shape[0])\n", "    V = np.ones(policy.shape[0])\n", None),
        # the most likely action instead of a draw: only the (hidden) statistical tests can tell
        "actions_not_sampled": ("a = int(rng.choice(n_actions, p=policy[s]))", "a = int(np.argmax(policy[s]))", None),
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
        "reset_with_seed": ("        s, _ = env.reset()\n", "        s, _ = env.reset(seed=0)\n", "reset_with_seed"),
        "td_ignores_truncation": ("            if terminated or truncated:\n                break\n",
                                  "            if terminated:\n                break\n",
                                  "episode_not_ended_at_truncation"),
        "td_update_not_in_place": ("    target = r if terminated else r + gamma * V[s_next]\n",
                                   "    V = np.array(V, dtype=float)\n"
                                   "    target = r if terminated else r + gamma * V[s_next]\n",
                                   "not_in_place"),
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
        "sarsa_draws_after_terminal": ("a_next = 0 if terminated else epsilon_greedy(Q[s_next], epsilon, rng)",
                                       "a_next = epsilon_greedy(Q[s_next], epsilon, rng)",
                                       "sarsa_draws_after_terminal"),
        "beta_ignored": ("    z = beta * q_values\n", "    z = q_values\n", "beta_ignored"),
        "q_global_rng": ("    if rng.random() < epsilon:\n", "    if np.random.random() < epsilon:\n", "global_rng"),
        "q_starts_at_one": ("    Q = np.zeros((n_states, n_actions))\n    episode_returns = np.zeros(num_episodes)\n"
                            "    for episode in range(num_episodes):\n        s, _ = env.reset()\n"
                            "        while True:\n",
                            "    Q = np.ones((n_states, n_actions))\n    episode_returns = np.zeros(num_episodes)\n"
                            "    for episode in range(num_episodes):\n        s, _ = env.reset()\n"
                            "        while True:\n",
                            None),
        "sarsa_last_reward_as_return": (
            "            sarsa_update(Q, s, a, r, s_next, a_next, terminated, alpha, gamma)\n"
            "            episode_returns[episode] += r\n",
            "            sarsa_update(Q, s, a, r, s_next, a_next, terminated, alpha, gamma)\n"
            "            episode_returns[episode] = r\n", None),
        "q_reset_with_seed": ("        s, _ = env.reset()\n        a = epsilon_greedy(Q[s], epsilon, rng)\n",
                              "        s, _ = env.reset(seed=0)\n        a = epsilon_greedy(Q[s], epsilon, rng)\n",
                              "reset_with_seed"),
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
        # fancy-index assignment keeps one term per repeated state (np.add.at adds them all)
        "repeated_visits_overwritten": ("    np.add.at(g, states, -weights[:, None] * pi[states])\n"
                                        "    np.add.at(g, (states, actions), weights)\n",
                                        "    g[states] -= weights[:, None] * pi[states]\n"
                                        "    g[states, actions] += weights\n", "repeated_visits_overwritten"),
        "softmax_over_states": ("    return e / e.sum(axis=1, keepdims=True)\n",
                                "    return e / e.sum(axis=0, keepdims=True)\n",
                                None),
        "baseline_includes_current": (
            "        b = mean_return if baseline else 0.0\n"
            "        theta += learning_rate * reinforce_gradient(theta, states, actions, rewards, gamma, "
            "reward_to_go, b)\n"
            "        episode_returns[episode] = np.sum(rewards)\n"
            "        discounted_return = np.sum(np.asarray(rewards) * gamma ** np.arange(len(rewards)))\n"
            "        mean_return += (discounted_return - mean_return) / (episode + 1)\n",
            "        episode_returns[episode] = np.sum(rewards)\n"
            "        discounted_return = np.sum(np.asarray(rewards) * gamma ** np.arange(len(rewards)))\n"
            "        mean_return += (discounted_return - mean_return) / (episode + 1)\n"
            "        b = mean_return if baseline else 0.0\n"
            "        theta += learning_rate * reinforce_gradient(theta, states, actions, rewards, gamma, "
            "reward_to_go, b)\n",
            None),
        "discounted_episode_returns": ("        episode_returns[episode] = np.sum(rewards)\n",
                                       "        episode_returns[episode] = np.sum(np.asarray(rewards) * gamma ** "
                                       "np.arange(len(rewards)))\n", None),
        "global_rng": ("a = int(rng.choice(n_actions, p=pi[s]))", "a = int(np.random.choice(n_actions, p=pi[s]))",
                       "global_rng"),
        "reset_with_seed": ("        s, _ = env.reset()\n", "        s, _ = env.reset(seed=0)\n", "reset_with_seed"),
        "reward_to_go_by_default": ("gamma, reward_to_go=False, baseline=0.0):",
                                    "gamma, reward_to_go=True, baseline=0.0):", "reward_to_go_always"),
    },
    "actor_critic": {
        "value_unweighted_mean": ("V = np.sum(policy * Q, axis=1)", "V = np.mean(Q, axis=1)", "value_unweighted_mean"),
        "advantage_sign_flipped": ("return Q - V[:, None]", "return V[:, None] - Q", "advantage_sign_flipped"),
        "terminal_bootstrap": ("next_values = np.where(terminated, 0.0, V[next_states])",
                               "next_values = V[next_states]", "terminal_bootstrap"),
        "td_missing_gamma": ("return rewards + gamma * next_values - V[states]",
                             "return rewards + next_values - V[states]", "missing_gamma"),
        "gae_lambda_only": ("running = deltas[t] + gamma * lam * running", "running = deltas[t] + lam * running",
                            "missing_gamma"),
        "gae_forward": ("    for t in reversed(range(len(deltas))):\n", "    for t in range(len(deltas)):\n",
                        "gae_forward_in_time"),
        "critic_sum": ("V_new[seen] += learning_rate * (sums[seen] / visits[seen] - V[seen])",
                       "V_new[seen] += learning_rate * (sums[seen] - visits[seen] * V[seen])", "critic_sum_not_mean"),
        # fancy-index assignment: of a state's repeated visits only the last one counts
        "critic_last_visit": ("V_new[seen] += learning_rate * (sums[seen] / visits[seen] - V[seen])",
                              "V_new[states] = V[states] + learning_rate * (targets - V[states])",
                              "critic_last_visit_only"),
        "critic_modifies_input": ("    V_new = V.copy()\n", "    V_new = V\n", "modified_input"),
        "batch_sum": ("theta += learning_rate * gradient / episodes_per_iteration",
                      "theta += learning_rate * gradient", "batch_sum_not_mean"),
        "descent": ("theta += learning_rate * gradient / episodes_per_iteration",
                    "theta -= learning_rate * gradient / episodes_per_iteration", "actor_descent"),
        "truncation_as_termination": ("(s, a, r, s_next, terminated)):", "(s, a, r, s_next, terminated or truncated)):",
                                      "no_bootstrap_on_truncation"),
        "critic_td_targets": ("batch_targets.extend(gae(deltas, gamma, 1.0) + V[states])",
                              "batch_targets.extend(deltas + V[states])", "critic_td_targets"),
        "critic_not_fitted": ("        V = fit_critic(V, batch_states, batch_targets, critic_learning_rate)\n",
                              "        fit_critic(V, batch_states, batch_targets, critic_learning_rate)\n",
                              "critic_not_fitted"),
        "lam_ignored": ("advantages = gae(deltas, gamma, lam)", "advantages = gae(deltas, gamma, 1.0)",
                        "gae_lambda_ignored"),
        "greedy_actions": ("a = int(rng.choice(n_actions, p=pi[s]))", "a = int(np.argmax(pi[s]))",
                           "greedy_instead_of_sampling"),
        # the policy computed once, before the loop (acting and scoring with the uniform policy throughout)
        "policy_not_updated": ("    for _ in range(num_iterations):\n        z = np.exp(theta - theta.max(axis=1, "
                               "keepdims=True))\n        pi = z / z.sum(axis=1, keepdims=True)\n",
                               "    z = np.exp(theta - theta.max(axis=1, keepdims=True))\n    pi = z / z.sum(axis=1, "
                               "keepdims=True)\n    for _ in range(num_iterations):\n", "acting_with_initial_policy"),
    },
    "soft": {
        "hard_max_backup": ("    V_new = tau * (m[:, 0] + np.log(np.exp(z - m).sum(axis=1)))",
                            "    V_new = Q.max(axis=1)", "max_instead_of_soft_max"),
        "outer_tau_dropped": ("    V_new = tau * (m[:, 0] + np.log(np.exp(z - m).sum(axis=1)))",
                              "    V_new = m[:, 0] + np.log(np.exp(z - m).sum(axis=1))", "outer_tau_dropped"),
        "backup_prior_ignored": ("z = Q / tau + np.log(prior)  # -inf where the prior rules an action out",
                                 "z = Q / tau + np.log(np.full_like(prior, 1.0 / prior.shape[1]))", "prior_ignored"),
        "terminal_value_used": ("    V_next = np.where(mdp.terminal, 0.0, V)\n    Q = mdp.R",
                                "    V_next = V\n    Q = mdp.R", "terminal_value_used"),
        "policy_tau_inverted": ("        z = Q / tau + np.log(prior)\n    weights",
                                "        z = Q * tau + np.log(prior)\n    weights", "tau_inverted"),
        "policy_overflow": ("weights = np.exp(z - z.max(axis=1, keepdims=True))", "weights = np.exp(z)",
                            "softmax_overflow"),
        "single_sweep": ("        if np.abs(V_new - V).max() < tol:\n            Q = mdp.R",
                         "        if True:\n            Q = mdp.R", "single_sweep"),
        "update_terminal_bootstrap": ("    if terminated:\n        target = r\n",
                                      "    if False:\n        target = r\n", "terminal_bootstrap"),
        "update_hard_max": ("target = r + gamma * tau * (m + np.log(np.exp(z - m).sum()))",
                            "target = r + gamma * np.max(Q[s_next])", "max_instead_of_soft_max"),
        "greedy_acting": ("a = int(rng.choice(n_actions, p=soft_policy(Q[s:s + 1], tau, prior[s:s + 1])[0]))",
                          "a = int(np.argmax(Q[s]))", "greedy_instead_of_sampling"),
        "truncation_as_termination": (
            "soft_q_learning_update(Q, s, a, r, s_next, terminated, alpha, gamma, tau, prior)",
            "soft_q_learning_update(Q, s, a, r, s_next, terminated or truncated, alpha, gamma, tau, prior)",
            "no_bootstrap_on_truncation"),
    },
}


# imitation (issue 24): one block, appended apart from the dict above to keep merges simple.
VARIANTS["imitation"] = {
    "bc_not_normalised": ("    policy = np.full((n_states, n_actions), 1.0 / n_actions)\n    seen = totals[:, 0] > 0\n"
                          "    policy[seen] = counts[seen] / totals[seen]\n    return policy",
                          "    return counts", "counts_not_normalised"),
    "bc_unseen_zero": ("    policy = np.full((n_states, n_actions), 1.0 / n_actions)\n    seen = totals[:, 0] > 0\n",
                       "    policy = np.zeros((n_states, n_actions))\n    seen = totals[:, 0] > 0\n",
                       "unseen_states_not_uniform"),
    "bc_one_hot": ("    policy[seen] = counts[seen] / totals[seen]\n",
                   "    policy[seen] = np.eye(n_actions)[np.argmax(counts[seen], axis=1)]\n", "one_hot_clone"),
    "awp_sign_flipped": ("np.log(policy), -np.inf) + beta * advantages", "np.log(policy), -np.inf) - beta * advantages",
                         "advantage_weight_sign_flipped"),
    "awp_no_shift": ("    logits = logits - logits.max(axis=1, keepdims=True)\n", "", "softmax_overflow"),
    "awp_not_normalised": ("    weights = np.exp(logits)\n    return weights / weights.sum(axis=1, keepdims=True)",
                           "    return policy * np.exp(beta * advantages)", "weights_not_normalised"),
    "marwil_sign_flipped": ("exponent = beta * (to_go - V[states])", "exponent = -beta * (to_go - V[states])",
                            "advantage_weight_sign_flipped"),
    "marwil_global_shift": ("weights = np.exp(exponent - largest[states])",
                            "weights = np.exp(exponent - exponent.max())", "global_max_shift"),
    "marwil_missing_gamma": ("future = rewards[t] + gamma * future", "future = rewards[t] + future", "missing_gamma"),
    "marwil_whole_return": ("        returns.append(to_go)\n",
                            "        returns.append(np.full(len(to_go), to_go[0] if len(to_go) else 0.0))\n",
                            "whole_return_weights"),
    "dagger_no_aggregation": ("        for _episode in range(episodes_per_iteration):\n",
                              "        data_states, data_actions = [], []\n"
                              "        for _episode in range(episodes_per_iteration):\n", "dagger_no_aggregation"),
    "dagger_expert_rollouts_only": ("a = int(expert_action[s]) if learner is None else int(np.argmax(learner[s]))",
                                    "a = int(expert_action[s])", "dagger_expert_rollouts_only"),
    "dagger_learner_labels": ("data_actions.append(int(expert_action[s]))", "data_actions.append(a)",
                              "dagger_learner_labels"),
    "dagger_reset_with_seed": ("            s, _ = env.reset()\n            while True:\n                s = int(s)",
                               "            s, _ = env.reset(seed=0)\n            while True:\n"
                               "                s = int(s)", "reset_with_seed"),
}

# ppo (issue 23): one block, appended apart from the dict above to keep merges simple.
VARIANTS["ppo"] = {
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
