"""``course-rl demo cliff``: Q-learning vs SARSA on cliff walking (Sutton & Barto, Example 6.6).

Both learn with epsilon-greedy behaviour (epsilon 0.1) and step size alpha (0.5),
gamma 1, from Q = 0 (the loaded implementation's ``q_learning`` and ``sarsa``).
Shown: the online returns (what the epsilon-greedy agent actually earned per
episode, averaged over runs), and the greedy path of each learned Q drawn on the
grid (greedy actions from the implementation's ``dp.greedy_policy``).  Q-learning
learns the optimal path along the cliff but, exploring, falls off now and then;
SARSA learns a safer path further away and earns more online.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import agent_rng, make_env, make_mdp

OPTIONS = ("impl", "episodes", "alpha", "runs", "seed", "plot")
DEFAULTS = {"episodes": 500, "alpha": 0.5, "runs": 5, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 1000}
EPSILON = 0.1


def greedy_path(mdp, greedy, start: int) -> list[int]:
    """States visited following the greedy action's most likely outcome, until a terminal state or a loop."""
    path, s = [start], start
    for _ in range(mdp.n_states):
        if mdp.terminal[s]:
            break
        s = int(np.argmax(mdp.P[s, int(np.argmax(greedy[s]))]))
        if s in path:
            path.append(s)
            break
        path.append(s)
    return path


def path_picture(mdp, greedy, title: str) -> list[str]:
    start = int(np.argmax(mdp.initial))
    path = greedy_path(mdp, greedy, start)
    arrows = mdp.action_arrows or tuple("0123")
    marks = {s: arrows[int(np.argmax(greedy[s]))] for s in path[:-1]}
    reached = mdp.terminal[path[-1]]
    return textviz.layout_grid(mdp, title, marks) + [f"{len(path) - 1} steps" + ("" if reached else " (no goal)")]


def run(args, implementation, session) -> int:
    mdp = make_mdp("CliffWalking-v0")
    q_learning = implementation.module("q_learning")
    dp = implementation.module("dp")
    session.print(textviz.rule("Q-learning vs SARSA on cliff walking (Sutton & Barto, Example 6.6)"),
                  f"Implementation: {implementation.describe()}",
                  f"epsilon {EPSILON}, alpha {args.alpha:g}, gamma 1, {args.episodes} episodes x {args.runs} runs", "")
    returns, greedy = {}, {}
    for name in ("q_learning", "sarsa"):
        runs = []
        for r in range(args.runs):
            session.progress(f"cliff: {name} run {r + 1}/{args.runs}", phase=name)
            env = make_env(mdp, "CliffWalking-v0", args.seed + r)
            Q, episode_returns = getattr(q_learning, name)(env, 1.0, args.alpha, EPSILON, args.episodes, agent_rng(args.seed + r))
            runs.append(np.asarray(episode_returns, dtype=float))
            if r == 0:
                greedy[name] = np.asarray(dp.greedy_policy(np.asarray(Q, dtype=float)))
        returns[name] = np.array(runs)
    session.end_progress()
    labels = {"q_learning": "Q-learning", "sarsa": "SARSA"}
    blocks = max(1, args.episodes // 5)
    edges = list(range(0, args.episodes, blocks))[:5] + [args.episodes]
    headers = ["online return"] + [f"ep {a + 1}-{b}" for a, b in zip(edges[:-1], edges[1:])]
    rows = [[labels[n]] + [f"{returns[n][:, a:b].mean():.1f}" for a, b in zip(edges[:-1], edges[1:])] for n in returns]
    session.print("Mean return per episode (averaged over runs):", textviz.table(headers, rows), "")
    session.print("Greedy paths of the learned Q (run 1): S start, G goal, C cliff",
                  textviz.side_by_side([path_picture(mdp, greedy[n], labels[n]) for n in ("q_learning", "sarsa")]))
    if args.plot:
        from course_rl.demos import figures
        start = int(np.argmax(mdp.initial))
        paths = {labels[n]: (greedy[n], greedy_path(mdp, greedy[n], start)) for n in ("q_learning", "sarsa")}
        figures.cliff_figure(args.plot, mdp, {labels[n]: returns[n] for n in returns}, paths,
                             window=max(1, args.episodes // 50), ylim=(-150, 0))
        session.print("", f"Wrote {args.plot}")
    return 0
