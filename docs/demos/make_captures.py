"""Regenerate the screen captures in docs/demos/ from the real commands.

    python docs/demos/make_captures.py           # rewrite every capture (and the front door's PNG)
    python docs/demos/make_captures.py --check   # rewrite nothing; name each stale capture, exit 1 if any

A capture is ``$ course-rl ARGS`` followed by what the command prints: its
standard output, then the summary lines it writes to standard error (the
exit status's reasons; progress messages are switched off, since they depend
on the machine's speed).  The commands run in this process, from the course
repository, on ``solutions/`` unless ``--impl`` says otherwise; the
half-written capture runs in a temporary folder holding ``my_code/`` with the
reference dp.py and td.py and the stub mc.py (DP and TD written, MC not).
tests/test_demos.py compares every capture with a fresh run, so a change of
a demo's text that is not regenerated here fails there.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = ROOT / "docs" / "demos"
sys.path.insert(0, str(ROOT))

#: capture file -> (the command's arguments after ``course-rl``, the folder it runs in: "course" or "my_code").
CAPTURES: dict[str, tuple[list[str], str]] = {
    "policy-evaluation.txt": (["demo", "policy-evaluation", "--plot", "docs/demos/policy-evaluation.png"], "course"),
    "policy-evaluation-gridworld4x4.txt": (["demo", "policy-evaluation", "--env", "Gridworld4x4-v0", "--method", "dp"],
                                           "course"),
    "half-written.txt": (["demo", "policy-evaluation", "--impl", "my_code"], "my_code"),
    "stub-error.txt": (["demo", "policy-evaluation", "--impl", "exercises"], "course"),
    "value-iteration.txt": (["demo", "value-iteration"], "course"),
    "cliff.txt": (["demo", "cliff"], "course"),
}


@contextlib.contextmanager
def _folder(kind: str) -> Iterator[Path]:
    """The folder a capture runs in: the course repository, or a temporary one with a half-written my_code/."""
    if kind == "course":
        yield ROOT
        return
    from course_rl.build import make_stub

    with tempfile.TemporaryDirectory() as tmp:
        code = Path(tmp) / "my_code"
        code.mkdir()
        for module in ("dp", "td"):
            shutil.copy(ROOT / "solutions" / f"{module}.py", code / f"{module}.py")
        source = (ROOT / "solutions" / "mc.py").read_text(encoding="utf-8")
        (code / "mc.py").write_text(make_stub(source, "solutions/mc.py"), encoding="utf-8")
        yield Path(tmp)


def render(name: str, plot_to: Path | None = None) -> str:
    """The capture ``name`` as the command prints it now.  ``plot_to``: write a ``--plot`` file there instead
    (the printed line still names the capture's path), so that a check leaves the committed PNG alone."""
    from course_rl import cli
    from course_rl.demos import common

    argv, kind = CAPTURES[name]
    run_argv = list(argv)
    if plot_to is not None and "--plot" in run_argv:
        run_argv[run_argv.index("--plot") + 1] = str(plot_to)
    out, err = io.StringIO(), io.StringIO()
    before, progress_after = Path.cwd(), common.PROGRESS_AFTER
    with _folder(kind) as folder:
        try:
            os.chdir(folder)
            common.PROGRESS_AFTER = float("inf")  # no progress lines: they depend on the machine's speed
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    cli.main(run_argv)
                except SystemExit:
                    pass
        finally:
            common.PROGRESS_AFTER = progress_after
            os.chdir(before)
    text = out.getvalue() + err.getvalue()
    if plot_to is not None and "--plot" in argv:
        text = text.replace(str(plot_to), argv[argv.index("--plot") + 1])
    return f"$ course-rl {' '.join(argv)}\n{text}"


def stale(plot_dir: Path) -> list[str]:
    """The captures whose committed text differs from a fresh run (plots go to ``plot_dir``)."""
    return [name for name in CAPTURES if (HERE / name).read_text(encoding="utf-8")
            != render(name, plot_to=plot_dir / name.replace(".txt", ".png"))]


def main(argv: list[str]) -> int:
    if argv == ["--check"]:
        with tempfile.TemporaryDirectory() as tmp:
            names = stale(Path(tmp))
        for name in names:
            print(f"docs/demos/{name} is stale: run python docs/demos/make_captures.py")
        return 1 if names else 0
    if argv:
        print(__doc__)
        return 2
    for name in CAPTURES:
        (HERE / name).write_text(render(name), encoding="utf-8")
        print(f"wrote docs/demos/{name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
