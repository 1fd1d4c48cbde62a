"""``course-rl demo mc-vs-td``: RMS error against episodes on the random walk (Sutton & Barto, Example 6.2).

The 5-state random walk under the uniform policy (true values 1/6..5/6; here the
"exact" column is the loaded implementation's ``policy_evaluation`` with tol 1e-10).
For each step size, the implementation's ``td0_policy_evaluation`` and constant-alpha
every-visit ``mc_policy_evaluation`` are run; the RMS error over A..E after n
episodes is averaged over ``--runs`` independent runs (run r: env seed ``seed + r``).
A run of n episodes replays the first n episodes of a longer run with the same
seeds, so the checkpoints are one learning curve per run.

Unlike the book (which starts from V = 0.5), the exercises start from V = 0, so the
curves start at RMS 0.55 rather than 0.24; the ordering of the methods is the same.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import agent_rng, format_error, make_env, make_mdp, rms_and_max

OPTIONS = ("impl", "episodes", "runs", "seed", "plot")
DEFAULTS = {"episodes": 100, "runs": 10, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 10_000}
SETTINGS = (("TD", 0.15), ("TD", 0.1), ("TD", 0.05), ("MC", 0.01), ("MC", 0.02), ("MC", 0.03), ("MC", 0.04))


def _checkpoints(total: int) -> list[int]:
    fractions = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
    return sorted({max(0, int(round(f * total))) for f in fractions} | {total})


def run(args, implementation, session) -> int:
    from course_rl.policies import uniform_random

    mdp = make_mdp("RandomWalk-v0")
    policy = uniform_random(mdp.n_states, mdp.n_actions)
    dp, mc, td = (implementation.module(m) for m in ("dp", "mc", "td"))
    exact = np.asarray(dp.policy_evaluation(mdp, policy, tol=1e-10), dtype=float)
    live = ~np.asarray(mdp.terminal)
    session.print(textviz.rule("MC vs TD(0) on the random walk (Sutton & Barto, Example 6.2)"),
                  f"Implementation: {implementation.describe()}",
                  f"{args.runs} runs of {args.episodes} episodes, seeds {args.seed}..{args.seed + args.runs - 1}",
                  "exact V (DP, tol 1e-10): " + "  ".join(f"{mdp.state_names[s]} {exact[s]:.3f}" for s in np.flatnonzero(live)),
                  "")
    points = _checkpoints(args.episodes)
    curves = {}
    for index, (method, alpha) in enumerate(SETTINGS):
        errors = np.zeros((args.runs, len(points)))
        for r in range(args.runs):
            session.progress(f"mc-vs-td: {method} alpha {alpha} ({index + 1}/{len(SETTINGS)}), run {r + 1}/{args.runs}", phase=index)
            for j, n in enumerate(points):
                if n == 0:
                    errors[r, j] = rms_and_max(np.zeros(mdp.n_states), exact, live)[0]
                    continue
                env = make_env(mdp, "RandomWalk-v0", args.seed + r)
                rng = agent_rng(args.seed + r)
                if method == "TD":
                    V = td.td0_policy_evaluation(env, policy, 1.0, alpha, n, rng)
                else:
                    V = mc.mc_policy_evaluation(env, policy, 1.0, n, rng, first_visit=False, alpha=alpha)
                errors[r, j] = rms_and_max(np.asarray(V, dtype=float), exact, live)[0]
        curves[(method, alpha)] = errors
    session.end_progress()
    headers = ["method"] + [f"{n} ep" for n in points if n]
    rows = [[f"{m} alpha {a:g}"] + [f"{e:.3f}" for e in curves[(m, a)].mean(axis=0)[1:]] for m, a in SETTINGS]
    session.print("Empirical RMS error over A..E, averaged over runs:", textviz.table(headers, rows), "")
    best = min(SETTINGS, key=lambda s: curves[s].mean(axis=0)[-1])
    session.print(f"Lowest error after {args.episodes} episodes: {best[0]} alpha {best[1]:g} "
                  f"({format_error(float(curves[best].mean(axis=0)[-1]))}).")
    if args.plot:
        from course_rl.demos import figures
        figures.mc_vs_td_figure(args.plot, "RandomWalk-v0", points,
                                {f"{m} alpha {a:g}": curves[(m, a)] for m, a in SETTINGS}, args.runs)
        session.print(f"Wrote {args.plot}")
    return 0
