"""Self-organization (Eq. 3.10) and on-line adaptation (Eq. 4.14 / 4.15)."""

import itertools

import numpy as np
import pytest

from psom import PSOM, PSOMError, ShapeError, NonFiniteError, MetricError, self_organize
from psom._learning import lattice_coordinates, tensor_basis
from psom.tasks.barrel import barrel, barrel_grid


def _lattice_symmetries(W):
    """All 48 axis permutations and flips of a cubic lattice of reference vectors."""
    for perm in itertools.permutations(range(3)):
        V = np.transpose(W, perm + (3,))
        for flips in itertools.product([False, True], repeat=3):
            axes = [v for v, f in enumerate(flips) if f]
            yield np.flip(V, axis=axes) if axes else V


def _completion_error(model, X):
    q = X.copy()
    q[:, 3:] = np.nan
    return np.mean(np.linalg.norm(model.complete(q).x[:, 3:] - X[:, 3:], axis=1))


@pytest.mark.parametrize("method", ["batch", "online"])
def test_shuffled_barrel_is_recovered_in_order(method):
    W, nodes = barrel_grid((3, 3, 3))
    X = W.reshape(-1, 6)[np.random.default_rng(3).permutation(27)]
    som = self_organize(X, (3, 3, 3), method=method, random_state=0)
    best = min(np.max(np.abs(V - W)) for V in _lattice_symmetries(som.weights))
    # Each node must have taken its own sample, in grid order up to a lattice symmetry.
    assert np.all(np.bincount(som.winners, minlength=27) == 1)
    tol = 1e-4 if method == "batch" else 0.2  # on-line: rate decays before full convergence
    assert best < tol
    rng = np.random.default_rng(7)
    xin = rng.uniform(-0.9, 0.9, (300, 3))
    test = np.hstack([xin, barrel(xin)])
    direct = _completion_error(PSOM(W, nodes), test)
    learned = _completion_error(som.model, test)
    assert learned < direct * (1.0 + (1e-3 if method == "batch" else 3.0))


def test_self_organize_is_deterministic_and_uses_no_global_state():
    X = np.random.default_rng(0).uniform(-1, 1, (200, 2))
    np.random.seed(1)
    a = self_organize(X, (4, 4), method="online", steps=500, init="random", random_state=5)
    np.random.seed(2)
    b = self_organize(X, (4, 4), method="online", steps=500, init="random", random_state=5)
    np.testing.assert_array_equal(a.weights, b.weights)
    c = self_organize(X, (4, 4), method="online", steps=500, init="random", random_state=6)
    assert not np.array_equal(a.weights, c.weights)


def test_self_organize_chain_orders_a_curve_and_reports_errors():
    t = np.random.default_rng(1).uniform(0, 1, 300)
    X = np.stack([np.cos(2 * t), np.sin(2 * t)], axis=1)
    som = self_organize(X, (10,), random_state=0, init="random")
    angle = np.unwrap(np.arctan2(som.weights[:, 1], som.weights[:, 0]))
    assert np.all(np.diff(angle) > 0) or np.all(np.diff(angle) < 0)
    assert 0 < som.quantization_error < 0.1
    assert som.winners.shape == (300,)


def test_self_organize_bad_input():
    X = np.zeros((10, 2))
    with pytest.raises(ShapeError):
        self_organize(np.zeros(5), (3,))
    with pytest.raises(NonFiniteError):
        self_organize(np.full((5, 2), np.nan), (3,))
    with pytest.raises(PSOMError):
        self_organize(X + np.arange(10)[:, None], (3,), method="online", rate=1.5)
    with pytest.raises(ValueError):
        self_organize(X, (3,), init="grid")
    with pytest.raises(ShapeError):
        self_organize(np.zeros((10, 1)), (3, 3))  # PCA plane needs d >= m


def test_tensor_basis_matches_the_manifold():
    W, nodes = barrel_grid((3, 3, 3))
    model = PSOM(W, nodes)
    s = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    H = tensor_basis(model._bases, s)
    np.testing.assert_allclose(H @ model.flat_weights, model(s), atol=1e-12)
    np.testing.assert_allclose(H.sum(axis=1), 1.0, atol=1e-12)
    assert lattice_coordinates((3, 3, 3)).shape == (27, 3)


def test_adapt_learns_outputs_from_scratch():
    # Input x1 spans the lattice in order; the output x2 = x1^2 starts at zero.
    model = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    x1 = np.random.default_rng(0).uniform(-1, 1, 300)
    res = model.adapt(np.stack([x1, x1 ** 2], axis=1), [1.0, 0.0], rate=0.5)
    np.testing.assert_allclose(model.weights, [[-1, 1], [0, 0], [1, 1]], atol=1e-3)
    assert res.error.shape == (300,) and res.s.shape == (300, 1) and res.converged.all()
    assert res.error[:20].mean() > 100 * res.error[-20:].mean()
    assert np.all(res.error_after <= res.error + 1e-12)


def test_adapt_batch_equals_the_sequence_of_single_steps():
    rng = np.random.default_rng(4)
    W, nodes = barrel_grid((3, 3, 3))
    a, b = PSOM(W, nodes), PSOM(W, nodes)
    xin = rng.uniform(-1, 1, (15, 3))
    X = np.hstack([xin, barrel(xin) + 0.1])
    p = np.r_[np.ones(3), np.zeros(3)]
    a.adapt(X, p, rate=0.3)
    for x in X:
        b.adapt(x, p, rate=0.3)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-12)


def test_adapt_per_component_rate_and_unknown_components():
    model = PSOM([[-1.0, 0.0, 5.0], [0.0, 0.0, 5.0], [1.0, 0.0, 5.0]])
    x = np.array([[0.0, 1.0, np.nan]])
    model.adapt(x, [1.0, 0.0, 0.0], rate=[1.0, 0.5, 1.0])
    # s* = 0 hits the middle node exactly: it moves half way in x2, x3 is untouched.
    np.testing.assert_allclose(model.weights[:, 1], [0.0, 0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(model.weights[:, 2], 5.0)


def test_adapt_schedule_per_step():
    model = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    x = np.array([[0.0, 1.0], [0.0, 1.0]])
    model.adapt(x, [1.0, 0.0], rate=np.array([[0.5], [0.5]]))
    assert model.weights[1, 1] == pytest.approx(0.75)


def test_rule_4_15_distorts_a_correct_parabola_while_4_14_keeps_it():
    rng = np.random.default_rng(0)
    x1 = rng.uniform(-1, 1, 200)
    X = np.stack([x1, x1 ** 2], axis=1)
    grid = np.linspace(-1, 1, 41)
    deviation = {}
    for rule in ("walter", "ritter"):
        model = PSOM([[-1.0, 1.0], [0.0, 0.0], [1.0, 1.0]])
        model.adapt(X, [1.0, 0.0], rate=0.15, rule=rule)
        out = model.complete(np.stack([grid, np.full_like(grid, np.nan)], axis=1)).x[:, 1]
        deviation[rule] = np.max(np.abs(out - grid ** 2))
    assert deviation["walter"] < 1e-6
    assert deviation["ritter"] > 0.05


def test_adapt_bad_input():
    model = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    good = np.array([[0.5, 0.25]])
    for rate in (0.0, -0.1, 1.5, np.nan):
        with pytest.raises(PSOMError):
            model.adapt(good, rate=rate)
    with pytest.raises(ShapeError):
        model.adapt(good, rate=[0.5, 0.5, 0.5])
    with pytest.raises(ShapeError):
        model.adapt(np.zeros((2, 3)), rate=0.5)
    with pytest.raises(NonFiniteError):
        model.adapt([[np.inf, 0.0]], rate=0.5)
    with pytest.raises(MetricError):
        model.adapt([[np.nan, 0.0]], [1.0, 0.0], rate=0.5)
    with pytest.raises(ValueError):
        model.adapt(good, rate=0.5, rule="kohonen")
    np.testing.assert_array_equal(model.weights[:, 1], 0.0)  # nothing applied
