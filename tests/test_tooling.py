"""The maintenance habits hold: ruff is clean under the rules of pyproject.toml, and the
pre-commit hooks run the same checks as CI."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# as test_site.py's pattern, for the sources: a role followed by its backtick
SPHINX_ROLE = re.compile(r":(?:py:)?(?:func|meth|class|mod|attr|data|obj|exc|const):`")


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


def test_no_docstring_or_page_uses_a_sphinx_role():
    """mkdocstrings renders Sphinx roles as text: cross-references are written
    [`name`][] (or [`text`][target]) instead, in every module, rendered or not yet."""
    sources = sorted((ROOT / "src" / "psom").rglob("*.py")) + sorted((ROOT / "docs").rglob("*.md"))
    found = [f"{path.relative_to(ROOT)}:{n}" for path in sources
             for n, line in enumerate(path.read_text().splitlines(), 1) if SPHINX_ROLE.search(line)]
    assert not found, found
