"""The correct variants: the references with their randomness drawn another way (same contract, same law).

Each variant is a folder of modules, each module ``solutions/<module>.py``
with its sample-based functions edited textually (every edit asserted to
apply exactly once), so it is a full, correct implementation that consumes
its ``rng`` differently from the reference.  The grader must give every one
of them full marks on every grading seed it is used with:
``tests/test_grading_content.py`` grades them at the default seed, and the
seed check (``autograder/seed_check.py``, run by ``course-rl grade --seed K``
and ``gradescope-bundle --seed K``) grades them, with the reference, at the
instructor's seed before it is used.

What the exercise contract pins, and so what every variant keeps: the env's
stream (the caller seeds the env once; each episode starts with one plain
``env.reset()``; the same ``env.step`` calls), that ``rng`` is the agent's
only randomness, and the law of every draw: pi(.|s) for the actions,
epsilon-greedy with ties broken uniformly at random, softmax(beta q) for
Boltzmann, the softmax policy for REINFORCE.  What it does not pin is how the
Generator is consumed (the docstrings' ``rng.choice(A, p=...)`` is how the
reference draws, which lets a student reproduce it bit for bit, not a rule
the grader checks): the variants below differ exactly there.  A sampler with
another law (a different epsilon, a uniform sampler) or another env stream
(a seeded reset) is not correct and is not here.

Generated from today's references whenever needed, never committed as
copies.  To read them:

    python tests/correct_variants/make_correct.py OUT_DIR   # writes OUT_DIR/<variant>/<module>.py
"""

from __future__ import annotations

from pathlib import Path

from course_rl.registry import MODULES

ROOT = Path(__file__).resolve().parents[2]

# The samplers, appended to every edited module (names prefixed _cv_ so they never clash).
HELPERS = '''

# ---- samplers of the correct variants (tests/correct_variants/make_correct.py) ----
def _cv_inverse_cdf(p, u):
    """The action whose interval of the cumulative distribution holds u * sum(p), u uniform in [0, 1)."""
    p = np.asarray(p, dtype=float)
    c = np.cumsum(p)
    i = int(np.searchsorted(c, u * c[-1], side="right"))
    if i >= len(p) or p[i] <= 0:  # u * c[-1] rounded onto the very end
        i = int(np.flatnonzero(p > 0)[-1])
    return i


def _cv_gumbel(p, rng):
    """Gumbel-max: argmax_a log p(a) + G_a with G_a i.i.d. standard Gumbel is distributed as p."""
    p = np.asarray(p, dtype=float)
    logits = np.where(p > 0, np.log(np.maximum(p, 1e-300)), -np.inf)
    return int(np.argmax(logits + rng.gumbel(size=len(p))))


def _cv_sequential(p, rng):
    """One rng.uniform() comparison per action: take a with probability p(a) / (mass of a and the actions after it)."""
    p = np.asarray(p, dtype=float)
    positive = np.flatnonzero(p > 0)
    rest = float(p[positive].sum())
    for a in positive[:-1]:
        if rng.uniform() * rest < p[a]:
            return int(a)
        rest -= p[a]
    return int(positive[-1])


class _CvUniforms:
    """Uniforms pre-drawn from rng in batches of 16 (one batch per call of the function that made it)."""

    def __init__(self, rng):
        self.rng, self.left = rng, []

    def next(self):
        if not self.left:
            self.left = list(self.rng.random(16))[::-1]
        return self.left.pop()
'''

EG_REFERENCE = ("    if rng.random() < epsilon:\n        return int(rng.integers(len(q_values)))\n"
                "    best_actions = np.flatnonzero(q_values == q_values.max())\n"
                "    return int(best_actions[rng.integers(len(best_actions))])")
MC_TD_DRAW = "a = int(rng.choice(n_actions, p=policy[s]))"
REINFORCE_DRAW = "a = int(rng.choice(n_actions, p=pi[s]))"
BOLTZMANN_DRAW = "return int(rng.choice(len(q_values), p=p))"


def _each(expression: str) -> dict:
    """The same sampler (an expression of ``p`` and ``rng``) for mc, td, reinforce and boltzmann."""
    return {
        "mc": [(MC_TD_DRAW, "a = " + expression.format(p="policy[s]"))],
        "td": [(MC_TD_DRAW, "a = " + expression.format(p="policy[s]"))],
        "reinforce": [(REINFORCE_DRAW, "a = " + expression.format(p="pi[s]"))],
        "q_learning": [(BOLTZMANN_DRAW, "return " + expression.format(p="p"))],
        "ppo": [(REINFORCE_DRAW, "a = " + expression.format(p="pi[s]"))],   # ppo draws as reinforce does
    }


def _with(edits: dict, **more) -> dict:
    out = {module: list(items) for module, items in edits.items()}
    for module, items in more.items():
        out.setdefault(module, []).extend(items)
    return out


# variant -> (what it does, {module: [(old, new), ...]})
VARIANTS = {
    "inverse_cdf": (
        "inverse CDF on rng.random(); epsilon_greedy reuses its exploration uniform for the action; "
        "value_iteration breaks ties to the highest action",
        _with(_each("_cv_inverse_cdf({p}, rng.random())"),
              q_learning=[(EG_REFERENCE,
                           "    u = rng.random()\n"
                           "    if u < epsilon:  # given u < epsilon, u / epsilon is uniform on [0, 1)\n"
                           "        return min(int(u / epsilon * len(q_values)), len(q_values) - 1)\n"
                           "    best_actions = np.flatnonzero(q_values == q_values.max())\n"
                           "    return int(best_actions[min(int(rng.random() * len(best_actions)), "
                           "len(best_actions) - 1)])")],
              dp=[("            return V_new, greedy_policy(q_from_v(mdp, V_new))",
                   "            Q = q_from_v(mdp, V_new)\n"
                   "            best = Q.shape[1] - 1 - np.argmax(Q[:, ::-1], axis=1)\n"
                   "            return V_new, np.eye(Q.shape[1])[best]")]),
    ),
    "gumbel": (
        "Gumbel-max; epsilon_greedy draws its tie-break first (a permutation), then explore/exploit",
        _with(_each("_cv_gumbel({p}, rng)"),
              q_learning=[(EG_REFERENCE,
                           "    best_actions = np.flatnonzero(q_values == q_values.max())\n"
                           "    greedy = int(rng.permutation(best_actions)[0])\n"
                           "    explore = rng.random() < epsilon\n"
                           "    return int(rng.choice(len(q_values))) if explore else greedy")]),
    ),
    "sequential_uniform": (
        "one rng.uniform() comparison per action; epsilon_greedy as one rng.choice over its explicit distribution",
        _with(_each("_cv_sequential({p}, rng)"),
              q_learning=[(EG_REFERENCE,
                           "    greedy = (q_values == q_values.max()).astype(float)\n"
                           "    probs = epsilon / len(q_values) + (1.0 - epsilon) * greedy / greedy.sum()\n"
                           "    return int(rng.choice(len(q_values), p=probs / probs.sum()))")]),
    ),
    "predrawn": (
        "uniforms pre-drawn in batches (per call) and located in the cumulative distribution; "
        "epsilon_greedy and boltzmann draw their uniforms as one array",
        {
            "mc": [("    s, _ = env.reset()\n    while max_steps is None",
                    "    draws = _CvUniforms(rng)\n    s, _ = env.reset()\n    while max_steps is None"),
                   (MC_TD_DRAW, "a = _cv_inverse_cdf(policy[s], draws.next())")],
            "td": [("    V = np.zeros(policy.shape[0])\n    for _ in range(num_episodes):",
                    "    draws = _CvUniforms(rng)\n    V = np.zeros(policy.shape[0])\n"
                    "    for _ in range(num_episodes):"),
                   (MC_TD_DRAW, "a = _cv_inverse_cdf(policy[s], draws.next())")],
            "reinforce": [("    theta = np.zeros((n_states, n_actions))\n",
                           "    draws = _CvUniforms(rng)\n    theta = np.zeros((n_states, n_actions))\n"),
                          (REINFORCE_DRAW, "a = _cv_inverse_cdf(pi[s], draws.next())")],
            "ppo": [("    theta = np.zeros((n_states, n_actions))\n",
                     "    draws = _CvUniforms(rng)\n    theta = np.zeros((n_states, n_actions))\n"),
                    (REINFORCE_DRAW, "a = _cv_inverse_cdf(pi[s], draws.next())")],
            "q_learning": [(EG_REFERENCE,
                            "    u = rng.random(3)  # explore?, which action if so, which greedy tie\n"
                            "    if u[0] < epsilon:\n"
                            "        return min(int(u[1] * len(q_values)), len(q_values) - 1)\n"
                            "    best_actions = np.flatnonzero(q_values == q_values.max())\n"
                            "    return int(best_actions[min(int(u[2] * len(best_actions)), len(best_actions) - 1)])"),
                           (BOLTZMANN_DRAW, "return _cv_inverse_cdf(p, rng.random(2)[1])")],
        },
    ),
}


class StaleEdit(Exception):
    """An edit no longer matches the reference exactly once (the reference changed): the message says where."""


def variant_sources(folder: Path, project_root: Path = ROOT) -> dict[Path, str]:
    """``folder/<variant>/<module>.py`` -> its text: today's reference with the variant's edits and the samplers."""
    sources = {}
    for name, (what, edits) in VARIANTS.items():
        unknown = sorted(set(edits) - set(MODULES))
        if unknown:
            raise StaleEdit(f"correct variant {name}: {unknown[0]!r} is not an exercise module (course_rl/registry.py)")
        for module, items in edits.items():
            source = (Path(project_root) / "solutions" / f"{module}.py").read_text()
            for old, new in items:
                count = source.count(old)
                if count != 1:
                    raise StaleEdit(f"correct variant {name}/{module}: an edit matches {count} places in "
                                    f"solutions/{module}.py (update tests/correct_variants/make_correct.py): "
                                    f"{old[:50]!r}")
                source = source.replace(old, new)
            header = f"# CORRECT VARIANT (tests/correct_variants/make_correct.py): {name}: {what}.\n"
            sources[Path(folder) / name / f"{module}.py"] = header + source + HELPERS
    return sources


def write_variants(folder: Path, project_root: Path = ROOT) -> dict[str, Path]:
    """Write every variant under ``folder``; returns {variant: its folder}."""
    sources = variant_sources(folder, project_root)
    for path, text in sources.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return {name: Path(folder) / name for name in VARIANTS}


def main() -> None:
    import sys

    if len(sys.argv) != 2:
        raise SystemExit("usage: python tests/correct_variants/make_correct.py OUT_DIR")
    try:
        written = write_variants(Path(sys.argv[1]))
    except StaleEdit as error:
        raise SystemExit(str(error)) from None
    print("written:", ", ".join(f"{name} ({', '.join(sorted(p.name[:-3] for p in folder.glob('*.py')))})"
                                for name, folder in written.items()))


if __name__ == "__main__":
    main()
