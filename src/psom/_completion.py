"""The results of a completion: `Status`, `Completion` and the search's `SearchResult`.

Apart from the search (psom._search) so that the search's front (psom._compiled) and the
modules above it build on them without importing one another.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, ClassVar, NamedTuple

import numpy as np

from . import _summary

__all__ = ["Completion", "DeferredError", "SearchResult", "Status"]


class SearchResult(NamedTuple):
    """What the search returns for a batch: one row per query."""

    #: Best-match parameters s*, shape (B, m).
    s: np.ndarray
    #: E(s*) in the metric given to the search, shape (B,).
    cost: np.ndarray
    #: Levenberg-Marquardt trial steps, shape (B,) int.
    iterations: np.ndarray
    #: Whether a stopping rule fired, shape (B,) bool.
    converged: np.ndarray
    #: w(s*) in the output components, shape (B, k_out), or None without an output.
    w: np.ndarray | None


class Status(IntEnum):
    """The fate of one query of a completion.

    MATCHED
        The search stopped with a residual within ``residual_tol`` and s* inside the domain:
        the given components are reproduced by the model (to ``residual_tol``, a fraction
        of their spans) and the completed ones interpolate the samples. It says the model
        matches, not that the model is accurate: how well it reproduces the world is the
        model's interpolation error.
    EXTRAPOLATED
        Matched, but s* lies outside the domain (by more than ``DOMAIN_TOLERANCE`` of a
        span): the answer extrapolates the sampled ranges and may be far off.
    NEAREST
        The search stopped with a residual above ``residual_tol`` from every start point it
        was given (``Completion.starts``; see ``SearchOptions.retries``): the target is
        off the manifold (unreachable, or out of the search box or bounds), or in a basin
        none of those starts reached, and w is the nearest point of the manifold that the
        search found (the book's closest-approach answer).
    NOT_CONVERGED
        No stopping rule fired within ``max_iter`` trial steps, or the cost is not finite.
    """

    MATCHED = 0
    EXTRAPOLATED = 1
    NEAREST = 2
    NOT_CONVERGED = 3


#: ``Completion.starts`` of a single query searched once.
_ONE_START = np.intp(1)


@dataclass
class Completion:
    """The outcome of an associative completion, one entry per query.

    Attributes
    ----------
    x : ndarray, shape (B, d) or (d,)
        Completed vectors: input components (weight > 0) as given, the others w(s*).
    s : ndarray, shape (B, m) or (m,)
        Best-match parameters s*.
    w : ndarray, shape (B, d) or (d,)
        The manifold point w(s*) in all components.
    cost : ndarray, shape (B,) or scalar
        ``E(s*) = 1/2 sum_k p_k (x_k - w_k(s*))^2``.
    iterations : ndarray of int, shape (B,) or scalar
        Levenberg-Marquardt trial steps taken.
    converged : ndarray of bool, shape (B,) or scalar
        True where a stopping rule fired within ``max_iter`` (the search settled). It says
        nothing about the quality of the answer: see ``status``.
    extrapolated : ndarray of bool, shape (B,) or scalar
        True where s* lies outside the domain (by more than ``DOMAIN_TOLERANCE`` of a span).
    residual : ndarray, shape (B,) or scalar
        sqrt(E(s*) / sum_k p_k span_k^2): the mismatch of the given components as a
        fraction of their spans, weighted by the metric (for the default metric the RMS
        relative mismatch over sqrt 2). Unchanged when the metric, or the components and
        the data together, are rescaled.
    status : ndarray of int, shape (B,), or Status
        The fate of each query, a [`Status`][psom.Status] value. A search stopped by a face of
        the search box (the margin around the domain, or ``bounds``) while the cost
        still falls beyond it is ``NEAREST`` whatever its residual. ``MATCHED`` says that
        the given components are reproduced by the *model* within ``residual_tol``, not
        that the model is right about the world.
    starts : ndarray of int, shape (B,) or scalar
        How many start points the query was searched from: 1, more where a ``NEAREST``
        search was retried (``SearchOptions.retries``) or ``restarts`` ran. A ``NEAREST``
        query found no match from any of them.
    names : tuple of str or None
        The component names of the model that answered (the columns of ``x`` and ``w``),
        or None for a model without names; [`psom.plot.completions`][] reads them.

    Notes
    -----
    ``x`` repeats the given components as given; the model's own values there, w(s*),
    are in ``w`` (``x - w`` on the given components is the mismatch the residual
    measures).
    """

    x: np.ndarray
    s: np.ndarray
    w: np.ndarray
    cost: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    extrapolated: np.ndarray
    residual: np.ndarray
    status: np.ndarray
    starts: Any = None
    names: tuple[str, ...] | None = None
    #: One standard deviation per component of x (B, d) or (d,), in data units, where the
    #: model estimates its error (`psom.PSOM`, `psom.KernelPSOM`); None where it does not,
    #: NaN in a completed component that a parameter the given components leave
    #: undetermined moves (no estimate, never a small one).
    #: Computed on first access (the implicit-function-theorem propagation costs several
    #: times a completion, so an answer nobody asks the error bar of does not pay it).
    error: Any = None
    #: Field names in order, as for a named tuple.
    field_names: ClassVar[tuple[str, ...]] = ("x", "s", "w", "cost", "iterations", "converged",
                                              "extrapolated", "residual", "status", "starts")

    def __post_init__(self) -> None:
        if self.starts is None:  # built by the search: one start per query
            cost = self.cost
            # (cheap checks first: a single query's completion is on the hot path)
            self.starts = _ONE_START if not isinstance(cost, np.ndarray) or cost.ndim == 0 \
                else np.ones(cost.shape, dtype=np.intp)

    def __len__(self) -> int:
        return 1 if np.ndim(self.cost) == 0 else len(self.cost)

    def __getstate__(self) -> dict:
        # pickling (processes, dask) and copying resolve a deferred error bar: its closure
        # holds the model and is not picklable
        state = dict(self.__dict__)
        if isinstance(state.get("_error"), DeferredError):
            state["_error"] = state["_error"]()
        return state

    def single(self) -> Completion:
        """The same fields for a batch of one, without the batch axis."""
        fields = {f: getattr(self, f)[0] for f in self.field_names}
        fields["status"] = Status(int(fields["status"]))
        return Completion(**fields, names=self.names, error=self._error_part(0))

    @property
    def success(self) -> Any:
        """True where the query matched: ``status == Status.MATCHED``."""
        return self.status == Status.MATCHED

    def status_counts(self) -> dict[Status, int]:
        """How many queries ended in each status (all four keys)."""
        status = np.atleast_1d(self.status)
        return {st: int(np.count_nonzero(status == st)) for st in Status}

    def __getitem__(self, index: Any) -> Completion:
        """Select queries: ``result[mask]`` or ``result[3:7]``."""
        return Completion(**{f: getattr(self, f)[index] for f in self.field_names},
                          names=self.names, error=self._error_part(index))

    def _error_part(self, index: Any) -> Any:
        """The error of the queries ``index``, still deferred where it is."""
        error = self.__dict__.get("_error")
        if isinstance(error, DeferredError):
            return DeferredError(lambda: error()[index])
        return None if error is None else error[index]

    def assign(self, index: Any, other: Completion) -> None:
        """Overwrite the queries ``index`` of this batch with ``other`` (in place)."""
        for f in self.field_names:
            getattr(self, f)[index] = getattr(other, f)
        if self.error is not None:
            self.error[index] = np.nan if other.error is None else other.error

    @classmethod
    def concatenate(cls, parts: list[Completion]) -> Completion:
        """Join batched results in order (the names of the first part)."""
        errors = [p.__dict__.get("_error") for p in parts]
        error = None if any(e is None for e in errors) else DeferredError(
            lambda: np.concatenate([p.error for p in parts]))  # still unread: not computed
        return cls(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in cls.field_names},
                   names=parts[0].names if parts else None, error=error)

    @classmethod
    def lowest_cost(cls, runs: list[Completion]) -> Completion:
        """Per query the run of lowest cost (the earlier run on ties): the best-of-runs merge
        of multi-start searches. ``iterations`` is that run's own count."""
        pick = np.argmin(np.stack([r.cost for r in runs]), axis=0)
        rows = np.arange(pick.size)
        errors = [r.__dict__.get("_error") for r in runs]
        error = None if any(e is None for e in errors) else DeferredError(
            lambda: np.stack([r.error for r in runs])[pick, rows])
        return cls(**{f: np.stack([getattr(r, f) for r in runs])[pick, rows]
                      for f in cls.field_names}, names=runs[0].names, error=error)

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))

    def summary(self) -> str:
        """A few lines, whatever the batch size: matched share, the count of each status,
        iterations and residual percentiles (for one query: its status, x and s).

        Examples
        --------
        >>> from psom import PSOM
        >>> model = PSOM.from_function(np.sin, [(0.0, 1.5)], [5])
        >>> print(model.complete([[np.nan, 0.5], [np.nan, 0.9], [np.nan, 3.0]]).summary())
        Completion of 3 queries: 2/3 matched (66.7 %)
          status      matched 2, extrapolated 0, nearest 1, not converged 0
          iterations  mean ...
          residual    median ...
          shapes      x (3, 2), s (3, 1)
        """
        return _summary.text(*_summary.completion_summary(self))

    def __repr__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        return _summary.html_table(*_summary.completion_summary(self))


class DeferredError:
    """A `Completion.error` computed on first access: ``compute()`` gives the array."""

    __slots__ = ("compute",)

    def __init__(self, compute: Callable[[], np.ndarray]) -> None:
        self.compute = compute

    def __call__(self) -> np.ndarray:
        return self.compute()


def _get_error(self: Completion) -> Any:
    error = self.__dict__.get("_error")
    if isinstance(error, DeferredError):
        error = self.__dict__["_error"] = error()
    return error


def _set_error(self: Completion, value: Any) -> None:
    self.__dict__["_error"] = value


# a property over the dataclass field: __init__ (and every assignment) stores through the
# setter, reading resolves a DeferredError once
Completion.error = property(_get_error, _set_error)  # type: ignore[assignment]
