"""Bad-input audit: every public entry point, every parameter, a battery of bad values.

Each call is classified as
  typed   a `psom.errors.PSOMError` (the promise),
  other   another exception raised by psom's own code,
  crash   an exception raised outside psom (numpy, Python internals): an unrelated message,
  silent  no exception at all: the bad value was accepted.

The test requires no crash and no silent acceptance. ``python tests/test_audit.py`` prints
the counts and every call that is not typed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import traceback
import tracemalloc
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import psom
from psom import (
    PSOM,
    CompletionError,
    ConvergenceWarning,
    DTypeError,
    LocalPSOM,
    NameMismatchError,
    NodeSetError,
    NonFiniteError,
    OptionError,
    PSOMError,
    ResourceError,
    SearchOptions,
    ShapeError,
    Status,
)
from psom.meta import MetaPSOM
from psom.tbox import FunctionTBox

PACKAGE = str(Path(psom.__file__).resolve().parent)
NAN, INF = np.nan, np.inf

MODEL = PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5], names=["q", "y"])
META = MetaPSOM.invest([[0.0], [1.0], [2.0]], [[1.0, 0.0], [2.0, 1.0], [3.0, 4.0]])
X2 = np.random.default_rng(1).uniform(size=(30, 2))
QUERY = [NAN, 1.0]

#: Values of the wrong type for any array parameter.
ARRAYS = [np.zeros((3, 2)) + 1j, np.zeros((3, 2), "datetime64[s]"),
          np.zeros((3, 2), "timedelta64[s]"), np.array([[0.0, [1.0]], [1.0, 2.0]], dtype=object),
          np.array([["a", "b"]]), [[0.0, 1.0], [2.0]], "abc", {"a": 1.0}]
#: ... and for an array parameter that has no default (None is no array either).
REQUIRED_ARRAYS = ARRAYS + [None]
INTEGERS = [2.7, "3", True, None, INF, NAN, 1j, [3]]
BAD = {
    "array": REQUIRED_ARRAYS,
    "optional array": ARRAYS,
    "int>=0": INTEGERS + [-1],
    "int>=1": INTEGERS + [0, -1],
    "int>=1 or None": [v for v in INTEGERS if v is not None] + [0, -1],
    "workers": INTEGERS + [0, -2],
    "positive": [0, -1.0, INF, NAN, "a", None, True, 1j, [1e-3]],
    "nonnegative": [-1.0, INF, NAN, "a", True, 1j, [1e-3]],
    "nonnegative or None": [-1.0, INF, NAN, "a", True, 1j],
    "bool": ["no", 1, 0, None, "True", 1.0],
    "choice": ["nope", None, 3, ["auto"]],
    "names": ["qy", [1, 2], ["q"], ["q", "q"], 5, [None, None]],
    "shape": [2.7, (), (2.7,), ("3",), (True,), (1,), (INF,), "3", None, (2,) * 33, (50,) * 6],
    "nodes": [5, "cheb", [[0, 1j, 2, 3, 4]], [[0, 0, 1, 2, 3]], [[0, 1]],
              [[-1.7e308, -1, 0, 1, 1.7e308]], [[0, NAN, 1, 2, 3]]],
    "domain": ARRAYS + [[[1.0, 0.0]], [[0.0, INF]], [[-1.7e308, 1.7e308]], [[0, 1, 2]]],
    "component": [1.7, True, -1, 2, "zz", [1.7], [None], "q"[:0]],
    "model": [object(), None, "model", np.zeros(3)],
    "subgrid": INTEGERS[:-1] + [1, 9, [3, 3], [[3]]],  # [3] is one size for every axis
    "n_context": INTEGERS + [0, 3],
    "schedule": [(1.0, 0.5, 0.1), "a", -1.0, (1.0, NAN), 0, 1j, (2.0,) * 3],
    "rate schedule": [(1.0, 0.5, 0.1), "a", -1.0, (1.0, NAN), 0, 1j, 1.5, None],
    "rate": ["a", 0, 1.5, -1.0, NAN, [0.5, 0.5, 0.5]],
    "random_state": ["a", 2.5, -1],
    "limit": [0, -1, 2.5, "1e9", True, INF, NAN],
    "query": REQUIRED_ARRAYS + [{"q": "a"}, {"zz": 1.0}, [1.0, 2.0, 3.0], [INF, NAN], [NAN, NAN]],
    "metric": ARRAYS + [[-1.0, 0], [NAN, 0], [1, 1, 1], [1.0, 1.0]],
    # a weight on a query's unknown component is found on the chunk, when it is computed
    "dask metric": ARRAYS + [[-1.0, 0], [NAN, 0], [1, 1, 1], [[1.0, 0.0]] * 2],
    "bounds": ARRAYS + [[[1.0, 0.0]], {"zz": (0, 1)}, [[0, 1, 2]], [[NAN, 1.0]]],
    "mapping inputs": ["q", ["q", "q"], [1.7], ["zz"], [], None],
    "mapping outputs": ["q", [1.7], ["zz"], None, [None]],
    "f": [3, lambda q: 1.0, lambda q: q * 1j, lambda q: q[:2], lambda q: np.array(["a"] * len(q))],
}


def _load_file(kind: str):
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        raw = MODEL.save("m.npz").read_bytes()
        if kind == "directory":
            os.mkdir("d")
            return psom.load("d")
        if kind == "fifo":
            os.mkfifo("p")
            return psom.load("p")
        data = {"prefix": b"junk" + raw, "suffix": raw + b"junk", "empty": b"",
                "text": b"hello", "truncated": raw[:-30]}[kind]
        Path("x.npz").write_bytes(data)
        return psom.load("x.npz")


def _dask(model=MODEL, X=((NAN, 1.0),), **options):
    import dask.array as da

    import psom.dask

    if not isinstance(X, da.Array) and isinstance(X, np.ndarray) and X.dtype.kind in "fiub":
        X = da.from_array(X)
    return psom.dask.complete(model, X, **options)


def _axes(shape) -> int:
    """How many ranges a (bad) shape needs, so that only the shape is wrong."""
    return 1 if isinstance(shape, str) or shape is None else max(1, np.size(shape))


def _search(**options):
    return MODEL.complete(QUERY, **options)


#: (entry point, parameter, kind of bad values, call with the bad value)
ENTRIES = [
    ("PSOM", "weights", "array", lambda v: PSOM(v)),
    ("PSOM", "nodes", "nodes", lambda v: PSOM(np.zeros((5, 2)), v)),
    ("PSOM", "names", "names", lambda v: PSOM(np.zeros((5, 2)), names=v)),
    ("PSOM", "domain", "domain", lambda v: PSOM(np.zeros((5, 2)), domain=v)),
    ("PSOM.from_function", "f", "f", lambda v: PSOM.from_function(v, [(0, 1)], [3])),
    ("PSOM.from_function", "ranges", "array", lambda v: PSOM.from_function(np.sin, v, [3])),
    ("PSOM.from_function", "shape", "shape",
     lambda v: PSOM.from_function(np.sin, [(0, 1)] * _axes(v), v)),
    ("PSOM.from_function", "spacing", "choice",
     lambda v: PSOM.from_function(np.sin, [(0, 1)], [3], spacing=v)),
    ("PSOM.from_function", "names", "names",
     lambda v: PSOM.from_function(np.sin, [(0, 1)], [3], names=v)),
    ("LocalPSOM", "subgrid", "subgrid", lambda v: LocalPSOM(np.zeros((5, 2)), subgrid=v)),
    ("LocalPSOM", "selection", "choice", lambda v: LocalPSOM(np.zeros((5, 2)), selection=v)),
    ("model()", "s", "array", lambda v: MODEL(v)),
    ("model()", "components", "component", lambda v: MODEL([0.5], v)),
    ("model.jacobian", "s", "array", lambda v: MODEL.jacobian(v)),
    ("model.jacobian", "components", "component", lambda v: MODEL.jacobian([0.5], v)),
    ("model.hessian", "s", "array", lambda v: MODEL.hessian(v)),
    ("model.hessian", "components", "component", lambda v: MODEL.hessian([0.5], v)),
    ("complete", "x", "query", lambda v: MODEL.complete(v)),
    ("complete", "metric", "metric", lambda v: MODEL.complete([1.0, NAN], v)),
    ("complete", "s0", "optional array", lambda v: MODEL.complete(QUERY, s0=v)),
    ("complete", "bounds", "bounds", lambda v: MODEL.complete(QUERY, bounds=v)),
    ("complete", "restarts", "int>=0", lambda v: MODEL.complete(QUERY, restarts=v)),
    ("complete", "restart_tol", "nonnegative",
     lambda v: MODEL.complete(QUERY, restarts=1, restart_tol=v)),
    ("complete", "max_iter", "int>=1", lambda v: _search(max_iter=v)),
    ("complete", "xtol", "positive", lambda v: _search(xtol=v)),
    ("complete", "ftol", "positive", lambda v: _search(ftol=v)),
    ("complete", "lambda0", "positive", lambda v: _search(lambda0=v)),
    ("complete", "residual_tol", "positive", lambda v: _search(residual_tol=v)),
    ("complete", "margin", "nonnegative or None", lambda v: _search(margin=v)),
    ("complete", "border_shift", "bool", lambda v: _search(border_shift=v)),
    ("complete", "chunk_size", "int>=1", lambda v: _search(chunk_size=v)),
    ("complete", "workers", "workers", lambda v: _search(workers=v)),
    ("complete", "hessian", "choice", lambda v: _search(hessian=v)),
    ("complete", "engine", "choice", lambda v: _search(engine=v)),
    ("SearchOptions.validate", "max_iter", "int>=1",
     lambda v: SearchOptions(max_iter=v).validate()),
    ("mapping", "inputs", "mapping inputs", lambda v: MODEL.mapping(v, ["y"])),
    ("mapping", "outputs", "mapping outputs", lambda v: MODEL.mapping(["y"], v)),
    ("mapping()", "values", "array", lambda v: MODEL.mapping(["y"], ["q"])(v)),
    ("solutions", "max_solutions", "int>=1 or None",
     lambda v: MODEL.solutions(QUERY, max_solutions=v)),
    ("solutions", "tol", "nonnegative", lambda v: MODEL.solutions(QUERY, tol=v)),
    ("solutions", "starts", "int>=1", lambda v: MODEL.solutions(QUERY, starts=v)),
    ("fit", "S", "array", lambda v: psom.fit(v, X2, (3,))),
    ("fit", "X", "array", lambda v: psom.fit(X2[:, :1], v, (3,))),
    ("fit", "shape", "shape", lambda v: psom.fit(X2[:, :1], X2, v)),
    ("fit", "nodes", "nodes", lambda v: psom.fit(X2[:, :1], X2, (5,), v)),
    ("fit", "smoothing", "nonnegative", lambda v: psom.fit(X2[:, :1], X2, (3,), smoothing=v)),
    ("fit", "names", "names", lambda v: psom.fit(X2[:, :1], X2, (3,), names=v)),
    ("self_organize", "X", "array", lambda v: psom.self_organize(v, (4,))),
    ("self_organize", "shape", "shape", lambda v: psom.self_organize(X2, v)),
    ("self_organize", "nodes", "nodes", lambda v: psom.self_organize(X2, (5,), nodes=v)),
    ("self_organize", "method", "choice", lambda v: psom.self_organize(X2, (4,), method=v)),
    ("self_organize", "steps", "int>=1 or None", lambda v: psom.self_organize(X2, (4,), steps=v)),
    ("self_organize", "rate", "rate schedule",
     lambda v: psom.self_organize(X2, (4,), method="online", steps=5, rate=v)),
    ("self_organize", "sigma", "schedule", lambda v: psom.self_organize(X2, (4,), sigma=v)),
    ("self_organize", "init", "choice", lambda v: psom.self_organize(X2, (4,), init=v)),
    ("self_organize", "random_state", "random_state",
     lambda v: psom.self_organize(X2, (4,), random_state=v)),
    ("self_organize", "names", "names", lambda v: psom.self_organize(X2, (4,), names=v)),
    ("adapt", "x", "array", lambda v: psom.adapt(PSOM(np.zeros((3, 2))), v, rate=0.5)),
    ("adapt", "rate", "rate", lambda v: psom.adapt(PSOM(np.zeros((3, 2))), [[0.5, 0.0]], rate=v)),
    ("adapt", "rule", "choice",
     lambda v: psom.adapt(PSOM(np.zeros((3, 2))), [[0.5, 0.0]], rate=0.5, rule=v)),
    ("MetaPSOM", "psom", "model", lambda v: MetaPSOM(v, 1)),
    ("MetaPSOM", "n_context", "n_context", lambda v: MetaPSOM(META.psom, v)),
    ("MetaPSOM.invest", "contexts", "array", lambda v: MetaPSOM.invest(v, np.zeros((3, 2)))),
    ("MetaPSOM.invest", "tboxes", "array",
     lambda v: MetaPSOM.invest([[0.0], [1.0], [2.0]], v)),
    ("MetaPSOM.predict", "context", "array", lambda v: META.predict(v)),
    ("psom.dask.complete", "model", "model", lambda v: _dask(model=v)),
    ("psom.dask.complete", "X", "array", lambda v: _dask(X=v)),
    ("psom.dask.complete", "restarts", "int>=0", lambda v: _dask(restarts=v)),
    ("psom.dask.complete", "max_iter", "int>=1", lambda v: _dask(max_iter=v)),
    ("psom.dask.complete", "weights", "dask metric", lambda v: _dask(X=np.array([[1.0, NAN]]),
                                                                weights=v)),
    ("psom.dask.complete", "progress", "bool", lambda v: _dask(progress=v)),
    ("psom.load", "path", "file", _load_file),
    ("set_memory_limit", "limit", "limit", psom.set_memory_limit),
]
BAD["file"] = ["directory", "fifo", "prefix", "suffix", "empty", "text", "truncated"]


def _cases():
    for entry, param, kind, call in ENTRIES:
        for value in BAD[kind]:
            yield f"{entry}({param}={value!r:.40})", call, value


def classify(call, value) -> tuple[str, str]:
    limit = psom.memory_limit()
    try:
        call(value)
    except PSOMError as exc:
        return "typed", f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - the audit's point is to see every exception
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        where = "other" if str(Path(frame.filename).resolve()).startswith(PACKAGE) else "crash"
        return where, f"{type(exc).__name__}: {exc} ({Path(frame.filename).name}:{frame.lineno})"
    finally:
        psom.set_memory_limit(limit)
    return "silent", "accepted"


def audit() -> tuple[Counter, list[tuple[str, str, str]]]:
    counts: Counter = Counter()
    notable = []
    for label, call, value in _cases():
        verdict, detail = classify(call, value)
        counts[verdict] += 1
        if verdict != "typed":
            notable.append((verdict, label, detail))
    return counts, notable


def test_audit_finds_no_crash_and_no_silent_acceptance():
    pytest.importorskip("dask.array")
    if not hasattr(os, "mkfifo"):
        pytest.skip("the audit opens a FIFO")
    counts, notable = audit()
    tried = sum(counts.values())
    print(f"\naudit: {tried} tried, {counts['typed']} typed, {counts['other']} other, "
          f"{counts['crash']} crash, {counts['silent']} silently accepted")
    bad = [n for n in notable if n[0] in ("crash", "silent")]
    assert not bad, "\n".join(f"{v}: {label}: {detail}" for v, label, detail in bad)
    assert counts["other"] == 0, notable


if __name__ == "__main__":
    counts, notable = audit()
    print(f"{sum(counts.values())} tried: {counts['typed']} typed error, {counts['other']} "
          f"other exception, {counts['crash']} crash, {counts['silent']} silently accepted")
    for verdict, label, detail in notable:
        print(f"  {verdict:6} {label}: {detail}")
    sys.exit(0 if not notable else 1)


# ====================================================================== audit, round two
# Issue 22: silently wrong results, misleading fates, resource guards, one bounds parser,
# raw errors, silent coercions and numeric limits. Each test fails on the code before it.


def _roundtrip(model, tmp_path, name="m.npz"):
    return psom.load(psom.save(model, tmp_path / name))


# ---------------------------------------------------------------- silently wrong results
def test_adapt_on_a_local_psom_adapts_its_windows():
    """A Local-PSOM is adapted through its own windows (the local manifold's gradient
    with respect to the window's nodes), not as one high-degree polynomial."""
    L = LocalPSOM.from_function(lambda q: np.sin(3 * q), [(-1, 1)], [11], subgrid=3)
    q = np.random.default_rng(0).uniform(-1, 1, 100)
    grid = np.linspace(-1, 1, 201)[:, None]
    before = np.abs(L(grid)[:, 1] - np.sin(3 * grid[:, 0]))
    res = psom.adapt(L, np.c_[q, np.sin(3 * q)], [1.0, 0.0], rate=0.3)
    after = np.abs(L(grid)[:, 1] - np.sin(3 * grid[:, 0]))
    assert before.max() < 0.02 and after.max() < 0.02    # was 6.6e11
    assert np.sqrt(np.mean(after ** 2)) < np.sqrt(np.mean(before ** 2))
    assert np.all(res.error_after <= res.error + 1e-12)
    # and it learns the outputs from scratch, window by window
    blank = LocalPSOM.from_function(lambda q: 0 * q, [(-1, 1)], [11], subgrid=3)
    q = np.random.default_rng(1).uniform(-1, 1, 2000)
    psom.adapt(blank, np.c_[q, np.sin(3 * q)], [1.0, 0.0], rate=0.3)
    assert np.abs(blank(grid)[:, 1] - np.sin(3 * grid[:, 0])).max() < 0.03
    # one sample moves only the nodes of its window (3 of 11), by the window basis
    L2 = LocalPSOM.from_function(lambda q: np.sin(3 * q), [(-1, 1)], [11], subgrid=3)
    W0 = L2.weights.copy()
    psom.adapt(L2, [[-0.75, 0.0]], [1.0, 0.0], rate=1.0)
    res2 = psom.adapt(L2, [[-0.75, 0.0]], [1.0, 0.0], rate=1.0)
    changed = np.flatnonzero(np.any(L2.weights != W0, axis=1))
    assert changed.tolist() == [0, 1, 2]                # nearest node -0.8: window 0..2
    # the error after the step is the adapted model's own error at s*
    assert np.isclose(res2.error_after[0], abs(float(L2(res2.s[0], [1])[0])), atol=1e-12)


def test_redundant_query_keeps_the_free_parameter_where_the_search_started():
    """Book Sect. 6.2: components independent of a parameter leave it free; every engine
    and batching ends MATCHED with it at its start."""
    def f(q):
        return np.c_[np.cos(q[:, 0]) + q[:, 1], np.sin(q[:, 0]) * q[:, 1]]

    model = PSOM.from_function(lambda q: np.c_[f(q), 0 * q[:, 2]], [(0, 1), (0.5, 1.5), (0, 1)],
                               [4, 4, 4])
    q = np.random.default_rng(3).uniform([0, 0.5, 0], [1, 1.5, 1], (300, 3))
    X = np.full((300, 6), NAN)
    X[:, 3:5] = f(q)
    s0 = np.c_[q[:, :2], np.linspace(0.1, 0.9, 300)]
    for engine in ("numpy", "compiled"):
        for rows in (slice(0, 1), slice(0, 40), slice(0, 300)):
            r = model.complete(X[rows], s0=s0[rows], engine=engine)
            assert np.all(r.status == Status.MATCHED), (engine, rows, r.status_counts())
            assert np.allclose(r.s[:, 2], s0[rows, 2], atol=1e-6), engine
            # from the nearest node: c stays at that node's coordinate (its start)
            r = model.complete(X[rows], engine=engine, retries=0)
            assert np.all(r.status == Status.MATCHED), (engine, rows, r.status_counts())
            gap = np.abs(r.s[:, 2, None] - model.nodes[2][None, :]).min(axis=1)
            assert np.all(gap < 1e-3 * np.ptp(model.nodes[2])), engine
            # an auxiliary component of the metric puts it where that component says
            P = np.zeros((len(r), 6))
            P[:, 3:5], P[:, 2] = 1.0, 1e-3
            Xa = X[rows].copy()
            Xa[:, 2] = 0.37
            r = model.complete(Xa, P, engine=engine)
            assert np.all(r.status == Status.MATCHED) and np.allclose(r.s[:, 2], 0.37, atol=1e-6)


def test_restarts_report_the_status_of_the_kept_run():
    model = PSOM.from_function(lambda q: np.c_[np.sin(3 * q[:, 0]) * q[:, 1], np.cos(2 * q[:, 1])],
                               [(0, 1), (0, 1)], [5, 5])
    q = np.random.default_rng(1).uniform(0, 1, (200, 2))
    X = np.c_[np.full((200, 2), NAN), model(q)[:, 2:] + 0.003]  # near, not on, the manifold
    r = model.complete(X, restarts=2)
    assert np.any(r.status == Status.MATCHED)
    assert np.all((r.status == Status.NOT_CONVERGED) == ~r.converged | ~np.isfinite(r.cost))
    assert np.all(r.converged[r.status == Status.MATCHED])


def test_pandas_frames_and_series_are_read_by_column_name():
    pd = pytest.importorskip("pandas")
    model = PSOM.from_function(lambda q: np.c_[q[:, 0] + 2 * q[:, 1], q[:, 0] * q[:, 1]],
                               [(0, 1), (0, 1)], [4, 4], names=["a", "b", "y", "z"])
    X = np.array([[NAN, NAN, 1.5, 0.25], [NAN, NAN, 1.0, 0.1]])
    frame = pd.DataFrame(X, columns=["a", "b", "y", "z"])
    plain = model.complete(X)
    reordered = model.complete(frame[["z", "y", "b", "a"]])
    assert np.allclose(reordered.x, plain.x) and np.array_equal(reordered.status, plain.status)
    series = pd.Series({"z": 0.25, "y": 1.5})      # missing components are unknown
    assert np.allclose(model.complete(series).x, plain.x[0])
    with pytest.raises(NameMismatchError, match="'zz'"):
        model.complete(frame.rename(columns={"z": "zz"}))
    with pytest.raises(NameMismatchError, match="'zz'"):
        model.complete(pd.Series({"zz": 1.0, "y": 1.0}))
    # a frame without names (default integer columns) is read by position
    assert np.allclose(model.complete(pd.DataFrame(X)).x, plain.x)
    unnamed = PSOM(model.weights, model.nodes)
    assert np.allclose(unnamed.complete(pd.DataFrame(X)).x, plain.x)
    with pytest.raises(NameMismatchError, match="no component names"):
        unnamed.complete(frame)
    with pytest.raises(NameMismatchError):
        unnamed.complete(pd.DataFrame(X, columns=[3, 2, 1, 0]))
    # a prepared mapping reads its inputs by name too
    inverse = model.mapping(["y", "z"], ["a", "b"])
    want = inverse(X[:, 2:])
    assert np.array_equal(inverse(frame[["z", "y"]]), want)
    assert np.array_equal(inverse(frame[["z", "y"]].iloc[0]), want[0])
    assert np.array_equal(inverse(pd.DataFrame(X[:, 2:])), want)
    with pytest.raises(NameMismatchError, match="'a'"):
        inverse(frame[["a", "y"]])


def test_meta_psom_adapt_warns_or_raises_unless_matched():
    c = np.linspace(0.0, 2.0, 5)[:, None]
    meta = MetaPSOM.invest(c, np.hstack([c, c ** 2]))
    line = FunctionTBox(lambda x, w: w[0] * x + w[1], [0.0, 0.0])
    with pytest.warns(ConvergenceWarning, match="NEAREST|EXTRAPOLATED"):
        result = meta.adapt(line, [50.0])
    assert result.status != Status.MATCHED
    line.set_omega([0.0, 0.0])
    with pytest.raises(CompletionError, match="context"):
        meta.adapt(line, [50.0], strict=True)
    assert np.array_equal(line.omega, [0.0, 0.0])   # nothing installed
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert meta.adapt(line, [0.7], strict=True).status == Status.MATCHED
    # a factorized Meta-PSOM: every part must match
    from psom.meta import FactorizedMetaPSOM
    both = FactorizedMetaPSOM([meta, meta])
    four = FunctionTBox(lambda x, w: w[0] * x + w[1] + w[2] + w[3], [0.0] * 4)
    with pytest.warns(ConvergenceWarning, match="part"):
        both.adapt(four, [[0.7], [50.0]])
    four.set_omega([0.0] * 4)
    with pytest.raises(CompletionError, match="part"):
        both.adapt(four, [[0.7], [50.0]], strict=True)
    assert np.array_equal(four.omega, [0.0] * 4)


def test_save_load_round_trips_names_metadata_and_options(tmp_path):
    meta_data = {"unit": "mm", "n": 3, "x": 1.5, "ok": True, "none": None,
                 "list": [1, "a", [2.0]], "nested": {"k": [1, 2]}}
    model = PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5], names=["q", "y"])
    model.metadata = meta_data
    back = _roundtrip(model, tmp_path)
    assert back.names == model.names and back.metadata == meta_data
    assert type(back.metadata["n"]) is int and type(back.metadata["list"]) is list
    local = LocalPSOM(model.weights, model.nodes, subgrid=2, names=["q", "y"], domain=[[0, 2]])
    local.metadata = {"a": 1}
    back = _roundtrip(local, tmp_path, "l.npz")
    assert (back.subgrid, back.selection, back.names, back.metadata) == \
        ((2,), "shift", ("q", "y"), {"a": 1})
    assert np.array_equal(back.domain, local.domain)
    inner = PSOM(np.arange(9.0).reshape(3, 3), names=["c", "o1", "o2"])
    inner.metadata = {"made": "here"}
    back = _roundtrip(MetaPSOM(inner, 1), tmp_path, "meta.npz")
    assert back.psom.names == ("c", "o1", "o2") and back.psom.metadata == {"made": "here"}
    # what JSON cannot hold equal is refused when saving, not lost or failing on load
    for bad in ([1, 2], "text", {1: "int key"}, {"t": (1, 2)}, {"f": float("nan")},
                {"o": object()}):
        model.metadata = bad
        with pytest.raises(OptionError, match="metadata"):
            psom.save(model, tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()


# ---------------------------------------------------------------- misleading fates
def test_nearest_is_retried_from_the_next_ranked_starts():
    curve = PSOM([[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]])  # Fig. 6.1's S-curve
    trapped = curve.complete([0.7, NAN], retries=0)
    assert trapped.status == Status.NEAREST and trapped.starts == 1
    r = curve.complete([0.7, NAN])
    assert r.status == Status.MATCHED and 1 < r.starts <= 1 + SearchOptions().retries
    off = curve.complete([10.0, NAN])                  # unreachable: every start tried
    assert off.status == Status.NEAREST and off.starts == 1 + SearchOptions().retries
    batch = curve.complete([[0.7, NAN], [1.5, NAN], [10.0, NAN]])
    assert batch.starts[1] == 1                         # matched queries are not retried
    assert np.array_equal(batch.status, [Status.MATCHED, Status.MATCHED, Status.NEAREST])
    with pytest.raises(OptionError, match="retries"):
        curve.complete([0.7, NAN], retries=-1)


def test_solutions_count_by_the_rule_of_complete():
    model = PSOM.from_function(lambda q: np.c_[np.sin(3 * q[:, 0]) * q[:, 1], np.cos(2 * q[:, 1])],
                               [(0, 1), (0, 1)], [5, 5])
    q = np.random.default_rng(2).uniform(0, 1, (40, 2))
    X = np.c_[np.full((40, 2), NAN), model(q)[:, 2:] + 0.002]
    matched = model.complete(X).status == Status.MATCHED
    found = model.solutions(X)
    assert matched.any()
    for b in np.flatnonzero(matched):
        assert len(found[b]) >= 1
    for sols in found:
        assert np.all(np.isin(sols.status, [Status.MATCHED, Status.EXTRAPOLATED]))


def test_local_psom_w_is_the_manifold_at_s():
    L = LocalPSOM.from_function(lambda q: np.c_[np.sin(2 * q[:, 0]) * np.cos(q[:, 1])],
                                [(0, 3), (0, 3)], [9, 9], subgrid=3)
    q = np.random.default_rng(4).uniform(0, 3, (800, 2))
    X = np.c_[np.full((800, 2), NAN), L(q)[:, 2:] + np.array([0.0])]
    X[:, 0] = q[:, 0]
    for engine in ("numpy", "compiled"):
        r = L.complete(X, engine=engine)
        assert np.allclose(r.w, L(r.s), rtol=0, atol=1e-12), engine


# ---------------------------------------------------------------- resource guards
def test_workers_are_bounded_by_the_cores_and_the_batch():
    import time
    X = np.c_[np.full(64, NAN), np.linspace(0.0, 4.0, 64)]
    start = time.perf_counter()
    r = MODEL.complete(X, workers=10 ** 6, chunk_size=2)
    assert time.perf_counter() - start < 5.0
    assert np.allclose(r.x, MODEL.complete(X, workers=1).x)
    from psom.search import worker_count
    assert worker_count(10 ** 6) <= (os.cpu_count() or 1)
    assert worker_count(10 ** 6, batch=6) <= 3


def test_restarts_are_bounded_by_the_lattice():
    # an unreachable target keeps every restart going: 10**6 of them took 70 s and 3.2 GB on
    # an 80 x 80 lattice; now each distinct start runs at most once (work, not seconds, is
    # what is asserted: timing belongs in the benchmarks)
    model = PSOM.from_function(lambda q: np.c_[np.sin(3 * q[:, 0]) * q[:, 1]], [(0, 1), (0, 1)],
                               [30, 30])
    tracemalloc.start()
    try:
        r = model.complete([NAN, NAN, 5.0], restarts=10 ** 6)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 ** 26
    # each distinct start at most once: the shifted and plain nodes, at most 2N
    assert 1 < r.starts <= 2 * 30 * 30


def test_self_organize_refuses_schedules_beyond_the_memory_limit():
    with pytest.raises(ResourceError, match="steps"):
        psom.self_organize(X2, (4,), method="online", steps=10 ** 10)
    with pytest.raises(ResourceError, match="steps"):
        psom.self_organize(X2, (4,), steps=10 ** 10)


# ---------------------------------------------------------------- one bounds parser
def test_bounds_are_parsed_alike_everywhere():
    def fresh():
        return PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5], names=["q", "y"])

    for bounds in ([[0.0, 2.0]], {"q": (0.0, 2.0)}, np.array([[0.0, 2.0]])):
        psom.adapt(fresh(), [[1.0, 1.0]], rate=0.5, bounds=bounds)
        assert len(MODEL.solutions([NAN, 1.0], bounds=bounds)) == 1
        assert MODEL.complete([NAN, 1.0], bounds=bounds).status == Status.MATCHED
    two = PSOM.from_function(lambda q: q[:, :1] * q[:, 1:], [(0, 2), (0, 2)], [3, 3],
                             names=["a", "b", "y"])
    for call in (lambda b: two.complete([NAN, NAN, 1.0], bounds=b),
                 lambda b: two.solutions([NAN, NAN, 1.0], bounds=b),
                 lambda b: psom.adapt(two, [[1.0, 1.0, 1.0]], rate=0.5, bounds=b),
                 lambda b: two.search_box(SearchOptions(bounds=b).validate())):
        with pytest.raises(ShapeError, match="bounds"):
            call([[0.0, 1.0]])                        # (1, 2) for 2 axes: not broadcast
    pytest.importorskip("dask.array")
    r = _dask(X=np.array([[NAN, 1.0]]), bounds={"q": (0.0, 2.0)})
    assert r.status.compute()[0] == Status.MATCHED
    with pytest.raises(ShapeError, match="bounds"):
        _dask(model=two, X=np.array([[NAN, NAN, 1.0]]), bounds=[[0.0, 1.0]])


# ---------------------------------------------------------------- raw errors
def test_raw_errors_are_typed():
    with pytest.raises(ShapeError, match="x"):
        MODEL.complete({"q": [1.0, 2.0], "y": [1.0, 2.0, 3.0]})
    for engine in ("numpy", "compiled"):
        with pytest.raises(OptionError, match="max_iter"):
            MODEL.complete(QUERY, max_iter=2 ** 64, engine=engine)
    for bad in ("a", -1, NAN, INF, True):
        with pytest.raises(OptionError, match="merge_tol"):
            MODEL.solutions(QUERY, merge_tol=bad)


def test_cli_refuses_a_negative_seed(capsys):
    from psom.cli import main
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "fig-4.8", "--seed", "-1"])
    assert info.value.code == 2
    assert "--seed" in capsys.readouterr().err


# ---------------------------------------------------------------- silent coercions
def test_silent_coercions_are_refused():
    model = PSOM(np.zeros((3, 2)))
    for bad in (True, np.bool_(True)):
        with pytest.raises(OptionError, match="rate"):
            psom.adapt(model, [[0.5, 0.0]], rate=bad)
    with pytest.raises(OptionError, match="progress"):
        psom.adapt(model, [[0.5, 0.0]], rate=0.5, progress="yes")


def test_robot_options_are_not_coerced():
    rtb = pytest.importorskip("roboticstoolbox")
    from psom import robotics
    robot = rtb.models.DH.Planar2()
    for bad in (2.7, "3", True):
        with pytest.raises((OptionError, ShapeError), match="shape"):
            robotics.from_robot(robot, bad, outputs="position")
    model = robotics.from_robot(robot, 3, outputs="position")
    with pytest.raises(OptionError, match="refine"):
        robotics.ik(model, robot, np.eye(4), refine="no")


# ---------------------------------------------------------------- numeric limits
def test_unrepresentable_numbers_are_refused_with_the_reason():
    with pytest.raises(NonFiniteError, match="span"):
        PSOM([[0.0, 0.0], [1.0, 1e155]])
    with pytest.raises(NonFiniteError, match="span"):
        PSOM([[0.0, 0.0], [1.0, 1e-156]])
    with pytest.raises(NodeSetError, match="node axis 0"):
        PSOM(np.zeros((3, 2)), [[0.0, 5e-324, 1.0]])
    far = PSOM.from_function(lambda q: q[:, :1] * q[:, 1:], [(0, 1), (0, 1)], [4, 4])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(NonFiniteError, match="not finite"):
            far([1e200, 1e200])
        assert np.all(np.isfinite(far([1e3, 1e3])))


def test_sklearn_inverse_refuses_what_a_float_conversion_would_reinterpret():
    pytest.importorskip("sklearn")
    from psom.sklearn import PSOMRegressor
    g = np.linspace(1.0, 2.0, 4)
    X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    reg = PSOMRegressor(grid_shape=(4, 4)).fit(X, X[:, 0] * X[:, 1])
    with pytest.raises(DTypeError, match="y .*complex"):
        reg.inverse([2.0 + 1.0j])  # was: the imaginary part dropped
    with pytest.raises(DTypeError, match="y .*string"):
        reg.inverse(["3"])  # was: read as 3.0
    with pytest.raises(DTypeError, match="y .*bool"):
        reg.inverse([True])  # was: read as 1.0
    with pytest.raises(DTypeError, match="X .*complex"):
        reg.inverse([2.0], X=[[1.5 + 0j, np.nan]])
    with pytest.raises(ShapeError, match=r"X must have shape \(1, 2\)"):
        reg.inverse([2.0], X=[[0.5]])  # was: broadcast to both features
    with pytest.raises(ShapeError, match=r"X must have shape \(2, 2\)"):
        reg.inverse([2.0, 3.0], X=[[1.5, np.nan]])  # one row of X per row of y
    # what is well formed still answers: x2 = 2 / 1.5
    np.testing.assert_allclose(reg.inverse([2.0], X=[[1.5, np.nan]]), [[1.5, 2.0 / 1.5]],
                               rtol=1e-3)
