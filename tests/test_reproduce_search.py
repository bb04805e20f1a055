import math

import pytest

from psom.reproduce import Context, registry


def _rows(name):
    res = registry()[name].run(Context(quick=True))
    return {(r.label, r.quantity): r.measured for r in res.rows}


def test_fig_6_6_quick():
    rows = _rows("fig-6.6")
    # n = 3: PSOM and C-PSOM coincide; at n = 5 the C-PSOM is better (lambda = 0.5)
    assert rows[("lambda=0.5 PSOM n=3", "RMS")] == pytest.approx(
        rows[("lambda=0.5 C-PSOM n=3", "RMS")], abs=1e-9)
    assert rows[("lambda=0.5 C-PSOM n=5", "RMS")] < rows[("lambda=0.5 PSOM n=5", "RMS")]
    assert 0.005 < rows[("lambda=0.5 L-PSOM n'=3 n=5", "RMS")] < 0.1
    # baselines on the same samples: RGI is bilinear on 3x3, i.e. the 2-of-3 L-PSOM
    assert rows[("lambda=0.5 n=3 RGI", "RMS")] == pytest.approx(
        rows[("lambda=0.5 L-PSOM n'=2 n=3", "RMS")], rel=1e-6)
    assert 0.001 < rows[("lambda=0.5 n=5 RBF", "RMS")] < 0.1


def test_fig_6_8_quick():
    rows = _rows("fig-6.8")
    llm = {k: v for k, v in rows.items() if k[0].startswith("LLM")}
    assert len(llm) == 18  # 3 sizes x 2 training sets x (WTA, 2 soft-max)
    # the book's point: the 25-sample C-PSOM beats every LLM, even those trained on 2500
    assert rows[("C-PSOM 5x5 (25 samples)", "RMS")] < min(llm.values())
    # more units and more data help the LLM
    assert rows[("LLM 65 units (2500 samples)", "RMS")] < 0.5 * rows[
        ("LLM 3 units (2500 samples)", "RMS")]
    assert rows[("LLM 65 units (2500 samples)", "RMS")] < rows[("LLM 65 units (25 samples)", "RMS")]


def test_table_6_1_quick():
    rows = _rows("table-6.1")
    assert 0.3 < rows[("C-PSOM 3 (chebyshev node coords)", "Z-NRMS")] < 0.7
    assert 0.05 < rows[("L-PSOM 3 of 5 (equidistant node coords)", "Z-NRMS")] < 0.2
    assert math.isnan(rows[("MARS (Friedman 1991, 400 points)", "Z-NRMS")])
    for name in ("RBF", "RGI"):
        assert 0.05 < rows[(f"5^4 samples {name}", "Z-NRMS")] < 0.5
        assert 0.05 < rows[(f"5^4 samples {name}", "Phi-NRMS")] < 0.5


def test_table_8_3_local_quick():
    rows = _rows("table-8.3-local")
    assert 1.0 < rows[("3x3x3 L-PSOM of 4x4x4", "mean position error")] < 15.0
    assert 1.0 < rows[("4x4x4 samples, RBF", "mean position error")] < 30.0


def test_sect_8_4_quick():
    rows = _rows("sect-8.4")
    assert rows[("start 1", "weighted discomfort after")] < 0.5 * rows[
        ("start 1", "weighted discomfort before")]
    assert rows[("start 1", "PSOM position residual after")] < 0.01
    assert rows[("start 1", "position error after (true FK)")] < 30.0
    assert rows[("lazy robot (start at current s*)", "mean joint motion |dq|")] < rows[
        ("nearest-node start", "mean joint motion |dq|")]
