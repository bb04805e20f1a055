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


def test_table_6_1_quick():
    rows = _rows("table-6.1")
    assert 0.3 < rows[("C-PSOM 3 (chebyshev node coords)", "Z-NRMS")] < 0.7
    assert 0.05 < rows[("L-PSOM 3 of 5 (equidistant node coords)", "Z-NRMS")] < 0.2
    assert math.isnan(rows[("MARS (Friedman 1991, 400 points)", "Z-NRMS")])


def test_table_8_3_local_quick():
    rows = _rows("table-8.3-local")
    assert 1.0 < rows[("3x3x3 L-PSOM of 4x4x4", "mean position error")] < 15.0


def test_sect_8_4_quick():
    rows = _rows("sect-8.4")
    assert rows[("start 1", "weighted discomfort after")] < 0.5 * rows[
        ("start 1", "weighted discomfort before")]
    assert rows[("start 1", "PSOM position residual after")] < 0.01
    assert rows[("start 1", "position error after (true FK)")] < 30.0
    assert rows[("lazy robot (start at current s*)", "mean joint motion |dq|")] < rows[
        ("nearest-node start", "mean joint motion |dq|")]
