"""``course-rl demo policy-evaluation``: the lecture's example, V_pi computed three ways.

The lecture's policy-evaluation grid world (``course_rl.envs.policy_evaluation_example``,
gamma 0.9) and the fixed policy pi it evaluates.  Its value

    V_pi(s) = E_pi[ sum_t gamma^t r_t | s_0 = s ]

is computed by the loaded implementation in three ways:

* DP (model-based): sweeps of the Bellman expectation backup
  V_{k+1}(s) = sum_a pi(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V_k(s')] from V_0 = 0,
  shown sweep by sweep (each sweep is one call of the implementation's
  ``bellman_expectation_backup``);
* Monte Carlo (from episodes): ``mc_policy_evaluation``, first-visit, sample averages of
  the returns R_>=t;
* TD(0) (from transitions): ``td0_policy_evaluation`` with constant step size alpha,
  V(s) += alpha [r + gamma V(s') - V(s)].

The reference column ("exact") is the implementation's own ``policy_evaluation`` run
with a tight tolerance (1e-10): the demo computes no value itself.  Errors are RMS and
max over the non-terminal states.

MC and TD after n episodes: each checkpoint is a fresh call with ``num_episodes = n``,
the env reset with the same seed and the same agent ``rng`` (``common.agent_rng``).  Since a run of n
episodes replays the first n episodes of a longer run exactly, the checkpoints are
the successive estimates of one run.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import DemoError, agent_rng, checkpoints, format_error, make_env, rms_and_max

OPTIONS = ("impl", "method", "gamma", "episodes", "alpha", "seed", "step", "plot")
DEFAULTS = {"method": "all", "gamma": 0.9, "episodes": 1000, "alpha": 0.02, "seed": 0}
LIMITS = {"episodes": 1_000_000}
METHODS = ("dp", "mc", "td", "all")

#: The "exact" reference: the implementation's policy_evaluation with this tolerance.
EXACT_TOL = 1e-10
#: Sweeps of the DP view stop when no state changes by this much (policy_evaluation's default).
SWEEP_TOL = 1e-8
#: Give up on the sweep view after this many sweeps (gamma = 1 and a policy that never ends).
MAX_SWEEPS = 100_000
#: Sweeps that get a row in the table (plus the last one).
SHOWN_SWEEPS = (1, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)
#: Sweeps drawn as grids (the table shows the rest).
DRAWN_SWEEPS = (1, 2, 3)


def validate(args, error) -> None:
    if args.method not in METHODS:
        error(f"--method must be one of {', '.join(METHODS)}; got {args.method!r}")
    if args.gamma == 1.0:
        # The example has terminal states, so gamma = 1 is allowed by the model;
        # the policy reaches them with probability 1, so V_pi is finite.
        pass


def run(args, implementation, session) -> int:
    from course_rl.envs import policy_evaluation_example

    mdp, policy = policy_evaluation_example()
    try:
        mdp = mdp.with_gamma(args.gamma)
    except ValueError as problem:
        raise DemoError(f"--gamma {args.gamma}: {problem}") from None
    methods = ("dp", "mc", "td") if args.method == "all" else (args.method,)
    dp = implementation.module("dp")
    non_terminal = ~np.asarray(mdp.terminal)

    _print_header(session, mdp, policy, implementation, args)

    exact = np.asarray(dp.policy_evaluation(mdp, policy, tol=EXACT_TOL), dtype=float)
    results: dict[str, np.ndarray] = {}
    curves: dict[str, tuple[list[int], list[float]]] = {}
    labels: dict[str, str] = {}

    if "dp" in methods:
        V, sweeps, errors = _dp_sweeps(session, mdp, policy, dp, exact, non_terminal)
        results["dp"], curves["dp"] = V, (list(range(1, sweeps + 1)), errors)
        labels["dp"] = f"DP, {sweeps} sweeps"
    sampled = [m for m in methods if m in ("mc", "td")]
    if sampled:
        estimates, table_rows = _sampled(session, mdp, policy, implementation, sampled, exact, non_terminal, args)
        for method in sampled:
            points = [n for n, _ in estimates[method]]
            results[method] = estimates[method][-1][1]
            curves[method] = (points, [rms_and_max(V, exact, non_terminal)[0] for _, V in estimates[method]])
        labels["mc"] = f"MC, {args.episodes} episodes"
        labels["td"] = f"TD(0), {args.episodes} ep., alpha {args.alpha:g}"

    _print_comparison(session, mdp, exact, results, labels, non_terminal)
    if args.plot:
        _plot(args.plot, mdp, exact, results, labels, curves)
        session.print("", f"Wrote {args.plot}")
    return 0


# ---------------------------------------------------------------- printing
def _print_header(session, mdp, policy, implementation, args) -> None:
    most_likely = policy.max(axis=1)[~np.asarray(mdp.terminal)]
    if np.allclose(most_likely, most_likely[0]):
        arrow_note = f"arrow: the most likely action, pi = {most_likely[0]:.2g}"
        others = np.sort(policy[~np.asarray(mdp.terminal)], axis=1)[:, :-1]
        if np.allclose(others, others.flat[0]):
            arrow_note += f", each other action {others.flat[0]:.2g}"
    else:
        arrow_note = "arrow: the most likely action(s)"
    session.print(
        textviz.rule(f"Policy evaluation: the lecture's example, gamma = {args.gamma:g}"),
        f"Implementation: {implementation.describe()}  (choose with --impl solutions|exercises|DIR)",
        "",
    )
    legend = ["S start", "G goal  +1, ends", "H pit   -1, ends", "# wall",
              "slip: 0.8 as chosen,", "  0.1 to each side"]
    session.print(textviz.side_by_side([
        textviz.layout_grid(mdp, "The grid world"),
        textviz.policy_grid(mdp, policy, "The policy pi"),
        legend if mdp.name == "PolicyEvaluation-v0" else [],
    ], gap=6))
    session.print(f"({arrow_note})", "")


def _dp_sweeps(session, mdp, policy, dp, exact, non_terminal):
    """Sweeps V_{k+1} = backup(V_k) from V_0 = 0 until max |V_{k+1} - V_k| < SWEEP_TOL."""
    session.print(
        textviz.rule("DP: iterative policy evaluation, sweep by sweep"),
        "V_k+1(s) = sum_a pi(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V_k(s')],  V_0 = 0",
        "(each sweep: one call of your bellman_expectation_backup)",
        "",
    )
    width = max(textviz.number_width(exact), 5)
    V = np.zeros(mdp.n_states)
    errors: list[float] = []
    rows = []
    drawn = []
    for sweep in range(1, MAX_SWEEPS + 1):
        V_new = np.asarray(dp.bellman_expectation_backup(mdp, policy, V), dtype=float)
        if V_new.shape != (mdp.n_states,):
            raise DemoError(f"bellman_expectation_backup returned shape {V_new.shape}; expected ({mdp.n_states},)")
        change = float(np.max(np.abs(V_new - V)))
        rms, worst = rms_and_max(V_new, exact, non_terminal)
        errors.append(rms)
        V = V_new
        converged = change < SWEEP_TOL
        if sweep in SHOWN_SWEEPS or converged:
            rows.append([sweep, format_error(change), format_error(rms), format_error(worst)])
            if session.step:
                session.print(f"sweep {sweep}: max change {format_error(change)}, "
                              f"RMS error {format_error(rms)}, max error {format_error(worst)}")
                session.print(textviz.value_grid(mdp, V, width=width), "")
                session.pause("next sweep")
            elif sweep in DRAWN_SWEEPS:
                drawn.append(textviz.value_grid(mdp, V, f"V_{sweep}", width=width))
        if converged:
            break
    else:
        raise DemoError(f"the sweeps did not settle in {MAX_SWEEPS} (gamma = 1 and a policy that never ends?)")
    if drawn:
        session.print(textviz.side_by_side(drawn), "")
    session.print(textviz.table(["sweep", "max|V_k+1 - V_k|", "RMS error", "max error"], rows, "rrrr"))
    session.print(f"Converged after {sweep} sweeps (max change < {SWEEP_TOL:g}); "
                  f"errors against the exact V_pi.", "")
    return V, sweep, errors


def _sampled(session, mdp, policy, implementation, methods, exact, non_terminal, args):
    """MC and/or TD(0) estimates after 1, 3, 10, ... episodes (see the module docstring)."""
    names = {"mc": "MC (first-visit, sample averages)", "td": f"TD(0) (alpha {args.alpha:g})"}
    session.print(
        textviz.rule("From episodes: " + ", ".join(names[m] for m in methods)),
        "MC:  V(s_t) <- average of the returns R_>=t seen from s_t (first visits)" if "mc" in methods else "",
        "TD:  V(s) += alpha [r + gamma V(s') - V(s)]" if "td" in methods else "",
        f"(seed {args.seed}: env.reset(seed={args.seed}), rng = np.random.default_rng([{args.seed}, 1]))",
        "",
    )
    estimates: dict[str, list[tuple[int, np.ndarray]]] = {m: [] for m in methods}
    headers = ["episodes"]
    for m in methods:
        headers += [f"{m.upper()} RMS", f"{m.upper()} max"]
    rows = []
    for n in checkpoints(args.episodes):
        row = [n]
        for method in methods:
            env = make_env(mdp, mdp.name, args.seed)
            rng = agent_rng(args.seed)
            if method == "mc":
                V = implementation.module("mc").mc_policy_evaluation(env, policy, mdp.gamma, n, rng)
            else:
                V = implementation.module("td").td0_policy_evaluation(env, policy, mdp.gamma, args.alpha, n, rng)
            V = np.asarray(V, dtype=float)
            if V.shape != (mdp.n_states,):
                raise DemoError(f"the {method} estimate has shape {V.shape}; expected ({mdp.n_states},)")
            estimates[method].append((n, V))
            rms, worst = rms_and_max(V, exact, non_terminal)
            row += [format_error(rms), format_error(worst)]
        rows.append(row)
        if session.step:
            session.print(textviz.table(headers, [row], "r" * len(headers))[2 if len(rows) > 1 else 0:])
            session.pause("more episodes")
    if not session.step:
        session.print(textviz.table(headers, rows, "r" * len(headers)))
    session.print("")
    return estimates, rows


def _print_comparison(session, mdp, exact, results, labels, non_terminal) -> None:
    width = max([textviz.number_width(exact)] + [textviz.number_width(V) for V in results.values()] + [5])
    blocks = [textviz.value_grid(mdp, exact, f"exact (DP, tol {EXACT_TOL:g})", width=width)]
    for method, V in results.items():
        blocks.append(textviz.value_grid(mdp, V, labels[method], width=width))
    session.print(textviz.rule("V_pi side by side"), textviz.side_by_side(blocks), "")
    rows = []
    for method, V in results.items():
        rms, worst = rms_and_max(V, exact, non_terminal)
        rows.append([labels[method], format_error(rms), format_error(worst)])
    session.print(textviz.table(["method", "RMS error", "max error"], rows))
    session.print("(errors over the non-terminal states, against the exact column)")


def _plot(path, mdp, exact, results, labels, curves) -> None:
    from course_rl.demos.figures import policy_evaluation_figure

    policy_evaluation_figure(path, mdp, exact, results, labels, curves, f"exact (DP, tol {EXACT_TOL:g})")
