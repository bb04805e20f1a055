import numpy as np
import pytest

from psom.baselines import BASELINES, baseline_predictions, nrms
from psom.errors import ShapeError


def _grid_samples(n):
    axes = [np.linspace(-1, 1, n), np.linspace(0, 2, n)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    Y = np.stack([np.sin(X[:, 0]) * X[:, 1], X[:, 0] ** 2], -1)
    return axes, X, Y


def test_all_baselines_fit_a_smooth_grid_function():
    axes, X, Y = _grid_samples(5)
    rng = np.random.default_rng(0)
    T = rng.uniform([-0.9, 0.1], [0.9, 1.9], (50, 2))
    truth = np.stack([np.sin(T[:, 0]) * T[:, 1], T[:, 0] ** 2], -1)
    out = baseline_predictions(X, Y, T, grid=axes, seed=0)
    assert list(out) == list(BASELINES)
    for name, pred in out.items():
        assert pred.shape == (50, 2)
        assert nrms(pred, truth) < 0.1, name


def test_interpolating_baselines_reproduce_training_samples():
    axes, X, Y = _grid_samples(4)
    out = baseline_predictions(X, Y, X, grid=axes, methods=["RBF", "RGI"])
    for pred in out.values():
        np.testing.assert_allclose(pred, Y, atol=1e-8)


def test_rgi_is_left_out_without_a_grid_and_is_seeded():
    _, X, Y = _grid_samples(3)
    a = baseline_predictions(X, Y, X[:3], methods=["RGI", "MLP"], seed=3)
    b = baseline_predictions(X, Y, X[:3], methods=["RGI", "MLP"], seed=3)
    assert list(a) == ["MLP"]
    np.testing.assert_array_equal(a["MLP"], b["MLP"])


def test_bad_input():
    _, X, Y = _grid_samples(3)
    with pytest.raises(ShapeError):
        baseline_predictions(X, Y[:-1], X)
    with pytest.raises(ValueError, match="known"):
        baseline_predictions(X, Y, X, methods=["SVM"])
    with pytest.raises(ShapeError):
        baseline_predictions(X, Y, X, grid=[np.arange(3)], methods=["RGI"])


def test_nrms():
    t = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert nrms(t, t) == 0.0
    assert nrms(t + [1.0, 0.0], t) == pytest.approx(1.0)
