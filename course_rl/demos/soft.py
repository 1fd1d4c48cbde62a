"""``course-rl demo soft``: bounded optimality on the cliff, from the prior (large tau) to the optimizer (small tau).

The loaded implementation's ``soft_value_iteration(mdp, tau)`` (uniform prior)
for a ladder of temperatures tau = 1/beta, then ``soft_q_learning``'s online
returns.  Default model: cliff walking (Sutton & Barto Example 6.6), with
gamma 0.9 (the catalog's gamma 1 makes a near-uniform policy's value run into
the thousands and its sweeps into the hundreds of thousands; ``--gamma`` sets
another).  Shown:

* per tau, the soft-optimal policy (its most likely action per cell), its
  value at the start V(start), and how random it is (the entropy of pi(.|s)
  in bits, averaged over the states; 2 bits is uniform over the four moves).  Large tau
  stays close to the prior and keeps away from the cliff edge (a random slip
  is costly there); small tau takes the short path along the edge;
* V(start) against tau on a log scale, between its two limits, both computed
  by the same soft_value_iteration: tau = 0.001 (the optimizer, V*) and tau =
  100,000 (the prior's own value, V_pi0, to within 0.1 here);
* soft Q-learning's online return per episode at tau = 1 (``--episodes``,
  ``--alpha``, ``--runs``).

``--env ID``: any catalog model with terminal states.  ``--step`` pauses after
each temperature.  Each part is left out in one line when its function is not
written yet; the others still run.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, block_edges, block_table, episodic_mdp, fail, make_env,
                                    print_header)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "soft",
    "summary": "bounded optimality: soft value iteration from prior to optimizer",
    "order": 90,
    "needs": ("soft",),
    "small": ["--episodes", "10", "--runs", "1"],
    "first": "soft_value_iteration",
}


OPTIONS = ("impl", "env", "gamma", "episodes", "alpha", "runs", "seed", "step", "plot")
DEFAULTS = {"env": "CliffWalking-v0", "gamma": 0.9, "episodes": 100, "alpha": 0.5, "runs": 2, "seed": 0}
LIMITS = {"episodes": 20_000, "runs": 100}
#: The temperatures whose policies are drawn, from close to the prior to close to greedy.
LADDER = (10.0, 3.0, 1.0, 0.3, 0.1)
#: The curve V(start) against tau, and its two limits.
CURVE = tuple(float(t) for t in np.geomspace(0.01, 100.0, 17))
OPTIMIZER_TAU, PRIOR_TAU = 1e-3, 1e5
LEARNING_TAU = 1.0


def problem(args, error):
    mdp = episodic_mdp(args, error, "soft", "soft Q-learning's episodes would end only at the time limit")
    if mdp.gamma >= 1.0:
        error(f"demo soft needs gamma < 1 (--gamma): at gamma {mdp.gamma:g} the soft value of a policy close to the "
              f"uniform prior is the cost of a random walk to the goal, and soft value iteration takes too long")
    return mdp


def validate(args, error) -> None:
    problem(args, error)


def _entropy_bits(row: np.ndarray) -> float:
    p = row[row > 0]
    return float(-(p * np.log2(p)).sum())


def _soft_vi(soft, mdp, tau):
    result = soft.soft_value_iteration(mdp, tau)
    if not isinstance(result, (tuple, list)) or len(result) != 2:
        raise DemoError(f"soft_value_iteration should return (V, policy); got {type(result).__name__}")
    V, policy = (np.asarray(x, dtype=float) for x in result)
    if V.shape != (mdp.n_states,) or policy.shape != (mdp.n_states, mdp.n_actions):
        raise DemoError(f"soft_value_iteration returned shapes {V.shape} and {policy.shape}; expected "
                        f"({mdp.n_states},) and ({mdp.n_states}, {mdp.n_actions})")
    return V, policy


def run(args, implementation, session) -> int:
    mdp = problem(args, fail)
    soft = implementation.module("soft")
    start = int(np.argmax(mdp.initial))
    print_header(session, f"Bounded optimality on {args.env}, gamma = {mdp.gamma:g}, uniform prior", implementation,
                 "V(s) = tau log sum_a pi_0(a|s) exp(Q(s,a)/tau),  tau = 1/beta",
                 "pi(a|s) proportional to pi_0(a|s) exp(Q(s,a)/tau)",
                 "(your soft_value_iteration for each tau, then your soft_q_learning)")

    policies, rows = {}, []
    with session.part("The soft-optimal policies"):
        for tau in LADDER:
            V, policy = _soft_vi(soft, mdp, tau)
            policies[tau] = policy
            live = ~np.asarray(mdp.terminal)
            rows.append([f"{tau:g}", f"{V[start]:.2f}",
                         f"{np.mean([_entropy_bits(row) for row in policy[live]]):.2f}"])
            if session.step:
                session.print(textviz.policy_grid(mdp, policy, f"tau {tau:g}: most likely action"),
                              f"V(start) = {V[start]:.2f}, mean entropy of pi(.|s) = {rows[-1][2]} bits", "")
                session.pause("next temperature")
        if not session.step:
            blocks = [textviz.policy_grid(mdp, policies[tau], f"tau {tau:g}") for tau in LADDER]
            session.print(textviz.side_by_side(blocks), "")
        session.print(textviz.table(["tau", "V(start)", "mean entropy of pi(.|s), bits"], rows, "rrr"), "")

    curve = limits = None
    with session.part("V(start) against tau"):
        values = [_soft_vi(soft, mdp, tau)[0][start] for tau in CURVE]
        limits = (_soft_vi(soft, mdp, OPTIMIZER_TAU)[0][start], _soft_vi(soft, mdp, PRIOR_TAU)[0][start])
        curve = np.array(values)
        shown = [0, 4, 8, 12, 16]
        session.print(textviz.table(["tau"] + [f"{CURVE[i]:g}" for i in shown],
                                    [["V(start)"] + [f"{curve[i]:.2f}" for i in shown]], "r" * (1 + len(shown))),
                      f"limits: tau {OPTIMIZER_TAU:g} (the optimizer, V*): {limits[0]:.2f}",
                      f"        tau {PRIOR_TAU:g} (the prior's value): {limits[1]:.2f}", "")

    learning = None
    with session.part("soft Q-learning", f"(tau {LEARNING_TAU:g})"):
        runs = []
        for r in range(args.runs):
            session.progress(f"soft_q_learning: run {r + 1}/{args.runs}")
            env = make_env(mdp, args.env, args.seed + r)
            _, returns = soft.soft_q_learning(env, mdp.gamma, args.alpha, LEARNING_TAU, args.episodes,
                                              agent_rng(args.seed + r))
            runs.append(np.asarray(returns, dtype=float))
        session.end_progress()
        learning = np.array(runs)
        session.print(f"Online return per episode, tau {LEARNING_TAU:g}, alpha {args.alpha:g}, "
                      f"mean of {args.runs} runs:",
                      block_table("agent", {"soft Q-learning": learning}, block_edges(args.episodes)))

    if args.plot and (policies or curve is not None or learning is not None):
        _figure(args.plot, mdp, policies, CURVE, curve, limits, learning,
                            window=max(1, args.episodes // 20))
        session.print("", f"Wrote {args.plot}")
    return 0


def _figure(path, mdp, policies, taus, values, limits, learning, window: int) -> None:
    """The soft-optimal policies per tau (arrows as long as their probabilities), V(start) against tau, learning."""
    from course_rl import plotting
    from course_rl.demos.figures import write
    from course_rl.plotting import CurvePanel, PolicyPanel

    grids = [PolicyPanel(f"soft-optimal, tau {tau:g}", policy) for tau, policy in policies.items()] \
        if mdp.grid is not None else []
    curves = []
    if values is not None:
        lines = {"V(start), your soft_value_iteration": np.asarray(values)}
        if limits is not None:
            lines["tau 0.001: the optimizer (V*)"] = np.full(len(taus), limits[0])
            lines["tau 100000: the prior's value"] = np.full(len(taus), limits[1])
        curves.append(CurvePanel(lines, x=np.asarray(taus), logx=True, xlabel="tau (= 1/beta)", ylabel="V(start)",
                                 title="From the prior (large tau) to the optimizer (small tau)", band="none"))
    if learning is not None:
        curves.append(CurvePanel({"soft Q-learning, tau 1": learning}, smooth=window, band="sem",
                                 ylabel=f"return (mean of last {window} episodes)",
                                 title=f"Online returns, {len(learning)} runs (band: ± 1 s.e.)"))
    write(path, lambda p: plotting.multi_panel(mdp, grids, curves, title=f"Bounded optimality on {mdp.name}", path=p))
