"""``course-rl demo exploration``: epsilon-greedy vs Boltzmann on the lecture's two routes.

The lecture's exploration example ("Exploration policies"): "I tried route 1:
{40, 20, 30}; route 2: {30, 25, 40}.  Suppose route 1 really has expected time
30min, should you commit to it forever?"  The model is ``TwoRoutes-v0``
(``course_rl.envs.lecture.two_routes``; ``course-rl envs TwoRoutes-v0``): each
drive to work is a one-step episode by route 1 or route 2, reward = -minutes.
The lecture gives the six observed times and route 1's mean; the distributions
are ours: route 1 takes 20, 30 or 40 minutes, equally likely (mean 30, as the
lecture supposes); route 2 takes 20, 25, 30 or 40 minutes with probabilities
0.3, 0.4, 0.2, 0.1 (mean 26).  So route 2 is in fact faster, although the
lecture's three drives on it averaged 31.7 minutes.

Each run starts where the lecture stands: Q(route) is the mean of the lecture's
three times (-30 and -31.7), each route counted as tried 3 times.  Each drive:
``env.reset()``, a route chosen by the loaded implementation's
``epsilon_greedy(Q[home], epsilon, rng)`` or ``boltzmann(Q[home], beta, rng)``,
``env.step``, then its ``q_learning_update`` with ``terminated=True`` (the
target is the reward alone) and step size 1/N(route): Q(route) stays the
sample mean of all the times seen on that route, the lecture's empirical mean.
Greedy (epsilon 0) then commits to route 1 for as long as route 1's mean stays
below 31.7 minutes, in many runs for good.  Shown: minutes per drive, the share
of drives on route 2 at the end, and the share of runs that never took
route 2 again (committed to route 1 for ever), averaged over runs.  ``--step``
pauses after each rule (one batch of ``--runs`` runs).

No ``--env`` and no ``--alpha``: the question here is how each rule spreads its
drives over routes whose times it must learn, from the lecture's starting
point, with the lecture's sample means; on a multi-step catalog MDP the
comparison would mix in credit assignment over many steps.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import DemoError, agent_rng, make_env
from course_rl.envs.lecture import LECTURE_ROUTE_OBSERVATIONS, ROUTE_MINUTES, ROUTE_PROBABILITIES, two_routes

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "exploration",
    "summary": "epsilon-greedy vs Boltzmann, the lecture's two routes",
    "order": 41,
    "needs": ("q_learning",),
    "small": ["--episodes", "30", "--runs", "2"],
    "first": "epsilon_greedy",
}


OPTIONS = ("impl", "episodes", "runs", "seed", "step", "plot")
#: Why there is no --env (the CLI's one-line refusal says it).
NO_ENV = ("it runs on the lecture's two routes (TwoRoutes-v0), where each drive is a one-step episode and the "
          "share of drives on the faster route measures exploration")
DEFAULTS = {"episodes": 500, "runs": 50, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 10_000}
SETTINGS = (("epsilon_greedy", 0.0), ("epsilon_greedy", 0.01), ("epsilon_greedy", 0.1), ("epsilon_greedy", 0.3),
            ("boltzmann", 0.1), ("boltzmann", 0.5), ("boltzmann", 2.0))
#: Expected minutes of each route (from the model's tables).
ROUTE_MEANS = tuple(float(np.dot(ROUTE_MINUTES, p)) for p in ROUTE_PROBABILITIES)


def _action(value, rule: str, n_actions: int) -> int:
    """The rule's answer as an action index, or a one-line DemoError naming what came back."""
    try:
        action = int(value)
    except (TypeError, ValueError):
        action = -1
    if not 0 <= action < n_actions:
        raise DemoError(f"{rule} returned {value!r}; expected an action index in 0..{n_actions - 1}")
    return action


def run(args, implementation, session) -> int:
    mdp = two_routes()
    home = int(np.flatnonzero(mdp.initial)[0])
    q_learning = implementation.module("q_learning")
    best = int(np.argmin(ROUTE_MEANS))
    start_Q = -np.array([np.mean(times) for times in LECTURE_ROUTE_OBSERVATIONS])
    start_N = np.array([len(times) for times in LECTURE_ROUTE_OBSERVATIONS])
    session.print(textviz.rule("Exploration on the lecture's two routes: epsilon-greedy vs Boltzmann"),
                  f"Implementation: {implementation.describe()}",
                  "the lecture's drives: route 1 {40, 20, 30}, route 2 {30, 25, 40} (minutes)",
                  f"true means (TwoRoutes-v0): route 1 {ROUTE_MEANS[0]:g}, route 2 {ROUTE_MEANS[1]:g} minutes",
                  f"start: Q = -(those means) = ({start_Q[0]:.1f}, {start_Q[1]:.1f}), N = 3; "
                  "Q(a) += (r - Q(a)) / N(a)",
                  f"{args.episodes} drives x {args.runs} runs", "")
    minutes, chose_best = {}, {}
    tail = max(1, args.episodes // 5)
    headers = ["rule", "minutes/drive", f"last {tail}", f"route 2, last {tail}", "never tried route 2"]
    rows, failed = [], set()
    for index, (rule, parameter) in enumerate(SETTINGS):
        if rule in failed:  # not written (or failed): said once, at its first setting
            continue
        drive = np.zeros((args.runs, args.episodes))
        on_best = np.zeros((args.runs, args.episodes))
        with session.part("epsilon-greedy" if rule == "epsilon_greedy" else "Boltzmann") as part:
            for r in range(args.runs):
                session.progress(f"exploration: {rule} {parameter:g}, run {r + 1}/{args.runs}", phase=index)
                env = make_env(mdp, None, args.seed + r)
                rng = agent_rng(args.seed + r)
                select = getattr(q_learning, rule)
                Q = np.zeros((mdp.n_states, mdp.n_actions))
                Q[home] = start_Q
                N = start_N.copy()
                for t in range(args.episodes):
                    s, _ = env.reset()
                    a = _action(select(Q[s], parameter, rng), rule, mdp.n_actions)
                    s_next, r_t, terminated, _, _ = env.step(a)
                    N[a] += 1
                    q_learning.q_learning_update(Q, s, a, r_t, s_next, terminated, 1.0 / N[a], 1.0)
                    drive[r, t], on_best[r, t] = -r_t, a == best
        if not part.ok:
            failed.add(rule)
            continue
        key = f"{'epsilon' if rule == 'epsilon_greedy' else 'beta'} {parameter:g}"
        minutes[key], chose_best[key] = drive, on_best
        never = np.mean(on_best.sum(axis=1) == 0)
        rows.append([key.ljust(len("epsilon 0.01")), f"{drive.mean():.2f}", f"{drive[:, -tail:].mean():.2f}",
                     f"{100 * on_best[:, -tail:].mean():.0f}%", f"{100 * never:.0f}%"])
        if session.step:  # one batch: this rule's runs
            session.print(textviz.table(headers, rows[-1:], "lrrrr")[0 if len(rows) == 1 else 2:])
            session.pause("next rule")
    session.end_progress()
    if not rows:
        return 0
    if not session.step:
        session.print(textviz.table(headers, rows, "lrrrr"))
    session.print("", f"(always route 2: {ROUTE_MEANS[best]:g} minutes a drive; always route 1: "
                  f"{ROUTE_MEANS[1 - best]:g}; beta in 1/minutes)")
    if args.plot:
        _figure(args.plot, minutes, chose_best, window=max(1, args.episodes // 25), runs=args.runs)
        session.print(f"Wrote {args.plot}")
    return 0


def _figure(path, minutes, chose_best, window: int, runs: int) -> None:
    """Minutes per drive and share of drives on the faster route, moving average, band over runs.

    Both panels draw the same rules in the same colours (epsilon-greedy solid
    in cool hues, Boltzmann dashed in warm hues), so one legend, outside the
    right panel, serves both.
    """
    from course_rl import plotting
    from course_rl.demos.figures import COOL, WARM, family_colours, last_number, write
    from course_rl.plotting import CurvePanel

    colours = family_colours(minutes, {"epsilon": COOL, "beta": WARM}, key=last_number)
    styles = {label: "--" if label.startswith("beta") else "-" for label in minutes}
    panels = [CurvePanel(minutes, smooth=window, band="sem", xlabel="drive", ylabel=f"minutes (mean of last {window})",
                         title="Minutes per drive", colors=colours, linestyles=styles, legend="none"),
              CurvePanel(chose_best, smooth=window, band="sem", xlabel="drive",
                         ylabel=f"P(route 2) (mean of last {window})", title="Share of drives on route 2 (faster)",
                         colors=colours, linestyles=styles, legend="outside")]
    write(path, lambda p: plotting.multi_panel(
        None, (), panels, title=f"Exploration on the lecture's two routes ({runs} runs; band: +- 1 s.e.)", path=p))
