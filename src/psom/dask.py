"""Associative completion of very large query sets with Dask (the ``[dask]`` extra).

The queries are a ``dask.array`` of shape (B, d) chunked along the rows; every chunk
is completed independently with [`PSOM.complete`][psom.PSOM.complete]. The result equals an
in-process completion for any chunking and worker count: psom's C++ core searches each
query on its own, so the decisions (iterations, statuses) are the same and the values
agree to rounding (on one machine, the same bits). The model travels
as its persistence state (JSON-able dict plus numeric arrays, see [`psom.persistence`][]):
one graph key
that every chunk depends on, so the scheduler ships it to each worker once rather
than with every chunk, and each worker process rebuilds the model once.
"""

from __future__ import annotations

import inspect
from collections import OrderedDict
from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _validation as check
from ._options import check_keywords
from .errors import DTypeError, MetricError, ModelTypeError, OptionError, ShapeError
from ._search import Completion, SearchOptions, renamed_metric

__all__ = ["complete"]

#: Models rebuilt in this (worker) process, by the token of their state.
_MODELS: OrderedDict = OrderedDict()
_KEEP = 4


def _dask() -> tuple[Any, Any]:
    try:
        import dask
        import dask.array as da
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise ImportError("psom.dask needs Dask: pip install 'psom[dask]'") from exc
    return dask, da


def _model_from(payload: tuple[str, str, dict, dict]) -> Any:
    token, cls, state, arrays = payload
    model = _MODELS.get(token)
    if model is None:
        from .persistence import CODECS

        model = _MODELS[token] = CODECS[cls].from_state(state, arrays)
        while len(_MODELS) > _KEEP:
            _MODELS.popitem(last=False)
    return model


def _complete_block(X: np.ndarray, P: np.ndarray | None, payload: tuple[str, str, dict, dict],
                    options: dict[str, Any], error: bool = False) -> np.ndarray:
    """Complete one chunk and pack every field into one float64 block (B, d + m + d + 7),
    with ``error`` the answers' error bars in d more columns (NaN where the model has none)."""
    model = _model_from(payload)
    # Dask runs the blocks in parallel already: one thread per block unless asked otherwise
    r = model.complete(X, P, **{"workers": 1, **options})
    cols = [r.x, r.s, r.w, r.cost[:, None], r.iterations[:, None], r.converged[:, None],
            r.extrapolated[:, None], r.residual[:, None], r.status[:, None], r.starts[:, None]]
    if error:
        cols.append(np.full(r.x.shape, np.nan) if r.error is None else r.error)
    return np.concatenate([np.asarray(c, dtype=float) for c in cols], axis=1)


def _persist_with_progress(dask: Any, packed: Any) -> Any:
    """``packed.persist()`` with one progress step per finished chunk."""
    from ._progress import progress_bar

    try:
        from distributed import as_completed, futures_of, get_client

        client = get_client()
    except (ImportError, ValueError):        # no distributed, or no client running
        client = None
    with progress_bar(packed.numblocks[0], enabled=True, desc="complete", unit="chunk") as bar:
        if client is not None:
            packed = client.persist(packed)
            for _ in as_completed(futures_of(packed)):
                bar.update()
            return packed
        from dask.callbacks import Callback

        chunk_keys = set(dask.core.flatten(packed.__dask_keys__()))

        def finished(key: Any, result: Any, dsk: Any, state: Any, worker_id: Any) -> None:
            if key in chunk_keys:
                bar.update()

        with Callback(posttask=finished):
            return packed.persist()


def _check_options(model: Any, options: dict) -> None:
    """Fail now, not on a worker: search and multi-start options are validated, other
    keywords must be per-call options of ``model.complete`` (``s0`` is per query and so not
    supported). ``bounds`` is replaced by its parsed (m, 2) array, in place."""
    search = {f.name for f in fields(SearchOptions)}
    accepted = set(inspect.signature(model.complete).parameters) - {"x", "metric", "weights", "s0",
                                                                     "options"}
    if "s0" in options:
        raise OptionError("psom.dask.complete does not take s0 (start points are per query); "
                          "complete with the default starts, or call model.complete per chunk")
    check_keywords(options, search | accepted, complete)
    given = {k: v for k, v in options.items() if k in search}
    # the bounds parser of complete: a mapping by name, the shape checked against the model
    opts = model.search_options(**given)
    model.search_box(opts)
    check.restart_options(options.get("restarts", 0), options.get("restart_tol", 0.0))
    if opts.bounds is not None:
        options["bounds"] = opts.bounds  # parsed once: the chunks get the (m, 2) array
    options.pop("engine", None)  # deprecated and ignored: warned above, not once per chunk


def _real_dask_array(A: Any, name: str) -> Any:
    """A dask array of real numbers as float64 (complex, datetime, object refused)."""
    if A.dtype.kind not in "biuf":
        raise DTypeError(f"{name} must hold real numbers, got dtype {A.dtype}")
    return A.astype(float)


def complete(model: Any, X: Any, metric: Any = None, *,
             weights: ArrayLike | None = None, progress: bool = False, error: bool = False,
             **options: Any) -> Completion:
    """Lazily complete a Dask array of queries, chunk by chunk.

    Parameters
    ----------
    model : PSOM or another persistable model class with ``complete``
    X : dask.array.Array or array_like, shape (B, d)
        Queries, NaN marking unknown components; chunked along the rows (the
        columns are merged into one chunk).
    metric : array_like of shape (d,), or dask/array_like of shape (B, d), optional
        Metric diagonal as in [`PSOM.complete`][psom.PSOM.complete]; a (B, d) array is
        chunked like ``X``.
    weights : optional
        Deprecated name of ``metric``.
    **options
        Fields of [`psom.SearchOptions`][] and the other keywords of
        ``model.complete`` (e.g. ``restarts``), validated here, before any work is sent.
    progress : bool
        Run the completion now (``persist``, on the current ``distributed`` client if one
        is active, else on the local scheduler) with a progress bar over the chunks as
        they finish (tqdm, the ``[progress]`` extra; silent without it). The fields are
        still dask arrays, backed by the finished chunks. Default: lazy, nothing runs
        until the fields are computed.
    error : bool
        Also the answers' error bars: ``Completion.error``, a lazy (B, d) dask array, the
        same numbers as ``model.complete(...).error`` for the same queries (NaN where the
        model estimates none). Opt-in: each chunk then computes them with its completion
        (the implicit-function-theorem propagation costs about two completions); without
        it ``error`` is None.

    Returns
    -------
    Completion
        The same fields as [`PSOM.complete`][psom.PSOM.complete], each a lazy dask array with
        X's row chunks: x (B, d), s (B, m), w (B, d), cost, iterations (int64),
        converged and extrapolated (bool), all (B,). Compute the fields you need
        in one ``dask.compute`` call so the completion runs once.

    Examples
    --------
    >>> import dask, dask.array as da
    >>> from psom import PSOM
    >>> model = PSOM.from_function(np.sin, [(0.0, 1.5)], [5])
    >>> X = da.from_array(np.array([[np.nan, 0.5], [np.nan, 0.9]]), chunks=(1, 2))
    >>> r = complete(model, X)
    >>> x, ok = dask.compute(r.x, r.converged)
    >>> np.round(x[:, 0], 3), ok
    (array([0.524, 1.12 ]), array([ True,  True]))
    """
    metric = renamed_metric(metric, weights)
    dask, da = _dask()
    from .persistence import CODECS

    codec = CODECS.get(type(model).__name__)
    if codec is None or codec.cls is not type(model) or not hasattr(model, "complete"):
        raise ModelTypeError(f"model must be a persistable psom model with complete() (a "
                             f"class registered with psom.persistence.register: "
                             f"{sorted(CODECS)}), got a value of type {type(model).__name__}")
    _check_options(model, options)
    check.boolean(progress, "progress")
    check.boolean(error, "error")
    if not isinstance(X, da.Array):
        X = check.real_array(X, "X")
    X = da.asarray(X)
    if X.ndim != 2 or X.shape[1] != model.d:
        raise ShapeError(f"X must have shape (B, {model.d}), got {X.shape}")
    X = _real_dask_array(X, "X").rechunk({1: -1})
    state, arrays = codec.to_state(model)
    cls = type(model).__name__
    token = dask.base.tokenize(cls, state, arrays)
    payload = dask.delayed((token, cls, state, arrays), pure=True)
    width = 2 * model.d + model.m + 7 + (model.d if error else 0)
    meta = np.empty((0, width))
    chunks = (X.chunks[0], (width,))
    if metric is not None and not isinstance(metric, da.Array):
        metric = check.real_array(metric, "metric")
    if metric is not None and metric.ndim == 2:
        P = _real_dask_array(da.asarray(metric), "metric")
        if P.shape != X.shape:
            raise ShapeError(f"metric must have shape ({model.d},) or {X.shape}, got {P.shape}")
        P = P.rechunk(X.chunks)
    else:
        # a (d,) metric is checked now; per-query rules (no weight on an unknown component)
        # need the queries and are checked by complete on each chunk
        P = metric
        if P is not None and (P.shape != (model.d,) or not np.all(np.isfinite(P))
                              or np.any(P < 0)):
            raise MetricError(f"metric must be finite, >= 0 and of shape ({model.d},) or "
                              f"{X.shape}, got {np.array2string(np.asarray(P), threshold=8)}")
    packed = da.map_blocks(_complete_block, X, P, payload, options, bool(error), chunks=chunks,
                           meta=meta, dtype=float)
    if progress:
        packed = _persist_with_progress(dask, packed)
    d, m = model.d, model.m
    edges = np.cumsum([0, d, m, d, 1, 1, 1, 1, 1, 1, 1])
    parts = [packed[:, edges[i]:edges[i + 1]] for i in range(10)]
    return Completion(parts[0], parts[1], parts[2], parts[3][:, 0],
                      parts[4][:, 0].astype(np.int64), parts[5][:, 0].astype(bool),
                      parts[6][:, 0].astype(bool), parts[7][:, 0],
                      parts[8][:, 0].astype(np.int8), parts[9][:, 0].astype(np.intp),
                      names=model.names, error=packed[:, edges[10]:] if error else None)
