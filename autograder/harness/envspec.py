"""``EnvSpec`` and the parent-side encoding of the arguments a test passes to student code."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autograder.harness import protocol
from course_rl.mdp import TabularMDP


@dataclass(frozen=True)
class EnvSpec:
    """An environment to build *in the child* and hand to the student's function.

    ``target`` is a Gymnasium id (``"course_rl/RandomWalk-v0"``, ``"FrozenLake-v1"``)
    given to ``gymnasium.make(target, max_episode_steps=..., **kwargs)``, or a
    ``TabularMDP`` wrapped as ``TabularEnv(mdp, **kwargs)`` (+ ``TimeLimit`` when
    ``max_episode_steps`` is set).  The child calls ``env.reset(seed=seed)`` before
    the call (the caller seeds the env, as the exercise contract says) and wraps
    it in a recorder: ``proxy.last_call.env_trace`` lists ``(seed, steps)`` per
    episode, the first entry being that harness reset (``seed``), each later one
    an ``env.reset(...)`` made by the student's code (``None`` for a plain reset).
    """

    target: Any
    seed: int | None = 0
    max_episode_steps: int | None = None
    kwargs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.target, (str, TabularMDP)):
            raise TypeError(f"EnvSpec target must be a gymnasium id or a TabularMDP; got {type(self.target).__name__}")
        if self.seed is not None and not isinstance(self.seed, (int, np.integer)):
            raise TypeError(f"EnvSpec seed must be an int or None; got {self.seed!r}")


def _encode_mdp(mdp: TabularMDP) -> dict:
    grid = None
    if mdp.grid is not None:
        g = mdp.grid
        grid = {
            "n_rows": int(g.n_rows), "n_cols": int(g.n_cols),
            "cells": [[int(r), int(c)] for r, c in g.cells],
            "walls": [[int(r), int(c)] for r, c in sorted(g.walls)],
            "labels": None if g.labels is None else [[int(r), int(c), str(v)] for (r, c), v in g.labels.items()],
        }
    fields = {
        "P": np.asarray(mdp.P), "R": np.asarray(mdp.R), "gamma": float(mdp.gamma),
        "terminal": np.asarray(mdp.terminal), "initial": np.asarray(mdp.initial),
        "outcome_rewards": None if mdp.outcome_rewards is None else np.asarray(mdp.outcome_rewards),
        "state_names": list(mdp.state_names), "action_names": list(mdp.action_names),
        "action_arrows": None if mdp.action_arrows is None else list(mdp.action_arrows),
        "name": str(mdp.name), "grid": grid,
    }
    return {"__t__": "mdp", "fields": protocol.encode_plain(fields)}


def _encode_argument(value):
    """``extra`` hook of protocol.encode_plain for the argument-only types."""
    if isinstance(value, TabularMDP):
        return _encode_mdp(value)
    if isinstance(value, np.random.Generator):
        bitgen = value.bit_generator
        # .state is a copy: the parent's generator is not advanced by the child.
        return {"__t__": "rng", "bitgen": type(bitgen).__name__, "state": protocol.encode_plain(bitgen.state)}
    if isinstance(value, EnvSpec):
        spec = {"target": value.target, "seed": None if value.seed is None else int(value.seed),
                "max_episode_steps": value.max_episode_steps, "kwargs": dict(value.kwargs)}
        return {"__t__": "env", "spec": protocol.encode_plain(spec, extra=_encode_argument)}
    if isinstance(value, np.generic):  # numpy scalars of subclasses numpy itself defines
        return protocol.encode_plain(value.item())
    if isinstance(value, np.ndarray):  # an ndarray subclass (e.g. a view type): send as plain data
        return protocol.encode_array(np.asarray(value))
    if isinstance(value, range):
        return list(value)
    return None


def _encode_batch_argument(value):
    """``_encode_argument`` for a batched call: an EnvSpec is refused (its env trace is per call)."""
    if isinstance(value, EnvSpec):
        from autograder.harness.failures import HarnessError

        raise HarnessError("call_batch does not take EnvSpec arguments (each env's trace is per call): "
                           "make those calls one by one")
    return _encode_argument(value)


def encode_arguments(args: tuple, kwargs: dict, *, batch: bool = False) -> tuple[list, dict]:
    """A call's arguments as protocol values; ``batch``: for ``call_batch``, which refuses EnvSpecs."""
    extra = _encode_batch_argument if batch else _encode_argument
    try:
        encoded_args = [protocol.encode_plain(a, extra=extra) for a in args]
        encoded_kwargs = {str(k): protocol.encode_plain(v, extra=extra) for k, v in kwargs.items()}
    except protocol.ProtocolError as error:
        from autograder.harness.failures import HarnessError

        raise HarnessError(f"the test passed an argument the harness cannot send: {error}") from None
    return encoded_args, encoded_kwargs
