#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder image
# (the zip is unpacked in /autograder/source).  It installs Python, the
# course_rl library and its dependencies into a virtual environment at
# $ROOT/venv, and makes the grader's private files (tests, oracle, committed
# data) readable by root only, so student code run as an unprivileged user
# cannot read them.  Written by `course-rl gradescope-bundle`.
#
# Versions: every package is installed at the exact version of constraints.txt
# (written by gradescope-bundle from the instructor's environment and checked
# for Python @TARGET_PYTHON@, Gradescope's Ubuntu 22.04), so a rebuild next
# term installs the same versions and grades the same.
set -euo pipefail
export PIP_DISABLE_PIP_VERSION_CHECK=1

ROOT="${COURSE_RL_AUTOGRADER_ROOT:-/autograder}"
SOURCE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
CONSTRAINTS="$SOURCE/constraints.txt"

if ! python3 -c 'import sys, venv, ensurepip; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    # python3-venv brings ensurepip, whose bundled pip seeds the venv: no
    # python3-pip, and no recommends (they pull in build-essential, gcc, g++).
    apt-get install -y -q --no-install-recommends python3 python3-venv
fi
python3 -c 'import sys; assert sys.version_info >= (3, 10), "course-rl needs Python >= 3.10, this image has " + sys.version'
if ! python3 -c 'import sys; sys.exit(sys.version.split()[0].rsplit(".", 1)[0] != "@TARGET_PYTHON@")'; then
    echo "setup.sh: warning: constraints.txt was checked for Python @TARGET_PYTHON@, this image has $(python3 --version 2>&1); pip may not find every pinned version" >&2
fi

python3 -m venv "$ROOT/venv"
# pip itself at the pinned version (if pinned), then the library.
"$ROOT/venv/bin/python" -m pip install -q -c "$CONSTRAINTS" --upgrade pip
# The bundle's pyproject.toml packages only the library (course_rl): the
# autograder itself runs from $SOURCE and is never installed where the
# unprivileged student process could read it.
"$ROOT/venv/bin/python" -m pip install -q -c "$CONSTRAINTS" "$SOURCE"
chmod -R a+rX "$ROOT/venv"
# The unprivileged student process must reach the venv (search permission on
# the root only: it can open paths it knows, not list or write the folder).
chmod a+x "$ROOT"

# Private: readable by root only (the parent grader runs as root).
for private in @PRIVATE_PATHS@; do
    if [ -e "$SOURCE/$private" ]; then
        chmod -R go-rwx "$SOURCE/$private"
    fi
done
chmod +x "$SOURCE/run_autograder"
"$ROOT/venv/bin/python" -c 'import course_rl, numpy, gymnasium; print("course-rl", course_rl.__version__, "installed")'
"$ROOT/venv/bin/python" -m pip freeze --exclude-editable | tr '\n' ' '; echo
