#!/usr/bin/env bash
# Gradescope runs this for every submission, as root, in /autograder:
# it grades /autograder/submission and writes /autograder/results/results.json.
# The work is done by `python -m autograder.gradescope run-autograder`, which
# calls `course-rl grade` (student code in an unprivileged, limited child) and
# always leaves a valid results.json, even if grading itself fails.
#
# COURSE_RL_AUTOGRADER_ROOT   the root instead of /autograder (tests use a temp dir)
# COURSE_RL_AUTOGRADER_PYTHON the interpreter instead of $ROOT/venv/bin/python
# Written by `course-rl gradescope-bundle`.
set -uo pipefail

ROOT="${COURSE_RL_AUTOGRADER_ROOT:-/autograder}"
PYTHON="${COURSE_RL_AUTOGRADER_PYTHON:-$ROOT/venv/bin/python}"
SOURCE="$ROOT/source"

cd "$SOURCE" || { echo "run_autograder: $SOURCE not found" >&2; exit 1; }
# The grader (autograder/) runs from the unpacked bundle, never from an install.
export PYTHONPATH="$SOURCE${PYTHONPATH:+:$PYTHONPATH}"
# Besides the bundle (which the grader closes itself), student processes must
# not touch the results folder or this script.
export COURSE_RL_PROTECT="$ROOT/results:$ROOT/run_autograder${COURSE_RL_PROTECT:+:$COURSE_RL_PROTECT}"
mkdir -p "$ROOT/results"
exec "$PYTHON" -m autograder.gradescope run-autograder --root "$ROOT"
