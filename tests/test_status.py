"""Every query's fate: domain, search box and bounds, residual and status (issue 11)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import psom
from psom import PSOM, Status
from psom.errors import CompletionError, ConvergenceWarning, NameMismatchError, ShapeError
from planar_arm import arm


def parabola(**kw):
    return PSOM.from_function(lambda q: q ** 2, [(0.0, 2.0)], [5], **kw)


def test_domain_defaults_to_the_node_box_and_from_function_uses_its_ranges():
    assert np.array_equal(PSOM([[0.0, 1.0], [2.0, 3.0], [5.0, 0.0]]).domain, [[-1.0, 1.0]])
    model = PSOM.from_function(np.sin, [(0.0, 1.5)], [3], spacing="chebyshev")
    assert np.array_equal(model.domain, [[0.0, 1.5]])
    assert model.nodes[0][0] > 0.0  # the Chebyshev nodes lie inside the domain
    with pytest.raises(ValueError):
        model.domain[0, 0] = 1.0
    assert model.parameter_components == (0,)
    assert PSOM([[0.0, 1.0], [2.0, 3.0], [5.0, 0.0]]).parameter_components == (None,)


@pytest.mark.parametrize("domain", [[(0.0, 1.0), (0.0, 1.0)], [(1.0, 0.0)], [(0.0, np.inf)]])
def test_a_bad_domain_is_refused(domain):
    with pytest.raises(ShapeError, match="domain"):
        PSOM([[0.0, 1.0], [2.0, 3.0]], domain=domain)


def test_statuses_of_the_four_fates():
    model = parabola()
    X = np.array([[np.nan, 1.69],     # inside: q = 1.3
                  [np.nan, 4.6],      # q = 2.14: beyond the domain, inside the 10 % margin
                  [np.nan, 9.0],      # q = 3: out of the search box, nearest point at 2.2
                  [np.nan, -1.0]])    # no real square root: off the manifold
    r = model.complete(X)
    assert list(r.status) == [Status.MATCHED, Status.EXTRAPOLATED, Status.NEAREST,
                              Status.NEAREST]
    assert list(r.success) == [True, False, False, False]
    assert list(r.extrapolated) == [False, True, True, False]
    np.testing.assert_allclose(r.x[0, 0], 1.3, atol=1e-6)
    np.testing.assert_allclose(r.s[2], 2.2)  # pinned at the search-box face
    # one given component with the default metric: p span^2 = 1, residual = sqrt(E)
    np.testing.assert_allclose(r.residual, np.sqrt(r.cost))
    capped = model.complete([np.nan, 1.69], max_iter=1, s0=[0.1])
    assert capped.status == Status.NOT_CONVERGED and not capped.converged


def test_unreachable_arm_target_is_not_a_match(arm_model):
    r = arm_model.complete({"x": 5.0, "y": 0.0})
    assert r.converged and r.status == Status.NEAREST and r.residual > 0.5


def test_margin_none_is_unbounded_and_extrapolation_is_reported():
    r = parabola().complete([np.nan, 16.0], margin=None)
    assert r.status == Status.EXTRAPOLATED
    np.testing.assert_allclose(r.s, 4.0, rtol=1e-6)


def test_bounds_as_array_and_by_name(arm_model):
    rng = np.random.default_rng(3)
    q = rng.uniform([0.2, 0.5], [1.3, 1.8], (50, 2))
    X = np.c_[np.full((50, 2), np.nan), arm(q)]
    limits = {"q1": (0.0, 0.8)}
    r = arm_model.complete(X, bounds=limits)
    same = arm_model.complete(X, bounds=[(0.0, 0.8), (-np.inf, np.inf)])
    np.testing.assert_array_equal(r.s, same.s)
    assert np.all(r.s[:, 0] <= 0.8)
    inside = q[:, 0] < 0.75
    assert np.all(r.success[inside])
    # outside the limits the arm cannot reach the target: never reported a match
    assert not np.any(r.success[q[:, 0] > 0.85])
    with pytest.raises(NameMismatchError, match="not a parameter"):
        arm_model.complete(X, bounds={"x": (0.0, 1.0)})
    with pytest.raises(ShapeError, match="bounds"):
        arm_model.complete(X, bounds=[(0.0, 1.0)])


def test_status_survives_restarts_and_matches_the_unrestarted_rule():
    curve = PSOM([[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]])
    trapped = curve.complete([0.7, np.nan], retries=0)  # from the nearest node alone
    assert trapped.status == Status.NEAREST
    assert curve.complete([0.7, np.nan], restarts=3).status == Status.MATCHED


def test_mapping_warns_with_status_counts_and_strict_raises(arm_model):
    ik = arm_model.mapping(["x", "y"], ["q1", "q2"])
    xy = np.array([[5.0, 0.0], arm(np.array([[0.7, 1.0]]))[0]])
    with pytest.warns(ConvergenceWarning, match="1 of 2 queries did not match .1 NEAREST"):
        out = ik(xy)
    assert out.flags["C_CONTIGUOUS"]
    with pytest.raises(CompletionError, match="NEAREST"):
        arm_model.mapping(["x", "y"], ["q1", "q2"], strict=True)(xy)
    values, result = ik(xy, full_output=True)
    assert list(result.status) == [Status.NEAREST, Status.MATCHED]


def test_metric_keyword_and_deprecated_weights(arm_model):
    X = [np.nan, np.nan, 0.5, 1.2]
    a = arm_model.complete(X, metric=[0, 0, 1.0, 1.0])
    with pytest.warns(DeprecationWarning, match="metric="):
        b = arm_model.complete(X, weights=[0, 0, 1.0, 1.0])
    np.testing.assert_array_equal(a.x, b.x)


def test_domain_survives_save_and_load(tmp_path):
    model = PSOM.from_function(np.sin, [(0.0, 1.5)], [4], spacing="chebyshev")
    back = psom.load(model.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(back.domain, model.domain)
    local = psom.LocalPSOM.from_function(np.sin, [(0.0, 3.0)], [6], subgrid=3,
                                         spacing="chebyshev")
    np.testing.assert_array_equal(psom.load(local.save(tmp_path / "l.npz")).domain,
                                  [[0.0, 3.0]])


@settings(max_examples=60, deadline=None)
@given(q=st.floats(-1.0, 3.0), scale=st.floats(0.2, 3.0))
def test_a_match_reproduces_its_input_and_an_unreachable_target_never_matches(q, scale):
    """Targets on and off the manifold: MATCHED only where the input is reproduced."""
    model = PSOM.from_function(lambda t: np.c_[np.cos(t), np.sin(t)] * 1.0, [(0.0, 1.5)], [5])
    target = scale * np.array([np.cos(q), np.sin(q)])
    r = model.complete([np.nan, *target])
    on_manifold = abs(scale - 1.0) < 1e-9 and 0.0 <= q <= 1.5
    if r.status == Status.MATCHED:
        spans = 1.0 / np.sqrt(model.metric_weights[1:])  # the default metric is span^-2
        relative_rms = np.sqrt(np.mean(((r.w[1:] - target) / spans) ** 2))
        np.testing.assert_allclose(relative_rms, np.sqrt(2) * r.residual, rtol=1e-9, atol=1e-15)
        assert r.residual <= psom.SearchOptions().residual_tol
        assert 0.0 - 0.05 * 1.5 <= r.s[0] <= 1.5 + 0.05 * 1.5
    # a point at distance |scale - 1| from the arc is off the manifold by that much
    if abs(scale - 1.0) > 0.2:
        assert r.status != Status.MATCHED
    if on_manifold:
        assert r.status == Status.MATCHED


def test_metric_rename_reaches_modulation_and_the_estimator(arm_model):
    from psom.modulation import complete_modulated

    X = np.array([0.7, np.nan, 0.5, 1.2])  # q1 = 0.7: the auxiliary goal's target
    metric = [0, 0, 1.0, 1.0]
    new = complete_modulated(arm_model, X, metric, auxiliary={"q1": 0.1})
    with pytest.warns(DeprecationWarning, match="metric="):
        old = complete_modulated(arm_model, X, weights=metric, auxiliary={"q1": 0.1})
    np.testing.assert_array_equal(new.x, old.x)
    sklearn = pytest.importorskip("sklearn")
    assert sklearn
    from psom.sklearn import PSOMRegressor

    g = np.linspace(0.0, 1.0, 3)
    Xg = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(Xg, Xg.sum(axis=1))
    Z = [[0.25, np.nan, 1.0]]
    with pytest.warns(DeprecationWarning, match="metric="):
        old = reg.complete(Z, weights=[1.0, 0.0, 1.0])
    np.testing.assert_array_equal(reg.complete(Z, [1.0, 0.0, 1.0]).x, old.x)
