"""The code is linted and formatted as ``pyproject.toml`` says (``[tool.ruff]``), with the ruff the test extra pins:
``ruff check`` and ``ruff format --check`` over the package, the tests, the benchmarks and the experiments."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ("jaxthrow", "tests", "benchmarks", "experiments")


@pytest.mark.parametrize("command", [["check"], ["format", "--check"]], ids=["check", "format"])
def test_ruff(command):
    cmd = [sys.executable, "-m", "ruff", *command, "--no-cache", *PATHS]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
    if res.returncode != 0:
        pytest.fail(f"`ruff {' '.join(command)}` failed:\n{res.stdout}{res.stderr}", pytrace=False)
