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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validation as check
from .basis import LagrangeBasis
from .errors import NodeSetError, NonFiniteError, PSOMError, ShapeError
from .utils import tensor_basis
from .manifold import PSOM
from .nodes import chebyshev, equidistant, resolve_nodes

__all__ = ["fit", "second_difference_matrix"]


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


def fit(S: ArrayLike, X: ArrayLike, shape: int | Sequence[int],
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
