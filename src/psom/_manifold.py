"""The PSOM manifold w(s) = sum_a H(a, s) w_a and its associative completion."""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from . import _validation as check
from . import _summary
from ._basis import LagrangeBasis
from .errors import (MetricError, NameMismatchError, NonFiniteError, OptionError, PSOMError,
                     ShapeError)
from ._completion import DeferredError, Status
from ._evaluation import ManifoldEvaluator
from .nodes import chebyshev, equidistant, resolve_nodes
from ._search import (Completion, SearchOptions, assess, compiled_engine,
                     levenberg_marquardt, pinned_at_bounds, ranked_start_table, renamed_metric,
                     searched_components, start_points, worker_count)
from ._typing import Components
from ._utils import single_threaded_blas

if TYPE_CHECKING:
    import os

    from ._compiled import PreparedCompletion
    from ._learning import Adaptation
    from ._mapping import Mapping as PreparedMapping

__all__ = ["PSOM"]

#: The search options of a completion called without any (read only: shared by all).
_DEFAULT_OPTIONS = SearchOptions().validate()
_FLOAT64 = np.dtype(np.float64)


def _option_key(options: dict[str, Any]) -> tuple | None:
    """A hashable key of ``complete``'s keyword options, or None if a value is not hashable.
    Each value's type is part of the key: ``max_iter=True`` must not find the validated
    ``max_iter=1`` (1 == True, and they hash alike)."""
    try:
        key = tuple((name, type(value), value) for name, value in options.items())
        hash(key)
    except TypeError:
        return None
    return key


_STATUSES = tuple(Status)
_ONE_START = np.intp(1)


def _row_completion(row: np.ndarray, d: int, m: int) -> Completion:
    """One query's `Completion` from its compiled result row (x d | s m | w d | cost,
    iterations, converged, extrapolated, residual, status): the fields as
    `Completion.single` gives them (views of the row, NumPy scalars, a `Status`)."""
    t = 2 * d + m
    return Completion(row[:d], row[d:d + m], row[d + m:t], row[t], np.intp(row[t + 1]),
                      row[t + 2] != 0, row[t + 3] != 0, row[t + 4],
                      _STATUSES[int(row[t + 5])], _ONE_START)  # type: ignore[arg-type]


class _SingleQuery:
    """What `PSOM.complete` reuses for one query with these known components and options
    (`PSOM._single`): the snapshot of one weight set, the validated options, the default
    metric P (1, d), the searched components, their prepared completion and the compiled
    runner that reads them out of a d-vector and writes the whole result row."""

    __slots__ = ("view", "opts", "P", "inputs", "prepared", "runner", "calls")

    def __init__(self, view: PSOM, opts: SearchOptions, P: np.ndarray, batch: float) -> None:
        self.view, self.opts, self.P = view, opts, P
        self.inputs = searched_components(P)
        #: quick calls answered; -1 once prepared with the start table
        self.calls = 0 if batch == 1 else -1
        self.prepared = view.compiled_completion(self.inputs, opts, batch)
        self.runner: Any = None if self.prepared is None else _core.MappingRunner(
            self.prepared.core, np.ascontiguousarray(P[0, self.inputs]),
            self.inputs.astype(np.int64), np.arange(self.prepared.width, dtype=np.int64), 1, 1,
            view.d)


def sample_function(f: Callable[[np.ndarray], np.ndarray], ranges: ArrayLike,
                     shape: Sequence[int], spacing: str
                     ) -> tuple[tuple[int, ...], np.ndarray, list[np.ndarray], np.ndarray,
                                np.ndarray]:
    """``from_function``'s checks and samples (`PSOM` and `KernelPSOM` alike): the checked
    shape and ranges, the nodes per axis, the (N, m) lattice points in C order and f's
    (N, k) values there."""
    shape = check.lattice_shape(shape)
    ranges = check.real_array(ranges, "ranges")
    if ranges.shape != (len(shape), 2):
        raise ShapeError(f"ranges must have shape ({len(shape)}, 2) for shape {shape}, "
                         f"got {ranges.shape}")
    make = {"equidistant": equidistant, "chebyshev": chebyshev}[
        check.choice(spacing, "spacing", ("equidistant", "chebyshev"))]
    if not callable(f):
        raise OptionError(f"f must be a callable, got {type(f).__name__}")
    # meshgrid and stack hold two copies of the (N, m) grid at once
    check.check_memory(2 * 8.0 * np.prod(shape, dtype=float) * len(shape),
                       "the parameter grid of from_function")
    axes = [make(n, lo, hi) for n, (lo, hi) in zip(shape, ranges)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(shape))
    values = check.real_array(f(grid), "the values returned by f")
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] != grid.shape[0]:
        raise ShapeError(f"f returned an array of shape {values.shape} for "
                         f"{grid.shape[0]} parameter points; expected one row per point, "
                         f"shape ({grid.shape[0]}, k) or ({grid.shape[0]},)")
    return shape, ranges, axes, grid, values


def check_domain(domain: ArrayLike | None, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The (m, 2) working range, read-only; default the node box."""
    if domain is None:
        box = np.stack([lower, upper], axis=1)
    else:
        box = np.array(check.real_array(domain, "domain"))
        if box.shape != (lower.size, 2):
            raise ShapeError(f"domain must have shape ({lower.size}, 2), one (lo, hi) per axis, "
                             f"got shape {box.shape}")
        with np.errstate(over="ignore"):
            span = box[:, 1] - box[:, 0]
        if not np.all(np.isfinite(span)) or np.any(span <= 0):
            raise ShapeError(f"domain must hold finite (lo, hi) pairs with lo < hi and a finite "
                             f"span, got "
                             f"{box.tolist()}")
    box.setflags(write=False)
    return box


def _finite(values: np.ndarray, points: np.ndarray, domain: np.ndarray, what: str) -> np.ndarray:
    """``values`` (one row per point), or NonFiniteError naming the first point where the
    polynomial overflowed (far outside the domain float64 holds it there)."""
    bad = ~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)
    if bad.any():
        b = int(np.argmax(bad))
        raise NonFiniteError(f"{what} is not finite at {int(bad.sum())} of {bad.size} points "
                             f"(first: s = {points[b].tolist()}): the polynomial overflows "
                             f"float64 so far outside the domain {domain.tolist()}")
    return values


class _WeightState:
    """Reference vectors and what derives from them, replaced as a whole (never mutated)."""

    __slots__ = ("weights", "flat", "metric_weights", "evaluators", "prepared", "truncation",
                 "singles")

    def __init__(self, W: np.ndarray, d: int) -> None:
        W.setflags(write=False)
        self.weights = W
        self.flat = W.reshape(-1, d)
        self.evaluators: dict[tuple[int, ...], ManifoldEvaluator] = {}
        #: PreparedCompletion per component set and options (PSOM.compiled_completion)
        self.prepared: dict[tuple, object] = {}
        #: _SingleQuery per known-component mask and options (PSOM._single)
        self.singles: dict[tuple, Any] = {}
        #: the error bars' tables (psom._error_bars.truncation_table), built on first use
        self.truncation: Any = None
        with np.errstate(over="ignore"):  # unrepresentable spans are refused by _set_weights
            span = self.flat.max(axis=0) - self.flat.min(axis=0)
            self.metric_weights = np.where(span > 0,
                                           1.0 / np.where(span > 0, span, 1.0) ** 2, 1.0)
        self.metric_weights.setflags(write=False)


class PSOM:
    """A Parameterized Self-Organizing Map over a rectangular node lattice.

    Parameters
    ----------
    weights : array_like, shape (n_1, ..., n_m, d)
        One reference vector w_a in the d-dimensional embedding space per node.
    nodes : None, "equidistant", "chebyshev" or sequence of m arrays, optional
        Node positions per axis (see [`psom.nodes.resolve_nodes`][]); None means
        equidistant on [-1, 1].
    names : sequence of d str, optional
        Component names, for [`complete`][psom.PSOM.complete] with mappings and
        [`mapping`][psom.PSOM.mapping].
    domain : array_like, shape (m, 2), optional
        The working range of each parameter axis, (lo, hi): where the model is meant to
        answer. Queries whose best match lies outside it are reported
        ``Status.EXTRAPOLATED``, and the search box is the domain widened by
        ``SearchOptions.margin``. Default: the node box (first to last node per axis);
        [`from_function`][psom.PSOM.from_function] uses its sampling ``ranges``.

    Attributes
    ----------
    m : int
        Dimension of the parameter manifold S.
    d : int
        Dimension of the embedding space X.
    shape : tuple of int
        Lattice shape (n_1, ..., n_m).
    nodes : tuple of ndarray
        The node axes.
    weights : ndarray, shape (n_1, ..., n_m, d)
    names : tuple of str or None
    domain : ndarray, shape (m, 2)
        Read-only working range per axis.
    parameter_components : tuple of m (int or None)
        For each axis the component whose reference values are that axis' node coordinates
        (the parameter itself, as in every [`from_function`][psom.PSOM.from_function]
        model), or None.
    metadata : dict
        Free-form JSON-serialisable facts about the model (what it was built from, units),
        empty by default; `psom.save` stores it and `psom.load` restores it.

    Notes
    -----
    **Protocol and subclass hooks.** What `psom.multistart`, `psom.modulation`,
    `psom._learning`, the T-PSOMs (`psom.TBox`), the topology measures, `psom.Mapping` and
    `psom.tasks` need from a model is this public protocol; none of them touches a private
    member, so a subclass (`LocalPSOM`, `KernelPSOM`) that keeps it works with all of them.

    - [`query_arrays(x, metric)`][psom.PSOM.query_arrays] ``-> (X, P, single)``:
      validated (B, d) queries and metric diagonal;
    - [`search(X, P, start, options, single)`][psom.PSOM.search]
      ``-> Completion``: one search from the given (or the default) starts, every status
      assessed (hook: `LocalPSOM` and `KernelPSOM` search by their own manifold);
    - [`ranked_starts(X, P, rank, options)`][psom.PSOM.ranked_starts] and
      [`ranked_start_table(X, P, ranks, options)`][psom.PSOM.ranked_start_table]:
      start points at the rank-th nearest node (hooks);
    - [`check_starts(s0, batch)`][psom.PSOM.check_starts]: validated user
      start points as (B, m);
    - [`basis_at(s)`][psom.PSOM.basis_at]: the nodes w(s) depends on and their
      basis values (hook: a Local-PSOM's window);
    - [`snapshot()`][psom.PSOM.snapshot]: a view that keeps the current weights
      (one call, one weight set);
    - [`set_weights(W)`][psom.PSOM.set_weights] under
      [`update_lock`][psom.PSOM.update_lock]: install new reference vectors;
    - [`component_indices(components)`][psom.PSOM.component_indices]: indices
      from names or indices (one component: `component_index`);
    - [`config`][psom.PSOM.config]: the constructor keywords beyond weights,
      nodes and names, so ``type(model)(W, model.nodes, names=..., **model.config)``
      rebuilds a variant (hook: a subclass adds its own).

    The read-only `flat_weights`, `node_box`, `node_spans`, `bases`, `metric_weights`,
    `search_box` and `compiled_completion` give the rest. The evaluators (``_evaluator``)
    stay private: a subclass overrides them, no other module calls them.

    Examples
    --------
    A 3-node PSOM of the parabola x2 = x1^2, used in both directions:

    >>> model = PSOM([[-1.0, 1.0], [0.0, 0.0], [1.0, 1.0]], names=["x1", "x2"])
    >>> round(float(model.complete({"x1": 0.5}).x[1]), 6)
    0.25
    """

    def __init__(self, weights: ArrayLike, nodes: str | Sequence[ArrayLike] | None = None, *,
                 names: Sequence[str] | None = None, domain: ArrayLike | None = None) -> None:
        W = check.real_array(weights, "weights", budget="the reference vectors (weights)")
        if W.ndim < 2 or W.shape[-1] < 1:
            raise ShapeError(f"weights must have shape (n_1, ..., n_m, d) with m >= 1 and "
                             f"d >= 1, got shape {W.shape}")
        if W.ndim - 1 > check.MAX_AXES:
            raise ShapeError(f"weights have {W.ndim - 1} lattice axes; a PSOM has at most "
                             f"{check.MAX_AXES}")
        check.check_memory(8.0 * W.size, "the reference vectors (weights)")
        self.shape = W.shape[:-1]
        self.m = len(self.shape)
        self.d = W.shape[-1]
        self.nodes = resolve_nodes(nodes, self.shape)
        self.names = check.names(names, "names", self.d)
        self._bases = [LagrangeBasis(a) for a in self.nodes]
        self._lower = np.array([a[0] for a in self.nodes])
        self._upper = np.array([a[-1] for a in self.nodes])
        self.domain = check_domain(domain, self._lower, self._upper)
        self._update_lock = threading.RLock()
        self.metadata: dict = {}
        self.set_weights(W)
        self.parameter_components = self._find_parameter_components()

    @property
    def config(self) -> dict:
        """Constructor keywords beyond weights, nodes and names: ``type(model)(W,
        model.nodes, names=model.names, **model.config)`` rebuilds a variant of the model
        on other weights (`psom.modulation` adds components that way)."""
        return {"domain": self.domain}

    def _find_parameter_components(self) -> tuple[int | None, ...]:
        """Per axis the first component equal to the node coordinate of every node, or None."""
        # one component and one broadcast axis at a time: the node grid or an (N, d)
        # comparison would cost a fraction of the weights again (persistence.load's peak)
        found = []
        for v, axis in enumerate(self.nodes):
            coordinate = np.broadcast_to(axis.reshape((-1,) + (1,) * (self.m - 1 - v)),
                                         self.shape)
            found.append(next((k for k in range(self.d)
                               if np.array_equal(self.weights[..., k], coordinate)), None))
        return tuple(found)

    def set_weights(self, W: np.ndarray) -> None:
        """Install new reference vectors (same shape) and drop everything derived from the old ones.

        Learning rules call this instead of writing into ``weights``, which is read-only so
        that cached evaluators can never go stale. The weights and everything derived from
        them (the evaluator cache, the default metric) form one immutable state that is
        swapped in one assignment, so a concurrent completion sees the old or the new
        weights, never a mix; read-modify-write updates hold `update_lock`.
        """
        W = np.array(check.real_array(W, "weights"), dtype=float)
        if hasattr(self, "_state") and W.shape != self.weights.shape:
            raise ShapeError(f"new weights must have shape {self.weights.shape}, got {W.shape}")
        # min and max propagate NaN and show infinity, without a temporary of W's size
        if W.size and not (np.isfinite(W.min()) and np.isfinite(W.max())):
            raise NonFiniteError("weights hold NaN or infinity; every reference vector must be "
                                 "finite")
        state = _WeightState(W, self.d)
        if not np.all(np.isfinite(state.metric_weights) & (state.metric_weights > 0)):
            k = int(np.argmax(~np.isfinite(state.metric_weights) | (state.metric_weights <= 0)))
            lo, hi = float(state.flat[:, k].min()), float(state.flat[:, k].max())
            raise NonFiniteError(
                f"weights: component {k} spans {lo!r} to {hi!r}; its default metric weight "
                "1 / span^2 (Eq. 8.3) is not representable in float64, nor are the residuals "
                "measured in its span: rescale the component (spans from about 1e-150 to "
                "1e150)")
        self._state = state

    @property
    def weights(self) -> np.ndarray:
        """Reference vectors, shape (n_1, ..., n_m, d), read-only."""
        return self._state.weights

    @property
    def metric_weights(self) -> np.ndarray:
        """Default metric p_k = (max_a w_ka - min_a w_ka)^-2 (Eq. 8.3); 1 for constant ones."""
        return self._state.metric_weights

    @property
    def flat_weights(self) -> np.ndarray:
        """The reference vectors as an (N, d) read-only array, lattice in C order."""
        return self._state.flat

    @property
    def node_box(self) -> np.ndarray:
        """(m, 2) read-only array: the first and last node of each axis."""
        box = np.stack([self._lower, self._upper], axis=1)
        box.setflags(write=False)
        return box

    @property
    def bases(self) -> list[LagrangeBasis]:
        """The 1-D Lagrange bases of the axes (`psom.LagrangeBasis`), a new list."""
        return list(self._bases)

    @property
    def node_spans(self) -> np.ndarray:
        """Last minus first node per axis, (m,): the unit of the step tolerance ``xtol``."""
        return self._upper - self._lower

    @property
    def _evaluators(self) -> dict:
        return self._state.evaluators

    @property
    def _prepared(self) -> dict:
        return self._state.prepared

    @property
    def update_lock(self) -> threading.RLock:
        """The re-entrant lock that read-modify-write updates of the weights hold (read
        ``weights``, compute, `set_weights`), so concurrent adaptations apply one after
        another; completions need not hold it (they run on a `snapshot`)."""
        return self._update_lock

    def snapshot(self) -> PSOM:
        """A view of this model that keeps its current weights while the model's change.

        A completion runs on a snapshot, so every evaluator, start table and node ranking
        of one call comes from one set of weights even while another thread adapts;
        `set_weights` on the view changes the view only (`psom._learning` tries new
        weights that way).
        """
        view = object.__new__(type(self))
        view.__dict__.update(self.__dict__)
        return view

    def __getstate__(self) -> dict:
        # the lock is not state (copy and the pickling that scikit-learn's clone checks use)
        return {k: v for k, v in self.__dict__.items() if k != "_update_lock"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._update_lock = threading.RLock()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_function(cls, f: Callable[[np.ndarray], np.ndarray],
                      ranges: ArrayLike, shape: Sequence[int], *,
                      spacing: str = "equidistant", names: Sequence[str] | None = None) -> PSOM:
        """Build a PSOM by active sampling of ``f`` on a parameter grid.

        Parameters
        ----------
        f : callable
            Maps an (N, m) array of parameter values to an (N, k) array.
        ranges : sequence of m (lo, hi) pairs
            Working interval of each parameter.
        shape : sequence of m int
            Samples per axis.
        spacing : {"equidistant", "chebyshev"}
            Equidistant samples including the borders, or the Chebyshev zeros of
            T_n scaled to each range (Sect. 6.4, 8.2). The nodes are the sample
            positions, so the parameters themselves are the first m components.
        names : sequence of m + k str, optional

        Returns
        -------
        PSOM
            With d = m + k: components [parameters, f(parameters)].

        Examples
        --------
        >>> model = PSOM.from_function(lambda q: q ** 2, [(0.0, 2.0)], [3])
        >>> model.weights[:, 1]
        array([0., 1., 4.])
        """
        shape, ranges, axes, grid, values = sample_function(f, ranges, shape, spacing)
        W = np.concatenate([grid, values], axis=1).reshape(shape + (-1,))
        return cls(W, axes, names=names, domain=ranges)

    # ------------------------------------------------------------------ evaluation
    def _evaluator(self, columns: Sequence[int] | np.ndarray) -> ManifoldEvaluator:
        key = tuple(int(c) for c in columns)
        ev = self._evaluators.get(key)
        if ev is None:
            if len(self._evaluators) > 64:
                self._evaluators.clear()
            ev = self._evaluators[key] = ManifoldEvaluator(self._bases, self.weights, key)
        return ev

    def component_indices(self, components: Components) -> np.ndarray:
        """The indices (k,) of ``components``: one or a sequence of names or indices, each
        checked as by `component_index`; None: all d components."""
        if components is None:
            return np.arange(self.d)
        items: list[Any] = [components] if isinstance(components, str) or np.ndim(components) == 0 \
            else list(np.asarray(components, dtype=object).ravel())
        return np.array([self.component_index(c) for c in items], dtype=np.intp)

    def component_index(self, c: int | str | np.integer) -> int:
        """The index of component ``c``, given by its name or its index (checked).

        Examples
        --------
        >>> model = PSOM.from_function(lambda q: 2 * q, [(0.0, 1.0)], [3], names=["q", "y"])
        >>> model.component_index("y"), model.component_index(0)
        (1, 0)
        """
        if isinstance(c, str):
            if self.names is None or c not in self.names:
                raise NameMismatchError(f"unknown component name {c!r}; known: {self.names}")
            return self.names.index(c)
        return check.integer(c, "component index", minimum=0, maximum=self.d - 1)

    def _points(self, s: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
        s = check.real_array(s, "parameter points s")
        if s.ndim == 0 or s.shape[-1] != self.m:
            raise ShapeError(f"parameter points must have shape (..., {self.m}), got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise NonFiniteError("parameter points hold NaN or infinity")
        return s.reshape(-1, self.m), s.shape[:-1]

    def __call__(self, s: ArrayLike, components: Components = None) -> np.ndarray:
        """w(s): ``s`` (..., m) to (..., k) for the requested components (all d by default)."""
        pts, lead = self._points(s)
        cols = self.component_indices(components)
        if pts.shape[0] == 0 or cols.size == 0:
            return np.zeros(lead + (cols.size,))
        with np.errstate(over="ignore", invalid="ignore"):  # refused below, with the reason
            out = self._evaluator(cols).value(pts)
        return _finite(out, pts, self.domain, "w(s)").reshape(lead + (cols.size,))

    def jacobian(self, s: ArrayLike, components: Components = None) -> np.ndarray:
        """dw/ds: ``s`` of shape (..., m) to (..., k, m)."""
        pts, lead = self._points(s)
        cols = self.component_indices(components)
        if pts.shape[0] == 0 or cols.size == 0:
            return np.zeros(lead + (cols.size, self.m))
        with np.errstate(over="ignore", invalid="ignore"):
            J = self._evaluator(cols).value_and_jacobian(pts)[1]
        return _finite(J, pts, self.domain, "dw/ds").reshape(lead + (cols.size, self.m))

    def hessian(self, s: ArrayLike, components: Components = None) -> np.ndarray:
        """d^2 w / ds ds: ``s`` of shape (..., m) to (..., k, m, m)."""
        pts, lead = self._points(s)
        cols = self.component_indices(components)
        if pts.shape[0] == 0 or cols.size == 0:
            return np.zeros(lead + (cols.size, self.m, self.m))
        with np.errstate(over="ignore", invalid="ignore"):
            H = self._evaluator(cols).value_jacobian_hessian(pts)[2]
        return _finite(H, pts, self.domain, "d^2 w / ds ds").reshape(
            lead + (cols.size, self.m, self.m))

    def error(self, s: ArrayLike, components: Components = None) -> np.ndarray:
        """One standard deviation of w(s) per component, in data units: ``s`` (..., m) to
        (..., k).

        The estimated interpolation error of the lattice: per axis, the first Chebyshev
        coefficient the nodes cannot hold, predicted from the decay of those they do
        (``psom._error_bars``), shaped by the node polynomial prod_j (s_v - a_j), so
        that it vanishes at the nodes and grows between them and beyond the node box.
        Parameter components are exact: 0. It estimates the truncation error of a
        smooth map sampled without noise; docs/error-bars.md shows how well it is
        calibrated.

        Examples
        --------
        >>> model = PSOM.from_function(np.exp, [(0.0, 1.0)], [4])
        >>> at_node, between = model.error([[1 / 3], [0.5]])[:, 1]
        >>> float(at_node), bool(between > abs(float(model([0.5])[1]) - np.exp(0.5)) / 3)
        (0.0, True)
        """
        pts, lead = self._points(s)
        cols = self.component_indices(components)
        return self._error(pts, cols).reshape(lead + (cols.size,))

    def _error(self, pts: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """sigma (B, len(cols)) at pts (B, m): the internal form of `error`."""
        from . import _error_bars

        state = self._state
        if state.truncation is None:  # once per weight set (replaced with the weights)
            state.truncation = _error_bars.truncation_table(self.nodes, state.weights,
                                                            self.parameter_components)
        return _error_bars.truncation_sigma(state.truncation, pts, cols)

    def _answer_error(self, result: Completion, P: np.ndarray) -> Any:
        """One standard deviation per component of each answer (B, d): 0 for the given
        components, the forward error bar carried into s* by the implicit function
        theorem for the completed ones (`psom._error_bars.answer_error`)."""
        def compute() -> np.ndarray:  # when read (Completion.error): the snapshot's weights
            from ._error_bars import answer_error

            s = np.ascontiguousarray(np.atleast_2d(result.s), dtype=float)
            J = self._jacobian_at(s)  # (B, d, m)
            return answer_error(self._error(s, np.arange(self.d)), J, P)

        return DeferredError(compute)

    def _jacobian_at(self, s: np.ndarray) -> np.ndarray:
        """dw/ds (B, d, m) of every component at s (B, m), for the error bars: a lattice
        manifold's in one compiled call (the NumPy evaluator's basis products cost 4-5x
        the completion itself per query); a subclass's own evaluator otherwise."""
        ev = self._evaluator(np.arange(self.d))
        if type(ev) is ManifoldEvaluator:
            from ._compiled import tensor_evaluate

            return tensor_evaluate(ev, s)[1]
        return ev.value_and_jacobian(s)[1]

    def answer_error(self, result: Completion, metric: ArrayLike) -> np.ndarray:
        """The error bars of the answers ``result`` found under ``metric`` (B, d): one
        standard deviation per component (B, d), what ``Completion.error`` holds (0 for
        the given components, weight > 0; the implicit function theorem for the others).
        For callers that run a prepared completion themselves (`psom.Mapping`)."""
        if not isinstance(result, Completion):
            raise OptionError(f"result must be a psom.Completion, got "
                              f"{type(result).__name__}")
        P = check.real_array(metric, "metric")
        if P.shape != (len(result), self.d):
            raise ShapeError(f"metric must have shape ({len(result)}, {self.d}) for "
                             f"{len(result)} answers, got {P.shape}")
        return np.asarray(self._answer_error(result, P)()).reshape(np.shape(result.x))

    # ------------------------------------------------------------------ completion
    def query_arrays(self, x: ArrayLike | Mapping[str, ArrayLike],
                     metric: ArrayLike | None) -> tuple[np.ndarray, np.ndarray, bool]:
        """Queries and metric as `complete` reads them, validated: ``(X, P, single)``.

        ``X`` (B, d) with NaN for the unknown components, ``P`` (B, d) the metric diagonal
        (the default of Eq. 8.3 on the known components when ``metric`` is None), ``single``
        whether ``x`` was one query. Raises the typed errors of `complete`.
        """
        if isinstance(x, Mapping):
            x = self._from_mapping(x)
        elif check.is_pandas(x):
            x = self._from_pandas(x)
        x = np.array(check.real_array(x, "x"))
        single = x.ndim == 1
        X = x.reshape(1, -1) if single else x
        if X.ndim != 2 or X.shape[1] != self.d:
            raise ShapeError(f"x must have shape ({self.d},) or (B, {self.d}), got {x.shape}")
        if np.isinf(X).any():
            raise NonFiniteError("x holds infinity; mark unknown components with NaN")
        known = X == X  # not NaN
        if metric is None:
            P = np.where(known, self.metric_weights, 0.0)
        else:
            P = np.array(check.real_array(metric, "metric weights"))
            if P.ndim not in (1, 2) or P.shape[-1] != self.d or (P.ndim == 2 and
                                                                 P.shape[0] != X.shape[0]):
                raise ShapeError(f"metric must have shape ({self.d},) or ({X.shape[0]}, "
                                 f"{self.d}), got {P.shape}")
            if not np.all(np.isfinite(P)) or np.any(P < 0):
                raise MetricError("metric weights must be finite and >= 0")
            P = np.broadcast_to(P, X.shape).copy()
            if np.any((P > 0) & ~known):
                b, k = np.argwhere((P > 0) & ~known)[0]
                raise MetricError(f"query {b}: component {k} has weight {P[b, k]} but is NaN "
                                  "(unknown); give its value or set its weight to 0")
        empty = ~(P > 0).any(axis=1)
        if empty.any():
            raise MetricError(f"{int(empty.sum())} queries (first: {int(np.argmax(empty))}) have "
                              "no known component with positive weight; nothing to complete from")
        return X, P, single

    def _from_mapping(self, values: Mapping) -> np.ndarray:
        if self.names is None:
            raise NameMismatchError("this PSOM has no component names; pass an array instead")
        unknown = [k for k in values if k not in self.names]
        if unknown:
            raise NameMismatchError(f"unknown component names {unknown}; known: {list(self.names)}")
        arrays = {k: check.real_array(v, f"x[{k!r}]") for k, v in values.items()}
        if not arrays:
            raise MetricError("no known component given")
        try:
            lead = np.broadcast_shapes(*(a.shape for a in arrays.values()))
        except ValueError as exc:
            shapes = {k: a.shape for k, a in arrays.items()}
            raise ShapeError(f"x: the values of a mapping query must be scalars or 1-D arrays "
                             f"of one length, got shapes {shapes}") from exc
        if len(lead) > 1:
            raise ShapeError(f"mapping values must be scalars or 1-D arrays, got shape {lead}")
        x = np.full(lead + (self.d,), np.nan)
        for k, a in arrays.items():
            x[..., self.names.index(k)] = a
        return x

    def _from_pandas(self, x: Any) -> np.ndarray:
        """A DataFrame (B queries) or Series (one query) aligned with the components by
        label: its columns (a Series' index) name components, in any order; components it
        does not name are unknown (NaN). Labels that are the default 0, 1, ..., d - 1 (a
        frame built from a bare array) carry no names: such a frame is read by position."""
        frame = x.ndim == 2
        labels = list(x.columns if frame else x.index)
        values = x.to_numpy() if frame else x.to_numpy()[None, :]
        if labels == list(range(len(labels))):  # no names: by position, as an array
            out = values
        else:
            if self.names is None:
                raise NameMismatchError(
                    f"x: this model has no component names, so the labels {labels[:8]} of "
                    f"the {'DataFrame' if frame else 'Series'} cannot be matched; give it "
                    "names=... or pass x.to_numpy() (read by position)")
            unknown = [k for k in labels if k not in self.names]
            if unknown:
                raise NameMismatchError(f"x: unknown component names {unknown}; known: "
                                        f"{list(self.names)}")
            repeated = sorted({str(k) for k in labels if labels.count(k) > 1})
            if repeated:
                raise NameMismatchError(f"x: components named more than once: {repeated}")
            check.real_array(values, "x")  # strings, objects: refused before the copy
            out = np.full((values.shape[0], self.d), np.nan)
            out[:, [self.names.index(k) for k in labels]] = values
        return out if frame else out[0]

    def complete(self, x: ArrayLike | Mapping[str, ArrayLike], metric: ArrayLike | None = None,
                 *, s0: ArrayLike | None = None,
                 bounds: ArrayLike | Mapping[str, tuple[float, float]] | None = None,
                 restarts: int = 0, restart_tol: float = 1e-6, weights: ArrayLike | None = None,
                 **options: Any) -> Completion:
        """Associative completion (Eq. 4.4-4.13): fill in the unknown components of x.

        Parameters
        ----------
        x : array_like, shape (d,) or (B, d), or mapping {name: value(s)}
            Queries; NaN marks an unknown component. A pandas DataFrame (B queries) or
            Series (one) is aligned with the components by its column names (index), in
            any order, components it does not name unknown; default integer labels are
            read by position.
        metric : array_like, shape (d,) or (B, d), optional
            Diagonal of the metric P. None: p_k of Eq. 8.3 on the known components
            and 0 elsewhere. Components with positive weight must be known.
        s0 : array_like, shape (m,) or (B, m), optional
            Start points; by default the nearest node in the weighted metric,
            shifted inward from the border (Eq. 5.2).
        bounds : array_like, shape (m, 2), or mapping {name: (lo, hi)}, optional
            Hard limits of s per axis (e.g. joint limits); a mapping names parameter
            components (see ``parameter_components``); -inf / inf for no limit.
        restarts : int, optional
            Multi-start (Sect. 6.1): queries whose cost stays above ``restart_tol``
            are re-run from the next nodes of the distance-ranked list, up to
            ``restarts`` extra trials (see `psom.multistart`); at most the lattice's
            distinct starts are tried. Each query keeps its lowest-cost trial with that
            trial's ``converged`` and ``status``. Without restarts, a query that ends
            ``NEAREST`` is retried from ``SearchOptions.retries`` further starts
            (``Completion.starts`` counts the starts each query used).
        restart_tol : float, optional
            The cost E(s*) that satisfies a query when ``restarts`` > 0.
        **options
            Fields of [`psom.SearchOptions`][] (``max_iter``, ``xtol``,
            ``ftol``, ``lambda0``, ``hessian``, ``margin``, ``border_shift``, ``chunk_size``,
            ``retries``,
            ``workers``).

        weights : array_like, optional
            Deprecated name of ``metric``.

        Returns
        -------
        Completion
            Batched fields for (B, d) input, single-query fields for (d,) input. Its
            ``status`` tells each query's fate ([`psom.Status`][]).

        Examples
        --------
        >>> model = PSOM.from_function(lambda q: np.sin(q), [(0.0, 1.5)], [5])
        >>> r = model.complete([np.nan, 0.5])      # inverse: arcsin(0.5)
        >>> r.status.name, round(float(r.x[0]), 3)
        ('MATCHED', 0.524)
        >>> model.complete([np.nan, 3.0]).status.name   # sin never reaches 3
        'NEAREST'
        """
        metric = renamed_metric(metric, weights)
        if options:
            SearchOptions.check_keywords(options, self.complete)
        if metric is None and s0 is None and bounds is None and type(restarts) is int \
                and restarts == 0 and type(restart_tol) is float and restart_tol == 1e-6:
            # one plain query (the control loop's case): the quick path, or None
            found = self._single(x, options)
            if found is not None:
                return found
        result = self.snapshot()._complete(x, metric, s0, bounds, restarts, restart_tol,
                                            options)
        result.names = self.names
        return result

    def _single(self, x: Any, options: dict[str, Any]) -> Completion | None:
        """`complete` of one query x (d,) with the default metric, no start and no restarts,
        or None where the general path must answer (another kind of query, a model with
        its own search, input it must refuse with its typed error, a search it prepares
        otherwise).

        The same search and result as the general path (the same compiled call, so the
        same bits), without repeating its per-call work: the options are validated once
        per option set and the metric, searched components, prepared completion and
        compiled runner are kept per set of known components, all with the weights they
        were made from (replaced with them). After as many such calls as the lattice has
        nodes, the completion is prepared again with its start table (each search's first
        evaluation a look-up, the same numbers), as `psom.Mapping` prepares it at once.
        """
        if type(x) is not np.ndarray:
            if type(x) is not list:
                return None
            x = check.real_array(x, "x")  # the general path's own conversion and errors
        if x.dtype is not _FLOAT64 or x.ndim != 1 or x.shape[0] != self.d \
                or type(self).search is not PSOM.search:
            return None
        if "engine" in options:
            return None  # deprecated: the general path warns on every call
        key = _option_key(options) if options else ()
        if key is None:
            return None
        known = x == x  # not NaN
        key = (known.tobytes(), key)
        state = self._state
        entry = state.singles.get(key)
        if entry is None or entry.calls == state.flat.shape[0]:  # (never again once tabulated)
            if not known.any():
                return None  # nothing to complete from: the general path refuses it
            try:
                opts = _DEFAULT_OPTIONS if not options else self.search_options(**options)
            except PSOMError:  # the general path raises it
                return None
            view = self.snapshot()
            if view._state is not state:
                return None  # the weights changed meanwhile
            P = np.where(known, state.metric_weights, 0.0)[None, :]
            P.setflags(write=False)
            entry = _SingleQuery(view, opts, P, 1 if entry is None else np.inf)
            if len(state.singles) > 64:
                state.singles.clear()
            state.singles[key] = entry
        prepared = entry.prepared
        if prepared is None:
            return None
        if entry.calls >= 0:
            entry.calls += 1
        rows = np.empty((1, prepared.width))
        code = entry.runner.one(x, rows[0])
        if code < 0:
            return None  # infinity in x: the general path raises NonFiniteError
        view = entry.view
        if code == Status.NEAREST and entry.opts.retries:
            from .multistart import retry_nearest

            # as the general path: retried in place from the next ranked starts
            first = prepared.completion(rows, False)
            first.error = view._answer_error(first, entry.P)
            result = retry_nearest(view, np.array(x)[None, :], np.array(entry.P), None,
                                   entry.opts, first).single()
        else:
            result = _row_completion(rows[0], self.d, self.m)
            error = view._answer_error(result, entry.P)  # (1, d) when read
            result.error = DeferredError(lambda: error()[0])
        result.names = self.names
        return result

    def _complete(self, x: ArrayLike | Mapping[str, ArrayLike], metric: ArrayLike | None,
                  s0: ArrayLike | None,
                  bounds: ArrayLike | Mapping[str, tuple[float, float]] | None,
                  restarts: int, restart_tol: float, options: dict[str, Any]) -> Completion:
        X, P, single = self.query_arrays(x, metric)
        # the default options, validated once (a single query would spend a third of its
        # time validating them)
        opts = _DEFAULT_OPTIONS if not options and bounds is None else \
            self.search_options(bounds=bounds, **options)
        if type(restarts) is not int or restarts != 0 or type(restart_tol) is not float \
                or restart_tol != 1e-6:  # not the defaults
            restarts, restart_tol = check.restart_options(restarts, restart_tol)
        start = None if s0 is None else self.check_starts(s0, X.shape[0])
        if restarts != 0:
            from .multistart import complete_with_restarts

            return complete_with_restarts(self, X, P, start, opts, single, restarts, restart_tol)
        if not opts.retries:
            return self.search(X, P, start, opts, single)
        from .multistart import retry_nearest

        # searched as a batch (of one for a single query), so that the NEAREST rows can be
        # retried in place without searching the query again
        result = retry_nearest(self, X, P, start, opts, self.search(X, P, start, opts, False))
        return result.single() if single else result

    def _bounds_array(self, bounds: ArrayLike | Mapping[str, tuple[float, float]]) -> np.ndarray:
        """``bounds`` as an (m, 2) array; a mapping names parameter components."""
        if isinstance(bounds, Mapping):
            array = np.tile([-np.inf, np.inf], (self.m, 1))
            for name, limits in bounds.items():
                k = self.component_index(name)
                if k not in self.parameter_components:
                    raise NameMismatchError(
                        f"bounds: component {name!r} is not a parameter of this model; "
                        f"parameter components: {self._parameter_names()}")
                pair = check.real_array(limits, f"bounds[{name!r}]")
                if pair.shape != (2,):
                    raise ShapeError(f"bounds[{name!r}] must be one (lo, hi) pair, got shape "
                                     f"{pair.shape}")
                array[self.parameter_components.index(k)] = pair
            return array
        array = np.array(check.real_array(bounds, "bounds"))
        if array.shape != (self.m, 2):
            raise ShapeError(f"bounds must have shape ({self.m}, 2) or be a mapping "
                             f"{{name: (lo, hi)}}, got shape {array.shape}")
        return array

    def _parameter_names(self) -> list:
        return [k if self.names is None or k is None else self.names[k]
                for k in self.parameter_components]

    def search_box(self, options: SearchOptions) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits (m,) of s in a search: the domain widened by the margin,
        intersected with the bounds."""
        if options.margin is None:
            lower, upper = np.full(self.m, -np.inf), np.full(self.m, np.inf)
        else:
            span = self.domain[:, 1] - self.domain[:, 0]
            lower = self.domain[:, 0] - options.margin * span
            upper = self.domain[:, 1] + options.margin * span
        if options.bounds is not None:
            if np.shape(options.bounds) != (self.m, 2):
                # (1, 2) would broadcast to every axis: one (lo, hi) per axis is required
                raise ShapeError(f"bounds must have shape ({self.m}, 2), one (lo, hi) per "
                                 f"parameter axis, or be a mapping {{name: (lo, hi)}}, got shape "
                                 f"{np.shape(options.bounds)}")
            lower = np.maximum(lower, options.bounds[:, 0])
            upper = np.minimum(upper, options.bounds[:, 1])
            if np.any(lower > upper):
                v = int(np.argmax(lower > upper))
                raise MetricError(f"bounds of axis {v} {tuple(options.bounds[v])} do not "
                                  f"overlap the search box around the domain "
                                  f"{tuple(self.domain[v])}")
        return lower, upper

    def _result(self, X: np.ndarray, P: np.ndarray, s: np.ndarray, cost: np.ndarray,
                its: np.ndarray, conv: np.ndarray, w: np.ndarray, opts: SearchOptions, single: bool,
                box: tuple[np.ndarray, np.ndarray]) -> Completion:
        """Assemble a Completion: inputs as given, the rest from w(s*), with each fate."""
        lower, upper = box
        on_face = np.flatnonzero(np.any((s <= lower) | (s >= upper), axis=1))
        pinned = np.zeros(s.shape[0], dtype=bool)
        if on_face.size:
            inputs = searched_components(P)
            Xin, Pin = np.nan_to_num(X[on_face][:, inputs]), P[on_face][:, inputs]
            J = self._evaluator(inputs).value_and_jacobian(s[on_face])[1]
            pinned[on_face] = pinned_at_bounds(s[on_face], J, Xin - w[on_face][:, inputs], Pin,
                                               lower, upper, opts.xtol)
        residual, status, extrap = assess(s, cost, conv, P, self.metric_weights, self.domain,
                                          opts.residual_tol, pinned)
        xout = np.where(P > 0, X, w)
        result = Completion(xout, s, w, cost, its, conv, extrap, residual, status)
        return result.single() if single else result

    def check_starts(self, s0: ArrayLike, batch: int) -> np.ndarray:
        """Validate user start points of shape (m,) or (batch, m); return them as
        (batch, m)."""
        B = batch
        s0 = check.real_array(s0, "s0")
        if s0.shape not in ((self.m,), (B, self.m)):
            raise ShapeError(f"s0 must have shape ({self.m},) or ({B}, {self.m}), got {s0.shape}")
        if not np.all(np.isfinite(s0)):
            raise NonFiniteError("s0 holds NaN or infinity")
        return np.array(np.broadcast_to(s0, (B, self.m)))

    def ranked_starts(self, X: np.ndarray, P: np.ndarray, rank: int,
                      opts: SearchOptions) -> np.ndarray:
        """Start points (B, m) at the rank-th nearest node to each query in the metric P,
        shifted inward from the border (Eq. 5.2) as ``options.border_shift`` says
        (multi-start hook: `LocalPSOM` and `KernelPSOM` rank their own candidates)."""
        inputs = searched_components(P)
        return start_points(self.flat_weights[:, inputs], np.nan_to_num(X[:, inputs]), P[:, inputs],
                            self.nodes, border_shift=opts.border_shift, rank=rank)

    def basis_at(self, s: np.ndarray) -> tuple[Any, np.ndarray]:
        """The nodes w(s) depends on and their basis values H(a, s) at one point s (m,):
        w(s) = H @ flat_weights[nodes] (`psom.adapt`; a slice for all nodes)."""
        from ._utils import tensor_basis

        return slice(None), tensor_basis(self._bases, s[None, :])[0]

    def ranked_start_table(self, X: np.ndarray, P: np.ndarray, ranks: int,
                           opts: SearchOptions) -> np.ndarray:
        """``ranked_starts`` of ranks 0 to ``ranks`` - 1, (B, ranks, m), from one ranking."""
        inputs = searched_components(P)
        return ranked_start_table(self.flat_weights[:, inputs], np.nan_to_num(X[:, inputs]),
                                  P[:, inputs], self.nodes, ranks,
                                  border_shift=opts.border_shift)

    def solutions(self, x: ArrayLike | Mapping[str, ArrayLike], metric: ArrayLike | None = None,
                  *, max_solutions: int | None = None, tol: float | None = None,
                  weights: ArrayLike | None = None, **options: Any) -> Any:
        """All distinct compatible solutions of each query; see `psom.multistart.solutions`
        (``weights=`` is the deprecated name of ``metric``).

        Examples
        --------
        >>> curve = PSOM([[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]])
        >>> len(curve.solutions([1.5, np.nan]))
        3
        """
        from .multistart import solutions

        metric = renamed_metric(metric, weights)
        # options are checked there (starts, merge_tol and the search options)
        return solutions(self.snapshot(), x, metric, max_solutions=max_solutions, tol=tol,
                         **options)

    def search(self, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
               opts: SearchOptions, single: bool) -> Completion:
        """One search of the validated queries (`query_arrays`): ``start`` (B, m) or None
        for the default starts (the nearest nodes, `ranked_starts` rank 0), Levenberg-
        Marquardt on the known components, then all of w(s*) with each query's status; a
        single-query `Completion` when ``single``. The hook a subclass with its own manifold
        overrides (`psom.multistart` and `psom._learning` call it)."""
        large = X.shape[0] >= 2 * opts.chunk_size
        workers = worker_count(opts.workers, X.shape[0]) if large else 1
        inputs = searched_components(P)
        prepared = None if start is not None else self.compiled_completion(inputs, opts,
                                                                            X.shape[0])
        if prepared is not None:
            Pin = np.ascontiguousarray(P[:, inputs])
            Xin = np.where(Pin > 0, X[:, inputs], 0.0)  # NaN only where the weight is 0
            result = prepared.completion(prepared.run(Xin, Pin, workers), False)
            result.error = self._answer_error(result, P)
            return result.single() if single else result
        if workers > 1:
            parts = np.array_split(np.arange(X.shape[0]), workers)
            serial = dataclasses.replace(opts, workers=1)

            def run(i: np.ndarray) -> Completion:
                return self.search(X[i], P[i], None if start is None else start[i], serial,
                                   False)

            with single_threaded_blas(), ThreadPoolExecutor(workers) as pool:
                return Completion.concatenate(list(pool.map(run, parts)))
        spans = self._upper - self._lower
        lower, upper = self.search_box(opts)
        search_ev, output_ev = self._evaluator(inputs), self._evaluator(np.arange(self.d))
        node_in = self.flat_weights[:, inputs]
        B = X.shape[0]
        Xin, Pin = np.nan_to_num(X[:, inputs]), P[:, inputs]
        if start is None:
            start = np.empty((B, self.m))
            for lo in range(0, B, opts.chunk_size):
                sl = slice(lo, lo + opts.chunk_size)
                start[sl] = start_points(node_in, Xin[sl], Pin[sl], self.nodes,
                                         border_shift=opts.border_shift)
        found = levenberg_marquardt(search_ev, Xin, Pin, start, spans, lower, upper, opts,
                                    output_ev, self.metric_weights[inputs])
        assert found.w is not None  # the search had an output evaluator
        result = self._result(X, P, found.s, found.cost, found.iterations, found.converged,
                              found.w, opts, False, (lower, upper))
        result.error = self._answer_error(result, P)
        return result.single() if single else result

    def compiled_completion(self, inputs: Sequence[int] | np.ndarray, options: SearchOptions,
                            batch: float = 1) -> PreparedCompletion | None:
        """The completion from the components ``inputs`` prepared for the C++ core.

        A `psom._compiled.PreparedCompletion` (cached per component set and options
        until the weights change), or None for a subclass with its own evaluation
        (`LocalPSOM`: its `search` runs its own compiled window search). ``batch``: the
        number of queries it is about to answer; from as
        many queries as the lattice has nodes on it tabulates the first evaluation of every
        default start (a one-off cost of one evaluation per node). Part of the internal
        protocol: `complete` and `psom.Mapping` use it.
        """
        inputs = tuple(np.asarray(inputs).tolist())
        bounds = None if options.bounds is None else np.asarray(options.bounds, float).tobytes()
        key = (inputs, options.max_iter, options.xtol, options.ftol, options.lambda0,
               options.hessian, options.margin, bounds, options.residual_tol,
               options.border_shift)
        found = self._prepared.get(key)
        # the table holds N (m + 1) k values: only for lattices of modest size
        nodes = self.flat_weights.shape[0]
        table = batch >= nodes and nodes * (self.m + 1) * len(inputs) <= 2_000_000
        if key in self._prepared and (found is None or found.start_table or not table):
            return found
        search_ev = self._evaluator(inputs)
        compiled = compiled_engine(search_ev, options)
        prepared = None
        if compiled is not None:
            prepared = compiled.PreparedCompletion(
                search_ev, self._evaluator(np.arange(self.d)), self.flat_weights[:, list(inputs)],
                self._upper - self._lower, self.search_box(options), self.domain, options,
                table, self.metric_weights[list(inputs)])
        if len(self._prepared) > 64:
            self._prepared.clear()
        self._prepared[key] = prepared
        return prepared

    def mapping(self, inputs: Sequence[str], outputs: Sequence[str], *, strict: bool = False,
                **options: Any) -> PreparedMapping:
        """A prepared mapping from values of ``inputs`` to ``outputs``: a [`psom.Mapping`][].

        It completes with the default metric on ``inputs``, the search options validated
        and the query-independent work done once, and stays correct when the weights
        change. When some queries do not match (any status but ``Status.MATCHED``) it
        warns once per call with [`ConvergenceWarning`][psom.ConvergenceWarning], giving
        the count of each status, or raises [`psom.errors.CompletionError`][] with
        ``strict=True``; call it with ``full_output=True`` to get ``(values, Completion)``
        (no warning then).
        The returned arrays are C-contiguous.

        Examples
        --------
        >>> model = PSOM.from_function(lambda q: 2 * q, [(0.0, 1.0)], [3], names=["q", "y"])
        >>> inverse = model.mapping(["y"], ["q"])
        >>> inverse([[1.0]])
        array([[0.5]])
        """
        from ._mapping import Mapping as PreparedMapping

        if options:
            SearchOptions.check_keywords(options, self.mapping)
        return PreparedMapping(self, inputs, outputs, strict=strict, **options)

    def search_options(self, *, bounds: ArrayLike | Mapping[str, tuple[float, float]] | None = None,
                       **options: Any) -> SearchOptions:
        """Validated `SearchOptions` from keywords; ``bounds`` as for `complete`."""
        if bounds is not None:
            options["bounds"] = self._bounds_array(bounds)
        return SearchOptions.from_keywords(options, self.search_options)

    # ------------------------------------------------------------------ learning
    def adapt(self, x: ArrayLike, metric: ArrayLike | None = None, *, rate: ArrayLike,
              rule: str = "walter", weights: ArrayLike | None = None,
              **options: Any) -> Adaptation:
        """On-line supervised adaptation (Eq. 4.14), in place; see [`psom.adapt`][]
        (``weights=`` is the deprecated name of ``metric``).

        Examples
        --------
        >>> model = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
        >>> res = model.adapt([[1.0, 1.0]], [1.0, 0.0], rate=1.0)
        >>> bool(np.allclose(model.weights[:, 1], [0.0, 0.0, 1.0], atol=1e-6))
        True
        """
        from ._learning import adapt

        metric = renamed_metric(metric, weights)
        # options are checked there (progress and the search options)
        return adapt(self, x, metric, rate=rate, rule=rule, **options)

    # ------------------------------------------------------------------ helpers
    def node_points(self) -> np.ndarray:
        """Node locations a as an array of shape (n_1, ..., n_m, m)."""
        return np.stack(np.meshgrid(*self.nodes, indexing="ij"), axis=-1)

    def save(self, path: str | os.PathLike) -> Path:
        """Write this model to one ``.npz`` file (no pickle); see [`psom.persistence.save`][].

        Examples
        --------
        >>> import os, tempfile
        >>> from psom import load
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = PSOM([[0.0], [1.0]]).save(os.path.join(tmp, "model.npz"))
        ...     load(path).shape
        (2,)
        """
        from .persistence import save

        return save(self, path)

    def __repr__(self) -> str:
        """Lattice, spacing, domain and components in a few lines."""
        return _summary.text(*_summary.model_summary(self))

    def _repr_html_(self) -> str:
        return _summary.html_table(*_summary.model_summary(self))
