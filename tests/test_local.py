import numpy as np
import pytest

from psom import PSOM
from psom.errors import NodeSetError
from psom._local import LocalPSOM
from psom.nodes import chebyshev
from psom.tasks import bell


def _bell(n, lam=0.5):
    return PSOM.from_function(lambda q: bell.bell(q, lam), [bell.RANGE] * 2, [n, n])


def _queries(T):
    return np.c_[T, np.full(len(T), np.nan)]


@pytest.fixture(scope="module")
def test_set():
    T = bell.random_points(200, np.random.default_rng(1))
    return T, bell.bell(T, 0.5)[:, 0]


def test_full_size_subgrid_equals_the_psom(test_set):
    T, _ = test_set
    full = _bell(4)
    local = LocalPSOM(full.weights, [chebyshev(4)] * 2, subgrid=4)
    ref = PSOM(full.weights, [chebyshev(4)] * 2).complete(_queries(T))
    np.testing.assert_allclose(local.complete(_queries(T)).x, ref.x, atol=1e-7)


def test_two_of_n_is_the_bilinear_interpolant():
    full = _bell(5)
    local = LocalPSOM(full.weights, subgrid=2)
    s = np.array([[0.3, -0.8], [-0.1, 0.6]])
    h = 0.5
    for q in s:
        i, j = np.floor((q + 1) / h).astype(int)
        u, v = (q + 1) / h - [i, j]
        W = full.weights[..., 2]
        ref = ((1 - u) * (1 - v) * W[i, j] + u * (1 - v) * W[i + 1, j]
               + (1 - u) * v * W[i, j + 1] + u * v * W[i + 1, j + 1])
        np.testing.assert_allclose(local(q, [2]), [ref], atol=1e-12)


@pytest.mark.parametrize("subgrid,selection", [(2, "auto"), (3, "centred"), (3, "lower"),
                                               (3, "upper"), (4, "auto")])
def test_local_psom_beats_the_global_one_on_a_large_grid(test_set, subgrid, selection):
    T, goal = test_set
    full = _bell(9, 0.3)
    goal = bell.bell(T, 0.3)[:, 0]
    local = LocalPSOM(full.weights, subgrid=subgrid, selection=selection)
    out = local.complete(_queries(T))
    assert out.converged.all()
    rms_local = np.sqrt(np.mean((out.x[:, 2] - goal) ** 2))
    rms_full = np.sqrt(np.mean((full.complete(_queries(T)).x[:, 2] - goal) ** 2))
    assert rms_local < 0.05 < rms_full


def test_interval_variants_are_continuous_and_centred_jumps():
    # along a line crossing a node line: continuous rules change window on node lines
    full = _bell(7, 0.3)
    line = np.c_[np.linspace(-0.9, 0.9, 400), np.full(400, 0.1)]
    jumps = {}
    for selection in ("lower", "upper", "centred"):
        model = LocalPSOM(full.weights, subgrid=3, selection=selection)
        values = model(line, [2])[:, 0]
        jumps[selection] = np.abs(np.diff(values)).max()
    step = np.abs(np.diff(_bell(7, 0.3)(line, [2])[:, 0])).max()
    assert jumps["lower"] < 3 * step and jumps["upper"] < 3 * step
    assert jumps["centred"] > 3 * step


def test_shift_window_reselects_when_s_leaves_it():
    # a 1-D map whose nearest node lies two intervals from the solution
    model = LocalPSOM([[0.0, 0.0], [1.0, 0.1], [2.0, 0.2], [3.0, 5.0], [4.0, 5.1]], subgrid=2)
    for y in (4.0, 2.6, 0.05):
        r = model.complete([np.nan, y])
        assert r.converged
        np.testing.assert_allclose(model(r.s, [1]), [y], atol=1e-9)
    a = model.nodes[0]
    r = model.complete([np.nan, 4.0])  # nearest node 3, solution in the interval below it
    assert a[2] <= r.s[0] <= a[3]


def test_batch_uses_different_windows_in_one_search(test_set):
    T, _ = test_set
    local = LocalPSOM(_bell(9).weights, subgrid=3)
    batch = local.complete(_queries(T[:20]))
    one_by_one = np.array([local.complete(_queries(T[i:i + 1])).x[0] for i in range(20)])
    np.testing.assert_allclose(batch.x, one_by_one, atol=1e-12)


def test_restarts_and_from_function_work_with_local_psom():
    model = LocalPSOM.from_function(lambda q: q ** 2, [(0.0, 3.0)], [7], subgrid=3,
                                    names=["q", "y"])
    r = model.complete({"y": [4.0, 0.25]}, restarts=2)
    np.testing.assert_allclose(r.x[:, 0], [2.0, 0.5], atol=1e-6)


def test_bad_input():
    W = _bell(5).weights
    with pytest.raises(NodeSetError, match="subgrid"):
        LocalPSOM(W, subgrid=6)
    with pytest.raises(NodeSetError, match="subgrid"):
        LocalPSOM(W, subgrid=1)
    with pytest.raises(NodeSetError, match="odd"):
        LocalPSOM(W, subgrid=2, selection="centred")
    with pytest.raises(NodeSetError, match="even"):
        LocalPSOM(W, subgrid=3, selection="shift")
    with pytest.raises(ValueError, match="selection"):
        LocalPSOM(W, subgrid=3, selection="middle")


@pytest.mark.parametrize("subgrid, selection", [(3, "centred"), (2, "shift"), (3, "lower")])
def test_the_cost_and_status_are_those_of_the_answer(subgrid, selection):
    """Where the window still moved after the last round (a centred window alternating
    across a jump of the piecewise manifold, an unsettled interval rule), the answer is
    model(s*) on the window s* selects, and its cost (hence residual and status) is that of
    this answer, not the last search's on the window before."""
    rng = np.random.default_rng(1)
    axes = [np.linspace(0.0, 2.0, n) for n in (7, 6, 5)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    W = np.tanh(grid @ rng.normal(size=(3, 6))) + 0.1 * rng.normal(size=(7, 6, 5, 6))
    local = LocalPSOM(W, axes, subgrid=subgrid, selection=selection)
    S = np.stack([rng.uniform(a[0], a[-1], 400) for a in axes], axis=1)
    X = np.c_[np.full((400, 3), np.nan), PSOM(W, axes)(S)[:, 3:]]
    r = local.complete(X, retries=0)
    np.testing.assert_allclose(r.w, local(r.s), rtol=0, atol=1e-12)
    p = local.metric_weights[3:]
    cost = 0.5 * np.sum(p * (X[:, 3:] - r.w[:, 3:]) ** 2, axis=1)
    np.testing.assert_allclose(r.cost, cost, rtol=1e-9, atol=1e-15)
