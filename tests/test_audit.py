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
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import psom
from psom import PSOM, LocalPSOM, PSOMError, SearchOptions
from psom.meta import MetaPSOM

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
