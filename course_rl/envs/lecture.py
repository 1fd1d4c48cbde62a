"""The lecture's examples as models: the policy-evaluation grid world, the commutes, the two routes.

What is the lecture's and what is ours, entry by entry:

* ``PolicyEvaluation-v0``: a *reconstruction* of the lecture's "Policy
  evaluation: example" (gamma = 0.9).  The lecture's figure is not in its
  text; the grid, dynamics, rewards and policy are ours, after Russell &
  Norvig's 4x3 world.
* ``LectureCommute-v0``: the lecture's credit-assignment commute ("MC
  inefficiency"), with the lecture's four routes and times.
* ``TwoRoutes-v0``: the lecture's exploration example ("Exploration
  policies"): its observed times and route 1's expected time are the
  lecture's; the two distributions are ours (documented there).
* ``Commute-v0``: a commute with traffic jams, designed for this course (not
  in the lecture).
"""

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
    """A reconstruction of the lecture's policy-evaluation example: a 3x4 grid, a goal and a pit.

    ## Description
    The lecture's slides "Policy evaluation: example" (gamma = 0.9) show a
    grid world in a figure that its text does not contain.  This is a
    reconstruction of that example, not a copy: Russell & Norvig's 4x3 world,
    drawn with the goal top right, and a policy of our choosing::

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
    ``gamma = 0.9`` (the lecture's).  Time limit (gymnasium.make): 100 steps.

    ## The policy to evaluate
    ``pi(a|s) = 0.7`` for the arrow below and ``0.1`` for each other action::

        → → → G
        ↑ # ↑ H
        ↑ → ↑ ←

    From S its arrows lead up the left column and along the top row to G,
    away from the pit.  The greedy policy of V* (value iteration) agrees with
    every arrow but one: in the bottom row's second cell (row 2, column 1)
    it goes ← (back to the left column) where the arrow goes → (towards the
    third column, whose way up passes the pit).  The policy falls short of
    optimal mainly because it follows its arrows with probability 0.7 only:
    V_pi(S) = 0.327, while the arrows followed always give 0.544 and the
    optimum is V*(S) = 0.545 (computed exactly by the course's own tests).
    So policy improvement has something to do.

    ## Source
    A reconstruction for this course of the lecture's example (whose figure
    we do not have; its text gives gamma = 0.9), after Russell & Norvig,
    *AI: A Modern Approach*, Fig. 17.1 (the 4x3 world), and Sutton & Barto
    (2018) Ch. 4.
    """
    return gridworld_from_ascii(
        POLICY_EVALUATION_MAP, slip=slip, step_reward=0.0, goal_reward=1.0, pit_reward=-1.0,
        gamma=gamma, name="PolicyEvaluation-v0",
    )


def policy_evaluation_example(*, gamma: float = 0.9, slip: float = 0.2) -> tuple[TabularMDP, np.ndarray]:
    """``(mdp, policy)``: our reconstruction of the lecture's policy-evaluation example and its policy.

    ``policy`` is (S, A) with ``pi(arrow|s) = 0.7`` and ``0.1`` for each other
    action; see ``policy_evaluation`` for the MDP and the arrows.
    """
    mdp = policy_evaluation(gamma=gamma, slip=slip)
    assert mdp.grid is not None and mdp.action_arrows is not None  # a grid world with arrows
    arrow_action: dict[str | None, int] = {arrow: a for a, arrow in enumerate(mdp.action_arrows)}  # None: a wall
    actions = [arrow_action[_POLICY_EVALUATION_ARROWS[r][c]] for r, c in mdp.grid.cells]
    eps = POLICY_EVALUATION_EPSILON
    policy = (1.0 - eps) * deterministic(actions, mdp.n_actions) + eps * uniform_random(mdp.n_states, mdp.n_actions)
    policy.setflags(write=False)
    return mdp, policy


# ---------------------------------------------------------------- commute
HOME_AM, JAM_AM, WORK, JAM_PM, HOME_PM = range(5)
COMMUTE_STATES = ("home (morning)", "highway jam (morning)", "work", "highway jam (evening)", "home (evening)")


def commute() -> TabularMDP:
    """A commute with traffic jams: highway or back roads, wait or exit (beyond the lecture).

    ## Description
    Designed for this course; not the lecture's commute (that one is
    ``LectureCommute-v0``).  This one adds random travel times and a choice
    in the middle of a leg.  Every day you drive to work and back home.
    Each way you choose the highway (usually fast, sometimes jammed) or the
    back roads (slow and reliable); stuck in a jam you choose to wait it out
    or to take the exit to the back roads.  The reward is minus the minutes
    driven, so the return of a day ``R(xi) = -(total commute time)``.

    Like the lecture's commute it is a credit-assignment example: a bad day
    (a long total time) is only known at the end; Monte Carlo credits every
    choice of the day with the whole day's return, while TD credits each leg
    with its own time plus the current estimate of the rest (compare Sutton
    & Barto, Example 6.1, *Driving Home*).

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
    Designed for this course (after Sutton & Barto, Example 6.1).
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


# ---------------------------------------------------------------- the lecture's commute
LECTURE_HOME_AM, LECTURE_WORK, LECTURE_HOME_PM = range(3)
#: Minutes of each route, the lecture's: (state, action) -> (route number, minutes).
LECTURE_ROUTES = {
    (LECTURE_HOME_AM, 0): (1, 40), (LECTURE_HOME_AM, 1): (3, 30),
    (LECTURE_WORK, 0): (2, 10), (LECTURE_WORK, 1): (4, 30),
}


def lecture_commute() -> TabularMDP:
    """The lecture's commute: route 1 or 3 to work, route 2 or 4 home, with the lecture's times.

    ## Description
    The lecture's credit-assignment example (slide "MC inefficiency"):

        Day 1: I take route 1 to work - 40 minutes; I take route 2 home - 10 minutes.
        Day 2: I take route 3 to work - 30 minutes; I take route 4 home - 30 minutes.
        Which route should I take to work?
        Route 1 -> 50-minute daily commute, route 3 -> 60-minute; is route 1 better?

    The lecture gives one time per route; here each route always takes that
    time (nothing random but the policy).  The reward is minus the minutes,
    so a day's return ``R(xi) = -(total commute time)``.  Route 3 is the
    better way to work (30 < 40 minutes) and route 2 the better way home:
    the best day is route 3 then route 2, 40 minutes.

    Judged by whole days, the way Monte Carlo credits the morning choice
    with the day's return, the lecture's two days rank route 1 first (-50
    against -60): its day was short because of the route home that followed
    it.  TD credits the morning leg with its own time plus the value of
    arriving at work, which both days share: with V(work) from the two
    evenings, (-10 - 30) / 2 = -20, route 1 gets -40 - 20 = -60 and route 3
    -30 - 20 = -50, the values Q_pi(home, .) of the policy that picks
    either route with probability 1/2 (computed by the course's own
    tests).  Monte Carlo gets there too, but only by averaging
    over many days.

    ## States
    ``0 home (morning)``, ``1 work``, ``2 home (evening)`` (terminal).

    ## Actions
    Two; what they mean depends on the state: at home in the morning
    ``0`` is route 1 and ``1`` route 3 (to work); at work ``0`` is route 2
    and ``1`` route 4 (home).

    ## Dynamics and rewards (reward = -minutes)
    Deterministic: route 1 to work, -40; route 3 to work, -30; route 2
    home, -10; route 4 home, -30.

    ## Start, episode end, discount
    Start at home in the morning; the episode (a day) ends on arriving home
    in the evening, after exactly two steps.  ``gamma = 1`` (minutes add
    up; the lecture's return has 0 <= gamma < 1, but an episode of two
    steps has a finite return without discounting).  Time limit
    (gymnasium.make): 10 steps.

    ## Source
    The lecture, slide "MC inefficiency" (routes and minutes); the model
    around them (deterministic times, one day per episode) is ours.
    """
    P = np.zeros((3, 2, 3))
    rewards = np.zeros((3, 2, 3))
    for (s, a), (_, minutes) in LECTURE_ROUTES.items():
        s_next = LECTURE_WORK if s == LECTURE_HOME_AM else LECTURE_HOME_PM
        P[s, a, s_next] = 1.0
        rewards[s, a, s_next] = -float(minutes)
    P[LECTURE_HOME_PM, :, LECTURE_HOME_PM] = 1.0  # terminal: absorbing, zero reward
    R = (P * rewards).sum(axis=2)
    return TabularMDP(
        P, R, 1.0, terminal=[False, False, True], initial=[1.0, 0.0, 0.0], outcome_rewards=rewards,
        state_names=("home (morning)", "work", "home (evening)"),
        action_names=("A: route 1 / route 2", "B: route 3 / route 4"), action_arrows=("A", "B"),
        name="LectureCommute-v0",
    )


# ---------------------------------------------------------------- the lecture's two routes
#: The lecture's observations ("Exploration policies"): three times per route, in minutes.
LECTURE_ROUTE_OBSERVATIONS = ((40.0, 20.0, 30.0), (30.0, 25.0, 40.0))
#: The arrival times the routes can take, in minutes: one terminal state each.
ROUTE_MINUTES = (20.0, 25.0, 30.0, 40.0)
#: p(minutes | route), over ROUTE_MINUTES.  Route 1: the lecture's three times, equally likely
#: (expected 30 minutes, as the lecture supposes).  Route 2: ours (expected 26 minutes).
ROUTE_PROBABILITIES = ((1 / 3, 0.0, 1 / 3, 1 / 3), (0.3, 0.4, 0.2, 0.1))


def two_routes() -> TabularMDP:
    """The lecture's exploration example: two routes to work, each drive one episode.

    ## Description
    The lecture's example (slide "Exploration policies"):

        I tried route 1: {40, 20, 30}; route 2: {30, 25, 40}.
        Suppose route 1 really has expected time 30min, should you commit to it forever?

    A two-armed bandit: each episode is one drive to work by route 1 or
    route 2; the reward is minus the minutes.  The lecture gives the
    observations and route 1's expected time, not the distributions; ours:

    =======  ==============================================  ========
    route    minutes: probability                            expected
    =======  ==============================================  ========
    1        20: 1/3, 30: 1/3, 40: 1/3                       30
    2        20: 0.3, 25: 0.4, 30: 0.2, 40: 0.1              26
    =======  ==============================================  ========

    Route 1 takes the lecture's three times, equally likely, so its mean is
    the lecture's 30 minutes.  Route 2 is chosen so that the answer to the
    lecture's question is no: it is the faster route (4 minutes a day on
    average) although its first three drives, the lecture's, averaged 31.7
    minutes, so an agent that trusts its sample means commits to route 1
    (``course-rl demo exploration`` starts from those observations).  Each
    of the lecture's times is one route 2 can take.

    ## States
    ``0 home``; ``1..4`` arrived after 20, 25, 30 or 40 minutes (terminal).

    ## Actions
    ``0 route 1``, ``1 route 2``.

    ## Dynamics and rewards (reward = -minutes)
    From home, route r reaches "arrived after m minutes" with the
    probability of the table, reward -m.

    ## Start, episode end, discount
    Start at home; the episode ends after the one drive.  ``gamma = 1``
    (one step: nothing to discount).  Time limit (gymnasium.make): 10 steps.

    ## Source
    The lecture, slide "Exploration policies" (observed times, route 1's
    mean); route 2's distribution is ours.
    """
    n_states = 1 + len(ROUTE_MINUTES)
    P = np.zeros((n_states, 2, n_states))
    rewards = np.zeros((n_states, 2, n_states))
    for a, probabilities in enumerate(ROUTE_PROBABILITIES):
        for index, (minutes, prob) in enumerate(zip(ROUTE_MINUTES, probabilities)):
            P[0, a, 1 + index] = prob
            rewards[0, a, 1 + index] = -minutes
    for s in range(1, n_states):
        P[s, :, s] = 1.0  # terminal: absorbing, zero reward
    R = (P * rewards).sum(axis=2)
    return TabularMDP(
        P, R, 1.0, terminal=[False] + [True] * len(ROUTE_MINUTES), initial=[1.0] + [0.0] * len(ROUTE_MINUTES),
        outcome_rewards=rewards,
        state_names=("home",) + tuple(f"arrived after {m:g} min" for m in ROUTE_MINUTES),
        action_names=("route 1", "route 2"), action_arrows=("1", "2"), name="TwoRoutes-v0",
    )
