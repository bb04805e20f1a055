"""The Local-PSOM (Sect. 6.3): each query completes on an n'^m sub-grid of the lattice.

The sub-grid of a query is a window of n' consecutive nodes per axis. It is
chosen around the node a* whose reference vector is nearest to the input (the
"primary start node"), and the search runs on the low-degree PSOM of that window
only, so a completion costs the same for any lattice size; only the nearest-node
look-up grows with the number of nodes (`psom._search.ranked_nodes`, the core's
ranking: ties to the lower node index, as in every other start of a search).

Window selection (per axis, ``selection``):

* ``"centred"`` (odd n', Fig. 6.4a): the window is centred on a* for the search;
  when s* lies nearer another node, the window moves one node towards it and the
  search continues, until the window is centred on the node nearest s* (the window
  ``model(s)`` uses at s*, so that ``w`` is always ``model(s*)``); the mapping jumps
  where the nearest node changes. Where two windows send s* to each other (a target
  in the jump) the last round's s* is answered on its own window, and the residual
  there decides its status.
* ``"shift"`` (even n', Fig. 6.3d): the window is centred on the node interval
  that holds s*; when s* ends outside that interval the window moves one node
  towards it and the search continues from s* (clipped into the new window),
  until the window holds s*; the mapping is continuous.
* ``"lower"`` / ``"upper"`` (odd n', Fig. 6.4b/c): as "shift", but the odd window
  has two centre intervals; s* is kept in the upper one ("lower": the window
  reaches one node further below s*) or in the lower one ("upper"). Both are
  continuous, with selection changes on the node lines, and mirror each other.

The search runs in psom's C++ core (psom::LocalSearch in ``cpp/include/psom/local.hpp``,
through `psom._compiled.local_search`): each query on its own window, with the
Levenberg-Marquardt rule of the plain PSOM's search (Gauss-Newton or the full Hessian),
the window re-selected at s* and the walk continued, every rule above written once there.
Evaluating the model (``model(s)``, `jacobian`, `hessian`) gathers the weights of each
point's window into a (B, n'^m, k) stack, evaluated with the per-query 1-D bases of
`psom._basis.SlidingLagrangeBasis`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _validation as check
from ._basis import SlidingLagrangeBasis
from .errors import NodeSetError
from ._evaluation import multi_indices
from ._manifold import PSOM
from ._compiled import local_evaluate, local_search
from ._search import Completion, SearchOptions, ranked_nodes, searched_components

__all__ = ["LocalPSOM", "SELECTIONS"]

#: Window selection rules, see the module docstring.
SELECTIONS = ("auto", "centred", "shift", "lower", "upper")


class LocalPSOM(PSOM):
    """A PSOM that completes each query on the n'^m sub-grid around its nearest node.

    Parameters
    ----------
    weights : array_like, shape (n_1, ..., n_m, d)
        Reference vectors of the whole lattice.
    nodes : None, "equidistant", "chebyshev" or sequence of m arrays, optional
        Node positions per axis, as for [`psom.PSOM`][].
    subgrid : int or sequence of m int
        Sub-grid size n' per axis, 2 <= n' <= n.
    selection : {"auto", "centred", "shift", "lower", "upper"}
        Window selection rule (module docstring). "auto": "centred" for odd n',
        "shift" for even n'.
    names : sequence of d str, optional
    domain : array_like, shape (m, 2), optional
        Working range per axis, as for [`psom.PSOM`][].

    Examples
    --------
    A 3-of-7 Local-PSOM of a parabola, used inversely:

    >>> f = lambda q: q ** 2
    >>> model = LocalPSOM.from_function(f, [(0.0, 3.0)], [7], subgrid=3)
    >>> round(float(model.complete([np.nan, 4.0]).x[0]), 6)
    2.0
    """

    def __init__(self, weights: ArrayLike, nodes: str | Sequence[ArrayLike] | None = None, *,
                 subgrid: int | Sequence[int] = 3, selection: str = "auto",
                 names: Sequence[str] | None = None, domain: ArrayLike | None = None) -> None:
        super().__init__(weights, nodes, names=names, domain=domain)
        self.subgrid = _check_subgrid(subgrid, self.shape)
        self.selection = _check_selection(selection, self.subgrid)
        self._window_bases = [SlidingLagrangeBasis(a, w) for a, w in zip(self.nodes, self.subgrid)]
        self._strides = np.array([int(np.prod(self.shape[v + 1:])) for v in range(self.m)],
                                 dtype=np.intp)
        local = np.stack(np.meshgrid(*[np.arange(w) for w in self.subgrid], indexing="ij"),
                         axis=-1).reshape(-1, self.m)
        #: flat lattice offsets of the sub-grid nodes from the window's first node, C order
        self._window_offsets = local @ self._strides

    @classmethod
    def from_function(cls, f: Callable[[np.ndarray], np.ndarray],
                      ranges: ArrayLike, shape: Sequence[int], *,
                      subgrid: int | Sequence[int] = 3, selection: str = "auto",
                      spacing: str = "equidistant",
                      names: Sequence[str] | None = None) -> LocalPSOM:
        """Sample ``f`` on a grid (see [`psom.PSOM.from_function`][]) and wrap it as a Local-PSOM.

        Examples
        --------
        >>> LocalPSOM.from_function(np.sin, [(0.0, 3.0)], [5], subgrid=2).subgrid
        (2,)
        """
        base = PSOM.from_function(f, ranges, shape, spacing=spacing, names=names)
        return cls(base.weights, base.nodes, subgrid=subgrid, selection=selection,
                   names=base.names, domain=base.domain)

    @property
    def config(self) -> dict:
        """Constructor keywords beyond weights, nodes and names (to rebuild a variant)."""
        return {**super().config, "subgrid": self.subgrid, "selection": self.selection}

    # ------------------------------------------------------------------ windows
    def _windows_from_nodes(self, index: np.ndarray) -> np.ndarray:
        """Window starts (B, m) of sub-grids centred on the node multi-indices ``index`` (B, m)."""
        width = np.array(self.subgrid)
        starts = index - (width - 1) // 2
        return np.clip(starts, 0, np.array(self.shape) - width)

    def _windows_from_s(self, s: np.ndarray) -> np.ndarray:
        """Window starts (B, m) that the selection rule assigns to parameter points s (B, m)."""
        starts = np.empty(s.shape, dtype=np.intp)
        for v, (axis, w) in enumerate(zip(self.nodes, self.subgrid)):
            n = axis.size
            if self.selection == "centred":
                j = np.clip(np.searchsorted(axis, s[:, v]), 1, n - 1)
                nearest = j - (s[:, v] - axis[j - 1] < axis[j] - s[:, v])
                start = nearest - (w - 1) // 2
            else:
                interval = np.clip(np.searchsorted(axis, s[:, v], side="right") - 1, 0, n - 2)
                below = {"shift": w // 2 - 1, "lower": (w - 1) // 2, "upper": (w - 3) // 2}
                start = interval - below[self.selection]
            starts[:, v] = np.clip(start, 0, n - w)
        return starts

    def _window_box(self, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First and last node positions (B, m) of the windows with the given starts."""
        lo = np.stack([a[starts[:, v]] for v, a in enumerate(self.nodes)], axis=1)
        hi = np.stack([a[starts[:, v] + w - 1] for v, (a, w) in
                       enumerate(zip(self.nodes, self.subgrid))], axis=1)
        return lo, hi

    def _nearest_nodes(self, Xin: np.ndarray, Pin: np.ndarray, inputs: np.ndarray,
                       rank: int = 0) -> np.ndarray:
        """Flat index (B,) of the rank-th nearest reference vector in the weighted input metric."""
        index, _ = ranked_nodes(self.flat_weights[:, inputs], Xin, Pin, rank + 1)
        return index[:, rank]

    def _node_coordinates(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        index = np.stack(np.unravel_index(flat, self.shape), axis=1)
        s = np.stack([a[i] for a, i in zip(self.nodes, index.T)], axis=1)
        return s, index

    def ranked_starts(self, X: np.ndarray, P: np.ndarray, rank: int,
                      opts: SearchOptions) -> np.ndarray:
        """Multi-start hook: the rank-th nearest node itself (the window is centred on it)."""
        inputs = searched_components(P)
        flat = self._nearest_nodes(np.nan_to_num(X[:, inputs]), P[:, inputs], inputs, rank)
        return self._node_coordinates(flat)[0]

    def _error(self, pts: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """sigma (B, len(cols)) at pts (B, m): `PSOM.error`'s estimate on the window each
        point selects (the window ``model(s)`` is evaluated on), tabulated per window."""
        from ._error_bars import window_sigma, window_table

        state = self._state
        if state.truncation is None:  # once per weight set (replaced with the weights)
            state.truncation = window_table(self.nodes, state.weights, self.subgrid,
                                            self.parameter_components)
        return window_sigma(state.truncation, pts, self._windows_from_s(pts), cols)

    def _jacobian_at(self, s: np.ndarray) -> np.ndarray:
        """dw/ds (B, d, m) at s (B, m) on the window each point selects (the one `_error`
        reads its sigma on), every query in one compiled call."""
        return local_evaluate(self.flat_weights, self._window_bases, self._window_offsets,
                              self._strides, s, self._windows_from_s(s))[1]

    def basis_at(self, s: np.ndarray) -> tuple[Any, np.ndarray]:
        """The window nodes that s (m,) selects and their basis values: model(s) is
        H @ flat_weights[nodes]."""
        start = self._windows_from_s(s[None, :])[0]
        h = np.ones(1)
        for v, basis in enumerate(self._window_bases):
            h = np.multiply.outer(h, basis(s[v:v + 1], start[v:v + 1], 0)[0][0]).ravel()
        return start @ self._strides + self._window_offsets, h

    def ranked_start_table(self, X: np.ndarray, P: np.ndarray, ranks: int,
                           opts: SearchOptions) -> np.ndarray:
        """``ranked_starts`` of ranks 0 to ``ranks`` - 1, (B, ranks, m), from one ranking."""
        inputs = searched_components(P)
        index, _ = ranked_nodes(self.flat_weights[:, inputs], np.nan_to_num(X[:, inputs]),
                                P[:, inputs], ranks)
        B = index.shape[0]
        return self._node_coordinates(index.ravel())[0].reshape(B, ranks, self.m)

    # ------------------------------------------------------------------ evaluation
    # the window evaluator stands in for a ManifoldEvaluator wherever LocalPSOM evaluates
    def _evaluator(self,  # type: ignore[override]
                   columns: Sequence[int] | np.ndarray) -> _LocalEvaluator:
        key = tuple(int(c) for c in columns)
        ev = self._evaluators.get(key)
        if ev is None:
            if len(self._evaluators) > 64:
                self._evaluators.clear()
            ev = self._evaluators[key] = _LocalEvaluator(self, key)
        return ev

    def search(self, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
               opts: SearchOptions, single: bool) -> Completion:
        """Batched search on per-query windows; the windows are re-selected at s* and the
        search continues until they hold it (every rule), so that the answer lies on the
        manifold ``model(s)`` defines: w(s*) is always ``model(s*)``."""
        inputs = searched_components(P)
        Xin, Pin = np.nan_to_num(X[:, inputs]), P[:, inputs]
        if start is None:
            s, index = self._node_coordinates(self._nearest_nodes(Xin, Pin, inputs))
            windows = self._windows_from_nodes(index)
        else:
            s = np.array(start, dtype=float)
            windows = self._windows_from_s(s)
        spans = self._upper - self._lower
        lower, upper = self.search_box(opts)
        # A window move is followed by a new search; the window walks at most across the grid.
        rounds = max(self.shape) + 1
        # the one rule in C++ (psom::LocalSearch::search): the walk, and w(s*) with its
        # cost on the window s* selects, every query in one call
        s, _, cost, its, conv, w = local_search(
            self.flat_weights[:, inputs], self.flat_weights, self._window_bases,
            self._window_offsets, self._strides, self.selection, rounds, Xin, Pin, s, windows,
            spans, lower, upper, opts, self.metric_weights[inputs])
        result = self._result(X, P, s, cost, its, conv, w, opts, False, (lower, upper))
        result.error = self._answer_error(result, P)
        return result.single() if single else result


class _LocalEvaluator:
    """w(s) and derivatives of selected components on per-query windows.

    Without explicit window starts each point uses the window its own location
    selects (so ``model(s)`` is the piecewise-polynomial L-PSOM manifold).
    """

    def __init__(self, model: LocalPSOM, columns: Sequence[int] | np.ndarray) -> None:
        self.columns = np.asarray(columns, dtype=np.intp)
        self.k = self.columns.size
        self.m = model.m
        self.flat_weights = np.ascontiguousarray(model.flat_weights[:, self.columns])
        self._bases = model._window_bases
        self._strides = model._strides
        self._offsets = model._window_offsets
        self._select = model._windows_from_s
        self._size = self._offsets.size

    def _contract(self, s: np.ndarray, starts: np.ndarray | None, order: int) -> np.ndarray:
        """(B, C, k): every derivative multi-index up to ``order`` (as ``multi_indices``)."""
        B, m = s.shape
        if starts is None:
            starts = self._select(s)
        combos = multi_indices(m, order)
        counts = np.array([[combo.count(v) for v in range(m)] for combo in combos])
        C = len(combos)
        U: Any = None
        for v, basis in enumerate(self._bases):
            factor = basis(s[:, v], starts[:, v], order)[counts[:, v]]  # (C, B, n'_v)
            shape = (B, C) + (1,) * v + (basis.n,) + (1,) * (m - 1 - v)
            factor = factor.transpose(1, 0, 2).reshape(shape)
            U = factor if U is None else U * factor
        first = starts @ self._strides
        Wb = self.flat_weights[first[:, None] + self._offsets[None, :]]  # (B, n'^m, k)
        return np.matmul(U.reshape(B, C, self._size), Wb)

    def value(self, s: np.ndarray, starts: np.ndarray | None = None) -> np.ndarray:
        """w(s): (B, m) -> (B, k)."""
        return self._contract(s, starts, 0)[:, 0, :]

    def value_and_jacobian(self, s: np.ndarray,
                           starts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """w(s) (B, k) and dw/ds (B, k, m)."""
        out = self._contract(s, starts, 1)
        return out[:, 0, :], out[:, 1:, :].transpose(0, 2, 1)

    def value_jacobian_hessian(self, s: np.ndarray, starts: np.ndarray | None = None
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w(s) (B, k), Jacobian (B, k, m) and Hessian (B, k, m, m)."""
        out = self._contract(s, starts, 2)
        m = self.m
        pos = {combo: c for c, combo in enumerate(multi_indices(m, 2))}
        H = np.empty((s.shape[0], self.k, m, m))
        for u in range(m):
            for v in range(u, m):
                H[:, :, u, v] = H[:, :, v, u] = out[:, pos[(u, v)], :]
        return out[:, 0, :], out[:, 1:m + 1, :].transpose(0, 2, 1), H


def _check_subgrid(subgrid: int | Sequence[int], shape: tuple[int, ...]) -> tuple[int, ...]:
    items = [subgrid] if np.ndim(subgrid) == 0 else list(np.ravel(subgrid))
    if np.ndim(subgrid) > 1 or len(items) not in (1, len(shape)):
        raise NodeSetError(f"subgrid must be an int or {len(shape)} ints, got {subgrid!r}")
    sizes = [check.integer(w, "subgrid") for w in items]
    out = tuple(sizes * len(shape) if len(sizes) == 1 else sizes)
    for v, (w, n) in enumerate(zip(out, shape)):
        if not 2 <= w <= n:
            raise NodeSetError(f"subgrid size {w} on axis {v} must lie in [2, {n}] "
                               f"(the lattice has {n} nodes there)")
    return out


def _check_selection(selection: str, subgrid: tuple[int, ...]) -> str:
    check.choice(selection, "selection", SELECTIONS)
    odd = {w % 2 == 1 for w in subgrid}
    if selection == "auto":
        if len(odd) > 1:
            raise NodeSetError(f"subgrid {subgrid} mixes odd and even sizes; 'auto' needs "
                               "one parity (give equal parities or choose a rule)")
        return "centred" if odd.pop() else "shift"
    if selection == "shift" and True in odd:
        raise NodeSetError(f"selection 'shift' needs even subgrid sizes, got {subgrid}; odd "
                           "sizes use 'centred', 'lower' or 'upper'")
    if selection != "shift" and False in odd:
        raise NodeSetError(f"selection {selection!r} needs odd subgrid sizes, got {subgrid}; "
                           "even sizes use 'shift'")
    return selection
