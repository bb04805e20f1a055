"""Bad input at every public entry point: a typed PSOMError whose message names the parameter.

``CASES`` is also the source of the bad-input table in docs/bad-input.md; the table's
message column is what these calls raise today (``test_docs_table_is_current``). After
changing a message, regenerate the page with ``python tests/test_validation.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import psom
from psom import (PSOM, CompletionError, DTypeError, LocalPSOM, MetricError, ModelFileError,
                  ModelTypeError, NameMismatchError, NodeSetError, NonFiniteError, OptionError,
                  PSOMError, ResourceError, SearchOptions, ShapeError)
from psom._meta import MetaPSOM
from psom._tbox import FunctionTBox
from test_persistence import archive, members

DOCS_PAGE = Path(__file__).resolve().parents[1] / "docs" / "bad-input.md"
NAN = np.nan

M = PSOM.from_function(lambda q: q ** 2, [(0, 2)], [5], names=["q", "y"])
META = MetaPSOM.invest([[0.0], [1.0], [2.0]], [[1.0, 0.0], [2.0, 1.0], [3.0, 4.0]])
TWO = PSOM.from_function(lambda q: q[:, :1] * q[:, 1:], [(0, 1), (0, 1)], [4, 4],
                         names=["a", "b", "y"])
RNG = np.random.default_rng(0)
DATA = RNG.uniform(size=(30, 2))
DATA3 = RNG.uniform(size=(30, 3))


def _grid(shape, d=3):
    """A lattice of reference vectors that takes no memory (broadcast view)."""
    return np.broadcast_to(0.0, tuple(shape) + (d,))


def _dask_complete(model, X, **options):
    import dask.array as da

    import psom.dask

    return psom.dask.complete(model, da.from_array(np.asarray(X)), **options)


# ------------------------------------------------------------------ files for psom.load
def _model_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        return M.save(Path(tmp) / "m.npz").read_bytes()


def _load_bytes(name: str, data: bytes):
    """psom.load of ``data`` written to ``name`` in a fresh directory (a relative path, so
    the message is the same on every machine)."""
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        Path(name).write_bytes(data)
        return psom.load(name)


def _oversized_member() -> bytes:
    """weights.npy with 8 bytes more than its .npy header declares (a consistent zip)."""
    parts = members(_model_bytes())
    parts["weights.npy"] += b"\0" * 8
    return archive(parts)


def _load_directory():
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        os.mkdir("models")
        return psom.load("models")


def _load_fifo():
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        os.mkfifo("pipe.npz")
        return psom.load("pipe.npz")


def _meta_file_with(n_context) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        raw = psom.save(META, Path(tmp) / "meta.npz").read_bytes()
    parts = members(raw)
    header = json.loads(np.load(io.BytesIO(parts["header.npy"])).tobytes())
    header["state"]["n_context"] = n_context
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(json.dumps(header).encode(), np.uint8))
    parts["header.npy"] = buf.getvalue()
    return archive(parts)


def _save_with_metadata(metadata):
    model = PSOM(np.zeros((3, 2)))
    model.metadata = metadata
    with tempfile.TemporaryDirectory() as tmp:
        return psom.save(model, Path(tmp) / "m.npz")


def _regressor():
    from psom.sklearn import PSOMRegressor
    g = np.linspace(1.0, 2.0, 3)
    X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    return PSOMRegressor(grid_shape=(3, 3)).fit(X, X[:, 0] * X[:, 1])


# ------------------------------------------------------------------ the cases
#: (input as shown in the docs, call, expected error, text the message must contain:
#: the parameter's name).
CASES = [
    # PSOM constructor
    ("PSOM(complex weights)", lambda: PSOM(np.zeros((3, 2)) + 1j), DTypeError, "weights"),
    ("PSOM(datetime64 weights)", lambda: PSOM(np.zeros((3, 2), "datetime64[s]")), DTypeError,
     "weights"),
    ("PSOM(object array of lists)",
     lambda: PSOM(np.array([[0.0, [1.0]], [1.0, 2.0]], dtype=object)), DTypeError, "weights"),
    ("PSOM(ragged nested lists)", lambda: PSOM([[0.0, 1.0], [2.0]]), ShapeError, "weights"),
    ("PSOM(np.zeros((3, 0)))  # d = 0", lambda: PSOM(np.zeros((3, 0))), ShapeError, "weights"),
    ("PSOM(np.zeros(5))", lambda: PSOM(np.zeros(5)), ShapeError, "weights"),
    ("PSOM(weights, nodes=5)", lambda: PSOM(np.zeros((3, 2)), 5), NodeSetError, "nodes"),
    ("PSOM(weights, nodes=[[0, 1j, 2]])", lambda: PSOM(np.zeros((3, 2)), [[0, 1j, 2]]),
     DTypeError, "node axis 0"),
    ("PSOM(weights, nodes=[[-1.7e308, 0, 1.7e308]])",
     lambda: PSOM(np.zeros((3, 2)), [[-1.7e308, 0.0, 1.7e308]]), NodeSetError, "node axis 0"),
    ('PSOM(weights, names="ab")', lambda: PSOM(np.zeros((3, 2)), names="ab"),
     NameMismatchError, "names"),
    ("PSOM(weights, names=[1, 2])", lambda: PSOM(np.zeros((3, 2)), names=[1, 2]),
     NameMismatchError, "names"),
    ("PSOM(33 lattice axes)", lambda: PSOM(_grid((2,) * 33)), ShapeError, "weights"),
    ("PSOM(lattice (50,) * 6, d = 3)", lambda: PSOM(_grid((50,) * 6)), ResourceError,
     "weights"),
    # PSOM.from_function
    ("from_function(lambda q: 1.0, ...)",
     lambda: PSOM.from_function(lambda q: 1.0, [(0, 1)], [3]), ShapeError, "f returned"),
    ("from_function(f returning 2 rows for 3 points)",
     lambda: PSOM.from_function(lambda q: q[:2], [(0, 1)], [3]), ShapeError, "f returned"),
    ("from_function(f returning complex values)",
     lambda: PSOM.from_function(lambda q: q * 1j, [(0, 1)], [3]), DTypeError,
     "values returned by f"),
    ("from_function(f=3, ...)", lambda: PSOM.from_function(3, [(0, 1)], [3]), OptionError,
     "f must be"),
    ("from_function(..., shape=2.7)", lambda: PSOM.from_function(np.sin, [(0, 1)], 2.7),
     OptionError, "shape"),
    ("from_function(..., shape=())", lambda: PSOM.from_function(np.sin, [], ()), ShapeError,
     "shape"),
    ('from_function(..., shape=["3"])', lambda: PSOM.from_function(np.sin, [(0, 1)], ["3"]),
     OptionError, "shape"),
    ("from_function(..., shape=[inf])",
     lambda: PSOM.from_function(np.sin, [(0, 1)], [np.inf]), OptionError, "shape"),
    ("from_function(..., shape=(50,) * 6)",
     lambda: PSOM.from_function(lambda q: q, [(0, 1)] * 6, (50,) * 6), ResourceError,
     "from_function"),
    ('from_function(..., spacing="random")',
     lambda: PSOM.from_function(np.sin, [(0, 1)], [3], spacing="random"), OptionError,
     "spacing"),
    ("from_function(..., ranges=[(0, 1j)])",
     lambda: PSOM.from_function(np.sin, [(0, 1j)], [3]), DTypeError, "ranges"),
    # evaluation
    ("model(s, components=[1.7])", lambda: M([0.5], [1.7]), OptionError, "component index"),
    ("model(s, components=[True])", lambda: M([0.5], [True]), OptionError, "component index"),
    ("model(s, components=[2])  # d = 2", lambda: M([0.5], [2]), OptionError,
     "component index"),
    ("model([0.5j])", lambda: M([0.5j]), DTypeError, "parameter points s"),
    ("model.jacobian([[0.5, 1.0]])", lambda: M.jacobian([[0.5, 1.0]]), ShapeError,
     "parameter points"),
    # completion
    ("complete([1 + 1j, nan])", lambda: M.complete([1 + 1j, NAN]), DTypeError, "x"),
    ("complete(datetime64 query)", lambda: M.complete(np.array(["2020-01-01", "NaT"],
                                                               dtype="datetime64[D]")),
     DTypeError, "x must"),
    ("complete(timedelta64 query)", lambda: M.complete(np.array([1, 2], "timedelta64[s]")),
     DTypeError, "x must"),
    ("complete(object array of lists)",
     lambda: M.complete(np.array([[1.0, NAN], [2.0]], dtype=object)), DTypeError, "x must"),
    ('complete({"q": "a"})', lambda: M.complete({"q": "a"}), DTypeError, "x['q']"),
    ("complete(x, metric=[1j, 0])", lambda: M.complete([1.0, NAN], [1j, 0]), DTypeError,
     "weights"),
    ("complete(x, s0=[1j])", lambda: M.complete([1.0, NAN], s0=[1j]), DTypeError, "s0"),
    ("complete(x, restarts=1.5)", lambda: M.complete([1.0, NAN], restarts=1.5), OptionError,
     "restarts"),
    ("complete(x, restarts=inf)", lambda: M.complete([1.0, NAN], restarts=np.inf),
     OptionError, "restarts"),
    ("complete(x, restart_tol=nan)", lambda: M.complete([1.0, NAN], restart_tol=NAN),
     OptionError, "restart_tol"),
    # SearchOptions
    ("complete(x, max_iter=inf)", lambda: M.complete([1.0, NAN], max_iter=np.inf),
     OptionError, "max_iter"),
    ("complete(x, max_iter=nan)", lambda: M.complete([1.0, NAN], max_iter=NAN), OptionError,
     "max_iter"),
    ("complete(x, max_iter=None)", lambda: M.complete([1.0, NAN], max_iter=None), OptionError,
     "max_iter"),
    ("complete(x, max_iter=2.5)", lambda: M.complete([1.0, NAN], max_iter=2.5), OptionError,
     "max_iter"),
    ("complete(x, max_iter=0)", lambda: M.complete([1.0, NAN], max_iter=0), OptionError,
     "max_iter"),
    ("complete(x, chunk_size=inf)", lambda: M.complete([1.0, NAN], chunk_size=np.inf),
     OptionError, "chunk_size"),
    ("complete(x, workers=inf)", lambda: M.complete([1.0, NAN], workers=np.inf), OptionError,
     "workers"),
    ("complete(x, workers=-2)", lambda: M.complete([1.0, NAN], workers=-2), OptionError,
     "workers"),
    ('complete(x, xtol="a")', lambda: M.complete([1.0, NAN], xtol="a"), OptionError, "xtol"),
    ("complete(x, ftol=0)", lambda: M.complete([1.0, NAN], ftol=0), OptionError, "ftol"),
    ("complete(x, lambda0=nan)", lambda: M.complete([1.0, NAN], lambda0=NAN), OptionError,
     "lambda0"),
    ('complete(x, margin="a")', lambda: M.complete([1.0, NAN], margin="a"), OptionError,
     "margin"),
    ("complete(x, margin=-0.1)", lambda: M.complete([1.0, NAN], margin=-0.1), OptionError,
     "margin"),
    ('complete(x, border_shift="no")', lambda: M.complete([1.0, NAN], border_shift="no"),
     OptionError, "border_shift"),
    ('complete(x, hessian="bfgs")', lambda: M.complete([1.0, NAN], hessian="bfgs"),
     OptionError, "hessian"),
    ('complete(x, engine="gpu")', lambda: M.complete([1.0, NAN], engine="gpu"), OptionError,
     "engine"),
    ("complete(x, max_iters=3)", lambda: M.complete([1.0, NAN], max_iters=3), OptionError,
     "did you mean 'max_iter'"),
    ('mapping(["y"], ["q"], stict=True)', lambda: M.mapping(["y"], ["q"], stict=True),
     OptionError, "did you mean 'strict'"),
    # mappings and solutions
    ('mapping(["q", "q"], ["y"])', lambda: M.mapping(["q", "q"], ["y"]), NameMismatchError,
     "mapping inputs"),
    ('mapping("q", "y")', lambda: M.mapping("q", "y"), NameMismatchError, "mapping inputs"),
    ('mapping(["y"], ["q"])([[1j]])', lambda: M.mapping(["y"], ["q"])([[1j]]), DTypeError,
     "mapping inputs"),
    ("solutions(x, max_solutions=1.5)", lambda: M.solutions([NAN, 1.0], max_solutions=1.5),
     OptionError, "max_solutions"),
    ("solutions(x, starts=0)", lambda: M.solutions([NAN, 1.0], starts=0), OptionError,
     "starts"),
    # LocalPSOM
    ('LocalPSOM(weights, subgrid="3")', lambda: LocalPSOM(np.zeros((5, 2)), subgrid="3"),
     OptionError, "subgrid"),
    ("LocalPSOM(weights, subgrid=2.5)", lambda: LocalPSOM(np.zeros((5, 2)), subgrid=2.5),
     OptionError, "subgrid"),
    ('LocalPSOM(weights, selection="middle")',
     lambda: LocalPSOM(np.zeros((5, 2)), selection="middle"), OptionError, "selection"),
    ("LocalPSOM(lattice (50,) * 6, d = 3)", lambda: LocalPSOM(_grid((50,) * 6)), ResourceError,
     "weights"),
    # fit
    ("fit(S, X, shape)  # 0 samples",
     lambda: psom.fit(np.zeros((0, 1)), np.zeros((0, 2)), (3,), smoothing=1.0), ShapeError,
     "S of shape"),
    ("fit(complex S, X, shape)", lambda: psom.fit(DATA[:, :1] * 1j, DATA, (3,)), DTypeError,
     "S must"),
    ("fit(S, X, shape=2.7)", lambda: psom.fit(DATA[:, :1], DATA, 2.7), OptionError, "shape"),
    ('fit(S, X, shape, smoothing="a")',
     lambda: psom.fit(DATA[:, :1], DATA, (3,), smoothing="a"), OptionError, "smoothing"),
    ("fit(S, X, shape=(60, 60, 60), smoothing=1)",
     lambda: psom.fit(DATA3, DATA3, (60, 60, 60), smoothing=1.0), ResourceError, "fit of"),
    # self_organize
    ("self_organize(X, (4,), sigma=(1, .5, .1))",
     lambda: psom.self_organize(DATA, (4,), sigma=(1, .5, .1)), OptionError, "sigma"),
    ('self_organize(X, (4,), sigma="a")', lambda: psom.self_organize(DATA, (4,), sigma="a"),
     OptionError, "sigma"),
    ('self_organize(X, (4,), method="online", rate=(1.5, 0.1))',
     lambda: psom.self_organize(DATA, (4,), method="online", rate=(1.5, 0.1)), OptionError,
     "rate"),
    ("self_organize(X, (4,), steps=2.5)", lambda: psom.self_organize(DATA, (4,), steps=2.5),
     OptionError, "steps"),
    ('self_organize(X, (4,), method="mini")',
     lambda: psom.self_organize(DATA, (4,), method="mini"), OptionError, "method"),
    ('self_organize(X, (4,), init="zeros")',
     lambda: psom.self_organize(DATA, (4,), init="zeros"), OptionError, "init"),
    ('self_organize(X, (4,), random_state="a")',
     lambda: psom.self_organize(DATA, (4,), random_state="a"), OptionError, "random_state"),
    ('self_organize(X, (4,), names="ab")', lambda: psom.self_organize(DATA, (4,), names="ab"),
     NameMismatchError, "names"),
    ("self_organize(complex X, (4,))", lambda: psom.self_organize(DATA * 1j, (4,)),
     DTypeError, "X must"),
    ("self_organize(X, (100, 100, 10))", lambda: psom.self_organize(DATA, (100, 100, 10)),
     ResourceError, "self_organize"),
    # adapt
    ("adapt(model, complex x, rate=0.5)",
     lambda: psom.adapt(PSOM(np.zeros((3, 2))), [[1j, 0.0]], rate=0.5), DTypeError, "x must"),
    ('adapt(model, x, rate="a")',
     lambda: psom.adapt(PSOM(np.zeros((3, 2))), [[0.5, 0.0]], rate="a"), DTypeError, "rate"),
    ('adapt(model, x, rate=0.5, rule="oja")',
     lambda: psom.adapt(PSOM(np.zeros((3, 2))), [[0.5, 0.0]], rate=0.5, rule="oja"),
     OptionError, "rule"),
    # Meta-PSOM
    ('MetaPSOM(psom, n_context="1")', lambda: MetaPSOM(META.psom, "1"), OptionError,
     "n_context"),
    ("MetaPSOM(psom, n_context=1.9)", lambda: MetaPSOM(META.psom, 1.9), OptionError,
     "n_context"),
    ("MetaPSOM(psom, n_context=True)", lambda: MetaPSOM(META.psom, True), OptionError,
     "n_context"),
    ("MetaPSOM(np.zeros((3, 3)), 1)", lambda: MetaPSOM(np.zeros((3, 3)), 1), ModelTypeError,
     "psom must"),
    ('load(Meta-PSOM file with n_context "1")',
     lambda: _load_bytes("meta.npz", _meta_file_with("1")), ModelFileError, "n_context"),
    ("load(Meta-PSOM file with n_context 1.9)",
     lambda: _load_bytes("meta.npz", _meta_file_with(1.9)), ModelFileError, "n_context"),
    ("load(Meta-PSOM file with n_context true)",
     lambda: _load_bytes("meta.npz", _meta_file_with(True)), ModelFileError, "n_context"),
    ("MetaPSOM.predict([1j])", lambda: META.predict([1j]), DTypeError, "context"),
    # psom.dask
    ("psom.dask.complete(object(), X)", lambda: _dask_complete(object(), [[1.0, NAN]]),
     ModelTypeError, "model must"),
    ("psom.dask.complete(model, X, restarts=-1)",
     lambda: _dask_complete(M, [[1.0, NAN]], restarts=-1), OptionError, "restarts"),
    ("psom.dask.complete(model, complex X)", lambda: _dask_complete(M, [[1j, NAN]]),
     DTypeError, "X must"),
    # psom.load
    ("load('/dev/zero')", lambda: psom.load("/dev/zero"), ModelFileError, "/dev/zero"),
    ("load(a directory)", _load_directory, ModelFileError, "directory"),
    ("load(a FIFO)", _load_fifo, ModelFileError, "FIFO"),
    ("load(junk + model file)", lambda: _load_bytes("prefixed.npz", b"junk" * 4 + _model_bytes()),
     ModelFileError, "prefixed.npz"),
    ("load(model file + junk)", lambda: _load_bytes("suffixed.npz", _model_bytes() + b"junk"),
     ModelFileError, "suffixed.npz"),
    ("load(member larger than its .npy header declares)",
     lambda: _load_bytes("oversized.npz", _oversized_member()), ModelFileError,
     "larger than its header declares"),
    # audit, round two (issue 22); ``two`` is a model with two parameter axes
    ('complete({"q": [1, 2], "y": [1, 2, 3]})',
     lambda: M.complete({"q": [1.0, 2.0], "y": [1.0, 2.0, 3.0]}), ShapeError, "x"),
    ("complete(x, max_iter=2 ** 64)", lambda: M.complete([1.0, NAN], max_iter=2 ** 64),
     OptionError, "max_iter"),
    ("complete(x, retries=-1)", lambda: M.complete([1.0, NAN], retries=-1), OptionError,
     "retries"),
    ("two.complete(x, bounds=[[0, 1]])  # one pair for two axes",
     lambda: TWO.complete([NAN, NAN, 1.0], bounds=[[0.0, 1.0]]), ShapeError, "bounds"),
    ('SearchOptions(bounds={"q": (0, 1)}).validate()',
     lambda: SearchOptions(bounds={"q": (0.0, 1.0)}).validate(), OptionError, "bounds"),
    ('solutions(x, merge_tol="a")', lambda: M.solutions([NAN, 1.0], merge_tol="a"),
     OptionError, "merge_tol"),
    ("solutions(x, merge_tol=-1)", lambda: M.solutions([NAN, 1.0], merge_tol=-1),
     OptionError, "merge_tol"),
    ("two.solutions(x, bounds=[[0, 1]])",
     lambda: TWO.solutions([NAN, NAN, 1.0], bounds=[[0.0, 1.0]]), ShapeError, "bounds"),
    ("adapt(model, x, rate=True)",
     lambda: psom.adapt(PSOM(np.zeros((3, 2))), [[0.5, 0.0]], rate=True), OptionError, "rate"),
    ('adapt(model, x, rate=0.5, progress="yes")',
     lambda: psom.adapt(PSOM(np.zeros((3, 2))), [[0.5, 0.0]], rate=0.5, progress="yes"),
     OptionError, "progress"),
    ("adapt(two, x, rate=0.5, bounds=[[0, 1]])",
     lambda: psom.adapt(TWO, [[0.5, 0.5, 0.25]], rate=0.5, bounds=[[0.0, 1.0]]), ShapeError,
     "bounds"),
    ('self_organize(X, (4,), method="online", steps=10 ** 10)',
     lambda: psom.self_organize(DATA, (4,), method="online", steps=10 ** 10), ResourceError,
     "steps"),
    ("PSOM([[0, 0], [1, 1e155]])  # span^2 overflows",
     lambda: PSOM([[0.0, 0.0], [1.0, 1e155]]), NonFiniteError, "component 1"),
    ("PSOM([[0, 0], [1, 1e-156]])  # 1 / span^2 overflows",
     lambda: PSOM([[0.0, 0.0], [1.0, 1e-156]]), NonFiniteError, "component 1"),
    ("PSOM(weights, nodes=[[0, 5e-324, 1]])",
     lambda: PSOM(np.zeros((3, 2)), [[0.0, 5e-324, 1.0]]), NodeSetError, "node axis 0"),
    ("two([1e200, 1e200])", lambda: TWO([1e200, 1e200]), NonFiniteError, "w(s)"),
    ("save(model with metadata [1, 2])", lambda: _save_with_metadata([1, 2]), OptionError,
     "metadata"),
    ('save(model with metadata {1: "a"})', lambda: _save_with_metadata({1: "a"}),
     OptionError, "metadata"),
    ('save(model with metadata {"t": (1, 2)})', lambda: _save_with_metadata({"t": (1, 2)}),
     OptionError, "metadata"),
    ("MetaPSOM.adapt(tbox, [50.0], strict=True)  # context far outside",
     lambda: META.adapt(FunctionTBox(lambda x, w: w[0] * x + w[1], [0.0, 0.0]), [50.0],
                        strict=True), CompletionError, "context"),
    ("PSOMRegressor.inverse([2 + 1j])", lambda: _regressor().inverse([2.0 + 1.0j]), DTypeError,
     "y"),
    ('PSOMRegressor.inverse(["3"])', lambda: _regressor().inverse(["3"]), DTypeError, "y"),
    ("PSOMRegressor.inverse([2.0], X=[[0.5]])  # two features",
     lambda: _regressor().inverse([2.0], X=[[0.5]]), ShapeError, "X"),
    ("psom.dask.complete(two, X, bounds=[[0, 1]])",
     lambda: _dask_complete(TWO, [[NAN, NAN, 1.0]], bounds=[[0.0, 1.0]]), ShapeError,
     "bounds"),
]

NEEDS = {"psom.dask": "dask", "load(a FIFO)": "mkfifo"}


def _requirement(label: str) -> str | None:
    return next((need for key, need in NEEDS.items() if key in label), None)


def _skip_unless_available(label: str) -> None:
    need = _requirement(label)
    if need == "dask":
        pytest.importorskip("dask.array")
    elif need == "mkfifo" and not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs on this platform")


@pytest.mark.parametrize("label, call, error, names", CASES, ids=[c[0] for c in CASES])
def test_bad_input_raises_a_typed_error_naming_the_parameter(label, call, error, names):
    _skip_unless_available(label)
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, PSOMError) and isinstance(info.value, ValueError)
    assert names in str(info.value)


# ------------------------------------------------------------------ what does work
def test_empty_batches_evaluate_and_complete():
    assert M(np.zeros((0, 1))).shape == (0, 2)
    assert M(np.zeros((0, 1)), ["y"]).shape == (0, 1)
    assert M([0.5], []).shape == (0,)
    assert M(np.zeros((4, 1)), []).shape == (4, 0)
    assert M.jacobian(np.zeros((0, 1))).shape == (0, 2, 1)
    assert M.hessian([0.5], []).shape == (0, 1, 1)
    empty = M.complete(np.zeros((0, 2)))
    assert len(empty) == 0 and empty.x.shape == (0, 2)
    assert "0 queries" in empty.summary()


def test_integral_floats_are_integers_and_values_are_normalised():
    assert PSOM.from_function(np.sin, [(0, 1)], [3.0]).shape == (3,)
    assert M([0.5], [np.int64(1)]).shape == (1,)
    opts = SearchOptions(max_iter=20.0, workers=np.int32(-1), border_shift=np.bool_(False))
    opts.validate()
    assert (type(opts.max_iter), opts.workers, type(opts.border_shift)) == (int, -1, bool)


def test_mapping_by_index_and_name_may_not_repeat_a_component():
    with pytest.raises(NameMismatchError, match="more than once"):
        M.mapping(["q", 0], ["y"])


def test_errors_are_exported_value_errors():
    for cls in (DTypeError, OptionError, ResourceError, ModelTypeError):
        assert issubclass(cls, PSOMError) and issubclass(cls, ValueError)
        assert getattr(psom, cls.__name__) is cls
    assert issubclass(ModelTypeError, TypeError)
    assert MetricError in PSOMError.__subclasses__()


# ------------------------------------------------------------------ the memory limit
@pytest.fixture
def limit():
    previous = psom.memory_limit()
    yield
    psom.set_memory_limit(previous)


def test_memory_limit_fails_fast_without_allocating(limit):
    tracemalloc.start()
    try:
        with pytest.raises(ResourceError, match=r"1,397 GiB, above the memory limit of 4 GiB"):
            PSOM.from_function(lambda q: q, [(0, 1)] * 6, (50,) * 6)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 ** 20


def test_memory_limit_is_configurable(limit):
    assert psom.memory_limit() == 4 * 2 ** 30
    assert psom.set_memory_limit(2 ** 16) == 4 * 2 ** 30
    with pytest.raises(ResourceError, match="reference vectors"):
        PSOM(np.zeros((100, 100, 2)))          # 160 kB > 64 kB
    assert psom.set_memory_limit(None) == 2 ** 16
    assert PSOM(np.zeros((100, 100, 2))).shape == (100, 100)


@pytest.mark.parametrize("bad", [0, -1, 2.5, "1e9", True, np.inf])
def test_memory_limit_rejects_bad_values(limit, bad):
    with pytest.raises(OptionError, match="limit"):
        psom.set_memory_limit(bad)


def test_memory_limit_from_the_environment():
    env = dict(os.environ, PSOM_MEMORY_LIMIT="65536")
    out = subprocess.run([sys.executable, "-c", "import psom; print(psom.memory_limit())"],
                         env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "65536"


def test_load_refuses_a_file_above_the_memory_limit(limit, tmp_path):
    path = PSOM(np.zeros((100, 100, 2))).save(tmp_path / "big.npz")
    psom.set_memory_limit(2 ** 16)
    with pytest.raises(ResourceError, match="'weights'"):
        psom.load(path)


# ------------------------------------------------------------------ the docs table
def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_table() -> str:
    """The bad-input table, its message column produced by running every case."""
    rows = ["| Input | Error | Message |", "| --- | --- | --- |"]
    for label, call, _, _ in CASES:
        try:
            call()
        except PSOMError as exc:
            got, message = type(exc).__name__, str(exc)
        else:
            raise AssertionError(f"{label} raised nothing")
        rows.append(f"| `{_cell(label)}` | `{got}` | {_cell(message)} |")
    return "\n".join(rows) + "\n"


_BEGIN, _END = "<!-- table: begin -->\n", "<!-- table: end -->"


def _page_table() -> str:
    text = DOCS_PAGE.read_text()
    return text[text.index(_BEGIN) + len(_BEGIN):text.index(_END)]


def test_docs_table_is_current():
    pytest.importorskip("dask.array")
    if not hasattr(os, "mkfifo"):
        pytest.skip("the table is generated where FIFOs exist")
    assert _page_table() == render_table(), ("docs/bad-input.md is stale: regenerate it with "
                                             "python tests/test_validation.py")


if __name__ == "__main__":
    text = DOCS_PAGE.read_text()
    start, end = text.index(_BEGIN) + len(_BEGIN), text.index(_END)
    DOCS_PAGE.write_text(text[:start] + render_table() + text[end:])
    print(f"wrote {DOCS_PAGE} ({len(CASES)} cases)")
