"""Scale invariance of the search: no threshold depends on the units of the metric or data."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_arm import arm
from psom import PSOM, Status


MODEL = PSOM.from_function(arm, [(0.0, 1.5), (0.3, 2.0)], (4, 4), spacing="chebyshev")
_rng = np.random.default_rng(5)
_Q = _rng.uniform([-0.1, 0.2], [1.6, 2.1], (24, 2))
# on the manifold (inside and just outside the domain), and targets out of reach
QUERIES = np.r_[np.c_[np.full((24, 2), np.nan), MODEL(_Q)[:, 2:]],
                np.c_[np.full((4, 2), np.nan), [[3.0, 0.0], [0.0, 0.0], [-2.0, 1.0], [0.1, 0.1]]]]


def _same_search(a, b):
    np.testing.assert_allclose(a.s, b.s, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_allclose(a.residual, b.residual, rtol=1e-6, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(exponent=st.floats(-200.0, 200.0))
def test_rescaled_metric_changes_no_decision(exponent):
    c = 10.0 ** exponent
    P = np.where(np.isnan(QUERIES), 0.0, MODEL.metric_weights)
    ref = MODEL.complete(QUERIES, P)
    scaled = MODEL.complete(QUERIES, c * P)
    _same_search(scaled, ref)
    # E scales with the metric (the final costs are at the rounding level of s)
    np.testing.assert_allclose(np.sqrt(scaled.cost / c), np.sqrt(ref.cost), rtol=1e-6,
                               atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(exponent=st.floats(-150.0, 150.0))
def test_rescaled_components_and_data_change_no_decision(exponent):
    """All components and the queries in other units (the default metric follows them).

    The range stops at 1e+-150: beyond it the default metric span^-2 (Eq. 8.3) is not a
    normal double.
    """
    c = 10.0 ** exponent
    model = PSOM(MODEL.weights * c, MODEL.nodes, domain=MODEL.domain)
    ref = MODEL.complete(QUERIES)
    scaled = model.complete(QUERIES * c)
    _same_search(scaled, ref)
    np.testing.assert_allclose(scaled.x / c, ref.x, rtol=1e-9, atol=1e-12)


def test_tiny_metric_still_searches():
    """Issue 11: an absolute cost floor stopped this search at its start (x2 = 2.25)."""
    m = PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5])
    r = m.complete([1.3, np.nan], [1e-300, 0])
    assert r.iterations > 0 and r.status == Status.MATCHED
    np.testing.assert_allclose(r.x[1], 1.69, rtol=1e-9)


def test_overflowing_target_is_not_converged_at_its_start():
    m = PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5])
    r = m.complete([[np.nan, 1e160], [np.nan, 1.69]])
    assert list(r.status) == [Status.NOT_CONVERGED, Status.MATCHED]
    assert not r.converged[0] and r.iterations[0] == 0 and np.isfinite(r.s[0, 0])
    # the start is the node ranked directly (ties in index order), shifted
    np.testing.assert_array_equal(r.s[0], [0.5])


def test_far_target_unbounded_matches_its_parameter():
    """Issue 11: s = 330033 with x[0] = 2.0 before (the basis cancelled far outside)."""
    m = PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5])
    r = m.complete([np.nan, 1e6], margin=None)
    assert r.status == Status.EXTRAPOLATED
    np.testing.assert_allclose(r.s[0], 1000.0, rtol=1e-8)
    # x0 = q is a line held by 5 nodes: at 500 spans the quartic basis terms (~1e13) cancel
    # to it, so rounding leaves about 1e-6 of it (the quadratic component is exact to 1e-10)
    np.testing.assert_allclose(r.x[0], r.s[0], rtol=1e-5)
