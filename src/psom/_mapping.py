"""Prepared mappings: a completion from fixed input to fixed output components.

A control loop asks the same question of a model thousands of times: these joint
angles for that pose. `Mapping` validates the component names and the search
options once, and keeps the model's prepared completion
(`psom.PSOM.compiled_completion`: evaluators, start ranking, search box and the
compiled entry point), so that answering a query is one compiled call. It follows
the model: when the weights change (learning, ``adapt``), the next call prepares
again.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from . import _validation as check
from .errors import (CompletionError, ConvergenceWarning, MetricError, NameMismatchError,
                     NonFiniteError, ShapeError)
from ._completion import DeferredError
from ._search import Completion, SearchOptions, Status, worker_count

if TYPE_CHECKING:
    from ._compiled import PreparedCompletion
    from ._manifold import PSOM

__all__ = ["Mapping"]

_FLOAT64 = np.dtype(np.float64)
_empty = np.empty  # (one attribute look-up less on the single query's path)


def _check_components(model: PSOM, names: Sequence[str | int], role: str) -> list[int]:
    if isinstance(names, (str, bytes)) or np.ndim(names) != 1:
        raise NameMismatchError(f"mapping {role} must be a sequence of component names "
                                f"or indices, got {names!r}")
    columns = [model.component_index(n) for n in names]
    if len(set(columns)) != len(columns):
        raise NameMismatchError(f"mapping {role} {list(names)} list a component more than "
                                "once; expected each component once")
    return columns


class Mapping:
    """A function from values of ``inputs`` to the completed values of ``outputs``.

    Made by `psom.PSOM.mapping`. Calling it with an array (B, len(inputs))
    returns (B, len(outputs)), C-contiguous; one query of shape (len(inputs),) gives
    (len(outputs),). The completion uses the default metric on the inputs.

    When some queries do not match (any status but ``Status.MATCHED``) a call warns
    once with `psom.errors.ConvergenceWarning`, giving the count of each
    status, or raises [`psom.errors.CompletionError`][] with ``strict=True``;
    ``full_output=True`` returns ``(values, Completion)`` instead (no warning then); the
    Completion's ``error`` is the answers' error bars, as ``model.complete`` gives them.
    ``error=True`` returns ``(values, sigma)``: one standard deviation per output
    (B, len(outputs)) in data units, the outputs' columns of ``Completion.error`` (opt-in:
    it takes the Completion path and the implicit-function-theorem propagation);
    with ``full_output=True`` too, ``(values, sigma, Completion)``.

    Parameters
    ----------
    model : PSOM
    inputs, outputs : sequence of str or int
        Component names (or indices); inputs must not repeat.
    strict : bool
        Raise instead of warning when a query does not match.
    **options
        Search options as for `psom.PSOM.complete` (``bounds``, ``max_iter``,
        ``workers``, ...), validated here once.

    Notes
    -----
    For a lattice PSOM (either ``hessian``) a call is one pass of the C++ core over the
    queries, threads sharing large batches (``workers``); every query is
    searched on its own, so its answer is the same bits in any batch, with any
    ``workers``, on one machine.
    For a model with its own search (`psom.LocalPSOM`) each call runs `psom.PSOM.complete`.

    Examples
    --------
    >>> from psom import PSOM
    >>> model = PSOM.from_function(lambda q: 2 * q, [(0.0, 1.0)], [3], names=["q", "y"])
    >>> inverse = model.mapping(["y"], ["q"])
    >>> inverse([[1.0]])
    array([[0.5]])
    >>> inverse([1.5])
    array([0.75])
    >>> values, sigma = inverse([[1.0]], error=True)  # a linear map: no truncation error
    >>> float(sigma[0, 0])
    0.0
    """

    def __init__(self, model: PSOM, inputs: Sequence[str | int], outputs: Sequence[str | int], *,
                 strict: bool = False, **options: Any) -> None:
        self.model = model
        self._in = _check_components(model, inputs, "inputs")
        self._k = len(self._in)
        if isinstance(outputs, (str, bytes)) or np.ndim(outputs) != 1:
            raise NameMismatchError(f"mapping outputs must be a sequence of component names "
                                    f"or indices, got {outputs!r}")
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self._out = np.array([model.component_index(n) for n in self.outputs], dtype=np.intp)
        self._width = int(self._out.size)
        if not self._in:
            raise MetricError("a mapping needs at least one input component")
        self.strict = check.boolean(strict, "strict")
        SearchOptions.check_keywords(options, type(self))
        self._opts = model.search_options(**options)  # warns once for a deprecated engine=
        self._options = {k: v for k, v in options.items() if k != "engine"}
        self._workers = worker_count(self._opts.workers)
        # the prepared completion searches the inputs in component order
        self._order = np.argsort(self._in, kind="stable")
        self._sorted = not np.any(np.diff(self._in) < 0)
        # the compiled call's column tables (int64, as it reads them): query column of each
        # searched component (in component order), result-row column of each output
        self._order64 = self._order.astype(np.int64)
        self._out64 = self._out.astype(np.int64)
        #: (weights, prepared completion, metric, runner) of the weights last seen, replaced
        #: whole; runner: the compiled call with the metric and columns bound (None without
        #: a prepared completion)
        self._cache: tuple | None = None

    def prepared(self) -> tuple[PreparedCompletion | None, np.ndarray]:
        """The prepared completion for the model's current weights and the metric (1, k)
        of the inputs, for callers that run it themselves (`psom.robotics` in compiled
        code): its queries hold the inputs in increasing component order, the order of
        ``PreparedCompletion.columns``. None instead of the completion where calls run
        `psom.PSOM.complete` (a model with its own search, `psom.LocalPSOM`)."""
        cache = self._prepare()
        return cache[1], cache[2]

    def _prepare(self) -> tuple:
        """The cache entry (weights, prepared, metric, runner) for the model's current
        weights, made anew when they changed."""
        cache = self._cache
        # One read of the weights: the prepared completion in the cache was made from
        # exactly these (or is made now from a snapshot that holds them), even while the
        # model adapts in another thread.
        if cache is None or cache[0] is not self.model.weights:
            model = self.model.snapshot()
            columns = np.array(self._in)[self._order]
            # answering many queries: tabulate the first evaluation of each start
            prepared = model.compiled_completion(columns, self._opts, batch=np.inf)
            metric = np.ascontiguousarray(model.metric_weights[columns][None, :])
            runner = None if prepared is None else _core.MappingRunner(
                prepared.core, metric[0], self._order64, self._out64, self._workers,
                2 * self._opts.chunk_size)
            cache = self._cache = (model.weights, prepared, metric, runner)
        return cache

    def workers_for(self, batch: int) -> int:
        """Threads that share a call with ``batch`` queries: ``workers`` from a batch of
        two working sets (``chunk_size``) on, else 1."""
        return self._workers if batch >= 2 * self._opts.chunk_size else 1

    def __call__(self, values: ArrayLike, full_output: bool = False,
                 error: bool = False) -> Any:
        if error is not False:
            return self._with_error(values, full_output, error)
        cache = self._cache
        # The control loop's case, one float64 query of the current weights: one compiled
        # call, which checks the values are finite; everything else takes the path below.
        if type(values) is np.ndarray and values.dtype is _FLOAT64 and values.ndim == 1 \
                and cache is not None and cache[3] is not None and not full_output \
                and values.shape[0] == self._k and cache[0] is self.model.weights:
            out = _empty(self._width)
            code = cache[3].one(values, out)
            if code:
                self._failed_one(code)
            return out
        if type(values) is np.ndarray and values.dtype == np.float64:
            V = values  # no conversion to check
        elif check.is_pandas(values):
            V = self._from_pandas(values)
        else:
            V = check.real_array(values, "mapping inputs")
        single = V.ndim == 1
        k = self._k
        if V.ndim not in (1, 2) or V.shape[-1] != k:
            raise ShapeError(f"expected shape (B, {k}) or ({k},) for inputs {list(self.inputs)}, "
                             f"got {np.shape(values)}")
        V = V.reshape(-1, k)
        _, prepared, metric, runner = self._prepare()
        if runner is not None and not full_output:
            # one compiled call straight into the output columns, with each query's status
            # for the report (nothing is searched twice); it checks the values
            if single:
                out = np.empty(self._out.size)
                code = runner.one(V[0], out)
                if code:
                    self._failed_one(code)
                return out
            out = np.empty((V.shape[0], self._out.size))
            codes = np.empty(V.shape[0], dtype=np.int8)
            failed = runner.many(V, out, codes)
            if failed < 0:
                raise NonFiniteError("mapping inputs hold NaN or infinity")
            if failed > 0:
                self._report(codes)
            return out
        if not np.isfinite(V).all():
            raise NonFiniteError("mapping inputs hold NaN or infinity")
        if prepared is None:
            X = np.full((V.shape[0], self.model.d), np.nan)
            X[:, self._in] = V
            # a mapping answers from the nearest start, as the compiled path does (no retries)
            result = self.model.complete(X, **{**self._options, "retries": 0})
            out = np.ascontiguousarray(result.x[:, self._out])
            status = result.status
        else:
            x = np.ascontiguousarray(V if self._sorted else V[:, self._order])
            rows = prepared.run(x, metric, self.workers_for(V.shape[0]))
            out = rows.take(self._out, axis=1)  # a new C-contiguous array
            status = rows[:, prepared.width - 1]
        if (self.strict or not full_output) and status.any():
            self._report(status)
        if not full_output:
            return out[0] if single else out
        if prepared is not None:  # the compiled path: no result yet
            result = prepared.completion(rows, False)
            result.names = self.model.names
            # the error bars as model.complete attaches them (computed when read)
            result.error = self._snapshot_error(result, V.shape[0])
            return (out[0], result.single()) if single else (out, result)
        return (out[0], result.single()) if single else (out, result)

    def _snapshot_error(self, result: Completion, batch: int) -> Any:
        """``Completion.error`` of a compiled call's result, computed when read: the
        model's `psom.PSOM.answer_error` under the mapping's metric (the inputs' default
        weights, 0 elsewhere), on a snapshot of the weights the call used."""
        cache = self._prepare()
        model = self.model.snapshot()
        if model.weights is not cache[0]:  # the weights changed since the call: no estimate
            return None
        P = np.zeros((batch, self.model.d))
        P[:, np.array(self._in)[self._order]] = cache[2][0]
        return DeferredError(lambda: model.answer_error(result, P))

    def _with_error(self, values: ArrayLike, full_output: bool, error: Any = True) -> Any:
        """``__call__(values, full_output, error=True)``: the values with their error
        bars (the outputs' columns of the Completion's)."""
        check.boolean(error, "error")
        check.boolean(full_output, "full_output")
        out, result = self(values, full_output=True)  # (raises if strict and one failed)
        status = np.atleast_1d(result.status)
        if not full_output and np.any(status != Status.MATCHED):
            self._report(status.astype(np.int8), stacklevel=4)  # warns as a plain call
        error = result.error
        sigma = np.full(np.shape(out), np.nan) if error is None else \
            np.ascontiguousarray(np.asarray(error)[..., self._out])
        return (out, sigma, result) if full_output else (out, sigma)

    def _failed_one(self, code: int) -> None:
        """A single query's fate other than MATCHED: -1 (non-finite input) raises, a
        status code is reported as for a batch."""
        if code < 0:
            raise NonFiniteError("mapping inputs hold NaN or infinity")
        self._report(np.array([code], dtype=np.int8), stacklevel=4)

    def _from_pandas(self, values: Any) -> np.ndarray:
        """A DataFrame or Series of inputs, its columns (index) aligned with ``inputs`` by
        name; default integer labels (no names) are read by position."""
        labels = list(values.columns if values.ndim == 2 else values.index)
        V = check.real_array(values.to_numpy(), "mapping inputs")
        if labels == list(range(len(labels))):
            return V
        missing = [n for n in self.inputs if n not in labels]
        unknown = [n for n in labels if n not in self.inputs]
        if missing or unknown or len(set(labels)) != len(labels):
            raise NameMismatchError(f"mapping inputs: the labels {labels} must name the inputs "
                                    f"{list(self.inputs)} once each (unknown: {unknown}, "
                                    f"missing: {missing})")
        order = [labels.index(n) for n in self.inputs]
        return np.ascontiguousarray(V[:, order] if V.ndim == 2 else V[order])

    def _report(self, status: np.ndarray, stacklevel: int = 3) -> None:
        """Warn (or raise, if strict) with the count of each status but MATCHED."""
        counts = np.bincount(status.astype(np.intp), minlength=len(Status))
        failed = {st.name: int(counts[st]) for st in Status if st != Status.MATCHED and counts[st]}
        message = (f"{sum(failed.values())} of {status.size} queries did not match ("
                   + ", ".join(f"{n} {name}" for name, n in failed.items())
                   + "); call with full_output=True to inspect their status")
        if self.strict:
            raise CompletionError(message)
        # (the frame of the caller of __call__)
        warnings.warn(message, ConvergenceWarning, stacklevel=stacklevel)

    @property
    def __name__(self) -> str:
        return (f"map_{'_'.join(map(str, self.inputs))}_to_"
                f"{'_'.join(map(str, self.outputs))}")

    def __repr__(self) -> str:
        return f"Mapping({list(self.inputs)} -> {list(self.outputs)}, model={self.model!r})"
