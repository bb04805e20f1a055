"""The best-match search: Python front of the C++ core (`psom._core`).

The search is the header-only C++17 library in ``cpp/include/psom`` (``completion.hpp``:
start point, Levenberg-Marquardt search, output evaluation and each query's fate;
``local.hpp``: the Local-PSOM windows), compiled when the package is installed and bound
with nanobind: the one implementation of every rule of the search, for every model and
option. Its constants are those of `psom._rules` (``psom/rules.hpp`` mirrors them, and
tests/test_core.py checks that they agree); the parity tests compare it with a NumPy
statement of the same rules kept in the test suite (tests/reference_engine.py).

Each query is searched on its own (the batch shares no arithmetic between queries), so a
query's answer is the same bits in any batch, with any ``workers``; the loops release the
GIL and run on C++ threads.

This module prepares the tables (the bases' own arrays and
`psom._evaluation.ManifoldEvaluator.packed_weights`, so the C++ evaluates the very numbers
that ``model(s)`` does) and converts the results.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _core
from ._evaluation import ManifoldEvaluator
from ._completion import Completion, SearchResult, Status

if TYPE_CHECKING:
    from ._basis import SlidingLagrangeBasis
    from ._search import SearchOptions

__all__ = ["PreparedCompletion", "levenberg_marquardt", "local_evaluate", "local_search",
           "ranked_nodes", "supports", "tensor_evaluate"]


def supports(evaluator: object, options: SearchOptions) -> bool:
    """Whether the core's plain search takes this evaluator: a lattice manifold's
    (Gauss-Newton or full Hessian); a model with another evaluator runs its own search."""
    return type(evaluator) is ManifoldEvaluator


def ranked_nodes(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                 count: int) -> tuple[np.ndarray, np.ndarray]:
    """The compiled ranking behind `psom._search.ranked_nodes` (which validates count).

    Distances are summed directly (no |x|^2 - 2 x.w + |w|^2 cancellation), and of
    equally distant nodes the lower index ranks first.
    """
    index = np.empty((x.shape[0], count), dtype=np.int64)
    dist = np.empty((x.shape[0], count))
    _core.ranked_nodes(_c(node_weights.T), _c(x), _c(p), index, dist)
    return index.astype(np.intp), dist


def levenberg_marquardt(evaluator: ManifoldEvaluator, x: np.ndarray, p: np.ndarray,
                        s0: np.ndarray, spans: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray, options: SearchOptions,
                        output: ManifoldEvaluator | None = None) -> SearchResult:
    """Same contract as `psom._search.levenberg_marquardt` (Gauss-Newton or full Hessian)."""
    if output is not None and not set(evaluator.columns.tolist()) <= set(output.columns.tolist()):
        raise ValueError("the output components must include the searched ones")
    key = (None if output is None else id(output), _c(spans).tobytes(), _c(lower).tobytes(),
           _c(upper).tobytes(), int(options.max_iter), float(options.xtol),
           float(options.ftol), float(options.lambda0), bool(options.border_shift),
           options.hessian)
    searches = _prepared_searches.setdefault(evaluator, {})
    found = searches.get(key)
    if found is None or found[0] is not output:
        if len(searches) > 16:
            searches.clear()
        box = (_c(lower), _c(upper))
        # the caller (psom._search.levenberg_marquardt) has scaled the metric: reference None
        found = output, PreparedCompletion(evaluator, evaluator if output is None else output,
                                           np.empty((0, evaluator.k)), _c(spans), box,
                                           np.stack(box, axis=1), options, False, None)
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

    Holds the C++ `psom::PreparedCompletion` (``core``): the searched and output
    evaluators, the start-point rule (nearest node, Eq. 4.7, shifted inward by Eq. 5.2),
    the search box, the domain and the options, so that `run` answers a batch, or one
    query, with one compiled call: start, Levenberg-Marquardt search, w(s*) in all
    components, and each query's fate by the rules of `psom._search.assess` and
    `psom._search.pinned_at_bounds`. Every query is searched on its own: its row is the
    same bits in any batch and with any number of threads.

    Parameters
    ----------
    search, output : ManifoldEvaluator
        The searched components and all d components (which include them).
    node_weights : ndarray, shape (N, k)
        Reference vectors of the searched components, lattice in C order (N = 0: the
        start points are given to `run`).
    spans : ndarray, shape (m,)
        Node span per axis (for the step tolerance).
    box : pair of ndarray, shape (m,)
        Lower and upper limits of the search (``PSOM.search_box``).
    domain : ndarray, shape (m, 2)
    options : SearchOptions
    start_table : bool
        Tabulate w and the Jacobian at every node's default start point (Eq. 5.2 shift
        included): the first evaluation of most searches is then a look-up (a one-off cost
        of one evaluation per node; results are identical either way).
    reference : ndarray, shape (k,), or None
        The model's default metric of the searched components (Eq. 8.3): each query's
        metric is divided by the power of two `psom._rules.metric_scale` for the
        search, and the residual is `psom._rules.residuals`. None: the caller has
        scaled the metric already (the residual and status are then not meaningful).
    """

    def __init__(self, search: ManifoldEvaluator, output: ManifoldEvaluator,
                 node_weights: np.ndarray, spans: np.ndarray,
                 box: tuple[np.ndarray, np.ndarray], domain: np.ndarray, options: SearchOptions,
                 start_table: bool, reference: np.ndarray | None) -> None:
        nodes, bary, diff, diff2, counts = _basis_tables(search)
        where = {int(c): i for i, c in enumerate(output.columns)}
        position = np.array([where[int(c)] for c in search.columns], dtype=np.int64)
        self.m, self.k, self.d = counts.size, search.k, output.k
        self.columns = search.columns
        parameter = _parameter_axes(output, nodes, counts)
        evaluated = np.flatnonzero(parameter < 0).astype(np.int64)
        N1, N2 = search.g1.size, search.g2.size
        # the searched components, in search order, are often all there is to evaluate:
        # the search's own evaluator then serves
        same = bool(np.array_equal(output.columns[evaluated], search.columns))
        output_weights = np.empty((0, 0)) if same else np.ascontiguousarray(
            output.packed_weights.reshape(N2, self.d, N1)[:, evaluated].reshape(N2, -1))
        #: the C++ psom::PreparedCompletion (psom._core.PreparedCompletion)
        full = options.hessian == "full"
        self.core: Any = _core.PreparedCompletion(
            nodes, bary, diff, diff2 if full else np.empty((0, 0, 0)), counts,
            _c(search.packed_weights), self.k, output_weights, same,
            self.d, position, evaluated, parameter, _c(node_weights), _c(spans), _c(box[0]),
            _c(box[1]), _c(domain[:, 0]), _c(domain[:, 1]),
            np.empty(0) if reference is None else _c(reference), int(options.max_iter),
            float(options.xtol), float(options.ftol), float(options.lambda0),
            float(options.residual_tol), bool(options.border_shift), full)
        if start_table:
            self.core.tabulate_starts()
        self.start_table = bool(self.core.has_start_table)

    @property
    def width(self) -> int:
        """Columns of `run`'s rows: x (d), s (m), w (d), then cost, iterations,
        converged, extrapolated, residual, status."""
        return 2 * self.d + self.m + 6

    def run(self, x: np.ndarray, p: np.ndarray, workers: int = 1,
            s0: np.ndarray | None = None) -> np.ndarray:
        """Complete the queries x (B, k) with metric p (B, k), or (1, k) shared by all.

        Both C-contiguous float64, NaN-free. With ``workers`` > 1 that many C++ threads
        share the batch (the GIL released); the rows are the same bits with any number.
        ``s0`` (B, m): start points, for a completion prepared without node weights
        (the plain search of `levenberg_marquardt`). Returns an array (B, ``width``).
        """
        B = x.shape[0]
        out = np.empty((B, self.width))
        if s0 is not None:
            out[:, self.d:self.d + self.m] = s0
        self.core.run(x, p, out, max(int(workers), 1))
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


#: Window selection rules of psom._local as codes of the compiled search (psom::WindowRule).
_SELECTIONS = {"centred": 0, "shift": 1, "lower": 2, "upper": 3}

#: The C++ window tables per tuple of SlidingLagrangeBasis (they do not change with the
#: weights), keyed by the first basis object.
_window_tables: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def local_search(node_weights: np.ndarray, output_weights: np.ndarray,
                 window_bases: Sequence[SlidingLagrangeBasis],
                 window_offsets: np.ndarray, strides: np.ndarray, selection: str, rounds: int,
                 x: np.ndarray, p: np.ndarray, s0: np.ndarray, windows: np.ndarray,
                 spans: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 options: SearchOptions, reference: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Local-PSOM search (psom._local) compiled: each query's window, LM and re-selection.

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
        ``hessian="full"`` runs the full-Hessian rule of `levenberg_marquardt` (the same C++
        code as the plain PSOM's) on each window.
    reference : ndarray, shape (k,)
        The default metric of the searched components: each query's metric is divided by
        `psom._rules.metric_scale` for the search, as in `psom._search.levenberg_marquardt`.

    Returns
    -------
    s (B, m), windows (B, m), cost (B,), iterations (B,), converged (B,), w (B, d): as the
    NumPy reference in ``LocalPSOM.search`` (psom::LocalSearch::search, every rule): the
    window is re-selected at s* and the search continues; w = w(s*) on the window s*
    selects (returned in ``windows``), so w is ``model(s*)``, and the cost is that of w
    where the walk ended elsewhere; converged is False where an interval rule's window
    still moved after the last round.
    """
    tables, offsets2 = _window_layout(window_bases, window_offsets)
    s = np.array(s0, dtype=float)
    windows = np.array(windows, dtype=np.int64)
    B = s.shape[0]
    cost = np.empty(B)
    iterations = np.zeros(B, dtype=np.int64)
    converged = np.zeros(B, dtype=np.bool_)
    w = np.empty((B, output_weights.shape[1]))
    _core.local_search(tables, np.ascontiguousarray(strides, dtype=np.int64),
                       offsets2.reshape(-1), _SELECTIONS[selection], int(rounds),
                       _c(node_weights), _c(output_weights), _c(x), _c(p), _c(reference), s,
                       windows, _c(spans), _c(lower), _c(upper), int(options.max_iter),
                       float(options.xtol), float(options.ftol), float(options.lambda0),
                       options.hessian == "full", cost, iterations, converged, w)
    return s, windows.astype(np.intp), cost, iterations.astype(np.intp), converged, w


def _window_layout(window_bases: Sequence[SlidingLagrangeBasis],
                   window_offsets: np.ndarray) -> tuple[Any, np.ndarray]:
    """The windows' C++ tables (cached per basis set: they do not change with the
    weights) and offsets2[a2, a1] (flat, int64): the offset of the window node with group-2
    index a2 and group-1 index a1 (C order each) from the window's first node."""
    m = len(window_bases)
    tables = _window_tables.get(window_bases[0])
    if tables is None or tables[0] != tuple(id(b) for b in window_bases):
        tables = (tuple(id(b) for b in window_bases), _windows(window_bases))
        _window_tables[window_bases[0]] = tables
    split = (m + 1) // 2  # the axis groups of psom._evaluation
    N1 = int(np.prod([b.n for b in window_bases[:split]]))
    offsets2 = np.ascontiguousarray(np.reshape(window_offsets, (N1, -1)).T, dtype=np.int64)
    return tables[1], offsets2.reshape(-1)


def local_evaluate(node_weights: np.ndarray, window_bases: Sequence[SlidingLagrangeBasis],
                   window_offsets: np.ndarray, strides: np.ndarray, s: np.ndarray,
                   windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """w(s) (B, k) and the Jacobian dw/ds (B, k, m) of a Local-PSOM's components
    ``node_weights`` (N, k) at each s (B, m) on its window ``windows`` (B, m: the first node
    per axis), every query in one compiled call (psom::LocalSearch::evaluate_on): the same
    numbers as `psom._local._LocalEvaluator.value_and_jacobian` to rounding."""
    tables, offsets2 = _window_layout(window_bases, window_offsets)
    B, m = s.shape
    k = node_weights.shape[1]
    w, Jt = np.empty((B, k)), np.empty((B, m * k))
    _core.local_evaluate(tables, np.ascontiguousarray(strides, dtype=np.int64), offsets2,
                         _c(node_weights), _c(s), np.ascontiguousarray(windows, dtype=np.int64),
                         w, Jt)
    return w, Jt.reshape(B, m, k).transpose(0, 2, 1)


def tensor_evaluate(evaluator: ManifoldEvaluator, s: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """w(s) (B, k) and the Jacobian dw/ds (B, k, m) of a lattice manifold's evaluator at
    s (B, m), every point in one compiled call (psom::TensorEvaluator, from the same tables
    as `levenberg_marquardt`): the same numbers as ``evaluator.value_and_jacobian`` to
    rounding."""
    nodes, bary, diff, _, counts = _basis_tables(evaluator)
    B, m = s.shape
    k = evaluator.k
    w, Jt = np.empty((B, k)), np.empty((B, m * k))
    _core.evaluate(nodes, bary, diff, counts, _c(evaluator.packed_weights), k, _c(s), w, Jt)
    return w, Jt.reshape(B, m, k).transpose(0, 2, 1)


def _windows(window_bases: Sequence[SlidingLagrangeBasis]) -> Any:
    """The C++ tables of the windows (psom._core.LocalWindows), padded per axis."""
    m = len(window_bases)
    n_max, c_max = max(b.n for b in window_bases), max(b.count for b in window_bases)
    win_nodes = np.zeros((m, c_max, n_max))
    win_bary = np.zeros((m, c_max, n_max))
    win_diff = np.zeros((m, c_max, n_max, n_max))
    win_diff2 = np.zeros((m, c_max, n_max, n_max))  # D^2: the full-Hessian search
    axes = np.full((m, max(b.nodes.size for b in window_bases)), np.inf)
    for v, b in enumerate(window_bases):
        win_nodes[v, :b.count, :b.n] = b.window_nodes
        win_bary[v, :b.count, :b.n] = b.bary_weights
        win_diff[v, :b.count, :b.n, :b.n] = b.derivative_maps[0]
        win_diff2[v, :b.count, :b.n, :b.n] = b.derivative_maps[1]
        axes[v, :b.nodes.size] = b.nodes
    sizes = np.array([b.nodes.size for b in window_bases], dtype=np.int64)
    widths = np.array([b.n for b in window_bases], dtype=np.int64)
    return _core.LocalWindows(win_nodes, win_bary, win_diff, win_diff2, axes, sizes, widths)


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
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-axis nodes, barycentric weights, differentiation matrices D and D^2, padded."""
    bases = evaluator.g1.bases + evaluator.g2.bases
    n_max = max(b.n for b in bases)
    m = len(bases)
    nodes = np.zeros((m, n_max))
    bary = np.zeros((m, n_max))
    diff = np.zeros((m, n_max, n_max))
    diff2 = np.zeros((m, n_max, n_max))
    for v, b in enumerate(bases):
        nodes[v, :b.n], bary[v, :b.n] = b.nodes, b.bary_weights
        diff[v, :b.n, :b.n] = b.derivative_maps[0]
        diff2[v, :b.n, :b.n] = b.derivative_maps[1]
    counts = np.array([b.n for b in bases], dtype=np.int64)
    return nodes, bary, diff, diff2, counts

