"""World models: a learned model of the MDP, Dyna-Q, and reward shaping.

Conventions
-----------
* A *transition* is a tuple ``(s, a, r, s_next, terminated)``: the agent was
  in s, took a, received r and landed in s_next; ``terminated`` says that
  s_next is terminal (the episode ended there, not by a time limit).
* ``mdp`` is a ``course_rl.TabularMDP``: ``mdp.P[s, a, s'] = p(s'|s, a)``
  (S, A, S), ``mdp.R[s, a] = r(s, a)`` (S, A), ``mdp.gamma``, ``mdp.terminal``
  (S,) bool.  A terminal state is absorbing with zero reward.
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces (ours, or Gymnasium's FrozenLake-v1 / CliffWalking-v1 unchanged).
  The caller seeds it once; every episode here starts with a plain
  ``env.reset()``.  ``rng`` is a ``numpy.random.Generator``, the agent's only
  randomness.  Bootstrap on truncation, never on termination (as in
  q_learning).  ``episode_returns[i]`` is the undiscounted sum of the rewards
  of episode i.

The math (the lecture's "Dreamer" and "The interface of a world model")
-----------------------------------------------------------------------
A world model is what we need to *run RL in imagination*: "we really only
need the rewards and transitions".  In a table that is an estimate p^(s'|s,a)
and r^(s,a), and the simplest one counts.  With N(s,a,s') the number of
transitions s --a--> s' seen and N(s,a) = sum_s' N(s,a,s'),

    p^(s'|s,a) = N(s,a,s') / N(s,a),      r^(s,a) = (1 / N(s,a)) sum of the rewards seen after (s, a),

the maximum-likelihood model.  Each row is an average of N(s,a) independent
samples, so it converges to the truth: |p^(s'|s,a) - p(s'|s,a)| and
|r^(s,a) - r(s,a)| shrink like 1/sqrt(N(s,a)) (Hoeffding), and on a model
whose every pair was tried often enough, value iteration finds the world's
optimal policy.  A pair never tried has no data: the model says it stays in s
with reward 0.  That is not the truth but the agent's ignorance, and it is
part of the model: a planner run on it treats an untried action as standing
still for nothing (optimistic where rewards are negative, pessimistic where
they are positive).  A state seen as terminal (some transition entered it
with ``terminated``) is terminal in the model: absorbing with zero reward.

Dyna-Q (Sutton & Barto, section 8.2) keeps imagination and interaction
matched the simplest way: it interleaves them.  After each real step
(s, a, r, s') it makes the Q-learning update on it, remembers the outcome
Model(s, a) = (r, s', terminated) (the last one seen: the book's model of a
deterministic world), then makes ``planning_steps`` more Q-learning updates
on imagined steps: a previously observed state s~ uniformly at random, an
action a~ uniformly at random among those already taken in s~, and the
remembered outcome (r~, s~') = Model(s~, a~):

    Q(s~,a~) <- Q(s~,a~) + alpha (r~ + gamma max_a' Q(s~',a') - Q(s~,a~))      (r~ alone if terminated).

With ``planning_steps = 0`` it is Q-learning; with n planning steps each
real step is reused about n times, so the value of reaching the goal
spreads back along the path in a few episodes instead of one step per
episode (Figure 8.2).

Reward shaping (the lecture's "Reward shaping"; Ng, Harada & Russell, 1999).
A sparse reward is easy to state and hard to learn from; a shaping reward
helps exploration, and a *potential-based* one cannot change what is
optimal.  For a potential Phi(s) over the states (Phi = 0 on terminal
states),

    r'(s,a,s') = r(s,a,s') + gamma Phi(s') - Phi(s),
    r'(s,a)    = r(s,a) + gamma sum_s' p(s'|s,a) Phi(s') - Phi(s)      (its expectation).

Along any episode the added terms telescope, sum_t gamma^t (gamma Phi(s_t+1)
- Phi(s_t)) = -Phi(s_0) (the episode ends in a terminal state, or gamma^t
Phi -> 0), so for every policy V'_pi(s) = V_pi(s) - Phi(s) and
Q'_pi(s,a) = Q_pi(s,a) - Phi(s): each state's actions move by the same
amount, and the optimal policies are the same.  A reward added for *being*
somewhere (a "beacon") is no such difference and can change them: the agent
may learn to circle the beacon.

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np

from course_rl import TabularMDP
from course_rl.env import discrete_sizes


def _count(value, label: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{label} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _transition_arrays(transitions, n_states: int, n_actions: int):
    """The transitions as arrays (s, a, r, s_next, terminated), or a one-line ValueError naming the bad one."""
    rows = list(transitions)
    s, a, s_next = (np.zeros(len(rows), dtype=int) for _ in range(3))
    r, terminated = np.zeros(len(rows)), np.zeros(len(rows), dtype=bool)
    for i, row in enumerate(rows):
        try:
            s_i, a_i, r_i, s2_i, t_i = row
            s[i], a[i], r[i], s_next[i], terminated[i] = int(s_i), int(a_i), float(r_i), int(s2_i), bool(t_i)
        except (TypeError, ValueError):
            raise ValueError(f"transition {i} must be (s, a, r, s_next, terminated) with numbers; got {row!r}") \
                from None
        if not (0 <= s[i] < n_states and 0 <= s_next[i] < n_states and 0 <= a[i] < n_actions
                and np.isfinite(r[i])):
            raise ValueError(f"transition {i} = {row!r} is outside the spaces (S={n_states}, A={n_actions}) "
                             f"or has a reward that is not finite")
    return s, a, r, s_next, terminated


def estimate_model(transitions, n_states, n_actions, gamma):
    """The maximum-likelihood model of the transitions seen, as a ``TabularMDP``.

        p^(s'|s,a) = N(s,a,s') / N(s,a),     r^(s,a) = the mean of the rewards seen after (s, a).

    ``transitions``: a sequence of ``(s, a, r, s_next, terminated)``.  Every
    s_next seen with ``terminated`` True is terminal in the model (absorbing,
    reward 0, whatever was seen after it).  A pair (s, a) never tried stays
    in s with reward 0: the agent's ignorance is part of the model.  Gamma
    and the sizes are given; the start is the model's default (uniform over
    its non-terminal states).
    """
    n_states, n_actions = _count(n_states, "n_states", 1), _count(n_actions, "n_actions", 1)
    s, a, r, s_next, terminated = _transition_arrays(transitions, n_states, n_actions)
    ### BEGIN SOLUTION: count the outcomes of each pair and normalise them into probabilities, and average the
    ### rewards seen after each pair; traps: a pair never tried stays where it is for nothing, and a state
    ### entered with terminated is terminal (absorbing for nothing, whatever the data says after it)
    counts = np.zeros((n_states, n_actions, n_states))
    np.add.at(counts, (s, a, s_next), 1.0)
    reward_sums = np.zeros((n_states, n_actions))
    np.add.at(reward_sums, (s, a), r)
    tried = counts.sum(axis=2)
    P = np.zeros((n_states, n_actions, n_states))
    R = np.zeros((n_states, n_actions))
    seen = tried > 0
    P[seen] = counts[seen] / tried[seen][:, None]
    R[seen] = reward_sums[seen] / tried[seen]
    for state in range(n_states):  # the ignorance: an untried action stays in s for nothing
        P[state, ~seen[state], state] = 1.0
    is_terminal = np.zeros(n_states, dtype=bool)
    is_terminal[s_next[terminated]] = True
    P[is_terminal] = 0.0
    P[is_terminal, :, is_terminal] = 1.0
    R[is_terminal] = 0.0
    return TabularMDP(P, R, gamma, is_terminal, name="estimated model")
    ### END SOLUTION


def dyna_q(env, gamma, alpha, epsilon, num_episodes, planning_steps, rng):
    """Sutton & Barto's tabular Dyna-Q: ``(Q, episode_returns)``; ``planning_steps=0`` is Q-learning.

    Q starts at 0.  Each real step: a = epsilon-greedy on Q[s] (q_learning's
    rule and draws: ``rng.random() < epsilon`` explores with one
    ``rng.integers(A)``, else a greedy action, ties broken by one
    ``rng.integers``), step, the Q-learning update on (s, a, r, s'), Model(s, a)
    = (r, s', terminated) (the last outcome seen), then ``planning_steps``
    times: s~ = a previously observed state, uniformly (``rng.integers`` over
    the observed states in the order they were first left), a~ = an action
    already taken in s~, uniformly (``rng.integers`` over them in the order
    first taken), and the Q-learning update on (s~, a~, Model(s~, a~)).  Add r
    to the episode's return; stop at terminated or truncated.
    """
    n_states, n_actions = discrete_sizes(env)
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1]; got {epsilon}")
    num_episodes = _count(num_episodes, "num_episodes")
    planning_steps = _count(planning_steps, "planning_steps")
    ### BEGIN SOLUTION: Q-learning (the same epsilon-greedy choice and update), plus a memory of the last outcome of
    ### each pair tried; after every real step, that many imagined updates on pairs already tried, a state first,
    ### then one of its tried actions, each uniformly; traps: plan only on what was seen, do not bootstrap past a
    ### terminal outcome, imagined or real, and draw in the docstring's order
    Q = np.zeros((n_states, n_actions))
    episode_returns = np.zeros(num_episodes)
    model: dict[tuple[int, int], tuple[float, int, bool]] = {}
    observed_states: list[int] = []  # in the order they were first left
    actions_taken: dict[int, list[int]] = {}  # per observed state, its actions in the order first taken
    for episode in range(num_episodes):
        s, _ = env.reset()
        while True:
            if rng.random() < epsilon:
                a = int(rng.integers(n_actions))
            else:
                best_actions = np.flatnonzero(Q[s] == Q[s].max())
                a = int(best_actions[rng.integers(len(best_actions))])
            s_next, r, terminated, truncated, _ = env.step(a)
            target = r if terminated else r + gamma * Q[s_next].max()
            Q[s, a] += alpha * (target - Q[s, a])
            if s not in actions_taken:
                observed_states.append(s)
                actions_taken[s] = []
            if (s, a) not in model:
                actions_taken[s].append(a)
            model[(s, a)] = (float(r), int(s_next), bool(terminated))
            for _ in range(planning_steps):
                s_sim = observed_states[rng.integers(len(observed_states))]
                tried = actions_taken[s_sim]
                a_sim = tried[rng.integers(len(tried))]
                r_sim, s_next_sim, terminated_sim = model[(s_sim, a_sim)]
                target = r_sim if terminated_sim else r_sim + gamma * Q[s_next_sim].max()
                Q[s_sim, a_sim] += alpha * (target - Q[s_sim, a_sim])
            episode_returns[episode] += r
            if terminated or truncated:
                break
            s = s_next
    return Q, episode_returns
    ### END SOLUTION


def _potential(mdp, potential) -> np.ndarray:
    phi = np.asarray(potential, dtype=float)
    if phi.shape != (mdp.n_states,) or not np.isfinite(phi).all():
        raise ValueError(f"potential must be {mdp.n_states} finite numbers, one per state; got shape {phi.shape}")
    return phi


def _with_rewards(mdp, R, name: str) -> TabularMDP:
    """``mdp`` with the expected rewards ``R`` (S, A) instead of its own (its P, gamma, terminal states, start,
    names and grid kept; no outcome rewards: a simulator of it pays R(s, a))."""
    return TabularMDP(mdp.P, R, mdp.gamma, mdp.terminal, mdp.initial, state_names=mdp.state_names,
                      action_names=mdp.action_names, grid=mdp.grid, action_arrows=mdp.action_arrows, name=name)


def shape_rewards(mdp, potential):
    """``mdp`` with the potential-based shaped rewards (a new ``TabularMDP``):

        r'(s,a) = r(s,a) + gamma sum_s' p(s'|s,a) Phi(s') - Phi(s),    Phi = 0 on terminal states

    (the expectation of r(s,a,s') + gamma Phi(s') - Phi(s)).  ``potential`` is
    Phi, one number per state; its entries at terminal states are ignored
    (counted as 0).  Everything else is kept (``_with_rewards``).
    """
    phi = _potential(mdp, potential)
    ### BEGIN SOLUTION: add the discounted expected potential of where each action leads and subtract the potential
    ### of where it starts; trap: a terminal state's potential counts as zero (the episode ends there)
    phi = np.where(mdp.terminal, 0.0, phi)
    R_shaped = mdp.R + mdp.gamma * mdp.P.dot(phi) - phi[:, None]
    return _with_rewards(mdp, R_shaped, f"{mdp.name} (shaped)")
    ### END SOLUTION


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/model_based.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)
    from course_rl import textviz
    from course_rl.envs import make_mdp

    maze = make_mdp("DynaMaze-v0")   # Sutton & Barto Figure 8.2: 6x9, gamma 0.95, +1 at the goal
    lake = make_mdp("FrozenLake4x4-v0")   # slippery: every action has three outcomes
    rng = np.random.default_rng([0, 1])

    def random_transitions(mdp, per_pair, rng):
        """``per_pair`` transitions from every non-terminal (s, a), drawn from the true model."""
        table = mdp.reward_table()
        out = []
        for s in np.flatnonzero(~mdp.terminal):
            for a in range(mdp.n_actions):
                for s_next in rng.choice(mdp.n_states, size=per_pair, p=mdp.P[s, a]):
                    out.append((int(s), a, float(table[s, a, s_next]), int(s_next), bool(mdp.terminal[s_next])))
        return out

    # %% try estimate_model
    for per_pair in (10, 100, 1000):
        model = estimate_model(random_transitions(lake, per_pair, rng), lake.n_states, lake.n_actions, lake.gamma)
        print(f"{per_pair:>5} samples per pair: max |p^ - p| = {np.abs(model.P - lake.P).max():.3f}, "
              f"max |r^ - r| = {np.abs(model.R - lake.R).max():.3f}")

    # %% try dyna_q
    env = gym.make("course_rl/DynaMaze-v0")
    env.reset(seed=0)
    for n in (0, 5, 50):
        Q, _ = dyna_q(env, maze.gamma, 0.1, 0.1, 2, n, np.random.default_rng([0, 1]))
        print(f"n = {n:>2}: after 2 episodes, {int(np.sum(Q.max(axis=1) > 0))} states have a preferred action")

    # %% try shape_rewards
    phi = np.array([-abs(r) - abs(8 - c) for r, c in maze.grid.cells], dtype=float)  # minus the grid distance to G
    shaped = shape_rewards(maze, phi)
    print("\n".join(textviz.value_grid(shaped, shaped.R.max(axis=1), "the shaped maze: the best r'(s, a) per cell")))

    # %% demo
    import matplotlib.pyplot as plt
    from gymnasium.wrappers import RecordEpisodeStatistics

    runs, episodes = 3, 30   # the book averages 30 runs of 50 episodes (course-rl demo dyna --runs 30)
    for n in (0, 5, 50):
        steps = np.zeros(episodes)
        for run in range(runs):
            env = RecordEpisodeStatistics(gym.make("course_rl/DynaMaze-v0"), buffer_length=episodes)
            env.reset(seed=run)
            dyna_q(env, maze.gamma, 0.1, 0.1, episodes, n, np.random.default_rng([run, 1]))
            steps += np.array(env.length_queue) / runs
        plt.plot(np.arange(2, episodes + 1), steps[1:], label=f"{n} planning steps")
    plt.ylim(0, 800)
    plt.xlabel("episode")
    plt.ylabel(f"steps per episode (mean of {runs} runs)")
    plt.legend()
    plt.title("Your Dyna-Q on the Dyna maze (Sutton & Barto Figure 8.2)")
    plt.show()
