"""Benchmark: solutions/dp.py vs mdptoolbox-hiive at equal accuracy, same MDPs, same run.

    /work/venv/bin/pip install mdptoolbox-hiive      # the optional `bench` extra
    python benchmarks/bench_dp.py [--repeats 5] [--accuracy 1e-6]

MDPs: FrozenLake 8x8 (the catalog's FrozenLake8x8-v0, gamma 0.99) and a 30x30
slippery grid world with pits (900 states, gamma 0.99, built below with a fixed
seed).

Why "equal accuracy": the two libraries stop on different criteria.  Ours
stops when a sweep changes no state by ``tol``; mdptoolbox's ValueIteration
stops when the *span* of the change is below epsilon (1 - gamma) / gamma and,
for gamma < 1, also caps its iterations by an a-priori bound computed at
construction, so with its defaults it stops early by design.  So, for each
implementation, the benchmark picks the loosest stopping parameter on a grid
10^-1 .. 10^-14 whose result is within ``--accuracy`` (max-norm) of the exact
answer, and times that run (best of ``--repeats``).  For mdptoolbox's value
iteration the a-priori iteration cap is lifted (``max_iter`` set to 10^7 after
construction) so that it can reach the accuracy at all; its result with the
defaults is printed too.

Exact answers: V* from policy iteration with exact (linear-solve) evaluation,
checked by the Bellman optimality residual; V_pi of a fixed random
deterministic policy by ``np.linalg.solve``.

Printed: seconds per call, the ratio toolbox / ours (> 1: ours is faster),
the stopping parameter each needed, and the agreement (max |V_ours - V_tb|,
fraction of states whose greedy actions agree up to ties).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from course_rl.envs import gridworld_from_ascii, make_mdp
from course_rl.impl import load_module

TOLERANCES = [10.0 ** -k for k in range(1, 15)]


def grid_30x30(seed: int = 0):
    """A 30x30 map: start top left, goal bottom right, ~8% pits, slip 0.2, -0.01 per step."""
    rng = np.random.default_rng(seed)
    cells = np.where(rng.random((30, 30)) < 0.08, "H", ".")
    cells[0, 0], cells[-1, -1] = "S", "G"
    cells[0, 1] = cells[1, 0] = cells[-1, -2] = cells[-2, -1] = "."
    text = "\n".join("".join(row) for row in cells)
    return gridworld_from_ascii(text, slip=0.2, step_reward=-0.01, goal_reward=1.0, pit_reward=-1.0, gamma=0.99,
                                name="Grid30x30")


def best_time(function, repeats):
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def loosest(run, truth, accuracy):
    """The loosest tolerance on the grid whose result is within `accuracy` of `truth`: (tol, result)."""
    for tol in TOLERANCES:
        result = run(tol)
        if np.max(np.abs(np.asarray(result[0] if isinstance(result, tuple) else result) - truth)) <= accuracy:
            return tol, result
    raise RuntimeError("no tolerance on the grid reaches the accuracy")


def greedy_agreement(mdp, dp, V_a, V_b, atol=1e-6):
    """Fraction of states where each greedy action (from V_a) is also greedy (within atol) for V_b."""
    Q_a, Q_b = dp.q_from_v(mdp, V_a), dp.q_from_v(mdp, V_b)
    a = np.argmax(Q_a, axis=1)
    return float(np.mean(Q_b[np.arange(mdp.n_states), a] >= Q_b.max(axis=1) - atol))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--accuracy", type=float, default=1e-6)
    args = parser.parse_args(argv)
    try:
        import hiive.mdptoolbox.mdp as toolbox
    except ImportError as error:
        print(f"bench_dp: mdptoolbox-hiive is not installed ({error}); pip install mdptoolbox-hiive", file=sys.stderr)
        return 2
    dp = load_module("solutions", "dp")
    print(f"numpy {np.__version__}; accuracy target max|V - exact| <= {args.accuracy:g}; best of {args.repeats}\n")
    header = f"{'MDP':<18}{'algorithm':<20}{'ours s':>10}{'toolbox s':>11}{'ratio':>8}  {'our tol':>8} {'tb eps':>8}  agreement"
    print(header)
    print("-" * len(header))
    for mdp in (make_mdp("FrozenLake8x8-v0"), grid_30x30()):
        S, A, gamma = mdp.n_states, mdp.n_actions, mdp.gamma
        P_tb = np.ascontiguousarray(mdp.P.transpose(1, 0, 2))  # toolbox layout (A, S, S)
        R_tb = np.array(mdp.R)                                 # (S, A)

        # ---- exact answers
        V_star, _ = dp.policy_iteration(mdp)
        residual = np.max(np.abs(dp.q_from_v(mdp, V_star).max(axis=1) - V_star))
        assert residual < 1e-10, residual
        actions = np.random.default_rng(1).integers(A, size=S)
        policy = np.eye(A)[actions]
        V_pi = dp.exact_policy_evaluation(mdp, policy)

        # ---- value iteration
        def ours_vi(tol):
            return dp.value_iteration(mdp, tol=tol)

        def toolbox_vi(eps, lift_cap=True):
            vi = toolbox.ValueIteration(P_tb, R_tb, gamma, epsilon=eps, skip_check=True)
            if lift_cap:
                vi.max_iter = 10 ** 7
            vi.run()
            return np.array(vi.V), np.array(vi.policy)

        tol_ours, (V_ours, _) = loosest(ours_vi, V_star, args.accuracy)
        eps_tb, (V_tb, _) = loosest(toolbox_vi, V_star, args.accuracy)
        t_ours, _ = best_time(lambda: ours_vi(tol_ours), args.repeats)
        t_tb, _ = best_time(lambda: toolbox_vi(eps_tb), args.repeats)
        agreement = f"max|dV| {np.max(np.abs(V_ours - V_tb)):.1e}, greedy {greedy_agreement(mdp, dp, V_ours, V_tb):.0%}"
        print(f"{mdp.name:<18}{'value_iteration':<20}{t_ours:>10.4f}{t_tb:>11.4f}{t_tb / t_ours:>8.2f}  "
              f"{tol_ours:>8.0e} {eps_tb:>8.0e}  {agreement}")
        V_default, _ = toolbox_vi(0.01, lift_cap=False)
        V_ours_default, _ = dp.value_iteration(mdp)
        print(f"{'':<18}{'  (defaults)':<20} ours tol 1e-8: error {np.max(np.abs(V_ours_default - V_star)):.1e}; "
              f"toolbox epsilon 0.01 as designed: error {np.max(np.abs(V_default - V_star)):.1e}")

        # ---- policy evaluation (a fixed random deterministic policy)
        def ours_pe(tol):
            return dp.policy_evaluation(mdp, policy, tol=tol)

        def toolbox_pe(eps):
            pi = toolbox.PolicyIteration(P_tb, R_tb, gamma, policy0=actions, skip_check=True)
            V, _, _ = pi._evalPolicyIterative(0, eps, 10 ** 7)  # its iterative evaluation (no public API)
            return np.array(V)

        tol_ours, V_ours = loosest(ours_pe, V_pi, args.accuracy)
        eps_tb, V_tb = loosest(toolbox_pe, V_pi, args.accuracy)
        t_ours, _ = best_time(lambda: ours_pe(tol_ours), args.repeats)
        t_tb, _ = best_time(lambda: toolbox_pe(eps_tb), args.repeats)
        print(f"{'':<18}{'policy_evaluation':<20}{t_ours:>10.4f}{t_tb:>11.4f}{t_tb / t_ours:>8.2f}  "
              f"{tol_ours:>8.0e} {eps_tb:>8.0e}  max|dV| {np.max(np.abs(V_ours - V_tb)):.1e}")

        # ---- exact evaluation by linear solve (both libraries have one)
        def toolbox_exact():
            pi = toolbox.PolicyIteration(P_tb, R_tb, gamma, policy0=actions, skip_check=True)
            pi._evalPolicyMatrix()
            return np.array(pi.V)

        t_ours, V_ours = best_time(lambda: dp.exact_policy_evaluation(mdp, policy), args.repeats)
        t_tb, V_tb = best_time(toolbox_exact, args.repeats)
        print(f"{'':<18}{'exact (linear)':<20}{t_ours:>10.4f}{t_tb:>11.4f}{t_tb / t_ours:>8.2f}  "
              f"{'-':>8} {'-':>8}  max|dV| {np.max(np.abs(V_ours - V_tb)):.1e}")
    print("\nratio = toolbox seconds / ours (> 1: the reference is faster). Toolbox times exclude its "
          "constructor's input checks (skip_check=True); ours include their validation.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
