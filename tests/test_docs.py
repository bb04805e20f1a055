"""The tutorial's code runs as written and shows what its prose claims."""

import re
from pathlib import Path

import numpy as np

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
