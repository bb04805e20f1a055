"""Fitting a PSOM to scattered samples with known parameter locations (beyond the book).

The book assigns each training vector to a node (Sect. 4.4); measured data rarely sit
exactly on a grid (Sect. 5.2). Given samples x_j at known parameter locations s_j,
[`fit`][psom.fit] solves the linear least-squares problem

    min_W  sum_j |sum_a H(a, s_j) w_a - x_j|^2 + smoothing * sum_v |D_v W|^2

for all reference vectors at once, where D_v takes second divided differences along
lattice axis v (scaled so that equidistant nodes give the stencil [1, -2, 1]), as in
the PSOM+ of Klanke & Ritter. The penalty vanishes on functions linear along each axis,
so with smoothing > 0 noisy or incomplete data still give a well-posed fit.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from . import _validation as check
from ._basis import LagrangeBasis
from .errors import NodeSetError, NonFiniteError, PSOMError, ShapeError
from ._utils import single_threaded_blas, tensor_basis
from ._manifold import PSOM
from .nodes import chebyshev, equidistant, resolve_nodes

__all__ = ["fit", "fit_auto", "lattice_fit", "second_difference_matrix"]


def _axis_second_differences(axis: np.ndarray) -> NDArray[np.float64]:
    """(n - 2, n) second divided differences times the squared mean spacing."""
    n = axis.size
    h = np.diff(axis)
    D = np.zeros((n - 2, n))
    rows = np.arange(n - 2)
    total = h[:-1] + h[1:]
    D[rows, rows] = 2.0 / (h[:-1] * total)
    D[rows, rows + 1] = -2.0 / (h[:-1] * h[1:])
    D[rows, rows + 2] = 2.0 / (h[1:] * total)
    return D * np.mean(h) ** 2


def second_difference_matrix(nodes: Iterable[ArrayLike]) -> NDArray[np.float64]:
    """Stacked second-difference operators of all axes, acting on C-order node values.

    Parameters
    ----------
    nodes : sequence of m 1-D arrays
        The lattice axes; axes with fewer than 3 nodes contribute no rows.

    Returns
    -------
    ndarray, shape (R, N)
        ``D @ W_flat`` lists the second differences of every lattice line.

    Examples
    --------
    >>> second_difference_matrix([np.array([0.0, 1.0, 2.0])])
    array([[ 1., -2.,  1.]])
    """
    axes = [np.asarray(a, dtype=float) for a in nodes]
    sizes = [a.size for a in axes]
    blocks = []
    for v, a in enumerate(axes):
        if a.size < 3:
            continue
        op: NDArray[np.floating] = np.ones((1, 1))
        for u, n in enumerate(sizes):
            op = np.kron(op, _axis_second_differences(a) if u == v else np.eye(n))
        blocks.append(op)
    if not blocks:
        return np.zeros((0, int(np.prod(sizes))))
    return np.concatenate(blocks, axis=0)


def _resolve(nodes: str | Sequence[ArrayLike] | None, S: NDArray[np.float64],
             shape: tuple[int, ...]) -> tuple[NDArray[np.float64], ...]:
    if nodes is None or isinstance(nodes, str):
        make = {None: equidistant, "equidistant": equidistant, "chebyshev": chebyshev}.get(nodes)
        if make is None:
            raise NodeSetError(f"nodes must be None, 'equidistant', 'chebyshev' or a sequence "
                               f"of axes, got {nodes!r}")
        lo, hi = S.min(axis=0), S.max(axis=0)
        flat = np.flatnonzero(hi <= lo)
        if flat.size:
            raise ShapeError(f"the samples do not vary along parameter axis {int(flat[0])}; "
                             "give the node axes explicitly")
        return tuple(make(n, a, b) for n, a, b in zip(shape, lo, hi))
    return resolve_nodes(nodes, shape)


def fit(S: ArrayLike, X: ArrayLike, shape: int | Sequence[int] | str = "auto",
        nodes: str | Sequence[ArrayLike] | None = None, *, smoothing: float = 0.0,
        names: Sequence[str] | None = None, method: str | None = None) -> PSOM:
    """A PSOM from samples at known parameter locations: a lattice fit, a kernel manifold,
    or whichever of them cross-validates best.

    ``method``: "lattice" (the least-squares lattice fit of `lattice_fit` on a lattice of
    ``shape``; the default when a shape is given), "kernel" (a
    [`KernelPSOM`][psom.KernelPSOM] through the samples) or "auto" (the default with
    ``shape="auto"``, and then the smoothed candidate's lattice is chosen too): the
    candidates are compared by 5-fold cross-validation on the samples and the best is
    refitted to all of them; see
    [`fit_auto`][psom._fitting.fit_auto]. The model's ``metadata["fit"]`` (and its summary)
    says which was chosen and why.
    """
    auto_shape = isinstance(shape, str) and shape == "auto"
    if method is None:
        method = "auto" if auto_shape else "lattice"
    method = check.choice(method, "method", ("lattice", "kernel", "auto"))
    if method == "lattice":
        if auto_shape:
            raise ShapeError("fit(method='lattice') needs the lattice shape, a sequence of m "
                             "int")
        return lattice_fit(S, X, shape, nodes,  # type: ignore[arg-type]
                           smoothing=smoothing, names=names)
    if method == "kernel":
        from ._kernel import KernelPSOM

        return KernelPSOM(S, X, names=names)
    return fit_auto(S, X, names=names)


def _is_lattice(S: np.ndarray) -> tuple[np.ndarray, ...] | None:
    """The axes of S when its rows are a complete lattice (each point once), else None."""
    axes = tuple(np.unique(S[:, v]) for v in range(S.shape[1]))
    if math.prod(a.size for a in axes) != S.shape[0] or any(a.size < 2 for a in axes):
        return None
    if np.unique(S, axis=0).shape[0] != S.shape[0]:
        return None
    return axes


def _lattice_psom(S: np.ndarray, X: np.ndarray, axes: tuple[np.ndarray, ...],
                  names: Sequence[str] | None) -> PSOM:
    """The interpolating PSOM through lattice samples (rows in any order)."""
    idx = [np.searchsorted(a, S[:, v]) for v, a in enumerate(axes)]
    W = np.empty(tuple(a.size for a in axes) + (X.shape[1],))
    W[tuple(idx)] = X
    return PSOM(W, list(axes), names=names)


#: Cross-validation folds of fit_auto.
_FOLDS = 5
#: The smoothed lattice fit's penalty weight (second differences) among fit_auto's candidates.
_AUTO_SMOOTHING = 1e-3


def _smoothed_shape(S: np.ndarray, N: int) -> tuple[int, ...]:
    """A lattice with about as many nodes as samples, at most the distinct values per axis."""
    m = S.shape[1]
    n = max(2, int(round(N ** (1.0 / m))))
    return tuple(min(n, int(np.unique(S[:, v]).size)) for v in range(m))


def fit_auto(S: ArrayLike, X: ArrayLike, *, names: Sequence[str] | None = None) -> PSOM:
    """The most accurate of the lattice PSOM (when S is a lattice), the smoothed lattice
    fit and the kernel manifold, by 5-fold cross-validation on the samples.

    Every candidate is scored on the same five folds: its prediction of each fold from
    the other four fifths (the RMS error of each component that is not a parameter,
    relative to its spread, averaged); the lowest mean score wins. No candidate is refitted
    per fold: the kernel manifold is fitted once to all samples (its hyperparameters by
    its own likelihood) and each fold's prediction is the block form of Rippa's
    leave-one-out formula with those hyperparameters held (so its score is slightly
    optimistic: the hyperparameters saw the fold); the lattice PSOM's left-out nodes get
    the values of least second differences given the others (the lattice fit's limit of
    a vanishing penalty, which is how a lattice with holes is fitted); the smoothed fit
    solves its normal equations per fold. ``metadata["fit"]`` records the method, every
    candidate's score and the reason (the summary shows it).

    Examples
    --------
    >>> s = np.linspace(0.0, 1.0, 12)[:, None]
    >>> model = fit_auto(s, np.hstack([s, np.sin(3 * s)]))
    >>> model.metadata["fit"]["method"] in ("lattice", "smoothed", "kernel")
    True
    """
    from ._kernel import KernelPSOM

    S = np.array(check.real_array(S, "S"), dtype=float)
    X = np.array(check.real_array(X, "X"), dtype=float)
    if S.ndim == 1:
        S = S[:, None]
    if S.ndim != 2 or X.ndim != 2 or X.shape[0] != S.shape[0]:
        raise ShapeError(f"S (N, m) and X (N, d) must have one row per sample, got {S.shape} "
                         f"and {X.shape}")
    if not (np.all(np.isfinite(S)) and np.all(np.isfinite(X))):
        raise NonFiniteError("S and X must be finite; drop or impute samples with NaN or infinity")
    N, m = S.shape
    if N < 2 * _FOLDS:
        raise ShapeError(f"fit_auto needs at least {2 * _FOLDS} samples to cross-validate, "
                         f"got {N}")
    params = [k for k in range(X.shape[1])
              if any(np.array_equal(X[:, k], S[:, v]) for v in range(m))]
    scored = [k for k in range(X.shape[1]) if k not in params] or list(range(X.shape[1]))
    spread = X[:, scored].std(axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    axes = _is_lattice(S)
    smooth_shape = _smoothed_shape(S, N)
    order = np.random.default_rng(0).permutation(N)
    folds = [order[i::_FOLDS] for i in range(_FOLDS)]
    # every candidate is scored on the same folds; each fold's prediction comes from a
    # solve that leaves the fold out, in closed form where one exists (no refit)
    residuals: dict[str, Any] = {}
    kernel: KernelPSOM | None = None
    try:
        kernel = KernelPSOM(S, X, names=names)
        residuals["kernel"] = lambda test: kernel.fold_residuals(test, scored)
    except PSOMError:
        pass
    Phi_s = tensor_basis([LagrangeBasis(a) for a in _resolve(
        "chebyshev" if axes is None else None, S, smooth_shape)], S)
    D_s = second_difference_matrix(_resolve("chebyshev" if axes is None else None, S,
                                            smooth_shape))
    residuals["smoothed"] = lambda test: _penalised_fold(Phi_s, D_s, _AUTO_SMOOTHING, X[:, scored],
                                                         test)
    if axes is not None:
        # the lattice PSOM's fold: its nodes are the samples, so leaving a fold out leaves
        # holes; they are filled by the values of least second differences given the rest
        # (the lattice fit's limit of a vanishing penalty), which is its prediction there
        rank = np.ravel_multi_index(tuple(np.searchsorted(a, S[:, v])
                                          for v, a in enumerate(axes)),
                                    tuple(a.size for a in axes))
        D_l = second_difference_matrix(axes)[:, rank]  # columns in sample order
        residuals["lattice"] = lambda test: _hole_fill_fold(D_l, X[:, scored], test)
    scores: dict[str, float] = {}
    # a few solves of at most N rows each: BLAS threads contend more than they help
    with single_threaded_blas():
        for name, fold_residual in residuals.items():
            try:
                errs = [np.mean(fold_residual(test) ** 2, axis=0) / spread ** 2
                        for test in folds]
                value = float(np.mean(np.sqrt(np.mean(errs, axis=0))))
            except (PSOMError, np.linalg.LinAlgError):  # cannot be fitted to these folds
                value = math.inf
            scores[name] = value if math.isfinite(value) else math.inf
    scores.setdefault("kernel", math.inf)
    best = min(scores, key=lambda k: scores[k])
    if not math.isfinite(scores[best]):
        raise PSOMError("no candidate of fit_auto can be fitted to these samples")
    if best == "lattice":
        assert axes is not None
        chosen: PSOM = _lattice_psom(S, X, axes, names)
    elif best == "smoothed":
        chosen = lattice_fit(S, X, smooth_shape, "chebyshev" if axes is None else None,
                             smoothing=_AUTO_SMOOTHING, names=names)
    else:
        assert kernel is not None
        chosen = kernel
    ranked = sorted(scores, key=lambda k: scores[k])
    runner = next((k for k in ranked if k != best), None)
    why = f"lowest {_FOLDS}-fold cross-validated error ({scores[best]:.3g} of the spread"
    why += f"; next {runner} {scores[runner]:.3g})" if runner is not None else ")"
    chosen.metadata["fit"] = {"method": best, "scores": {k: (v if math.isfinite(v) else None)
                                                         for k, v in scores.items()},
                              "reason": why}
    return chosen


def _penalised_fold(Phi: np.ndarray, D: np.ndarray, smoothing: float, Y: np.ndarray,
                    test: np.ndarray) -> np.ndarray:
    """Residuals at the samples ``test`` of the penalised lattice fit to the other samples
    (the normal equations (Phi^T Phi + smoothing D^T D) W = Phi^T Y, positive definite for
    smoothing > 0 where the samples fix the penalty's null space)."""
    train = np.ones(Phi.shape[0], dtype=bool)
    train[test] = False
    A = Phi[train].T @ Phi[train] + smoothing * (D.T @ D)
    W = scipy.linalg.solve(A, Phi[train].T @ Y[train], assume_a="pos", check_finite=False)
    return Phi[test] @ W - Y[test]


def _hole_fill_fold(D: np.ndarray, Y: np.ndarray, test: np.ndarray) -> np.ndarray:
    """Residuals at the lattice nodes ``test`` (sample order) when their values are those of
    least second differences given all other nodes: min |D_h w_h + D_k y_k|."""
    known = np.ones(D.shape[1], dtype=bool)
    known[test] = False
    W, _, rank, _ = np.linalg.lstsq(D[:, test], -D[:, known] @ Y[known], rcond=None)
    if rank < test.size:
        raise PSOMError("the second differences do not determine the left-out nodes")
    return W - Y[test]


def lattice_fit(S: ArrayLike, X: ArrayLike, shape: int | Sequence[int],
                nodes: str | Sequence[ArrayLike] | None = None, *, smoothing: float = 0.0,
                names: Sequence[str] | None = None) -> PSOM:
    """Least-squares PSOM from scattered samples at known parameter locations.

    Parameters
    ----------
    S : array_like, shape (N, m)
        Parameter location of each sample (e.g. commanded joint angles).
    X : array_like, shape (N, d)
        The samples in the embedding space.
    shape : sequence of m int
        Lattice shape (n_1, ..., n_m).
    nodes : None, "equidistant", "chebyshev" or sequence of m arrays
        Node axes. None and the strings place the nodes over the bounding box of ``S``.
    smoothing : float
        Weight of the second-difference penalty (>= 0). With 0 the fit needs at least as
        many samples as nodes, in general position.
    names : sequence of d str, optional

    Returns
    -------
    PSOM
        With reference vectors that minimise the penalised squared error.

    Raises
    ------
    ShapeError
        Inconsistent shapes, or fewer samples than nodes without smoothing.
    PSOMError
        The samples do not determine the reference vectors (rank deficient).

    Examples
    --------
    Five noisy samples of a parabola, fitted by a three-node PSOM:

    >>> s = np.array([[-1.0], [-0.5], [0.0], [0.5], [1.0]])
    >>> model = fit(s, np.hstack([s, s ** 2]), (3,))
    >>> np.round(model.weights[:, 1], 6)
    array([1., 0., 1.])
    """
    S = check.real_array(S, "S")
    X = check.real_array(X, "X")
    shape = check.lattice_shape(shape)
    m = len(shape)
    if S.ndim == 1 and m == 1:
        S = S[:, None]
    if S.ndim != 2 or S.shape[1] != m:
        raise ShapeError(f"S must have shape (N, {m}) for a lattice of shape {shape}, "
                         f"got {S.shape}")
    if X.ndim != 2 or X.shape[0] != S.shape[0]:
        raise ShapeError(f"X must have shape ({S.shape[0]}, d), one row per row of S; "
                         f"got {X.shape}")
    if S.shape[0] == 0 or X.shape[1] == 0:
        raise ShapeError(f"fit needs at least one sample of at least one component; got S of "
                         f"shape {S.shape} and X of shape {X.shape}")
    if not (np.all(np.isfinite(S)) and np.all(np.isfinite(X))):
        raise NonFiniteError("S and X must be finite; drop or impute samples with NaN or infinity")
    smoothing = check.real_number(smoothing, "smoothing", minimum=0)
    n_nodes = math.prod(shape)
    # rows of the design matrix: one per sample, about m per node for the penalty; the
    # matrix, its stacked copy and the least-squares solver's copy are alive at once
    rows = S.shape[0] + (m * n_nodes if smoothing > 0 else 0)
    check.check_memory(3 * 8.0 * rows * n_nodes,
                       f"fit of {S.shape[0]} samples on a lattice of {n_nodes} nodes")
    if smoothing == 0 and S.shape[0] < n_nodes:
        raise ShapeError(f"{S.shape[0]} samples cannot determine {n_nodes} reference vectors "
                         f"(lattice {shape}); give at least {n_nodes} samples or smoothing > 0")
    axes = _resolve(nodes, S, shape)
    Phi = tensor_basis([LagrangeBasis(a) for a in axes], S)
    A, rhs = Phi, X
    if smoothing > 0:
        D = second_difference_matrix(axes)
        A = np.concatenate([Phi, np.sqrt(smoothing) * D], axis=0)
        rhs = np.concatenate([X, np.zeros((D.shape[0], X.shape[1]))], axis=0)
    W, _, rank, _ = np.linalg.lstsq(A, rhs, rcond=None)
    if rank < n_nodes:
        raise PSOMError(f"the samples determine only {rank} of {n_nodes} reference vectors "
                        "(too few distinct parameter locations along some axis); add samples "
                        "or increase smoothing")
    return PSOM(W.reshape(shape + (X.shape[1],)), axes, names=names)
