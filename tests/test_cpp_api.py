"""The C++ API: psom::load_model reads what Python saved, and refuses what Python refuses.

A small probe program (tests/cpp/model_probe.cpp) is compiled against the public headers
(cpp/include) with the machine's C++ compiler; it loads model files and prints what it
read (doubles as the hex of their bytes, compared exactly: the loader copies bytes, it
computes nothing) or the exception it threw. The tests are skipped, with the reason,
only when no C++17 compiler is found.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import psom
from psom import PSOM, LocalPSOM, ModelFileError, ResourceError
from test_persistence import (archive, forged_npy_size, header_of, junk_between_members,
                              members, npy, with_header)

ROOT = Path(__file__).resolve().parents[1]
INCLUDE = ROOT / "cpp" / "include"
DATA = Path(__file__).parent / "data"


def _compiler() -> str | None:
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def probe(cpp_build) -> Path:
    """tests/cpp/model_probe.cpp built -O1 -Wall -Wextra -Werror (tests/cpp/CMakeLists.txt)."""
    return cpp_build.program("model_probe")


def cpp_load(probe: Path, paths: list[Path], memory_limit: int | None = None) -> list[dict]:
    args = [str(probe)] + ([] if memory_limit is None else ["--memory-limit", str(memory_limit)])
    done = subprocess.run(args + [str(p) for p in paths], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == len(paths), done.stdout + done.stderr
    return [json.loads(line) for line in lines]


def f8(hexed: str) -> np.ndarray:
    return np.frombuffer(bytes.fromhex(hexed), dtype="<f8")


def assert_same(got: dict, model: PSOM) -> None:
    """The C++ model equals the Python one bit for bit (the loader copies, never computes)."""
    assert got["ok"], got
    assert got["class"] == type(model).__name__
    assert (got["m"], got["d"]) == (model.m, model.d)
    assert tuple(got["shape"]) == model.shape
    assert f8(got["weights"]).tobytes() == model.weights.tobytes()
    assert len(got["nodes"]) == model.m
    for hexed, axis in zip(got["nodes"], model.nodes):
        assert f8(hexed).tobytes() == axis.tobytes()
    assert f8(got["domain"]).tobytes() == np.ascontiguousarray(model.domain).tobytes()
    assert got["names"] == (None if model.names is None else list(model.names))
    assert got["parameter_components"] == [-1 if c is None else c
                                           for c in model.parameter_components]
    assert got["metadata"] == model.metadata
    if isinstance(model, LocalPSOM):
        assert tuple(got["subgrid"]) == model.subgrid and got["selection"] == model.selection
    else:
        assert got["subgrid"] == [] and got["selection"] == ""


# ---------------------------------------------------------------------- models Python saved
def _models() -> dict[str, PSOM]:
    two = PSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) * q[:, 1], np.exp(q[:, 1])],
                             [(0.0, 1.0), (-0.5, 2.0)], (3, 4), spacing="chebyshev",
                             names=["a", "b", "y1", "y2"])
    two.metadata = {"units": "rad", "built from": ["sin", "exp"], "n": 3, "nested": {"ok": True}}
    unnamed = PSOM([[0.0, 1.0], [1.0, 3.0], [2.0, 2.0]], nodes=[[0.0, 0.25, 1.0]])
    domain = PSOM.from_function(np.sin, [(0.0, 2.0)], [4], spacing="chebyshev")
    local = LocalPSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) + q[:, 1] ** 2],
                                    [(0.0, 3.0), (-1.0, 1.0)], (6, 5), subgrid=(4, 2),
                                    selection="shift", spacing="chebyshev",
                                    names=["a", "b", "y"])
    centred = LocalPSOM.from_function(lambda q: np.c_[q[:, 0] ** 3], [(-1.0, 1.0)], [7],
                                      subgrid=3, names=["s", "y"])
    three = PSOM(np.random.default_rng(5).normal(size=(2, 3, 4, 5)),
                 domain=[(-0.9, 0.9), (-2.0, 1.5), (-1.0, 0.5)])
    return {"two": two, "unnamed": unnamed, "domain": domain, "local": local,
            "centred": centred, "three": three}


def test_cpp_loads_every_model_python_saved_exactly(probe, tmp_path):
    models = _models()
    paths = [psom.save(model, tmp_path / f"{key}.npz") for key, model in models.items()]
    for got, key in zip(cpp_load(probe, paths), models):
        assert_same(got, models[key])
        assert got["version"] == 2


@pytest.mark.parametrize("name", ["model_v1.npz", "local_v1.npz"])
def test_cpp_loads_version_1_files_with_the_node_box_as_domain(probe, name):
    (got,) = cpp_load(probe, [DATA / name])
    assert got["version"] == 1
    assert_same(got, psom.load(DATA / name))


def test_meta_psom_is_refused_with_the_reason(probe, tmp_path):
    from psom._meta import MetaPSOM

    c = np.array([[0.0], [1.0], [2.0]])
    path = psom.save(MetaPSOM.invest(c, np.hstack([1 + c, c ** 2])), tmp_path / "meta.npz")
    (got,) = cpp_load(probe, [path])
    assert got["type"] == "ModelFileError" and "holds a MetaPSOM" in got["message"]
    assert "PSOM and LocalPSOM" in got["message"]


# ---------------------------------------------------------------------- hostile files
# the helpers of tests/test_persistence.py rebuild archives member by member
@pytest.fixture(scope="module")
def model() -> PSOM:
    return _models()["two"]


@pytest.fixture(scope="module")
def blob(model, tmp_path_factory) -> bytes:
    return psom.save(model, tmp_path_factory.mktemp("m") / "model.npz").read_bytes()


def _hostile(blob: bytes) -> dict[str, tuple[bytes, str]]:
    """name -> (file bytes, a phrase both loaders' messages contain)."""
    cases: dict[str, tuple[bytes, str]] = {
        "empty": (b"", "not a psom model file"),
        "text": (b"hello world, not a zip archive", "not a psom model file"),
        "no header": (archive({"weights.npy": npy(np.zeros((2, 2)))}), "no header member"),
        "other format": (archive({"header.npy": npy(np.frombuffer(b'{"format": "other"}',
                                                                  np.uint8))}), "header format"),
        "bad utf-8": (archive({"header.npy": npy(np.frombuffer(b"\xff\xfe{", np.uint8))}),
                      "not valid JSON"),
        "text member": (archive({"notes.txt": b"hi"}), "unexpected archive member"),
        "appended junk": (blob + b"junk", "data follows the end of the zip archive"),
    }
    head = header_of(blob)
    head["version"] = psom.persistence.FORMAT_VERSION + 1
    cases["future version"] = (with_header(blob, head), "newer than this psom reads")
    head = header_of(blob)
    head["class"] = "os.system"
    cases["unknown class"] = (with_header(blob, head), "unknown model class")

    parts = members(blob)
    W = np.load(io.BytesIO(parts["weights.npy"])).copy()
    W[0, 0, 2] += 1e-12
    parts["weights.npy"] = npy(W)
    cases["stale sha256"] = (archive(parts), "checksum")

    head = header_of(blob)
    head["arrays"]["weights"]["shape"] = [10**9, 10**9, 4]
    cases["absurd header shape"] = (with_header(blob, head), "shape")
    head = header_of(blob)
    head["arrays"]["weights"]["shape"] = [10**30, 4, 4]
    cases["beyond int64 shape"] = (with_header(blob, head), "shape")
    cases["forged npy size"] = (forged_npy_size(blob), "declares")

    parts = members(blob)
    parts["weights.npy"] = npy(np.array([{"evil": 1}], dtype=object))
    cases["object array"] = (archive(parts), "dtype")

    parts = members(blob)
    bad = np.array([0.0, 1.0, 0.5, 2.0])
    parts["node1.npy"] = npy(bad)
    head = header_of(blob)
    head["arrays"]["node1"]["sha256"] = hashlib.sha256(bad.tobytes()).hexdigest()
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    cases["decreasing nodes"] = (archive(parts), "inconsistent PSOM")
    head = header_of(blob)
    head["state"]["names"] = ["a", "b"]
    cases["names of the wrong count"] = (with_header(blob, head), "inconsistent PSOM")
    head = header_of(blob)
    head["state"]["names"] = ["a", "a", "b", "c"]
    cases["repeated names"] = (with_header(blob, head), "inconsistent PSOM")
    head = header_of(blob)
    head["state"]["m"] = 3
    cases["m disagrees with the weights"] = (with_header(blob, head), "do not match")
    head = header_of(blob)
    head["state"]["m"] = True
    cases["m is a boolean"] = (with_header(blob, head), "non-negative integer")

    parts = members(blob)
    del parts["domain.npy"]
    head = header_of(blob)
    del head["arrays"]["domain"]
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    cases["version 2 without domain"] = (archive(parts), "domain")

    parts = members(blob)
    dom = np.array([[1.0, 0.0], [-0.5, 2.0]])  # lo > hi
    parts["domain.npy"] = npy(dom)
    head = header_of(blob)
    head["arrays"]["domain"]["sha256"] = hashlib.sha256(dom.tobytes()).hexdigest()
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    cases["empty domain"] = (archive(parts), "inconsistent PSOM")

    parts = members(blob)
    W = np.load(io.BytesIO(parts["weights.npy"])).copy()
    W[1, 1, 3] = np.nan
    parts["weights.npy"] = npy(W)
    head = header_of(blob)
    head["arrays"]["weights"]["sha256"] = hashlib.sha256(W.tobytes()).hexdigest()
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    cases["NaN weight"] = (archive(parts), "inconsistent PSOM")

    parts = members(blob)
    parts["extra.npy"] = npy(np.zeros(3))
    cases["unlisted member"] = (archive(parts), "do not match the header")
    parts = members(blob)
    del parts["node0.npy"]
    cases["missing member"] = (archive(parts), "do not match the header")

    # a gap between two members of an otherwise consistent zip
    cases["junk between members"] = (junk_between_members(blob), "unexpected data at byte")

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, raw in members(blob).items():
            z.writestr(name, raw)
    cases["deflated members"] = (buf.getvalue(), "compressed")
    return cases


def test_hostile_files_are_refused_like_python_refuses_them(probe, blob, tmp_path):
    cases = _hostile(blob)
    paths = []
    for i, (data, _) in enumerate(cases.values()):
        paths.append(tmp_path / f"case{i}.npz")
        paths[-1].write_bytes(data)
    for got, path, (name, (_, phrase)) in zip(cpp_load(probe, paths), paths, cases.items()):
        with pytest.raises(ModelFileError, match=phrase):  # the case is hostile to Python too
            psom.load(path)
        assert not got["ok"], name
        assert got["type"] == "ModelFileError", (name, got)
        assert phrase in got["message"], (name, got["message"])
        assert str(path) in got["message"], (name, got["message"])


def test_non_regular_files_are_refused(probe, tmp_path):
    paths = [tmp_path, tmp_path / "missing.npz"]
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "fifo")
        paths.append(tmp_path / "fifo")  # must not block waiting for a writer
    got = cpp_load(probe, paths)
    assert "is a directory" in got[0]["message"]
    assert "no such model file" in got[1]["message"]
    if len(got) > 2:
        assert "is a FIFO" in got[2]["message"]
    assert all(g["type"] == "ModelFileError" for g in got)


def test_memory_limit_refuses_before_allocating(probe, model, tmp_path):
    path = psom.save(model, tmp_path / "m.npz")
    (got,) = cpp_load(probe, [path], memory_limit=100)
    assert got["type"] == "ResourceError" and "memory limit" in got["message"]
    previous = psom.set_memory_limit(100)
    try:
        with pytest.raises(ResourceError):
            psom.load(path)
    finally:
        psom.set_memory_limit(previous)
    assert cpp_load(probe, [path], memory_limit=10**6)[0]["ok"]


@pytest.mark.skipif(os.name != "posix", reason="needs sparse files")
def test_big_sparse_prefix_is_refused_without_reading_it(probe, blob, tmp_path):
    path = tmp_path / "sparse.npz"
    with open(path, "wb") as fh:
        fh.truncate(3 * 2 ** 30)
        fh.seek(0, 2)
        fh.write(blob)
    (got,) = cpp_load(probe, [path])
    assert got["type"] == "ModelFileError" and "does not span" in got["message"]


#: Where the C++ reader refuses a damaged file that Python's zipfile still reads: it also
#: checks bookkeeping that zipfile ignores (the end records' member counts and disk numbers,
#: directory entries that run past the directory). The model such a file holds is intact;
#: refusing a file whose archive is inconsistent is the stricter, truthful answer.
STRICTER = ("Truncated central directory", "bad zip64 end record", "the directory holds",
            "span several disks")


def _agrees(got: dict, path: Path, model: PSOM) -> bool:
    """C++ loads the intact model where Python does, refuses where Python refuses, and
    refuses more only for the bookkeeping in STRICTER (never an altered model)."""
    python = _python_outcome(path, model)
    assert python != "altered", path.name
    if got["ok"]:
        assert_same(got, model)
        return python == "same"  # never more lenient than Python
    return python == "refused" or any(phrase in got["message"] for phrase in STRICTER)


def _python_outcome(path: Path, reference: PSOM) -> str:
    try:
        back = psom.load(path)
    except ModelFileError:
        return "refused"
    same = (type(back) is type(reference) and back.weights.tobytes() == reference.weights.tobytes()
            and back.names == reference.names
            and all(a.tobytes() == b.tobytes() for a, b in zip(back.nodes, reference.nodes))
            and back.domain.tobytes() == reference.domain.tobytes())
    return "same" if same else "altered"


@pytest.mark.parametrize("kind", ["flip", "truncate", "insert"])
def test_damaged_files_agree_with_python(probe, model, blob, tmp_path, kind):
    """Seeded random damage: the C++ loader refuses what Python refuses (and more only for
    STRICTER's bookkeeping), and what it loads is the undamaged model (bytes no reader uses,
    such as timestamps, may change)."""
    rng = np.random.default_rng({"flip": 1, "truncate": 2, "insert": 3}[kind])
    paths = []
    for i in range(150):
        raw = bytearray(blob)
        if kind == "flip":
            for _ in range(int(rng.integers(1, 5))):
                raw[int(rng.integers(len(raw)))] ^= int(rng.integers(1, 256))
        elif kind == "truncate":
            raw = raw[:int(rng.integers(len(raw)))]
        else:
            at = int(rng.integers(len(raw) + 1))
            raw[at:at] = rng.bytes(int(rng.integers(1, 17)))
        paths.append(tmp_path / f"{kind}{i}.npz")
        paths[-1].write_bytes(bytes(raw))
    got = cpp_load(probe, paths)
    disagree = [(p.name, g) for g, p in zip(got, paths) if not _agrees(g, p, model)]
    assert not disagree, disagree[:5]
    loaded = sum(g["ok"] for g in got)
    if kind == "flip":  # some flips hit bytes no reader uses: both loaders must accept those
        assert 0 < loaded < len(paths)


# ---------------------------------------------------------------------- the example (examples/cpp)
EXAMPLE = ROOT / "examples" / "cpp"


@pytest.fixture(scope="module")
def control_loop(cpp_build, tmp_path_factory) -> tuple[Path, Path, PSOM]:
    """examples/cpp configured with psom's CMake package and built as its CMakeLists.txt
    says (Release; a subdirectory of the tests' C++ build), and the model it loads."""
    tmp = tmp_path_factory.mktemp("example")
    done = subprocess.run([sys.executable, str(EXAMPLE / "make_model.py"), str(tmp / "puma.npz")],
                          capture_output=True, text=True, cwd=tmp)
    assert done.returncode == 0, done.stderr
    exe = cpp_build.program("psom_control_loop")
    return exe, tmp / "puma.npz", psom.load(tmp / "puma.npz")


def _run_loop(exe: Path, path: Path, answers: Path, cycles: int = 300) -> str:
    done = subprocess.run([str(exe), str(path), "--cycles", str(cycles), "--warmup", "10",
                           "--seed", "7", "--answers", str(answers)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "given 9 components" in out and f"cycles: {cycles}" in out
    line = out.split("latency us (PSOM completion):")[1].splitlines()[0]
    for word in ("p50", "p90", "p99", "max"):
        assert f" {word} " in line
    return out


def _check_psom_answers(model: PSOM, rows: np.ndarray) -> np.ndarray:
    """The C++ PSOM answers are Python's model.complete answers (s to rounding, the same
    status) for the same targets; returns the matched mask."""
    import warnings

    m, k = model.m, 9
    q, x = rows[:, :m], rows[:, m:m + k]
    s_cpp, status = rows[:, m + k:2 * m + k], rows[:, 2 * m + k]
    lo, hi = model.domain[:, 0], model.domain[:, 1]
    assert np.all((q >= lo) & (q <= hi))
    query = np.full((len(rows), model.d), np.nan)
    query[:, m:] = x
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the status warning of an unmatched target
        python = model.complete(query)
    np.testing.assert_array_equal(status, python.status)
    assert np.all(np.abs(s_cpp - python.s) <= 1e-9 * (hi - lo))
    matched = status == int(psom.Status.MATCHED)
    assert matched.mean() > 0.95
    return matched


def test_control_loop_on_the_arm_answers_as_python_and_refines_exactly(control_loop, tmp_path):
    """Robot mode (the arm's DH parameters in the model's metadata): targets are the arm's
    exact poses; the PSOM answers are Python's, and the refinement solves every target."""
    from psom.tasks.puma import inverse_6dof_problem

    exe, path, model = control_loop
    out = _run_loop(exe, path, tmp_path / "answers.txt")
    assert "robot: standard DH from the metadata" in out
    assert "latency us (completion + refinement):" in out
    rows = np.loadtxt(tmp_path / "answers.txt")
    m, k = model.m, 9
    assert rows.shape == (300, 2 * m + k + 2 + m + 3)
    q, x = rows[:, :m], rows[:, m:m + k]
    _, problem = inverse_6dof_problem(3, "chebyshev")
    pose_span = np.ptp(model.flat_weights[:, m:], axis=0)
    # the C++ chain (Chain::standard_dh from the metadata) is the arm Python trained on
    assert np.all(np.abs(x - problem.features(q)) <= 1e-9 * pose_span)
    _check_psom_answers(model, rows)
    refined, success = rows[:, 2 * m + k + 2:3 * m + k + 2], rows[:, 3 * m + k + 2]
    position, angle = rows[:, -2], rows[:, -1]
    assert success.all() and position.max() <= 1e-9 and angle.max() <= 1e-9
    assert np.all(np.abs(problem.features(refined) - x) <= 1e-9 * pose_span)


def test_control_loop_on_the_forward_map_answers_as_python(control_loop, tmp_path):
    """Without a robot in the metadata, the targets are the model's own forward map."""
    exe, _, model = control_loop
    plain = PSOM(model.weights, model.nodes, names=model.names, domain=model.domain)
    path = psom.save(plain, tmp_path / "plain.npz")
    out = _run_loop(exe, path, tmp_path / "answers.txt", cycles=200)
    assert "robot" not in out
    rows = np.loadtxt(tmp_path / "answers.txt")
    m, k = model.m, 9
    assert rows.shape == (200, 2 * m + k + 2)
    q, x = rows[:, :m], rows[:, m:m + k]
    span = np.ptp(model.flat_weights[:, m:], axis=0)
    assert np.all(np.abs(x - model(q)[:, m:]) <= 1e-9 * span)
    matched = _check_psom_answers(model, rows)
    # and they are answers: matched targets recover the drawn joint angles
    s_cpp = rows[:, m + k:2 * m + k]
    lo, hi = model.domain[:, 0], model.domain[:, 1]
    assert np.median(np.abs(s_cpp - q)[matched] / (hi - lo)) < 1e-2


def test_control_loop_refuses_a_bad_model_file(control_loop, tmp_path):
    exe, _, _ = control_loop
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a model")
    done = subprocess.run([str(exe), str(bad)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert "not a psom model file" in done.stderr


def test_the_cpp_page_examples_run_as_written(probe, tmp_path):
    """docs/cpp.md: its Python block saves the model its C++ block loads and completes."""
    import re

    page = (ROOT / "docs" / "cpp.md").read_text()
    (python_code,) = re.findall(r"```python\n(.*?)```", page, flags=re.S)
    (cpp_code,) = re.findall(r"```cpp\n(.*?)```", page, flags=re.S)
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(python_code, "cpp.md", "exec"), {})
    finally:
        os.chdir(cwd)
    (tmp_path / "controller.cpp").write_text(cpp_code)
    done = subprocess.run([_compiler(), "-std=c++17", "-O0", "-Wall", "-Wextra", "-Werror",
                           f"-I{INCLUDE}", "controller.cpp", "-o", "controller", "-pthread"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    done = subprocess.run(["./controller"], capture_output=True, text=True, cwd=tmp_path,
                          timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr  # 0: the target was matched
    model = psom.load(tmp_path / "puma_pose.npz")
    x = [80.0, 333.0, -264.6, 0.273, -0.317, -0.908, 0.920, 0.362, 0.150]
    q1 = model.complete(dict(zip(model.names[6:], x))).x[0]
    assert done.stdout.strip() == f"q1 = {q1:.4f} rad, status 0"


# ---------------------------------------------------------------------- finding the C++ API
def test_get_include_and_get_cmake_dir_are_public_and_find_the_headers():
    include, cmake_dir = Path(psom.get_include()), Path(psom.get_cmake_dir())
    assert (include / "psom" / "psom.hpp").is_file() and (cmake_dir / "psomConfig.cmake").is_file()
    assert include.is_absolute() and cmake_dir.is_absolute()
    assert "get_include" in psom.__all__ and "get_cmake_dir" in psom.__all__


def test_the_install_carries_the_headers_and_the_cmake_package():
    """Where psom is installed (site-packages/psom, regular or editable), the install
    carries every public header of this tree and the CMake package with its version file."""
    import importlib.util

    spec = importlib.util.find_spec("psom._core")
    if spec is None or spec.origin is None:
        pytest.skip("psom is not built here (no psom._core): no installed headers to compare")
    installed = Path(spec.origin).parent
    if not (installed / "include").is_dir():
        pytest.skip(f"no installed headers next to {spec.origin}")
    for header in INCLUDE.rglob("*.hpp"):
        copy = installed / "include" / header.relative_to(INCLUDE)
        assert copy.is_file(), copy
    assert (installed / "cmake" / "psomConfig.cmake").is_file()
    assert (installed / "cmake" / "psomConfigVersion.cmake").is_file()


def test_installed_layout_is_preferred_and_a_missing_one_is_reported(tmp_path, monkeypatch):
    from psom import _cmake

    installed = tmp_path / "site-packages" / "psom"
    shutil.copytree(INCLUDE, installed / "include")
    shutil.copytree(ROOT / "cpp" / "cmake", installed / "cmake")
    monkeypatch.setattr(_cmake, "_PACKAGE", installed)  # as in a regular (wheel) install
    assert _cmake.get_include() == str(installed / "include")
    assert _cmake.get_cmake_dir() == str(installed / "cmake")
    monkeypatch.setattr(_cmake, "_PACKAGE", tmp_path / "nowhere" / "psom")
    with pytest.raises(FileNotFoundError, match="psom's C\\+\\+ include folder was not found"):
        _cmake.get_include()


def _configure(tmp_path: Path, psom_dir: Path) -> subprocess.CompletedProcess:
    # a venv's cmake and ninja (the test extra) sit beside its python, maybe not on PATH
    here = str(Path(sys.executable).parent)
    cmake = shutil.which("cmake") or shutil.which("cmake", path=here)
    if cmake is None or _compiler() is None:
        pytest.skip("needs cmake and a C++17 compiler")
    src = tmp_path / "user"
    src.mkdir()
    (src / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.15)\nproject(user LANGUAGES CXX)\n"
        "find_package(psom CONFIG REQUIRED)\nadd_executable(user main.cpp)\n"
        "target_link_libraries(user PRIVATE psom::psom)\n")
    (src / "main.cpp").write_text(
        "#include <psom/psom.hpp>\n"
        "int main() { return psom::model_format_version == 2 ? 0 : 1; }\n")
    return subprocess.run([cmake, "-S", str(src), "-B", str(tmp_path / "build"),
                           f"-Dpsom_DIR={psom_dir}"], capture_output=True, text=True)


def test_cmake_package_is_relocatable(tmp_path):
    """The installed tree (psom/include next to psom/cmake) works like the source tree."""
    installed = tmp_path / "site-packages" / "psom"
    shutil.copytree(INCLUDE, installed / "include")
    shutil.copytree(ROOT / "cpp" / "cmake", installed / "cmake")
    done = _configure(tmp_path, installed / "cmake")
    assert done.returncode == 0, done.stdout + done.stderr
    built = subprocess.run([shutil.which("cmake"), "--build", str(tmp_path / "build")],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stdout + built.stderr
    exe = next(p for p in (tmp_path / "build").rglob("user*") if p.is_file()
               and os.access(p, os.X_OK))
    assert subprocess.run([str(exe)]).returncode == 0


def test_cmake_package_without_headers_says_so(tmp_path):
    lonely = tmp_path / "psom" / "cmake"
    shutil.copytree(ROOT / "cpp" / "cmake", lonely)
    done = _configure(tmp_path, lonely)
    assert done.returncode != 0
    assert "psom's headers are not at" in done.stdout + done.stderr


# ---------------------------------------------------------------------- more of the format
def _replace_array(blob: bytes, name: str, arr: np.ndarray, *, fortran: bool = False) -> bytes:
    """The archive with array ``name`` replaced, its header entry (dtype, shape, sha256) made
    consistent, so that only the class's own checks (or the npy layout) can object."""
    parts = members(blob)
    buf = io.BytesIO()
    np.save(buf, np.asfortranarray(arr) if fortran else arr)
    parts[f"{name}.npy"] = buf.getvalue()
    head = header_of(blob)
    head["arrays"][name] = {"dtype": arr.dtype.str, "shape": list(arr.shape),
                            "sha256": hashlib.sha256(
                                np.ascontiguousarray(arr).tobytes()).hexdigest()}
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    return archive(parts)


def test_integer_and_boolean_arrays_load_as_python_converts_them(probe, tmp_path):
    """psom.load accepts <i8 and |b1 arrays (the class converts them to float64): so does C++."""
    base = PSOM(np.array([[0.0, 1.0], [1.0, 3.0], [2.0, 2.0]]), nodes=[[0.0, 1.0, 2.0]])
    blob = psom.save(base, tmp_path / "base.npz").read_bytes()
    data = _replace_array(blob, "weights", np.array([[0, 1], [1, 3], [2, 2]], dtype="<i8"))
    data = _replace_array(data, "node0", np.array([0, 1, 2], dtype="<i8"))
    (tmp_path / "ints.npz").write_bytes(data)
    flags = _replace_array(blob, "weights", np.array([[False, True], [True, True], [True, False]]))
    (tmp_path / "bools.npz").write_bytes(flags)
    for name in ("ints.npz", "bools.npz"):
        (got,) = cpp_load(probe, [tmp_path / name])
        assert_same(got, psom.load(tmp_path / name))


def _local_blob(tmp_path: Path) -> bytes:
    m = LocalPSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) + q[:, 1] ** 2],
                                [(0.0, 3.0), (-1.0, 1.0)], (6, 5), subgrid=(4, 2),
                                selection="shift", names=["a", "b", "y"])
    return psom.save(m, tmp_path / "local.npz").read_bytes()


def test_more_hostile_files_are_refused_like_python_refuses_them(probe, blob, tmp_path):
    local = _local_blob(tmp_path)
    cases: dict[str, tuple[bytes, str]] = {}
    W = np.load(io.BytesIO(members(blob)["weights.npy"]))
    cases["fortran order"] = (_replace_array(blob, "weights", W, fortran=True), "fortran")
    cases["2-D node axis"] = (_replace_array(blob, "node0", np.zeros((3, 1))), "inconsistent PSOM")
    cases["one node"] = (_replace_array(blob, "node0", np.zeros(1)), "inconsistent PSOM")
    cases["infinite node"] = (_replace_array(blob, "node0", np.array([0.0, 1.0, np.inf])),
                              "inconsistent PSOM")
    cases["domain of the wrong shape"] = (_replace_array(blob, "domain", np.zeros((3, 2))),
                                          "inconsistent PSOM")
    for key, value, phrase in [("subgrid", [7, 2], "inconsistent LocalPSOM"),
                               ("subgrid", [1], "inconsistent LocalPSOM"),
                               ("subgrid", [4, 2, 2], "inconsistent LocalPSOM"),
                               ("subgrid", 4, "inconsistent LocalPSOM"),
                               ("selection", "centred", "inconsistent LocalPSOM"),
                               ("selection", "sideways", "inconsistent LocalPSOM"),
                               ("selection", 3, "selection must be a string")]:
        head = header_of(local)
        head["state"][key] = value
        cases[f"{key} {value!r}"] = (with_header(local, head), phrase)
    head = header_of(blob)
    head["state"]["metadata"] = ["not", "a", "dict"]
    cases["metadata not an object"] = (with_header(blob, head), "metadata must be a JSON object")
    raw = json.dumps(header_of(blob)).replace('"state": {', '"state": {"deep": ' + "[" * 5000
                                              + "]" * 5000 + ", ", 1)
    parts = members(blob)
    parts["header.npy"] = npy(np.frombuffer(raw.encode(), np.uint8))
    cases["nested 5000 deep"] = (archive(parts), "not valid JSON")
    parts = members(blob)
    parts["header.npy"] = npy(np.frombuffer(b'{"format": "psom-model", "version": 2,', np.uint8))
    cases["truncated JSON"] = (archive(parts), "not valid JSON")
    paths = []
    for i, (data, _) in enumerate(cases.values()):
        paths.append(tmp_path / f"more{i}.npz")
        paths[-1].write_bytes(data)
    for got, path, (name, (_, phrase)) in zip(cpp_load(probe, paths), paths, cases.items()):
        with pytest.raises(ModelFileError, match=phrase):
            psom.load(path)
        assert got.get("type") == "ModelFileError", (name, got)
        assert phrase in got["message"], (name, got["message"])


def test_cpp_reads_strict_json_only(probe, blob, tmp_path):
    """Where the C++ loader is stricter than Python's json module: JSON that json.dumps never
    writes (NaN, repeated keys) is refused, with the reason."""
    text = json.dumps(header_of(blob))
    nan = text.replace('"state": {', '"state": {"x": NaN, ', 1)
    repeated = text.replace('"state": {', '"state": {"m": 1, ', 1)
    paths = []
    for i, raw in enumerate([nan, repeated]):
        parts = members(blob)
        parts["header.npy"] = npy(np.frombuffer(raw.encode(), np.uint8))
        paths.append(tmp_path / f"json{i}.npz")
        paths[-1].write_bytes(archive(parts))
    got = cpp_load(probe, paths)
    assert "not valid JSON (unexpected character" in got[0]["message"]
    assert 'duplicate key "m"' in got[1]["message"]


def test_big_header_and_directory_cost_no_quadratic_time(probe, model, blob, tmp_path):
    """A header of 40k state keys (Python ignores them: the model loads) and a directory of
    15k members (refused): both answered in well under a second of C++ time each."""
    import time

    text = json.dumps(header_of(blob))
    extra = ", ".join(f'"k{i}": {i}' for i in range(40_000))
    parts = members(blob)
    parts["header.npy"] = npy(np.frombuffer(
        text.replace('"state": {', '"state": {' + extra + ", ", 1).encode(), np.uint8))
    (tmp_path / "keys.npz").write_bytes(archive(parts))
    parts = members(blob)
    parts.update({f"x{i}.npy": b"" for i in range(15_000)})
    (tmp_path / "members.npz").write_bytes(archive(parts))
    start = time.perf_counter()
    keys, many = cpp_load(probe, [tmp_path / "keys.npz", tmp_path / "members.npz"])
    assert time.perf_counter() - start < 5.0  # a quadratic scan would take minutes
    assert_same(keys, psom.load(tmp_path / "keys.npz"))
    assert many["type"] == "ModelFileError" and "do not match the header" in many["message"]
    with pytest.raises(ModelFileError, match="do not match the header"):
        psom.load(tmp_path / "members.npz")


def _zip64_blob(blob: bytes) -> bytes:
    """The model rewritten with zip64 records (as zipfile writes them beyond 4 GiB): zip64
    extras in the directory for every size and offset, a zip64 end record and locator, and
    the classic end record's fields maxed out so that readers must follow the zip64 ones."""
    import struct

    parts = members(blob)
    limits = zipfile.ZIP64_LIMIT, zipfile.ZIP_FILECOUNT_LIMIT
    zipfile.ZIP64_LIMIT, zipfile.ZIP_FILECOUNT_LIMIT = 100, 2  # every field "too large"
    try:
        raw = bytearray(archive(parts))
    finally:
        zipfile.ZIP64_LIMIT, zipfile.ZIP_FILECOUNT_LIMIT = limits
    end = len(raw) - 22
    sig, disk, cd_disk, _, _, _, _, comment = struct.unpack("<4s4H2LH", raw[end:])
    raw[end:] = struct.pack("<4s4H2LH", sig, disk, cd_disk, 0xFFFF, 0xFFFF, 0xFFFFFFFF,
                            0xFFFFFFFF, comment)
    return bytes(raw)


def test_zip64_archives_load_and_their_damage_agrees_with_python(probe, model, blob, tmp_path):
    data = _zip64_blob(blob)
    assert data[-98:-94] == b"PK\x06\x06" and data[-42:-38] == b"PK\x06\x07"
    paths = [tmp_path / "zip64.npz"]
    paths[0].write_bytes(data)
    # every byte of the directory and the three end records, flipped (two ways)
    cd_start = data.index(b"PK\x01\x02")
    for i, pos in enumerate(range(cd_start, len(data))):
        for xor in (0x01, 0x80):
            raw = bytearray(data)
            raw[pos] ^= xor
            paths.append(tmp_path / f"z{i}_{xor}.npz")
            paths[-1].write_bytes(bytes(raw))
    got = cpp_load(probe, paths)
    assert_same(got[0], model)
    disagree = [(p.name, g) for g, p in zip(got[1:], paths[1:]) if not _agrees(g, p, model)]
    assert not disagree, disagree[:3]
    assert sum(g["ok"] for g in got[1:]) > 0  # flips of bytes no reader uses (timestamps)


def test_every_single_byte_flip_agrees_with_python(probe, model, blob, tmp_path):
    """Exhaustively: every byte of a saved model flipped (low and high bit), each file
    loaded by both; the C++ answer agrees with Python's (see _agrees)."""
    paths = []
    for pos in range(len(blob)):
        for xor in (0x01, 0x80):
            raw = bytearray(blob)
            raw[pos] ^= xor
            paths.append(tmp_path / f"f{pos}_{xor}.npz")
            paths[-1].write_bytes(bytes(raw))
    got = cpp_load(probe, paths)
    disagree = [(p.name, g) for g, p in zip(got, paths) if not _agrees(g, p, model)]
    assert not disagree, disagree[:3]
    loaded = sum(g["ok"] for g in got)
    assert 0 < loaded < len(paths) // 4  # timestamps and the like: few bytes nobody reads
