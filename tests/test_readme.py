"""The README opens with exactly two commands, and .ci/run runs the second (the test command)."""
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_readme_commands_and_ci():
    text = (ROOT / "README.md").read_text()
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [s for s in block.splitlines() if s.strip()]
    assert len(commands) == 2
    assert commands[0].endswith("pdt demo") and "torch==2.13.0" in commands[0]
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert commands[1] in ci, ".ci/run must call the README's test command verbatim"
    assert "set -euo pipefail" in ci
