"""Topology diagnostics: topographic product, quantization and topographic errors, folds."""

import numpy as np
import pytest

from psom import (PSOM, NonFiniteError, ShapeError, fold_fraction, quantization_error,
                  self_organize, topographic_error, topographic_product)


def _grid(n):
    return np.stack(np.meshgrid(np.arange(float(n)), np.arange(float(n)), indexing="ij"), -1)


def _swap(W, a, b):
    flat = W.reshape(-1, W.shape[-1]).copy()
    flat[[a, b]] = flat[[b, a]]
    return flat.reshape(W.shape)


def test_swapped_reference_vectors_are_detected():
    W = _grid(5)
    X = np.random.default_rng(0).uniform(0, 4, (2000, 2))
    assert topographic_error(W, X) == 0.0
    bad = _swap(W, 6, 18)
    assert topographic_error(bad, X) > 0.05
    assert quantization_error(bad, X) == pytest.approx(quantization_error(W, X))
    assert abs(topographic_product(W)) < 1e-12
    # The topographic product is a global average and reacts only weakly to one swap.
    assert abs(topographic_product(bad)) > 1e-4


def test_twist_of_fig_5_7_is_a_fold():
    square = np.array([[[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
    assert fold_fraction(PSOM(square), [0, 1]) == 0.0
    assert fold_fraction(PSOM(_swap(square, 2, 3)), [0, 1]) > 0.3
    s = np.stack(np.meshgrid(*[np.linspace(-1, 1, 3)] * 2, indexing="ij"), -1)
    W = np.concatenate([s, np.sin(s[..., :1]) + s[..., 1:] ** 2], axis=-1)
    assert fold_fraction(PSOM(W), [0, 1]) == 0.0
    assert fold_fraction(PSOM(_swap(W, 7, 8)), [0, 1]) > 0.05


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    square = rng.uniform(-1, 1, (800, 2))
    line = np.stack([np.linspace(-1, 1, 800), 0.01 * rng.standard_normal(800)], axis=1)
    return square, line


def test_topographic_product_sign_tells_the_lattice_dimension(data):
    square, line = data
    too_small = topographic_product(self_organize(square, (25,), random_state=0).weights)
    matched = topographic_product(self_organize(square, (5, 5), random_state=0).weights)
    too_large = topographic_product(self_organize(line, (5, 5), random_state=0).weights)
    assert too_small < -0.02
    assert too_large > 0.02
    assert abs(matched) < 0.01


def test_topographic_error_uses_lattice_adjacency_not_node_positions():
    # Chebyshev nodes change node positions, not who is a neighbour.
    W = _grid(3)
    model = PSOM(W, "chebyshev")
    X = np.random.default_rng(1).uniform(0, 2, (500, 2))
    assert topographic_error(model, X) == topographic_error(W, X) == 0.0
    diag = np.array([[0.5, 0.5]])  # best (0,0), second (1,1) or (0,1): ties broken by index
    assert topographic_error(W, diag * 0 + [[0.45, 0.55]], connectivity="full") == 0.0


def test_components_selection():
    W = np.concatenate([_grid(4), np.random.default_rng(0).uniform(size=(4, 4, 1))], axis=-1)
    assert abs(topographic_product(PSOM(W), [0, 1])) < 1e-12
    X = np.random.default_rng(2).uniform(0, 3, (100, 2))
    assert quantization_error(PSOM(W), X, [0, 1]) < 0.5


def test_bad_input():
    W = _grid(3)
    with pytest.raises(ShapeError):
        topographic_error(W, np.zeros((4, 3)))
    with pytest.raises(NonFiniteError):
        quantization_error(W, [[np.nan, 0.0]])
    with pytest.raises(ShapeError):
        topographic_product(np.zeros((3, 3, 2)))  # coincident vectors
    with pytest.raises(ValueError):
        topographic_error(W, [[0.0, 0.0]], connectivity="hex")
    with pytest.raises(ShapeError):
        fold_fraction(PSOM(W), [0])
