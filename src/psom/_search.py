"""Best-match search: batched Levenberg-Marquardt minimisation of Eq. 4.10.

E(s) = 1/2 sum_k p_k (x_k - w_k(s))^2 is minimised for B queries at once, each
with its own metric p, damping lambda and convergence state (Eq. 4.13: lambda
starts at 1e-2, is divided by 10 after a successful step and multiplied by 10
after a failed one). Converged queries leave the working set, so late
iterations cost only what the slow queries need.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from . import _validation as check
from ._completion import Completion, SearchResult, Status
from ._options import check_keywords, renamed_metric
from .errors import OptionError
from ._evaluation import ManifoldEvaluator
from ._rules import (COST_ROUNDING, DAMPING_FLOOR, DOMAIN_TOLERANCE, EXACT_START, LAMBDA_FACTOR,
                    LAMBDA_MAX, LAMBDA_MIN, border_shifts, distance_scale, free_axes, held_axes,
                    metric_scale, residuals)

__all__ = ["Completion", "SearchOptions", "SearchResult", "Status", "assess", "border_shifts",
           "compiled_engine", "compiled_module", "levenberg_marquardt", "pinned_at_bounds",
           "ranked_nodes", "ranked_start_table", "renamed_metric", "searched_components",
           "split_batch", "start_points", "worker_count"]


class SearchedEvaluator(Protocol):
    """What the NumPy search needs of the searched components' evaluator: a
    `psom._evaluation.ManifoldEvaluator`, or LocalPSOM's window evaluator."""

    def value(self, s: np.ndarray) -> np.ndarray: ...

    def value_and_jacobian(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def value_jacobian_hessian(self,
                               s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


#: Largest ``max_iter``: far beyond any search's need, and a count the compiled engine's
#: int64 loop holds (2 ** 64 would overflow there).
MAX_ITERATIONS = 10 ** 9


@dataclass
class SearchOptions:
    """Options of the best-match search (all have defaults that suit the book's tasks).

    Attributes
    ----------
    max_iter : int
        Largest number of LM trial steps per query.
    xtol : float
        Convergence when an accepted step moves every axis by less than
        ``xtol`` times that axis' node span.
    ftol : float
        Convergence when an accepted step lowers the cost by less than ``ftol`` times it.
    lambda0 : float
        Initial Levenberg-Marquardt damping (Eq. 4.13: divided by 10 after a step that
        lowers the cost, multiplied by 10 after one that does not). The damping term is
        lambda times the diagonal of the Hessian (Marquardt's scaling) rather than the
        book's lambda times the identity, so that the search does not depend on the units
        of the parameter axes.
    hessian : {"gauss-newton", "full"}
        Gauss-Newton approximation J^T P J, or the full Hessian of Eq. 4.28.
    margin : float or None
        s may leave the domain (``PSOM.domain``, the sampled ranges) by this fraction of each
        axis' span (None: unbounded). Beyond the sampled ranges a polynomial manifold can
        fold back and match a target with a wrong branch, so the box is kept tight.
    bounds : ndarray, shape (m, 2), or None
        Hard limits of the search per parameter axis (e.g. joint limits), intersected with
        the margin box; ``complete(..., bounds=...)`` also takes ``{name: (lo, hi)}`` naming
        parameter components (``PSOM.parameter_components``).
    residual_tol : float
        A stopped search whose residual sqrt(E(s*) / sum_k p_k span_k^2) exceeds this is
        ``Status.NEAREST``, not a match. The residual is a fraction of the components'
        spans (with the default metric of Eq. 8.3 the RMS relative mismatch over sqrt(2)).
        The default is set by measurement on Table 8.2 (3^6 Puma PSOMs, 1000 in-range
        poses, 9 of 15 components given): in-range residuals reach 0.012 (bounded
        nodes; 0.0117 Chebyshev), the same targets with positions moved 3x out of reach
        stay above 0.030 (l_z = 200 mm; 0.087 at l_z = 0); 0.02 lies between
        (``psom reproduce table-8.2`` prints both).
    border_shift : bool
        Shift a start node lying on the lattice border inward (Eq. 5.2).
    chunk_size : int
        Size of the working set: queries stream through this many slots (keeps the
        per-iteration arrays in cache).
    workers : int
        Threads that share a batch of at least ``2 * chunk_size`` queries; -1 (the
        default): one per CPU core this process may use. Pass 1 where the caller
        parallelises itself (one completion per process or thread, Dask). Both engines
        release the GIL (NumPy in its array work, the compiled engine throughout); with
        threadpoolctl installed, BLAS is kept single-threaded inside each worker. Results
        depend on ``workers`` and on the batch around a query by rounding only (both
        engines evaluate several queries with one matrix product, whose rounding may
        depend on its shape); the same batch with the same ``workers`` gives the same
        bits every time.
    engine : {"auto", "numpy", "compiled"}
        "compiled" runs each query's whole search in psom's C++ core (`psom._compiled`,
        built when the package is installed; many times faster); "numpy" is the batched
        NumPy implementation in this module. "auto" picks "compiled" where it applies (a
        plain PSOM with either ``hessian``, a LocalPSOM with Gauss-Newton). The two agree
        to rounding: same steps, same convergence decisions.
    retries : int
        A query of `psom.PSOM.complete` that ends ``NEAREST`` is searched again from the
        next ``retries`` start points of its restart sequence (the next nodes in distance
        rank, Sect. 6.1; only those queries, each until one start matches), and the
        lowest-cost search is kept: ``NEAREST`` then means "no match from
        ``Completion.starts`` start points", at most ``1 + retries``. 0 reports the search
        from the nearest node alone. Prepared mappings (`psom.PSOM.mapping`) do not retry.
    """

    max_iter: int = 50
    xtol: float = 1e-4
    ftol: float = 1e-10
    lambda0: float = 1e-2
    hessian: str = "gauss-newton"
    margin: float | None = 0.1
    bounds: np.ndarray | None = None
    residual_tol: float = 0.02
    border_shift: bool = True
    chunk_size: int = 1024
    workers: int = -1
    engine: str = "auto"
    retries: int = 3

    @classmethod
    def check_keywords(cls, options: dict[str, Any],
                       caller: Callable[..., Any] | None = None) -> None:
        """Refuse keywords of ``caller``'s ``**options`` that name no field: a
        `psom.errors.OptionError` naming the closest valid option (a field or a parameter
        of ``caller``)."""
        check_keywords(options, _OPTION_NAMES, caller)

    @classmethod
    def from_keywords(cls, options: dict[str, Any],
                      caller: Callable[..., Any] | None = None) -> SearchOptions:
        """Validated options from the ``**options`` of ``caller`` (unknown names refused as
        by `check_keywords`)."""
        check_keywords(options, _OPTION_NAMES, caller)
        return cls(**options).validate()

    def validate(self) -> SearchOptions:
        """Check every field (raising `psom.errors.OptionError`) and return self, normalised."""
        self.hessian = check.choice(self.hessian, "hessian", ("gauss-newton", "full"))
        self.engine = check.choice(self.engine, "engine", ("auto", "numpy", "compiled"))
        self.max_iter = check.integer(self.max_iter, "max_iter", minimum=1,
                                      maximum=MAX_ITERATIONS)
        for name in ("xtol", "ftol", "lambda0", "residual_tol"):
            setattr(self, name, check.real_number(getattr(self, name), name, positive=True))
        if self.margin is not None:
            self.margin = check.real_number(self.margin, "margin", minimum=0)
        if self.bounds is not None:
            if isinstance(self.bounds, Mapping):
                raise OptionError("SearchOptions(bounds=...) takes an (m, 2) array; a mapping "
                                  "{name: (lo, hi)} needs the model's names: pass it to "
                                  "complete, solutions, adapt or model.search_options")
            b = check.real_array(self.bounds, "bounds")
            if b.ndim != 2 or b.shape[1] != 2 or np.any(np.isnan(b)) or np.any(b[:, 0] > b[:, 1]):
                raise OptionError("bounds must be an (m, 2) array of (lo, hi) with lo <= hi, no "
                                  f"NaN (use -inf / inf for no limit), got {self.bounds!r}")
            self.bounds = np.array(b)  # one parsed array: every engine reads the same
        self.border_shift = check.boolean(self.border_shift, "border_shift")
        self.chunk_size = check.integer(self.chunk_size, "chunk_size", minimum=1)
        self.workers = check.integer(self.workers, "workers", minimum=1, allowed=(-1,))
        self.retries = check.integer(self.retries, "retries", minimum=0)
        return self


# the fields of SearchOptions: the names **options accepts
_OPTION_NAMES = frozenset(f.name for f in fields(SearchOptions))

def searched_components(P: np.ndarray) -> np.ndarray:
    """Indices of the components that some query gives with positive weight: the columns
    the search reads (the others have weight 0 in every query)."""
    return (P > 0).any(axis=0).nonzero()[0]


def pinned_at_bounds(s: np.ndarray, J: np.ndarray, r: np.ndarray, p: np.ndarray,
                     lower: np.ndarray, upper: np.ndarray, xtol: float) -> np.ndarray:
    """Which searches a face of the search box stopped: the cost still falls beyond it.

    A query is pinned where s* lies on a face and the Gauss-Newton step along that axis
    alone, -g_v / A_vv with g = -J^T P r and A = J^T P J, points out of the box by more
    than the step tolerance: without the face the search would have gone on.

    Parameters
    ----------
    s : ndarray, shape (B, m)
    J : ndarray, shape (B, k, m)
        Jacobian of the searched components at s.
    r, p : ndarray, shape (B, k)
        Residual x - w(s) and metric weights of the searched components.
    lower, upper : ndarray, shape (m,)
        The search box.
    xtol : float
        Step tolerance as a fraction of the box span (the search's own stopping rule).
    """
    Jp = J * p[:, :, None]
    descent = np.einsum("bkm,bk->bm", Jp, r)  # -dE/ds
    curvature = np.einsum("bkm,bkm->bm", Jp, J)
    with np.errstate(divide="ignore", invalid="ignore"):
        step = descent / curvature
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    reach = xtol * span
    at_lower = (s <= lower) & (step < -reach)
    at_upper = (s >= upper) & (step > reach)
    return np.any(at_lower | at_upper, axis=1)


def assess(s: np.ndarray, cost: np.ndarray, converged: np.ndarray, p: np.ndarray,
           reference: np.ndarray, domain: np.ndarray, residual_tol: float,
           pinned: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The residual, status and extrapolation flag of finished searches (one rule for all).

    Parameters
    ----------
    s : ndarray, shape (B, m)
        Best-match parameters.
    cost : ndarray, shape (B,)
        E(s*).
    converged : ndarray of bool, shape (B,)
        Whether a stopping rule fired.
    p : ndarray, shape (B, d)
        Metric weights (0 for the components not given).
    reference : ndarray, shape (d,)
        The model's default metric (span^-2 per component, Eq. 8.3): the residual is
        measured in fractions of the component spans ([`psom._rules.residuals`][]).
    domain : ndarray, shape (m, 2)
        The model's working range.
    residual_tol : float
    pinned : ndarray of bool, shape (B,), optional
        Searches stopped by a face of the search box (`pinned_at_bounds`): their
        answer is the nearest point inside the box, not a match.

    Returns
    -------
    residual : (B,), status : (B,) int8 of `Status`, extrapolated : (B,) bool
    """
    residual = residuals(cost, p, reference)
    tol = DOMAIN_TOLERANCE * (domain[:, 1] - domain[:, 0])
    extrapolated = np.any((s < domain[:, 0] - tol) | (s > domain[:, 1] + tol), axis=1)
    status = np.where(extrapolated, Status.EXTRAPOLATED, Status.MATCHED).astype(np.int8)
    status[~(residual <= residual_tol)] = Status.NEAREST
    if pinned is not None:
        status[pinned] = Status.NEAREST
    status[~converged | ~np.isfinite(cost) | ~np.all(np.isfinite(s), axis=1)] = \
        Status.NOT_CONVERGED
    return residual, status, extrapolated


def start_points(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                 axes: tuple[np.ndarray, ...] | list[np.ndarray], *,
                 border_shift: bool = True, rank: int = 0, engine: str = "numpy") -> np.ndarray:
    """Start locations: the node nearest in the weighted metric (Eq. 4.7), shifted inward.

    Parameters
    ----------
    node_weights : ndarray, shape (N, k)
        Reference vectors restricted to the searched components, lattice in C order.
    x, p : ndarray, shape (B, k)
        Query values and metric weights of those components (NaN-free).
    axes : sequence of m node arrays
    border_shift : bool
        Apply Eq. 5.2: a start node on the lattice border moves inward by
        `border_shifts`. A query that matches its start node exactly is not shifted.
    rank : int
        0 for the nearest node, 1 for the second nearest, and so on (multi-start).
    engine : {"numpy", "auto", "compiled"}
        Passed to `ranked_nodes`.

    Returns
    -------
    ndarray, shape (B, m)
    """
    index, dist = ranked_nodes(node_weights, x, p, rank + 1, engine=engine)
    return _shifted_starts(index[:, rank], dist[:, rank], x, p, axes, border_shift)


def ranked_start_table(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                       axes: tuple[np.ndarray, ...] | list[np.ndarray], ranks: int, *,
                       border_shift: bool = True, engine: str = "numpy") -> np.ndarray:
    """`start_points` of ranks 0 to ``ranks`` - 1 at once, shape (B, ranks, m): one node
    ranking instead of one per rank (the long restart sequences of `psom.multistart`)."""
    index, dist = ranked_nodes(node_weights, x, p, ranks, engine=engine)
    return np.stack([_shifted_starts(index[:, r], dist[:, r], x, p, axes, border_shift)
                     for r in range(ranks)], axis=1)


def _shifted_starts(best: np.ndarray, dist: np.ndarray, x: np.ndarray, p: np.ndarray,
                    axes: tuple[np.ndarray, ...] | list[np.ndarray],
                    border_shift: bool) -> np.ndarray:
    """The parameter points of the nodes ``best`` (B,), shifted inward by Eq. 5.2 unless
    their weighted squared distance ``dist`` says they match their query exactly."""
    # A query that matches a node exactly starts there: shifting it would only cost iterations.
    f = distance_scale(x, p)[:, None]
    exact = dist[:, None] / f / f <= EXACT_START * np.sum(p / f / f * x * x, axis=1,
                                                          keepdims=True)
    exact = exact[:, 0]
    shape = tuple(a.size for a in axes)
    lattice_index = np.unravel_index(best, shape)
    s0 = np.stack([a[i] for a, i in zip(axes, lattice_index)], axis=1)
    if border_shift:
        for v, (a, i) in enumerate(zip(axes, lattice_index)):
            low, high = border_shifts(a)
            s0[(i == 0) & ~exact, v] += low
            s0[(i == a.size - 1) & ~exact, v] -= high
    return s0


def ranked_nodes(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray, count: int, *,
                 engine: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``count`` nodes nearest to each query in the weighted metric (Eq. 4.7).

    Parameters
    ----------
    node_weights : ndarray, shape (N, k)
    x, p : ndarray, shape (B, k)
    count : int
    engine : {"numpy", "auto", "compiled"}
        As in [`SearchOptions`][psom.SearchOptions]: the compiled ranking sums the distances
        directly and ranks equally distant nodes by index; the NumPy one breaks exact ties by
        roundoff.

    Returns
    -------
    index : ndarray of int, shape (B, count)
        Node indices, nearest first.
    dist : ndarray, shape (B, count)
        Their weighted squared distances.

    Notes
    -----
    For large batches sharing one metric (the usual case) the nodes are scaled by
    sqrt(p) once and a k-d tree answers the queries; small batches and per-query
    metrics use a dense (B, N) distance table from two GEMMs.
    """
    N = node_weights.shape[0]
    if not 1 <= count <= N:
        raise ValueError(f"count must be between 1 and the number of nodes {N}, got {count}")
    f = distance_scale(x, p)
    far = f != 1.0
    if far.any():
        return _rank_far_targets(node_weights, x, p, count, engine, far, f)
    compiled = _compiled_module(engine)
    if compiled is not None:
        return compiled.ranked_nodes(node_weights, x, p, count)
    if x.shape[0] * N > 50_000 and np.all(p == p[:1]):
        from scipy.spatial import cKDTree  # here: scipy.spatial costs import psom 0.2 s

        root = np.sqrt(p[0])
        tree = cKDTree(node_weights * root)
        dist, index = tree.query(x * root, k=count)
        B = x.shape[0]
        return index.reshape(B, count), dist.reshape(B, count) ** 2
    # sum_k p_bk (x_bk - w_ak)^2 up to the per-query constant sum_k p_bk x_bk^2
    dist = (p * x) @ (-2.0 * node_weights.T)
    dist += p @ (node_weights * node_weights).T
    if count == 1:
        index = np.argmin(dist, axis=1)[:, None]
    else:
        part = np.argpartition(dist, count - 1, axis=1)[:, :count]
        order = np.argsort(np.take_along_axis(dist, part, axis=1), axis=1)
        index = np.take_along_axis(part, order, axis=1)
    nearest = np.take_along_axis(dist, index, axis=1) + np.sum(p * x * x, axis=1)[:, None]
    return index, np.maximum(nearest, 0.0)


def _rank_far_targets(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray, count: int,
                      engine: str, far: np.ndarray,
                      f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`ranked_nodes` for a batch with targets whose squared distances overflow.

    Those (rare) queries are ranked in both engines alike: distances summed directly in
    the metric p / f^2 ([`psom._rules.distance_scale`][]), equal ones in index order.
    """
    index = np.empty((x.shape[0], count), dtype=np.intp)
    dist = np.empty((x.shape[0], count))
    if not far.all():
        index[~far], dist[~far] = ranked_nodes(node_weights, x[~far], p[~far], count,
                                               engine=engine)
    pf = (p[far] / f[far, None] / f[far, None])[:, None, :]
    r = x[far][:, None, :] - node_weights[None]
    table = np.sum(pf * r * r, axis=2)
    order = np.argsort(table, axis=1, kind="stable")[:, :count]
    index[far] = order
    with np.errstate(over="ignore"):
        dist[far] = np.take_along_axis(table, order, axis=1) * f[far, None] * f[far, None]
    return index, dist


def levenberg_marquardt(evaluator: SearchedEvaluator, x: np.ndarray, p: np.ndarray,
                        s0: np.ndarray, spans: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray, options: SearchOptions,
                        output: ManifoldEvaluator | None = None,
                        reference: np.ndarray | None = None) -> SearchResult:
    """Minimise E(s) for a batch of queries.

    Queries stream through a working set of ``options.chunk_size`` slots: a query
    that converges (or exhausts ``max_iter``) leaves, and the next waiting query takes
    its slot. Every iteration is therefore one evaluation of a full working set, and
    a few slow queries never cost a run of nearly empty iterations.

    Parameters
    ----------
    evaluator : ManifoldEvaluator
        Evaluates the k searched components.
    x, p : ndarray, shape (B, k)
        Targets and metric weights of the searched components.
    s0 : ndarray, shape (B, m)
        Start points.
    spans, lower, upper : ndarray, shape (m,)
        Node span per axis (for the step tolerance) and the box s is kept in.
    output : ManifoldEvaluator, optional
        Components to evaluate at s* once the search ends (they must include the
        searched ones).
    reference : ndarray, shape (k,), optional
        The model's default metric of the searched components: each query's metric is
        divided by the power of two [`psom._rules.metric_scale`][] before the search (so
        that no decision depends on the metric's scale) and the cost multiplied back.
        Default: the largest weight of each query.

    Returns
    -------
    SearchResult
        s (B, m), cost (B,), iterations (B,) int, converged (B,) bool, and w
        (B, len(output.columns)) w(s*) in the output components (None without
        ``output``). A query whose cost is not finite at its start stops there, not
        converged.
    """
    scale = metric_scale(p, np.ones(p.shape[1]) if reference is None else reference)
    p = p / scale[:, None]
    compiled = compiled_engine(evaluator, options)
    engine = _numpy_search if compiled is None else compiled.levenberg_marquardt
    result = engine(evaluator, x, p, s0, spans, lower, upper, options, output)
    return result._replace(cost=result.cost * scale)


def _numpy_search(evaluator: SearchedEvaluator, x: np.ndarray, p: np.ndarray, s0: np.ndarray,
                  spans: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                  options: SearchOptions, output: ManifoldEvaluator | None) -> SearchResult:
    """The batched NumPy engine behind `levenberg_marquardt`."""
    B, m = s0.shape
    full = options.hessian == "full"
    out = _Results(np.clip(s0, lower, upper))
    ws = _WorkingSet(x, p, out, min(B, options.chunk_size), options.lambda0)
    eye = np.eye(m)
    while ws.size:
        stepping = np.isfinite(ws.cost)  # False in slots just (re)filled
        trial = ws.s.copy()
        if stepping.any():
            at = ws.s[stepping]
            trial[stepping] = np.clip(
                at + _lm_step(ws.A[stepping], ws.g[stepping], ws.lam[stepping], eye, at, lower,
                              upper), lower, upper)
            # A lightly damped step that moves less than xtol: take it, and leave its
            # Jacobian unevaluated; only the cost there is computed, after the loop, in one
            # cheap value-only pass (saves about one full evaluation per query).
            settled = stepping & (np.max(np.abs(trial - ws.s) / spans, axis=1) < options.xtol)
            settled &= ws.lam <= options.lambda0
            if settled.any():
                out.converged[ws.q[settled]] = True
                out.final_step[ws.q[settled]] = trial[settled] - ws.s[settled]
                trial = ws.replace(settled, trial)
                if not ws.size:
                    break
                stepping = np.isfinite(ws.cost)
        w_t, J_t, H_t = _derivatives(evaluator, trial, full)
        r_t = ws.x - w_t
        with np.errstate(over="ignore", invalid="ignore"):
            cost_t = 0.5 * np.sum(ws.p * r_t * r_t, axis=1)
        ws.iterations += stepping
        ok = cost_t < ws.cost
        # a start whose cost overflows: nothing to descend from, the query stops there
        blown = ~stepping & ~np.isfinite(cost_t)
        if blown.any():
            ws.s[blown], ws.cost[blown] = trial[blown], cost_t[blown]
        A_t, g_t = _normal_equations(J_t, H_t, r_t, ws.p)
        moved = np.max(np.abs(trial - ws.s) / spans, axis=1)
        with np.errstate(invalid="ignore"):
            gain = ws.cost - cost_t
        if ok.all():
            ws.A, ws.g, ws.s, ws.cost = A_t, g_t, trial, cost_t
        else:
            ws.A[ok], ws.g[ok], ws.s[ok], ws.cost[ok] = A_t[ok], g_t[ok], trial[ok], cost_t[ok]
        stepped_ok = ok & stepping
        ws.lam = np.where(stepped_ok, np.maximum(ws.lam / LAMBDA_FACTOR, LAMBDA_MIN),
                          np.where(ok, ws.lam, ws.lam * LAMBDA_FACTOR))
        done = (ws.cost <= ws.exact) & ~blown
        done |= stepped_ok & ((moved < options.xtol) | (gain <= options.ftol * cost_t))
        # A failed step can only keep failing once the damping has turned it into a
        # vanishing gradient step: a minimum to working precision.
        done |= ~ok & (ws.lam > LAMBDA_MAX)
        out.converged[ws.q[done]] = True
        done |= (ws.iterations >= options.max_iter) | blown
        if done.any():
            ws.replace(done)
    _take_final_steps(evaluator, x, p, out, options.chunk_size)
    w = None
    if output is not None:
        w = np.empty((B, output.k))
        for lo in range(0, B, options.chunk_size):
            w[lo:lo + options.chunk_size] = output.value(out.s[lo:lo + options.chunk_size])
    return SearchResult(out.s, out.cost, out.iterations, out.converged, w)


def split_batch(B: int, workers: int, part: Callable[[int, int], None]) -> None:
    """Call ``part(lo, hi)`` on ``workers`` contiguous slices of range(B), each in its own
    thread (for work that releases the GIL, as the compiled loops do), or once on all of
    it for a batch of fewer than two queries per worker."""
    if workers <= 1 or B < 2 * workers:
        part(0, B)
        return
    bounds = np.linspace(0, B, workers + 1).astype(int)
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(lambda i: part(int(bounds[i]), int(bounds[i + 1])), range(workers)))


def worker_count(workers: int, batch: int | None = None) -> int:
    """Threads for ``SearchOptions.workers``: -1 is every CPU core this process may use.

    Never more than those cores (a thread beyond them only adds start-up and switching;
    ``workers=10**6`` must not start a million threads), nor, given the ``batch`` size,
    more than one per two queries (`split_batch`'s rule).
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        cores = os.cpu_count() or 1
    count = cores if workers == -1 else min(int(workers), cores)
    if batch is not None:
        count = min(count, max(1, int(batch) // 2))
    return max(1, count)


def _compiled_module(engine: str) -> ModuleType | None:
    """`psom._compiled` unless ``engine`` is "numpy" or ("auto" and) the compiled core
    (psom._core) is missing, as in a source tree that was never built."""
    if engine == "numpy":
        return None
    try:
        from . import _compiled as compiled
    except ImportError as exc:
        if engine == "compiled":
            raise ImportError("engine='compiled' needs psom's compiled core (psom._core), "
                              "built when the package is installed: pip install .") from exc
        return None
    return compiled


def compiled_module(options: SearchOptions) -> ModuleType | None:
    """`psom._compiled` when the options ask for a compiled search, else None; for searches
    that bring their own evaluation (LocalPSOM, whose C++ window search runs Gauss-Newton
    and the full Hessian alike).

    Raises ImportError when ``options.engine == "compiled"`` and the compiled core is
    missing.
    """
    return _compiled_module(options.engine)


def compiled_engine(evaluator: object, options: SearchOptions) -> ModuleType | None:
    """The `psom._compiled` module when it should run this search, else None.

    Raises ImportError or ValueError when ``options.engine == "compiled"`` cannot be met.
    """
    compiled = _compiled_module(options.engine)
    if compiled is None:
        return None
    if compiled.supports(evaluator, options):
        return compiled
    if options.engine == "compiled":
        raise ValueError(f"the compiled engine does not handle {type(evaluator).__name__} "
                         "searches; use engine='numpy' or 'auto'")
    return None


class _Results:
    """Per-query outcome of the search, written as queries leave the working set."""

    def __init__(self, s0: np.ndarray) -> None:
        B, m = s0.shape
        self.s = s0
        self.cost = np.full(B, np.inf)
        self.iterations = np.zeros(B, dtype=np.intp)
        self.converged = np.zeros(B, dtype=bool)
        self.final_step = np.zeros((B, m))


class _WorkingSet:
    """The queries under search, one slot each, with their LM state held contiguously.

    Keeping the state in slots (instead of indexing full-batch arrays every iteration)
    means an iteration touches only the working set; finished queries are swapped out
    for waiting ones in `replace`.
    """

    _STATE = ("q", "x", "p", "exact", "s", "cost", "lam", "A", "g", "iterations")

    def __init__(self, x: np.ndarray, p: np.ndarray, results: _Results, capacity: int,
                 lambda0: float) -> None:
        self._x, self._p, self._out, self._lambda0 = x, p, results, float(lambda0)
        with np.errstate(over="ignore"):  # cost at rounding level
            self._exact = COST_ROUNDING * np.sum(p * x * x, axis=1)
        self._next = capacity
        m = results.s.shape[1]
        self.q = np.arange(capacity)
        self.x, self.p = x[:capacity].copy(), p[:capacity].copy()
        self.exact = self._exact[:capacity].copy()
        self.s = results.s[:capacity].copy()
        self.cost = np.full(capacity, np.inf)  # a fresh query accepts its start point
        self.lam = np.full(capacity, self._lambda0)
        self.A = np.zeros((capacity, m, m))
        self.g = np.zeros((capacity, m))
        self.iterations = np.zeros(capacity, dtype=np.intp)

    @property
    def size(self) -> int:
        return self.q.size

    def replace(self, leaving: np.ndarray,
                trial: np.ndarray | None = None) -> np.ndarray | None:
        """Record the queries in the ``leaving`` slots and refill them with waiting ones.

        Slots that find no waiting query are dropped. ``trial`` (points about to be
        evaluated) is returned rearranged the same way, refilled slots at their start.
        """
        out, q = self._out, self.q[leaving]
        out.s[q], out.cost[q] = self.s[leaving], self.cost[leaving]
        out.iterations[q] = self.iterations[leaving]
        slots = np.flatnonzero(leaving)
        new = np.arange(self._next, min(self._x.shape[0], self._next + slots.size))
        self._next += new.size
        fill, drop = slots[:new.size], slots[new.size:]
        if fill.size:
            self.q[fill] = new
            self.x[fill], self.p[fill] = self._x[new], self._p[new]
            self.exact[fill], self.s[fill] = self._exact[new], out.s[new]
            self.cost[fill], self.lam[fill], self.iterations[fill] = np.inf, self._lambda0, 0
            self.A[fill], self.g[fill] = 0.0, 0.0
            if trial is not None:
                trial[fill] = out.s[new]
        if drop.size:
            keep = np.ones(self.q.size, dtype=bool)
            keep[drop] = False
            for name in self._STATE:
                setattr(self, name, getattr(self, name)[keep])
            if trial is not None:
                trial = trial[keep]
        return trial


def _take_final_steps(evaluator: SearchedEvaluator, x: np.ndarray, p: np.ndarray, out: _Results,
                      chunk_size: int) -> None:
    """Apply the unevaluated last steps where they do not raise the cost (in place)."""
    idx = np.flatnonzero(np.any(out.final_step != 0.0, axis=1))
    for lo in range(0, idx.size, chunk_size):
        i = idx[lo:lo + chunk_size]
        trial = out.s[i] + out.final_step[i]
        r = x[i] - evaluator.value(trial)
        new_cost = 0.5 * np.sum(p[i] * r * r, axis=1)
        better = new_cost <= out.cost[i]
        out.s[i[better]] = trial[better]
        out.cost[i[better]] = new_cost[better]


def _lm_step(A: np.ndarray, g: np.ndarray, lam: np.ndarray, eye: np.ndarray, s: np.ndarray,
             lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Solve (A + lambda max(|diag A|, floor)) delta = g for a stack of queries (Eq. 4.13).

    An axis that lies on a face of the search box and whose step points out of it is held
    on the face ([`psom._rules.held_axes`][]): the step is solved again without it.
    """
    delta = _damped_solve(A, g, lam, eye)
    held = held_axes(s, delta, lower, upper)
    again = np.flatnonzero(held.any(axis=1))
    if again.size:
        h = held[again]
        coupled = (h[:, :, None] | h[:, None, :]) & ~eye.astype(bool)
        A_free = np.where(coupled, 0.0, A[again])
        delta[again] = _damped_solve(A_free, np.where(h, 0.0, g[again]), lam[again], eye)
    return delta


def _damped_solve(A: np.ndarray, g: np.ndarray, lam: np.ndarray, eye: np.ndarray) -> np.ndarray:
    free = free_axes(A)
    if free.any():  # no step along a free axis (psom._rules.FREE_AXIS): decoupled, g_u = 0
        coupled = ~(free[:, :, None] | free[:, None, :]) | eye.astype(bool)
        A, g = np.where(coupled, A, 0.0), np.where(free, 0.0, g)
    diag = np.abs(np.diagonal(A, axis1=1, axis2=2))
    floor = DAMPING_FLOOR * diag.max(axis=1, keepdims=True)
    M = A + (lam[:, None] * np.maximum(diag, floor))[:, :, None] * eye
    try:
        return np.linalg.solve(M, g[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.einsum("buv,bv->bu", np.linalg.pinv(M), g)


def _derivatives(evaluator: SearchedEvaluator, s: np.ndarray,
                 full: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if full:
        return evaluator.value_jacobian_hessian(s)
    w, J = evaluator.value_and_jacobian(s)
    return w, J, None


def _normal_equations(J: np.ndarray, H: np.ndarray | None, r: np.ndarray,
                      p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient-side vector g = J^T P r and the (Gauss-Newton or full) Hessian A of E."""
    Jp = J * p[:, :, None]
    g = np.einsum("bkm,bk->bm", Jp, r)
    A = np.matmul(Jp.transpose(0, 2, 1), J)
    if H is not None:
        A -= np.einsum("bk,bkuv->buv", p * r, H)
    return A, g
