"""The multi-start technique (Sect. 6.1): restarts for trapped queries, and all solutions.

A best-match search from the nearest node can end in a local minimum (the
S-shaped manifold of Fig. 5.10 / 6.1). The cost E(s*) reveals it; the remedy is
to restart from the next node of the distance-ranked node list until the cost is
satisfying or the trials are spent. Only the unsatisfied queries are re-run, as
one batch per trial. A given start point (e.g. the previous s* of a sequence) is
tried first.

Eq. 5.2 moves a start on the lattice border inward, by up to one node spacing, so
on a small grid the shifted border nodes coincide with inner nodes (on the four
nodes of Fig. 6.1 every shifted start is an inner node) and a ranked restart list
of shifted nodes never leaves the trapping basins. The restart sequence of each
query is therefore: for every node in rank order its shifted start, then the node
itself; a start point already tried by that query is skipped, since the search is
deterministic and would end where it ended before.

`solutions` enumerates the distinct compatible solutions of a query by
searching from many start points at once and merging duplicates.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import _validation as check
from ._options import renamed_metric
from ._search import Completion, SearchOptions, Status, searched_components

if TYPE_CHECKING:
    from ._manifold import PSOM

__all__ = ["complete_with_restarts", "retry_nearest", "solutions"]




def complete_with_restarts(model: PSOM, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
                           opts: SearchOptions,
                           single: bool, restarts: int, restart_tol: float) -> Completion:
    """Complete, then restart the queries whose cost stays above ``restart_tol``.

    Parameters
    ----------
    model : PSOM or LocalPSOM
    X, P : ndarray, shape (B, d)
        Validated queries and metric weights.
    start : ndarray, shape (B, m) or None
        Start points tried first; None starts at the nearest node.
    opts : SearchOptions
    single : bool
        Return single-query fields.
    restarts : int
        Extra trials, from the distinct start points of the restart sequence (see
        the module notes): the nearest node unshifted, then the 2nd nearest node
        shifted and unshifted, ... (from the nearest node on when ``start`` was
        given); fewer when the sequence runs out.
    restart_tol : float
        A query is satisfied when its cost E(s*) <= restart_tol.

    Returns
    -------
    Completion
        Per query the lowest-cost trial with that trial's own ``converged`` and ``status``
        (one fate for the answer it reports); ``iterations`` counts all trials and
        ``starts`` the trials run. A query still above ``restart_tol`` after every trial is
        one whose ``cost`` exceeds it.

    Examples
    --------
    The S-curve of Fig. 6.1: from the nearest node w3 the search is trapped.

    >>> from psom import PSOM
    >>> curve = PSOM([[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]])
    >>> float(curve.complete([0.7, np.nan], retries=0).cost) > 1e-3
    True
    >>> r = curve.complete([0.7, np.nan], restarts=3)
    >>> bool(r.converged), float(r.cost) < 1e-12
    (True, True)
    """
    restarts, tol = check.restart_options(restarts, restart_tol)
    first = model.search(X, P, start, opts, False)
    best = _retry(model, X, P, start, opts, first, restarts,
                  lambda trial: trial.cost > tol)
    return best.single() if single else best


def retry_nearest(model: PSOM, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
                  opts: SearchOptions, first: Completion) -> Completion:
    """``first`` with its ``NEAREST`` queries searched again from the next
    ``opts.retries`` starts of their restart sequence (each until one matches); per query
    the lowest-cost search is kept (`SearchOptions.retries`)."""
    return _retry(model, X, P, start, opts, first, opts.retries,
                  lambda trial: trial.status == Status.NEAREST)


def _retry(model: PSOM, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
           opts: SearchOptions, first: Completion, trials: int,
           unsatisfied: Callable[[Completion], np.ndarray]) -> Completion:
    """Search the ``unsatisfied`` queries of ``first`` again from their restart sequence,
    up to ``trials`` further starts each, keeping per query the lowest-cost search."""
    todo = np.flatnonzero(unsatisfied(first))
    if trials == 0 or todo.size == 0:
        return first
    seq, valid = _restart_sequence(model, X[todo], P[todo],
                                   None if start is None else start[todo], opts, trials)
    best = first  # the better trials overwrite its queries in place
    waiting = np.ones(todo.size, dtype=bool)
    for k in range(seq.shape[1]):
        run = valid[:, k] & waiting
        if not run.any():
            break
        idx = todo[run]
        trial = model.search(X[idx], P[idx], seq[run, k], opts, False)
        merged = Completion.lowest_cost([best[idx], trial])
        merged.iterations = best.iterations[idx] + trial.iterations
        merged.starts = best.starts[idx] + 1
        best.assign(idx, merged)
        waiting[run] = unsatisfied(best[idx])
    return best


def _restart_sequence(model: PSOM, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
                      opts: SearchOptions, restarts: int) -> tuple[np.ndarray, np.ndarray]:
    """The next ``restarts`` distinct start points of each query, after its first start.

    Returns
    -------
    seq : ndarray, shape (B, restarts, m)
        Per query, in trial order: for each node in rank order the shifted start
        (Eq. 5.2, when ``opts.border_shift``), then the node itself.
    valid : ndarray of bool, shape (B, restarts)
        False where a query's sequence ran out (fewer distinct start points).
    """
    plain = dataclasses.replace(opts, border_shift=False)
    ranks = min(restarts + 1, int(np.prod(model.shape)))
    if ranks <= 32:  # one ranking per rank, as ever (ties break alike in every batch)
        def ranked(r: int, o: SearchOptions) -> np.ndarray:
            return model.ranked_starts(X, P, r, o)
    else:  # a long sequence: rank the nodes once
        tables = {o.border_shift: model.ranked_start_table(X, P, ranks, o)
                  for o in {opts.border_shift: opts, False: plain}.values()}

        def ranked(r: int, o: SearchOptions) -> np.ndarray:
            return tables[o.border_shift][:, r]
    found = [ranked(0, opts) if start is None else np.asarray(start)]
    for r in range(ranks):
        if r or start is not None:
            found.append(ranked(r, opts))
        if opts.border_shift:
            found.append(ranked(r, plain))
    cand = np.stack(found, axis=1)  # (B, C, m), column 0 = the first trial's start
    fresh = _fresh(cand, 1e-9 * model.node_spans)
    fresh[:, 0] = False
    # a query has at most C - 1 further distinct starts: more restarts are no more trials
    order = np.argsort(~fresh, axis=1, kind="stable")[:, :min(restarts, cand.shape[1] - 1)]
    seq = np.take_along_axis(cand, order[:, :, None], axis=1)
    return seq, np.take_along_axis(fresh, order, axis=1)


def _fresh(cand: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(B, C): whether each candidate start differs (by more than ``tol`` on some axis)
    from every earlier one of its query."""
    B, C, m = cand.shape
    if C > 64:
        # C^2 comparisons would take gigabytes on a large lattice (restarts run up to
        # 2N): sort the starts of each query on a grid of ``tol`` instead, where equal
        # starts lie next to each other, the earliest of them first
        key = np.round(cand / tol)
        keys = [np.broadcast_to(np.arange(C), (B, C))] + [key[:, :, v] for v in
                                                          reversed(range(m))]
        order = np.lexsort(keys, axis=-1)
        ranked = np.take_along_axis(key, order[:, :, None], axis=1)
        repeat = np.zeros((B, C), dtype=bool)
        repeat[:, 1:] = np.all(ranked[:, 1:] == ranked[:, :-1], axis=2)
        fresh = np.empty((B, C), dtype=bool)
        np.put_along_axis(fresh, order, ~repeat, axis=1)
        return fresh
    fresh = np.empty((B, C), dtype=bool)
    earlier = np.tril(np.ones((C, C), dtype=bool), k=-1)
    step = max(1, 2 ** 22 // (C * C * m))  # bounds the (chunk, C, C, m) comparison
    for lo in range(0, B, step):
        c = cand[lo:lo + step]
        same = np.all(np.abs(c[:, :, None, :] - c[:, None, :, :]) <= tol, axis=3)
        fresh[lo:lo + step] = ~np.any(same & earlier, axis=2)  # unlike every earlier one
    return fresh


def _candidate_starts(model: PSOM) -> np.ndarray:
    """The nodes and the midpoints between neighbouring nodes, as (S, m) parameter points."""
    axes = []
    for a in model.nodes:
        fine = np.empty(2 * a.size - 1)
        fine[0::2] = a
        fine[1::2] = 0.5 * (a[:-1] + a[1:])
        axes.append(fine)
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, model.m)


def solutions(model: PSOM, x: ArrayLike | Mapping[str, ArrayLike],
              metric: ArrayLike | None = None, *, max_solutions: int | None = None,
              tol: float | None = None, starts: int = 64, merge_tol: float = 1e-3,
              weights: ArrayLike | None = None, **options: Any) -> Any:
    """All distinct compatible solutions s* of each query (Sect. 6.1, Fig. 6.1b).

    Parameters
    ----------
    model : PSOM or LocalPSOM
    x : array_like, shape (d,) or (B, d), or mapping
        Queries, NaN = unknown (as for [`psom.PSOM.complete`][]).
    metric : array_like, optional
        Metric diagonal, as for [`psom.PSOM.complete`][].
    max_solutions : int, optional
        Keep at most this many (lowest cost first); None keeps all.
    tol : float, optional
        None (the default): a search result is a solution when it matches by the rule of
        `psom.PSOM.complete`, status ``MATCHED`` or ``EXTRAPOLATED`` (converged, residual
        within ``residual_tol``, not stopped by the search box), so that a query
        ``complete`` reports ``MATCHED`` has a solution here too. A number: instead every
        search whose cost E(s*) <= tol (a large ``tol`` lists the local minima of an
        over-specified query, Fig. 5.9).
    starts : int
        Start points per query: the nodes and the midpoints between neighbouring
        nodes whose manifold points lie nearest to the query (in its metric).
    merge_tol : float
        Solutions whose s* differ by less than this fraction of every axis span are
        one solution (the lowest-cost one is kept); a finite number >= 0.
    **options
        Fields of [`psom.SearchOptions`][].
    weights : array_like, optional
        Deprecated name of ``metric``.

    Returns
    -------
    Completion or list of Completion
        For a single query a Completion whose batch holds its distinct solutions
        (possibly none), ordered by cost; for (B, d) input a list of B of them.

    Examples
    --------
    >>> from psom import PSOM
    >>> curve = PSOM([[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]])
    >>> len(curve.solutions([1.5, np.nan]))
    3
    """
    X, P, single = model.query_arrays(x, renamed_metric(metric, weights))
    SearchOptions.check_keywords(options, solutions)
    opts = model.search_options(**options)
    if max_solutions is not None:
        max_solutions = check.integer(max_solutions, "max_solutions", minimum=1)
    limit = None if tol is None else check.real_number(tol, "tol", minimum=0)
    starts = check.integer(starts, "starts", minimum=1)
    merge_tol = check.real_number(merge_tol, "merge_tol", minimum=0)
    B = X.shape[0]
    # a model without a lattice (psom.KernelPSOM) names its own candidates
    starts_of = getattr(model, "candidate_starts", None)
    cand = starts_of() if starts_of is not None else _candidate_starts(model)
    S = min(int(starts), cand.shape[0])
    inputs = searched_components(P)
    w_cand = model(cand, inputs)
    Xin, Pin = np.nan_to_num(X[:, inputs]), P[:, inputs]
    dist = (Pin[:, None, :] * (w_cand[None, :, :] - Xin[:, None, :]) ** 2).sum(axis=2)
    pick = np.argsort(dist, axis=1, kind="stable")[:, :S]  # (B, S)
    s0 = cand[pick].reshape(B * S, model.m)
    run = model.search(np.repeat(X, S, axis=0), np.repeat(P, S, axis=0), s0, opts, False)
    run.names = model.names
    cost = run.cost.reshape(B, S)
    if limit is None:  # the rule of complete: a search that matched
        matched = np.isin(run.status, (Status.MATCHED, Status.EXTRAPOLATED)).reshape(B, S)
    else:
        matched = cost <= limit
    order = np.argsort(np.where(matched, cost, np.inf), axis=1, kind="stable")
    rows = np.arange(B)[:, None] * S + order  # flat run indices, best first
    ok = np.take_along_axis(matched, order, axis=1)
    spans = model.node_spans
    s = run.s[rows]  # (B, S, m)
    close = np.all(np.abs(s[:, :, None, :] - s[:, None, :, :]) < merge_tol * spans, axis=3)
    earlier = np.tril(np.ones((S, S), dtype=bool), k=-1)
    duplicate = np.any(close & earlier & ok[:, None, :], axis=2)
    keep = ok & ~duplicate
    out = []
    for b in range(B):
        idx = rows[b][keep[b]][:max_solutions]
        out.append(run[idx])
    return out[0] if single else out
