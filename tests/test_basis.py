"""Property tests of the 1-D barycentric Lagrange basis and the tensor-product manifold."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from psom import PSOM, LagrangeBasis, lagrange_basis
from psom.nodes import chebyshev, equidistant


@st.composite
def node_axes(draw, min_n=2, max_n=9):
    """Strictly increasing, well separated node sets of random size and placement."""
    n = draw(st.integers(min_n, max_n))
    gaps = draw(arrays(float, n - 1, elements=st.floats(0.2, 3.0)))
    start = draw(st.floats(-5.0, 5.0))
    return start + np.concatenate([[0.0], np.cumsum(gaps)])


@given(node_axes())
def test_kronecker_property_at_nodes(nodes):
    values = LagrangeBasis(nodes)(nodes, order=0)[0]
    np.testing.assert_array_equal(values, np.eye(nodes.size))


@given(node_axes(), st.floats(-1.5, 1.5))
def test_partition_of_unity_and_zero_derivative_sums(nodes, t):
    x = np.array([nodes[0] + (t + 1.0) / 2.0 * (nodes[-1] - nodes[0])])
    out = LagrangeBasis(nodes)(x, order=2)
    scale = (nodes[-1] - nodes[0])
    np.testing.assert_allclose(out[0].sum(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(out[1].sum(axis=1) * scale, 0.0, atol=1e-8)
    np.testing.assert_allclose(out[2].sum(axis=1) * scale**2, 0.0, atol=1e-6)


@given(node_axes(), st.data())
def test_reproduces_polynomials_below_degree_n(nodes, data):
    degree = data.draw(st.integers(0, nodes.size - 1))
    coef = data.draw(arrays(float, degree + 1, elements=st.floats(-2.0, 2.0)))
    centre, half = nodes.mean(), (nodes[-1] - nodes[0]) / 2
    poly = np.polynomial.Polynomial(coef, domain=[centre - half, centre + half])
    x = np.linspace(nodes[0] - half / 2, nodes[-1] + half / 2, 17)
    out = LagrangeBasis(nodes)(x, order=2)
    ref = [poly(x), poly.deriv(1)(x), poly.deriv(2)(x)]
    size = 1.0 + np.abs(poly(nodes)).max()
    # rounding grows with each derivative like Markov's bound, (n^2 / half-width) per order
    growth = nodes.size**2 / half
    for r in range(3):
        np.testing.assert_allclose(out[r] @ poly(nodes), ref[r], atol=1e-10 * size * growth**r)


@given(node_axes(), st.floats(0.05, 0.95), st.integers(0, 8))
def test_derivatives_match_finite_differences(nodes, frac, j):
    j = j % nodes.size
    x0 = nodes[0] + frac * (nodes[-1] - nodes[0])
    h = 1e-5 * (nodes[-1] - nodes[0])
    b = LagrangeBasis(nodes)
    out = b(np.array([x0]), order=2)
    v = b(np.array([x0 - h, x0 + h]), order=1)
    fd1 = (v[0, 1, j] - v[0, 0, j]) / (2 * h)
    fd2 = (v[1, 1, j] - v[1, 0, j]) / (2 * h)
    tol = 1e-5 * (1 + np.abs(out[1:, 0]).max())
    assert abs(out[1, 0, j] - fd1) < tol * 10
    assert abs(out[2, 0, j] - fd2) < tol * 100


@pytest.mark.parametrize("nodes", [equidistant(7), chebyshev(7), chebyshev(12, 3.0, 4.0)])
@pytest.mark.parametrize("offset", [0.0, 1e-300, 1e-200, 1e-15, 1e-13, 1e-9])
def test_stable_arbitrarily_close_to_a_node(nodes, offset):
    """Values and derivatives are continuous through a node: no 0/0, no cancellation."""
    x = np.array([nodes[3] + offset, nodes[3] - offset])
    b = LagrangeBasis(nodes)
    near = b(x, order=2)
    at = b(np.array([nodes[3]]), order=2)
    assert np.all(np.isfinite(near))
    np.testing.assert_allclose(near[:, 0], at[:, 0], atol=1e-6 * max(1.0, abs(at).max()))
    np.testing.assert_allclose(near[:, 1], at[:, 0], atol=1e-6 * max(1.0, abs(at).max()))


def test_functional_form_and_shapes():
    out = lagrange_basis([0.0, 1.0, 2.0], np.zeros((4, 5)), order=1)
    assert out.shape == (2, 4, 5, 3)
    np.testing.assert_array_equal(out[0, ..., 0], 1.0)


def test_many_nodes_do_not_overflow():
    nodes = equidistant(40, -1000.0, 1000.0)
    out = LagrangeBasis(nodes)(np.array([1.0, 333.3]), order=1)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out[0].sum(axis=1), 1.0, atol=1e-6)


# ---------------------------------------------------------------- tensor product (the manifold)
@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(2, 4), min_size=1, max_size=4), st.integers(0, 2**32 - 1))
def test_tensor_manifold_interpolates_nodes_and_is_partition_of_unity(shape, seed):
    rng = np.random.default_rng(seed)
    W = rng.normal(size=tuple(shape) + (3,))
    model = PSOM(W, "chebyshev")
    np.testing.assert_allclose(model(model.node_points()), W, atol=1e-12)
    const = PSOM(np.ones(tuple(shape) + (1,)), "chebyshev")
    s = rng.uniform(-1.2, 1.2, size=(5, len(shape)))
    np.testing.assert_allclose(const(s), 1.0, atol=1e-12)
    np.testing.assert_allclose(const.jacobian(s), 0.0, atol=1e-10)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(2, 4), min_size=1, max_size=4), st.integers(0, 2**32 - 1))
def test_tensor_reproduces_polynomials_of_degree_below_n_per_axis(shape, seed):
    rng = np.random.default_rng(seed)
    axes = [np.sort(rng.uniform(-1, 1, n)) + np.arange(n) for n in shape]
    coefs = [rng.normal(size=n) for n in shape]

    def f(s):
        return np.prod([np.polynomial.polynomial.polyval(s[..., v], c)
                        for v, c in enumerate(coefs)], axis=0)

    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    model = PSOM(f(grid)[..., None], axes)
    s = np.stack([rng.uniform(a[0], a[-1], 6) for a in axes], axis=1)
    np.testing.assert_allclose(model(s)[:, 0], f(s), atol=1e-9 * (1 + np.abs(f(grid)).max()))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(2, 4), min_size=1, max_size=4), st.integers(0, 2**32 - 1))
def test_manifold_derivatives_match_finite_differences(shape, seed):
    rng = np.random.default_rng(seed)
    model = PSOM(rng.normal(size=tuple(shape) + (2,)))
    m = len(shape)
    s = rng.uniform(-0.9, 0.9, size=(3, m))
    h = 1e-5
    J = model.jacobian(s)
    H = model.hessian(s)
    for v in range(m):
        e = np.zeros(m)
        e[v] = h
        np.testing.assert_allclose((model(s + e) - model(s - e)) / (2 * h), J[..., v], atol=1e-6)
        np.testing.assert_allclose((model.jacobian(s + e) - model.jacobian(s - e)) / (2 * h),
                                   H[..., v], atol=1e-5)
    np.testing.assert_allclose(H, np.swapaxes(H, -1, -2))


def test_requested_components_only():
    rng = np.random.default_rng(1)
    model = PSOM(rng.normal(size=(3, 4, 5)))
    s = rng.uniform(-1, 1, (7, 2))
    np.testing.assert_allclose(model(s, components=[4, 1]), model(s)[:, [4, 1]])
    assert model.jacobian(s, components=[2]).shape == (7, 1, 2)
    assert model(s.reshape(7, 1, 2)).shape == (7, 1, 5)


@pytest.mark.parametrize("spacing", [equidistant, chebyshev])
@pytest.mark.parametrize("n", [2, 3, 5, 7])
@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_full_degree_polynomials_far_outside_the_node_box(spacing, n, data):
    """Issue 11: at 1e4 spans the barycentric sum cancelled (m([1e4]) gave 3692 for 1e4)."""
    nodes = spacing(n, -1.0, 1.0)
    coef = np.array(data.draw(st.lists(st.floats(0.5, 2.0), min_size=n, max_size=n)))
    coef *= data.draw(st.sampled_from([-1.0, 1.0]))
    x = data.draw(st.sampled_from([-1.0, 1.0])) * 2.0 * data.draw(st.floats(10.0, 1e4))
    out = LagrangeBasis(nodes)(np.array([x]), 2)[:, 0] @ np.polyval(coef, nodes)
    exact = [np.polyval(np.polyder(coef, r), x) for r in range(3)]
    for r in range(min(3, n)):  # a polynomial of degree n - 1 has n - 1 nonzero derivatives
        np.testing.assert_allclose(out[r], exact[r], rtol=1e-10)


def test_quadratic_model_far_outside_and_engines_agree():
    model = PSOM.from_function(lambda q: q ** 2, [(0.0, 2.0)], [3])
    np.testing.assert_allclose(model([[1e4], [-3e4]]), [[1e4, 1e8], [-3e4, 9e8]], rtol=1e-12)
    np.testing.assert_allclose(model.jacobian([1e4])[:, 0], [1.0, 2e4], rtol=1e-10)
    np.testing.assert_allclose(model.hessian([1e4])[:, 0, 0], [0.0, 2.0], atol=1e-6)
    # the product form takes over just outside the box: continuous to rounding
    inside, outside = model([[2.0 - 1e-12], [2.0 + 1e-12]])
    np.testing.assert_allclose(inside, outside, atol=1e-10)


def test_issue_reproducer_far_outside():
    model = PSOM.from_function(lambda q: q ** 2, [(0.0, 2.0)], [5])
    # q is a line held by 5 nodes: exact to rounding of the quartic basis terms (~1e17)
    np.testing.assert_allclose(model([1e4]), [1e4, 1e8], rtol=1e-6)
