"""DQN's two tricks in a table: experience replay and a target table.

Conventions
-----------
* ``env`` is any ``gymnasium.Env`` with ``Discrete`` observation and action
  spaces (ours, or Gymnasium's FrozenLake-v1 / CliffWalking-v1 unchanged).  The
  caller seeds it once (``env.reset(seed=...)``); every episode here starts
  with a plain ``env.reset()``.
* ``Q`` is an array (S, A); it starts at 0.  Terminal states are never
  updated, so Q(terminal, .) stays 0.
* ``rng`` is a ``numpy.random.Generator``: the agent's only randomness
  (exploration, tie-breaking and the replayed mini-batches).
* A transition is ``(s, a, r, s_next, terminated)``.  Bootstrap on truncation,
  never on termination: ``terminated`` means s' is terminal (the target is r
  alone); a time limit (``truncated``) is not, so the stored transition says
  ``terminated=False`` and its target still uses the values of s'.
* ``episode_returns[i]`` is the undiscounted sum of the rewards of episode i
  (what the agent earned while learning).

The math (the lecture's "Experience replay" and "Algorithm DQN")
----------------------------------------------------------------
Q-learning moves Q(s,a) towards r + gamma max_a' Q(s',a') after each step and
then forgets the step.  It is off-policy, so the data may be kept: a **replay
buffer** D holds the last N transitions (FIFO: once full, each new one evicts
the oldest), and every step learns from a mini-batch of B transitions drawn
from D uniformly at random, with replacement.  Each transition is used about
B N / N = B times while it stays in D instead of once: the same experience
gives more updates (sample efficiency), and the batch mixes old and new
experience (it is not the current trajectory alone).

DQN's loss is (y - Q_theta(s,a))^2 with the target y = r + gamma max_a'
Q_theta_bar(s',a') (y = r if s' is terminal) computed from a **target network**
theta_bar, a lagging copy of theta set to theta every T_target steps, so that
the target does not move with every update.  In a table, theta is Q itself
and theta_bar a second table Q_bar; one step of gradient descent on the
squared error of one transition, with step size alpha/2, is the tabular update

    Q(s_i,a_i) <- Q(s_i,a_i) + alpha (y_i - Q(s_i,a_i)),
    y_i = r_i + gamma max_a' Q_bar(s'_i, a')     (r_i if s'_i is terminal).

The algorithm (the lecture's DQN with a table for the network), per
interaction step t = 1, 2, ... (counted over all episodes):

    a ~ epsilon-greedy on Q(s, .)          (not on Q_bar)
    step; add (s, a, r, s', terminated) to D
    if t > learning_starts: draw B transitions from D, compute their targets
        y_i from Q_bar, and apply the update above to each, one after another
        in the order drawn (two draws of the same (s, a) move it twice)
    if t is a multiple of C = target_update_every: Q_bar <- a copy of Q

Q_bar starts as a copy of Q (all zeros).  With N = 1, B = 1 and C = 1 the
batch is the step just taken and Q_bar is Q as it was before the update:
this is exactly the lecture's Q-learning.  The first ``learning_starts``
steps only fill the buffer.

In the exercises, each function body raises NotImplementedError until you write
it; ``course-rl check`` tells you how far you are.
"""

from __future__ import annotations

import numpy as np

from course_rl.env import discrete_sizes


def _positive_int(value, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{label} must be a positive integer; got {value!r}")
    return int(value)


class ReplayBuffer:
    """A FIFO replay buffer of at most ``capacity`` transitions ``(s, a, r, s_next, terminated)``.

    * ``add(s, a, r, s_next, terminated)`` stores one transition; once the
      buffer holds ``capacity`` of them, each add evicts the oldest (FIFO).
    * ``len(buffer)`` is the number held: min(number added, capacity).
    * ``sample(batch_size, rng)`` returns five arrays of length ``batch_size``,
      ``(states, actions, rewards, next_states, terminated)`` (int, int, float,
      int, bool): row i is one stored transition, the rows drawn uniformly at
      random from those held, with replacement (independently; a batch may
      be larger than the buffer).  Sampling an empty buffer is a ValueError.

    The reference keeps the transitions in a ring of slots (``storage``,
    ``next_slot``: the slot the next add overwrites once full, which then
    holds the oldest) and draws the rows as
    ``rng.integers(len(self), size=batch_size)``, indices into ``storage``.
    """

    def __init__(self, capacity):
        self.capacity = _positive_int(capacity, "capacity")
        self.storage: list[tuple] = []  # the transitions held, one per slot
        self.next_slot = 0  # where the next add goes once the buffer is full (the oldest transition)

    def add(self, s, a, r, s_next, terminated) -> None:
        """Store one transition; once full, it replaces the oldest."""
        transition = (int(s), int(a), float(r), int(s_next), bool(terminated))
        ### BEGIN SOLUTION: append while there is room; once full, overwrite the oldest transition and remember
        ### which slot is now the oldest; trap: the oldest is the one added first, not the one in the first slot
        if len(self.storage) < self.capacity:
            self.storage.append(transition)
        else:
            self.storage[self.next_slot] = transition
            self.next_slot = (self.next_slot + 1) % self.capacity
        ### END SOLUTION

    def __len__(self) -> int:
        ### BEGIN SOLUTION: the number of transitions held, never more than the capacity
        return len(self.storage)
        ### END SOLUTION

    def sample(self, batch_size, rng):
        """``batch_size`` rows drawn uniformly with replacement: (states, actions, rewards, next_states, terminated)."""
        batch_size = _positive_int(batch_size, "batch_size")
        ### BEGIN SOLUTION: draw batch_size indices of held transitions uniformly and independently (with replacement),
        ### then return the five fields of the chosen transitions as five arrays; trap: every held transition,
        ### old or new, is equally likely
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        rows = [self.storage[i] for i in rng.integers(len(self), size=batch_size)]
        states, actions, rewards, next_states, terminated = zip(*rows)
        return (np.array(states, dtype=int), np.array(actions, dtype=int), np.array(rewards, dtype=float),
                np.array(next_states, dtype=int), np.array(terminated, dtype=bool))
        ### END SOLUTION


def replay_buffer_session(capacity, operations, rng):
    """Given code, not an exercise: run ``operations`` on a fresh ``ReplayBuffer(capacity)``; plain data back.

    The grader's harness passes only plain data (numbers, lists, arrays)
    between your code and the tests, not objects, so the tests drive your
    ReplayBuffer through this function.  ``operations`` is a list of
    ``["add", [s, a, r, s_next, terminated]]`` and ``["sample", batch_size]``;
    the answer has one entry per operation: ``len(buffer)`` after an add, and
    the sampled batch as a (batch_size, 5) float array for a sample.  Leave it
    as it is.
    """
    buffer = ReplayBuffer(capacity)
    out: list = []
    for kind, argument in operations:
        if kind == "add":
            buffer.add(*argument)
            out.append(int(len(buffer)))
        else:
            fields = buffer.sample(argument, rng)
            out.append(np.column_stack([np.asarray(f, dtype=float) for f in fields]))
    return out


def q_learning_replay(env, gamma, alpha, epsilon, num_episodes, rng, buffer_size, batch_size,
                      target_update_every, learning_starts=0):
    """Q-learning with experience replay and a target table (DQN in a table): ``(Q, episode_returns)``.

    Q and Q_bar start at 0, the buffer is a ``ReplayBuffer(buffer_size)``.
    Each interaction step t (t = 1, 2, ..., counted over all episodes):

    1. a epsilon-greedy on Q(s, .): with probability epsilon uniform over all
       actions, else a greedy action, ties broken uniformly at random
       (the reference: ``rng.random() < epsilon``, then ``rng.integers(A)``,
       else ``rng.integers`` over the greedy actions);
    2. step; add ``(s, a, r, s_next, terminated)`` to the buffer (a time
       limit is no termination); add r to the episode's return;
    3. if t > ``learning_starts``: ``buffer.sample(batch_size, rng)``, targets
       y_i = r_i + gamma max_a' Q_bar(s'_i, a') (r_i if terminated), and
       Q(s_i,a_i) += alpha (y_i - Q(s_i,a_i)) for each row, in order;
    4. if t is a multiple of ``target_update_every``: Q_bar = a copy of Q;

    until the episode is terminated or truncated.  With ``buffer_size=1,
    batch_size=1, target_update_every=1`` it is plain Q-learning.
    """
    n_states, n_actions = discrete_sizes(env)
    buffer_size = _positive_int(buffer_size, "buffer_size")
    batch_size = _positive_int(batch_size, "batch_size")
    target_update_every = _positive_int(target_update_every, "target_update_every")
    if isinstance(learning_starts, bool) or not isinstance(learning_starts, (int, np.integer)) or learning_starts < 0:
        raise ValueError(f"learning_starts must be a non-negative integer; got {learning_starts!r}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1]; got {epsilon}")
    ### BEGIN SOLUTION: two all-zero tables (Q and its lagging copy) and an empty buffer; per step: act
    ### epsilon-greedily on Q, step, store the transition, learn from a mini-batch with targets from the lagging
    ### copy once past the first learning_starts steps, and refresh the copy every target_update_every steps;
    ### traps: store terminated (not truncated) as the end flag, and count the steps over all episodes
    Q = np.zeros((n_states, n_actions))
    Q_target = Q.copy()
    buffer = ReplayBuffer(buffer_size)
    episode_returns = np.zeros(num_episodes)
    t = 0
    for episode in range(num_episodes):
        s, _ = env.reset()
        while True:
            if rng.random() < epsilon:
                a = int(rng.integers(n_actions))
            else:
                best_actions = np.flatnonzero(Q[s] == Q[s].max())
                a = int(best_actions[rng.integers(len(best_actions))])
            s_next, r, terminated, truncated, _ = env.step(a)
            buffer.add(s, a, r, s_next, terminated)  # a time limit is not the end of the task: bootstrap there
            episode_returns[episode] += r
            t += 1
            if t > learning_starts:
                states, actions, rewards, next_states, ends = buffer.sample(batch_size, rng)
                targets = rewards + gamma * np.where(ends, 0.0, Q_target[next_states].max(axis=1))
                for s_i, a_i, y_i in zip(states, actions, targets):
                    Q[s_i, a_i] += alpha * (y_i - Q[s_i, a_i])
            if t % target_update_every == 0:
                Q_target = Q.copy()
            if terminated or truncated:
                break
            s = s_next
    return Q, episode_returns
    ### END SOLUTION


# The notebook's cells around the functions: `course-rl notebooks` cuts this block at its "# %%" lines
# (the set-up after the given code, each "try NAME" right after NAME's cell, the demo at the end).
# As a script it runs them in the same order, on your functions: it stops at the first one not written yet.
if __name__ == "__main__":  # try it: `python exercises/dqn.py`
    # %% setup
    import gymnasium as gym
    import course_rl.envs  # noqa: F401 (importing it registers the course_rl/ environments)

    env = gym.make("course_rl/CliffWalking-v0")   # Sutton & Barto Example 6.6
    env.reset(seed=0)
    rng = np.random.default_rng([0, 1])

    # %% try ReplayBuffer
    buffer = ReplayBuffer(3)
    for k in range(5):                       # transitions 0..4: the first two are evicted
        buffer.add(k, 0, float(k), k + 1, False)
    print("held:", len(buffer), "(capacity 3)")
    states, *_ = buffer.sample(3000, rng)
    print("how often each s was drawn:", np.bincount(states, minlength=5), "(expect 0, 0 and about 1000 each)")

    # %% try q_learning_replay
    Q_plain, returns_plain = q_learning_replay(env, 1.0, 0.1, 0.1, 100, rng, 1, 1, 1)
    Q_replay, returns_replay = q_learning_replay(env, 1.0, 0.1, 0.1, 100, rng, 10_000, 8, 1)
    print("mean return of episodes 51-100, plain Q-learning:", np.mean(returns_plain[50:]))
    print("                                 with replay:      ", np.mean(returns_replay[50:]))

    # %% demo
    import matplotlib.pyplot as plt
    window = 5   # each point: the mean return of the `window` episodes ending there
    smooth = lambda x: np.convolve(x, np.ones(window) / window, mode="valid")
    episodes = np.arange(window, len(returns_plain) + 1)
    plt.plot(episodes, smooth(returns_plain), label="Q-learning (buffer 1, batch 1)")
    plt.plot(episodes, smooth(returns_replay), label="with replay (buffer 10,000, batch 8)")
    plt.ylim(-500, 0)
    plt.xlabel("episode")
    plt.ylabel(f"return (mean of the last {window} episodes)")
    plt.legend()
    plt.title("Online returns on the cliff (epsilon 0.1, alpha 0.1)")
    plt.show()
