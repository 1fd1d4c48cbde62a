"""``course-rl demo mc-vs-td``: RMS error against episodes on the random walk (Sutton & Barto, Example 6.2).

The 5-state random walk under the uniform policy.  Its true values are the
book's, V(A..E) = 1/6, ..., 5/6: with gamma 1 and reward 1 only on reaching the
right end, V(k) is the chance of ending right from k steps along, which solves
V(k) = (V(k-1) + V(k+1)) / 2 with V(0) = 0, V(6) = 1, so V(k) = k/6 (a known
answer, not a computation; the demo needs only the MC and TD code it shows).
On another ``--env`` the reference is the loaded implementation's
``policy_evaluation`` with tol 1e-10.  For each step size, the implementation's
``td0_policy_evaluation`` and constant-alpha every-visit
``mc_policy_evaluation`` are run; the RMS error over the non-terminal
states after n episodes is averaged over ``--runs`` independent runs (run r: env
seed ``seed + r``, agent rng ``agent_rng(seed + r)``).  A run of n episodes replays
the first n episodes of a longer run with the same seeds, so the checkpoints are
one learning curve per run.

The book starts every estimate at V = 0.5; the exercises' functions start at V = 0.
On the random walk the demo runs the book's start through the loaded code unchanged:
with gamma 1, starting at V_0 = c on the non-terminal states is the same as starting
at 0 on the rewards r - c 1[s' terminal] and adding c afterwards.  (Write U = V - c:
a TD target r + V(s') - V(s) and an MC difference R_>=t - V(s_t) become the same
expressions in U and the lowered rewards; exact for every episode that ends, so for
all but the few the time limit cuts, under 1 in a million.)  From V_0 = 0.5 the curves
start at RMS 0.236, and, averaged over many runs, from 20 episodes on every TD curve
lies below every MC curve, as in the book's Figure 6.2; the default 10 runs are noisier
(``--runs 100`` is steadier).  The course's own tests measure both, over 1000 runs.
On another ``--env`` the estimates start at 0, as the exercises do.

``--env ID`` runs the same comparison on another catalog model under its uniform
random policy, with the model's own discount.  It needs episodes that end (Monte
Carlo averages whole returns): a model where some episodes under that policy never
end (``Gridworld5x5-v0`` has no terminal states) is refused in one line; a note
says when the time limit cuts more than 1% of the episodes.  The step sizes stay
the book's, tuned for the random walk.  ``--step`` pauses after each method and
step size (one batch of ``--runs`` runs).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, check_catalog_mdp, episodes_end_surely, fail, format_error,
                                    make_env, normalise_env_name, print_header, rms_and_max,
                                    share_cut_by_time_limit, time_limit)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "mc-vs-td",
    "summary": "RMS error vs episodes, random walk (S&B Ex. 6.2)",
    "order": 30,
    "needs": ("mc", "td"),
    "small": ["--episodes", "10", "--runs", "2"],
    "first": "td0_policy_evaluation",
}


OPTIONS = ("impl", "env", "episodes", "runs", "seed", "step", "plot")
DEFAULTS = {"env": "RandomWalk-v0", "episodes": 100, "runs": 10, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 10_000}
SETTINGS = (("TD", 0.15), ("TD", 0.1), ("TD", 0.05), ("MC", 0.01), ("MC", 0.02), ("MC", 0.03), ("MC", 0.04))
EXAMPLE = "RandomWalk-v0"
#: The random walk's true values (Sutton & Barto, Example 6.2; derived in the module docstring), ends 0.
BOOK_VALUES = np.array([0, 1, 2, 3, 4, 5, 0]) / 6
#: The book's initial estimate on the random walk's non-terminal states (Example 6.2).
BOOK_START = 0.5


class StartShift(gym.Wrapper):
    """The env with ``shift`` taken off the reward of every step that ends an episode (terminated).

    With gamma 1, the loaded TD(0) or constant-alpha MC code started at V = 0 on this
    env, plus ``shift`` on the non-terminal states, is that code started at V = ``shift``
    on the unwrapped env (the module docstring says why).
    """

    def __init__(self, env, shift: float) -> None:
        super().__init__(env)
        self.shift = float(shift)

    def step(self, action):
        state, reward, terminated, truncated, info = self.env.step(action)
        return state, (float(reward) - self.shift if terminated else reward), terminated, truncated, info


def _checkpoints(total: int) -> list[int]:
    fractions = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
    return sorted({max(0, int(round(f * total))) for f in fractions} | {total})


def problem(args, error):
    """(mdp, uniform policy) for ``--env``, or a one-line usage error."""
    from course_rl.policies import uniform_random

    mdp = check_catalog_mdp(args, error)
    policy = uniform_random(mdp.n_states, mdp.n_actions)
    name = normalise_env_name(args.env)
    if not episodes_end_surely(mdp, policy):
        why = " (it has no terminal states)" if not np.any(mdp.terminal) else ""
        error(f"demo mc-vs-td needs episodes that end: under the uniform random policy some episodes on {name} "
              f"never end{why}, and Monte Carlo averages whole returns")
    return mdp, policy


def validate(args, error) -> None:
    problem(args, error)


def _reference(session, implementation, mdp, policy, name):
    """(V_pi, its name, a short name for the figure): the book's values on the random walk, else the
    implementation's."""
    if name == EXAMPLE:
        return BOOK_VALUES, "the true values k/6 (S&B Ex. 6.2)", "k/6; estimates from V_0 = 0.5, as in the book"
    V = None
    with session.part("Exact V_pi", "(the errors are measured against it: without it this demo has nothing to show)"):
        V = np.asarray(implementation.module("dp").policy_evaluation(mdp, policy, tol=1e-10), dtype=float)
        if V.shape != (mdp.n_states,):
            raise DemoError(f"policy_evaluation returned shape {V.shape}; expected ({mdp.n_states},)")
    return V, "your policy_evaluation (tol 1e-10)", "your policy_evaluation"


def run(args, implementation, session) -> int:
    mdp, policy = problem(args, fail)
    name = normalise_env_name(args.env)
    mc, td = (implementation.module(m) for m in ("mc", "td"))
    live = ~np.asarray(mdp.terminal)
    title = ("MC vs TD(0) on the random walk (Sutton & Barto, Example 6.2)" if name == EXAMPLE
             else f"MC vs TD(0) on {name}, uniform random policy, gamma = {mdp.gamma:g}")
    lines = [f"{args.runs} runs of {args.episodes} episodes, seeds {args.seed}..{args.seed + args.runs - 1}"]
    cut = share_cut_by_time_limit(mdp, policy, time_limit(name))
    if cut > 0.01:
        lines.append(f"Note: the time limit ({time_limit(name)} steps) cuts {cut:.0%} of the episodes (MC biased).")
    start = BOOK_START if name == EXAMPLE else 0.0
    if start:
        lines += [f"V_0 = {start:g} as in the book: your code (which starts at 0) runs on rewards lowered",
                  f"by {start:g} on the step that ends an episode, and {start:g} is added back"]
    print_header(session, title, implementation, *lines)
    exact, reference, short = _reference(session, implementation, mdp, policy, name)
    if exact is None:
        return 0
    values = "  ".join(f"{mdp.state_names[s]} {exact[s]:.3f}" for s in np.flatnonzero(live))
    session.print(f"Errors against V_pi: {reference}", *([values] if len(values) <= textviz.WIDTH else []), "")

    points = _checkpoints(args.episodes)
    headers = ["method"] + [f"{n} ep" for n in points if n]
    # Labels padded to one width, so that the rows printed one by one under --step line up.
    label_width = max(len(f"{m} alpha {a:g}") for m, a in SETTINGS)
    curves, rows, failed = {}, [], set()
    if session.step:
        session.print("Empirical RMS error over the non-terminal states, averaged over runs:")
    for index, (method, alpha) in enumerate(SETTINGS):
        if method in failed:  # not written (or failed): said once, at its first step size
            continue
        errors = np.zeros((args.runs, len(points)))
        with session.part(method) as part:
            for r in range(args.runs):
                session.progress(f"mc-vs-td: {method} alpha {alpha} ({index + 1}/{len(SETTINGS)}), "
                                 f"run {r + 1}/{args.runs}", phase=index)
                for j, n in enumerate(points):
                    if n == 0:
                        errors[r, j] = rms_and_max(start * live, exact, live)[0]
                        continue
                    env = make_env(mdp, name, args.seed + r)
                    if start:
                        env = StartShift(env, start)
                    rng = agent_rng(args.seed + r)
                    if method == "TD":
                        V = td.td0_policy_evaluation(env, policy, mdp.gamma, alpha, n, rng)
                    else:
                        V = mc.mc_policy_evaluation(env, policy, mdp.gamma, n, rng, first_visit=False, alpha=alpha)
                    V = np.asarray(V, dtype=float)
                    if V.shape != (mdp.n_states,):
                        raise DemoError(f"the {method} estimate has shape {V.shape}; expected ({mdp.n_states},)")
                    V = V + start * live
                    errors[r, j] = rms_and_max(V, exact, live)[0]
        if not part.ok:
            failed.add(method)
            continue
        curves[(method, alpha)] = errors
        rows.append([f"{method} alpha {alpha:g}".ljust(label_width)] + [f"{e:.3f}" for e in errors.mean(axis=0)[1:]])
        if session.step:
            session.print(textviz.table(headers, rows[-1:])[0 if len(rows) == 1 else 2:])
            session.pause("next step size")
    session.end_progress()
    if not curves:
        return 0
    if not session.step:
        session.print("Empirical RMS error over the non-terminal states, averaged over runs:",
                      textviz.table(headers, rows))
    session.print("")
    best = min(curves, key=lambda s: curves[s].mean(axis=0)[-1])
    session.print(f"Lowest error after {args.episodes} episodes: {best[0]} alpha {best[1]:g} "
                  f"({format_error(float(curves[best].mean(axis=0)[-1]))}).")
    if args.plot:
        _figure(args.plot, name, points, {f"{m} alpha {a:g}": curves[(m, a)] for m, a in curves},
                                args.runs, short)
        session.print(f"Wrote {args.plot}")
    return 0


def _figure(path, env_name: str, points, errors, runs: int, reference: str) -> None:
    """RMS error against episodes, mean over runs ± one standard error, one line per method and alpha.

    ``errors[label]`` (runs, checkpoints); labels starting "MC" are dashed in
    warm hues, TD solid in cool hues.  The legend sits outside the axes: seven
    curves with bands leave no free corner.
    """
    from course_rl import plotting
    from course_rl.demos.figures import COOL, WARM, family_colours, last_number, write
    from course_rl.plotting import CurvePanel

    styles = {label: "--" if label.startswith("MC") else "-" for label in errors}
    panel = CurvePanel(errors, x=points, band="sem", xlabel="episodes", ylabel="RMS error of V (non-terminal states)",
                       title=f"TD(0) solid, constant-alpha MC dashed; V_pi: {reference}", linestyles=styles,
                       colors=family_colours(errors, {"TD": COOL, "MC": WARM}, key=last_number),
                       legend="outside")
    write(path, lambda p: plotting.multi_panel(
        None, (), [panel], title=f"MC vs TD(0) on {env_name}: mean of {runs} runs (band: ± 1 s.e.)", path=p))
