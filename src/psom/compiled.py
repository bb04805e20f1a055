"""The best-match search compiled with numba: one fused loop per query.

The NumPy engine (`psom.search.levenberg_marquardt`) spends most of its time
in call overhead and in the memory traffic of its batch-wide intermediates. Here
each query runs its whole search in compiled code (Levenberg-Marquardt on the
searched components, then w(s*) in all output components), with every
intermediate (basis values, the group-2 contraction, Jacobian, normal equations)
in a few kilobytes of scratch that stay in cache. The arithmetic is the two-group contraction of
`psom.evaluation` (its one GEMM per evaluation is a small BLAS call here) and
the accept/reject, damping and convergence rules are those of the NumPy engine,
so the two agree to rounding. The nearest-node ranking of the start points is
compiled too. The loops release the GIL, so threads share a batch.

numba is an optional dependency (``pip install "psom[fast]"``); this module is
imported only when the compiled engine runs.
"""

from __future__ import annotations

import weakref

import numba
import numpy as np

from .evaluation import ManifoldEvaluator
from .search import SearchResult
from .rules import (COST_ROUNDING, DAMPING_FLOOR, LAMBDA_FACTOR, LAMBDA_MAX, LAMBDA_MIN,
                    border_shifts)

__all__ = ["levenberg_marquardt", "ranked_nodes", "supports"]


def supports(evaluator, options) -> bool:
    """Whether this engine can run the search (Gauss-Newton on a plain manifold evaluator)."""
    return type(evaluator) is ManifoldEvaluator and options.hessian == "gauss-newton"


def ranked_nodes(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                 count: int) -> tuple[np.ndarray, np.ndarray]:
    """The compiled ranking behind `psom.search.ranked_nodes` (which validates count).

    Distances are summed directly (no |x|^2 - 2 x.w + |w|^2 cancellation), and of
    equally distant nodes the lower index ranks first.
    """
    index = np.empty((x.shape[0], count), dtype=np.int64)
    dist = np.empty((x.shape[0], count))
    _rank(_c(node_weights.T), _c(x), _c(p), index, dist)
    return index.astype(np.intp), dist


def levenberg_marquardt(evaluator: ManifoldEvaluator, x: np.ndarray, p: np.ndarray,
                        s0: np.ndarray, spans: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray, options, output: ManifoldEvaluator | None = None):
    """Same contract as `psom.search.levenberg_marquardt` (Gauss-Newton only)."""
    nodes, bary, diff, counts, split = _basis_tables(evaluator)
    B = s0.shape[0]
    s = np.clip(s0, lower, upper)
    cost = np.empty(B)
    iterations = np.zeros(B, dtype=np.int64)
    converged = np.zeros(B, dtype=np.bool_)
    if output is None:
        W_out = evaluator.packed_weights
        position, w = np.arange(evaluator.k), np.empty((0, evaluator.k))
    else:
        where = {int(c): i for i, c in enumerate(output.columns)}
        if not all(int(c) in where for c in evaluator.columns):
            raise ValueError("the output components must include the searched ones")
        W_out = output.packed_weights
        position = np.array([where[int(c)] for c in evaluator.columns], dtype=np.int64)
        w = np.empty((B, output.k))
    starts = _start_table(evaluator, options.border_shift, build=B >= evaluator.g1.size
                          * evaluator.g2.size)
    _search(nodes, bary, diff, counts, split, evaluator.packed_weights, W_out, position, starts,
            _c(x),
            _c(p), s, _c(spans), _c(lower), _c(upper), int(options.max_iter),
            float(options.xtol), float(options.ftol), float(options.lambda0), cost, iterations,
            converged, w)
    return SearchResult(s, cost, iterations.astype(np.intp), converged,
                        None if output is None else w)


_start_tables: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _start_table(evaluator: ManifoldEvaluator, border_shift: bool, build: bool):
    """w and Jacobian at every node's default start point (Eq. 5.2 shift included).

    Most searches start there (`psom.search.start_points`), so a large batch
    looks its first evaluation up instead of computing it. Built once per evaluator
    and shift rule when a batch has at least as many queries as the lattice has
    nodes; otherwise (and until then) an empty table that matches nothing.
    Returns (coordinates (m, n_max), w (N, k), Jt (N, m, k)).
    """
    tables = _start_tables.setdefault(evaluator, {})
    if border_shift not in tables:
        nodes, bary, diff, counts, split = _basis_tables(evaluator)
        m, k = counts.size, evaluator.k
        if not build:
            return np.full((m, nodes.shape[1]), np.nan), np.empty((0, k)), np.empty((0, m, k))
        coords = np.full((m, nodes.shape[1]), np.nan)
        for v, b in enumerate(evaluator.g1.bases + evaluator.g2.bases):
            coords[v, :b.n] = b.nodes
            a = coords[v, :b.n]
            if border_shift:  # the same arithmetic as search.start_points, to the bit
                low, high = border_shifts(b.nodes)
                a[0] += low
                a[-1] -= high
        grid = np.stack(np.meshgrid(*(coords[v, :counts[v]] for v in range(m)), indexing="ij"),
                        axis=-1).reshape(-1, m)
        w, Jt = np.empty((grid.shape[0], k)), np.empty((grid.shape[0], m, k))
        _evaluate_all(nodes, bary, diff, counts, split, evaluator.packed_weights, grid, w, Jt)
        tables[border_shift] = coords, w, Jt
    return tables[border_shift]


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _basis_tables(evaluator: ManifoldEvaluator):
    """Per-axis nodes, barycentric weights and differentiation matrices, padded."""
    bases = evaluator.g1.bases + evaluator.g2.bases
    n_max = max(b.n for b in bases)
    m = len(bases)
    nodes = np.zeros((m, n_max))
    bary = np.zeros((m, n_max))
    diff = np.zeros((m, n_max, n_max))
    for v, b in enumerate(bases):
        nodes[v, :b.n], bary[v, :b.n] = b.nodes, b.bary_weights
        diff[v, :b.n, :b.n] = b.derivative_maps[0]
    counts = np.array([b.n for b in bases], dtype=np.int64)
    return nodes, bary, diff, counts, len(evaluator.g1.axes)


_jit = numba.njit(cache=True, nogil=True)


@_jit
def _rank(WT, X, P, index, dist_out):
    """The ``index.shape[1]`` nodes nearest to each query, nearest first."""
    k, N = WT.shape
    count = index.shape[1]
    dist = np.empty(N)
    for b in range(X.shape[0]):
        dist.fill(0.0)
        for kk in range(k):
            xk, pk = X[b, kk], P[b, kk]
            row = WT[kk]
            for a in range(N):
                r = xk - row[a]
                dist[a] += pk * r * r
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


@_jit
def _axis_basis(t, nodes, bary, diff, counts, v, values, slopes):
    """Barycentric values and first derivatives of axis v's Lagrange polynomials at t.

    Outside the node box the product form instead, as :func:`psom.basis.barycentric`.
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


@_jit
def _group_stack(first, count, counts, values, slopes, U, derivatives):
    """U[0, a] = H(a) over axes first..first+count-1 (C order), U[1 + u, a] = dH/ds_u.

    Built axis by axis as a growing outer product; returns the number of nodes.
    """
    width = 1 + count if derivatives else 1
    for c in range(width):
        U[c, 0] = 0.0
    U[0, 0] = 1.0
    size = 1
    for i in range(count):
        n = counts[first + i]
        # row a becomes rows a * n + j; going backwards never overwrites an unread row
        for a in range(size - 1, -1, -1):
            value = U[0, a]
            for j in range(n - 1, -1, -1):
                row = a * n + j
                factor = values[first + i, j]
                if derivatives:
                    for u in range(i):
                        U[1 + u, row] = U[1 + u, a] * factor
                    U[1 + i, row] = value * slopes[first + i, j]
                    for u in range(i + 1, count):
                        U[1 + u, row] = 0.0
                U[0, row] = value * factor
        size *= n
    return size


@_jit
def _evaluate(s, nodes, bary, diff, counts, split, W, derivatives, scratch, w, Jt):
    """w(s) (k,) and, with ``derivatives``, the transposed Jacobian Jt (m, k)."""
    values, slopes, U1, U2, R, R3 = scratch
    m = s.shape[0]
    k = w.shape[0]
    for v in range(m):
        _axis_basis(s[v], nodes, bary, diff, counts, v, values, slopes)
    _group_stack(0, split, counts, values, slopes, U1, derivatives)
    _group_stack(split, m - split, counts, values, slopes, U2, derivatives)
    C2 = 1 + (m - split) if derivatives else 1
    # R[c2, (k, a1)] = sum_a2 U2[c2, a2] W[a2, (k, a1)], the one GEMM; R3 is its (c2, k, a1) view
    np.dot(U2[:C2], W, R[:C2])
    # w_k = R3[0, k] . U1[0]; a derivative swaps in one derivative row of U1 or of R3
    for kk in range(k):
        w[kk] = _dot(R3[0, kk], U1[0])
        if derivatives:
            for u in range(split):
                Jt[u, kk] = _dot(R3[0, kk], U1[1 + u])
            for u in range(m - split):
                Jt[split + u, kk] = _dot(R3[1 + u, kk], U1[0])


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _dot(a, b):
    """a . b, reassociated so that it vectorises."""
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@_jit
def _scratch(m, n_max, split, N1, N2, k):
    """Work arrays of one query's evaluation (see `_evaluate`)."""
    C1, C2 = 1 + split, 1 + m - split
    R3 = np.empty((C2, k, N1))
    return (np.empty((m, n_max)), np.empty((m, n_max)), np.empty((C1, N1)), np.empty((C2, N2)),
            R3.reshape((C2, k * N1)), R3)


@_jit
def _copy(source, target):
    """target[:] = source for 1-D arrays (slice assignment compiles far slower)."""
    for i in range(source.shape[0]):
        target[i] = source[i]


@_jit
def _cost(x, p, w):
    total = 0.0
    for kk in range(x.shape[0]):
        r = x[kk] - w[kk]
        total += p[kk] * r * r
    return 0.5 * total


@_jit
def _normal_equations(x, p, w, Jt, A, g):
    """g = J^T P r and the Gauss-Newton matrix A = J^T P J."""
    m, k = Jt.shape
    for u in range(m):
        acc = 0.0
        for kk in range(k):
            acc += Jt[u, kk] * p[kk] * (x[kk] - w[kk])
        g[u] = acc
        for v in range(u + 1):
            acc = 0.0
            for kk in range(k):
                acc += Jt[u, kk] * p[kk] * Jt[v, kk]
            A[u, v] = acc
            A[v, u] = acc


@_jit
def _lm_step(A, g, lam, M, delta):
    """Solve (A + lam max(|diag A|, floor)) delta = g by LU with partial pivoting.

    The damped matrix is positive definite unless the damping underflows where A has
    a zero row (s_u moves no searched component); such a null direction gets no step,
    the minimum-norm solution that the NumPy engine's pinv fallback also gives.
    """
    m = g.shape[0]
    largest = 0.0
    for u in range(m):
        largest = max(largest, abs(A[u, u]))
    floor = DAMPING_FLOOR * largest
    _damped(A, lam, floor, M)
    _copy(g, delta)
    null = np.zeros(m, dtype=np.bool_)
    for c in range(m):
        pivot = c
        for r in range(c + 1, m):
            if abs(M[r, c]) > abs(M[pivot, c]):
                pivot = r
        if M[pivot, c] == 0.0:
            null[c] = True
            continue
        if pivot != c:
            for v in range(m):
                M[c, v], M[pivot, v] = M[pivot, v], M[c, v]
            delta[c], delta[pivot] = delta[pivot], delta[c]
        for r in range(c + 1, m):
            f = M[r, c] / M[c, c]
            for v in range(c, m):
                M[r, v] -= f * M[c, v]
            delta[r] -= f * delta[c]
    for c in range(m - 1, -1, -1):
        if null[c]:
            delta[c] = 0.0
            continue
        acc = delta[c]
        for v in range(c + 1, m):
            acc -= M[c, v] * delta[v]
        delta[c] = acc / M[c, c]


@_jit
def _hold_on_faces(A, g, lam, M, delta, s, lower, upper, A_free, g_free, held):
    """The step again with the axes held on a box face (:func:`psom.rules.held_axes`)."""
    m = s.shape[0]
    any_held = False
    for v in range(m):
        held[v] = (s[v] <= lower[v] and delta[v] < 0.0) or (s[v] >= upper[v] and delta[v] > 0.0)
        any_held = any_held or held[v]
    if not any_held:
        return
    for u in range(m):
        g_free[u] = 0.0 if held[u] else g[u]
        for v in range(m):
            A_free[u, v] = 0.0 if (u != v and (held[u] or held[v])) else A[u, v]
    _lm_step(A_free, g_free, lam, M, delta)


@_jit
def _damped(A, lam, floor, M):
    """M = A + lam max(|diag A|, floor) I."""
    m = A.shape[0]
    for u in range(m):
        for v in range(m):
            M[u, v] = A[u, v]
        M[u, u] += lam * max(abs(A[u, u]), floor)


@_jit
def _evaluate_all(nodes, bary, diff, counts, split, W, S, w_out, Jt_out):
    """w (B, k) and Jt (B, m, k) at each row of S."""
    B, m = S.shape
    N1 = 1
    for v in range(split):
        N1 *= counts[v]
    scratch = _scratch(m, nodes.shape[1], split, N1, W.shape[0], w_out.shape[1])
    for b in range(B):
        _evaluate(S[b], nodes, bary, diff, counts, split, W, True, scratch, w_out[b], Jt_out[b])


@_jit
def _table_row(s, coords, counts, size):
    """Row of the start table whose point is exactly s, or -1."""
    if size == 0:
        return -1
    row = 0
    for v in range(s.shape[0]):
        hit = -1
        for i in range(counts[v]):
            if coords[v, i] == s[v]:
                hit = i
                break
        if hit < 0:
            return -1
        row = row * counts[v] + hit
    return row


@_jit
def _search(nodes, bary, diff, counts, split, W, W_out, position, starts, X, P, S, spans, lower,
            upper, max_iter, xtol, ftol, lambda0, cost_out, iterations_out, converged_out,
            w_out):
    """Levenberg-Marquardt for every query in turn; writes S (in place) and the outcome.

    With ``w_out`` of B rows, w(s*) in the output components (``W_out``) goes there;
    ``position[kk]`` is searched component kk's place among them. ``starts`` is the
    table of `_start_table`.
    """
    coords, start_w, start_Jt = starts
    B, m = S.shape
    k = X.shape[1]
    n_max = nodes.shape[1]
    N1 = 1
    for v in range(split):
        N1 *= counts[v]
    N2 = W.shape[0]
    with_output = w_out.shape[0] == B
    d = W_out.shape[1] // N1
    scratch = _scratch(m, n_max, split, N1, N2, k)
    scratch_out = _scratch(m, n_max, split, N1, N2, d)
    w = np.empty(k)
    w_full = np.empty(d)
    Jt = np.empty((m, k))
    A = np.empty((m, m))
    g = np.empty(m)
    M = np.empty((m, m))
    delta = np.empty(m)
    A_free = np.empty((m, m))
    g_free = np.empty(m)
    held = np.zeros(m, dtype=np.bool_)
    s = np.empty(m)
    trial = np.empty(m)
    for b in range(B):
        x, p = X[b], P[b]
        exact = 0.0
        for kk in range(k):
            exact += p[kk] * x[kk] * x[kk]
        exact = COST_ROUNDING * exact
        _copy(S[b], s)
        row = _table_row(s, coords, counts, start_w.shape[0])
        if row >= 0:
            _copy(start_w[row], w)
            _copy(start_Jt[row].reshape(m * k), Jt.reshape(m * k))
        else:
            _evaluate(s, nodes, bary, diff, counts, split, W, True, scratch, w, Jt)
        cost = _cost(x, p, w)
        _normal_equations(x, p, w, Jt, A, g)
        lam = lambda0
        its = 0
        converged = np.isfinite(cost) and cost <= exact
        # a start whose cost overflows: nothing to descend from, the query stops there
        done = converged or not np.isfinite(cost)
        output_ready = False
        while not done and its < max_iter:
            _lm_step(A, g, lam, M, delta)
            _hold_on_faces(A, g, lam, M, delta, s, lower, upper, A_free, g_free, held)
            moved = 0.0
            for v in range(m):
                trial[v] = min(max(s[v] + delta[v], lower[v]), upper[v])
                moved = max(moved, abs(trial[v] - s[v]) / spans[v])
            if moved < xtol and lam <= lambda0:
                # A lightly damped step below the tolerance: converged. Take it if it does
                # not raise the cost, which needs values only (no Jacobian); with an
                # output, those values are the output's.
                _evaluate(trial, nodes, bary, diff, counts, split, W_out, False, scratch_out,
                          w_full, Jt)
                for kk in range(k):
                    w[kk] = w_full[position[kk]]
                new_cost = _cost(x, p, w)
                if new_cost <= cost:
                    _copy(trial, s)
                    cost = new_cost
                    output_ready = True
                converged = True
                break
            _evaluate(trial, nodes, bary, diff, counts, split, W, True, scratch, w, Jt)
            trial_cost = _cost(x, p, w)
            its += 1
            if trial_cost < cost:
                gain = cost - trial_cost
                _copy(trial, s)
                cost = trial_cost
                _normal_equations(x, p, w, Jt, A, g)
                lam = max(lam / LAMBDA_FACTOR, LAMBDA_MIN)
                converged = cost <= exact or moved < xtol or gain <= ftol * trial_cost
            else:
                lam *= LAMBDA_FACTOR
                # the damping has turned the step into a vanishing gradient step
                converged = lam > LAMBDA_MAX
            done = converged
        _copy(s, S[b])
        cost_out[b] = cost
        iterations_out[b] = its
        converged_out[b] = converged
        if with_output:
            if not output_ready:
                _evaluate(s, nodes, bary, diff, counts, split, W_out, False, scratch_out, w_full,
                          Jt)
            _copy(w_full, w_out[b])
