"""Topology diagnostics of a node lattice in its embedding space (Sect. 5.4).

* [`topographic_product`][psom.topographic_product] (Bauer & Pawelzik 1991): near 0 for a faithful
  map, negative when the lattice dimension is too small for the data (the lattice folds),
  positive when it is too large; defects such as swapped reference vectors move it away
  from 0.
* [`quantization_error`][psom.quantization_error]: mean distance of samples to their best-matching
  node.
* [`topographic_error`][psom.topographic_error]: fraction of samples whose best and second-best
  nodes are not lattice neighbours, with adjacency taken on the integer lattice (so Chebyshev or
  other non-uniform node spacings do not change who is a neighbour).
* [`fold_fraction`][psom.fold_fraction]: for a PSOM, the share of the parameter box where the
  manifold, projected onto m components, is folded against the majority orientation (the
  "twist" of Fig. 5.7), i.e. where the best match of Eq. 4.4 is not unique.

All functions take a [`psom.PSOM`][] or a reference-vector array of shape
(n_1, ..., n_m, d); distances use the integer lattice indices, never node positions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._typing import Components
from .errors import NonFiniteError, ShapeError
from ._utils import lattice_coordinates
from ._manifold import PSOM

__all__ = ["topographic_product", "quantization_error", "topographic_error", "fold_fraction"]


def _grid(weights: PSOM | ArrayLike, components: Components = None
          ) -> tuple[NDArray[np.float64], tuple[int, ...]]:
    """Flat (N, k) reference vectors and the lattice shape."""
    if isinstance(weights, PSOM):
        W = weights.weights
        cols = weights.component_indices(components)
    else:
        W = np.asarray(weights, dtype=float)
        if W.ndim < 2:
            raise ShapeError(f"weights must have shape (n_1, ..., n_m, d), got {W.shape}")
        cols = np.arange(W.shape[-1]) if components is None else np.atleast_1d(components)
    if not np.all(np.isfinite(W)):
        raise NonFiniteError("reference vectors hold NaN or infinity")
    shape = W.shape[:-1]
    return W.reshape(-1, W.shape[-1])[:, cols], shape


def _samples(X: ArrayLike, k: int) -> NDArray[np.float64]:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != k or X.shape[0] < 1:
        raise ShapeError(f"X must have shape (N, {k}) with N >= 1, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise NonFiniteError("X holds NaN or infinity")
    return X


def _pairwise(A: np.ndarray, B: np.ndarray) -> NDArray[np.float64]:
    d = np.sum(A * A, axis=1)[:, None] - 2.0 * (A @ B.T) + np.sum(B * B, axis=1)[None, :]
    return np.sqrt(np.maximum(d, 0.0))


def topographic_product(weights: PSOM | ArrayLike, components: Components = None) -> float:
    """Topographic product P of Bauer & Pawelzik (1991).

    For each node j, n_k^A(j) is its k-th nearest node on the lattice and n_k^V(j) its
    k-th nearest in the embedding space V; with

        Q1(j, k) = d_V(w_j, w_{n_k^A(j)}) / d_V(w_j, w_{n_k^V(j)}),
        Q2(j, k) = d_A(j, n_k^A(j)) / d_A(j, n_k^V(j)),

    P = 1 / (N (N - 1)) sum_j sum_k log prod_{l <= k} (Q1(j, l) Q2(j, l))^(1 / (2 k)).

    Parameters
    ----------
    weights : PSOM or array_like, shape (n_1, ..., n_m, d)
    components : sequence of int or str, optional
        Restrict V to these components (e.g. the input space).

    Returns
    -------
    float
        0 for a perfectly faithful lattice; < 0: lattice dimension too small; > 0: too large.

    Examples
    --------
    A straight, evenly spaced chain is perfectly faithful:

    >>> chain = np.stack([np.arange(5.0), np.zeros(5)], axis=1)
    >>> abs(topographic_product(chain)) < 1e-12
    True
    """
    W, shape = _grid(weights, components)
    N = W.shape[0]
    if N < 3:
        raise ShapeError(f"the topographic product needs at least 3 nodes, got {N}")
    lat = lattice_coordinates(shape).astype(float)
    dA = _pairwise(lat, lat)
    dV = _pairwise(W, W)
    rows = np.arange(N)[:, None]
    # Column 0 of each sorted row is the node itself; ties are broken by index (stable).
    byA = np.argsort(dA + np.diag(np.full(N, -1.0)), axis=1, kind="stable")[:, 1:]
    byV = np.argsort(dV + np.diag(np.full(N, -1.0)), axis=1, kind="stable")[:, 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        q1 = np.log(dV[rows, byA]) - np.log(dV[rows, byV])
        q2 = np.log(dA[rows, byA]) - np.log(dA[rows, byV])
    if not (np.all(np.isfinite(q1)) and np.all(np.isfinite(q2))):
        raise ShapeError("two reference vectors coincide; the topographic product is undefined")
    k = np.arange(1, N)
    log_p3 = np.cumsum(q1 + q2, axis=1) / (2.0 * k)
    return float(log_p3.sum() / (N * (N - 1)))


def quantization_error(weights: PSOM | ArrayLike, X: ArrayLike,
                       components: Components = None) -> float:
    """Mean Euclidean distance of the samples ``X`` (N, k) to their nearest reference vector.

    Examples
    --------
    >>> quantization_error(np.array([[0.0], [1.0]]), [[0.25], [1.0]])
    0.125
    """
    W, _ = _grid(weights, components)
    X = _samples(X, W.shape[1])
    return float(np.mean(np.min(_pairwise(X, W), axis=1)))


def topographic_error(weights: PSOM | ArrayLike, X: ArrayLike, components: Components = None,
                      *, connectivity: str = "face") -> float:
    """Fraction of samples whose two nearest reference vectors are not lattice neighbours.

    Parameters
    ----------
    weights : PSOM or array_like, shape (n_1, ..., n_m, d)
    X : array_like, shape (N, k)
        Samples in the (selected) embedding components.
    components : optional
        Restrict the embedding space to these components.
    connectivity : {"face", "full"}
        "face": neighbours differ by 1 in exactly one lattice index (2 m neighbours
        inside the grid); "full": in any subset of indices (up to 3^m - 1, diagonals
        included). Border nodes simply have fewer neighbours; nothing wraps around.

    Examples
    --------
    >>> grid = np.array([[[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
    >>> topographic_error(grid, [[0.1, 0.4]])
    0.0
    >>> topographic_error(grid, [[0.5, 0.5]], connectivity="face")  # tie: diagonal second
    0.0
    """
    if connectivity not in ("face", "full"):
        raise ValueError(f"connectivity must be 'face' or 'full', got {connectivity!r}")
    W, shape = _grid(weights, components)
    X = _samples(X, W.shape[1])
    if W.shape[0] < 2:
        raise ShapeError("the topographic error needs at least 2 nodes")
    dist = _pairwise(X, W)
    two = np.argsort(dist, axis=1, kind="stable")[:, :2]
    lat = lattice_coordinates(shape)
    step = np.abs(lat[two[:, 0]] - lat[two[:, 1]])
    if connectivity == "face":
        adjacent = step.sum(axis=1) == 1
    else:
        adjacent = step.max(axis=1) == 1
    return float(np.mean(~adjacent))


def fold_fraction(model: PSOM, components: Components, points_per_axis: int = 15) -> float:
    """Share of a test grid in the node box where det(d w_I / d s) has the minority sign.

    A lattice whose reference vectors are in topological order spans the projection
    onto the m components I with one orientation; a swapped pair of reference vectors
    twists the manifold (Fig. 5.7) and the Jacobian determinant changes sign there.

    Parameters
    ----------
    model : PSOM
    components : sequence of m int or str
        The projection I, e.g. the input components of a mapping.
    points_per_axis : int
        Test grid resolution per parameter axis (equidistant over the node box).

    Returns
    -------
    float
        0 for an unfolded projection; up to 0.5 for a complete twist.

    Examples
    --------
    >>> ok = PSOM([[[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 1.0]]])
    >>> fold_fraction(ok, [0, 1])
    0.0
    """
    if not isinstance(model, PSOM):
        raise TypeError(f"fold_fraction needs a PSOM, got {type(model).__name__}")
    cols = model.component_indices(components)
    if cols.size != model.m:
        raise ShapeError(f"fold_fraction projects onto m = {model.m} components, got {cols.size}")
    n = int(points_per_axis)
    if n < 2:
        raise ShapeError(f"points_per_axis must be >= 2, got {points_per_axis!r}")
    axes = [np.linspace(lo, hi, n) for lo, hi in model.node_box]
    s = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, model.m)
    det = np.linalg.det(model.jacobian(s, cols))
    pos, neg = np.sum(det > 0), np.sum(det < 0)
    return float(min(pos, neg) / det.size)
