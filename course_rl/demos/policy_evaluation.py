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
  the returns R_>=t (both beyond the lecture, whose MC updates every visit with a
  constant step alpha; the exercise's defaults, and the lowest-variance choice here);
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

Checkpoints: without ``--step`` the DP table has a row at sweeps 1, 2, 3, 5,
10, 20, 50, 100, ... (``SHOWN_SWEEPS``) and the last, and sweeps 1-3 are drawn;
MC and TD are tabulated after 1, 3, 10, 30, ... episodes and ``--episodes``.
``--step`` draws *every* sweep and pauses after it, then pauses after each
MC/TD checkpoint.

Each method is a part of its own (``common.Part``): with DP and TD written
and MC not, DP and TD are shown, MC is one line saying it is not implemented
yet, and the comparison and the plot hold DP and TD.  Without the
implementation's ``policy_evaluation`` (nor ``exact_policy_evaluation``) there
is no exact V_pi: the estimates are shown without errors.
"""

from __future__ import annotations

import textwrap

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, check_catalog_mdp, checkpoints, episodes_end_surely, fail,
                                    format_error, make_env, normalise_env_name, plural, print_header, rms_and_max,
                                    share_cut_by_time_limit, sweeps_to_converge, time_limit)

#: How the demo list and the project's tests know this demo (read with ast by course_rl.demos.cli):
#: the exercise modules it calls, a quick run for tests and the first function its stub run names.
DEMO = {
    "name": "policy-evaluation",
    "summary": "V_pi by DP, MC and TD(0), the lecture's example (reconstructed)",
    "order": 10,
    "needs": ("dp", "mc", "td"),
    "small": ["--episodes", "30"],
    "first": None,
}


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
#: (cliff walking under the uniform policy with gamma 1: about 160,000 at tol 1e-10, 133,000 at
#: policy_evaluation's default 1e-8).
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
        error(f"V_pi of {_policy_name(name)} on {name} with gamma {mdp.gamma:g} takes about "
              f"{round(needed, -3):,.0f} sweeps to converge; give a smaller --gamma (e.g. 0.99)")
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

    # Each part runs on its own: a method not written yet is one line, the others still show.
    exact, exact_label = None, EXACT_LABEL
    with session.part("Exact V_pi", "(the errors of the methods are measured against it: below, only estimates)"):
        exact, exact_label = _exact(dp, mdp, policy)
    # Without the exact values the grids pick their own decimals.
    decimals = textviz.fitting_decimals(mdp, exact) if exact is not None else None
    results: dict[str, np.ndarray] = {}
    curves: dict[str, tuple[list[int], list[float]]] = {}
    labels: dict[str, str] = {}

    if "dp" in methods:
        with session.part("DP"):
            V, sweeps, errors = _dp_sweeps(session, mdp, policy, dp, exact, non_terminal, decimals)
            results["dp"] = V
            labels["dp"] = f"DP, {sweeps} sweeps"
            if exact is not None:
                curves["dp"] = (list(range(1, sweeps + 1)), errors)
    sampled = [m for m in methods if m in ("mc", "td")]
    if sampled:
        estimates = _sampled(session, mdp, policy, implementation, sampled, exact, non_terminal, args)
        for method, points in estimates.items():
            # The last estimate it gave (fewer episodes if it failed at a later checkpoint).
            n, results[method] = points[-1]
            labels[method] = (f"MC, {plural(n, 'episode')}" if method == "mc"
                              else f"TD(0), {n} ep., alpha {args.alpha:g}")
            if exact is not None:
                curves[method] = ([n for n, _ in points], [rms_and_max(V, exact, non_terminal)[0] for _, V in points])

    if exact is not None or results:
        _print_comparison(session, mdp, exact, exact_label, results, labels, non_terminal)
    if args.plot and (exact is not None or results):
        _plot(args.plot, mdp, exact, exact_label, results, labels, curves)
        session.print("", f"Wrote {args.plot}")
    return 0


EXACT_LABEL = f"exact (DP, tol {EXACT_TOL:g})"


def _exact(dp, mdp, policy):
    """(V_pi, label) from the implementation: its policy_evaluation (tol 1e-10), else its exact_policy_evaluation."""
    from course_rl.impl import NotImplementedYet

    try:
        V, label = dp.policy_evaluation(mdp, policy, tol=EXACT_TOL), EXACT_LABEL
    except NotImplementedYet as first:
        try:
            V, label = dp.exact_policy_evaluation(mdp, policy), "exact (your exact_policy_evaluation)"
        except NotImplementedYet:
            raise first from None
    V = np.asarray(V, dtype=float)
    if V.shape != (mdp.n_states,):
        raise DemoError(f"policy_evaluation returned shape {V.shape}; expected ({mdp.n_states},)")
    return V, label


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
    """Sweeps V_{k+1} = backup(V_k) from V_0 = 0 until max |V_{k+1} - V_k| < SWEEP_TOL.

    The table has a row at the sweeps in SHOWN_SWEEPS and the last; the grids
    of DRAWN_SWEEPS are drawn.  With ``--step`` every sweep is shown (its
    grid and errors) and followed by a pause.  Without ``exact`` (the
    implementation's policy_evaluation not written yet) there are no error
    columns.
    """
    session.print(
        textviz.rule("DP: iterative policy evaluation, sweep by sweep"),
        "V_k+1(s) = sum_a pi(a|s) [r(s,a) + gamma sum_s' p(s'|s,a) V_k(s')],  V_0 = 0",
        "(each sweep: one call of your bellman_expectation_backup)",
        "",
    )
    width = max(textviz.number_width(exact, decimals), 5) if exact is not None else None
    V = np.zeros(mdp.n_states)
    errors: list[float] = []
    rows = []
    drawn = []
    for sweep in range(1, MAX_SWEEPS + 1):
        V_new = np.asarray(dp.bellman_expectation_backup(mdp, policy, V), dtype=float)
        if V_new.shape != (mdp.n_states,):
            raise DemoError(f"bellman_expectation_backup returned shape {V_new.shape}; expected ({mdp.n_states},)")
        change = float(np.max(np.abs(V_new - V)))
        V = V_new
        row = [sweep, format_error(change)]
        if exact is not None:
            rms, worst = rms_and_max(V_new, exact, non_terminal)
            errors.append(rms)
            row += [format_error(rms), format_error(worst)]
        converged = change < SWEEP_TOL
        if sweep in SHOWN_SWEEPS or converged:
            rows.append(row)
        if session.step:  # every sweep, then a pause
            errors_text = (f", RMS error {row[2]}, max error {row[3]}" if exact is not None else "")
            session.print(f"sweep {sweep}: max change {row[1]}{errors_text}",
                          textviz.value_grid(mdp, V, decimals=decimals, width=width), "")
            session.pause("next sweep")
        elif sweep in DRAWN_SWEEPS:
            drawn.append(textviz.value_grid(mdp, V, f"V_{sweep}", decimals=decimals, width=width))
        if converged:
            break
    else:
        raise DemoError(f"the sweeps did not settle in {MAX_SWEEPS}: with gamma = 1, a policy that can go on for ever "
                        "(infinite value), or one that ends too rarely")
    if drawn:
        session.print(textviz.side_by_side(drawn), "")
    headers = ["sweep", "max|V_k+1 - V_k|"] + (["RMS error", "max error"] if exact is not None else [])
    session.print(textviz.table(headers, rows, "r" * len(headers)))
    session.print(f"Converged after {sweep} sweeps (max change < {SWEEP_TOL:g})"
                  + ("; errors against the exact V_pi." if exact is not None else "."), "")
    return V, sweep, errors


def _sampled(session, mdp, policy, implementation, methods, exact, non_terminal, args):
    """MC and/or TD(0) estimates after 1, 3, 10, ... episodes (see the module docstring).

    Returns ``{method: [(episodes, V), ...]}`` for the methods that gave at
    least one estimate.  A method whose code is not written (or fails) is
    left out in one line and the others go on; one that fails at a later
    checkpoint keeps its earlier estimates ("-" in the table after that).
    ``--step`` pauses after every checkpoint.
    """
    names = {"mc": "MC (first-visit, sample averages)", "td": f"TD(0) (alpha {args.alpha:g})"}
    titles = {"mc": "MC", "td": "TD(0)"}
    session.print(
        textviz.rule("From episodes: " + ", ".join(names[m] for m in methods)),
        *(["MC:  V(s_t) <- average of the returns R_>=t seen from s_t (first visits;",
            "     beyond the lecture, whose MC steps by a constant alpha at every visit)"] if "mc" in methods else []),
        "TD:  V(s) += alpha [r + gamma V(s') - V(s)]" if "td" in methods else "",
        f"(seed {args.seed}: env.reset(seed={args.seed}), rng = np.random.default_rng([{args.seed}, 1]))",
        "",
    )
    estimates: dict[str, list[tuple[int, np.ndarray]]] = {m: [] for m in methods}
    alive = list(methods)
    columns: list[str] = []
    rows = []
    points = checkpoints(args.episodes)
    for index, n in enumerate(points):
        values: dict[str, np.ndarray] = {}
        for method in list(alive):
            session.progress(f"policy-evaluation: {method.upper()} with {n} episodes "
                             f"(checkpoint {index + 1}/{len(points)})", phase="sampled")
            with session.part(titles[method]) as part:
                values[method] = _estimate(implementation, method, mdp, policy, n, args)
            if not part.ok:
                alive.remove(method)
        if index == 0:
            columns = [m for m in methods if m in values]
            if not columns:
                return {}
            headers = ["episodes"] + [f"{m.upper()} {what}" for m in columns for what in ("RMS", "max")]
        for method, V in values.items():
            estimates[method].append((n, V))
        if exact is not None:
            row: list[int | str] = [n]
            for method in columns:
                row += (list(map(format_error, rms_and_max(values[method], exact, non_terminal)))
                        if method in values else ["-", "-"])
            rows.append(row)
        if session.step:
            if exact is not None:
                session.print(textviz.table(headers, [row], "r" * len(headers))[2 if len(rows) > 1 else 0:])
            else:  # no errors to tabulate: the estimates themselves
                session.print(textviz.side_by_side([textviz.value_grid(mdp, V, f"{titles[m]}, {plural(n, 'episode')}")
                                                    for m, V in values.items()]), "")
            session.pause("more episodes")
    if exact is not None:
        if not session.step:
            session.print(textviz.table(headers, rows, "r" * len(headers)))
        session.print("")
    return {m: points_ for m, points_ in estimates.items() if points_}


def _estimate(implementation, method, mdp, policy, n, args) -> np.ndarray:
    """The implementation's MC or TD(0) estimate after ``n`` episodes (env and rng seeded afresh)."""
    env = make_env(mdp, args.env, args.seed)
    rng = agent_rng(args.seed)
    if method == "mc":
        V = implementation.module("mc").mc_policy_evaluation(env, policy, mdp.gamma, n, rng)
    else:
        V = implementation.module("td").td0_policy_evaluation(env, policy, mdp.gamma, args.alpha, n, rng)
    V = np.asarray(V, dtype=float)
    if V.shape != (mdp.n_states,):
        function = "mc_policy_evaluation" if method == "mc" else "td0_policy_evaluation"
        raise DemoError(f"{function} returned shape {V.shape}; expected ({mdp.n_states},)")
    return V


def _print_comparison(session, mdp, exact, exact_label, results, labels, non_terminal) -> None:
    shown = ([exact] if exact is not None else []) + list(results.values())
    decimals = textviz.fitting_decimals(mdp, *shown)
    width = max([textviz.number_width(V, decimals) for V in shown] + [5])
    blocks = [textviz.value_grid(mdp, exact, exact_label, decimals=decimals, width=width)] if exact is not None else []
    for method, V in results.items():
        blocks.append(textviz.value_grid(mdp, V, labels[method], decimals=decimals, width=width))
    session.print(textviz.rule("V_pi side by side"), textviz.side_by_side(blocks), "")
    if exact is None or not results:
        return
    rows = []
    for method, V in results.items():
        rms, worst = rms_and_max(V, exact, non_terminal)
        rows.append([labels[method], format_error(rms), format_error(worst)])
    session.print(textviz.table(["method", "RMS error", "max error"], rows))
    session.print("(errors over the non-terminal states, against the exact column)")


def _plot(path, mdp, exact, exact_label, results, labels, curves) -> None:
    _figure(path, mdp, exact, results, labels, curves, exact_label)


def _figure(path, mdp, exact, results, labels, curves, exact_label: str) -> None:
    """Top: value heatmaps (exact and each method); bottom: error against sweeps / episodes.

    ``curves[method] = (x, RMS errors)``: sweeps for ``"dp"``, episodes for ``"mc"``/``"td"``.
    ``exact`` may be None (the implementation's policy_evaluation not written):
    then the estimates alone, and no error curves.
    """
    from course_rl import plotting
    from course_rl.demos.figures import write
    from course_rl.plotting import CurvePanel, ValuePanel

    grids = ([ValuePanel(exact_label, exact)] if exact is not None else []) + \
        [ValuePanel(labels[m], V) for m, V in results.items()]
    below = []
    if "dp" in curves:
        sweeps, errors = curves["dp"]
        below.append(CurvePanel({"DP": errors}, x=sweeps, xlabel="sweep k", ylabel="RMS error of V_k",
                                title="DP: error against sweeps", logy=True, marker=".", legend="none"))
    sampled = [m for m in ("mc", "td") if m in curves]
    if sampled:
        episodes = curves[sampled[0]][0]
        below.append(CurvePanel({labels[m]: curves[m][1] for m in sampled}, x=episodes, xlabel="episodes",
                                ylabel="RMS error", title="From episodes: error against episodes",
                                logx=True, logy=True, marker="o"))
    write(path, lambda p: plotting.multi_panel(
        mdp, grids, below, title=f"Policy evaluation on {mdp.name}, gamma {mdp.gamma:g}: V_pi(s)", path=p))
