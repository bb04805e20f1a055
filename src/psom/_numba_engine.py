"""The numba engine of the previous release, kept only while psom._robotics_compiled still
calls it (`complete_rows`, `pivoted_solve`); psom.compiled (the C++ core) replaced it.

The best-match search compiled with numba.

The NumPy engine (`psom.search.levenberg_marquardt`) spends most of its time
in call overhead and in the memory traffic of its batch-wide intermediates. Here
each query's whole search runs in compiled code (Levenberg-Marquardt on the
searched components, then w(s*) in all output components; a parameter component,
one that holds its axis' node coordinate at every node, is s* itself), with every
intermediate (basis values, the group-2 contraction, Jacobian, normal equations)
in a few kilobytes of scratch that stay in cache. The arithmetic is the two-group
contraction of `psom.evaluation` and the accept/reject, damping and convergence
rules are those of the NumPy engine (`psom.rules`), so the two agree to rounding.

A search is a state machine (`_advance`: the phase a query is in says which
evaluation it waits for). `complete_rows` runs a block of queries side by side and
evaluates all that wait in one GEMM per round, so that the weights stream from
cache once per round rather than once per query; `_local` (Local-PSOM, each query
with its own window weights) runs the same machine one query at a time. The
evaluation kernels (bases, stacks, GEMM, contraction) are in `psom._numba_evaluation`;
the small helpers there and here allocate nothing and are compiled without reference
counting (its `kernel`). The nearest-node ranking of the start points is compiled too.
The loops release the GIL, so threads share a batch.

numba is an optional dependency (``pip install "psom[fast]"``); this module is
imported only when the compiled engine runs.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

import numba
import numpy as np
from numpy.typing import NDArray

from ._numba_evaluation import (SMALL_GEMM, block_scratch, copy_vector, distances, evaluate,
                                evaluate_all, evaluate_block, evaluate_small, evaluation_scratch,
                                inner, jit, kernel, nearest_nodes)
from .evaluation import ManifoldEvaluator
from .rules import (COST_ROUNDING, DAMPING_FLOOR, DOMAIN_TOLERANCE, EXACT_START, LAMBDA_FACTOR,
                    LAMBDA_MAX, LAMBDA_MIN, border_shifts)
from .search import Completion, SearchResult, Status, split_batch

if TYPE_CHECKING:
    from .basis import SlidingLagrangeBasis
    from .search import SearchOptions

#: The kernels' arrays (float64 or int64, C-contiguous); numba reads no annotation.
Array: TypeAlias = NDArray[Any]

__all__ = ["PreparedCompletion", "complete_rows", "levenberg_marquardt", "local_search",
           "pivoted_solve", "ranked_nodes", "supports"]


def supports(evaluator: object, options: SearchOptions) -> bool:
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
    nearest_nodes(_c(node_weights.T), _c(x), _c(p), index, dist)
    return index.astype(np.intp), dist


def levenberg_marquardt(evaluator: ManifoldEvaluator, x: np.ndarray, p: np.ndarray,
                        s0: np.ndarray, spans: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray, options: SearchOptions,
                        output: ManifoldEvaluator | None = None) -> SearchResult:
    """Same contract as `psom.search.levenberg_marquardt` (Gauss-Newton only)."""
    if output is not None and not set(evaluator.columns.tolist()) <= set(output.columns.tolist()):
        raise ValueError("the output components must include the searched ones")
    B = s0.shape[0]
    table = B >= evaluator.g1.size * evaluator.g2.size or \
        options.border_shift in _start_tables.get(evaluator, {})
    key = (None if output is None else id(output), _c(spans).tobytes(), _c(lower).tobytes(),
           _c(upper).tobytes(), int(options.max_iter), float(options.xtol),
           float(options.ftol), float(options.lambda0), bool(options.border_shift), table)
    searches = _prepared_searches.setdefault(evaluator, {})
    found = searches.get(key)
    if found is None or found[0] is not output:
        if len(searches) > 16:
            searches.clear()
        box = (_c(lower), _c(upper))
        # the caller (psom.search.levenberg_marquardt) has scaled the metric: reference None
        found = output, PreparedCompletion(evaluator, evaluator if output is None else output,
                                           np.empty((0, evaluator.k)), _c(spans), box,
                                           np.stack(box, axis=1), options, table, None)
        searches[key] = found
    prepared = found[1]
    rows = prepared.run(_c(x), _c(p), s0=s0)
    d, m = prepared.d, prepared.m
    stats = rows[:, 2 * d + m:]
    w = None if output is None else np.ascontiguousarray(rows[:, d + m:2 * d + m])
    return SearchResult(np.ascontiguousarray(rows[:, d:d + m]), stats[:, 0].copy(),
                        stats[:, 1].astype(np.intp), stats[:, 2] != 0, w)


#: PreparedCompletion of levenberg_marquardt calls, per evaluator
_prepared_searches: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class PreparedCompletion:
    """A completion with everything that does not depend on the query prepared once.

    Holds the searched and output evaluators' tables, the start-point rule (nearest
    node, Eq. 4.7, shifted inward by Eq. 5.2), the search box, the domain and the
    options in two flat buffers, so that `run` answers a batch, or one query,
    with one compiled call: start, Levenberg-Marquardt search, w(s*) in all
    components, and each query's fate by the rules of `psom.search.assess` and
    `psom.search.pinned_at_bounds`. The queries of a block share their GEMMs
    (`complete_rows`): a query's result depends on the batch around it and on the number
    of threads by rounding only (its arithmetic is its own, but a GEMM's rounding may
    depend on its number of rows), and the same batch with the same threads gives the
    same bits every time.

    Parameters
    ----------
    search, output : ManifoldEvaluator
        The searched components and all d components (which include them).
    node_weights : ndarray, shape (N, k)
        Reference vectors of the searched components, lattice in C order.
    spans : ndarray, shape (m,)
        Node span per axis (for the step tolerance).
    box : pair of ndarray, shape (m,)
        Lower and upper limits of the search (``PSOM.search_box``).
    domain : ndarray, shape (m, 2)
    options : SearchOptions
    start_table : bool
        Tabulate w and the Jacobian at every default start point (their first
        evaluation is then a look-up; results are identical either way).
    reference : ndarray, shape (k,), or None
        The model's default metric of the searched components (Eq. 8.3): each query's
        metric is divided by the power of two `psom.rules.metric_scale` for the
        search, and the residual is `psom.rules.residuals`. None: the caller has
        scaled the metric already (the residual and status are then not meaningful).
    """

    def __init__(self, search: ManifoldEvaluator, output: ManifoldEvaluator,
                 node_weights: np.ndarray, spans: np.ndarray,
                 box: tuple[np.ndarray, np.ndarray], domain: np.ndarray, options: SearchOptions,
                 start_table: bool, reference: np.ndarray | None) -> None:
        nodes, bary, diff, counts, split = _basis_tables(search)
        where = {int(c): i for i, c in enumerate(output.columns)}
        position = np.array([where[int(c)] for c in search.columns], dtype=np.int64)
        coords, start_w, start_Jt = _start_table(search, options.border_shift, start_table)
        shifts = np.array([border_shifts(b.nodes) for b in search.g1.bases + search.g2.bases])
        self.m, self.k, self.d = counts.size, search.k, output.k
        self.columns = search.columns
        self.start_table = start_w.shape[0] > 0
        scalars = [options.xtol, options.ftol, options.lambda0, options.residual_tol,
                   DOMAIN_TOLERANCE]
        parameter = _parameter_axes(output, nodes, counts)
        evaluated = np.flatnonzero(parameter < 0)
        N1, N2 = search.g1.size, search.g2.size
        # the searched components, in search order, are often all there is to evaluate:
        # the search's own weights then serve (one copy less in cache)
        same = np.array_equal(output.columns[evaluated], search.columns)
        output_weights = np.empty(0) if same else \
            output.packed_weights.reshape(N2, self.d, N1)[:, evaluated]
        arrays = [nodes, bary, diff, search.packed_weights, output_weights, coords,
                  start_w, start_Jt, node_weights.T, shifts[:, 0], shifts[:, 1], spans, box[0],
                  box[1], domain[:, 0], domain[:, 1],
                  np.ones(self.k) if reference is None else reference]
        # the order of complete_rows' unpacking
        floats = np.concatenate([np.asarray(scalars, dtype=float)]
                                + [np.ravel(a).astype(float) for a in arrays])
        ints = np.concatenate([
            np.array([self.m, nodes.shape[1], split, self.k, self.d, node_weights.shape[0],
                      N1, N2, start_w.shape[0], int(options.max_iter),
                      int(bool(options.border_shift)), int(reference is not None),
                      evaluated.size, int(same)], dtype=np.int64),
            counts, position, evaluated, parameter])
        #: (floats, ints): the prepared completion as `complete_rows` reads it
        self.buffers = (floats, ints)

    @property
    def width(self) -> int:
        """Columns of `run`'s rows: x (d), s (m), w (d), then cost, iterations,
        converged, extrapolated, residual, status."""
        return 2 * self.d + self.m + 6

    def run(self, x: np.ndarray, p: np.ndarray, workers: int = 1,
            s0: np.ndarray | None = None) -> np.ndarray:
        """Complete the queries x (B, k) with metric p (B, k), or (1, k) shared by all.

        Both C-contiguous float64, NaN-free. With ``workers`` > 1 that many threads
        share the batch (the compiled code releases the GIL); the rows are the same to
        rounding.
        ``s0`` (B, m): start points, for a completion prepared without node weights
        (the plain search of `levenberg_marquardt`). Returns an array (B, ``width``).
        """
        B = x.shape[0]
        out = np.empty((B, self.width))
        if s0 is not None:
            out[:, self.d:self.d + self.m] = s0
        if workers <= 1:
            complete_rows(*self.buffers, x, p, out)
            return out

        def part(lo: int, hi: int) -> None:
            complete_rows(*self.buffers, x[lo:hi], p if p.shape[0] == 1 else p[lo:hi],
                          out[lo:hi])

        split_batch(B, workers, part)
        return out

    def completion(self, rows: np.ndarray, single: bool) -> Completion:
        """The `Completion` of `run`'s rows (its fields for one query if
        ``single``)."""
        d, m = self.d, self.m
        stats = rows[:, 2 * d + m:]
        if single:
            row = rows[0]
            # one query's fields are scalars (as Completion.single gives them)
            return Completion(row[:d], row[d:d + m], row[d + m:2 * d + m], stats[0, 0],
                              np.intp(stats[0, 1]),
                              np.bool_(stats[0, 2] != 0),  # type: ignore[arg-type]
                              np.bool_(stats[0, 3] != 0),  # type: ignore[arg-type]
                              stats[0, 4], Status(int(stats[0, 5])))  # type: ignore[arg-type]
        return Completion(np.ascontiguousarray(rows[:, :d]),
                          np.ascontiguousarray(rows[:, d:d + m]),
                          np.ascontiguousarray(rows[:, d + m:2 * d + m]), stats[:, 0].copy(),
                          stats[:, 1].astype(np.intp), stats[:, 2] != 0, stats[:, 3] != 0,
                          stats[:, 4].copy(), stats[:, 5].astype(np.int8))


#: Window selection rules of psom.local as codes of the compiled search.
_SELECTIONS = {"centred": 0, "shift": 1, "lower": 2, "upper": 3}


def local_search(node_weights: np.ndarray, output_weights: np.ndarray,
                 window_bases: Sequence[SlidingLagrangeBasis],
                 window_offsets: np.ndarray, strides: np.ndarray, selection: str, rounds: int,
                 x: np.ndarray, p: np.ndarray, s0: np.ndarray, windows: np.ndarray,
                 spans: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 options: SearchOptions, reference: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Local-PSOM search (psom.local) compiled: each query's window, LM and re-selection.

    Parameters
    ----------
    node_weights : ndarray, shape (N, k)
        Reference vectors of the searched components, whole lattice in C order.
    output_weights : ndarray, shape (N, d)
        Reference vectors of the components to evaluate at s*.
    window_bases : sequence of m SlidingLagrangeBasis
    window_offsets : ndarray of int, shape (n'^m,)
        Flat lattice offsets of the window's nodes from its first node, C order.
    strides : ndarray of int, shape (m,)
    selection : {"centred", "shift", "lower", "upper"}
    rounds : int
        Searches per query at most (a window move is followed by a new search).
    x, p : ndarray, shape (B, k)
    s0 : ndarray, shape (B, m)
    windows : ndarray of int, shape (B, m)
        First node of each query's window per axis.
    spans, lower, upper : ndarray, shape (m,)
    options : SearchOptions
    reference : ndarray, shape (k,)
        The default metric of the searched components: each query's metric is divided by
        `psom.rules.metric_scale` for the search, as in `psom.search.levenberg_marquardt`.

    Returns
    -------
    s (B, m), windows (B, m), cost (B,), iterations (B,), converged (B,): as the NumPy
    loop of ``LocalPSOM._search`` (converged is False where the window still moved after
    the last round), and w(s*) (B, d) on the final windows.
    """
    m = len(window_bases)
    widths = np.array([b.n for b in window_bases], dtype=np.int64)
    split = (m + 1) // 2  # the axis groups of psom.evaluation
    n_max, c_max = int(widths.max()), max(b.count for b in window_bases)
    win_nodes = np.zeros((m, c_max, n_max))
    win_bary = np.zeros((m, c_max, n_max))
    win_diff = np.zeros((m, c_max, n_max, n_max))
    axes = np.full((m, max(b.nodes.size for b in window_bases)), np.inf)
    for v, b in enumerate(window_bases):
        win_nodes[v, :b.count, :b.n] = b.window_nodes
        win_bary[v, :b.count, :b.n] = b.bary_weights
        win_diff[v, :b.count, :b.n, :b.n] = b.derivative_maps[0]
        axes[v, :b.nodes.size] = b.nodes
    sizes = np.array([b.nodes.size for b in window_bases], dtype=np.int64)
    N1 = int(np.prod(widths[:split]))
    # offsets2[a2, a1]: group-2 node a2 and group-1 node a1 of the window (C order each)
    offsets2 = np.ascontiguousarray(window_offsets.reshape(N1, -1).T).astype(np.int64)
    s = np.array(s0, dtype=float)
    windows = np.array(windows, dtype=np.int64)
    B = s.shape[0]
    cost = np.empty(B)
    iterations = np.zeros(B, dtype=np.int64)
    converged = np.zeros(B, dtype=np.bool_)
    w = np.empty((B, output_weights.shape[1]))
    _local(_c(node_weights), _c(output_weights), offsets2, axes, sizes, widths, win_nodes,
           win_bary, win_diff, split, strides.astype(np.int64), _SELECTIONS[selection], int(rounds),
           _c(x), _c(p), _c(reference), s, windows, _c(spans), _c(lower), _c(upper),
           int(options.max_iter), float(options.xtol), float(options.ftol),
           float(options.lambda0), cost, iterations, converged, w)
    return s, windows.astype(np.intp), cost, iterations.astype(np.intp), converged, w


_start_tables: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _start_table(evaluator: ManifoldEvaluator, border_shift: bool,
                 build: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
        evaluate_all(nodes, bary, diff, counts, split, _c(evaluator.packed_weights), grid, w,
                     Jt)
        tables[border_shift] = coords, w, Jt
    return tables[border_shift]


def _parameter_axes(output: ManifoldEvaluator, nodes: np.ndarray,
                    counts: np.ndarray) -> np.ndarray:
    """Per output component, the axis whose node coordinate it holds at every node, or -1.

    Such a component (a parameter component: the joint angles of a from_function model)
    interpolates that coordinate, a polynomial of degree one, so its value at s is s_v
    exactly; the search copies it instead of evaluating it."""
    N1, N2, d = output.g1.size, output.g2.size, output.k
    grid = np.stack(np.meshgrid(*[nodes[v, :counts[v]] for v in range(counts.size)],
                                indexing="ij"), axis=-1).reshape(N1 * N2, -1)
    # the lattice in C order over (group 1, group 2): row a1 * N2 + a2
    values = output.packed_weights.reshape(N2, d, N1).transpose(2, 0, 1).reshape(N1 * N2, d)
    axes = np.full(d, -1, dtype=np.int64)
    for j in range(d):
        for v in range(counts.size):
            if np.array_equal(values[:, j], grid[:, v]):
                axes[j] = v
                break
    return axes


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _basis_tables(evaluator: ManifoldEvaluator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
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


@kernel
def _cost(x: Array, p: Array, w: Array) -> float:
    total = 0.0
    for kk in range(x.shape[0]):
        r = x[kk] - w[kk]
        total += p[kk] * r * r
    return 0.5 * total


@kernel
def _normal_equations(x: Array, p: Array, w: Array, Jt: Array, A: Array, g: Array) -> None:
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


@numba.njit(cache=True, nogil=True, _nrt=False)  # type: ignore[call-overload]
def _lm_step(A: Array, g: Array, lam: float, M: Array, delta: Array) -> None:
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
    copy_vector(g, delta)
    pivoted_solve(M, delta)


@kernel
def pivoted_solve(M: Array, x: Array) -> bool:
    """x := M^-1 x by Gaussian elimination with partial pivoting (M overwritten).

    A column without a nonzero pivot (M singular) gets x_c = 0, the minimum-norm answer
    along that null direction; the result is then False. Shared by the compiled search
    (`_lm_step`) and `psom._robotics_compiled`.
    """
    m = x.shape[0]
    regular = True
    for c in range(m):
        pivot = c
        for r in range(c + 1, m):
            if abs(M[r, c]) > abs(M[pivot, c]):
                pivot = r
        if M[pivot, c] == 0.0:  # then M[c, c] stays 0: no step along c
            regular = False
            continue
        if pivot != c:
            for v in range(m):
                M[c, v], M[pivot, v] = M[pivot, v], M[c, v]
            x[c], x[pivot] = x[pivot], x[c]
        for r in range(c + 1, m):
            f = M[r, c] / M[c, c]
            for v in range(c, m):
                M[r, v] -= f * M[c, v]
            x[r] -= f * x[c]
    for c in range(m - 1, -1, -1):
        if M[c, c] == 0.0:
            x[c] = 0.0
            continue
        acc = x[c]
        for v in range(c + 1, m):
            acc -= M[c, v] * x[v]
        x[c] = acc / M[c, c]
    return regular


@kernel
def _hold_on_faces(A: Array, g: Array, lam: float, M: Array, delta: Array, s: Array, lower: Array,
                   upper: Array, A_free: Array, g_free: Array, held: Array) -> None:
    """The step again with the axes held on a box face (`psom.rules.held_axes`)."""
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


@kernel
def _damped(A: Array, lam: float, floor: float, M: Array) -> None:
    """M = A + lam max(|diag A|, floor) I."""
    m = A.shape[0]
    for u in range(m):
        for v in range(m):
            M[u, v] = A[u, v]
        M[u, u] += lam * max(abs(A[u, u]), floor)


@kernel
def _table_row(s: Array, coords: Array, counts: Array, size: int) -> int:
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


# ------------------------------------------------------------------ the search as a state machine
# Each query's Levenberg-Marquardt search is a sequence of evaluations; between two, its
# state (point, trial, cost, damping, ...) advances by the rules below. The drivers
# evaluate the waiting queries of a block together: one GEMM for all of them (the weights
# W stream from cache once per round instead of once per query). A query's arithmetic is
# its own, but a GEMM's rounding can depend on how many rows it has: results depend on
# the batch around a query by rounding only, and the same batch gives the same bits.

#: Phases of a query: the evaluation it waits for, then _DONE.
_START, _TRIAL, _CHECK, _OUTPUT, _PINNED, _DONE = 0, 1, 2, 3, 4, 5
#: Queries searched together by `complete_rows` at most.
BLOCK = 16
#: Multiply-adds of one GEMM at most: OpenBLAS runs larger ones on several threads,
#: which here would compete with the searches' own threads for the cores.
GEMM_SIZE = 2**18
#: Columns of the per-query scalars: cost, damping, exact cost, step size moved, metric scale
_COST, _LAM, _EXACT, _MOVED, _SCALE = 0, 1, 2, 3, 4
#: Columns of the per-query counters: phase, iterations, converged, output ready, query row
_PHASE, _ITS, _CONVERGED, _READY, _ROW = 0, 1, 2, 3, 4


@inner
def _block_state(Q: int, m: int, k: int, d: int) -> tuple:
    """Per-query state of a block of Q searches: s, trial, w, Jt, w in all output
    components, A, g, the scaled metric, scalars and counters."""
    return (np.empty((Q, m)), np.empty((Q, m)), np.empty((Q, k)), np.empty((Q, m, k)),
            np.empty((Q, d)), np.empty((Q, m, m)), np.empty((Q, m)), np.empty((Q, k)),
            np.zeros((Q, 5)), np.zeros((Q, 5), dtype=np.int64))


@inner
def _step_scratch(m: int) -> tuple:
    """Scratch of one LM step (shared by the queries of a block: steps run one at a time)."""
    return (np.empty((m, m)), np.empty(m), np.empty((m, m)), np.empty(m),
            np.zeros(m, dtype=np.bool_))


@kernel
def _begin(q: int, x: Array, state: tuple, starts: tuple, counts: Array, lambda0: float) -> bool:
    """Start query q's search from state s[q]; True if its first evaluation is in the
    start table (copied into w[q], Jt[q]: the caller advances it at once)."""
    S, w, Jt, ps, scalars, counters = state[0], state[2], state[3], state[7], state[8], state[9]
    coords, start_w, start_Jt = starts
    m, k = S.shape[1], w.shape[1]
    exact = 0.0
    for kk in range(k):
        exact += ps[q, kk] * x[kk] * x[kk]
    scalars[q, _EXACT] = COST_ROUNDING * exact
    scalars[q, _LAM] = lambda0
    counters[q, _PHASE] = _START
    counters[q, _ITS] = 0
    counters[q, _CONVERGED] = 0
    counters[q, _READY] = 0
    row = _table_row(S[q], coords, counts, start_w.shape[0])
    if row < 0:
        return False
    copy_vector(start_w[row], w[q])
    copy_vector(start_Jt[row].reshape(m * k), Jt[q].reshape(m * k))
    return True


@kernel
def _advance(q: int, x: Array, state: tuple, step: tuple, position: Array, lower: Array,
             upper: Array, spans: Array, max_iter: int, xtol: float, ftol: float,
             lambda0: float) -> None:
    """Query q's search after the evaluation its phase waited for (the rules of
    `psom.search.levenberg_marquardt`); sets the next phase. A finished search is
    _OUTPUT (w(s*) in the output components still to evaluate) or _DONE (the last
    check valued s* in them already); _OUTPUT and _PINNED are the callers'."""
    S, T, w, Jt, w_full, A, g, ps, scalars, counters = state
    p = ps[q]
    phase = counters[q, _PHASE]
    cost = scalars[q, _COST]
    lam = scalars[q, _LAM]
    converged = False
    if phase == _START:
        cost = _cost(x, p, w[q])
        _normal_equations(x, p, w[q], Jt[q], A[q], g[q])
        converged = np.isfinite(cost) and cost <= scalars[q, _EXACT]
        # a start whose cost overflows: nothing to descend from, the query stops there
        done = converged or not np.isfinite(cost)
    elif phase == _TRIAL:
        trial_cost = _cost(x, p, w[q])
        counters[q, _ITS] += 1
        if trial_cost < cost:
            gain = cost - trial_cost
            copy_vector(T[q], S[q])
            cost = trial_cost
            _normal_equations(x, p, w[q], Jt[q], A[q], g[q])
            lam = max(lam / LAMBDA_FACTOR, LAMBDA_MIN)
            converged = (cost <= scalars[q, _EXACT] or scalars[q, _MOVED] < xtol
                         or gain <= ftol * trial_cost)
        else:
            lam *= LAMBDA_FACTOR
            # the damping has turned the step into a vanishing gradient step
            converged = lam > LAMBDA_MAX
        done = converged
    else:  # _CHECK: a lightly damped step below the tolerance, valued in the outputs
        # Converged. Take the step if it does not raise the cost (values only, no
        # Jacobian; the values are the output's, so the output is ready if taken).
        new_cost = 0.0
        for kk in range(x.shape[0]):
            r = x[kk] - w_full[q, position[kk]]
            new_cost += p[kk] * r * r
        new_cost *= 0.5
        if new_cost <= cost:
            copy_vector(T[q], S[q])
            cost = new_cost
            counters[q, _READY] = 1
        converged = True
        done = True
    scalars[q, _COST] = cost
    scalars[q, _LAM] = lam
    counters[q, _CONVERGED] = converged
    if not done and counters[q, _ITS] < max_iter:
        _next_step(q, state, step, lower, upper, spans, xtol, lambda0)
    else:
        counters[q, _PHASE] = _DONE if counters[q, _READY] else _OUTPUT


@kernel
def _next_step(q: int, state: tuple, step: tuple, lower: Array, upper: Array, spans: Array,
               xtol: float, lambda0: float) -> None:
    """The damped step from s[q] into trial[q] (in the box), and the phase that values it."""
    S, T, A, g, scalars, counters = state[0], state[1], state[5], state[6], state[8], state[9]
    M, delta, A_free, g_free, held = step
    s, trial = S[q], T[q]
    lam = scalars[q, _LAM]
    _lm_step(A[q], g[q], lam, M, delta)
    _hold_on_faces(A[q], g[q], lam, M, delta, s, lower, upper, A_free, g_free, held)
    moved = 0.0
    for v in range(s.shape[0]):
        trial[v] = min(max(s[v] + delta[v], lower[v]), upper[v])
        moved = max(moved, abs(trial[v] - s[v]) / spans[v])
    scalars[q, _MOVED] = moved
    counters[q, _PHASE] = _CHECK if moved < xtol and lam <= lambda0 else _TRIAL


@kernel
def _metric_scale(p: Array, reference: Array) -> float:
    """psom.rules.metric_scale of one query: 2^e close to max_k p_k / reference_k, else 1."""
    ratio = 0.0
    for kk in range(p.shape[0]):
        ratio = max(ratio, p[kk] / reference[kk])
    if not (np.isfinite(ratio) and ratio > 0.0):
        return 1.0
    return math.ldexp(1.0, math.frexp(ratio)[1] - 1)


@kernel
def _scaled(p: Array, scale: float, out: Array) -> None:
    """out = p / scale: the metric the search sees."""
    for kk in range(p.shape[0]):
        out[kk] = p[kk] / scale


@kernel
def _gather(which: int, state: tuple, points: Array, slots: Array) -> int:
    """Put the queries that wait for an evaluation with derivatives (``which`` 0) or for
    output values (1) into ``slots`` with their ``points``; their count."""
    S, T, counters = state[0], state[1], state[9]
    count = 0
    for q in range(counters.shape[0]):
        phase = counters[q, _PHASE]
        if which == 0:
            wanted = phase == _START or phase == _TRIAL or phase == _PINNED
        else:
            wanted = phase == _CHECK or phase == _OUTPUT
        if wanted:
            copy_vector(T[q] if phase == _TRIAL or phase == _CHECK else S[q], points[count])
            slots[count] = q
            count += 1
    return count


_MATCHED, _EXTRAPOLATED = int(Status.MATCHED), int(Status.EXTRAPOLATED)
_NEAREST, _NOT_CONVERGED = int(Status.NEAREST), int(Status.NOT_CONVERGED)


@kernel
def _fate(x: Array, s: Array, cost: float, converged: bool, ps: Array, reference: Array,
          lower: Array, upper: Array, dom_lo: Array, dom_hi: Array, domain_tol: float,
          residual_tol: float) -> tuple[int, float, bool, bool]:
    """(status, residual, extrapolated, whether the box-face rule must still be checked)
    of a finished search with cost ``cost`` in the metric it saw (``ps``):
    `psom.search.assess` and `psom.rules.residuals`."""
    weight = 0.0
    for kk in range(x.shape[0]):
        weight += ps[kk] / reference[kk]
    residual = np.sqrt(cost / weight)
    extrapolated = False
    on_face = False
    finite = True
    for v in range(s.shape[0]):
        tol = domain_tol * (dom_hi[v] - dom_lo[v])
        if s[v] < dom_lo[v] - tol or s[v] > dom_hi[v] + tol:
            extrapolated = True
        if s[v] <= lower[v] or s[v] >= upper[v]:
            on_face = True
        if not np.isfinite(s[v]):
            finite = False
    status = _EXTRAPOLATED if extrapolated else _MATCHED
    if not residual <= residual_tol:
        status = _NEAREST
    if not converged or not np.isfinite(cost) or not finite:
        return _NOT_CONVERGED, residual, extrapolated, False
    # the face rule can only turn a match into NEAREST (psom.search.pinned_at_bounds)
    return status, residual, extrapolated, on_face and status != _NEAREST


@kernel
def _pinned(x: Array, p: Array, s: Array, w_full: Array, position: Array, lower: Array,
            upper: Array, xtol: float, Jt: Array) -> bool:
    """Whether a face of the search box stopped the search (psom.search.pinned_at_bounds),
    from the Jacobian Jt at s."""
    for v in range(s.shape[0]):
        descent = 0.0
        curvature = 0.0
        for kk in range(x.shape[0]):
            Jp = Jt[v, kk] * p[kk]
            descent += Jp * (x[kk] - w_full[position[kk]])
            curvature += Jp * Jt[v, kk]
        if curvature != 0.0:
            step = descent / curvature
        elif descent != 0.0:
            step = np.inf if descent > 0.0 else -np.inf
        else:
            continue  # 0 / 0: no direction
        span = upper[v] - lower[v]
        reach = xtol * (span if np.isfinite(span) else 1.0)
        if (s[v] <= lower[v] and step < -reach) or (s[v] >= upper[v] and step > reach):
            return True
    return False


@kernel
def _write_row(row: Array, x: Array, p: Array, s: Array, w_full: Array, position: Array,
               cost: float, its: int, converged: bool, extrapolated: bool, residual: float,
               status: int) -> None:
    """Row of `complete_rows`' results: x (given where p > 0, else w), s*, w(s*), the fate."""
    d, m = w_full.shape[0], s.shape[0]
    for j in range(d):
        row[j] = w_full[j]
        row[d + m + j] = w_full[j]
    for kk in range(x.shape[0]):
        if p[kk] > 0.0:
            row[position[kk]] = x[kk]
    for v in range(m):
        row[d + v] = s[v]
    stats = 2 * d + m
    row[stats] = cost
    row[stats + 1] = its
    row[stats + 2] = converged
    row[stats + 3] = extrapolated
    row[stats + 4] = residual
    row[stats + 5] = status


@inner
def _take(F: Array, offset: int, size: int) -> tuple[Array, int]:
    return F[offset:offset + size], offset + size


@jit
def complete_rows(F: Array, I: Array, X: Array, P: Array, R: Array) -> None:
    """Start, search, output and fate of every query X (B, k) with metric P (B, k) or
    (1, k) into the rows R (B, ``PreparedCompletion.width``); F, I are a prepared
    completion's ``buffers``. The entry point for other compiled code (`run` from Python).

    Queries run in blocks of `BLOCK`: each round evaluates every query of the block that
    waits for an evaluation, one GEMM per kind (searched components with derivatives,
    output components without; parameter components are copied from the point), and a
    finished query's slot takes the next query.
    Row b of R: x (d; the given value where p > 0, else w), s* (m), w(s*) (d), cost,
    iterations, converged, extrapolated, residual, status.
    """
    m, n_max, split, k, d, N, N1, N2, T = I[0], I[1], I[2], I[3], I[4], I[5], I[6], I[7], I[8]
    max_iter, border_shift, scale_metric, d_out = I[9], I[10] != 0, I[11] != 0, I[12]
    searched_only = I[13] != 0
    counts, position = I[14:14 + m], I[14 + m:14 + m + k]
    # the output components evaluated, and the axis each parameter component copies (or -1)
    evaluated = I[14 + m + k:14 + m + k + d_out]
    parameter = I[14 + m + k + d_out:14 + m + k + d_out + d]
    xtol, ftol, lambda0, residual_tol, domain_tol = F[0], F[1], F[2], F[3], F[4]
    o = 5
    nodes, o = _take(F, o, m * n_max)
    bary, o = _take(F, o, m * n_max)
    diff, o = _take(F, o, m * n_max * n_max)
    W, o = _take(F, o, N2 * k * N1)
    W_out, o = _take(F, o, 0 if searched_only else N2 * d_out * N1)
    coords, o = _take(F, o, m * n_max)
    start_w, o = _take(F, o, T * k)
    start_Jt, o = _take(F, o, T * m * k)
    WT, o = _take(F, o, k * N)
    low, o = _take(F, o, m)
    high, o = _take(F, o, m)
    spans, o = _take(F, o, m)
    lower, o = _take(F, o, m)
    upper, o = _take(F, o, m)
    dom_lo, o = _take(F, o, m)
    dom_hi, o = _take(F, o, m)
    reference, o = _take(F, o, k)
    nodes, bary = nodes.reshape((m, n_max)), bary.reshape((m, n_max))
    diff = diff.reshape((m, n_max, n_max))
    W = W.reshape((N2, k * N1))
    W_out = W if searched_only else W_out.reshape((N2, d_out * N1))
    starts = (coords.reshape((m, n_max)), start_w.reshape((T, k)), start_Jt.reshape((T, m, k)))
    WT = WT.reshape((k, N))
    B = X.shape[0]
    # multiply-adds per query of the larger GEMM: searched components with derivatives,
    # or the evaluated output components without
    per_query = max((1 + m - split) * N2 * k * N1, N2 * d_out * N1, 1)
    Q = max(min(BLOCK, B, GEMM_SIZE // per_query), 1)
    state = _block_state(Q, m, k, d)
    S, w, Jt, w_full, ps, scalars, counters = (state[0], state[2], state[3], state[4],
                                               state[7], state[8], state[9])
    step = _step_scratch(m)
    values, slopes, U1s, U2D, RD, U2O, RO, points, slots = block_scratch(
        Q, m, n_max, split, N1, N2, k, d_out)
    w_out = np.empty((Q, d_out))
    dist = np.empty(N)
    pf = np.empty(k)
    shared = P.shape[0] == 1
    for q in range(Q):
        counters[q, _PHASE] = _DONE  # a free slot
    following = 0
    while True:
        for q in range(Q):  # a free slot takes the next query
            if counters[q, _PHASE] != _DONE or following == B:
                continue
            b = following
            following += 1
            x, p = X[b], P[0] if shared else P[b]
            counters[q, _ROW] = b
            # the search sees the metric divided by a power of two (psom.rules.metric_scale)
            scale = _metric_scale(p, reference) if scale_metric else 1.0
            scalars[q, _SCALE] = scale
            _scaled(p, scale, ps[q])
            if N == 0:  # no node weights: the start points are given in the rows
                for v in range(m):
                    S[q, v] = min(max(R[b, d + v], lower[v]), upper[v])
            else:
                _start(WT, x, p, nodes, counts, low, high, border_shift, lower, upper, dist, pf,
                       S[q])
            if _begin(q, x, state, starts, counts, lambda0):
                _advance(q, x, state, step, position, lower, upper, spans, max_iter, xtol, ftol,
                         lambda0)
        busy = False
        for which in range(2):
            count = _gather(which, state, points, slots)
            if count == 0:
                continue
            busy = True
            # the flag is a run-time value: a literal True / False would compile the
            # evaluation twice
            derivatives = which == 0
            if derivatives:
                evaluate_block(count, nodes, bary, diff, counts, split, W, derivatives, values,
                                slopes, U1s, U2D, RD, points, slots, w, Jt)
            else:
                if d_out > 0:
                    evaluate_block(count, nodes, bary, diff, counts, split, W_out, derivatives,
                                    values, slopes, U1s, U2O, RO, points, slots, w_out, Jt)
                _fill_outputs(count, points, slots, w_out, evaluated, parameter, w_full)
            for i in range(count):
                q = slots[i]
                b = counters[q, _ROW]
                x, p = X[b], P[0] if shared else P[b]
                phase = counters[q, _PHASE]
                if phase == _OUTPUT:
                    counters[q, _PHASE] = _DONE
                elif phase != _PINNED:
                    _advance(q, x, state, step, position, lower, upper, spans, max_iter, xtol,
                             ftol, lambda0)
                if counters[q, _PHASE] != _DONE and phase != _PINNED:
                    continue
                cost = scalars[q, _COST]
                converged = counters[q, _CONVERGED] != 0
                status, residual, extrapolated, face = _fate(
                    x, S[q], cost, converged, ps[q], reference, lower, upper, dom_lo, dom_hi,
                    domain_tol, residual_tol)
                if phase == _PINNED:
                    if _pinned(x, p, S[q], w_full[q], position, lower, upper, xtol, Jt[q]):
                        status = _NEAREST
                elif face:  # the Jacobian at s* decides: one more evaluation
                    counters[q, _PHASE] = _PINNED
                    continue
                _write_row(R[b], x, p, S[q], w_full[q], position, cost * scalars[q, _SCALE],
                           counters[q, _ITS], converged, extrapolated, residual, status)
                counters[q, _PHASE] = _DONE
        if not busy and following == B:
            break


@kernel
def _fill_outputs(count: int, points: Array, slots: Array, w_out: Array, evaluated: Array,
                  parameter: Array, w_full: Array) -> None:
    """w in all output components of the ``count`` evaluated points: the evaluated ones
    from w_out, each parameter component the coordinate of its axis."""
    for i in range(count):
        q = slots[i]
        for j in range(evaluated.shape[0]):
            w_full[q, evaluated[j]] = w_out[q, j]
        for j in range(parameter.shape[0]):
            if parameter[j] >= 0:
                w_full[q, j] = points[i, parameter[j]]


@kernel
def _start(WT: Array, x: Array, p: Array, nodes: Array, counts: Array, low: Array, high: Array,
           border_shift: bool, lower: Array, upper: Array, dist: Array, pf: Array,
           s: Array) -> None:
    """The nearest node (ties to the lower index), shifted off the border unless the query
    matches it, in the search box (psom.search.start_points).

    A target whose squared distances would overflow is ranked in the metric p / f^2
    (psom.rules.distance_scale); ``pf`` is scratch for it."""
    size = 0.0
    for kk in range(x.shape[0]):
        size = max(size, np.sqrt(p[kk]) * abs(x[kk]))
    f = 1.0
    if np.isfinite(size):
        exponent = math.frexp(size)[1]
        if exponent > 500:
            f = math.ldexp(1.0, exponent)
    for kk in range(x.shape[0]):
        pf[kk] = p[kk] / f / f
    distances(WT, x, pf, dist)
    best = 0
    for a in range(1, dist.shape[0]):
        if dist[a] < dist[best]:
            best = a
    total = 0.0
    for kk in range(x.shape[0]):
        total += pf[kk] * x[kk] * x[kk]
    exact = dist[best] * f * f / f / f <= EXACT_START * total
    rest = best
    for v in range(s.shape[0] - 1, -1, -1):
        digit = rest % counts[v]
        rest //= counts[v]
        t = nodes[v, digit]
        if border_shift and not exact:
            if digit == 0:
                t += low[v]
            if digit == counts[v] - 1:
                t -= high[v]
        s[v] = min(max(t, lower[v]), upper[v])


@kernel
def _window_start(t: float, axis: Array, n: int, width: int, selection: int) -> int:
    """First node of the window that the selection rule assigns to t on one axis
    (LocalPSOM._windows_from_s)."""
    if selection == 0:  # centred on the nearest node
        j = 0
        while j < n and axis[j] < t:  # searchsorted, side "left"
            j += 1
        j = min(max(j, 1), n - 1)
        nearest = j - 1 if t - axis[j - 1] < axis[j] - t else j
        start = nearest - (width - 1) // 2
    else:  # around the node interval that holds t
        j = 0
        while j < n and axis[j] <= t:  # searchsorted, side "right"
            j += 1
        interval = min(max(j - 1, 0), n - 2)
        if selection == 1:
            below = width // 2 - 1
        elif selection == 2:
            below = (width - 1) // 2
        else:
            below = (width - 3) // 2
        start = interval - below
    return min(max(start, 0), n - width)


@kernel
def _load_window(window: Array, widths: Array, strides: Array, win_nodes: Array, win_bary: Array,
                 win_diff: Array, flat: Array, offsets2: Array, nodes: Array, bary: Array,
                 diff: Array, W: Array) -> None:
    """The basis tables (nodes, bary, diff) and the weights W (N2, k N1, laid out as
    ``ManifoldEvaluator.packed_weights``) of one window."""
    N2, N1 = offsets2.shape
    first = 0
    for v in range(window.shape[0]):
        first += window[v] * strides[v]
        for j in range(widths[v]):
            nodes[v, j] = win_nodes[v, window[v], j]
            bary[v, j] = win_bary[v, window[v], j]
            for i in range(widths[v]):
                diff[v, j, i] = win_diff[v, window[v], j, i]
    for a2 in range(N2):
        for kk in range(flat.shape[1]):
            for a1 in range(N1):
                W[a2, kk * N1 + a1] = flat[first + offsets2[a2, a1], kk]


@jit
def _local(flat: Array, flat_out: Array, offsets2: Array, axes: Array, sizes: Array, widths: Array,
           win_nodes: Array, win_bary: Array, win_diff: Array, split: int, strides: Array,
           selection: int, rounds: int, X: Array, P: Array, reference: Array, S: Array,
           windows: Array, spans: Array, lower: Array, upper: Array, max_iter: int, xtol: float,
           ftol: float, lambda0: float, cost_out: Array, iterations_out: Array,
           converged_out: Array, w_out: Array) -> None:
    """LM on each query's window, then (interval rules) move the window one node towards s*
    and search again from s* clipped into it, until the window holds s*; w(s*) of the final
    window in the output components (``flat_out``) goes to ``w_out``."""
    B, m = S.shape
    k, d = X.shape[1], flat_out.shape[1]
    n_max = win_nodes.shape[2]
    N2, N1 = offsets2.shape
    nodes = np.zeros((m, n_max))
    bary = np.zeros((m, n_max))
    diff = np.zeros((m, n_max, n_max))
    W = np.empty((N2, k * N1))
    W_out = np.empty((N2, d * N1))
    position = np.arange(k)
    starts = (np.full((m, n_max), np.nan), np.empty((0, k)), np.empty((0, m, k)))
    # one query's search at a time (each has its own window weights): a block of one
    state = _block_state(1, m, k, k)
    step = _step_scratch(m)
    scratch = evaluation_scratch(m, n_max, split, N1, N2, k)
    scratch_out = evaluation_scratch(m, n_max, split, N1, N2, d)
    s, trial, w, Jt, w_full, ps = (state[0][0], state[1][0], state[2][0], state[3][0],
                                   state[4][0], state[7][0])
    scalars, counters = state[8], state[9]
    window = np.empty(m, dtype=np.int64)
    # a window's GEMM is small: a loop unless it exceeds SMALL_GEMM (no call into BLAS then,
    # and no reference counting in the evaluation)
    small = (1 + m - split) * N2 * k * N1 <= SMALL_GEMM
    small_out = N2 * d * N1 <= SMALL_GEMM
    for b in range(B):
        x = X[b]
        scale = _metric_scale(P[b], reference)
        _scaled(P[b], scale, ps)
        copy_vector(S[b], s)
        for v in range(m):
            window[v] = windows[b, v]
        its = 0
        settled = False
        cost = np.inf
        converged = False
        for _ in range(rounds):
            _load_window(window, widths, strides, win_nodes, win_bary, win_diff, flat, offsets2,
                         nodes, bary, diff, W)
            for v in range(m):
                s[v] = min(max(s[v], lower[v]), upper[v])
            _begin(0, x, state, starts, widths, lambda0)
            # the search ends _DONE or _OUTPUT (this caller evaluates w(s*) after the
            # window loop)
            while counters[0, _PHASE] != _DONE and counters[0, _PHASE] != _OUTPUT:
                phase = counters[0, _PHASE]
                search = phase != _CHECK  # else the values at the trial point only
                if small:
                    evaluate_small(s if phase == _START else trial, nodes, bary, diff, widths,
                                    split, W, search, scratch, w if search else w_full, Jt)
                else:
                    evaluate(s if phase == _START else trial, nodes, bary, diff, widths, split,
                              W, search, scratch, w if search else w_full, Jt)
                _advance(0, x, state, step, position, lower, upper, spans, max_iter, xtol, ftol,
                         lambda0)
            cost, converged = scalars[0, _COST], counters[0, _CONVERGED] != 0
            its += counters[0, _ITS]
            if selection == 0:
                settled = True
                break
            moved = False
            for v in range(m):
                new = _window_start(s[v], axes[v], sizes[v], widths[v], selection)
                if new != window[v]:
                    moved = True
                    window[v] += 1 if new > window[v] else -1
            if not moved:
                settled = True
                break
            for v in range(m):
                lo = axes[v, window[v]]
                hi = axes[v, window[v] + widths[v] - 1]
                s[v] = min(max(s[v], lo), hi)
        _load_window(window, widths, strides, win_nodes, win_bary, win_diff, flat_out, offsets2,
                     nodes, bary, diff, W_out)
        # w(s*) in the output components, values only (the same variable as the flag above:
        # one specialisation of the evaluation, not one for a literal False)
        search = False
        if small_out:
            evaluate_small(s, nodes, bary, diff, widths, split, W_out, search, scratch_out,
                            w_out[b], Jt)
        else:
            evaluate(s, nodes, bary, diff, widths, split, W_out, search, scratch_out, w_out[b],
                      Jt)
        copy_vector(s, S[b])
        for v in range(m):
            windows[b, v] = window[v]
        cost_out[b] = cost * scale
        iterations_out[b] = its
        converged_out[b] = converged and settled
