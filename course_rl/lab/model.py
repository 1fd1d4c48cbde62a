"""The lab's model: a plain Python object the widget holds, and the step functions its buttons call.

Nothing here draws and nothing here imports anywidget: :class:`LabModel` is
the whole lab without a browser (tests drive it with ``model.handle({...})``
and read ``model.view()``, the JSON the front end draws).

The numbers.  Every value the lab shows is the answer of one of the loaded
implementation's functions (``course_rl.lab.code.Code``):

* DP: one sweep is ``bellman_expectation_backup(mdp, policy, V)`` (the lab
  counts the sweeps and measures the largest change, max_s |V_new(s) - V(s)|);
  "evaluate" is ``policy_evaluation(mdp, policy)``; one improvement is
  ``greedy_policy(q_from_v(mdp, V))``; "value iteration" is
  ``value_iteration(mdp)``.
* The agent: one step is the exercises' own per-step functions, in the
  order their whole-episode functions document (td0_policy_evaluation,
  sarsa, q_learning): an action (TD(0): a ~ pi(.|s) drawn with
  ``rng.choice``; SARSA and Q-learning: the student's ``epsilon_greedy``),
  one ``env.step``, then the student's ``td0_update``, ``sarsa_update`` or
  ``q_learning_update`` in place on the agent's table.  An episode is steps
  until ``terminated`` or ``truncated``; N episodes are N of those.  Run from
  the start with the same seeds, the lab's episodes give exactly the tables
  of the student's ``td0_policy_evaluation`` / ``sarsa`` / ``q_learning``
  (tests/test_lab.py checks it with the reference).  Why not those
  functions themselves: each starts from V = 0 or Q = 0 and runs whole
  episodes, so they can neither take one step nor go on from the current
  table (docs/ARCHITECTURE.md, "The grid-world lab").

The step functions (:func:`dp_sweep`, :func:`agent_step`, ...) take all they
use as arguments and return new arrays; randomness is the passed-in env
(seeded once by the caller) and numpy Generator.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from course_rl import impl
from course_rl.lab.code import Code, StudentError, reference_code
from course_rl.lab.grid import GridMap, catalog_map, lab_problem
from course_rl.mdp import TabularMDP

#: The agents the lab runs, with the functions of the implementation each needs.
ALGORITHMS: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    "td0": ("TD(0)", (("td", "td0_update"),)),
    "sarsa": ("SARSA", (("q_learning", "epsilon_greedy"), ("q_learning", "sarsa_update"))),
    "q_learning": ("Q-learning", (("q_learning", "epsilon_greedy"), ("q_learning", "q_learning_update"))),
}

#: The DP buttons and the functions each calls.
DP_BUTTONS: dict[str, tuple[tuple[str, str], ...]] = {
    "sweep": (("dp", "bellman_expectation_backup"),),
    "evaluate": (("dp", "policy_evaluation"),),
    "improve": (("dp", "q_from_v"), ("dp", "greedy_policy")),
    "value_iteration": (("dp", "value_iteration"),),
}
AGENT_BUTTONS = ("agent_step", "agent_episode", "agent_episodes")

#: Most episodes one "N episodes" click runs (a click must answer within seconds).
MAX_EPISODES_PER_CLICK = 5000
#: Episode length limit of a map that is not a catalog entry (catalog entries keep their own).
DEFAULT_MAX_STEPS = 200
#: Most sweeps "evaluate" may need (estimated from the model) before the lab refuses to wait for it.
MAX_EVALUATION_SWEEPS = 200_000
#: Returns kept for the learning curve.
CURVE_LENGTH = 2000


# =========================================================================== step functions (pure)
def _as_values(result: Any, mdp: TabularMDP, function: str) -> np.ndarray:
    try:
        values = np.array(result, dtype=float)
    except (TypeError, ValueError):
        raise StudentError(f"{function} returned {type(result).__name__}; expected an array of shape "
                           f"({mdp.n_states},)") from None
    if values.shape != (mdp.n_states,):
        raise StudentError(f"{function} returned shape {values.shape}; expected ({mdp.n_states},)")
    return values


def _as_policy(result: Any, mdp: TabularMDP, function: str) -> np.ndarray:
    from course_rl.policies import validate_policy

    try:
        return np.array(validate_policy(result, mdp.n_states, mdp.n_actions), dtype=float)
    except ValueError as problem:
        raise StudentError(f"{function} returned no policy: {problem}") from None


def _as_q(result: Any, mdp: TabularMDP, function: str) -> np.ndarray:
    try:
        q = np.array(result, dtype=float)
    except (TypeError, ValueError):
        raise StudentError(f"{function} returned {type(result).__name__}; expected an (S, A) array") from None
    if q.shape != (mdp.n_states, mdp.n_actions):
        raise StudentError(f"{function} returned shape {q.shape}; expected ({mdp.n_states}, {mdp.n_actions})")
    return q


def dp_sweep(code: Code, mdp: TabularMDP, policy: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, float]:
    """One sweep: ``(V_new, max_s |V_new(s) - V(s)|)`` with V_new = the student's ``bellman_expectation_backup``."""
    V_new = _as_values(code.call("dp", "bellman_expectation_backup", mdp, policy.copy(), V.copy()), mdp,
                       "bellman_expectation_backup")
    return V_new, _max_change(V_new, V)


def dp_evaluate(code: Code, mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """V_pi from the student's ``policy_evaluation`` (refused first, in one line, when it could not end)."""
    problem = evaluation_problem(mdp, policy)
    if problem is not None:
        raise ValueError(problem)
    return _as_values(code.call("dp", "policy_evaluation", mdp, policy.copy()), mdp, "policy_evaluation")


def dp_improve(code: Code, mdp: TabularMDP, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, pi')``: Q = the student's ``q_from_v(mdp, V)``, pi' = the student's ``greedy_policy(Q)``."""
    Q = _as_q(code.call("dp", "q_from_v", mdp, V.copy()), mdp, "q_from_v")
    return Q, _as_policy(code.call("dp", "greedy_policy", Q.copy()), mdp, "greedy_policy")


def dp_value_iteration(code: Code, mdp: TabularMDP) -> tuple[np.ndarray, np.ndarray]:
    """``(V*, pi*)`` from the student's ``value_iteration(mdp)``."""
    result = code.call("dp", "value_iteration", mdp)
    try:
        V, policy = result
    except (TypeError, ValueError):
        raise StudentError(f"value_iteration returned {type(result).__name__}; expected (V, policy)") from None
    return _as_values(V, mdp, "value_iteration"), _as_policy(policy, mdp, "value_iteration")


def evaluation_problem(mdp: TabularMDP, policy: np.ndarray) -> str | None:
    """Why ``policy_evaluation`` of ``policy`` could not end (one line), or None.

    At gamma = 1, a policy that stays for ever in states that pay something
    has an infinite value (the sweeps never settle: the reference would run a
    million of them); and one that ends rarely may need more sweeps than a
    click should wait for (estimated from the model, as the demos estimate it).
    """
    from course_rl.demos.common import sweeps_to_converge

    if mdp.gamma < 1.0:
        return None
    P_pi = np.einsum("sa,sat->st", policy, mdp.P) > 0
    reaches = np.asarray(mdp.terminal, dtype=bool).copy()
    while True:
        grown = reaches | (P_pi & reaches[None, :]).any(axis=1)
        if (grown == reaches).all():
            break
        reaches = grown
    stuck = ~reaches
    r_pi = np.sum(policy * mdp.R, axis=1)
    if (np.abs(r_pi[stuck]) > 0).any():
        where = mdp.state_names[int(np.flatnonzero(stuck & (np.abs(r_pi) > 0))[0])]
        return (f"at γ = 1 this policy never ends from {where} while its rewards add up (V_pi is infinite): "
                "improve it, take a step of the agent, or lower γ")
    if not stuck.any():
        sweeps = sweeps_to_converge(mdp, policy, tol=1e-8)
        if sweeps > MAX_EVALUATION_SWEEPS:
            return (f"policy_evaluation would need about {sweeps:,.0f} sweeps at γ = 1 for this policy "
                    "(it ends too rarely): lower γ a little")
    return None


def _max_change(new: np.ndarray, old: np.ndarray) -> float:
    with np.errstate(invalid="ignore", over="ignore"):
        gap = np.abs(new - old)
    return float(np.max(gap)) if gap.size else 0.0


@dataclass(frozen=True)
class Transition:
    """The agent's last step: s --a--> s' with reward r, and the update's TD error ``delta`` (None if not a number)."""

    s: int
    a: int
    r: float
    s_next: int
    terminated: bool
    truncated: bool
    delta: float | None


@dataclass(frozen=True)
class AgentState:
    """The agent between two steps.

    ``table`` is V (S,) for TD(0), Q (S, A) for SARSA and Q-learning.  ``s``
    is where it stands (None: before the first reset of the next episode);
    ``a_next`` is SARSA's action already chosen for ``s``.
    """

    algorithm: str
    table: np.ndarray
    s: int | None = None
    a_next: int | None = None
    episode_return: float = 0.0
    episode_steps: int = 0
    returns: tuple[float, ...] = ()
    steps: int = 0
    last: Transition | None = None

    @classmethod
    def fresh(cls, algorithm: str, mdp: TabularMDP) -> AgentState:
        if algorithm not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {algorithm!r}; choose from {', '.join(ALGORITHMS)}")
        shape = (mdp.n_states,) if algorithm == "td0" else (mdp.n_states, mdp.n_actions)
        return cls(algorithm, np.zeros(shape))


def _action_index(result: Any, n_actions: int, function: str) -> int:
    if isinstance(result, (bool, np.bool_)) or not isinstance(result, (int, np.integer)) \
            or not 0 <= int(result) < n_actions:
        raise StudentError(f"{function} returned {result!r}; expected an action index 0..{n_actions - 1}")
    return int(result)


def _choose(code: Code, agent: AgentState, s: int, policy: np.ndarray, epsilon: float,
            rng: np.random.Generator) -> int:
    """The behaviour's action in s: pi(.|s) drawn with rng for TD(0), the student's epsilon_greedy otherwise."""
    n_actions = policy.shape[1]
    if agent.algorithm == "td0":
        return int(rng.choice(n_actions, p=policy[s]))  # the td exercise's documented draw
    q_row = np.array(agent.table[s], dtype=float)
    return _action_index(code.call("q_learning", "epsilon_greedy", q_row, epsilon, rng), n_actions,
                         "epsilon_greedy")


def agent_step(code: Code, env: Any, rng: np.random.Generator, agent: AgentState, *, policy: np.ndarray,
               epsilon: float, alpha: float, gamma: float) -> AgentState:
    """One step of the agent: choose, ``env.step``, the student's update; returns the new state.

    ``env`` is the caller's seeded simulator (a plain ``env.reset()`` starts
    each episode, as the exercises' contract says).  ``agent`` is not changed.
    """
    table = np.array(agent.table, dtype=float)  # the update works in place on this copy
    a_next = agent.a_next
    if agent.s is None:
        s = int(env.reset()[0])
        episode_return, episode_steps = 0.0, 0
        a_next = _choose(code, agent, s, policy, epsilon, rng) if agent.algorithm == "sarsa" else None
    else:
        s, episode_return, episode_steps = agent.s, agent.episode_return, agent.episode_steps
    action = a_next if agent.algorithm == "sarsa" and a_next is not None else _choose(code, agent, s, policy,
                                                                                     epsilon, rng)
    outcome = env.step(action)
    s2, reward, ended, cut = int(outcome[0]), float(outcome[1]), bool(outcome[2]), bool(outcome[3])
    following = None
    if agent.algorithm == "td0":
        delta = code.call("td", "td0_update", table, s, reward, s2, ended, alpha, gamma)
    elif agent.algorithm == "q_learning":
        delta = code.call("q_learning", "q_learning_update", table, s, action, reward, s2, ended, alpha, gamma)
    else:  # SARSA: the next action first (none after a terminal state), then the update with it
        following = 0 if ended else _choose(code, dataclasses.replace(agent, table=table), s2, policy,
                                             epsilon, rng)
        delta = code.call("q_learning", "sarsa_update", table, s, action, reward, s2, following, ended, alpha,
                          gamma)
    try:
        delta_value: float | None = float(delta)
    except (TypeError, ValueError):
        delta_value = None
    last = Transition(s, action, reward, s2, ended, cut, delta_value)
    episode_return += reward
    done = ended or cut
    return dataclasses.replace(
        agent, table=table, s=None if done else s2, a_next=None if done else following,
        episode_return=0.0 if done else episode_return, episode_steps=0 if done else episode_steps + 1,
        returns=(agent.returns + (episode_return,))[-CURVE_LENGTH:] if done else agent.returns,
        steps=agent.steps + 1, last=last)


def agent_episode(code: Code, env: Any, rng: np.random.Generator, agent: AgentState, *,
                  on_step: Callable[[AgentState], None] | None = None, **parameters) -> AgentState:
    """Steps until the current (or next) episode ends; the env's time limit ends every episode.

    ``on_step(agent)`` is called after each step (the lab's record of the run).
    """
    episodes = len(agent.returns)
    while True:
        agent = agent_step(code, env, rng, agent, **parameters)
        if on_step is not None:
            on_step(agent)
        if len(agent.returns) > episodes or agent.s is None:
            return agent


# =========================================================================== the reference beside
#: Cells are marked as differing where the two sides differ by more than this, relative to the values'
#: scale max(1, max |x|): float rounding and policy_evaluation's own stopping tolerance (1e-8) stay below it.
DIFFERENCE_TOLERANCE = 1e-6


def differing_states(mine: np.ndarray | None, theirs: np.ndarray | None) -> tuple[list[int], float | None]:
    """(states where ``mine`` and ``theirs`` differ, max |mine - theirs|) of two (S,) or (S, A) tables.

    Equal non-finite entries (nan and nan, inf and inf) count as equal; a
    non-finite entry against another value is an infinite difference.  None
    for either table: nothing to compare, ``([], None)``.
    """
    if mine is None or theirs is None:
        return [], None
    a, b = np.asarray(mine, dtype=float), np.asarray(theirs, dtype=float)
    if a.shape != b.shape:
        return list(range(len(a))), float("inf")
    with np.errstate(invalid="ignore", over="ignore"):
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        gap = np.where(same, 0.0, np.abs(a - b))
    gap = np.where(np.isnan(gap), np.inf, gap)
    finite = np.abs(b[np.isfinite(b)])
    tolerance = DIFFERENCE_TOLERANCE * max(1.0, float(finite.max()) if finite.size else 1.0)
    per_state = gap.reshape(len(a), -1).max(axis=1) if gap.size else gap
    return [int(state) for state in np.flatnonzero(per_state > tolerance)], (float(gap.max()) if gap.size else 0.0)


def differing_policies(mine: np.ndarray | None, theirs: np.ndarray | None, terminal: np.ndarray) -> list[int]:
    """Non-terminal states whose action probabilities differ (by more than 1e-9) between the two policies."""
    if mine is None or theirs is None or np.shape(mine) != np.shape(theirs):
        return []
    gap = np.abs(np.asarray(mine, dtype=float) - np.asarray(theirs, dtype=float)).max(axis=1)
    return [int(state) for state in np.flatnonzero((gap > 1e-9) & ~np.asarray(terminal, dtype=bool))]


def _generator_state(rng: np.random.Generator) -> int:
    """A fingerprint of the Generator's state: equal after two runs that drew the same numbers."""
    state = rng.bit_generator.state
    inner = state.get("state")
    core = (inner.get("state"), inner.get("inc")) if isinstance(inner, dict) else repr(inner)
    return hash((core, state.get("has_uint32"), state.get("uinteger")))


class StepRecord:
    """One side's agent steps of a click, as the other side checks them: transition, generator, updated entry.

    Compact arrays (a click may run a million steps): per step a hash of the
    transition (s, a, r, s', terminated, truncated), a fingerprint of the
    Generator after it, and the table entry the update wrote (V[s], Q[s, a]).
    """

    def __init__(self) -> None:
        from array import array

        self.transitions, self.generators, self.entries = array("q"), array("q"), array("d")

    @staticmethod
    def of(agent: AgentState, rng: np.random.Generator) -> tuple[int, int, float]:
        last = agent.last
        assert last is not None  # called after a step
        entry = agent.table[last.s] if agent.table.ndim == 1 else agent.table[last.s, last.a]
        return (hash((last.s, last.a, last.r, last.s_next, last.terminated, last.truncated)),
                _generator_state(rng), float(entry))

    def add(self, record: tuple[int, int, float]) -> None:
        self.transitions.append(record[0])
        self.generators.append(record[1])
        self.entries.append(record[2])

    def __len__(self) -> int:
        return len(self.transitions)


@dataclass(frozen=True)
class Divergence:
    """Where the student's agent run first differs from the reference's, which ran on the same seeds.

    ``step`` counts from the last agent reset (1 = the first step).
    ``kind``: "drew" (the Generators differ after this step: the student's
    epsilon_greedy draws otherwise than the reference's, so from here the
    runs are different samples), "chose" (same Q, same Generator state, another
    action or transition), "values" (same transition and draws, but the update wrote
    another number: ``mine``, ``theirs``).
    """

    step: int
    kind: str
    transition: str = ""
    mine: float = 0.0
    theirs: float = 0.0


# =========================================================================== the lab
class LabModel:
    """The whole lab as plain Python: ``handle(action)`` changes it, ``view()`` is what the widget draws.

    Parameters
    ----------
    code : Code
        The implementation whose functions compute every number.
    env_id : str
        A catalog entry with a grid (``course_rl/`` prefix optional).  Ignored when ``grid_map`` is given.
    grid_map : GridMap or str, optional
        An ASCII map (text, or a GridMap with the builder's parameters): editable.
    gamma, slip : float, optional
        Override the model's discount and (editable maps) slip probability.
    policy : array (S, A), optional
        The policy to evaluate first (default: uniform random).
    algorithm : str
        The agent: "td0" (evaluates the policy drawn), "sarsa" or "q_learning".
    seed : int
        Seeds the agent's env (``env.reset(seed=seed)``) and Generator (``[seed, 1]``, as the demos do).
    reference : optional
        A second implementation run beside ``code`` on every click (``course_rl.lab.code.reference_code``:
        "auto" = the course's solutions where present; a source; a Code; None = none, the default here).
        It gets the same model, the same clicks and its own env and Generator seeded alike, so the two
        agents draw the same numbers while the student's code draws as the reference's does.
        ``self.twin`` is that side (a LabModel), ``self.reference_line`` the one line said about it.
    """

    def __init__(self, code: Code, env_id: str = "PolicyEvaluation-v0", *, grid_map: GridMap | str | None = None,
                 gamma: float | None = None, slip: float | None = None, policy: Any = None, seed: int = 0,
                 max_episode_steps: int | None = None, algorithm: str = "q_learning", reference: Any = None) -> None:
        from course_rl import envs
        from course_rl.demos.common import normalise_env_name

        self.code = code
        self.seed = int(seed)
        self.name = "custom map" if grid_map is not None else normalise_env_name(env_id)
        if isinstance(grid_map, str):
            grid_map = GridMap.from_text(grid_map, name="custom map")
        self.grid_map: GridMap | None = grid_map if grid_map is not None else catalog_map(self.name)
        if grid_map is None and self.name not in envs.names():
            envs.make_mdp(self.name)  # the catalog's one-line error for an unknown name
        if self.grid_map is not None:
            changes: dict[str, Any] = {}
            if gamma is not None:
                changes["gamma"] = float(gamma)
            if slip is not None:
                changes["slip"] = float(slip)
            self.grid_map = self.grid_map.with_parameters(**changes)
            mdp = self.grid_map.build()
            self.edit_reason = None
        else:
            if slip is not None:
                raise ValueError(f"{self.name} is not an ASCII grid: its slip cannot be changed")
            mdp = envs.make_mdp(self.name)
            mdp = mdp if gamma is None else mdp.with_gamma(gamma)
            problem = lab_problem(mdp)
            if problem is not None:
                raise ValueError(problem)
            self.edit_reason = (f"{self.name} is not an ASCII map (built from its own tables): edit mode needs one "
                                "(GridLab(map=...) or an ASCII catalog entry)")
        if mdp.grid is None:
            raise ValueError(f"the lab draws grid worlds; {self.name} has no grid layout")
        self.max_episode_steps = int(max_episode_steps) if max_episode_steps is not None else (
            envs.max_episode_steps(self.name) if self.name in envs.names() else DEFAULT_MAX_STEPS)
        self.initial_policy = None if policy is None else np.array(policy, dtype=float)
        self.epsilon, self.alpha, self.episodes_per_click = 0.1, 0.5, 100
        if algorithm not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {algorithm!r}; choose from {', '.join(ALGORITHMS)}")
        self.algorithm = algorithm
        self.layer, self.show_q = "dp", False
        self.message, self.message_kind = "", "info"
        self.failed: dict[str, str] = {}  # button -> why it failed at run time (not implemented yet)
        self.seq, self.answer_to = 0, None
        self.compute_ms = 0.0
        # What this side did since its last reset, so the two sides are compared only at the same point.
        self.dp_trail: tuple[str, ...] = ()
        self.agent_failed = False  # an agent click failed since the last agent reset
        self.step_record: StepRecord | None = None  # the reference's steps of the click being run
        self._check: StepRecord | None = None  # the record this side's steps are checked against (this click)
        self._check_start = 0  # agent steps before this click
        self.divergence: Divergence | None = None
        self.checked_steps = 0  # agent steps compared with the reference's so far
        self._cells_of: tuple[TabularMDP, GridMap | None, list[dict[str, Any]]] | None = None
        self._set_model(mdp)
        twin_code, self.reference_status, self.reference_line = reference_code(code, reference)
        self.twin: LabModel | None = None
        if twin_code is not None:
            self.twin = LabModel(twin_code, env_id, grid_map=grid_map, gamma=gamma, slip=slip, policy=policy,
                                 seed=seed, max_episode_steps=max_episode_steps, algorithm=algorithm)
            self.twin.follow_model(self)

    # ------------------------------------------------------------------ state
    def _set_model(self, mdp: TabularMDP) -> None:
        self.mdp = mdp
        self.reset_dp()
        self.reset_agent()

    def follow_model(self, other: LabModel) -> None:
        """Take ``other``'s map and model (the very object: the twin runs on the student's model), values reset."""
        self.name, self.grid_map, self.edit_reason = other.name, other.grid_map, other.edit_reason
        self.max_episode_steps = other.max_episode_steps
        self.failed.clear()
        self._set_model(other.mdp)

    def reset_dp(self) -> None:
        """V = 0, no Q, the first policy again (the one given, else uniform random), no sweeps."""
        from course_rl.policies import uniform_random, validate_policy

        self.V = np.zeros(self.mdp.n_states)
        self.Q_dp: np.ndarray | None = None
        self.sweeps: int = 0
        self.max_change: float | None = None
        self.sweep_base = "V = 0"  # what the sweeps counted in self.sweeps started from
        self.dp_what = "V_0 = 0"
        self.dp_trail = ()
        if self.initial_policy is None or self.initial_policy.shape != (self.mdp.n_states, self.mdp.n_actions):
            self.policy = uniform_random(self.mdp.n_states, self.mdp.n_actions)
        else:
            self.policy = np.array(validate_policy(self.initial_policy, self.mdp.n_states, self.mdp.n_actions),
                                   dtype=float)

    def reset_agent(self) -> None:
        from gymnasium.wrappers import TimeLimit

        from course_rl.env import TabularEnv

        self.env = TimeLimit(TabularEnv(self.mdp), max_episode_steps=self.max_episode_steps)
        self.env.reset(seed=self.seed)  # seeded once; each episode starts with a plain reset()
        self.rng = np.random.default_rng([self.seed, 1])
        self.agent = AgentState.fresh(self.algorithm, self.mdp)
        self.agent_failed, self.divergence, self.checked_steps = False, None, 0

    # ------------------------------------------------------------------ what can run
    def disabled(self) -> dict[str, str]:
        """Button -> the one line why it cannot run (a function not written yet, no map to edit...)."""
        reasons: dict[str, str] = {}
        needs: dict[str, tuple[tuple[str, str], ...]] = dict(DP_BUTTONS)
        for button in AGENT_BUTTONS:
            needs[button] = ALGORITHMS[self.algorithm][1]
        for button, functions in needs.items():
            for module, name in functions:
                why = self.code.unwritten(module, name)
                if why is not None:
                    reasons[button] = why
                    break
            if button not in reasons and button in self.failed:
                reasons[button] = self.failed[button]
        if self.edit_reason is not None:
            reasons["edit"] = self.edit_reason
        return reasons

    # ------------------------------------------------------------------ actions
    def handle(self, action: Mapping[str, Any]) -> None:
        """Do one thing the widget asks for; every failure becomes the one-line message, never an exception.

        ``action["name"]``: sweep, evaluate, improve, value_iteration, reset,
        agent_step, agent_episode, agent_episodes, agent_reset, reload, edit
        (``row``, ``col``, ``tool`` "cycle" or "reward", ``reward``), set
        (``field``, ``value``: gamma, slip, epsilon, alpha, episodes,
        algorithm, layer, show_q).  ``action["id"]`` is echoed in the view.

        With a reference (``self.twin``) the same action is done on its side
        too: first there (its agent steps recorded), then here (each step
        checked against the record), except an edit, which the twin takes over
        from here once it is accepted (the same model object on both sides).
        """
        started = time.perf_counter()
        twin = self.twin
        name = str(action.get("name", ""))
        changes_model = name == "edit" or (name == "set" and action.get("field") in ("gamma", "slip"))
        compare_steps = (twin is not None and name in AGENT_BUTTONS and self.divergence is None
                         and not self.agent_failed and not twin.agent_failed and self.agent.steps == twin.agent.steps)
        if twin is not None and not changes_model:
            twin.step_record = StepRecord() if compare_steps else None
            twin._handle(action)
        check = twin.step_record if twin is not None and compare_steps and not twin.agent_failed else None
        self._handle(action, check_steps=check)
        if twin is not None:
            twin.step_record = None
            if changes_model and twin.mdp is not self.mdp:  # the edit was accepted here: the twin follows
                twin.follow_model(self)
        self.compute_ms = 1000.0 * (time.perf_counter() - started)

    def _handle(self, action: Mapping[str, Any], check_steps: StepRecord | None = None) -> None:
        """One side's part of ``handle``: the action on this side's code, every failure its message."""
        self.seq += 1
        self.answer_to = action.get("id")
        name = str(action.get("name", ""))
        self._check, self._check_start = check_steps, self.agent.steps
        try:
            message = self._do(name, action)
            self.message, self.message_kind = message, "info"
            if name in DP_BUTTONS:
                self.dp_trail += (name,)
        except impl.NotImplementedYet as error:
            if name in DP_BUTTONS or name in AGENT_BUTTONS:
                self.failed[name] = str(error)
            self.message, self.message_kind = str(error), "missing"
            self._failed_on(name)
        except (impl.ImplementationError, StudentError) as error:
            self.message, self.message_kind = str(error), "error"
            if name in AGENT_BUTTONS:
                self.agent = dataclasses.replace(self.agent, s=None, a_next=None)  # the env starts a new episode
            self._failed_on(name)
        except ValueError as error:
            prefix = "edit refused: " if name in ("edit", "set") and action.get("field") in (None, "gamma", "slip") \
                else ""
            self.message, self.message_kind = f"{prefix}{' '.join(str(error).split())}", "error"
            self._failed_on(name)
        finally:
            self._check = None

    def _failed_on(self, name: str) -> None:
        """Mark that ``name`` failed on this side: the two sides are no longer at the same point."""
        if name in DP_BUTTONS:
            self.dp_trail += (f"{name} failed",)
        elif name in AGENT_BUTTONS:
            self.agent_failed = True

    def _do(self, name: str, action: Mapping[str, Any]) -> str:
        if name in DP_BUTTONS or name in AGENT_BUTTONS:
            why = self.disabled().get(name)
            if why is not None:
                raise impl.NotImplementedYet(why)
        if name == "sweep":
            self.V, self.max_change = dp_sweep(self.code, self.mdp, self.policy, self.V)
            self.sweeps += 1
            self.layer = "dp"
            self.dp_what = (f"{self.sweeps} sweep{'s' if self.sweeps > 1 else ''} of bellman_expectation_backup "
                            f"from {self.sweep_base}")
            return f"sweep {self.sweeps}: max change {self.max_change:.4g}"
        if name == "evaluate":
            old = self.V
            self.V = dp_evaluate(self.code, self.mdp, self.policy)
            self.max_change, self.layer, self.dp_what = _max_change(self.V, old), "dp", "V_pi from policy_evaluation"
            self.sweeps, self.sweep_base = 0, "policy_evaluation's V"
            return "policy_evaluation: V_pi of the policy drawn"
        if name == "improve":
            old_policy = self.policy
            self.Q_dp, self.policy = dp_improve(self.code, self.mdp, self.V)
            changed = int(np.sum(np.any(np.abs(self.policy - old_policy) > 1e-12, axis=1) & ~self.mdp.terminal))
            self.layer = "dp"
            return (f"greedy_policy(q_from_v(V)): {changed} state{'s' if changed != 1 else ''} changed; "
                    "V is kept (evaluate or sweep for the new policy's)")
        if name == "value_iteration":
            old = self.V
            self.V, self.policy = dp_value_iteration(self.code, self.mdp)
            self.max_change, self.Q_dp, self.layer = _max_change(self.V, old), None, "dp"
            self.dp_what, self.sweeps, self.sweep_base = "V* from value_iteration", 0, "value_iteration's V"
            return "value_iteration: V* and its greedy policy"
        if name == "reset":
            self.reset_dp()
            self.layer = "dp"
            return "V = 0, uniform random policy"
        if name in AGENT_BUTTONS:
            return self._agent(name, action)
        if name == "agent_reset":
            self.reset_agent()
            self.layer = "agent"
            return f"{ALGORITHMS[self.algorithm][0]}: table 0, env and rng seeded again ({self.seed})"
        if name == "reload":
            self.code.reload()
            self.failed.clear()
            return f"code read again from {self.code.describe()}"
        if name == "edit":
            return self._edit(action)
        if name == "set":
            return self._set(str(action.get("field")), action.get("value"))
        raise ValueError(f"unknown action {name!r}")

    def _agent(self, name: str, action: Mapping[str, Any]) -> str:
        parameters: dict[str, Any] = dict(policy=self.policy, epsilon=self.epsilon, alpha=self.alpha,
                                          gamma=self.mdp.gamma)
        self.layer = "agent"
        on_step = self._on_step if self.step_record is not None or self._check is not None else None
        if name == "agent_step":
            self.agent = agent_step(self.code, self.env, self.rng, self.agent, **parameters)
            if on_step is not None:
                on_step(self.agent)
            return self._transition_text()
        count = 1 if name == "agent_episode" else int(action.get("n", self.episodes_per_click))
        if not 1 <= count <= MAX_EPISODES_PER_CLICK:
            raise ValueError(f"episodes per click must be 1..{MAX_EPISODES_PER_CLICK}; got {count}")
        for _ in range(count):
            self.agent = agent_episode(self.code, self.env, self.rng, self.agent, on_step=on_step, **parameters)
        last = self.agent.returns[-1] if self.agent.returns else float("nan")
        return (f"{count} episode{'s' if count > 1 else ''} of {ALGORITHMS[self.agent.algorithm][0]}: "
                f"{len(self.agent.returns)} in all, last return {last:.3g}")

    def _on_step(self, agent: AgentState) -> None:
        """After each agent step: record it (the reference's side) or check it against the record (the student's)."""
        record = StepRecord.of(agent, self.rng)
        if self.step_record is not None:
            self.step_record.add(record)
        check = self._check
        if check is None:
            return
        index = agent.steps - self._check_start - 1
        if index >= len(check):  # the reference's click ended sooner: its runs differed already (not reached)
            self._check = None
            return
        theirs_entry = check.entries[index]
        if record[1] != check.generators[index]:
            kind = "drew"
        elif record[0] != check.transitions[index]:
            kind = "chose"
        elif not (record[2] == theirs_entry or (np.isnan(record[2]) and np.isnan(theirs_entry))
                  or abs(record[2] - theirs_entry) <= 1e-9 * max(1.0, abs(theirs_entry))):
            kind = "values"
        else:
            self.checked_steps = agent.steps
            return
        self.divergence = Divergence(agent.steps, kind, self._transition_text(agent), record[2], theirs_entry)
        self._check = None

    def _transition_text(self, agent: AgentState | None = None) -> str:
        last = (agent or self.agent).last
        if last is None:
            return ""
        names = self.mdp.action_arrows or self.mdp.action_names
        end = " (terminal)" if last.terminated else " (time limit)" if last.truncated else ""
        delta = "not a number" if last.delta is None else f"{last.delta:.4g}"
        return (f"s = {self.mdp.state_names[last.s]}, a = {names[last.a]}, r = {last.r:g}, "
                f"s' = {self.mdp.state_names[last.s_next]}{end}, δ = {delta}")

    def _edit(self, action: Mapping[str, Any]) -> str:
        if self.grid_map is None:
            raise ValueError(self.edit_reason or "this model cannot be edited")
        row, col, tool = int(action["row"]), int(action["col"]), action.get("tool", "cycle")
        if tool == "cycle":
            new_map = self.grid_map.cycled(row, col)
            what = f"cell ({row}, {col}) is now {_kind_word(new_map.char(row, col))}"
        elif tool == "reward":
            reward = action.get("reward")
            value = None if reward in (None, "") else _number(reward, "reward")
            new_map = self.grid_map.with_cell_reward(row, col, value)
            what = f"entering ({row}, {col}) pays {value:g}" if value is not None else \
                f"entering ({row}, {col}) pays the map's own reward again"
        else:
            raise ValueError(f"unknown edit tool {tool!r}; use cycle or reward")
        return self._rebuild(new_map, what)

    def _rebuild(self, new_map: GridMap, what: str) -> str:
        mdp = new_map.build()  # ValueError (one line) refuses the edit: the lab keeps the old model
        self.grid_map = new_map
        self.failed.clear()
        self._set_model(mdp)
        return f"{what}; model rebuilt ({mdp.n_states} states), values reset"

    def _set(self, field: str, value: Any) -> str:
        if field in ("gamma", "slip"):
            if self.grid_map is None:
                if field == "slip":
                    raise ValueError(self.edit_reason or "no slip to change")
                mdp = self.mdp.with_gamma(_number(value, "γ"))
                problem = lab_problem(mdp)
                if problem is not None:
                    raise ValueError(problem)
                self._set_model(mdp)
                return f"γ = {mdp.gamma:g}; values reset"
            number = _number(value, "γ" if field == "gamma" else "slip")
            return self._rebuild(self.grid_map.with_parameters(**{field: number}),
                                 f"{'γ' if field == 'gamma' else 'slip'} = {number:g}")
        if field == "epsilon":
            epsilon = _number(value, "ε")
            if not 0.0 <= epsilon <= 1.0:
                raise ValueError(f"ε must be in [0, 1]; got {epsilon}")
            self.epsilon = epsilon
            return f"ε = {epsilon:g}"
        if field == "alpha":
            alpha = _number(value, "α")
            if not 0.0 < alpha <= 1.0:
                raise ValueError(f"α must be in (0, 1]; got {alpha}")
            self.alpha = alpha
            return f"α = {alpha:g}"
        if field == "episodes":
            count = int(_number(value, "episodes"))
            if not 1 <= count <= MAX_EPISODES_PER_CLICK:
                raise ValueError(f"episodes per click must be 1..{MAX_EPISODES_PER_CLICK}; got {count}")
            self.episodes_per_click = count
            return f"{count} episodes per click"
        if field == "algorithm":
            if value not in ALGORITHMS:
                raise ValueError(f"unknown algorithm {value!r}; choose from {', '.join(ALGORITHMS)}")
            self.algorithm = str(value)
            self.reset_agent()
            self.layer = "agent"
            return f"agent: {ALGORITHMS[self.algorithm][0]} (table 0)"
        if field == "layer":
            if value not in ("dp", "agent"):
                raise ValueError(f"layer must be dp or agent; got {value!r}")
            self.layer = str(value)
            return ""
        if field == "show_q":
            self.show_q = bool(value)
            return ""
        raise ValueError(f"unknown setting {field!r}")

    # ------------------------------------------------------------------ the view
    def _reference_view(self, mine: tuple, theirs: tuple | None, show_q: bool) -> dict[str, Any]:
        """The reference's grid (what it shows on the same layer) and the comparison line."""
        if self.twin is None or theirs is None:
            return {"status": self.reference_status, "line": self.reference_line}
        twin = self.twin
        V, Q, policy = mine
        tV, tQ, tpolicy, ttitle = theirs
        grid = self.mdp.grid
        assert grid is not None  # checked in __init__
        position = None
        if twin.agent.s is not None:
            position = list(grid.cells[twin.agent.s])
        elif twin.agent.last is not None:
            position = list(grid.cells[twin.agent.last.s_next])
        block: dict[str, Any] = {
            "status": "shown", "line": self.reference_line, "label": twin.code.describe(), "title": ttitle,
            "values": _json_numbers(tV), "q": _json_rows(tQ),
            "policy": _json_rows(tpolicy),
            "position": position, "ended": twin.agent.s is None and twin.agent.last is not None,
            "message": twin.message, "message_kind": twin.message_kind, "differ": [], "compare": ""}
        table = "V" if self.layer == "dp" or self.agent.algorithm == "td0" else "Q"
        if self.layer == "dp":
            if self.dp_trail != twin.dp_trail:
                block["compare"] = ("not compared: a press failed on one side since the last reset, so the two "
                                    "grids are not at the same point (reset to compare again)")
                return block
            presses = len(self.dp_trail)
            head = f"after the same {presses} press{'es' if presses != 1 else ''}: " if presses else ""
        else:
            if self.agent_failed or twin.agent_failed:  # (after the runs diverged, their step counts differ)
                block["compare"] = ("not compared: an agent click failed on one side since the last agent reset "
                                    "(reset agent to compare again)")
                return block
            head = ""
        v_states, v_gap = differing_states(V, tV)
        q_states, q_gap = differing_states(Q, tQ) if (show_q or table == "Q") else ([], None)
        p_states = differing_policies(policy, tpolicy, self.mdp.terminal)
        parts = []
        if v_gap is not None:
            parts.append(f"max |V_you − V_ref| = {_amount(v_gap)}")
        if q_gap is not None:
            parts.append(f"max |Q_you − Q_ref| = {_amount(q_gap)}")
        if policy is not None and tpolicy is not None:
            parts.append("policy: the same" if not p_states else
                         f"policy differs in {len(p_states)} state{'s' if len(p_states) != 1 else ''}")
        differ = sorted(set(v_states) | set(q_states) | set(p_states))
        if self.layer == "agent" and self.divergence is not None and self.divergence.kind in ("drew", "chose"):
            differ = []  # different samples: their differences are no sign of a mistake, so none is outlined
        line = head + "; ".join(parts)
        if differ:
            line += " (outlined where they differ)"
        if self.layer == "agent":
            line = self._divergence_line(table) + line
        block["differ"], block["compare"] = differ, line
        return block

    def _divergence_line(self, table: str) -> str:
        """Whether the two runs are the same samples (then a table difference is the code's), or from which step not."""
        found = self.divergence
        if found is None:
            return (f"the runs agree draw for draw ({self.checked_steps} steps): " if self.checked_steps else "")
        if found.kind == "drew":
            return (f"the runs drew differently from step {found.step} (your epsilon_greedy uses rng otherwise than "
                    "the reference's): from there they are different samples, so their values may differ with "
                    f"neither wrong; ")
        if found.kind == "chose":
            return (f"from step {found.step} your epsilon_greedy chose another action than the reference's with the "
                    "generator in the same state: the runs are different samples from there; ")
        name = {"td0": "td0_update", "sarsa": "sarsa_update", "q_learning": "q_learning_update"}[self.agent.algorithm]
        return (f"same draws and transitions up to step {found.step} ({found.transition}), where your {name} wrote "
                f"{table} = {found.mine:.6g}, the reference's {found.theirs:.6g}; ")

    def shown(self, layer: str | None = None) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, str]:
        """(V, Q, policy, title) of the layer drawn (``layer``, default this lab's): the DP's, or the agent's table."""
        if (layer or self.layer) == "agent":
            name = ALGORITHMS[self.agent.algorithm][0]
            if self.agent.algorithm == "td0":
                title = f"{name}: V of the policy drawn ({len(self.agent.returns)} episodes)"
                return self.agent.table, None, self.policy, title
            greedy = None
            if self.code.unwritten("dp", "greedy_policy") is None:
                try:
                    greedy = _as_policy(self.code.call("dp", "greedy_policy", self.agent.table.copy()), self.mdp,
                                        "greedy_policy")
                except (impl.ImplementationError, StudentError):
                    greedy = None
            return None, self.agent.table, greedy, f"{name}: Q ({len(self.agent.returns)} episodes)" + (
                "" if greedy is not None else "; arrows need greedy_policy")
        return self.V, self.Q_dp, self.policy, self.dp_what

    def _cells(self) -> list[dict[str, Any]]:
        """The map's cells as the front end draws them (the same list object until the model changes)."""
        mdp = self.mdp
        assert mdp.grid is not None  # checked in __init__
        cached = self._cells_of
        if cached is not None and cached[0] is mdp and cached[1] is self.grid_map:
            return cached[2]
        labels = dict(mdp.grid.labels or {})
        cell_rewards = self.grid_map.rewards_by_cell() if self.grid_map is not None else {}
        state_at = {cell: s for s, cell in enumerate(mdp.grid.cells)}
        cells = []
        for r in range(mdp.grid.n_rows):
            for c in range(mdp.grid.n_cols):
                s = state_at.get((r, c))
                char = self.grid_map.char(r, c) if self.grid_map is not None else labels.get((r, c), ".")
                if s is None:
                    kind = "wall"
                elif mdp.terminal[s]:
                    kind = "goal" if labels.get((r, c)) == "G" else "pit"
                else:
                    kind = "start" if labels.get((r, c)) == "S" else "free"
                cells.append({"row": r, "col": c, "state": s, "kind": kind, "char": char,
                              "label": labels.get((r, c)), "terminal": bool(s is not None and mdp.terminal[s]),
                              "reward": cell_rewards.get((r, c))})
        self._cells_of = (mdp, self.grid_map, cells)
        return cells

    def view(self) -> dict[str, Any]:
        """Everything the front end draws, as JSON-ready data (non-finite numbers as strings)."""
        mdp = self.mdp
        assert mdp.grid is not None  # checked in __init__
        V, Q, policy, title = self.shown()
        cells = self._cells()
        from course_rl.plotting import value_range

        live = ~np.asarray(mdp.terminal, dtype=bool)
        show_q = bool(Q is not None and (self.show_q or (self.layer == "agent" and self.agent.algorithm != "td0")))
        scale_source = ([] if V is None else [V[live]]) + ([Q[live]] if show_q and Q is not None else [])
        twin_shown = self.twin.shown(self.layer) if self.twin is not None else None  # the layer the student sees
        if twin_shown is not None:  # one colour scale for both grids: equal colours are equal values
            tV, tQ = twin_shown[0], twin_shown[1]
            scale_source += ([] if tV is None else [tV[live]]) + ([tQ[live]] if show_q and tQ is not None else [])
        low, high = value_range(*scale_source)
        magnitude = max((abs(x) for arr in scale_source for x in np.ravel(arr) if np.isfinite(x)), default=0.0)
        decimals = 2 if magnitude < 10 else 1 if magnitude < 100 else 0
        agent = self.agent
        position = None
        if agent.s is not None:
            position = list(mdp.grid.cells[agent.s])
        elif agent.last is not None:
            position = list(mdp.grid.cells[agent.last.s_next])
        return {
            "title": f"{self.name}: {title}",
            "n_rows": mdp.grid.n_rows, "n_cols": mdp.grid.n_cols, "cells": cells,
            "arrows": list(mdp.action_arrows or mdp.action_names),
            "layer": self.layer, "show_q": show_q,
            "values": _json_numbers(V), "q": _json_rows(Q),
            "policy": _json_rows(policy),
            "vrange": [low, high], "decimals": decimals,
            "dp": {"sweeps": self.sweeps, "what": self.dp_what,
                   "max_change": None if self.max_change is None else _json_number(self.max_change)},
            "agent": {"algorithm": agent.algorithm, "position": position, "episodes": len(agent.returns),
                      "steps": agent.steps, "returns": _json_numbers(agent.returns),
                      "last": self._transition_text() if agent.last is not None else "",
                      "ended": agent.s is None and agent.last is not None},
            "params": {"gamma": mdp.gamma, "slip": None if self.grid_map is None else self.grid_map.slip,
                       "epsilon": self.epsilon, "alpha": self.alpha, "episodes": self.episodes_per_click,
                       "algorithm": self.algorithm, "algorithms": {k: v[0] for k, v in ALGORITHMS.items()}},
            "disabled": self.disabled(),
            "message": self.message, "message_kind": self.message_kind,
            "implementation": self.code.describe(),
            "reference": self._reference_view((V, Q, policy), twin_shown, show_q),
            "seq": self.seq, "answer_to": self.answer_to, "compute_ms": round(self.compute_ms, 3),
        }


def _amount(value: float | None) -> str:
    return "not a number" if value is None or np.isnan(value) else f"{value:.3g}"


def _json_number(value: float) -> float | str:
    """A number for JSON: itself, or "nan" / "inf" / "-inf" (JSON has no such numbers; the front end shows the text)."""
    return float(value) if np.isfinite(value) else str(float(value))


def _json_numbers(values: Any) -> list | None:
    """A flat list for JSON (non-finite numbers as their text), or None."""
    if values is None:
        return None
    flat = np.asarray(values, dtype=float).ravel()
    if np.isfinite(flat).all():
        return flat.tolist()  # one C loop: the usual case, every click
    return [_json_number(x) for x in flat]


def _json_rows(table: Any) -> list | None:
    """The rows of an (S, A) table for JSON, each as ``_json_numbers`` makes it, or None."""
    if table is None:
        return None
    array = np.asarray(table, dtype=float)
    return array.tolist() if np.isfinite(array).all() else [_json_numbers(row) for row in array]


def _number(value: Any, label: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{label} must be a number; got {value!r}") from None
    if not np.isfinite(number):
        raise ValueError(f"{label} must be finite; got {value!r}")
    return number


def _kind_word(char: str) -> str:
    return {".": "empty", "#": "a wall", "H": "a pit", "G": "a goal", "S": "the start"}.get(char, repr(char))
