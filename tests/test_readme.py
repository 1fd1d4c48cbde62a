"""The README's quick start is the CI contract: .ci/run must run its test command verbatim."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _bash_blocks(text: str) -> list[str]:
    blocks, inside, current = [], False, []
    for line in text.splitlines():
        if line.strip().startswith("```"):
            if inside:
                blocks.append("\n".join(current).strip())
                current = []
            inside = not inside and line.strip() == "```bash"
            continue
        if inside:
            current.append(line)
    return blocks


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quick_start = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = _bash_blocks(quick_start)
    assert len(commands) == 2, "the quick start has one install+demo and one install+test command"
    demo_command, test_command = commands
    assert "course-rl demo policy-evaluation" in demo_command
    assert test_command.endswith("pytest")
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci_lines, f".ci/run does not run the README's test command {test_command!r}"


def test_ci_runs_the_lint_commands_of_the_contributor_section():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Before you commit", 1)[1].split("\n## ", 1)[0]
    (command,) = _bash_blocks(section)
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    for tool in ("ruff check .", "mypy"):
        assert tool in command.split(" && "), f"the README's before-you-commit line does not run {tool!r}"
        assert f".venv/bin/{tool}" in ci_lines, f".ci/run does not run {tool!r}"
