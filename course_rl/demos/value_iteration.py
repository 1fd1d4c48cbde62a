"""``course-rl demo value-iteration``: V_k and the greedy policy, iteration by iteration.

Value iteration: V_{k+1}(s) = max_a Q_k(s, a) with Q_k(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) V_k(s'),
from V_0 = 0.  Each iteration of the view calls the loaded implementation's
``q_from_v`` and ``greedy_policy``; V_{k+1} is the value of the greedy action,
sum_a pi_k(a|s) Q_k(s, a) with pi_k = greedy(Q_k), i.e. max_a Q_k(s, a).  At the
end the implementation's own ``value_iteration`` is called and compared.

The table has a row at iterations 1, 2, 3, 4, 5, 10, 20, 50, 100, 200, 500,
1000 and the last (``SHOWN``); iterations 1-3 are drawn.  ``--step`` draws every
iteration and pauses after each.  The view and ``value_iteration`` are two
parts: one not written yet is left out in one line, the other still runs.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, check_catalog_mdp, fail, format_error, print_header,
                                    value_and_policy)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "value-iteration",
    "summary": "values and greedy policy, iteration by iteration",
    "order": 11,
    "needs": ("dp",),
    "small": [],
    "first": "q_from_v",
}


OPTIONS = ("impl", "env", "gamma", "step", "plot")
DEFAULTS = {"env": "Gridworld5x5-v0"}
TOL = 1e-8
MAX_ITERATIONS = 100_000
DRAWN = (1, 2, 3)
SHOWN = (1, 2, 3, 4, 5, 10, 20, 50, 100, 200, 500, 1000)


#: The CLI's check of the options: the model must take --gamma (gamma 1 needs terminal states).
validate = check_catalog_mdp


def _view(session, mdp, dp):
    """The iterations V_k+1 = sum_a greedy(Q_k) Q_k from V_0 = 0; returns (V, k, changes, snapshots)."""
    V = np.zeros(mdp.n_states)
    previous = None
    rows, history, snapshots = [], [], []
    for k in range(1, MAX_ITERATIONS + 1):
        Q = np.asarray(dp.q_from_v(mdp, V), dtype=float)
        if Q.shape != (mdp.n_states, mdp.n_actions):
            raise DemoError(f"q_from_v returned shape {Q.shape}; expected ({mdp.n_states}, {mdp.n_actions})")
        greedy = np.asarray(dp.greedy_policy(Q), dtype=float)
        if greedy.shape != Q.shape:
            raise DemoError(f"greedy_policy returned shape {greedy.shape}; expected {Q.shape}")
        V_new = np.sum(greedy * Q, axis=1)
        change = float(np.max(np.abs(V_new - V)))
        changed = "-" if previous is None else int(np.sum(np.any(greedy != previous, axis=1)))
        V, previous = V_new, greedy
        history.append(change)
        done = change < TOL
        if k in DRAWN:
            snapshots.append((f"V_{k}", V))
        if k in SHOWN or done:
            rows.append([k, format_error(change), changed])
        if k in DRAWN or session.step:
            session.print(textviz.side_by_side([textviz.value_grid(mdp, V, f"V_{k}"),
                                                textviz.policy_grid(mdp, greedy, f"greedy in Q_{k - 1}")]),
                          *([f"max|V_k+1 - V_k| = {format_error(change)}"] if session.step else []), "")
            session.pause("next iteration")
        if done:
            break
    else:
        raise DemoError(f"value iteration did not settle in {MAX_ITERATIONS} iterations")
    session.print(textviz.table(["iteration", "max|V_k+1 - V_k|", "states whose greedy action changed"], rows, "rrr"),
                  "")
    return V, k, history, snapshots


def run(args, implementation, session) -> int:
    mdp = check_catalog_mdp(args, fail)
    dp = implementation.module("dp")
    print_header(session, f"Value iteration on {args.env}, gamma = {mdp.gamma:g}", implementation,
                 "V_k+1(s) = max_a [r(s,a) + gamma sum_s' p(s'|s,a) V_k(s')],  V_0 = 0",
                 "(each iteration: your q_from_v and greedy_policy)")
    V, history, snapshots = None, [], []
    with session.part("The iterations"):
        V, k, history, snapshots = _view(session, mdp, dp)
    V_star = pi_star = None
    session.print(textviz.rule("Your value_iteration(mdp)"))
    with session.part("value_iteration"):
        V_star, pi_star = value_and_policy(dp.value_iteration(mdp), mdp, "value_iteration")
        session.print(textviz.side_by_side([textviz.value_grid(mdp, V_star, "V*"),
                                            textviz.policy_grid(mdp, pi_star, "its greedy policy")]))
        if V is not None:
            session.print("", f"max |V_k - V*| after {k} iterations of the view: "
                              f"{format_error(float(np.max(np.abs(V - V_star))))}")
    if args.plot and (snapshots or V_star is not None):
        _figure(args.plot, mdp, snapshots, V_star, pi_star, history)
        session.print(f"Wrote {args.plot}")
    return 0


def _figure(path, mdp, snapshots, V_star, pi_star, changes) -> None:
    """V_k for a few k, V* with its greedy policy, and max |V_k+1 - V_k| against k.

    What a part of the demo could not compute is left out: no ``snapshots``
    and ``changes`` without the view, no ``V_star``/``pi_star`` (None) without
    the implementation's value_iteration.
    """
    from course_rl import plotting
    from course_rl.demos.figures import write
    from course_rl.plotting import CurvePanel, PolicyPanel, ValuePanel

    grids: list[ValuePanel | PolicyPanel] = [ValuePanel(title, V) for title, V in snapshots]
    if V_star is not None:
        grids += [ValuePanel("V* (your value_iteration)", V_star), PolicyPanel("its greedy policy", pi_star)]
    curves = [CurvePanel({"max |V_k+1 - V_k|": changes}, x=np.arange(1, len(changes) + 1), xlabel="iteration k",
                         ylabel="max |V_k+1 - V_k|", title="Value iteration: change per iteration", logy=True,
                         legend="none")
              ] if len(changes) else []
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, curves, title=f"Value iteration on {mdp.name}, gamma {mdp.gamma:g}", path=p))
