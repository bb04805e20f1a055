"""The manifold's evaluation compiled with numba: bases, tensor stacks, GEMM, contraction.

The kernels of `psom.compiled`'s search. w(s) and its Jacobian for one point
(`evaluate`, `evaluate_small`) or for a block of points with one GEMM (`evaluate_block`):
per-axis barycentric values and slopes (`axis_basis`), the two groups' tensor stacks
grown axis by axis (`group_stack`), the GEMM with the packed weights, and the
contraction with group 1 (`contract`), as `psom.evaluation` describes. The weights are
packed as `psom.evaluation.ManifoldEvaluator.packed_weights`, (N2, k N1):
``W[a2, kk * N1 + a1]``.

The small helpers allocate nothing and are compiled without numba's reference counting
(`kernel`); numba is an optional dependency, imported only when the compiled engine runs.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numba
import numpy as np
from numpy.typing import NDArray

#: The kernels' arrays (float64 or int64, C-contiguous); numba reads no annotation.
Array: TypeAlias = NDArray[Any]

__all__ = ["SMALL_GEMM", "axis_basis", "block_scratch", "contract", "contract_block",
           "copy_vector", "distances", "evaluate", "evaluate_all", "evaluate_block",
           "evaluate_small", "evaluation_scratch", "group_stack", "group_stacks", "inner", "jit",
           "kernel", "nearest_nodes", "small_gemm", "stack_block"]

jit = numba.njit(cache=True, nogil=True)
#: helpers called only from compiled code: no Python entry point to build (shorter compile)
inner = numba.njit(cache=True, nogil=True, no_cpython_wrapper=True)  # type: ignore[call-overload]
#: helpers that allocate nothing: compiled without reference counting. Every array view
#: and argument of a compiled function otherwise costs an atomic increment and decrement,
#: which took a quarter of a search's time in these small, often called functions.
kernel = numba.njit(cache=True, nogil=True, no_cpython_wrapper=True,  # type: ignore[call-overload]
                     _nrt=False)


#: GEMMs of at most this many multiply-adds run as a loop (`small_gemm`): measured here,
#: 162 multiply-adds take 0.09 us as a loop and 0.25 us through BLAS, 1458 take 0.42 / 0.31.
SMALL_GEMM = 1024


@jit
def nearest_nodes(WT: Array, X: Array, P: Array, index: Array, dist_out: Array) -> None:
    """The ``index.shape[1]`` nodes nearest to each query, nearest first."""
    N = WT.shape[1]
    count = index.shape[1]
    dist = np.empty(N)
    for b in range(X.shape[0]):
        distances(WT, X[b], P[b], dist)
        # insertion into the sorted list of the best `count` so far; strict < keeps ties in
        # index order
        filled = 0
        for a in range(N):
            if filled == count and dist[a] >= dist_out[b, count - 1]:
                continue
            c = min(filled, count - 1)
            while c > 0 and dist[a] < dist_out[b, c - 1]:
                dist_out[b, c], index[b, c] = dist_out[b, c - 1], index[b, c - 1]
                c -= 1
            dist_out[b, c], index[b, c] = dist[a], a
            filled = min(filled + 1, count)


@kernel
def distances(WT: Array, x: Array, p: Array, dist: Array) -> None:
    """dist[a] = sum_k p_k (x_k - w_ak)^2, summed directly in component order."""
    dist.fill(0.0)
    for kk in range(WT.shape[0]):
        xk, pk = x[kk], p[kk]
        row = WT[kk]
        for a in range(dist.shape[0]):
            r = xk - row[a]
            dist[a] += pk * r * r


@kernel
def axis_basis(t: float, nodes: Array, bary: Array, diff: Array, counts: Array, v: int,
                values: Array, slopes: Array) -> None:
    """Barycentric values and first derivatives of axis v's Lagrange polynomials at t.

    Outside the node box the product form instead, as `psom.basis.barycentric`.
    """
    n = counts[v]
    if t < nodes[v, 0] or t > nodes[v, n - 1]:
        for j in range(n):
            value = 1.0
            first = 0.0
            for i in range(n):
                if i != j:
                    value *= (t - nodes[v, i]) / (nodes[v, j] - nodes[v, i])
                    first += 1.0 / (t - nodes[v, i])
            values[v, j] = value
            slopes[v, j] = value * first
        return
    hit = -1
    total = 0.0
    for j in range(n):
        gap = t - nodes[v, j]
        if gap == 0.0:
            hit = j
            break
        values[v, j] = bary[v, j] / gap
        total += values[v, j]
    if hit < 0 and (not np.isfinite(total) or total == 0.0):
        # the denominator over- or underflowed: t sits on a node to working precision
        hit = 0
        for j in range(1, n):
            if abs(t - nodes[v, j]) < abs(t - nodes[v, hit]):
                hit = j
    if hit >= 0:
        for j in range(n):
            values[v, j] = 0.0
        values[v, hit] = 1.0
    else:
        for j in range(n):
            values[v, j] /= total
    for j in range(n):
        acc = 0.0
        for i in range(n):
            acc += values[v, i] * diff[v, i, j]
        slopes[v, j] = acc


@kernel
def group_stack(first: int, count: int, counts: Array, values: Array, slopes: Array, U: Array,
                 derivatives: bool) -> int:
    """U[0, a] = H(a) over axes first..first+count-1 (C order), U[1 + u, a] = dH/ds_u.

    Built axis by axis as a growing outer product, in place (going backwards never
    overwrites an unread entry); returns the number of nodes.
    """
    U[0, 0] = 1.0
    size = 1
    for i in range(count):
        v = first + i
        n = counts[v]
        for a in range(size - 1, -1, -1):
            base = a * n
            x0 = U[0, a]
            if derivatives:
                for u in range(i):  # the derivative along an earlier axis
                    x = U[1 + u, a]
                    for j in range(n):
                        U[1 + u, base + j] = x * values[v, j]
                for j in range(n):  # the derivative along this axis starts here
                    U[1 + i, base + j] = x0 * slopes[v, j]
            for j in range(n):
                U[0, base + j] = x0 * values[v, j]
        size *= n
    return size


@kernel
def group_stacks(s: Array, nodes: Array, bary: Array, diff: Array, counts: Array, split: int,
            derivatives: bool, values: Array, slopes: Array, U1: Array, U2: Array) -> int:
    """The group stacks U1, U2 at s (`group_stack`); returns N1."""
    for v in range(s.shape[0]):
        axis_basis(s[v], nodes, bary, diff, counts, v, values, slopes)
    group_stack(split, s.shape[0] - split, counts, values, slopes, U2, derivatives)
    return group_stack(0, split, counts, values, slopes, U1, derivatives)


@inner
def evaluate(s: Array, nodes: Array, bary: Array, diff: Array, counts: Array, split: int, W: Array,
              derivatives: bool, scratch: tuple, w: Array, Jt: Array) -> None:
    """w(s) (k,) and, with ``derivatives``, the transposed Jacobian Jt (m, k)."""
    values, slopes, U1, U2, R = scratch
    N1 = group_stacks(s, nodes, bary, diff, counts, split, derivatives, values, slopes, U1, U2)
    C2 = 1 + (s.shape[0] - split) if derivatives else 1
    # R[c2, (k, a1)] = sum_a2 U2[c2, a2] W[a2, (k, a1)], the one GEMM (np.dot needs the
    # reference counting that the kernels go without)
    np.dot(U2[:C2], W, R[:C2])
    contract(R, U1, N1, split, derivatives, w, Jt)


@kernel
def evaluate_small(s: Array, nodes: Array, bary: Array, diff: Array, counts: Array, split: int,
                    W: Array, derivatives: bool, scratch: tuple, w: Array, Jt: Array) -> None:
    """`evaluate` with its GEMM as a loop (`small_gemm`), for up to `SMALL_GEMM`
    multiply-adds, where calling BLAS costs more than the arithmetic."""
    values, slopes, U1, U2, R = scratch
    N1 = group_stacks(s, nodes, bary, diff, counts, split, derivatives, values, slopes, U1, U2)
    small_gemm(U2, W, R, 1 + (s.shape[0] - split) if derivatives else 1)
    contract(R, U1, N1, split, derivatives, w, Jt)


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True,  # type: ignore[call-overload]
            _nrt=False, fastmath={"reassoc", "contract"})
def small_gemm(U: Array, W: Array, R: Array, rows: int) -> None:
    """R[:rows] = U[:rows] @ W as a loop (the inner one over W's contiguous rows)."""
    for c in range(rows):
        for j in range(W.shape[1]):
            R[c, j] = 0.0
        for a in range(W.shape[0]):
            u = U[c, a]
            for j in range(W.shape[1]):
                R[c, j] += u * W[a, j]


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True,  # type: ignore[call-overload]
            _nrt=False, fastmath={"reassoc", "contract"})
def contract(R: Array, U1: Array, N1: int, split: int, derivatives: bool, w: Array,
              Jt: Array) -> None:
    """w_k = sum_a1 R[0, k, a1] U1[0, a1]; a derivative swaps in one derivative row of U1
    or of R (R read as (C2, k, N1): the weights are packed component-major).

    Each entry is one dot product over contiguous nodes, accumulated in a register
    (``reassoc`` lets it vectorise)."""
    k = w.shape[0]
    C1 = 1 + split if derivatives else 1
    C2 = R.shape[0] if derivatives else 1
    for kk in range(k):
        base = kk * N1
        acc = 0.0
        for a in range(N1):
            acc += R[0, base + a] * U1[0, a]
        w[kk] = acc
        for c in range(1, C1):
            acc = 0.0
            for a in range(N1):
                acc += R[0, base + a] * U1[c, a]
            Jt[c - 1, kk] = acc
        for c2 in range(1, C2):
            acc = 0.0
            for a in range(N1):
                acc += R[c2, base + a] * U1[0, a]
            Jt[split + c2 - 1, kk] = acc


@inner
def evaluation_scratch(m: int, n_max: int, split: int, N1: int, N2: int, k: int) -> tuple:
    """Work arrays of one query's evaluation (see `evaluate`)."""
    C1, C2 = 1 + split, 1 + m - split
    return (np.empty((m, n_max)), np.empty((m, n_max)), np.empty((C1, N1)), np.empty((C2, N2)),
            np.empty((C2, k * N1)))


@kernel
def copy_vector(source: Array, target: Array) -> None:
    """target[:] = source for 1-D arrays (slice assignment compiles far slower)."""
    for i in range(source.shape[0]):
        target[i] = source[i]


@jit
def evaluate_all(nodes: Array, bary: Array, diff: Array, counts: Array, split: int, W: Array,
                  S: Array, w_out: Array, Jt_out: Array) -> None:
    """w (B, k) and Jt (B, m, k) at each row of S."""
    B, m = S.shape
    N1 = 1
    for v in range(split):
        N1 *= counts[v]
    scratch = evaluation_scratch(m, nodes.shape[1], split, N1, W.shape[0], w_out.shape[1])
    for b in range(B):
        evaluate(S[b], nodes, bary, diff, counts, split, W, True, scratch, w_out[b], Jt_out[b])


@inner
def block_scratch(Q: int, m: int, n_max: int, split: int, N1: int, N2: int, k: int,
                   d: int) -> tuple:
    """Work arrays of `evaluate_block` for up to Q queries: axis values and slopes,
    group-1 stacks per query, group-2 stacks and GEMM results with derivatives
    (searched components) and without (output components), the points and slots."""
    C1, C2 = 1 + split, 1 + m - split
    return (np.empty((m, n_max)), np.empty((m, n_max)), np.empty((Q, C1, N1)),
            np.empty((Q * C2, N2)), np.empty((Q * C2, k * N1)), np.empty((Q, N2)),
            np.empty((Q, d * N1)), np.empty((Q, m)), np.empty(Q, dtype=np.int64))


@inner
def evaluate_block(count: int, nodes: Array, bary: Array, diff: Array, counts: Array, split: int,
                    W: Array, derivatives: bool, values: Array, slopes: Array, U1s: Array,
                    U2: Array, R: Array, points: Array, slots: Array, w: Array,
                    Jt: Array) -> None:
    """`evaluate` at the first ``count`` points, into w[q] and Jt[q] of their slots q: one
    GEMM for all of them. The work arrays are `block_scratch`'s (U2, R: those with or
    without derivatives), passed one by one: taking them out of a tuple here would cost
    a reference count each, every call."""
    m = points.shape[1]
    C2 = 1 + m - split if derivatives else 1
    N1 = stack_block(count, nodes, bary, diff, counts, split, derivatives, values, slopes,
                      U1s, U2, points)
    if C2 * W.shape[0] * W.shape[1] <= SMALL_GEMM:
        small_gemm(U2, W, R, count * C2)
    else:
        np.dot(U2[:count * C2], W, R[:count * C2])
    contract_block(count, C2, N1, split, derivatives, R, U1s, slots, w, Jt)


@kernel
def stack_block(count: int, nodes: Array, bary: Array, diff: Array, counts: Array, split: int,
                 derivatives: bool, values: Array, slopes: Array, U1s: Array, U2: Array,
                 points: Array) -> int:
    """The group stacks of ``count`` points: U1s[i], and rows i C2 .. (i + 1) C2 of U2."""
    m = points.shape[1]
    C2 = 1 + m - split if derivatives else 1
    N1 = 1
    for i in range(count):
        N1 = group_stacks(points[i], nodes, bary, diff, counts, split, derivatives, values, slopes,
                     U1s[i], U2[i * C2:(i + 1) * C2])
    return N1


@kernel
def contract_block(count: int, C2: int, N1: int, split: int, derivatives: bool, R: Array,
                    U1s: Array, slots: Array, w: Array, Jt: Array) -> None:
    """`contract` of each of ``count`` queries into its slot's w and Jt."""
    for i in range(count):
        q = slots[i]
        contract(R[i * C2:(i + 1) * C2], U1s[i], N1, split, derivatives, w[q], Jt[q])
