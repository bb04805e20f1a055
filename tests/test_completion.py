"""Associative completion (Eq. 4.4-4.13): behaviour a sceptic would check."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psom import PSOM, Completion


def smooth_map(q):
    """An invertible smooth map [0, 1]^3 -> R^3 (monotone in each argument)."""
    return np.stack([q[:, 0] + 0.3 * np.sin(q[:, 1]), q[:, 1] + 0.2 * q[:, 0] * q[:, 2],
                     np.exp(0.5 * q[:, 2]) + 0.1 * q[:, 0]], axis=1)


@pytest.fixture(scope="module")
def model():
    return PSOM.from_function(smooth_map, [(0, 1)] * 3, (5, 5, 5), spacing="chebyshev",
                              names=["a", "b", "c", "x", "y", "z"])


def test_forward_then_inverse_round_trip(model):
    rng = np.random.default_rng(0)
    q = rng.uniform(0.05, 0.95, (200, 3))
    fwd = model.complete(np.concatenate([q, np.full((200, 3), np.nan)], axis=1))
    assert fwd.all_converged
    np.testing.assert_allclose(fwd.x[:, 3:], smooth_map(q), atol=2e-3)
    np.testing.assert_allclose(fwd.s, q, atol=1e-8)  # nodes are the parameters themselves
    inv = model.complete(np.concatenate([np.full((200, 3), np.nan), fwd.x[:, 3:]], axis=1))
    assert inv.all_converged and not inv.extrapolated.any()
    np.testing.assert_allclose(inv.x[:, :3], q, atol=1e-6)
    assert inv.cost.max() < 1e-14


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 124), st.sampled_from([(3, 4, 5), (0, 1, 2), (0, 4, 5), (1, 3, 5)]))
def test_node_inputs_complete_to_the_exact_reference_vector(model, node, inputs):
    w = model.flat_weights[node]
    x = np.full(6, np.nan)
    x[list(inputs)] = w[list(inputs)]
    r = model.complete(x)
    assert r.converged
    np.testing.assert_allclose(r.x, w, atol=1e-9)


def test_completion_is_invariant_to_rescaling_a_component_under_default_metric(model):
    rng = np.random.default_rng(1)
    q = rng.uniform(0.1, 0.9, (50, 3))
    X = np.concatenate([np.full((50, 3), np.nan), smooth_map(q)], axis=1)
    X[:, 3] = np.nan  # mixed problem: (z, y) plus nothing else -> underdetermined 1-D family
    X[:, 0] = q[:, 0]
    scale = np.array([1, 1, 1, 1, 1000.0, 1e-3])
    scaled = PSOM(model.weights * scale, model.nodes)
    a = model.complete(X)
    b = scaled.complete(X * scale)
    np.testing.assert_allclose(b.s, a.s, atol=1e-9)
    np.testing.assert_allclose(b.x / scale, a.x, atol=1e-9)


def test_each_query_may_use_its_own_input_subset(model):
    rng = np.random.default_rng(2)
    q = rng.uniform(0.1, 0.9, (6, 3))
    full = np.concatenate([q, smooth_map(q)], axis=1)
    subsets = [(0, 1, 2), (3, 4, 5), (0, 4, 5), (0, 1, 5), (2, 3, 4), (1, 3, 5)]
    X = np.full_like(full, np.nan)
    for b, cols in enumerate(subsets):
        X[b, list(cols)] = full[b, list(cols)]
    batched = model.complete(X)
    for b in range(6):
        single = model.complete(X[b])
        np.testing.assert_allclose(single.x, batched.x[b], atol=1e-12)
        assert single.iterations == batched.iterations[b]
    np.testing.assert_allclose(batched.x, full, atol=2e-3)


def test_explicit_weights_and_start_points(model):
    x = np.array([np.nan, np.nan, np.nan, *smooth_map(np.array([[0.3, 0.6, 0.2]]))[0]])
    r1 = model.complete(x, metric=[0, 0, 0, 1, 1, 1])
    r2 = model.complete(x, s0=[0.5, 0.5, 0.5])
    np.testing.assert_allclose(r1.s, [0.3, 0.6, 0.2], atol=1e-3)
    np.testing.assert_allclose(r2.s, r1.s, atol=1e-7)


def test_full_hessian_option_agrees_with_gauss_newton(model):
    rng = np.random.default_rng(3)
    q = rng.uniform(0.1, 0.9, (40, 3))
    X = np.concatenate([np.full((40, 3), np.nan), smooth_map(q)], axis=1)
    gn = model.complete(X)
    full = model.complete(X, hessian="full")
    assert full.all_converged
    np.testing.assert_allclose(full.s, gn.s, atol=1e-6)


def test_result_fields_and_single_query_shapes(model):
    r = model.complete(np.array([0.5, 0.5, 0.5, np.nan, np.nan, np.nan]))
    assert isinstance(r, Completion)
    assert r.x.shape == (6,) and r.s.shape == (3,) and np.ndim(r.cost) == 0
    assert isinstance(bool(r.converged), bool)
    rb = model.complete(np.array([[0.5, 0.5, 0.5, np.nan, np.nan, np.nan]] * 3))
    assert rb.x.shape == (3, 6) and rb.iterations.shape == (3,) and len(rb) == 3
    assert len(rb[1:]) == 2
    assert "3/3 matched" in rb.summary()


def test_unreachable_query_is_flagged_not_hidden(model):
    # far outside the mapped range: s* runs to the search box and leaves the node box
    x = np.array([np.nan, np.nan, np.nan, 5.0, -4.0, 9.0])
    r = model.complete(x, margin=0.2)
    assert r.extrapolated
    assert r.cost > 1e-3
    capped = model.complete(np.array([np.nan, np.nan, np.nan, 0.7, 0.4, 1.3]), max_iter=1)
    assert not capped.converged and capped.iterations == 1


def test_border_shift_moves_the_start_inside():
    from psom._search import start_points
    axes = [np.array([-1.0, 0.0, 1.0])] * 2
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    x = np.array([[0.9, -0.95], [0.1, 0.0], [0.2, 1.0], [1.0, -1.0]])
    s0 = start_points(nodes, x, np.ones((4, 2)), axes)
    # corner: both normals; interior: none; edge: one; an exact node match is not shifted
    np.testing.assert_allclose(s0, [[1 - 2 / 3, -1 + 2 / 3], [0.0, 0.0], [0.0, 1 - 2 / 3],
                                    [1.0, -1.0]])
    s1 = start_points(nodes, x[:1], np.ones((1, 2)), axes, border_shift=False)
    np.testing.assert_allclose(s1, [[1.0, -1.0]])


def test_ranked_nodes_agree_between_shared_and_per_query_metrics():
    from psom._search import ranked_nodes
    rng = np.random.default_rng(4)
    nodes, x = rng.normal(size=(60, 4)), rng.normal(size=(9, 4))
    p = np.tile(rng.uniform(0.5, 2.0, 4), (9, 1))
    shared = ranked_nodes(nodes, x, p, 5)[0]
    p2 = p.copy()
    p2[0] *= 1.0 + 1e-12  # forces the per-query path
    dense, dist = ranked_nodes(nodes, x, p2, 5)
    np.testing.assert_array_equal(shared, dense)
    table = ((x[:, None] - nodes[None]) ** 2 * p2[:, None]).sum(-1)
    brute = np.argsort(table, axis=1)[:, :5]
    np.testing.assert_array_equal(shared, brute)
    np.testing.assert_allclose(dist, np.take_along_axis(table, brute, axis=1), rtol=1e-10)


def test_names_mapping_and_dict_queries(model):
    ik = model.mapping(["x", "y", "z"], ["a", "b", "c"])
    q = np.array([[0.2, 0.4, 0.6], [0.7, 0.1, 0.3]])
    np.testing.assert_allclose(ik(smooth_map(q)), q, atol=1e-3)
    values, result = ik(smooth_map(q), full_output=True)
    assert result.all_converged
    r = model.complete({"a": [0.2, 0.7], "b": [0.4, 0.1], "c": [0.6, 0.3]})
    np.testing.assert_allclose(r.x[:, 3:], smooth_map(q), atol=2e-3)


def test_mapping_warns_when_a_query_does_not_converge(model):
    from psom import ConvergenceWarning
    ik = model.mapping(["x", "y", "z"], ["a"], max_iter=1)
    with pytest.warns(ConvergenceWarning, match="1 of 1 queries did not match .1 NOT_CONVERGED"):
        ik([[0.7, 0.4, 1.3]])


def test_from_function_chebyshev_places_samples_at_scaled_zeros():
    model = PSOM.from_function(lambda q: q ** 2, [(10.0, 20.0)], [3], spacing="chebyshev")
    expected = 15.0 + 5.0 * np.array([-np.sqrt(3) / 2, 0.0, np.sqrt(3) / 2])
    np.testing.assert_allclose(model.nodes[0], expected)
    np.testing.assert_allclose(model.weights[:, 0], expected)
    np.testing.assert_allclose(model.weights[:, 1], expected ** 2)


def test_weights_are_read_only_and_default_metric_is_eq_8_3():
    model = PSOM([[0.0, 10.0], [2.0, 30.0]])
    with pytest.raises(ValueError):
        model.weights[0, 0] = 1.0
    np.testing.assert_allclose(model.metric_weights, [1 / 4, 1 / 400])


def test_threaded_workers_give_identical_results(model):
    rng = np.random.default_rng(5)
    q = rng.uniform(0.1, 0.9, (300, 3))
    X = np.concatenate([np.full((300, 3), np.nan), smooth_map(q)], axis=1)
    serial = model.complete(X, chunk_size=64)
    threaded = model.complete(X, chunk_size=64, workers=2)
    for field in ("x", "s", "cost", "iterations", "converged", "extrapolated"):
        np.testing.assert_array_equal(getattr(threaded, field), getattr(serial, field))
