"""One-dimensional Lagrange basis in barycentric form.

For nodes x_0 < ... < x_{n-1} the Lagrange polynomials are evaluated with the
second (true) barycentric formula

    l_j(x) = (w_j / (x - x_j)) / sum_i w_i / (x - x_i),

which is exact at the nodes (where it returns the Kronecker vector) and stable
arbitrarily close to them. Derivatives use the barycentric differentiation
matrix D, which maps the node values of any polynomial of degree < n to the node
values of its derivative; hence l'(x) = D^T l(x) and l''(x) = (D^2)^T l(x),
exact and free of the cancellation of the product-rule formulas (Eq. 4.19-4.23).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .nodes import as_axis

__all__ = ["LagrangeBasis", "SlidingLagrangeBasis", "barycentric", "lagrange_basis",
           "lagrange_products"]


class LagrangeBasis:
    """The n Lagrange polynomials of one node axis, with derivatives.

    Parameters
    ----------
    nodes : array_like, shape (n,)
        Strictly increasing, finite node positions.

    Examples
    --------
    >>> b = LagrangeBasis([-1.0, 0.0, 1.0])
    >>> b(np.array([0.5]))[0, 0]
    array([-0.125,  0.75 ,  0.375])
    """

    def __init__(self, nodes: ArrayLike) -> None:
        self.nodes = as_axis(nodes, name="nodes")
        x = self.nodes
        n = x.size
        diff = x[:, None] - x[None, :]
        np.fill_diagonal(diff, 1.0)
        # Scale each factor by 4/(b-a) so the product neither overflows nor underflows.
        scale = 4.0 / (x[-1] - x[0])
        w = 1.0 / np.prod(diff * scale, axis=1)
        self.bary_weights = w / np.max(np.abs(w))
        off = (w[None, :] / w[:, None]) / diff
        np.fill_diagonal(off, 0.0)
        D = off - np.diag(off.sum(axis=1))
        # With l as a row vector, l'(x)^T = l(x)^T D and l''(x)^T = l(x)^T D^2.
        self._derivative_maps = (D, D @ D)
        for M in self._derivative_maps:
            M.setflags(write=False)
        self.n = n

    @property
    def derivative_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """The differentiation matrices (D, D^2), read-only, row-vector convention:
        l'(x)^T = l(x)^T D for any x; D maps node values of a polynomial of degree < n
        to the node values of its derivative."""
        return self._derivative_maps

    def __call__(self, x: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """Evaluate the basis and its derivatives up to ``order`` (0, 1 or 2).

        Parameters
        ----------
        x : ndarray, shape (B,)
            Evaluation points.
        order : int
            Highest derivative order returned.

        Returns
        -------
        ndarray, shape (order + 1, B, n)
            ``out[r, b, j]`` is the r-th derivative of l_j at ``x[b]``.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        return barycentric(x, self.nodes, self.bary_weights, self._derivative_maps, order)


def barycentric(x: NDArray[np.float64], nodes: NDArray[np.float64],
                weights: NDArray[np.float64], maps: Sequence[NDArray[np.float64]],
                order: int) -> NDArray[np.float64]:
    """The barycentric kernel shared by every basis class: broadcasting over leading axes.

    Parameters
    ----------
    x : ndarray, shape (...)
        Evaluation points.
    nodes, weights : ndarray, shape (..., n)
        Node positions and barycentric weights, broadcastable against ``x[..., None]``
        (one node set for all points, one per axis, or one per query).
    maps : pair of ndarray, shape (..., n, n)
        Differentiation matrices D and D^2 (row-vector convention l'^T = l^T D).
    order : int
        0, 1 or 2.

    Returns
    -------
    ndarray, shape (order + 1, ..., n)
    """
    if order not in (0, 1, 2):
        raise ValueError(f"order must be 0, 1 or 2, got {order!r}")
    d = x[..., None] - nodes
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = weights / d
        total = t.sum(axis=-1, keepdims=True)
        values = t / total
    # At (or within underflow of) a node the denominator overflows (inf/inf, or 0/0 on the
    # node itself): use the Kronecker vector there. It never vanishes for finite x, since
    # it is 1 / prod_i (x - x_i) up to a constant, unless that underflows far outside.
    hit = ~np.isfinite(total[..., 0]) | (total[..., 0] == 0.0)
    if np.any(hit):
        near = d[hit]
        rows = np.zeros_like(near)
        rows[np.arange(near.shape[0]), np.argmin(np.abs(near), axis=-1)] = 1.0
        values[hit] = rows
    out = np.empty((order + 1,) + values.shape)
    out[0] = values
    for r in range(1, order + 1):
        M = maps[r - 1]
        if M.ndim == 2:  # one node set
            np.matmul(values, M, out=out[r])
        elif values.ndim == 3 and M.shape[0] == values.shape[1]:  # one set per axis (B, p, n)
            out[r] = np.matmul(values.transpose(1, 0, 2), M).transpose(1, 0, 2)
        else:  # one node set per query
            np.einsum("...i,...ij->...j", values, M, out=out[r])
    # Outside the node box the sum of the second form cancels (its terms share one sign
    # pattern that sums to ~ 1 / x^n): use the product form there.
    outside = (x < nodes[..., 0]) | (x > nodes[..., -1])
    if np.any(outside):
        far_nodes = np.broadcast_to(nodes, x.shape + (nodes.shape[-1],))[outside]
        out[(slice(None),) + np.nonzero(outside)] = lagrange_products(x[outside], far_nodes,
                                                                      order)
    return out


def lagrange_products(x: np.ndarray, nodes: np.ndarray, order: int) -> np.ndarray:
    """Lagrange polynomials from their product form, for points outside the node box.

    l_j(x) = prod_{i != j} (x - x_i) / (x_j - x_i), l_j' = l_j sum_{i != j} 1 / (x - x_i)
    and l_j'' = l_j ((sum_{i != j} 1 / (x - x_i))^2 - sum_{i != j} 1 / (x - x_i)^2): products
    and same-signed sums only, accurate to a few ulps far outside the box (where the
    barycentric formula loses digits as the distance grows). Not for points on a node.

    Parameters
    ----------
    x : ndarray, shape (K,)
    nodes : ndarray, shape (K, n)
    order : int

    Returns
    -------
    ndarray, shape (order + 1, K, n)
    """
    n = nodes.shape[-1]
    off = ~np.eye(n, dtype=bool)
    gap = x[:, None] - nodes  # (K, n)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        ratio = gap[:, None, :] / (nodes[:, :, None] - nodes[:, None, :])  # (K, j, i)
        values = np.prod(np.where(off, ratio, 1.0), axis=-1)
        out = np.empty((order + 1,) + values.shape)
        out[0] = values
        if order >= 1:
            inverse = np.where(off, 1.0 / gap[:, None, :], 0.0)  # (K, j, i)
            first = inverse.sum(axis=-1)
            out[1] = values * first
            if order == 2:
                out[2] = values * (first * first - (inverse * inverse).sum(axis=-1))
    return out


def lagrange_basis(nodes: ArrayLike, x: ArrayLike, order: int = 0) -> NDArray[np.float64]:
    """Values (and derivatives) of all Lagrange polynomials of ``nodes`` at ``x``.

    Parameters
    ----------
    nodes : array_like, shape (n,)
        Strictly increasing node positions.
    x : array_like, shape (...)
        Evaluation points (any shape).
    order : int, optional
        0 returns values only; 1 and 2 add first and second derivatives.

    Returns
    -------
    ndarray, shape (order + 1, ..., n)

    Examples
    --------
    >>> lagrange_basis([0.0, 1.0], [0.25])[0]
    array([[0.75, 0.25]])
    """
    xa = np.asarray(x, dtype=float)
    basis = LagrangeBasis(nodes)
    return basis(xa.reshape(-1), order).reshape((order + 1,) + xa.shape + (basis.n,))


class SlidingLagrangeBasis:
    """Lagrange bases of every window of ``width`` consecutive nodes of one axis.

    Each query picks its own window (its start index), as the Local-PSOM does
    (Sect. 6.3); the barycentric weights and differentiation matrices of all
    windows are those of [`LagrangeBasis`][psom.LagrangeBasis], tabulated once, so a batch of
    queries with different windows is evaluated without a loop over queries.

    Parameters
    ----------
    nodes : array_like, shape (n,)
        Strictly increasing node positions of the whole axis.
    width : int
        Nodes per window, 2 <= width <= n.

    Examples
    --------
    >>> b = SlidingLagrangeBasis([0.0, 1.0, 2.0, 3.0], 2)
    >>> b(np.array([0.5, 2.5]), np.array([0, 2]))[0]
    array([[0.5, 0.5],
           [0.5, 0.5]])
    """

    def __init__(self, nodes: ArrayLike, width: int) -> None:
        self.nodes = as_axis(nodes, name="nodes")
        if isinstance(width, bool) or int(width) != width or not 2 <= width <= self.nodes.size:
            raise ValueError(f"window width must be an integer in [2, {self.nodes.size}], "
                             f"got {width!r}")
        self.n = int(width)
        self.count = self.nodes.size - self.n + 1
        windows = [LagrangeBasis(self.nodes[o:o + self.n]) for o in range(self.count)]
        self.window_nodes = np.stack([b.nodes for b in windows])
        self.bary_weights = np.stack([b.bary_weights for b in windows])
        self._derivative_maps = tuple(np.stack([b.derivative_maps[r] for b in windows])
                                      for r in range(2))

    @property
    def derivative_maps(self) -> tuple[np.ndarray, ...]:
        """Per window the differentiation matrices (D, D^2) of its basis, each of shape
        (count, n, n) (`LagrangeBasis.derivative_maps` of each window, stacked)."""
        return self._derivative_maps

    def __call__(self, x: ArrayLike, start: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """Evaluate each query's window basis and its derivatives up to ``order``.

        Parameters
        ----------
        x : ndarray, shape (B,)
            Evaluation points.
        start : ndarray of int, shape (B,)
            Index of the first node of each query's window, in [0, n - width].
        order : int
            Highest derivative order returned (0, 1 or 2).

        Returns
        -------
        ndarray, shape (order + 1, B, width)
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        start = np.asarray(start, dtype=np.intp).reshape(-1)
        maps = tuple(M[start] for M in self._derivative_maps[:order])
        return barycentric(x, self.window_nodes[start], self.bary_weights[start], maps, order)
