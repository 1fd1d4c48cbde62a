"""Write tests/correct_variants/<module>.py: correct solutions that use their randomness differently.

Each file is ``solutions/<module>.py`` with its sample-based functions drawing
random numbers another way (inverse CDF, Gumbel-max, another order of rng
calls) and value_iteration breaking ties to the highest action.  The grader
must give every one of them full marks.  Regenerate with

    python tests/correct_variants/make_variants.py
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

# Each expression breaks inside its parentheses, so the generated lines stay within the line length.
INVERSE_CDF = ("int(min(np.searchsorted(np.cumsum({p}), rng.random() * np.sum({p}), side='right'),\n"
               "                n_actions - 1))")
GUMBEL = ("int(np.argmax(np.where({p} > 0, np.log(np.maximum({p}, 1e-300)), -np.inf)\n"
          "                + rng.gumbel(size=n_actions)))")

EDITS = {
    "dp": [  # value_iteration: another optimal policy where actions tie (highest index)
        ("            return V_new, greedy_policy(q_from_v(mdp, V_new))",
         "            Q = q_from_v(mdp, V_new)\n"
         "            best = Q.shape[1] - 1 - np.argmax(Q[:, ::-1], axis=1)\n"
         "            return V_new, np.eye(Q.shape[1])[best]"),
    ],
    "mc": [("a = int(rng.choice(n_actions, p=policy[s]))", "a = " + INVERSE_CDF.format(p="policy[s]"))],
    "td": [("a = int(rng.choice(n_actions, p=policy[s]))", "a = " + GUMBEL.format(p="policy[s]"))],
    "q_learning": [
        # tie-break drawn first, then explore/exploit: another order of rng calls
        ("    if rng.random() < epsilon:\n        return int(rng.integers(len(q_values)))\n"
         "    best_actions = np.flatnonzero(q_values == q_values.max())\n"
         "    return int(best_actions[rng.integers(len(best_actions))])",
         "    best_actions = np.flatnonzero(q_values == q_values.max())\n"
         "    greedy = int(rng.permutation(best_actions)[0])\n"
         "    explore = rng.random() < epsilon\n"
         "    return int(rng.choice(len(q_values))) if explore else greedy"),
        ("return int(rng.choice(len(q_values), p=p))",
         "n_actions = len(q_values)\n    return " + GUMBEL.format(p="p")),
    ],
    "reinforce": [("a = int(rng.choice(n_actions, p=pi[s]))", "a = " + INVERSE_CDF.format(p="pi[s]"))],
}


def main() -> None:
    for module, edits in EDITS.items():
        source = (ROOT / "solutions" / f"{module}.py").read_text()
        for old, new in edits:
            if source.count(old) != 1:
                raise SystemExit(f"{module}: edit matches {source.count(old)} places: {old[:60]!r}")
            source = source.replace(old, new)
        header = "# CORRECT VARIANT (tests/correct_variants/make_variants.py): other sampling, same contract.\n"
        (HERE / f"{module}.py").write_text(header + source)
    print("written:", ", ".join(EDITS))


if __name__ == "__main__":
    main()
