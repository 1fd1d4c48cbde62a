# The hostile submissions and their grading suite are data for tests/test_hostile.py,
# graded by the autograder in child processes: the project's own pytest run must not collect them.
collect_ignore_glob = ["*"]
