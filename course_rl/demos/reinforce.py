"""``course-rl demo reinforce``: REINFORCE with and without reward-to-go and a baseline.

The loaded implementation's ``reinforce(env, gamma, learning_rate, num_episodes, rng,
reward_to_go, baseline)`` on a small episodic MDP (default: the lecture's commute,
``LectureCommute-v0``: route 1 or 3 to work, route 2 or 4 home, reward = -minutes,
gamma 1), in the four combinations.  Shown: the learning curve (online return per
episode, averaged over runs) and the final policy pi_theta = ``softmax_policy(theta)``
of the first run.

The lecture's REINFORCE weighs every step with the whole return R(xi).  Reward-to-go
(R_>=t) is the weight of the lecture's advantage actor-critic slide, R_>=t - V_phi(s_t),
and the PPO tutorial's Trick 2; the running-mean baseline is the tutorial's Trick 1
(b = E[R], estimated from the earlier episodes), beyond the lecture.  The baseline
leaves the expected gradient unchanged for every gamma.  Reward-to-go without a
gamma^t factor in front (as here, and on the lecture's slide, whose gamma is below 1)
leaves it unchanged only for gamma = 1 (the default model); on a model with gamma < 1
(``--env FrozenLake4x4-v0``, gamma 0.99; ``--env PolicyEvaluation-v0``, gamma 0.9) its
expectation is another direction: for this tabular softmax, each state's row of the
exact gradient scaled by a positive factor, still an ascent direction.  Both usually
lower the variance (reward-to-go not always), which can show as faster, steadier
learning.  "Return" on screen is the undiscounted sum of an episode's rewards (the
exercise's ``episode_returns``), the same as R(xi) at gamma 1.

``--env ID``: any episodic catalog model (terminal states), with its own discount;
a model without terminal states (``Gridworld5x5-v0``) is refused, since its
episodes, and so the returns REINFORCE weighs, end only at the time limit.
``--step`` pauses after each variant (one batch of ``--runs`` runs).
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, block_edges, block_table, episodic_mdp, fail, make_env,
                                    print_header)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "reinforce",
    "summary": "REINFORCE, with/without reward-to-go, baseline",
    "order": 50,
    "needs": ("reinforce",),
    "small": ["--episodes", "20", "--runs", "1"],
    "first": "reinforce",
}


OPTIONS = ("impl", "env", "episodes", "alpha", "runs", "seed", "step", "plot")
DEFAULTS = {"env": "LectureCommute-v0", "episodes": 1000, "alpha": 0.002, "runs": 5, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 1000}
VARIANTS = ((False, False), (True, False), (False, True), (True, True))


def _label(reward_to_go: bool, baseline: bool) -> str:
    return f"{'reward-to-go' if reward_to_go else 'whole return'}, {'baseline' if baseline else 'no baseline'}"


def problem(args, error):
    return episodic_mdp(args, error, "reinforce", "an episode (and with it REINFORCE's return) ends only at "
                        "the time limit")


def validate(args, error) -> None:
    problem(args, error)


def run(args, implementation, session) -> int:
    mdp = problem(args, fail)
    reinforce = implementation.module("reinforce")
    print_header(session, f"REINFORCE on {args.env}", implementation,
                 f"learning rate {args.alpha:g} (--alpha), gamma {mdp.gamma:g}, "
                 f"{args.episodes} episodes x {args.runs} runs")
    edges = block_edges(args.episodes)
    if session.step:
        session.print("Mean return per episode (averaged over runs):")
    curves, thetas = {}, {}
    for index, (reward_to_go, baseline) in enumerate(VARIANTS):
        label = _label(reward_to_go, baseline)
        runs = []
        with session.part(f"REINFORCE ({label})") as part:
            for r in range(args.runs):
                session.progress(f"reinforce: {label}, run {r + 1}/{args.runs}", phase=index)
                env = make_env(mdp, args.env, args.seed + r)
                theta, returns = reinforce.reinforce(env, mdp.gamma, args.alpha, args.episodes,
                                                     agent_rng(args.seed + r), reward_to_go=reward_to_go,
                                                     baseline=baseline)
                runs.append(np.asarray(returns, dtype=float))
                if r == 0:
                    thetas[label] = np.asarray(theta, dtype=float)
        if not part.ok:  # every variant calls the same function: the first one's line says it all
            break
        curves[label] = np.array(runs)
        if session.step:  # one batch: this variant's runs
            # Padded to the longest label, so that the rows printed one by one line up.
            padded = label.ljust(max(len(_label(*v)) for v in VARIANTS))
            session.print(block_table("variant", {padded: curves[label]}, edges)[0 if index == 0 else 2:])
            session.pause("next variant")
    session.end_progress()
    if not curves:
        return 0
    if not session.step:
        session.print("Mean return per episode (averaged over runs):", block_table("variant", curves, edges))
    if mdp.gamma < 1:  # the one case where the variants do not share their expected gradient
        session.print(f"(gamma {mdp.gamma:g} < 1: reward-to-go without gamma^t is a biased estimate of grad J;",
                      " the whole return is unbiased, with or without the baseline)")
    session.print("")
    label = list(curves)[-1]
    policy = None
    with session.part("The final policy", "(pi_theta = your softmax_policy(theta))"):
        policy = np.asarray(reinforce.softmax_policy(thetas[label]), dtype=float)
        if policy.shape != (mdp.n_states, mdp.n_actions):
            raise DemoError(f"softmax_policy returned shape {policy.shape}; expected ({mdp.n_states}, {mdp.n_actions})")
        live = np.flatnonzero(~np.asarray(mdp.terminal))
        if mdp.grid is not None:  # a grid world: the most likely action(s) per cell
            session.print(f"Final policy pi_theta, run 1, {label}: most likely action(s)",
                          textviz.policy_grid(mdp, policy))
        else:
            session.print(f"Final policy pi_theta(a|s), run 1, {label}:",
                          textviz.table(["state"] + list(mdp.action_names),
                                        [[mdp.state_names[s]] + [f"{p:.2f}" for p in policy[s]] for s in live]))
    if args.plot:
        _figure(args.plot, mdp, curves, policy, label,
                                 window=max(1, args.episodes // 30), runs=args.runs)
        session.print("", f"Wrote {args.plot}")
    return 0


def _figure(path, mdp, curves, policy, policy_label: str, window: int, runs: int) -> None:
    """Learning curves of the four variants; on a grid world also the final policy of one of them.

    (A model without a grid, like the commutes, has state names too long for a
    strip of cells: the text output prints its policy as a table instead.)
    """
    from course_rl import plotting
    from course_rl.demos.figures import write
    from course_rl.plotting import CurvePanel, PolicyPanel

    curve = CurvePanel(curves, smooth=window, band="sem", ylabel=f"return (mean of last {window} episodes)",
                       title=f"Online returns, {runs} runs (band: ± 1 s.e.)", legend="outside")
    grids = ([PolicyPanel(f"final pi_theta, run 1, {policy_label}", policy)]
             if mdp.grid is not None and policy is not None else [])
    write(path, lambda p: plotting.multi_panel(mdp, grids, [curve], title=f"REINFORCE on {mdp.name}", path=p))
