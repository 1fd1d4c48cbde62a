"""course-rl: interactive tabular reinforcement-learning exercises.

The library that exercises, demos, notebooks and the autograder stand on:

* ``course_rl.TabularMDP``  the explicit model (P, R, gamma, terminal, initial);
* ``course_rl.TabularEnv``  a ``gymnasium.Env`` simulating any model;
* ``course_rl.catalog``     the small MDPs of the course (also registered as
  ``gymnasium.make("course_rl/<Name>-v0")``);
* ``course_rl.policies``, ``course_rl.plotting`` (matplotlib, imported on use);
* ``course_rl.impl``        loads an implementation (solutions, exercises or a
  student's folder) by path, as a plug-in.

Nothing here solves an exercise.
"""

from course_rl.mdp import GridLayout, TabularMDP

__version__ = "0.1.0"
__all__ = ["TabularMDP", "TabularEnv", "GridLayout", "__version__"]


def __getattr__(name):
    # Lazy so that `import course_rl` stays cheap (no gymnasium, no matplotlib).
    if name == "TabularEnv":
        from course_rl.env import TabularEnv

        return TabularEnv
    raise AttributeError(f"module 'course_rl' has no attribute {name!r}")
