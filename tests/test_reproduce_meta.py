import numpy as np
import pytest

from psom.reproduce import Context, registry


def _rows(name):
    res = registry()[name].run(Context(quick=True))
    return {(r.label, r.quantity): r.measured for r in res.rows}, res


def test_table_9_1_quick():
    rows, res = _rows("table-9.1")
    for variant in ("(i) (phi, theta, psi, z)", "(ii) {A_ij}", "(iii) PSOM"):
        x, y, z = (rows[(variant, f"{a}-RMS")] for a in "xyz")
        assert 0 < x < 0.1 and 0 < y < 0.1 and 0 < z < 0.6        # units of the cube edge L
        assert z > x and z > y                                  # depth is the weak direction
        assert rows[(variant, "Meta-PSOM converged")] == 1.0
    # (ii) and (iii) interpolate the same affine map
    assert np.isclose(rows[("(ii) {A_ij}", "x-RMS")], rows[("(iii) PSOM", "x-RMS")], rtol=1e-4)
    assert res.notes


@pytest.mark.parametrize("name", ["table-9.2", "table-9.3"])
def test_visuomotor_tables_quick(name):
    rows, res = _rows(name)
    for tag in ("noise-free", "+-1 pixel noise"):
        direct = rows[(f"directly trained T-PSOM, {tag}", "pixel u -> x: Cartesian error (mean)")]
        meta_label = "T-PSOM with Meta-PSOM" + ("s" if name == "table-9.3" else "")
        meta = rows[(f"{meta_label}, {tag}", "pixel u -> x: Cartesian error (mean)")]
        assert 0 < direct < meta < 15.0                          # mm
        pix = rows[(f"{meta_label}, {tag}", "Cartesian x -> u: pixel error (mean)")]
        assert 0 < pix < 6.0
    if name == "table-9.2":
        nearest = rows[("nearest prototype T-PSOM, noise-free",
                        "pixel u -> x: Cartesian error (mean)")]
        assert nearest > 2 * rows[("T-PSOM with Meta-PSOM, noise-free",
                                   "pixel u -> x: Cartesian error (mean)")]
    else:
        assert 0 < rows[("T-PSOM with Meta-PSOMs, noise-free",
                         "pixel u -> theta: Cartesian error (mean)")] < 15.0
    assert any(r.book is not None for r in res.rows)
