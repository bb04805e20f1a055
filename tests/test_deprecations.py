"""psom's own code, docs and reproductions use no deprecated API: they run with every
DeprecationWarning turned into an error.

The docs' code blocks, the README and the docstring examples are run by test_docs.py,
test_site.py and test_docstrings.py, which turn DeprecationWarning into an error for
their tests (``pytestmark``); pyproject's pytest configuration does so, for the whole
suite, for a warning attributed to a psom module (psom code calling deprecated API, its
own or a dependency's). Here: every reproduction, through the CLI, in a fresh interpreter
started with ``-W error::DeprecationWarning``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import psom

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    src = str(Path(psom.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-W", "error::DeprecationWarning", *args],
                          capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)


@pytest.mark.slow  # all 40 reproductions, quick configurations: about 15 s in all
@pytest.mark.parametrize("half", [0, 1])
def test_every_quick_reproduction_runs_with_deprecation_warnings_as_errors(half):
    """Every second experiment of the registry per run (both halves: every experiment),
    so that pytest-xdist's workers share them."""
    from psom.reproduce import load_all

    every = sorted(load_all())
    assert len(every) >= 40
    names = every[half::2]
    done = _run("-m", "psom", "reproduce", *names, "--quick", "--json", "--no-progress")
    assert done.returncode == 0, done.stderr[-3000:]
    experiments = json.loads(done.stdout)["experiments"]
    assert sorted(e["name"] for e in experiments) == names
    failed = {e["name"]: e["error"] for e in experiments if e["error"]}
    assert not failed, failed


def test_the_cli_and_import_raise_no_deprecation_warning():
    done = _run("-c", "import psom, psom.plot, psom.sklearn, psom.dask, psom.kinematics, "
                      "psom.tasks, psom.reproduce, psom.modulation, psom.multistart, "
                      "psom.baselines, psom.persistence; from psom._cli import main; "
                      "main(['reproduce', '--list'])", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]


def test_the_suite_turns_psom_s_own_deprecation_warnings_into_errors():
    """pyproject's filter is active in every test: a deprecated call made from a psom
    module fails the test that ran it, while a test calling deprecated API on purpose only
    sees a warning."""
    model = psom.PSOM([[0.0, 0.0], [1.0, 1.0]])
    with pytest.warns(DeprecationWarning):
        model.complete([np.nan, 0.5], weights=[0.0, 1.0])  # from this test: a warning
    code = compile("model.complete([float('nan'), 0.5], weights=[0.0, 1.0])",
                   "<psom code>", "exec")
    with pytest.raises(DeprecationWarning, match="use metric="):
        exec(code, {"__name__": "psom.example", "model": model})  # as if from psom: an error
