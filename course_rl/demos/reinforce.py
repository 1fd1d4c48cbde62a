"""``course-rl demo reinforce``: REINFORCE with and without reward-to-go and a baseline.

The loaded implementation's ``reinforce(env, gamma, learning_rate, num_episodes, rng,
reward_to_go, baseline)`` on a small episodic MDP (default: the lecture's commute,
reward = -minutes), in the four combinations.  Shown: the learning curve (online
return per episode, averaged over runs) and the final policy pi_theta =
``softmax_policy(theta)`` of the first run.  Reward-to-go and the baseline leave
the expected gradient alone and lower its variance, which shows as faster,
steadier learning.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import agent_rng, make_env, make_mdp

OPTIONS = ("impl", "env", "episodes", "alpha", "runs", "seed", "plot")
DEFAULTS = {"env": "Commute-v0", "episodes": 1000, "alpha": 0.002, "runs": 5, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 1000}
VARIANTS = ((False, False), (True, False), (False, True), (True, True))


def run(args, implementation, session) -> int:
    mdp = make_mdp(args.env)
    reinforce = implementation.module("reinforce")
    session.print(textviz.rule(f"REINFORCE on {args.env}"),
                  f"Implementation: {implementation.describe()}",
                  f"learning rate {args.alpha:g} (--alpha), gamma {mdp.gamma:g}, "
                  f"{args.episodes} episodes x {args.runs} runs", "")
    curves, policies = {}, {}
    for index, (reward_to_go, baseline) in enumerate(VARIANTS):
        label = f"{'reward-to-go' if reward_to_go else 'whole return'}, {'baseline' if baseline else 'no baseline'}"
        runs = []
        for r in range(args.runs):
            session.progress(f"reinforce: {label}, run {r + 1}/{args.runs}", phase=index)
            env = make_env(mdp, args.env, args.seed + r)
            theta, returns = reinforce.reinforce(env, mdp.gamma, args.alpha, args.episodes, agent_rng(args.seed + r),
                                                 reward_to_go=reward_to_go, baseline=baseline)
            runs.append(np.asarray(returns, dtype=float))
            if r == 0:
                policies[label] = np.asarray(reinforce.softmax_policy(np.asarray(theta, dtype=float)))
        curves[label] = np.array(runs)
    session.end_progress()
    block = max(1, args.episodes // 5)
    edges = list(range(0, args.episodes, block))[:5] + [args.episodes]
    headers = ["variant"] + [f"ep {a + 1}-{b}" for a, b in zip(edges[:-1], edges[1:])]
    rows = [[label] + [f"{c[:, a:b].mean():.1f}" for a, b in zip(edges[:-1], edges[1:])] for label, c in curves.items()]
    session.print("Mean return per episode (averaged over runs):", textviz.table(headers, rows), "")
    label = list(policies)[-1]
    live = np.flatnonzero(~np.asarray(mdp.terminal))
    session.print(f"Final policy pi_theta(a|s), run 1, {label}:",
                  textviz.table(["state"] + list(mdp.action_names),
                                [[mdp.state_names[s]] + [f"{p:.2f}" for p in policies[label][s]] for s in live]))
    if args.plot:
        from course_rl.demos import figures
        figures.reinforce_figure(args.plot, mdp, curves, policies[label], label,
                                 window=max(1, args.episodes // 30), runs=args.runs)
        session.print("", f"Wrote {args.plot}")
    return 0
