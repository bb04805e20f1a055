"""Smoke tests of the Chapter 4, 5, 7 and 8.1 reproductions on their quick configurations."""

import pytest

from psom.reproduce import Context, registry

QUICK = Context(quick=True)


def _rows(name):
    result = registry()[name].run(QUICK)
    assert result.rows and result.notes
    return {(r.label, r.quantity): r for r in result.rows}


@pytest.mark.parametrize("name", ["fig-4.5", "fig-4.6"])
def test_tilted_plane_is_represented_exactly(name):
    rows = _rows(name)
    for (label, quantity), row in rows.items():
        if quantity.startswith("max"):
            assert row.measured < 1e-6, label
        else:
            assert row.measured == 1.0


def test_sphere_psom_beats_the_discrete_som():
    rows = _rows("fig-4.7")
    assert rows[("7x7 grid in S", "max ||w(s)| - 1|")].measured < 0.02
    psom = rows[("x3(x1, x2) PSOM, P = diag(1,1,0)", "RMS dx3")].measured
    som = rows[("x3(x1, x2) 3x3 SOM (nearest node)", "RMS dx3")].measured
    assert psom < 0.06 and som > 2 * psom


def test_4d_maps_3x3_keeps_the_bend_and_2x2_loses_it():
    r3 = _rows("fig-5.1")[("3x3 PSOM, 8x8 test grid", "RMS |dX34|")].measured
    r2 = _rows("fig-5.2")[("2x2 PSOM, 8x8 test grid", "RMS |dX34|")].measured
    assert r3 < 0.05 and r2 > 5 * r3


@pytest.mark.parametrize("name", ["fig-5.3", "fig-5.4"])
def test_soap_films_have_zero_pure_second_derivatives(name):
    rows = list(_rows(name).values())
    assert rows[0].measured < 1e-9 and rows[1].measured > 0.1 and rows[2].measured < 1e-12


def test_defects_keep_nodes_but_add_multiple_solutions():
    rows = _rows("fig-5.7")
    assert rows[("3x3 swapped (2, 1)<->(2, 2)", "max |w(a) - w_a|")].measured < 1e-12
    swapped = rows[("3x3 swapped, inverse X34 -> s", "fraction with > 1 best match")].measured
    correct = rows[("3x3 correct, inverse X34 -> s", "fraction with > 1 best match")].measured
    assert swapped > 0.05 and correct == 0.0
    assert (rows[("3x3 swapped", "RMS |dX34| vs target")].measured
            > 2 * rows[("3x3 correct", "RMS |dX34| vs target")].measured)


def test_extrapolation_error_grows_outside():
    rows = _rows("fig-5.8")
    inside = rows[("inside the training range", "RMS |dX34|")].measured
    ring = rows[("extrapolated ring (100-190 %)", "RMS |dX34|")].measured
    assert inside < 0.05 and ring > 3 * inside


def test_big_dipper_two_stars_and_fusion():
    rows = _rows("sect-7.1")
    assert rows[("any 2 of 7 stars (all 21 pairs)", "mean star position error")].measured < 0.01
    two = rows[("2 noisy stars (sigma 2 % of size)", "mean |dphi|")].measured
    seven = rows[("7 noisy stars (sigma 2 % of size)", "mean |dphi|")].measured
    assert seven < two


def test_cube_table_first_rows_in_the_books_range():
    rows = _rows("table-7.1")
    book = [r for r in rows.values() if r.book is not None and r.unit == "deg"]
    assert book
    for r in book:                        # within a factor 3 of the book's angle errors
        assert r.book / 3 < r.measured < 3 * r.book, r.label
    assert any(k[0].endswith("RBF") for k in rows)


def test_noise_rejection_fusion_helps_at_high_noise():
    rows = _rows("fig-7.4")
    four = rows[("sigma 10 % of image size, 4 points", "<|d(phi, theta, psi)|>")].measured
    eight = rows[("sigma 10 % of image size, 8 points", "<|d(phi, theta, psi)|>")].measured
    clean = rows[("sigma 0 % of image size, 8 points", "<|d(phi, theta, psi)|>")].measured
    assert eight < four and clean < eight


def test_fingertip_finder_nrms_like_the_book():
    rows = _rows("sect-7.3")
    for key in (("PSOM 4x4, x (horizontal)", "NRMS"), ("PSOM 4x4, y (vertical)", "NRMS")):
        assert 0.01 < rows[key].measured < 0.4


def test_finger_inverse_kinematics():
    rows = _rows("table-8.1")
    assert rows[("PSOM n=3", "NRMS Cartesian")].measured < 0.2
    mm = _rows("fig-8.3")
    assert (mm[("PSOM n=4", "mean Cartesian deviation")].measured
            < mm[("PSOM n=3", "mean Cartesian deviation")].measured < 8.0)


def test_cube_table_chebyshev_sampling_closes_the_three_node_gap():
    # Sampling the training poses at the T_3 zeros (Sect. 6.4 / 8.2) instead of the borders
    # cuts the 3-node interpolation error by about 1.7 (the gap between bounded rows and book).
    rows = _rows("table-7.1")
    pairs = [(r, rows[(r.label.replace("bounded", "C-sampled"), r.quantity)])
             for r in rows.values() if r.label.endswith(", bounded") and r.unit == "deg"]
    assert len(pairs) >= 9
    for bounded, chebyshev in pairs:
        assert chebyshev.measured < bounded.measured / 1.3, bounded.label
        assert chebyshev.book / 1.5 < chebyshev.measured < 1.5 * chebyshev.book, chebyshev.label
