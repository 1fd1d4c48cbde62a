"""``course-rl demo exploration``: epsilon-greedy vs Boltzmann exploration on a Bernoulli bandit.

A 5-armed bandit as a one-step episodic MDP (``bandit_mdp``): from the start
state, arm a pays 1 with probability ``ARM_PROBABILITIES[a]`` (entering a
terminal "win" state) and 0 otherwise (a terminal "lose" state).  Each pull is
one episode: ``env.reset()``, an action chosen by the loaded implementation's
``epsilon_greedy(Q[start], epsilon, rng)`` or ``boltzmann(Q[start], beta, rng)``,
``env.step``, then its ``q_learning_update`` with ``terminated=True`` (so the
target is the reward alone: Q(a) += alpha (r - Q(a))).  Q starts at 0, so a
greedy agent sticks to the first arm that pays.  Shown: reward per pull and the
share of pulls of the best arm, averaged over runs.  ``--step`` pauses after each
rule (one batch of ``--runs`` runs).

No ``--env``: the question here is how each rule spreads its pulls over arms
whose payoffs it must learn; on a catalog MDP the comparison would mix in
credit assignment over many steps, and a bandit is not in the catalog.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import DemoError, agent_rng, make_env
from course_rl.mdp import TabularMDP

OPTIONS = ("impl", "episodes", "alpha", "runs", "seed", "step", "plot")
#: Why there is no --env (the CLI's one-line refusal says it).
NO_ENV = ("it runs on its own 5-armed bandit, where each pull is a one-step episode and the share of pulls "
          "of the best arm measures exploration")
DEFAULTS = {"episodes": 500, "alpha": 0.1, "runs": 50, "seed": 0}
LIMITS = {"episodes": 100_000, "runs": 10_000}
ARM_PROBABILITIES = (0.3, 0.4, 0.5, 0.6, 0.8)
SETTINGS = (("epsilon_greedy", 0.0), ("epsilon_greedy", 0.01), ("epsilon_greedy", 0.1), ("epsilon_greedy", 0.3),
            ("boltzmann", 1.0), ("boltzmann", 5.0), ("boltzmann", 20.0))


def bandit_mdp(probabilities=ARM_PROBABILITIES) -> TabularMDP:
    """State 0 start; 1 win (terminal, entered with reward 1); 2 lose (terminal, reward 0)."""
    k = len(probabilities)
    P = np.zeros((3, k, 3))
    outcome = np.zeros((3, k, 3))
    for a, p in enumerate(probabilities):
        P[0, a, 1], P[0, a, 2] = p, 1 - p
        outcome[0, a, 1] = 1.0
    P[1, :, 1] = 1.0
    P[2, :, 2] = 1.0
    R = (P * outcome).sum(axis=2)
    return TabularMDP(P, R, 1.0, terminal=[False, True, True], initial=[1.0, 0.0, 0.0], outcome_rewards=outcome,
                      state_names=("start", "win", "lose"), action_names=tuple(f"arm {a}" for a in range(k)),
                      name="Bandit")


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
    mdp = bandit_mdp()
    q_learning = implementation.module("q_learning")
    best = int(np.argmax(ARM_PROBABILITIES))
    session.print(textviz.rule("Exploration: epsilon-greedy vs Boltzmann on a 5-armed Bernoulli bandit"),
                  f"Implementation: {implementation.describe()}",
                  "arms pay 1 with p = " + ", ".join(f"{p:g}" for p in ARM_PROBABILITIES),
                  f"Q = 0 at first; Q(a) += alpha (r - Q(a)) with alpha {args.alpha:g};  "
                  f"{args.episodes} pulls x {args.runs} runs", "")
    rewards, optimal = {}, {}
    tail = max(1, args.episodes // 5)
    headers = ["rule", "mean reward", f"last {tail} pulls", f"best arm, last {tail}"]
    rows, failed = [], set()
    for index, (rule, parameter) in enumerate(SETTINGS):
        if rule in failed:  # not written (or failed): said once, at its first setting
            continue
        reward = np.zeros((args.runs, args.episodes))
        chose_best = np.zeros((args.runs, args.episodes))
        with session.part("epsilon-greedy" if rule == "epsilon_greedy" else "Boltzmann") as part:
            for r in range(args.runs):
                session.progress(f"exploration: {rule} {parameter:g}, run {r + 1}/{args.runs}", phase=index)
                env = make_env(mdp, None, args.seed + r)
                rng = agent_rng(args.seed + r)
                select = getattr(q_learning, rule)
                Q = np.zeros((mdp.n_states, mdp.n_actions))
                for t in range(args.episodes):
                    s, _ = env.reset()
                    a = _action(select(Q[s], parameter, rng), rule, mdp.n_actions)
                    s_next, r_t, terminated, _, _ = env.step(a)
                    q_learning.q_learning_update(Q, s, a, r_t, s_next, terminated, args.alpha, 1.0)
                    reward[r, t], chose_best[r, t] = r_t, a == best
        if not part.ok:
            failed.add(rule)
            continue
        key = f"{'epsilon' if rule == 'epsilon_greedy' else 'beta'} {parameter:g}"
        rewards[key], optimal[key] = reward, chose_best
        rows.append([key.ljust(len("epsilon 0.01")), f"{reward.mean():.3f}", f"{reward[:, -tail:].mean():.3f}",
                     f"{100 * chose_best[:, -tail:].mean():.0f}%"])
        if session.step:  # one batch: this rule's runs
            session.print(textviz.table(headers, rows[-1:], "lrrr")[0 if len(rows) == 1 else 2:])
            session.pause("next rule")
    session.end_progress()
    if not rows:
        return 0
    if not session.step:
        session.print(textviz.table(headers, rows, "lrrr"))
    session.print("", f"(the best arm pays {max(ARM_PROBABILITIES):g} per pull; a uniformly random choice "
                  f"{np.mean(ARM_PROBABILITIES):g})")
    if args.plot:
        from course_rl.demos import figures
        figures.exploration_figure(args.plot, rewards, optimal, window=max(1, args.episodes // 25), runs=args.runs)
        session.print(f"Wrote {args.plot}")
    return 0
