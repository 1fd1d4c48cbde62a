"""The catalog of common mistakes: the names, titles and hints the feedback gives, shared by every module.

A mistake is recognised by *computing the mistaken answer* on the very inputs
of a failing case and comparing it with the student's output: each grading
test file computes its known mistakes' answers in its oracle region
(``mistaken_<what>(...) -> {catalog name: answer}``, see
docs/ADDING_AN_EXERCISE.md) and passes them to ``autograder.feedback``.  The
feedback names a mistake (and gives its hint) only when it explains the
failure: the output matches that mistake's answer on every failing case of
the test where its answer is known and differs from the right one
(``feedback.explained_by``); a case on which two mistakes coincide does not
decide between them.  Statistical tests compare the student's estimate with
the *expectation* of the mistaken estimator instead.

This module is public (it ships in every copy of the course: the names and
hints are what students read) and imports nothing of the grader.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Mistake:
    title: str
    hint: str


CATALOG: dict[str, Mistake] = {
    # -- values and backups
    "missing_gamma": Mistake("a missing gamma", "the future value is discounted: multiply it by gamma."),
    "max_instead_of_expectation": Mistake(
        "max instead of expectation in evaluation",
        "evaluating a policy averages over its actions, sum_a pi(a|s) [...]; max_a belongs to value iteration."),
    "expectation_instead_of_max": Mistake(
        "expectation instead of max", "value iteration backs up max_a Q(s,a), not the average under a policy."),
    "in_place_sweep": Mistake(
        "an in-place (Gauss-Seidel) sweep where a synchronous one is asked",
        "compute every V_new(s) from the OLD V: write into a new array, do not update V while sweeping."),
    "modified_input": Mistake("the input array was modified", "return a new array and leave the argument unchanged."),
    "policy_ignored": Mistake("the policy is ignored (uniform actions)",
                              "weight each action by pi(a|s) = policy[s, a]."),
    "single_sweep": Mistake("only one sweep", "repeat the backup until the largest change is below tol."),
    "q_uses_current_state": Mistake(
        "V(s) used instead of the expectation over s'",
        "Q(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V(s'): contract P with V over the next state."),
    "terminal_states_in_solve": Mistake(
        "the terminal states kept in the linear system",
        "solve (I - gamma P_pi) V = r_pi on the non-terminal states only and set V = 0 on the terminal ones: "
        "a terminal state's row of I - gamma P_pi is 1 - gamma, which is 0 when gamma = 1 (a singular system)."),
    "transposed_transition_matrix": Mistake(
        "P_pi transposed",
        "P_pi[s, s'] = sum_a pi(a|s) p(s'|s,a) has the current state s in its rows: "
        "np.einsum(\"sa,sat->st\", policy, P), and the system is (I - gamma P_pi) V = r_pi."),
    "evaluation_only": Mistake(
        "the policy was never improved",
        "after evaluating, make the policy greedy in q_from_v(mdp, V) and repeat until it is stable."),
    # -- greedy choices
    "ties_to_highest": Mistake(
        "ties broken to the highest index", "np.argmax picks the lowest index among equal values."),
    "argmin": Mistake("argmin instead of argmax", "the greedy action maximises Q(s, a)."),
    "uniform_over_ties": Mistake("ties spread uniformly", "greedy_policy is one-hot: put all the mass on one action."),
    # -- returns
    "gamma_power_from_episode_start": Mistake(
        "gamma^t factor added", "G_t = sum_k gamma^k r_{t+k}: the discount restarts at 1 at time t."),
    "forward_returns": Mistake(
        "returns summed from the episode start", "G_t sums the rewards from t to the end (reward-to-go), not up to t."),
    "return_excludes_current_reward": Mistake(
        "the reward of step t left out of G_t", "G_t = r_t + gamma G_{t+1} includes r_t."),
    "last_reward_dropped": Mistake(
        "the last reward of the episode left out",
        "the backward pass covers every step t = T-1, ..., 0 (range(T), not range(T - 1)): G_{T-1} = r_{T-1}."),
    # -- Monte Carlo
    "every_visit_instead_of_first": Mistake(
        "every-visit where first-visit is asked",
        "with first_visit=True, only the first time t a state appears in an episode counts."),
    "first_visit_instead_of_every": Mistake(
        "first-visit where every-visit is asked", "with first_visit=False, every time t counts."),
    "alpha_ignored": Mistake("alpha ignored", "move by alpha times the error: V += alpha (target - V)."),
    "reset_with_seed": Mistake(
        "resetting the env with the same seed every episode",
        "the caller seeds the env once; each episode starts with a plain env.reset() (no seed), "
        "otherwise every episode is the same."),
    # -- TD and control
    "terminal_bootstrap": Mistake(
        "bootstrapping from a terminal state", "when terminated is True the target is r alone: V(terminal) = 0."),
    "no_bootstrap_on_truncation": Mistake(
        "no bootstrap on truncation",
        "a time limit (truncated) is not a terminal state: the target still uses gamma V(s')."),
    "episode_not_ended_at_truncation": Mistake(
        "the episode not ended at the time limit",
        "an episode ends when the env says terminated OR truncated; after truncated=True start the next "
        "episode with env.reset() instead of stepping on."),
    "delta_after_update": Mistake(
        "the TD error returned after the update",
        "compute delta = target - V(s) before changing V(s) and return that."),
    "not_in_place": Mistake("the table was not updated in place", "write the new value into the array you were given."),
    "sarsa_with_max": Mistake(
        "SARSA with a max",
        "SARSA's target uses Q(s', a') for the action a' actually taken next, not max_a' Q(s', a')."),
    "q_learning_with_next_action": Mistake(
        "Q-learning with SARSA's target", "Q-learning's target is r + gamma max_a' Q(s', a')."),
    # -- exploration
    "no_random_tie_break": Mistake(
        "epsilon-greedy without random tie-breaking",
        "among equal greedy values pick one uniformly at random (np.argmax always picks the first)."),
    "greedy_excluded_from_exploration": Mistake(
        "exploration never picks the greedy action",
        "with probability epsilon the action is uniform over ALL actions, the greedy one included."),
    "never_explores": Mistake("never explores", "with probability epsilon pick a uniformly random action."),
    "epsilon_inverted": Mistake(
        "epsilon used the wrong way round", "explore with probability epsilon, exploit with 1 - epsilon."),
    "softmax_overflow": Mistake(
        "softmax overflow", "subtract the maximum (of beta*q, of each row of theta) before exp: exp(1000) is inf."),
    "beta_ignored": Mistake("beta ignored", "the probabilities are softmax(beta * q)."),
    "greedy_instead_of_sampling": Mistake("the most likely action instead of a sample",
                                          "draw the action with rng.choice(A, p=probabilities)."),
    "softmax_wrong_axis": Mistake("softmax over the wrong axis", "normalise each row: sum over actions (axis=1)."),
    # -- policy gradient
    "missing_minus_pi": Mistake(
        "a missing -pi term in grad log pi",
        "d log pi(a|s) / d theta[s, b] = 1[b = a] - pi(b|s): subtract pi(.|s) in row s."),
    "grad_pi_instead_of_log_pi": Mistake(
        "grad pi instead of grad log pi", "the score is grad log pi = grad pi / pi = onehot(a) - pi(.|s)."),
    "score_sign_flipped": Mistake(
        "the sign of the score flipped", "row s is onehot(a) - pi(.|s), not pi(.|s) - onehot(a)."),
    "score_all_rows": Mistake("pi subtracted in every row", "only row s depends on theta[s, .]; the other rows are 0."),
    "reward_to_go_ignored": Mistake(
        "reward-to-go ignored", "with reward_to_go=True, Psi_t = R_>=t (rewards from t on), not the whole return."),
    "reward_to_go_always": Mistake(
        "reward-to-go used where the whole return is asked", "with reward_to_go=False, Psi_t = R(xi) for every t."),
    "baseline_added": Mistake("a baseline added instead of subtracted", "the weight is Psi_t - b."),
    "baseline_ignored": Mistake("the baseline ignored", "subtract b from every Psi_t."),
    "gamma_t_factor": Mistake(
        "gamma^t factor added",
        "this exercise asks for the form with no gamma^t in front: g = sum_t (Psi_t - b) grad log pi(a_t|s_t). "
        "(With reward-to-go, gamma^t (R_>=t - b) is the unbiased form for gamma < 1, a valid choice elsewhere, "
        "but not the one asked here.)"),
    "policy_not_updated": Mistake(
        "acting with a policy that is not updated",
        "draw each episode's actions from softmax_policy(theta) with the theta of the start of THAT episode "
        "(recompute pi after every update), not the initial (uniform) policy."),
    "policy_one_update_late": Mistake(
        "acting with the policy of one update earlier",
        "update theta after the episode, then compute pi = softmax_policy(theta) for the next one: each episode "
        "is drawn from the theta of its start."),
    "descent_instead_of_ascent": Mistake(
        "descent instead of ascent", "REINFORCE maximises J: theta += learning_rate * g."),
    "global_rng": Mistake(
        "the global random generator used",
        "draw every random number from the rng argument (rng.random(), rng.choice(...)), "
        "never np.random.* or random.*."),
}


def describe(names: list[str]) -> list[str]:
    """Feedback lines naming each mistake and its hint."""
    lines = []
    for name in names:
        m = CATALOG[name]
        lines.append(f"  this looks like a known mistake: {m.title} [{name}]")
        lines.append(f"  hint: {m.hint}")
    return lines
