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
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import _validation as check
from .search import Completion, SearchOptions, searched_components

if TYPE_CHECKING:
    from .manifold import PSOM

__all__ = ["complete_with_restarts", "solutions"]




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
        Per query the lowest-cost trial; ``iterations`` counts all trials, and
        ``converged`` is False where no trial reached ``restart_tol``.

    Examples
    --------
    The S-curve of Fig. 6.1: from the nearest node w3 the search is trapped.

    >>> from psom import PSOM
    >>> curve = PSOM([[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]])
    >>> float(curve.complete([0.7, np.nan]).cost) > 1e-3
    True
    >>> r = curve.complete([0.7, np.nan], restarts=3)
    >>> bool(r.converged), float(r.cost) < 1e-12
    (True, True)
    """
    restarts, tol = check.restart_options(restarts, restart_tol)
    first = model._search(X, P, start, opts, False)
    todo = np.flatnonzero(first.cost > tol)
    if restarts == 0 or todo.size == 0:
        return first.single() if single else first
    seq, valid = _restart_sequence(model, X[todo], P[todo],
                                   None if start is None else start[todo], opts, restarts)
    best = first  # the better trials overwrite its queries in place
    for k in range(seq.shape[1]):
        run = valid[:, k] & (best.cost[todo] > tol)
        if not run.any():
            break
        idx = todo[run]
        trial = model._search(X[idx], P[idx], seq[run, k], opts, False)
        merged = Completion.lowest_cost([best[idx], trial])
        merged.iterations = best.iterations[idx] + trial.iterations
        best.assign(idx, merged)
    best.converged &= best.cost <= tol
    return best.single() if single else best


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
    found = [model._ranked_starts(X, P, 0, opts) if start is None else np.asarray(start)]
    for r in range(ranks):
        if r or start is not None:
            found.append(model._ranked_starts(X, P, r, opts))
        if opts.border_shift:
            found.append(model._ranked_starts(X, P, r, plain))
    cand = np.stack(found, axis=1)  # (B, C, m), column 0 = the first trial's start
    tol = 1e-9 * model.node_spans
    B, C, m = cand.shape
    fresh = np.empty((B, C), dtype=bool)
    earlier = np.tril(np.ones((C, C), dtype=bool), k=-1)
    step = max(1, 2 ** 22 // (C * C * m))  # bounds the (chunk, C, C, m) comparison
    for lo in range(0, B, step):
        c = cand[lo:lo + step]
        same = np.all(np.abs(c[:, :, None, :] - c[:, None, :, :]) <= tol, axis=3)
        fresh[lo:lo + step] = ~np.any(same & earlier, axis=2)  # unlike every earlier one
    fresh[:, 0] = False
    order = np.argsort(~fresh, axis=1, kind="stable")[:, :restarts]
    seq = np.take_along_axis(cand, order[:, :, None], axis=1)
    return seq, np.take_along_axis(fresh, order, axis=1)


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
              weights: ArrayLike | None = None, *, max_solutions: int | None = None,
              tol: float = 1e-6, starts: int = 64, merge_tol: float = 1e-3,
              **options: Any) -> Any:
    """All distinct compatible solutions s* of each query (Sect. 6.1, Fig. 6.1b).

    Parameters
    ----------
    model : PSOM or LocalPSOM
    x : array_like, shape (d,) or (B, d), or mapping
        Queries, NaN = unknown (as for [`psom.PSOM.complete`][]).
    weights : array_like, optional
        Metric diagonal, as for [`psom.PSOM.complete`][].
    max_solutions : int, optional
        Keep at most this many (lowest cost first); None keeps all.
    tol : float
        A search result is a solution when its cost E(s*) <= tol.
    starts : int
        Start points per query: the nodes and the midpoints between neighbouring
        nodes whose manifold points lie nearest to the query (in its metric).
    merge_tol : float
        Solutions whose s* differ by less than this fraction of every axis span are
        one solution (the lowest-cost one is kept).
    **options
        Fields of [`psom.search.SearchOptions`][].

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
    X, P, single = model._query(x, weights)
    opts = SearchOptions(**options).validate()
    if max_solutions is not None:
        max_solutions = check.integer(max_solutions, "max_solutions", minimum=1)
    tol = check.real_number(tol, "tol", minimum=0)
    starts = check.integer(starts, "starts", minimum=1)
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
    run = model._search(np.repeat(X, S, axis=0), np.repeat(P, S, axis=0), s0, opts, False)
    cost = run.cost.reshape(B, S)
    order = np.argsort(np.where(cost <= tol, cost, np.inf), axis=1, kind="stable")
    rows = np.arange(B)[:, None] * S + order  # flat run indices, best first
    ok = np.take_along_axis(cost, order, axis=1) <= tol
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
