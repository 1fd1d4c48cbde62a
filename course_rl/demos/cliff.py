"""``course-rl demo cliff``: Q-learning vs SARSA on cliff walking (Sutton & Barto, Example 6.6).

Both learn with epsilon-greedy behaviour (epsilon 0.1) and step size alpha (0.5),
the model's discount (1 on the cliff), from Q = 0 (the loaded implementation's
``q_learning`` and ``sarsa``).  Shown: the online returns (what the epsilon-greedy
agent actually earned per episode, averaged over runs), and the greedy path of
each learned Q drawn on the grid.  Q-learning learns the optimal path along the cliff but,
exploring, falls off now and then; SARSA learns a safer path further away and
earns more online.

``--env ID`` runs the same comparison on another episodic catalog model (e.g.
``FrozenLake4x4-v0``, ``Gridworld4x4-v0``); the story above is the cliff's.  A
model without terminal states (``Gridworld5x5-v0``) is refused: its episodes end
only at the time limit, and a "path to the goal" has no goal.  ``--step`` learns
in five batches of episodes (run 1; each batch a fresh call with more episodes,
which replays the earlier ones with the same seeds) and pauses after each,
showing the greedy paths so far.

The greedy action in a state is the one the implementation's own
``epsilon_greedy(Q[s], 0, rng)`` picks (epsilon 0: an argmax of Q[s], ties
broken at random by a display generator seeded with ``--seed``): the demo
needs only the module it shows (``q_learning``), not ``dp.greedy_policy``
from another exercise, and computes no greedy policy itself.  Each part
(Q-learning, SARSA, the greedy paths) that is not written yet is left out in
one line; the rest is shown.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, block_edges, block_table, episodic_mdp, fail, make_env,
                                    normalise_env_name, plural, print_header)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "cliff",
    "summary": "Q-learning vs SARSA, cliff walking (S&B Ex. 6.6)",
    "order": 40,
    "needs": ("q_learning",),
    "small": ["--episodes", "60", "--runs", "1"],
    "first": "q_learning",
}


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


def greedy_path(mdp, choose, start: int) -> tuple[list[int], dict[int, int]]:
    """(states, {state: action}) following ``choose(s)`` and the action's most likely outcome.

    Stops at a terminal state or when a state repeats (a loop: no goal).
    """
    path, actions, s = [start], {}, start
    for _ in range(mdp.n_states):
        if mdp.terminal[s]:
            break
        actions[s] = int(choose(s))
        s = int(np.argmax(mdp.P[s, actions[s]]))
        path.append(s)
        if s in path[:-1]:
            break
    return path, actions


def _greedy_chooser(q_learning, Q, seed: int):
    """s -> the action of the implementation's epsilon_greedy(Q[s], 0, rng): an argmax of the learned Q[s]."""
    rng = np.random.default_rng([seed, 2])  # display only: its own stream, fixed by --seed

    def choose(s: int) -> int:
        action = q_learning.epsilon_greedy(Q[s], 0.0, rng)
        try:
            return int(action)
        except (TypeError, ValueError):
            raise DemoError(f"epsilon_greedy returned {action!r}; expected an action index") from None

    return choose


def path_picture(mdp, path, actions, title: str) -> list[str]:
    arrows = mdp.action_arrows or tuple("0123456789")
    marks = {s: arrows[a] for s, a in actions.items()}
    reached = mdp.terminal[path[-1]]
    return textviz.layout_grid(mdp, title, marks) + [plural(len(path) - 1, "step") + ("" if reached else " (no goal)")]


def _learn(q_learning, method: str, mdp, args, run: int, episodes: int):
    """(learned Q, online returns) of one run of ``method``."""
    env = make_env(mdp, args.env, args.seed + run)
    Q, episode_returns = getattr(q_learning, method)(env, mdp.gamma, args.alpha, EPSILON, episodes,
                                                     agent_rng(args.seed + run))
    Q = np.asarray(Q, dtype=float)
    if Q.shape != (mdp.n_states, mdp.n_actions):
        raise DemoError(f"{method} returned Q of shape {Q.shape}; expected ({mdp.n_states}, {mdp.n_actions})")
    return Q, np.asarray(episode_returns, dtype=float)


def _paths(session, q_learning, mdp, learned: dict, seed: int) -> dict:
    """{method: (path, actions)} of each learned Q; empty (said in one line) if epsilon_greedy is not written."""
    start = int(np.argmax(mdp.initial))
    paths = {}
    with session.part("The greedy paths", "(they use your epsilon_greedy with epsilon 0)"):
        for method, Q in learned.items():
            paths[method] = greedy_path(mdp, _greedy_chooser(q_learning, Q, seed), start)
    return paths if len(paths) == len(learned) else {}


def run(args, implementation, session) -> int:
    mdp = problem(args, fail)
    name = normalise_env_name(args.env)
    q_learning = implementation.module("q_learning")
    title = ("Q-learning vs SARSA on cliff walking (Sutton & Barto, Example 6.6)" if name == EXAMPLE
             else f"Q-learning vs SARSA on {name}")
    print_header(session, title, implementation,
                 f"epsilon {EPSILON}, alpha {args.alpha:g}, gamma {mdp.gamma:g}, "
                 f"{args.episodes} episodes x {args.runs} runs")
    edges = block_edges(args.episodes)
    methods = list(LABELS)
    if session.step:
        methods = _step_through(session, q_learning, mdp, args, edges)

    returns, learned = {}, {}
    for method in methods:
        runs = []
        with session.part(LABELS[method]):
            for r in range(args.runs):
                session.progress(f"cliff: {method} run {r + 1}/{args.runs}", phase=method)
                Q, episode_returns = _learn(q_learning, method, mdp, args, r, args.episodes)
                runs.append(episode_returns)
                if r == 0:
                    learned[method] = Q
            returns[method] = np.array(runs)
        if method not in returns:
            learned.pop(method, None)
    session.end_progress()
    if not returns:
        return 0
    session.print("Mean return per episode (averaged over runs):",
                  block_table("online return", {LABELS[n]: returns[n] for n in returns}, edges), "")
    paths = _paths(session, q_learning, mdp, learned, args.seed)
    if paths:
        session.print(f"Greedy paths of the learned Q (run 1): {_legend(mdp)}",
                      textviz.side_by_side([path_picture(mdp, paths[n][0], paths[n][1], LABELS[n]) for n in paths]))
    if args.plot:
        _figure(args.plot, mdp, {LABELS[n]: returns[n] for n in returns},
                             {LABELS[n]: paths[n] for n in paths},
                             window=max(1, args.episodes // 50), ylim=(-150, 0) if name == EXAMPLE else None)
        session.print(*([""] if paths else []), f"Wrote {args.plot}")
    return 0


def _step_through(session, q_learning, mdp, args, edges) -> list[str]:
    """Run 1 in batches: after episode b of each batch, the batch's mean return and the greedy paths.

    Returns the methods that ran (one not written yet is said once, then left out).
    """
    methods = list(LABELS)
    start = int(np.argmax(mdp.initial))
    paths_shown = True
    for a, b in zip(edges[:-1], edges[1:]):
        pictures, means = [], []
        for method in list(methods):
            session.progress(f"cliff: {method}, {b} episodes", phase=("step", b))
            with session.part(LABELS[method]) as part:
                Q, episode_returns = _learn(q_learning, method, mdp, args, 0, b)
            if not part.ok:
                methods.remove(method)
                continue
            label = f"{LABELS[method]}: {episode_returns[a:b].mean():.1f}"
            means.append(label)
            if paths_shown:
                with session.part("The greedy paths", "(they use your epsilon_greedy with epsilon 0)") as part:
                    pictures.append(path_picture(mdp, *greedy_path(mdp, _greedy_chooser(q_learning, Q, args.seed),
                                                                   start), label))
                paths_shown = part.ok
        if not methods:
            return methods
        session.print(f"Run 1 after {b} episodes (by the name: mean return of episodes {a + 1}-{b})",
                      textviz.side_by_side(pictures) if paths_shown else "   ".join(means), "")
        session.pause("next batch of episodes")
    session.print("Now all runs:", "")
    return methods


def _legend(mdp) -> str:
    labels = set(dict(mdp.grid.labels or {}).values()) if mdp.grid is not None else set()
    known = (("S", "S start"), ("G", "G goal"), ("C", "C cliff"), ("H", "H hole"))
    return ", ".join(text for letter, text in known if letter in labels)


def _figure(path, mdp, returns, paths, window: int, ylim) -> None:
    """Greedy paths of the learned Q on the grid, and the online returns (moving average, band over runs).

    ``paths[label] = (states, {state: action})``, the actions the
    implementation chose along the path; drawn as arrows on those states only.
    """
    from course_rl import plotting
    from course_rl.demos.figures import write
    from course_rl.plotting import CurvePanel, PolicyPanel

    grids = []
    for label, (states, actions) in paths.items():
        arrows = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)  # off the path: not drawn
        for s, a in actions.items():
            arrows[s] = np.eye(mdp.n_actions)[a]
        steps = plural(len(states) - 1, "step") + ("" if mdp.terminal[states[-1]] else ", no goal: a loop")
        grids.append(PolicyPanel(f"{label}: greedy path ({steps})", arrows, states=list(actions)))
    curve = CurvePanel(returns, smooth=window, band="sem", ylabel=f"return per episode (mean of last {window})",
                       title="Online returns of the epsilon-greedy agents (band: +- 1 s.e. over runs)", ylim=ylim,
                       legend="outside")  # noisy returns with bands fill every corner (FrozenLake)
    # The letters on the grid, explained (when there is a grid panel to read them on).
    labels = set(dict(mdp.grid.labels or {}).values()) if mdp.grid is not None and grids else set()
    legend = ", ".join(text for letter, text in (("S", "S start"), ("G", "G goal"), ("C", "C cliff"))
                       if letter in labels)
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, [curve], title=f"Q-learning vs SARSA on {mdp.name}" + (f" ({legend})" if legend else ""),
        path=p))
