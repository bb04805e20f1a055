"""The tutorial's code runs as written and shows what its prose claims."""

import re
from pathlib import Path

import numpy as np
import pytest

import psom

# the examples use no deprecated API (see test_deprecations.py)
pytestmark = pytest.mark.filterwarnings("error::DeprecationWarning")

DOCS = Path(__file__).resolve().parents[1] / "docs"


def python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(), flags=re.S)


def test_tutorial_runs_and_its_claims_hold(capsys):
    blocks = python_blocks("tutorial.md")
    assert len(blocks) == 5
    ns: dict = {}
    for code in blocks:
        exec(compile(code, "tutorial.md", "exec"), ns)
    assert "PSOM(shape=(3, 3, 3), d=6" in capsys.readouterr().out
    arm_q, forward = ns["q"], ns["position"]
    # forward error "below a centimetre", inverse angles "near (-100, -140, 10)"
    r = ns["model"].complete({"q1": arm_q[0], "q2": arm_q[1], "q3": arm_q[2]})
    assert np.linalg.norm(r.x[3:] - forward(arm_q)[0]) < 0.01
    inv = ns["r"]
    assert inv.converged and np.max(np.abs(np.degrees(inv.x[:3] - arm_q))) < 3.0
    # "about a centimetre" over the workspace
    assert 3.0 < ns["err_mm"].mean() < 20.0


def test_readme_example_runs_and_maps_both_ways():
    readme = (DOCS.parent / "README.md").read_text()
    code, unreachable = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    q = np.radians([[-100.0, -140.0, 10.0], [-60.0, -120.0, 30.0]])
    r_true = ns["position"](q)
    assert np.linalg.norm(ns["fk"](q) - r_true, axis=1).max() < 0.03      # 27 samples: cm level
    q_back = ns["ik"](r_true)
    assert np.linalg.norm(ns["position"](q_back) - r_true, axis=1).max() < 0.03
    mixed = ns["r"]
    assert mixed.converged and mixed.cost < 1e-12 and mixed.x[1] == -2.4
    assert mixed.status == psom.Status.MATCHED
    # the status section: a target far out of reach stops, but is no match
    with pytest.warns(psom.ConvergenceWarning, match="1 NEAREST"):
        exec(compile(unreachable, "README.md", "exec"), ns)
    assert ns["r"].converged and ns["r"].status == psom.Status.NEAREST
    assert ns["r"].residual > 0.5
