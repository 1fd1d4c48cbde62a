"""course-rl: interactive tabular reinforcement-learning exercises.

The library that exercises, demos, notebooks and the autograder stand on:

* ``course_rl.TabularMDP``  the explicit model (P, R, gamma, terminal, initial);
* ``course_rl.TabularEnv``  a ``gymnasium.Env`` simulating any model;
* ``course_rl.envs``        the catalog of small MDPs; ``import course_rl``
  registers them, so ``gymnasium.make("course_rl/<Name>-v0")`` works after it
  (Gymnasium >= 1.0 has no plug-in entry points; a process that has not imported
  course_rl can say ``gymnasium.make("course_rl:course_rl/<Name>-v0")``);
* ``course_rl.policies``, ``course_rl.plotting`` (matplotlib, imported on use);
* ``course_rl.impl``        loads an implementation (solutions, exercises or a
  student's folder) by path, as a plug-in.

Nothing here solves an exercise.
"""

from course_rl.mdp import GridLayout, TabularMDP
from course_rl import envs as envs  # re-exported; importing it registers the gymnasium ids "course_rl/<name>"

# The version, single source: pyproject.toml reads it (setuptools, statically), `course-rl --version`
# prints it; a release changes it here and adds its section to CHANGELOG.md.
__version__ = "0.1.0"
__all__ = ["TabularMDP", "TabularEnv", "GridLayout", "__version__"]


def __getattr__(name):
    # Lazy attribute, for symmetry with the docs; matplotlib is never imported here.
    if name == "TabularEnv":
        from course_rl.env import TabularEnv

        return TabularEnv
    raise AttributeError(f"module 'course_rl' has no attribute {name!r}")
