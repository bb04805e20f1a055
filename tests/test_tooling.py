"""The maintenance habits hold: ruff is clean under the rules of pyproject.toml, and the
pre-commit hooks run the same checks as CI."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    if shutil.which("ruff"):
        return ["ruff"]
    pytest.importorskip("ruff")  # the test extra installs it
    return [sys.executable, "-m", "ruff"]


def test_ruff_check_is_clean():
    done = subprocess.run([*_ruff(), "check", "--no-cache", "--output-format", "concise", "."],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]


def test_pre_commit_runs_ruff_and_mypy():
    config = (ROOT / ".pre-commit-config.yaml").read_text()
    assert "astral-sh/ruff-pre-commit" in config and "id: ruff-check" in config
    assert "python -m mypy" in config
