"""``course-rl demo shaping``: reward shaping on a long sparse corridor, with a potential and with a bad beacon.

Three Q-learning agents (the loaded implementation's ``q_learning.q_learning``,
epsilon 0.1, step size ``--alpha``, from Q = 0), each on its own rewards:

* sparse: the corridor's own reward, +1 at the goal (``LongCorridor-v0``);
* with a potential: the rewards of ``model_based.shape_rewards(mdp, Phi)``,
  r' = r + gamma Phi(s') - Phi(s) (Ng, Harada & Russell 1999: the optimal
  policy is unchanged), with Phi(s) = gamma^(d(s) - 1), d(s) the number of
  steps from s to the goal along the most likely moves (a guess of V*);
* with a beacon: ``BeaconCorridor-v0``, +0.1 each time the agent enters the
  middle cell, the lecture's "reward beacons on long narrow paths" paid on
  every visit, which is no potential and changes the optimal policy (circling
  the beacon is worth more than the goal).

Shown: per agent, the median over runs of the episodes until the goal is
first reached, the share of episodes that reach it (first and second half),
and the greedy path of run 1's Q (the implementation's ``epsilon_greedy(Q[s],
0, rng)``).  Whether an episode reached the goal is read from the env, which
the demo wraps (the goal is the only terminal state here).

``--env ID``: another episodic catalog model for the first two agents (the
potential from its goal states, the terminal states entered with a positive
reward); the beacon agent runs on the corridor only.  ``--step`` pauses after
each agent.  A part whose code is not written yet is left out in one line.
"""

from __future__ import annotations

import numpy as np

from course_rl import textviz
from course_rl.demos.common import (DemoError, agent_rng, episodic_mdp, fail, make_env, make_mdp,
                                    normalise_env_name, print_header)

DEMO = {"name": "shaping", "summary": "reward shaping: a potential vs a beacon, long corridor", "order": 115,
        "needs": ("q_learning", "model_based"), "small": ["--episodes", "5", "--runs", "1"], "first": "q_learning"}

OPTIONS = ("impl", "env", "episodes", "alpha", "runs", "seed", "step", "plot")
DEFAULTS = {"env": "LongCorridor-v0", "episodes": 60, "alpha": 0.5, "runs": 5, "seed": 0}
LIMITS = {"episodes": 5000, "runs": 200}
EPSILON = 0.1
CORRIDOR, BEACON = "LongCorridor-v0", "BeaconCorridor-v0"


def validate(args, error) -> None:
    mdp = episodic_mdp(args, error, "shaping", "it has no goal to shape the rewards towards")
    if not goal_states(mdp).any():
        error(f"demo shaping needs a goal (a terminal state entered with a positive reward); "
              f"{normalise_env_name(args.env)} has none")


def goal_states(mdp) -> np.ndarray:
    """The terminal states some transition enters with a positive expected reward."""
    P, R = np.asarray(mdp.P), np.asarray(mdp.R)
    entered = ((P > 0) & (R[:, :, None] > 0)).any(axis=(0, 1))
    return entered & np.asarray(mdp.terminal, dtype=bool)


def steps_to_goal(mdp) -> np.ndarray:
    """d(s): the fewest steps from s to a goal state along the most likely outcome of each action (inf if none)."""
    moves = np.argmax(np.asarray(mdp.P), axis=2)  # (S, A): the most likely next state
    d = np.where(goal_states(mdp), 0.0, np.inf)
    for _ in range(mdp.n_states):
        better = np.minimum(d, 1.0 + d[moves].min(axis=1))
        better[goal_states(mdp)] = 0.0
        if np.array_equal(better, d):
            break
        d = better
    return d


def potential(mdp) -> np.ndarray:
    """Phi(s) = gamma^(d(s) - 1): the value of walking straight to the goal (0 where no goal is reachable)."""
    d = steps_to_goal(mdp)
    with np.errstate(over="ignore"):
        phi = np.where(np.isfinite(d), mdp.gamma ** np.maximum(d - 1.0, 0.0), 0.0)
    return np.where(np.asarray(mdp.terminal, dtype=bool), 0.0, phi)


def _outcome_env(mdp, name, seed, goals):
    """The catalog's env for ``mdp`` (time limit of ``name``), recording per episode whether it ended in ``goals``."""
    import gymnasium as gym

    class Outcomes(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.reached: list[bool] = []

        def reset(self, **kwargs):
            self.reached.append(False)
            return self.env.reset(**kwargs)

        def step(self, action):
            s_next, r, terminated, truncated, info = self.env.step(action)
            if terminated and goals[int(s_next)]:
                self.reached[-1] = True
            return s_next, r, terminated, truncated, info

    env = Outcomes(make_env(mdp, name, seed))
    env.reached.clear()  # make_env's own reset(seed=...) is no episode of the agent
    return env


def first_success(reached: np.ndarray) -> float:
    hits = np.flatnonzero(reached)
    return float(hits[0] + 1) if len(hits) else float("inf")


def _learn(q_learning, mdp, name, args, run, goals):
    env = _outcome_env(mdp, name, args.seed + run, goals)
    result = q_learning.q_learning(env, mdp.gamma, args.alpha, EPSILON, args.episodes, agent_rng(args.seed + run))
    try:
        Q = np.asarray(result[0], dtype=float)
    except (TypeError, ValueError, IndexError):
        raise DemoError(f"q_learning returned {type(result).__name__}; expected (Q, episode_returns)") from None
    if Q.shape != (mdp.n_states, mdp.n_actions):
        raise DemoError(f"q_learning returned Q of shape {Q.shape}; expected ({mdp.n_states}, {mdp.n_actions})")
    reached = np.array(env.reached[:args.episodes], dtype=bool)
    return Q, reached


def greedy_path(q_learning, mdp, Q, seed) -> list[int]:
    """The states visited following the implementation's epsilon_greedy(Q[s], 0) and the most likely moves."""
    rng = np.random.default_rng([seed, 2])
    s, path = int(np.argmax(mdp.initial)), []
    for _ in range(mdp.n_states):
        path.append(s)
        if mdp.terminal[s]:
            break
        a = int(q_learning.epsilon_greedy(Q[s], 0.0, rng))
        s = int(np.argmax(mdp.P[s, a]))
        if s in path:
            path.append(s)
            break
    return path


def run(args, implementation, session) -> int:
    name = normalise_env_name(args.env)
    mdp = episodic_mdp(args, fail, "shaping", "it has no goal to shape the rewards towards")
    q_learning = implementation.module("q_learning")
    model_based = implementation.module("model_based")
    phi = potential(mdp)
    goals = goal_states(mdp)  # of the model's own rewards (shaping moves the reward of the last step)
    print_header(session, f"Reward shaping on {name}", implementation,
                 f"your q_learning, epsilon {EPSILON}, alpha {args.alpha:g}, gamma {mdp.gamma:g}, "
                 f"{args.episodes} episodes x {args.runs} runs",
                 "with a potential: r' = r + gamma Phi(s') - Phi(s), your shape_rewards,",
                 "  Phi(s) = gamma^(d(s) - 1), d(s) the steps from s to the goal",
                 *(["with a beacon: +0.1 on each entry into the middle cell (no potential)"]
                   if name == CORRIDOR else []))
    agents = {"sparse reward": lambda: mdp,
              "with a potential": lambda: _shaped(model_based, mdp, phi)}
    if name == CORRIDOR:
        agents["with a beacon"] = lambda: make_mdp(BEACON, None)
    results: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    for label, build in agents.items():
        with session.part(label):
            model = build()
            runs, first_Q = [], None
            for r in range(args.runs):
                session.progress(f"shaping: {label}, run {r + 1}/{args.runs}", phase=label)
                env_name = BEACON if label == "with a beacon" else name
                Q, reached = _learn(q_learning, model, env_name, args, r, goals)
                runs.append(reached)
                first_Q = Q if first_Q is None else first_Q
            results[label] = (np.array(runs), first_Q)
        if label in results and session.step:
            session.print(f"{label}: {results[label][0].mean():.0%} of the episodes reached the goal", "")
            session.pause("next agent")
    session.end_progress()
    if not results:
        return 0
    half = max(1, args.episodes // 2)
    rows = []
    for label, (reached, _) in results.items():
        firsts = [first_success(r) for r in reached]
        rows.append([label, f"{np.median(firsts):.0f}" if np.isfinite(np.median(firsts)) else f"> {args.episodes}",
                     f"{reached[:, :half].mean():.0%}", f"{reached[:, half:].mean():.0%}"])
    session.print("first goal: the episode that first reached the goal (median over runs);",
                  "then the share of episodes reaching it, in each half:",
                  textviz.table(["agent", "first goal", f"ep 1-{half}", f"ep {half + 1}-{args.episodes}"], rows,
                                "lrrr"), "")
    paths = {}
    with session.part("The greedy paths", "(they use your epsilon_greedy with epsilon 0)"):
        session.print("The greedy path of run 1's Q (your epsilon_greedy with epsilon 0):")
        for label, (_, Q) in results.items():
            model = make_mdp(BEACON, None) if label == "with a beacon" else mdp
            paths[label] = greedy_path(q_learning, model, Q, args.seed)
        for label, path in paths.items():
            session.print(f"  {label:<17} greedy path of run 1: {_path_verdict(mdp, path)}")
        session.print("")
    if args.plot:
        _figure(args.plot, mdp, results, paths)
        session.print(f"Wrote {args.plot}")
    return 0


def _path_verdict(mdp, path) -> str:
    """'29 moves, reaches the goal' or '1 move, loops at cell 0' (the path's last state is where it repeats)."""
    end = ("reaches the goal" if mdp.terminal[path[-1]] and len(set(path)) == len(path)
           else f"loops at cell {path[-1]}")
    moves = len(path) - 1
    return f"{moves} move{'' if moves == 1 else 's'}, {end}"


def _shaped(model_based, mdp, phi):
    shaped = model_based.shape_rewards(mdp, phi)
    R = np.asarray(getattr(shaped, "R", None), dtype=float) if hasattr(shaped, "R") else None
    if R is None or R.shape != (mdp.n_states, mdp.n_actions):
        raise DemoError("shape_rewards should return a TabularMDP with rewards R of shape (S, A)")
    return shaped


def _figure(path, mdp, results, paths) -> None:
    """The share of runs reaching the goal per episode, per agent; the greedy paths as arrows on the grid."""
    from course_rl import plotting
    from course_rl.demos import figures
    from course_rl.plotting import CurvePanel, PolicyPanel

    curves = {label: reached.astype(float) for label, (reached, _) in results.items()}
    panel = CurvePanel(curves, band="sem", xlabel="episode", ylabel="share of runs reaching the goal",
                       title="Episodes that reach the goal (band: ± 1 s.e. over runs)", legend="outside",
                       ylim=(-0.05, 1.05))
    grids = []
    if mdp.grid is not None:
        for label, states in paths.items():
            arrows = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
            for s, s_next in zip(states[:-1], states[1:]):
                a = int(np.argmax([mdp.P[s, b, s_next] for b in range(mdp.n_actions)]))
                arrows[s] = np.eye(mdp.n_actions)[a]
            grids.append(PolicyPanel(f"{label}: greedy path of run 1 ({_path_verdict(mdp, states)})", arrows,
                                     states=list(states[:-1])))
    figures.write(path, lambda p: plotting.multi_panel(mdp, grids, [panel],
                                                       title=f"Reward shaping on {mdp.name}", path=p))
