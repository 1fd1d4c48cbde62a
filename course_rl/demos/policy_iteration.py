"""``course-rl demo policy-iteration``: evaluate, improve greedily, until the policy is stable.

From the uniform random policy pi_0: V_i = policy_evaluation(mdp, pi_i) (the
loaded implementation's), Q_i = q_from_v(mdp, V_i), pi_{i+1} = greedy_policy(Q_i).
The view stops when pi_{i+1} = pi_i, or when the greedy policy no longer improves
any state by more than 1e-9: then pi_{i+1} may still differ from pi_i where two
actions are equally good (greedy_policy breaks the tie towards the lowest action
index, pi_i may hold the other), and the screen says so, naming those states (on
Gridworld4x4-v0 one cell, (2,1), where → and ← tie).  Then the implementation's
own ``policy_iteration`` is called and compared.

The first evaluation, of the uniform random policy, is the slow one: on
CliffWalking-v0 (gamma 1) it takes about 133,000 sweeps at policy_evaluation's
default tol 1e-8 (contraction 0.99984 per sweep), a few seconds, and the screen
says so before it starts.  ``--step`` pauses after each evaluation and improvement
(the last one included: it shows that the policy is stable).  The view and
``policy_iteration`` are two parts: one not written yet is left out in one
line, the other still runs.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, check_catalog_mdp, fail, format_error, plural, print_header,
                                    contraction, sweeps_to_converge, value_and_policy)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "policy-iteration",
    "summary": "evaluate, improve, until the policy is stable",
    "order": 12,
    "needs": ("dp",),
    "small": [],
    "first": "policy_evaluation",
}


OPTIONS = ("impl", "env", "gamma", "step", "plot")
DEFAULTS = {"env": "Gridworld4x4-v0"}
MAX_ITERATIONS = 1000
#: Above this many sweeps (estimated) for evaluating pi_0, the header says it takes a while.
SLOW_SWEEPS = 10_000
IMPROVEMENT_TOL = 1e-9


#: The CLI's check of the options: the model must take --gamma (gamma 1 needs terminal states).
validate = check_catalog_mdp


def _view(session, mdp, dp):
    """Evaluate and improve from the uniform policy; returns (values, policies, start values)."""
    policy = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    values_at_start, values, policies = [], [], []
    for i in range(MAX_ITERATIONS):
        V = np.asarray(dp.policy_evaluation(mdp, policy), dtype=float)
        if V.shape != (mdp.n_states,):
            raise DemoError(f"policy_evaluation returned shape {V.shape}; expected ({mdp.n_states},)")
        Q = np.asarray(dp.q_from_v(mdp, V), dtype=float)
        if Q.shape != (mdp.n_states, mdp.n_actions):
            raise DemoError(f"q_from_v returned shape {Q.shape}; expected ({mdp.n_states}, {mdp.n_actions})")
        improved = np.asarray(dp.greedy_policy(Q), dtype=float)
        if improved.shape != Q.shape:
            raise DemoError(f"greedy_policy returned shape {improved.shape}; expected {Q.shape}")
        gain = float(np.max(np.sum(improved * Q, axis=1) - V))
        values_at_start.append(float(np.dot(mdp.initial, V)))
        values.append(V)
        policies.append(policy)
        session.print(textviz.side_by_side([textviz.value_grid(mdp, V, f"V of pi_{i}"),
                                            textviz.policy_grid(mdp, policy, f"pi_{i}"),
                                            textviz.policy_grid(mdp, improved, f"pi_{i + 1} = greedy")]),
                      f"largest improvement max_s [max_a Q_{i}(s,a) - V_{i}(s)] = {format_error(gain)}", "")
        session.pause("next improvement")
        stable = np.array_equal(improved, policy) or gain <= IMPROVEMENT_TOL * (1 + np.max(np.abs(V)))
        if stable:
            differ = np.flatnonzero(np.any(improved != policy, axis=1))
            if differ.size:  # greedy_policy broke a tie another way: pi_i is greedy as well
                names = ", ".join(mdp.state_names[s] for s in differ[:6]) + (", ..." if differ.size > 6 else "")
                session.print(f"pi_{i + 1} differs from pi_{i} only where two actions tie (Q_{i} equal within 1e-9),",
                              f"in {plural(differ.size, 'state')}: {names}; so pi_{i} is greedy too.", "")
            break
        policy = improved
    else:
        raise DemoError(f"policy iteration did not settle in {MAX_ITERATIONS} iterations")
    session.print(f"Stable after {i} improvement(s): pi_{i} is greedy in its own value, hence optimal.", "")
    return values, policies, values_at_start


def run(args, implementation, session) -> int:
    mdp = check_catalog_mdp(args, fail)
    dp = implementation.module("dp")
    lines = ["evaluate: V_i = V_pi_i (your policy_evaluation)",
             "improve:  pi_i+1 = greedy in Q_i (your q_from_v, greedy_policy)", "pi_0 = uniform random"]
    uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    needed = sweeps_to_converge(mdp, uniform, 1e-8)
    if needed > SLOW_SWEEPS:
        lines.append(f"(evaluating pi_0: about {round(needed, -3):,.0f} sweeps, each contracting by "
                     f"{contraction(mdp, uniform):.5f})")
    print_header(session, f"Policy iteration on {args.env}, gamma = {mdp.gamma:g}", implementation, *lines)
    values, policies, values_at_start = [], [], []
    with session.part("The iterations"):
        values, policies, values_at_start = _view(session, mdp, dp)
    V_star = pi_star = None
    session.print(textviz.rule("Your policy_iteration(mdp)"))
    with session.part("policy_iteration"):
        V_star, pi_star = value_and_policy(dp.policy_iteration(mdp), mdp, "policy_iteration")
        session.print(textviz.side_by_side([textviz.value_grid(mdp, V_star, "V"),
                                            textviz.policy_grid(mdp, pi_star, "policy")]))
        if values:
            session.print("", f"max |V (this view) - V (policy_iteration)| = "
                              f"{format_error(float(np.max(np.abs(values[-1] - V_star))))}")
    if args.plot and (values or V_star is not None):
        _figure(args.plot, mdp, values, policies, values_at_start, V_star, pi_star)
        session.print(f"Wrote {args.plot}")
    return 0


def _figure(path, mdp, values, policies, start_values, V_star=None, pi_star=None) -> None:
    """V of pi_0, ..., the last policy's arrows, and the start value of each pi_i.

    Without the view (``values`` empty: its code not written yet), the
    implementation's ``policy_iteration`` result (``V_star``, ``pi_star``) instead.
    """
    from course_rl import plotting
    from course_rl.demos.figures import write
    from course_rl.plotting import CurvePanel, PolicyPanel, ValuePanel

    shown = list(range(len(values))) if len(values) <= 4 else [0, 1, len(values) - 2, len(values) - 1]
    grids: list[ValuePanel | PolicyPanel] = [ValuePanel(f"V of pi_{i}", values[i]) for i in shown]
    curves: list[CurvePanel] = []
    if values:
        grids.append(PolicyPanel(f"pi_{len(policies) - 1} (stable)", policies[-1]))
        curves.append(CurvePanel({"sum_s initial(s) V_pi_i(s)": start_values}, x=np.arange(len(start_values)),
                                 xlabel="improvement i", ylabel="value of pi_i from the start", marker="o",
                                 title="Policy iteration: each improvement is at least as good", legend="none"))
    elif V_star is not None:
        grids += [ValuePanel("V (your policy_iteration)", V_star), PolicyPanel("its policy", pi_star)]
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, curves, title=f"Policy iteration on {mdp.name}, gamma {mdp.gamma:g}", path=p))
