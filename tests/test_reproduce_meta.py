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
    for label in ("(i) with RBF: c -> (phi, theta, psi, z)",
                  "RBF: (c, x2) -> x1 on the 81 x 8 corner samples"):
        assert all(0 < rows[(label, f"{a}-RMS")] < 1.0 for a in "xyz")
        assert next(r for r in res.rows if r.label == label).book is None
    assert res.notes
    # prototype contexts at the T_3 zeros (as table-7.1's C-sampled rows) halve the errors
    for variant in ("(i) (phi, theta, psi, z)", "(iii) PSOM"):
        for a in "xyz":
            assert rows[(variant + ", C-sampled", f"{a}-RMS")] < 0.8 * rows[(variant, f"{a}-RMS")]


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
        ux = "pixel u -> x: Cartesian error (mean)"
        nearest = rows[("nearest prototype T-PSOM, noise-free", ux)]
        assert nearest > 2 * rows[("T-PSOM with Meta-PSOM, noise-free", ux)]
        for tag in ("noise-free", "+-1 pixel noise"):
            # on-line fine-tuning after the one shot approaches the directly trained T-PSOM
            one_shot = rows[(f"T-PSOM with Meta-PSOM, {tag}", ux)]
            tuned = rows[(f"T-PSOM with Meta-PSOM + 50 on-line steps, {tag}", ux)]
            assert tuned < 0.8 * one_shot
            assert tuned < 2 * rows[(f"directly trained T-PSOM, {tag}", ux)] + 1.0
            assert 0 < rows[(f"RBF on the same 9 samples, {tag}", ux)] < 15.0
            assert 0 < rows[(f"RBF on the 81 prototype samples, u_ref as input, {tag}", ux)]
    else:
        assert 0 < rows[("T-PSOM with Meta-PSOMs, noise-free",
                         "pixel u -> theta: Cartesian error (mean)")] < 15.0
        for tag in ("noise-free", "+-1 pixel noise"):
            for label in (f"RBF on the same 27 samples, {tag}",
                          f"RBF on the 9 x 27 prototype samples, u_ref as input, {tag}"):
                assert all(rows[(label, f"{q} (mean)")] > 0 for q in (
                    "pixel u -> x: Cartesian error", "Cartesian x -> u: pixel error",
                    "pixel u -> theta: Cartesian error"))
            assert (f"RGI on the same 27 samples, {tag}",
                    "Cartesian x -> u: pixel error (mean)") in rows
    assert any(r.book is not None for r in res.rows)
