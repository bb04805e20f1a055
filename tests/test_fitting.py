"""psom.fit: least-squares reference vectors from scattered samples."""

import numpy as np
import pytest

from psom import PSOM, NonFiniteError, PSOMError, ShapeError, fit
from psom._fitting import second_difference_matrix
from psom.tasks.barrel import barrel, barrel_grid, barrel_samples


def test_fit_on_the_grid_reproduces_direct_construction():
    W, nodes = barrel_grid((3, 3, 3))
    S = W[..., :3].reshape(-1, 3)
    model = fit(S, W.reshape(-1, 6), (3, 3, 3))
    np.testing.assert_allclose(model.weights, W, atol=1e-12)
    for a, b in zip(model.nodes, nodes):
        np.testing.assert_allclose(a, b)


def test_fit_jittered_barrel_beats_direct_assignment():
    grid, X = barrel_samples((3, 3, 3), jitter=0.3, random_state=0)
    direct = PSOM(X, [np.array([-1.0, 0.0, 1.0])] * 3)
    fitted = fit(X[..., :3].reshape(-1, 3), X.reshape(-1, 6), (3, 3, 3),
                 nodes=[np.array([-1.0, 0.0, 1.0])] * 3)
    xin = np.random.default_rng(1).uniform(-0.8, 0.8, (200, 3))
    q = np.hstack([xin, np.full((200, 3), np.nan)])
    err = {name: np.mean(np.linalg.norm(m.complete(q).x[:, 3:] - barrel(xin), axis=1))
           for name, m in (("direct", direct), ("fit", fitted))}
    assert err["fit"] < err["direct"]
    # The fit interpolates the 27 samples exactly (27 nodes, no smoothing).
    np.testing.assert_allclose(fitted(X[..., :3].reshape(-1, 3)), X.reshape(-1, 6), atol=1e-9)


def test_smoothing_makes_few_samples_well_posed_and_keeps_linear_maps():
    rng = np.random.default_rng(2)
    S = rng.uniform(-1, 1, (8, 2))
    X = np.hstack([S, (S @ [[1.0], [-2.0]]) + 0.5])
    with pytest.raises(ShapeError, match="cannot determine"):
        fit(S, X, (4, 4))
    model = fit(S, X, (4, 4), nodes=[np.linspace(-1, 1, 4)] * 2, smoothing=1.0)
    s = rng.uniform(-1, 1, (50, 2))
    # A linear map has zero second differences: the penalty does not bias it.
    np.testing.assert_allclose(model(s)[:, 2], s @ [1.0, -2.0] + 0.5, atol=1e-9)


def test_smoothing_reduces_noise():
    rng = np.random.default_rng(3)
    S = rng.uniform(-1, 1, (400, 2))
    truth = lambda s: np.sin(s[:, :1]) * np.cos(s[:, 1:])  # noqa: E731
    X = np.hstack([S, truth(S) + 0.2 * rng.standard_normal((400, 1))])
    nodes = [np.linspace(-1, 1, 7)] * 2
    s = rng.uniform(-0.9, 0.9, (300, 2))
    errs = [np.sqrt(np.mean((fit(S, X, (7, 7), nodes, smoothing=lam)(s)[:, 2:] - truth(s)) ** 2))
            for lam in (0.0, 10.0)]
    assert errs[1] < errs[0]


def test_second_difference_matrix_is_exact_for_nonuniform_linear_data():
    axis = np.array([0.0, 0.3, 1.0, 2.5])
    D = second_difference_matrix([axis])
    np.testing.assert_allclose(D @ (3 * axis - 1), 0.0, atol=1e-12)
    assert np.all(np.abs(D @ axis ** 2) > 0)
    assert second_difference_matrix([np.array([0.0, 1.0])]).shape == (0, 2)


def test_fit_default_nodes_span_the_samples():
    S = np.random.default_rng(0).uniform([0, 10], [1, 20], (50, 2))
    model = fit(S, np.hstack([S, S[:, :1] * S[:, 1:]]), (3, 3), "chebyshev")
    assert model.nodes[0][0] > S[:, 0].min() and model.nodes[1][-1] < S[:, 1].max()
    np.testing.assert_allclose(model(S)[:, 2], S[:, 0] * S[:, 1], atol=1e-9)


def test_fit_bad_input():
    S = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    X = np.hstack([S, S[:, :1]])
    with pytest.raises(ShapeError):
        fit(S, X[:10], (3, 3))
    with pytest.raises(ShapeError):
        fit(S, X, (3, 3, 3))
    with pytest.raises(NonFiniteError):
        fit(np.where(S > 0.9, np.nan, S), X, (3, 3))
    with pytest.raises(PSOMError):
        fit(S, X, (3, 3), smoothing=-1.0)
    # Enough samples but only two distinct values along axis 1: rank deficient.
    S2 = np.c_[S[:, 0], np.where(S[:, 1] > 0, 1.0, -1.0)]
    with pytest.raises(PSOMError, match="determine only"):
        fit(S2, X, (3, 3))


def test_fit_auto_folds_in_closed_form_equal_refits():
    """fit_auto scores its candidates without refitting them per fold; each closed form
    equals the refit it stands for: the kernel's block leave-fold-out formula a model
    solved without the fold (hyperparameters held), the lattice's hole filling the lattice
    fit with a vanishing penalty on the same nodes, the smoothed fit's normal equations
    the penalised least-squares fit."""
    from psom import KernelPSOM
    from psom._fitting import (_AUTO_SMOOTHING, _hole_fill_fold, _penalised_fold,
                               lattice_fit)

    rng = np.random.default_rng(31)
    S = rng.uniform(size=(40, 2))
    X = np.column_stack([S, np.sin(3 * S[:, 0]) * S[:, 1], np.exp(S[:, 1])])
    # (a Matern kernel: well conditioned, so the identity shows to many digits; a long
    # Gaussian agrees only to its condition number times rounding)
    model = KernelPSOM(S, X, family="matern52")
    test = np.array([3, 7, 19, 30, 38])
    keep = np.setdiff1d(np.arange(40), test)
    c = model.choice
    refit = KernelPSOM(S[keep], X[keep], family=c.family, degree=c.degree, noise=c.noise,
                       scales=c.scales, domain=model.domain,
                       _unit_inverse_scales=model._inv_l * (S[keep].max(0) - S[keep].min(0))
                       / (S.max(0) - S.min(0)))
    np.testing.assert_allclose(model.fold_residuals(test, [2, 3]),
                               refit(S[test])[:, 2:] - X[test][:, 2:], rtol=1e-5, atol=1e-9)
    # the lattice PSOM's fold: holes filled by least second differences
    ax = np.linspace(0.0, 1.0, 5)
    G = np.stack(np.meshgrid(ax, ax, indexing="ij"), -1).reshape(-1, 2)
    Y = np.column_stack([np.cos(2 * G[:, 0]) + G[:, 1] ** 3])
    holes = np.array([6, 12, 18])
    D = second_difference_matrix([ax, ax])
    known = np.setdiff1d(np.arange(25), holes)
    tiny = lattice_fit(G[known], Y[known], (5, 5), [ax, ax], smoothing=1e-9)
    np.testing.assert_allclose(_hole_fill_fold(D, Y, holes), tiny(G[holes]) - Y[holes],
                               atol=1e-6)
    # the smoothed fit's fold
    from psom._basis import LagrangeBasis
    from psom._utils import tensor_basis

    nodes = [np.linspace(S[:, v].min(), S[:, v].max(), 4) for v in range(2)]
    Phi = tensor_basis([LagrangeBasis(a) for a in nodes], S)
    Ds = second_difference_matrix(nodes)
    smooth = lattice_fit(S[keep], X[keep, 2:], (4, 4), nodes, smoothing=_AUTO_SMOOTHING)
    np.testing.assert_allclose(_penalised_fold(Phi, Ds, _AUTO_SMOOTHING, X[:, 2:], test),
                               smooth(S[test]) - X[test, 2:], rtol=1e-6, atol=1e-9)
    # bad folds get typed errors naming the parameter
    from psom import OptionError

    with pytest.raises(ShapeError, match="test"):
        model.fold_residuals([[1, 2]], [2])
    with pytest.raises(OptionError, match="distinct sample indices"):
        model.fold_residuals([1, 1], [2])
    with pytest.raises(OptionError, match="leaves"):
        model.fold_residuals(np.arange(40), [2])
