"""``course-rl envs [NAME]``: list the catalog, or show one entry's specification."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "name", nargs="?", metavar="NAME",
        help="a catalog name (e.g. CliffWalking-v0): print its specification and a text picture",
    )


def run(args: argparse.Namespace) -> int:
    from course_rl import envs

    if args.name is None:
        width = max(len(name) for name in envs.names())
        for name in envs.names():
            print(f"{name:<{width}}  {envs.summary(name)}")
        print("\nGymnasium ids: course_rl/<name> (after `import course_rl.envs`). "
              "Details: course-rl envs NAME")
        return 0
    try:
        mdp = envs.make_mdp(args.name)
    except ValueError as error:
        sys.stderr.write(f"course-rl: error: {error}\n")
        return 2
    from course_rl.env import TabularEnv

    name = args.name.removeprefix(envs.NAMESPACE + "/")
    print(f"{name}  (gymnasium id: {envs.NAMESPACE}/{name}, max_episode_steps={envs.max_episode_steps(name)})")
    print()
    print(envs.describe(name))
    print()
    print(f"S = {mdp.n_states} states, A = {mdp.n_actions} actions "
          f"({', '.join(f'{a} {n}' for a, n in enumerate(mdp.action_names))}), gamma = {mdp.gamma}")
    env = TabularEnv(mdp, render_mode="ansi")
    env.reset(seed=0)
    print("\nAfter reset(seed=0) (@ = the agent):")
    print(env.render(), end="")
    return 0
