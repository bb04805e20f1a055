"""The C++ API on kernel manifolds: psom::load_model reads a KernelPSOM that Python saved,
refuses what psom.load refuses, and psom::Model::kernel_completion answers as Python does.

The file stores the samples and the chosen hyperparameters, not the expansion: both
loaders solve the kernel system again, so the C++ answers agree with Python's to rounding
(another LU of the same matrix), not bit for bit.
"""

from __future__ import annotations

import io
import subprocess
from pathlib import Path

import numpy as np
import pytest

import psom
from psom import KernelPSOM, ModelFileError, Status
from test_cpp_api import _replace_array, cpp_load, f8, probe  # noqa: F401
from test_persistence import header_of, members, with_header


@pytest.fixture(scope="module")
def kernel_probe(cpp_build) -> list[str]:
    """tests/cpp/completion_probe.cpp in its KernelPSOM mode (tests/cpp/CMakeLists.txt)."""
    return [str(cpp_build.program("completion_probe")), "kernel"]


def arm(q: np.ndarray) -> np.ndarray:
    a = np.cumsum(q, axis=1)
    return np.stack([np.cos(a[:, 0]) + 0.8 * np.cos(a[:, 1]) + 0.5 * np.cos(a[:, 2]),
                     np.sin(a[:, 0]) + 0.8 * np.sin(a[:, 1]) + 0.5 * np.sin(a[:, 2]),
                     a[:, 2]], axis=1)


RANGES = np.array([(0.0, 1.2), (0.3, 1.5), (0.2, 1.0)])


def _kernels() -> dict[str, KernelPSOM]:
    rng = np.random.default_rng(21)
    grid = KernelPSOM.from_function(arm, RANGES, [4, 4, 4], names=["q1", "q2", "q3", "x", "y", "a"])
    grid.metadata = {"units": "rad", "n": 4}
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], size=(90, 3))
    scattered = KernelPSOM(q, np.hstack([q, arm(q)]), family="matern52", scales=[0.5, 0.6, 0.4],
                           degree=0, noise=1e-6)
    thin = KernelPSOM(q, np.hstack([q, arm(q)]), family="thin_plate", scales=0.8)
    # more samples than KernelPSOM's selection subset (600): both loaders check it too
    s = rng.uniform(0.0, 1.0, size=(650, 2))
    big = KernelPSOM(s, np.column_stack([s, np.sin(3 * s[:, 0]) + s[:, 1] ** 2, s.prod(1)]),
                     family="gaussian", scales=0.3)
    return {"grid": grid, "scattered": scattered, "thin": thin, "big": big}


@pytest.fixture(scope="module")
def kernels(tmp_path_factory) -> dict[str, tuple[KernelPSOM, Path]]:
    where = tmp_path_factory.mktemp("kernels")
    return {key: (model, psom.save(model, where / f"{key}.npz"))
            for key, model in _kernels().items()}


def test_cpp_loads_a_kernel_model_as_python_saved_it(probe, kernels):  # noqa: F811
    """The samples, centres' count, domain, names, parameter components and metadata as
    Python holds them (copied bytes); no lattice nodes."""
    got = cpp_load(probe, [path for _, path in kernels.values()])
    for g, (model, _) in zip(got, kernels.values()):
        assert g["ok"], g
        assert g["class"] == "KernelPSOM" and g["version"] == 2
        assert (g["m"], g["d"]) == (model.m, model.d) and g["shape"] == [model.centres.shape[0]]
        assert f8(g["weights"]).tobytes() == np.ascontiguousarray(model.weights).tobytes()
        assert f8(g["domain"]).tobytes() == np.ascontiguousarray(model.domain).tobytes()
        assert g["nodes"] == []
        assert g["names"] == (None if model.names is None else list(model.names))
        assert g["parameter_components"] == [-1 if c is None else c
                                             for c in model.parameter_components]
        assert g["metadata"] == model.metadata


@pytest.mark.parametrize("key", ["grid", "scattered", "thin", "big"])
def test_a_kernel_model_saved_by_python_completes_in_cpp_as_in_python(kernels, kernel_probe,
                                                                     key):
    """psom::Model::kernel_completion: KernelPSOM.complete's answers (one start, retries=0)
    to rounding, the same statuses; inverse queries of the fitted components."""
    model, path = kernels[key]
    rng = np.random.default_rng(22)
    lo, hi = model.domain[:, 0], model.domain[:, 1]
    S = rng.uniform(lo, hi, size=(80, model.m))
    inputs = [int(c) for c in np.flatnonzero(model._axis_of < 0)][:model.m]
    X = np.full((80, model.d), np.nan)
    X[:, inputs] = model(S)[:, inputs]
    want = model.complete(X, retries=0)
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in X[:, inputs])
    done = subprocess.run([*kernel_probe, str(path), str(len(inputs)),
                           *[str(c) for c in inputs]], input=text, capture_output=True,
                          text=True, check=True, timeout=300)
    rows = np.array([[float(v) for v in line.split()] for line in done.stdout.splitlines()])
    d, m = model.d, model.m
    stats = rows[:, 2 * d + m:]
    np.testing.assert_array_equal(stats[:, 5], want.status)
    span = hi - lo
    np.testing.assert_allclose(rows[:, d:d + m], want.s, rtol=0, atol=1e-7 * span.max())
    scale = np.abs(want.x).max(axis=0) + 1e-300
    np.testing.assert_allclose(rows[:, :d] / scale, want.x / scale, rtol=0, atol=1e-7)
    assert (want.status == Status.MATCHED).mean() >= 0.5


def _kernel_hostile(blob: bytes) -> dict[str, bytes]:
    parts = members(blob)

    def arr(name: str) -> np.ndarray:
        return np.load(io.BytesIO(parts[f"{name}.npy"])).copy()

    out: dict[str, bytes] = {}
    S, X = arr("centres"), arr("samples")
    bad = S.copy()
    bad[3, 1] = np.nan
    out["NaN centre"] = _replace_array(blob, "centres", bad)
    bad = X.copy()
    bad[5, 4] = np.inf
    out["infinite sample"] = _replace_array(blob, "samples", bad)
    bad = S.copy()
    bad[7] = bad[2]
    out["repeated centre"] = _replace_array(blob, "centres", bad)
    out["one value on an axis"] = _replace_array(
        blob, "centres", np.column_stack([S[:, :1], np.full(len(S), 0.5), S[:, 2:]]))
    out["samples of another count"] = _replace_array(blob, "samples", X[:-1])
    out["scales negative"] = _replace_array(blob, "scales", -arr("scales"))
    out["scales 2-D"] = _replace_array(blob, "scales", arr("scales")[None, :2])
    out["unit scales zero"] = _replace_array(blob, "unit_inverse_scales",
                                             0.0 * arr("unit_inverse_scales"))
    out["unit scales short"] = _replace_array(blob, "unit_inverse_scales",
                                              arr("unit_inverse_scales")[:2])
    out["domain reversed"] = _replace_array(blob, "domain", arr("domain")[:, ::-1].copy())
    out["only parameters"] = _replace_array(blob, "samples", np.ascontiguousarray(X[:, :3]))
    out["length scale that cancels"] = _replace_array(blob, "unit_inverse_scales",
                                                      np.full(3, 1e-4))
    for field, value in (("family", "rbf"), ("family", 3), ("degree", 2), ("degree", True),
                         ("noise", -1.0), ("noise", "a"), ("noise", None), ("m", 2),
                         ("names", ["a", "a", "b", "c", "d", "e"]), ("names", ["a"]),
                         ("metadata", [1])):
        head = header_of(blob)
        head["state"][field] = value
        out[f"{field} = {value!r}"] = with_header(blob, head)
    head = header_of(blob)
    del head["state"]["family"]
    out["no family"] = with_header(blob, head)
    return out


def test_hostile_kernel_files_are_refused_like_python_refuses_them(probe, kernels,  # noqa: F811
                                                                   tmp_path):
    blob = kernels["grid"][1].read_bytes()
    cases = _kernel_hostile(blob)
    paths, python_loads = [], []
    for i, (name, data) in enumerate(cases.items()):
        paths.append(tmp_path / f"case{i}.npz")
        paths[-1].write_bytes(data)
        try:
            psom.load(paths[-1])
            python_loads.append(name)
        except ModelFileError:
            pass
    assert not python_loads, python_loads
    got = cpp_load(probe, paths)
    lenient = [name for name, g in zip(cases, got) if g["ok"] or g["type"] != "ModelFileError"]
    assert not lenient, lenient


def test_a_damaged_kernel_file_is_refused_or_loads_the_same_model(probe, kernels, tmp_path):  # noqa: F811
    """Seeded byte flips: C++ refuses what Python refuses; what loads is the saved model."""
    model, path = kernels["scattered"]
    blob = path.read_bytes()
    rng = np.random.default_rng(5)
    paths = []
    for i in range(60):
        raw = bytearray(blob)
        raw[int(rng.integers(len(raw)))] ^= int(rng.integers(1, 256))
        paths.append(tmp_path / f"flip{i}.npz")
        paths[-1].write_bytes(bytes(raw))
    for g, p in zip(cpp_load(probe, paths), paths):
        try:
            back = psom.load(p)
        except ModelFileError:
            back = None
        if g["ok"]:
            assert f8(g["weights"]).tobytes() == np.ascontiguousarray(model.weights).tobytes()
            assert back is not None, (p.name, "C++ loaded what Python refused")
        else:
            assert back is None or "directory" in g["message"] or "disk" in g["message"] or \
                "zip64" in g["message"], (p.name, g)
