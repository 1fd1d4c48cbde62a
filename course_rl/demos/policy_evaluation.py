"""``course-rl demo policy-evaluation``: a reconstruction of the lecture's example, V_pi three ways.

A reconstruction of the lecture's policy-evaluation example (the lecture's figure is
not in its text; ``course_rl.envs.policy_evaluation_example``, after Russell & Norvig's
4x3 world, gamma 0.9) and the fixed policy pi it evaluates.  Its value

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

``--env ID`` evaluates a policy on any catalog model instead: the example's own
policy on ``PolicyEvaluation-v0`` (the default), the uniform random policy
pi(a|s) = 1/A elsewhere, with the model's own discount unless ``--gamma`` is
given.  Refused in one line: gamma = 1 when some episodes under pi never end
(V_pi is not finite).  Monte Carlo needs episodes that end: where they need not
(e.g. ``Gridworld5x5-v0``, no terminal states) ``--method mc`` is refused and
``all`` leaves MC out, saying why; where the time limit cuts more than 1% of
the episodes, a note says that MC's returns are truncated (biased).
"""

from __future__ import annotations

import textwrap

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, check_catalog_mdp, checkpoints, episodes_end_surely, fail,
                                    format_error, make_env, normalise_env_name, print_header, rms_and_max,
                                    share_cut_by_time_limit, sweeps_to_converge, time_limit)

OPTIONS = ("impl", "env", "method", "gamma", "episodes", "alpha", "seed", "step", "plot")
#: gamma None: the model's own (0.9 for the reconstruction of the lecture's example).
DEFAULTS = {"env": "PolicyEvaluation-v0", "method": "all", "gamma": None, "episodes": 1000, "alpha": 0.02, "seed": 0}
EXAMPLE = "PolicyEvaluation-v0"
#: Above this share of episodes cut by the time limit, a note says MC's returns are truncated.
TRUNCATION_NOTE = 0.01
LIMITS = {"episodes": 1_000_000}
METHODS = ("dp", "mc", "td", "all")

#: The "exact" reference: the implementation's policy_evaluation with this tolerance.
EXACT_TOL = 1e-10
#: Sweeps of the DP view stop when no state changes by this much (policy_evaluation's default).
SWEEP_TOL = 1e-8
#: Give up on the sweep view after this many sweeps (gamma = 1 and a policy that never ends).
MAX_SWEEPS = 100_000
#: Refuse a model and policy whose sweeps would take longer than this to reach EXACT_TOL
#: (cliff walking under the uniform policy with gamma 1 needs ~150,000).
MAX_SWEEPS_ESTIMATE = 20_000
#: Sweeps that get a row in the table (plus the last one).
SHOWN_SWEEPS = (1, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)
#: Sweeps drawn as grids (the table shows the rest).
DRAWN_SWEEPS = (1, 2, 3)


def problem(args, error):
    """(mdp, policy, methods, notes) for the options, or a one-line usage error via ``error``."""
    if args.method not in METHODS:
        error(f"--method must be one of {', '.join(METHODS)}; got {args.method!r}")
    name = normalise_env_name(args.env)
    if name == EXAMPLE:
        from course_rl.envs import policy_evaluation_example

        example, policy = policy_evaluation_example()
        try:
            mdp = example if args.gamma is None else example.with_gamma(args.gamma)
        except ValueError as problem:
            error(f"--gamma {args.gamma:g} on {name}: {problem}")
    else:
        from course_rl.policies import uniform_random

        mdp = check_catalog_mdp(args, error)
        policy = uniform_random(mdp.n_states, mdp.n_actions)
    ends = episodes_end_surely(mdp, policy)
    if mdp.gamma == 1.0 and not ends:
        error(f"with gamma 1, V_pi on {name} is not finite: under {_policy_name(name)} some episodes never end "
              "(give --gamma below 1)")
    needed = sweeps_to_converge(mdp, policy, EXACT_TOL)
    if needed > MAX_SWEEPS_ESTIMATE:
        error(f"V_pi of {_policy_name(name)} on {name} with gamma {mdp.gamma:g} takes about {needed:,.0f} sweeps "
              "to converge; give a smaller --gamma (e.g. 0.99)")
    methods: tuple[str, ...] = ("dp", "mc", "td") if args.method == "all" else (args.method,)
    notes = []
    if "mc" in methods and not ends:
        why = (f"under {_policy_name(name)} some episodes on {name} never end"
               + (" (it has no terminal states)" if not np.any(mdp.terminal) else "")
               + ", so a Monte Carlo return would be cut by the time limit")
        if args.method == "mc":
            error(f"--method mc needs episodes that end: {why}; try --method td")
        methods = tuple(m for m in methods if m != "mc")
        notes.append(f"MC left out: {why}.")
    elif "mc" in methods:
        cut = share_cut_by_time_limit(mdp, policy, time_limit(name))
        if cut > TRUNCATION_NOTE:
            notes.append(f"Note: the time limit ({time_limit(name)} steps) cuts {cut:.0%} of the episodes; "
                         "their MC returns are truncated sums (biased low in size).")
    return mdp, policy, methods, notes


def _policy_name(name: str) -> str:
    return "the example's policy" if name == EXAMPLE else "the uniform random policy"


def validate(args, error) -> None:
    problem(args, error)


def run(args, implementation, session) -> int:
    mdp, policy, methods, notes = problem(args, fail)
    dp = implementation.module("dp")
    non_terminal = ~np.asarray(mdp.terminal)

    _print_header(session, mdp, policy, implementation, args)
    if notes:
        session.print(*[textwrap.fill(note, textviz.WIDTH) for note in notes], "")

    exact = np.asarray(dp.policy_evaluation(mdp, policy, tol=EXACT_TOL), dtype=float)
    decimals = textviz.fitting_decimals(mdp, exact)
    results: dict[str, np.ndarray] = {}
    curves: dict[str, tuple[list[int], list[float]]] = {}
    labels: dict[str, str] = {}

    if "dp" in methods:
        V, sweeps, errors = _dp_sweeps(session, mdp, policy, dp, exact, non_terminal, decimals)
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
    live = ~np.asarray(mdp.terminal)
    most_likely = policy.max(axis=1)[live]
    others = np.sort(policy[live], axis=1)[:, :-1]
    if np.allclose(policy[live], 1.0 / mdp.n_actions):
        arrow_note = f"*: every action equally likely, pi(a|s) = 1/{mdp.n_actions}"
    elif np.allclose(most_likely, most_likely[0]):
        arrow_note = f"arrow: the most likely action, pi = {most_likely[0]:.2g}"
        if np.allclose(others, others.flat[0]):
            arrow_note += f", each other action {others.flat[0]:.2g}"
    else:
        arrow_note = "arrow: the most likely action(s)"
    example = mdp.name == EXAMPLE
    title = (f"Policy evaluation: a reconstruction of the lecture's example, gamma = {mdp.gamma:g}" if example
             else f"Policy evaluation on {mdp.name}, gamma = {mdp.gamma:g}")
    print_header(session, title, implementation, "(choose the code with --impl solutions|exercises|DIR, "
                 "the model with --env)")
    legend = ["S start", "G goal  +1, ends", "H pit   -1, ends", "# wall",
              "slip: 0.8 as chosen,", "  0.1 to each side"]
    session.print(textviz.side_by_side([
        textviz.layout_grid(mdp, "The grid world" if mdp.grid is not None else "The states"),
        textviz.policy_grid(mdp, policy, "The policy pi" if example else "pi: uniform random"),
        legend if example else [],
    ], gap=6))
    if mdp.grid is None:  # a row of states whose names do not fit a cell
        names = ", ".join(mdp.state_names)
        session.print(textwrap.fill(f"States, left to right: {names}", textviz.WIDTH))
    session.print(f"({arrow_note})", "")


def _dp_sweeps(session, mdp, policy, dp, exact, non_terminal, decimals):
    """Sweeps V_{k+1} = backup(V_k) from V_0 = 0 until max |V_{k+1} - V_k| < SWEEP_TOL."""
    session.print(
        textviz.rule("DP: iterative policy evaluation, sweep by sweep"),
        "V_k+1(s) = sum_a pi(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V_k(s')],  V_0 = 0",
        "(each sweep: one call of your bellman_expectation_backup)",
        "",
    )
    width = max(textviz.number_width(exact, decimals), 5)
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
                session.print(textviz.value_grid(mdp, V, decimals=decimals, width=width), "")
                session.pause("next sweep")
            elif sweep in DRAWN_SWEEPS:
                drawn.append(textviz.value_grid(mdp, V, f"V_{sweep}", decimals=decimals, width=width))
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
    points = checkpoints(args.episodes)
    for index, n in enumerate(points):
        row: list[int | str] = [n]
        for method in methods:
            session.progress(f"policy-evaluation: {method.upper()} with {n} episodes "
                             f"(checkpoint {index + 1}/{len(points)})", phase="sampled")
            env = make_env(mdp, args.env, args.seed)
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
    decimals = textviz.fitting_decimals(mdp, exact, *results.values())
    width = max([textviz.number_width(V, decimals) for V in [exact, *results.values()]] + [5])
    blocks = [textviz.value_grid(mdp, exact, f"exact (DP, tol {EXACT_TOL:g})", decimals=decimals, width=width)]
    for method, V in results.items():
        blocks.append(textviz.value_grid(mdp, V, labels[method], decimals=decimals, width=width))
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
