"""Error bars of lattice PSOMs (`PSOM.error`, `Completion.error`): their shape, their
propagation to inverse answers, and their calibration on smooth maps drawn at random
(tests/calibration_maps.py; nothing in the estimator was chosen on these maps)."""

import functools

import numpy as np
import pytest
from calibration_maps import FAMILIES, KINEMATIC, lattice_model, measure, summary

import psom


def _model(n=5, spacing="equidistant"):
    f = FAMILIES["gaussians"](np.random.default_rng(3), 2, 2)
    return psom.PSOM.from_function(f, [(0.0, 1.0)] * 2, [n, n], spacing=spacing), f


@pytest.mark.parametrize("spacing", ["equidistant", "chebyshev"])
def test_zero_at_the_nodes_and_positive_between(spacing):
    model, _ = _model(spacing=spacing)
    nodes = model.node_points().reshape(-1, 2)
    assert np.array_equal(model.error(nodes), np.zeros((nodes.shape[0], 4)))
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    mid = mid[np.all(np.abs(np.diff(nodes, axis=0)) > 0, axis=1)]  # off every node line
    sig = model.error(mid)
    assert np.all(sig[:, :2] == 0)  # the parameters are exact
    assert np.all(sig[:, 2:] > 0)


def test_shapes_and_components():
    model, _ = _model()
    s = np.full((3, 5, 2), 0.3)
    assert model.error(s).shape == (3, 5, 4)
    assert model.error(s, [3]).shape == (3, 5, 1)
    assert np.array_equal(model.error(s, [3])[..., 0], model.error(s)[..., 3])


def test_grows_beyond_the_node_box():
    model, _ = _model()
    inside, outside = model.error([[0.9, 0.5], [1.3, 0.5]])[:, 2:]
    assert np.all(outside > 3 * inside)


def test_the_table_follows_the_weights():
    model, _ = _model()
    s = [[0.3, 0.7]]
    before = model.error(s)
    model.set_weights(model.weights * np.array([1.0, 1.0, 2.0, 1.0]))
    assert np.allclose(model.error(s)[:, 2], 2 * before[:, 2], rtol=1e-10)


def test_completion_error_is_the_implicit_function_theorem():
    """The completed parameters' sigma is |ds/dw| sigma(w) over the given components:
    checked against re-solving with the given value moved (central differences)."""
    rng = np.random.default_rng(0)
    f = FAMILIES["sines"](rng, 1, 1)
    model = psom.PSOM.from_function(lambda s: s + 0.1 * f(s), [(0.0, 1.0)], [5])
    r = model.complete([np.nan, 0.43])
    h = 1e-6
    up, down = (model.complete([np.nan, 0.43 + e]).x[0] for e in (h, -h))
    ds_dw = (up - down) / (2 * h)
    sigma_w = model.error([r.s])[0, 1]
    assert r.error[1] == 0.0
    assert r.error[0] == pytest.approx(abs(ds_dw) * sigma_w, rel=1e-5)


def test_error_single_and_batch_agree_and_are_deferred():
    model, f = _model()
    s = np.random.default_rng(1).uniform(0.1, 0.9, (6, 2))
    x = np.concatenate([np.full((6, 2), np.nan), f(s)], axis=1)
    batch = model.complete(x)
    assert isinstance(batch.__dict__["_error"], psom._completion.DeferredError)
    singles = np.array([model.complete(q).error for q in x])
    assert np.allclose(batch.error, singles, rtol=1e-9, atol=0)
    assert np.all(batch.error[:, 2:] == 0) and np.all(batch.error[:, :2] > 0)
    assert np.array_equal(batch[2:4].error, batch.error[2:4])


def test_local_psom_error_bars_are_its_windows():
    """A Local-PSOM's sigma is the lattice estimate of the window each point selects: 0 at
    the nodes, > 0 between, equal to a PSOM built on that window alone; its inverse
    answers carry it through the implicit function theorem."""
    f = FAMILIES["gaussians"](np.random.default_rng(5), 2, 2)
    local = psom.LocalPSOM.from_function(f, [(0.0, 1.0)] * 2, [7, 7], subgrid=4)
    nodes = local.node_points().reshape(-1, 2)
    assert np.array_equal(local.error(nodes), np.zeros((nodes.shape[0], 4)))
    s = np.array([[0.37, 0.61]])
    start = local._windows_from_s(s)[0]
    window = psom.PSOM(local.weights[start[0]:start[0] + 4, start[1]:start[1] + 4],
                       [a[q:q + 4] for a, q in zip(local.nodes, start)])
    np.testing.assert_allclose(local.error(s), window.error(s), rtol=1e-12)
    assert np.all(local.error(s)[:, 2:] > 0)
    r = local.complete([np.nan, np.nan, *f(s)[0]])
    assert np.all(np.isfinite(r.error[:2]) & (r.error[:2] > 0)) and np.all(r.error[2:] == 0)


# ------------------------------------------------------------------ calibration
#: measured at this commit (python benchmarks/bench_calibration.py gives the random
#: families per m and n); the target is 90-98 % of |true error| within 2 sigma and median
#: sigma / median |error| within 0.5-3, pooled over m = 2..4 (the kinematic maps: their own
#: m) and 3^m..5^m lattices. Every miss is on the cautious side (bars too wide).
_MISSED = {
    ("sines", "inverse"): "measured: 98.5 % within 2 sigma (> 98 %), median ratio 2.82",
    ("planar_arm", "forward"): "measured: 100 % within 2 sigma, median ratio 4.58 (> 3)",
    ("planar_arm", "inverse"): "measured: 100 % within 2 sigma, median ratio 3.72 (> 3)",
    ("puma_position", "forward"): "measured: 96.1 % within 2 sigma, median ratio 5.14 (> 3)",
    ("puma_position", "inverse"): "measured: 100 % within 2 sigma, median ratio 4.54 (> 3)",
}


@functools.cache
def _pooled(family, direction):
    if family in KINEMATIC:
        m = KINEMATIC[family][1]
        parts = [measure(lattice_model, family, m, n, direction, 7 + n, maps=1, points=3000)
                 for n in (3, 4, 5)]
    else:
        parts = [measure(lattice_model, family, m, n, direction, 2026 + 100 * m + n)
                 for m in (2, 3, 4) for n in (3, 4, 5)]
    return summary(np.concatenate([p["err"] for p in parts]),
                   np.concatenate([p["sigma"] for p in parts]))


@pytest.mark.parametrize("direction", ["forward", "inverse"])
@pytest.mark.parametrize("family", sorted(FAMILIES) + sorted(KINEMATIC))
def test_calibrated_on_maps_not_tuned_on(family, direction, request):
    reason = _MISSED.get((family, direction))
    if reason:
        request.applymarker(pytest.mark.xfail(strict=True, reason=reason))
    r = _pooled(family, direction)
    assert r["answers"] > 10_000
    assert 0.90 <= r["coverage"] <= 0.98, r["coverage"]
    assert 0.5 <= r["ratio"] <= 3.0, r["ratio"]


def test_never_overconfident_pooled():
    """What the estimator does meet on every family: at least 90 % of the true errors
    within two sigma, pooled (the misses above are bars that are too wide)."""
    for family in sorted(FAMILIES) + sorted(KINEMATIC):
        for direction in ("forward", "inverse"):
            assert _pooled(family, direction)["coverage"] >= 0.90, (family, direction)


def test_a_deferred_error_survives_pickling_and_the_batch_merges():
    import pickle

    model, f = _model()
    s = np.random.default_rng(2).uniform(0.1, 0.9, (20, 2))
    x = np.concatenate([np.full((20, 2), np.nan), f(s)], axis=1)
    plain = model.complete(x)
    back = pickle.loads(pickle.dumps(model.complete(x)))
    assert np.array_equal(back.error, plain.error)
    # multi-start (lowest_cost) and a batch split over threads from given starts
    # (concatenate) keep it deferred
    for other in (model.complete(x, restarts=2),
                  model.complete(x, s0=plain.s, workers=2, chunk_size=4)):
        assert isinstance(other.__dict__["_error"], psom._completion.DeferredError)
        np.testing.assert_allclose(other.error, plain.error, rtol=1e-6, atol=1e-12)


def test_the_window_table_is_every_windows_own_table():
    """The Local-PSOM table is built for all windows at once (array operations); each
    window's row is the lattice table of that window alone, on an uneven lattice too."""
    from psom._error_bars import truncation_table, window_table

    rng = np.random.default_rng(4)
    shape, sub = (6, 7, 5), (3, 4, 3)
    nodes = tuple(np.sort(rng.uniform(0, 1, n)) for n in shape)
    weights = rng.normal(size=shape + (4,))
    table = window_table(nodes, weights, sub, (0, None))
    for start in [(0, 0, 0), (3, 2, 1), (1, 3, 2)]:
        block = weights[tuple(slice(q, q + w) for q, w in zip(start, sub))]
        own = truncation_table(tuple(a[q:q + w] for a, q, w in zip(nodes, start, sub)),
                               block, (0, None))
        np.testing.assert_allclose(table.amplitude[start], own.amplitude, rtol=1e-12)
        for v, q in enumerate(start):
            np.testing.assert_allclose(table.t_nodes[v][q], own.t_nodes[v], rtol=1e-12)
    assert np.all(table.amplitude[..., 0] == 0)


# ------------------------------------------------- error bars wherever answers come out
def _arm_models():
    f = KINEMATIC["planar_arm"][0](None, 2, 2)
    box = [(0.0, 1.0)] * 2
    return f, [psom.PSOM.from_function(f, box, [5, 5], names=["a", "b", "x", "y"]),
               psom.LocalPSOM.from_function(f, box, [7, 7], subgrid=4,
                                            names=["a", "b", "x", "y"])]


@pytest.mark.parametrize("which", [0, 1], ids=["PSOM", "LocalPSOM"])
def test_a_mapping_gives_the_error_bars_complete_gives(which):
    f, models = _arm_models()
    model = models[which]
    s = np.random.default_rng(6).uniform(0.05, 0.95, (50, 2))
    V = f(s)
    reference = model.complete(np.concatenate([np.full((50, 2), np.nan), V], axis=1))
    inverse = model.mapping(["x", "y"], ["b", "a"])
    out, sigma = inverse(V, error=True)
    assert sigma.shape == (50, 2) and np.all(sigma > 0)
    np.testing.assert_allclose(out, reference.x[:, [1, 0]], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sigma, reference.error[:, [1, 0]], rtol=1e-9, atol=0)
    one, one_sigma = inverse(V[3], error=True)
    assert one_sigma.shape == (2,)
    np.testing.assert_allclose(one_sigma, sigma[3], rtol=1e-9, atol=0)
    _, result = inverse(V, full_output=True)  # the Completion carries them too
    np.testing.assert_allclose(result.error, reference.error, rtol=1e-9, atol=0)
    out3, sigma3, result3 = inverse(V, full_output=True, error=True)
    assert np.array_equal(sigma3, sigma) and np.array_equal(result3.error[:, [1, 0]], sigma)
    forward = model.mapping(["a", "b"], ["x"])
    _, fsigma, fresult = forward(s, error=True, full_output=True)
    # a forward query completes the outputs at s* = s (to the search's tolerance): the
    # forward error bar there
    np.testing.assert_allclose(fsigma[:, 0], model.error(fresult.s)[:, 2], rtol=1e-9, atol=0)
    np.testing.assert_allclose(fsigma[:, 0], model.error(s)[:, 2], rtol=1e-4)


def test_a_mapping_with_error_reports_what_did_not_match():
    _, (model, _) = _arm_models()
    inverse = model.mapping(["x", "y"], ["a", "b"])
    with pytest.warns(psom.errors.ConvergenceWarning, match="did not match"):
        inverse([[5.0, 5.0]], error=True)  # far outside the arm's reach
    with pytest.raises(psom.errors.CompletionError):
        model.mapping(["x", "y"], ["a", "b"], strict=True)([[5.0, 5.0]], error=True)
    with pytest.raises(psom.errors.OptionError, match="error"):
        inverse([[1.0, 1.0]], error="yes")


@pytest.mark.parametrize("which", [0, 1], ids=["PSOM", "LocalPSOM"])
def test_dask_gives_the_error_bars_complete_gives(which):
    dask = pytest.importorskip("dask")
    import dask.array as da

    import psom.dask

    f, models = _arm_models()
    model = models[which]
    s = np.random.default_rng(7).uniform(0.05, 0.95, (60, 2))
    X = np.concatenate([np.full((60, 2), np.nan), f(s)], axis=1)
    reference = model.complete(X)
    lazy = psom.dask.complete(model, da.from_array(X, chunks=(20, 4)), error=True)
    x, error = dask.compute(lazy.x, lazy.error)
    np.testing.assert_allclose(x, reference.x, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(error, reference.error, rtol=1e-9, atol=0)
    assert psom.dask.complete(model, X).error is None  # opt-in
    with pytest.raises(psom.errors.OptionError, match="error"):
        psom.dask.complete(model, X, error=1)


def test_the_bars_follow_where_the_error_lives_along_the_other_axes():
    """f = s_2 sin(3 s_1): the interpolation error along s_1 is proportional to s_2, and so
    is sigma (multilinear between the nodes); the pooled amplitude is kept (the shape has
    root mean square 1 over the other axes' nodes)."""
    def f(s):
        return (s[:, 1] * np.sin(3 * s[:, 0]))[:, None]

    model = psom.PSOM.from_function(f, [(0.0, 1.0)] * 2, [5, 5])
    s = np.array([[0.37, 0.05], [0.37, 0.5], [0.37, 0.95]])
    true = np.abs(model(s)[:, 2] - f(s)[:, 0])
    sigma = model.error(s)[:, 2]
    assert sigma[2] / sigma[0] > 0.5 * true[2] / true[0] > 5
    assert np.all(np.diff(sigma) > 0)
    table = model._state.truncation.windows
    for v in range(2):
        np.testing.assert_allclose(np.sqrt(np.mean(table.shapes[v][0, 0, :, 2] ** 2)), 1.0)


def test_the_error_bars_page_examples_hold():
    """docs/error-bars.md's examples run and print what the page says."""
    import doctest
    from pathlib import Path

    page = Path(__file__).resolve().parents[1] / "docs" / "error-bars.md"
    result = doctest.testfile(str(page), module_relative=False,
                              optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 8 and result.failed == 0


def test_answer_error_is_what_completion_error_holds_and_checks_its_input():
    model, f = _model()
    s = np.random.default_rng(8).uniform(0.1, 0.9, (5, 2))
    x = np.concatenate([np.full((5, 2), np.nan), f(s)], axis=1)
    r = model.complete(x)
    P = np.where(np.isnan(x), 0.0, 1.0) * model.metric_weights
    np.testing.assert_allclose(model.answer_error(r, P), r.error, rtol=1e-12, atol=0)
    with pytest.raises(psom.errors.ShapeError, match="metric"):
        model.answer_error(r, P[:3])
    with pytest.raises(psom.errors.OptionError, match="result"):
        model.answer_error(r.x, P)


def test_a_kernel_mapping_gives_the_error_bars_complete_gives():
    def f(s):
        return np.c_[np.sin(2 * s[:, 0]) + s[:, 0]]

    model = psom.KernelPSOM.from_function(f, [(0.0, 1.0)], [6])
    V = f(np.array([[0.2], [0.5], [0.7]]))
    out, sigma = model.mapping([1], [0])(V, error=True)
    reference = model.complete(np.concatenate([np.full((3, 1), np.nan), V], axis=1))
    np.testing.assert_allclose(out[:, 0], reference.x[:, 0], rtol=1e-9)
    np.testing.assert_allclose(sigma[:, 0], reference.error[:, 0], rtol=1e-9, atol=0)
    assert np.all(sigma > 0)


def _random_lattice(rng, shape, d):
    """Random weights on unequal node sets per axis (equidistant and Chebyshev mixed)."""
    axes = [np.sort(rng.uniform(-1.0, 2.0, n)) if v % 2 else
            psom.nodes.chebyshev(n) for v, n in enumerate(shape)]
    return rng.normal(size=tuple(shape) + (d,)), axes


@pytest.mark.parametrize("kind, shape, subgrid", [
    ("psom", (4, 5, 3), None), ("psom", (3, 6), None), ("psom", (3, 3, 4, 2), None),
    ("local", (7, 6, 5), 3), ("local", (8, 6, 5), 4), ("local", (6, 9), (3, 5))])
def test_compiled_jacobian_at_s_equals_the_numpy_evaluator(kind, shape, subgrid):
    # Completion.error takes dw/ds at s* from one compiled batched call; the NumPy
    # evaluators (model(s)'s own) are the reference, on random manifolds, at points inside
    # and beyond the node box (a Local-PSOM: each point on the window it selects)
    rng = np.random.default_rng(len(shape) + sum(shape))
    W, axes = _random_lattice(rng, shape, 5)
    if kind == "local":
        model = psom.LocalPSOM(W, axes, subgrid=subgrid,
                               selection="centred" if np.all(np.array(subgrid) % 2) else "shift")
    else:
        model = psom.PSOM(W, axes)
    lo = np.array([a.min() for a in model.nodes])
    hi = np.array([a.max() for a in model.nodes])
    s = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), (300, len(shape)))
    J = model._jacobian_at(s)
    J_ref = model._evaluator(np.arange(model.d)).value_and_jacobian(s)[1]
    assert J.shape == J_ref.shape == (300, model.d, len(shape))
    scale = np.abs(J_ref).max()
    np.testing.assert_allclose(J, J_ref, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("local", [False, True])
def test_completion_error_equals_the_numpy_evaluator_path(local):
    # the whole error bar, with the Jacobian through the NumPy evaluator and the
    # propagation in NumPy as before
    from psom._error_bars import propagate

    rng = np.random.default_rng(7)
    f = FAMILIES["gaussians"](np.random.default_rng(5), 3, 3)
    if local:
        model = psom.LocalPSOM.from_function(f, [(0.0, 1.0)] * 3, [7] * 3, subgrid=3)
    else:
        model = psom.PSOM.from_function(f, [(0.0, 1.0)] * 3, [5] * 3)
    s = rng.uniform(0.05, 0.95, (200, 3))
    X = np.concatenate([np.full((200, 3), np.nan), f(s)], axis=1)
    result = model.complete(X)
    P = np.where(np.isnan(X), 0.0, model.metric_weights)
    J_ref = model._evaluator(np.arange(model.d)).value_and_jacobian(result.s)[1]
    ref = propagate(model._error(result.s, np.arange(model.d)), J_ref, P)
    e = np.asarray(result.error)
    assert np.isfinite(e[:, :3]).all() and (e[:, :3] > 0).any()
    # rounding in J is carried through (J^T P J)^+: each query to its own condition
    # number (where s* is nearly undetermined the bars are large and that sensitive)
    A = np.einsum("bjm,bj,bjn->bmn", J_ref, P, J_ref)
    condition = np.linalg.cond(A)
    tol = 1e-13 * condition[:, None] + 1e-12
    assert np.all(np.abs(e - ref) <= tol * np.abs(ref))
    well = condition < 1e3
    assert well.sum() > 100  # most queries: to rounding
    np.testing.assert_allclose(e[well], ref[well], rtol=1e-10, atol=0.0)


def test_compiled_propagation_equals_numpy_and_hands_singular_rows_over():
    # psom::answer_error against the NumPy statement on random Jacobians, with rows whose
    # J^T P J is singular (a parameter the given components do not see: NaN where it
    # moves a completed component) or ill-conditioned, which the NumPy path must take
    from psom._error_bars import answer_error, propagate

    rng = np.random.default_rng(11)
    B, d, m = 400, 6, 3
    J = rng.normal(size=(B, d, m))
    sigma = np.abs(rng.normal(size=(B, d)))
    P = np.where(rng.uniform(size=(B, d)) < 0.5, rng.uniform(0.5, 2.0, (B, d)), 0.0)
    P[:, :3] = np.maximum(P[:, :3], 1.0)  # at least three given components per query
    # the third parameter unseen by the given components, seen by the completed ones:
    # exactly singular, and undetermined where it moves a completed one
    J[:20, :, 2] *= P[:20] == 0
    J[20:40, :, 2] = J[20:40, :, 1] * (1 + 1e-9)  # nearly dependent: ill-conditioned
    e, ref = answer_error(sigma, J, P), propagate(sigma, J, P)
    assert np.array_equal(np.isnan(e), np.isnan(ref))
    assert np.isnan(e[:20]).any()  # the singular rows marked as propagate marks them
    A = np.einsum("bjm,bj,bjn->bmn", J, P, J)
    condition = np.linalg.cond(A[40:])
    assert np.all(condition < 1e6)
    np.testing.assert_allclose(e[40:], ref[40:], rtol=1e-12 * condition.max(), atol=0.0)
    np.testing.assert_array_equal(e[:40], ref[:40])  # taken by propagate itself
