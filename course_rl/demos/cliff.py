"""``course-rl demo cliff``: Q-learning vs SARSA on cliff walking (Sutton & Barto, Example 6.6).

Both learn with epsilon-greedy behaviour (epsilon 0.1) and step size alpha (0.5),
the model's discount (1 on the cliff), from Q = 0 (the loaded implementation's
``q_learning`` and ``sarsa``).  Shown: the online returns (what the epsilon-greedy
agent actually earned per episode, averaged over runs), and the greedy path of
each learned Q drawn on the grid (greedy actions from the implementation's
``dp.greedy_policy``).  Q-learning learns the optimal path along the cliff but,
exploring, falls off now and then; SARSA learns a safer path further away and
earns more online.

``--env ID`` runs the same comparison on another episodic catalog model (e.g.
``FrozenLake4x4-v0``, ``Gridworld4x4-v0``); the story above is the cliff's.  A
model without terminal states (``Gridworld5x5-v0``) is refused: its episodes end
only at the time limit, and a "path to the goal" has no goal.  ``--step`` learns
in five batches of episodes (run 1; each batch a fresh call with more episodes,
which replays the earlier ones with the same seeds) and pauses after each,
showing the greedy paths so far.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (agent_rng, block_edges, block_table, episodic_mdp, fail, make_env,
                                    normalise_env_name, print_header)

OPTIONS = ("impl", "env", "episodes", "alpha", "runs", "seed", "step", "plot")
DEFAULTS = {"env": "CliffWalking-v0", "episodes": 500, "alpha": 0.5, "runs": 5, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 1000}
EPSILON = 0.1
EXAMPLE = "CliffWalking-v0"
LABELS = {"q_learning": "Q-learning", "sarsa": "SARSA"}


def problem(args, error):
    return episodic_mdp(args, error, "cliff", "its episodes end only at the time limit and a greedy path has no goal")


def validate(args, error) -> None:
    problem(args, error)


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
    arrows = mdp.action_arrows or tuple("0123456789")
    marks = {s: arrows[int(np.argmax(greedy[s]))] for s in path[:-1]}
    reached = mdp.terminal[path[-1]]
    return textviz.layout_grid(mdp, title, marks) + [f"{len(path) - 1} steps" + ("" if reached else " (no goal)")]


def _learn(q_learning, dp, method: str, mdp, args, run: int, episodes: int):
    """(greedy policy of the learned Q, online returns) of one run of ``method``."""
    env = make_env(mdp, args.env, args.seed + run)
    Q, episode_returns = getattr(q_learning, method)(env, mdp.gamma, args.alpha, EPSILON, episodes,
                                                     agent_rng(args.seed + run))
    return np.asarray(dp.greedy_policy(np.asarray(Q, dtype=float))), np.asarray(episode_returns, dtype=float)


def run(args, implementation, session) -> int:
    mdp = problem(args, fail)
    name = normalise_env_name(args.env)
    q_learning = implementation.module("q_learning")
    dp = implementation.module("dp")
    title = ("Q-learning vs SARSA on cliff walking (Sutton & Barto, Example 6.6)" if name == EXAMPLE
             else f"Q-learning vs SARSA on {name}")
    print_header(session, title, implementation,
                 f"epsilon {EPSILON}, alpha {args.alpha:g}, gamma {mdp.gamma:g}, "
                 f"{args.episodes} episodes x {args.runs} runs")
    edges = block_edges(args.episodes)
    if session.step:
        _step_through(session, q_learning, dp, mdp, args, edges)

    returns, greedy = {}, {}
    for method in LABELS:
        runs = []
        for r in range(args.runs):
            session.progress(f"cliff: {method} run {r + 1}/{args.runs}", phase=method)
            policy, episode_returns = _learn(q_learning, dp, method, mdp, args, r, args.episodes)
            runs.append(episode_returns)
            if r == 0:
                greedy[method] = policy
        returns[method] = np.array(runs)
    session.end_progress()
    session.print("Mean return per episode (averaged over runs):",
                  block_table("online return", {LABELS[n]: returns[n] for n in returns}, edges), "")
    session.print(f"Greedy paths of the learned Q (run 1): {_legend(mdp)}",
                  textviz.side_by_side([path_picture(mdp, greedy[n], LABELS[n]) for n in LABELS]))
    if args.plot:
        from course_rl.demos import figures
        start = int(np.argmax(mdp.initial))
        paths = {LABELS[n]: (greedy[n], greedy_path(mdp, greedy[n], start)) for n in LABELS}
        figures.cliff_figure(args.plot, mdp, {LABELS[n]: returns[n] for n in returns}, paths,
                             window=max(1, args.episodes // 50), ylim=(-150, 0) if name == EXAMPLE else None)
        session.print("", f"Wrote {args.plot}")
    return 0


def _step_through(session, q_learning, dp, mdp, args, edges) -> None:
    """Run 1 in batches: after episode b of each batch, the batch's mean return and the greedy paths."""
    for a, b in zip(edges[:-1], edges[1:]):
        pictures = []
        for method in LABELS:
            session.progress(f"cliff: {method}, {b} episodes", phase=("step", b))
            policy, episode_returns = _learn(q_learning, dp, method, mdp, args, 0, b)
            pictures.append(path_picture(mdp, policy, f"{LABELS[method]}: {episode_returns[a:b].mean():.1f}"))
        session.print(f"Run 1 after {b} episodes (by the name: mean return of episodes {a + 1}-{b})",
                      textviz.side_by_side(pictures), "")
        session.pause("next batch of episodes")
    session.print("Now all runs:", "")


def _legend(mdp) -> str:
    labels = set(dict(mdp.grid.labels or {}).values()) if mdp.grid is not None else set()
    known = (("S", "S start"), ("G", "G goal"), ("C", "C cliff"), ("H", "H hole"))
    return ", ".join(text for letter, text in known if letter in labels)
