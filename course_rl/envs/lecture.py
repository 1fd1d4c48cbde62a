"""The lecture's own examples: the policy-evaluation grid world and the commute."""

from __future__ import annotations

import numpy as np

from course_rl.envs.ascii_grid import gridworld_from_ascii
from course_rl.mdp import TabularMDP
from course_rl.policies import deterministic, uniform_random

POLICY_EVALUATION_MAP = """
...G
.#.H
S...
"""

# The arrows of the fixed policy, one per map cell in row-major order (None on
# the wall).  Terminal cells get an arbitrary arrow: a policy is defined there
# but never matters (V = 0).
_POLICY_EVALUATION_ARROWS = (
    ("→", "→", "→", "←"),
    ("↑", None, "↑", "←"),
    ("↑", "→", "↑", "←"),
)
#: pi(arrow | s) = 1 - POLICY_EVALUATION_EPSILON + epsilon / 4, every other action epsilon / 4.
POLICY_EVALUATION_EPSILON = 0.4


def policy_evaluation(*, gamma: float = 0.9, slip: float = 0.2) -> TabularMDP:
    """The lecture's policy-evaluation example: a 3x4 grid world with a goal and a pit.

    ## Description
    A robot walks on a 3x4 grid (Russell & Norvig's 4x3 world, drawn with the
    goal top right)::

        . . . G        G  goal  +1, terminal
        . # . H        H  pit   -1, terminal
        S . . .        #  wall, S start

    It is the running example of the DP, MC and TD demos: the same fixed
    policy (``policy_evaluation_example()``) is evaluated by dynamic
    programming (from the model), by Monte Carlo and by TD(0) (from episodes).

    ## States
    The 11 non-wall cells in row-major order (0 = top left, 3 = G, 6 = H,
    7 = S); ``mdp.grid`` places them.  G and H are terminal (V = 0).

    ## Actions
    ``0 left, 1 down, 2 right, 3 up``.

    ## Dynamics
    The robot moves in the chosen direction with probability ``1 - slip``
    (0.8) and slips to each perpendicular direction with probability
    ``slip / 2`` (0.1).  Moving into the wall or off the grid: it stays put.

    ## Rewards
    +1 on entering G, -1 on entering H, 0 otherwise.  So
    ``V_pi(s) = E_pi[gamma^(T-1) * (+1 or -1)]``: how soon and how surely
    the policy gets to the goal rather than the pit.

    ## Start, episode end, discount
    Start in S (bottom left).  The episode ends on entering G or H.
    ``gamma = 0.9``.  Time limit (gymnasium.make): 100 steps.

    ## The policy to evaluate
    ``pi(a|s) = 0.7`` for the arrow below and ``0.1`` for each other action::

        → → → G
        ↑ # ↑ H
        ↑ → ↑ ←

    It takes the risky route up the third column, next to the pit; it is not
    optimal, which leaves policy improvement something to do.

    ## Source
    Designed for this course after Russell & Norvig, *AI: A Modern
    Approach*, Fig. 17.1 (the 4x3 world), and Sutton & Barto (2018) Ch. 4.
    """
    return gridworld_from_ascii(
        POLICY_EVALUATION_MAP, slip=slip, step_reward=0.0, goal_reward=1.0, pit_reward=-1.0,
        gamma=gamma, name="PolicyEvaluation-v0",
    )


def policy_evaluation_example(*, gamma: float = 0.9, slip: float = 0.2) -> tuple[TabularMDP, np.ndarray]:
    """``(mdp, policy)``: the lecture's policy-evaluation grid world and the policy it evaluates.

    ``policy`` is (S, A) with ``pi(arrow|s) = 0.7`` and ``0.1`` for each other
    action; see ``policy_evaluation`` for the MDP and the arrows.
    """
    mdp = policy_evaluation(gamma=gamma, slip=slip)
    arrow_action = {arrow: a for a, arrow in enumerate(mdp.action_arrows)}
    actions = [arrow_action[_POLICY_EVALUATION_ARROWS[r][c]] for r, c in mdp.grid.cells]
    eps = POLICY_EVALUATION_EPSILON
    policy = (1.0 - eps) * deterministic(actions, mdp.n_actions) + eps * uniform_random(mdp.n_states, mdp.n_actions)
    policy.setflags(write=False)
    return mdp, policy


# ---------------------------------------------------------------- commute
HOME_AM, JAM_AM, WORK, JAM_PM, HOME_PM = range(5)
COMMUTE_STATES = ("home (morning)", "highway jam (morning)", "work", "highway jam (evening)", "home (evening)")


def commute() -> TabularMDP:
    """The lecture's commute: to work and back, routes with random travel times.

    ## Description
    Every day you drive to work and back home.  Each way you choose the
    highway (usually fast, sometimes jammed) or the back roads (slow and
    reliable); stuck in a jam you choose to wait it out or to take the exit
    to the back roads.  The reward is minus the minutes driven, so the return
    of a day ``R(xi) = -(total commute time)``.

    It is the credit-assignment example: a bad day (a long total time) is
    only known at the end; Monte Carlo credits every choice of the day with
    the whole day's return, while TD credits each leg with its own time plus
    the current estimate of the rest (compare Sutton & Barto, Example 6.1,
    *Driving Home*).

    ## States
    ``0 home (morning)``, ``1 highway jam (morning)``, ``2 work``,
    ``3 highway jam (evening)``, ``4 home (evening)`` (terminal).

    ## Actions
    Two: ``0 highway``, ``1 back roads``.  In a jam, ``0`` means *wait it
    out* and ``1`` *take the exit to the back roads*.

    ## Dynamics and rewards (reward = -minutes)
    ==================  ==========  ========================================
    state               action      outcome
    ==================  ==========  ========================================
    home (morning)      highway     p 0.7: work, -20;  p 0.3: jam (am), -10
    home (morning)      back roads  work, -30
    jam (morning)       wait        p 0.5: work, -10;  p 0.5: jam (am), -10
    jam (morning)       exit        work, -25
    work                highway     p 0.5: home, -20;  p 0.5: jam (pm), -10
    work                back roads  home, -30
    jam (evening)       wait        p 0.4: home, -10;  p 0.6: jam (pm), -10
    jam (evening)       exit        home, -20
    ==================  ==========  ========================================

    Waiting in a jam is a geometric number of 10-minute spells: expected 20
    minutes in the morning (better than the 25-minute exit) and 25 in the
    evening (worse than the 20-minute exit).  The best plan is highway, wait
    in the morning, highway, exit in the evening: an expected 23 + 25 = 48
    minutes a day (tests/test_catalog.py re-derives this by a linear solve
    for each of the 16 deterministic policies).

    ## Start, episode end, discount
    Start at home in the morning; the episode (a day) ends on arriving home
    in the evening.  ``gamma = 1`` (minutes add up).  Every policy ends the
    day with probability 1.  Time limit (gymnasium.make): 100 steps.

    ## Source
    Designed for this course.
    """
    n_states, n_actions = 5, 2
    P = np.zeros((n_states, n_actions, n_states))
    rewards = np.zeros((n_states, n_actions, n_states))

    def outcome(s, a, s_next, prob, minutes):
        P[s, a, s_next] += prob
        rewards[s, a, s_next] = -float(minutes)

    outcome(HOME_AM, 0, WORK, 0.7, 20)
    outcome(HOME_AM, 0, JAM_AM, 0.3, 10)
    outcome(HOME_AM, 1, WORK, 1.0, 30)
    outcome(JAM_AM, 0, WORK, 0.5, 10)
    outcome(JAM_AM, 0, JAM_AM, 0.5, 10)
    outcome(JAM_AM, 1, WORK, 1.0, 25)
    outcome(WORK, 0, HOME_PM, 0.5, 20)
    outcome(WORK, 0, JAM_PM, 0.5, 10)
    outcome(WORK, 1, HOME_PM, 1.0, 30)
    outcome(JAM_PM, 0, HOME_PM, 0.4, 10)
    outcome(JAM_PM, 0, JAM_PM, 0.6, 10)
    outcome(JAM_PM, 1, HOME_PM, 1.0, 20)
    P[HOME_PM, :, HOME_PM] = 1.0  # terminal: absorbing, zero reward
    R = (P * rewards).sum(axis=2)
    terminal = np.zeros(n_states, dtype=bool)
    terminal[HOME_PM] = True
    initial = np.zeros(n_states)
    initial[HOME_AM] = 1.0
    return TabularMDP(
        P, R, 1.0, terminal, initial, outcome_rewards=rewards, state_names=COMMUTE_STATES,
        action_names=("highway / wait", "back roads / exit"), action_arrows=("H", "B"),
        name="Commute-v0",
    )
