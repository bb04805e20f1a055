"""What a user would reach for instead of a PSOM, trained on exactly the same samples.

The reproduction tables put these one-way regressors beside the PSOM:

- ``RBF``: `scipy.interpolate.RBFInterpolator`, thin-plate spline kernel with a
  linear polynomial tail (exact interpolation of the samples);
- ``RGI``: `scipy.interpolate.RegularGridInterpolator` on the sample lattice,
  cubic where every axis has at least 4 samples, linear otherwise (only when the
  inputs lie on a grid, i.e. forward mappings from a parameter lattice);
- ``GP``: scikit-learn `GaussianProcessRegressor`
  with a constant times anisotropic RBF kernel (one fitted length scale per input)
  plus a white-noise term (on 9-27 noise-free samples the maximum-likelihood length
  scales may collapse to their lower bound, and the GP then predicts little more
  than the mean: that is what the fitted GP does, and the tables show it);
- ``MLP``: scikit-learn `MLPRegressor`, one tanh hidden
  layer trained with L-BFGS.

Inputs and outputs are standardised with the training statistics before fitting
(all four are sensitive to badly scaled axes, the PSOM is not thanks to Eq. 8.3).
For inverse mappings (e.g. Cartesian position to joint angles) the regressors are
trained on the inverted pairs, since they cannot invert a forward model.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ShapeError
from ._utils import single_threaded_blas

__all__ = ["BASELINES", "baseline_predictions", "nrms", "spread"]

#: Names of the baselines, in table order.
BASELINES = ("RBF", "RGI", "GP", "MLP")


def _require_sklearn() -> None:
    try:
        import sklearn  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("the GP and MLP baselines need scikit-learn: "
                          "pip install 'psom[sklearn]'") from exc


def nrms(predicted: ArrayLike, target: ArrayLike) -> float:
    """Normalised root mean square error: RMS of the error over the RMS spread of the target.

    For vector outputs the error and the spread are Euclidean norms, i.e.
    ``sqrt(mean |p - t|^2) / spread(t)`` with `spread`; NaN when the
    target does not vary. With errors ``delta`` (attained minus goal) at hand,
    ``nrms(goal + delta, goal)`` is the book's NRMS of that quantity.

    Parameters
    ----------
    predicted, target : array_like, shape (B,) or (B, ...)
        Predictions and targets over the same B samples; trailing axes are one vector.

    Examples
    --------
    >>> nrms([[0.0], [2.0]], [[0.0], [2.0]])
    0.0
    >>> round(nrms([[1.0], [9.0]], [[0.0], [10.0]]), 3)
    0.2
    """
    p = np.asarray(predicted, dtype=float)
    t = np.asarray(target, dtype=float)
    if p.shape != t.shape:
        raise ShapeError(f"predicted {p.shape} and target {t.shape} must have the same shape")
    err = np.sqrt(np.mean(np.sum((p - t).reshape(len(t), -1) ** 2, axis=1)))
    scale = spread(t)
    return float(err / scale) if scale > 0 else float("nan")


def spread(values: ArrayLike) -> float:
    """RMS distance of vectors from their mean, ``sqrt(mean |v - mean v|^2)``.

    Parameters
    ----------
    values : array_like, shape (B,) or (B, ...)
        B samples; trailing axes are one vector.

    Examples
    --------
    >>> spread([[0.0, 0.0], [2.0, 0.0]])
    1.0
    """
    v = np.asarray(values, dtype=float)
    v = v.reshape(len(v), -1)
    return float(np.sqrt(np.mean(np.sum((v - v.mean(axis=0)) ** 2, axis=1))))


@contextmanager
def _quiet_sklearn() -> Iterator[None]:
    # A noise level at its lower bound (exact data) or an L-BFGS iteration cap is the
    # expected outcome on these tiny noise-free sets, not something a table reader can act on.
    # The fits' matrices are small (at most ~1000 samples), where threaded BLAS loses more
    # to start-up and oversubscription than it gains: an MLP on 125 samples took 15.6 s
    # with 2 BLAS threads on a busy 2-core machine, 0.7 s with one.
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings(), single_threaded_blas():
        warnings.simplefilter("ignore", ConvergenceWarning)
        yield


def _standardise(train: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    mean = train.mean(axis=0)
    scale = train.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return mean, scale


def _rbf(Xs: NDArray[np.float64], Ys: NDArray[np.float64],
         Ts: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.interpolate import RBFInterpolator

    return RBFInterpolator(Xs, Ys, kernel="thin_plate_spline")(Ts)


def _rgi(grid: Sequence[Sequence[float] | NDArray[np.float64]], Ys: NDArray[np.float64],
         Ts: NDArray[np.float64], mean: NDArray[np.float64],
         scale: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.interpolate import RegularGridInterpolator

    axes = [(np.asarray(a, dtype=float) - mu) / sd for a, mu, sd in zip(grid, mean, scale)]
    shape = tuple(len(a) for a in axes)
    method = "cubic" if min(shape) >= 4 else "linear"
    values = Ys.reshape(shape + (Ys.shape[1],))
    return RegularGridInterpolator(axes, values, method=method, bounds_error=False,
                                   fill_value=None)(Ts)


def _gp(Xs: NDArray[np.float64], Ys: NDArray[np.float64], Ts: NDArray[np.float64], seed: int,
        restarts: int) -> NDArray[np.float64]:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    from scipy.spatial import cKDTree

    # Start the length scales at the typical sample spacing: started at 1 (the data's own
    # spread) the marginal-likelihood search on noise-free samples falls into the degenerate
    # optimum at the lower bound, where the GP predicts the mean between the samples.
    spacing = float(np.median(cKDTree(Xs).query(Xs, k=2)[0][:, 1]))
    start = np.full(Xs.shape[1], np.clip(spacing, 2e-2, 1e2))
    kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(start, (1e-2, 1e3))
              + WhiteKernel(1e-6, (1e-10, 1e0)))
    gp = GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=restarts,
                                  random_state=seed)
    with _quiet_sklearn():
        gp.fit(Xs, Ys)
    return gp.predict(Ts).reshape(len(Ts), -1)


def _mlp(Xs: NDArray[np.float64], Ys: NDArray[np.float64], Ts: NDArray[np.float64], seed: int,
         hidden: Sequence[int]) -> NDArray[np.float64]:
    from sklearn.neural_network import MLPRegressor

    mlp = MLPRegressor(hidden_layer_sizes=tuple(hidden), activation="tanh", solver="lbfgs",
                       max_iter=1000, tol=1e-8, alpha=1e-5, random_state=seed)
    with _quiet_sklearn():
        mlp.fit(Xs, Ys.ravel() if Ys.shape[1] == 1 else Ys)
    return mlp.predict(Ts).reshape(len(Ts), -1)


def baseline_predictions(train_in: ArrayLike, train_out: ArrayLike, test_in: ArrayLike, *,
                         grid: Sequence[Sequence[float] | NDArray[np.float64]] | None = None,
                         seed: int = 0, methods: Sequence[str] = BASELINES,
                         mlp_hidden: Sequence[int] = (50,),
                         gp_restarts: int = 1) -> dict[str, NDArray[np.float64]]:
    """Fit each baseline on ``(train_in, train_out)`` and predict at ``test_in``.

    Parameters
    ----------
    train_in : array_like, shape (N, k)
        Training inputs.
    train_out : array_like, shape (N, l)
        Training targets.
    test_in : array_like, shape (T, k)
        Query inputs.
    grid : sequence of k 1-D arrays, optional
        When the training inputs are the lattice ``grid[0] x ... x grid[k-1]`` in C
        order (as ``PSOM.from_function`` samples), ``RGI`` is fitted on it; without
        a grid ``RGI`` is left out (scattered inputs, e.g. inverse mappings).
    seed : int
        Random state of the GP optimiser restarts and the MLP initialisation.
    methods : sequence of str
        A subset of `BASELINES`.
    mlp_hidden : sequence of int
        Hidden layer sizes of the MLP.
    gp_restarts : int
        GP optimiser runs from random length scales beyond the one from unit length
        scales; each is a full fit (O(N^3) per step: tens of seconds at N = 729).

    Returns
    -------
    dict
        ``{name: predictions of shape (T, l)}`` in the order of ``methods``; a method
        that cannot be fitted to these samples (``RGI`` without a grid, ``RBF`` with
        fewer than k + 2 samples) is absent.

    Examples
    --------
    >>> x = np.linspace(0, 1, 5)[:, None]
    >>> out = baseline_predictions(x, x ** 2, [[0.5]], grid=[x[:, 0]], methods=["RBF", "RGI"])
    >>> {k: round(float(v[0, 0]), 3) for k, v in out.items()}
    {'RBF': 0.25, 'RGI': 0.25}
    """
    X = np.asarray(train_in, dtype=float)
    Y = np.asarray(train_out, dtype=float)
    T = np.asarray(test_in, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if X.ndim != 2 or T.ndim != 2 or X.shape[1] != T.shape[1] or len(X) != len(Y):
        raise ShapeError(f"expected train_in (N, k), train_out (N, l), test_in (T, k); got "
                         f"{X.shape}, {Y.shape}, {T.shape}")
    unknown = [m for m in methods if m not in BASELINES]
    if unknown:
        raise ValueError(f"unknown baseline(s) {unknown}; known: {list(BASELINES)}")
    if any(m in ("GP", "MLP") for m in methods):
        _require_sklearn()
    xm, xs = _standardise(X)
    ym, ys = _standardise(Y)
    Xs, Ts, Ys = (X - xm) / xs, (T - xm) / xs, (Y - ym) / ys
    out: dict[str, np.ndarray] = {}
    for name in methods:
        if name == "RBF":
            if len(X) < X.shape[1] + 2:
                continue
            pred = _rbf(Xs, Ys, Ts)
        elif name == "RGI":
            if grid is None:
                continue
            if int(np.prod([len(a) for a in grid])) != len(X) or len(grid) != X.shape[1]:
                raise ShapeError(f"grid of {[len(a) for a in grid]} nodes does not match "
                                 f"{len(X)} samples with {X.shape[1]} inputs")
            pred = _rgi(grid, Ys, Ts, xm, xs)
        elif name == "GP":
            pred = _gp(Xs, Ys, Ts, seed, int(gp_restarts))
        else:
            pred = _mlp(Xs, Ys, Ts, seed, mlp_hidden)
        out[name] = pred * ys + ym
    return out
