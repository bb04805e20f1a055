"""Batched evaluation of w(s), its Jacobian and Hessian for chosen components.

w(s) = sum_a H(a, s) w_a with the tensor-product basis H(a, s) = prod_v l_{a_v}(s_v).
Forming H (B x N) and its m derivatives explicitly costs (m + 1) B N memory
traffic. Instead the axes are split into two groups G1 (first p axes) and G2 (the
rest). With U_g[a, b, c] the tensor bases of group g and their derivatives (node a,
query b, derivative multi-index c; stored batch-last, read through transposed views),

    R[b, c2, k, a1] = sum_{a2} U2[a2, b, c2] W[a1, a2, k]     (one GEMM over all b)
    out[b, c2, k, c1] = sum_{a1} R[b, c2, k, a1] U1[a1, b, c1] (a small matmul per b)

and out holds every mixed derivative d^{c1+c2} w_k / ds^{c1} ds^{c2} needed by a
Gauss-Newton (order 1) or full-Hessian (order 2) Levenberg-Marquardt step.
"""

from __future__ import annotations

from itertools import combinations_with_replacement

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._basis import LagrangeBasis, barycentric

__all__ = ["ManifoldEvaluator", "multi_indices"]


def multi_indices(p: int, order: int) -> list[tuple[int, ...]]:
    """Derivative multi-indices (tuples of axis positions) up to ``order``, value first."""
    out: list[tuple[int, ...]] = [()]
    for r in range(1, order + 1):
        out.extend(combinations_with_replacement(range(p), r))
    return out


class _AxisGroup:
    """Tensor basis of a group of axes with the derivative stacks it needs."""

    def __init__(self, bases: list[LagrangeBasis], axes: list[int]) -> None:
        self.bases = bases
        self.axes = axes
        self.size = int(np.prod([b.n for b in bases])) if bases else 1
        # Axes with equally many nodes are evaluated in one barycentric call.
        self._stacked = None
        if bases and len({b.n for b in bases}) == 1:
            self._stacked = (np.stack([b.nodes for b in bases]),
                             np.stack([b.bary_weights for b in bases]),
                             tuple(np.stack([b.derivative_maps[r] for b in bases])
                                   for r in (0, 1)))
        # counts[order][c, i]: derivative order of axis i in combination c
        self._counts = [np.array([[combo.count(i) for i in range(len(axes))]
                                  for combo in multi_indices(len(axes), order)], dtype=np.intp)
                        for order in (0, 1, 2)]

    def _per_axis(self, s: np.ndarray, order: int) -> list[NDArray[np.float64]]:
        """Basis values and derivatives of each axis of the group, each (order + 1, B, n_i)."""
        if self._stacked is None:
            return [b(s[:, v], order) for b, v in zip(self.bases, self.axes)]
        nodes, weights, maps = self._stacked
        values = barycentric(s[:, self.axes], nodes, weights, maps, order)
        return [values[:, :, i, :] for i in range(len(self.axes))]

    def stack(self, s: np.ndarray, order: int) -> NDArray[np.float64]:
        """Tensor bases and their derivatives, batch last: shape (size, B, C).

        ``U[a, b, c]`` is the derivative ``multi_indices[c]`` of H(a, s_b) over this
        group's axes. Batch-last keeps the inner loops of the outer products long; the
        GEMM and the per-query product read the result through transposed views.
        """
        B = s.shape[0]
        if not self.axes:
            return np.ones((1, B, 1))
        counts = self._counts[order]
        p, C = counts.shape[1], counts.shape[0]
        prod: NDArray[np.float64] | None = None
        for i, values in enumerate(self._per_axis(s, order)):
            # (n_i, B, C), broadcast to position i of the node block
            factor = np.ascontiguousarray(values[counts[:, i]].transpose(2, 1, 0))
            n = factor.shape[0]
            factor = factor.reshape((1,) * i + (n,) + (1,) * (p - 1 - i) + (B * C,))
            prod = factor if prod is None else prod * factor
        assert prod is not None  # the group has at least one axis here
        return prod.reshape(self.size, B, C)


class ManifoldEvaluator:
    """Evaluate selected components of a PSOM manifold and their derivatives.

    Parameters
    ----------
    bases : list of LagrangeBasis
        One basis per parameter axis (m of them).
    weights : ndarray, shape (n_1, ..., n_m, d)
        Reference vectors.
    columns : array_like of int
        The components k to evaluate (the others are never touched).
    """

    def __init__(self, bases: list[LagrangeBasis], weights: NDArray[np.float64],
                 columns: ArrayLike) -> None:
        self.m = len(bases)
        self.columns = np.asarray(columns, dtype=np.intp)
        self.k = self.columns.size
        p = (self.m + 1) // 2
        self.g1 = _AxisGroup(bases[:p], list(range(p)))
        self.g2 = _AxisGroup(bases[p:], list(range(p, self.m)))
        W = weights[..., self.columns].reshape(self.g1.size, self.g2.size, self.k)
        # W2[a2, k * N1 + a1] = W[a1, a2, k]
        self._w2 = np.ascontiguousarray(W.transpose(1, 2, 0).reshape(self.g2.size, -1))
        self._w2.setflags(write=False)

    @property
    def packed_weights(self) -> np.ndarray:
        """The weights as the contraction reads them (read-only), shape (N2, k N1):
        ``packed_weights[a2, kk * N1 + a1]`` is component ``columns[kk]`` of the node with
        group indices (a1, a2) (group 1 = the first ``len(g1.axes)`` axes, C order).
        The C++ core (`psom._compiled`) contracts with this same layout."""
        return self._w2

    def _contract(self, s: np.ndarray, order: int) -> NDArray[np.float64]:
        B = s.shape[0]
        U1 = self.g1.stack(s, order)  # (N1, B, C1)
        U2 = self.g2.stack(s, order)  # (N2, B, C2)
        C1, C2 = U1.shape[2], U2.shape[2]
        # rows (b, c2) of U2 against the weights: one GEMM for the whole batch
        R = (U2.reshape(self.g2.size, B * C2).T @ self._w2).reshape(B, C2 * self.k, -1)
        return np.matmul(R, U1.transpose(1, 0, 2)).reshape(B, C2, self.k, C1)

    def value(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """w(s) for the selected components: ``s`` (B, m) -> (B, k)."""
        return self._contract(s, 0)[:, 0, :, 0]

    def value_and_jacobian(self, s: NDArray[np.float64]
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """w(s) (B, k) and the Jacobian dw/ds (B, k, m)."""
        out = self._contract(s, 1)
        p = len(self.g1.axes)
        J = np.empty((s.shape[0], self.k, self.m))
        J[:, :, :p] = out[:, 0, :, 1:]
        J[:, :, p:] = out[:, 1:, :, 0].transpose(0, 2, 1)
        return out[:, 0, :, 0], J

    def value_jacobian_hessian(self, s: NDArray[np.float64]
                               ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                          NDArray[np.float64]]:
        """w(s) (B, k), Jacobian (B, k, m) and Hessian d2w/ds ds (B, k, m, m)."""
        out = self._contract(s, 2)
        B, m = s.shape[0], self.m
        p = len(self.g1.axes)
        idx1 = multi_indices(p, 2)
        idx2 = multi_indices(m - p, 2)
        # position of each derivative multi-index (global axes) in the (c2, c1) table
        where: dict[tuple[int, ...], tuple[int, int]] = {}
        for c2, a2 in enumerate(idx2):
            for c1, a1 in enumerate(idx1):
                key = tuple(sorted(a1 + tuple(p + v for v in a2)))
                if len(key) <= 2:
                    where[key] = (c2, c1)
        J = np.empty((B, self.k, m))
        H = np.empty((B, self.k, m, m))
        for u in range(m):
            J[:, :, u] = out[:, where[(u,)][0], :, where[(u,)][1]]
            for v in range(u, m):
                c2, c1 = where[(u, v)]
                H[:, :, u, v] = H[:, :, v, u] = out[:, c2, :, c1]
        return out[:, 0, :, 0], J, H
