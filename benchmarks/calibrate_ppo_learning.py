"""Calibrate ppo's learning test (autograder/tests/test_ppo.py::test_ppo_learns) and compare with REINFORCE.

Part 1 (the test's false-failure rate).  The test runs ppo LEARN_RUNS times on
a fixed tree MDP and needs LEARN_NEEDED runs whose final policy is better than
the uniform one it starts from (J exact).  Here the same run is repeated over N seeds with the
reference and with a correct variant that draws its actions another way
(Gumbel-max instead of ``rng.choice``: another stream, the same law).  With k failures in n runs, p_lower
is the one-sided Clopper-Pearson lower bound on the success rate at confidence
1 - 1e-3; the printed P(Bin(LEARN_RUNS, p_lower) < LEARN_NEEDED) must be below
the test's declared delta, and p_lower above the test's LEARN_SUCCESS_FLOOR.

Part 2 (the truth the test illustrates: several epochs per batch reuse the
data).  Episodes until the policy first reaches LEARN_FRACTION of J* (J exact,
after each iteration or episode), median and 90% quantile over seeds, for PPO
with the test's settings, the same PPO with 1 epoch per batch, and REINFORCE
with a baseline at each learning rate of a grid.

    python benchmarks/calibrate_ppo_learning.py [N] [--compare M] [--path solutions]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autograder.tests import test_ppo as T  # noqa: E402  (the test's constants and its oracle's J)
from course_rl.env import TabularEnv  # noqa: E402

CHOICE = "a = int(rng.choice(n_actions, p=pi[s]))"
# Gumbel-max: argmax_a log pi(a|s) + G_a, G_a iid Gumbel, has the law pi(.|s) and draws A numbers per step, so
# its stream (and every episode after the first draw) differs from rng.choice's (one uniform per step).
GUMBEL = ("a = int(np.argmax(np.where(pi[s] > 0, np.log(np.maximum(pi[s], 1e-300)), -np.inf) "
          "+ rng.gumbel(size=n_actions)))")


def load(path: Path, edits=()) -> types.ModuleType:
    source = path.read_text()
    for old, new in edits:
        assert source.count(old) == 1, f"{path}: {old!r} must occur once"
        source = source.replace(old, new)
    module = types.ModuleType(path.stem)
    module.__dict__["__name__"] = f"calibrated_{path.stem}"
    exec(compile(source, str(path), "exec"), module.__dict__)
    return module


def binomial_upper_tail(n: int, p: float, k: int) -> float:
    """P(X >= k) for X ~ Bin(n, p), summed in log space (n in the thousands)."""
    if p <= 0.0:
        return float(k <= 0)
    if p >= 1.0:
        return 1.0
    logs = [math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * math.log(p)
            + (n - j) * math.log1p(-p) for j in range(k, n + 1)]
    top = max(logs)
    return float(math.exp(top) * sum(math.exp(x - top) for x in logs))


def clopper_pearson_lower(successes: int, n: int, alpha: float) -> float:
    """The one-sided lower confidence bound: the p with P(Bin(n, p) >= successes) = alpha (bisection)."""
    if successes == 0:
        return 0.0
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if binomial_upper_tail(n, mid, successes) <= alpha else (lo, mid)
    return lo


def env(mdp, seed):
    e = TabularEnv(mdp)
    e.reset(seed=seed)
    return e


def part1(ppo_modules, n: int) -> None:
    mdp = T.learn_mdp()
    start_J = T.exact_return(mdp, np.full((mdp.n_states, mdp.n_actions), 1 / mdp.n_actions))
    target = T.LEARN_FRACTION * T.optimal_return(mdp)
    L = T.LEARN
    print(f"Part 1: {n} seeds per implementation, {L['episodes_per_iteration'] * L['num_iterations']} episodes each; "
          f"success (the test's): final J > J(uniform) = {start_J:.4g}; also shown: final J >= {target:.4g} "
          f"(95% of J*)")
    total_ok = total = 0
    for name, module in ppo_modules.items():
        start, ok, reached, worst = time.time(), 0, 0, math.inf
        for seed in range(n):
            theta, _, _ = module.ppo(env(mdp, seed), T.GAMMA, L["lam"], L["clip_epsilon"], L["learning_rate"],
                                     L["epochs"], L["episodes_per_iteration"], L["num_iterations"],
                                     np.random.default_rng([seed, 1]))
            J = T.exact_return(mdp, T.policy(theta))
            ok += J > start_J
            reached += J >= target
            worst = min(worst, J)
        total_ok, total = total_ok + ok, total + n
        print(f"  {name:<12} {ok}/{n} runs improve J (worst final J {worst:.4g}); {reached}/{n} reach 95% of J*; "
              f"{time.time() - start:.0f} s")
    p_lower = clopper_pearson_lower(total_ok, total, 1e-3)
    fail = T.binomial_lower_tail(T.LEARN_RUNS, p_lower, T.LEARN_NEEDED)
    floor_fail = T.binomial_lower_tail(T.LEARN_RUNS, T.LEARN_SUCCESS_FLOOR, T.LEARN_NEEDED)
    print(f"  all: {total_ok}/{total} improve; p_lower (Clopper-Pearson, 1 - 1e-3) = {p_lower:.5f} (the test's floor "
          f"{T.LEARN_SUCCESS_FLOOR}); P(Bin({T.LEARN_RUNS}, p_lower) < {T.LEARN_NEEDED}) = {fail:.2e}; at the floor: "
          f"{floor_fail:.2e}")


def part2(ppo_path: Path, reinforce, m: int, learning_rates) -> None:
    mdp = T.learn_mdp()
    target = T.LEARN_FRACTION * T.optimal_return(mdp)
    L = T.LEARN
    max_episodes = 400
    hooked = load(ppo_path, [("        theta_old = theta.copy()\n",
                              "        theta_old = theta.copy()\n        _hook(theta, len(episode_returns))\n")])

    def ppo_cost(seed, epochs):
        hit = [math.inf]

        def hook(theta, episodes):
            if hit[0] == math.inf and T.exact_return(mdp, T.policy(theta)) >= target:
                hit[0] = episodes

        hooked._hook = hook
        hooked.ppo(env(mdp, seed), T.GAMMA, L["lam"], L["clip_epsilon"], L["learning_rate"], epochs,
                   L["episodes_per_iteration"], max_episodes // L["episodes_per_iteration"] + 1,
                   np.random.default_rng([seed, 1]))
        return hit[0]

    def reinforce_cost(seed, lr):
        e, rng = env(mdp, seed), np.random.default_rng([seed, 1])
        theta, mean = np.zeros((mdp.n_states, mdp.n_actions)), 0.0
        for episode in range(max_episodes + 1):
            pi = T.policy(theta)
            if T.exact_return(mdp, pi) >= target:
                return episode
            s, _ = e.reset()
            steps = []
            while True:
                a = int(rng.choice(mdp.n_actions, p=pi[s]))
                s2, r, terminated, truncated, _ = e.step(a)
                steps.append((s, a, r))
                if terminated or truncated:
                    break
                s = s2
            states, actions, rewards = (list(x) for x in zip(*steps))
            theta = theta + lr * reinforce.reinforce_gradient(theta, states, actions, rewards, T.GAMMA, True, mean)
            discounted = float(np.sum(np.array(rewards) * T.GAMMA ** np.arange(len(rewards))))
            mean += (discounted - mean) / (episode + 1)
        return math.inf

    def show(label, costs):
        costs = np.array(costs, dtype=float)
        never = int(np.sum(~np.isfinite(costs)))
        print(f"  {label:<34} median {np.median(costs):>5.0f}  90% {np.quantile(costs, 0.9):>5.0f}  "
              f"never within {max_episodes}: {never}/{len(costs)}")

    print(f"Part 2: episodes until J >= {target:.4g} (95% of J*), {m} seeds")
    show(f"PPO, {L['epochs']} epochs per batch", [ppo_cost(s, L["epochs"]) for s in range(m)])
    show("PPO, 1 epoch per batch", [ppo_cost(s, 1) for s in range(m)])
    for lr in learning_rates:
        show(f"REINFORCE + baseline, lr {lr:g}", [reinforce_cost(s, lr) for s in range(m)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", nargs="?", type=int, default=1000)
    parser.add_argument("--compare", type=int, default=0, metavar="M", help="part 2 with M seeds (0: skip)")
    parser.add_argument("--path", default="solutions")
    args = parser.parse_args()
    folder = (ROOT / args.path).resolve()
    ppo_path = folder / "ppo.py"
    part1({"reference": load(ppo_path), "Gumbel-max": load(ppo_path, [(CHOICE, GUMBEL)])}, args.n)
    if args.compare:
        part2(ppo_path, load(folder / "reinforce.py"), args.compare, (0.01, 0.02, 0.05, 0.1))


if __name__ == "__main__":
    main()
