import hashlib
import io
import json
import os
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import psom
from psom import PSOM, ModelFileError
from psom.persistence import FORMAT_VERSION


@pytest.fixture(scope="module")
def model():
    return PSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) * q[:, 1], np.exp(q[:, 1])],
                              [(0.0, 1.0), (-0.5, 2.0)], (3, 4), spacing="chebyshev",
                              names=["a", "b", "y1", "y2"])


@pytest.fixture(scope="module")
def blob(model, tmp_path_factory):
    path = model.save(tmp_path_factory.mktemp("m") / "model.npz")
    return path.read_bytes()


def same(a: PSOM, b: PSOM) -> bool:
    return (a.weights.tobytes() == b.weights.tobytes() and a.names == b.names
            and len(a.nodes) == len(b.nodes)
            and all(x.tobytes() == y.tobytes() for x, y in zip(a.nodes, b.nodes)))


def load_bytes(data: bytes, tmp_path, name="x.npz"):
    path = tmp_path / name
    path.write_bytes(data)
    return psom.load(path)


def members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return {n: z.read(n) for n in z.namelist()}


def archive(parts: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, raw in parts.items():
            z.writestr(name, raw)
    return buf.getvalue()


def npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=True)
    return buf.getvalue()


def header_of(data: bytes) -> dict:
    return json.loads(np.load(io.BytesIO(members(data)["header.npy"])).tobytes())


def with_header(data: bytes, header: dict) -> bytes:
    parts = members(data)
    parts["header.npy"] = npy(np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
    return archive(parts)


def forged_npy_size(blob: bytes) -> bytes:
    """The model file ``blob`` with a forged weights.npy header (and header entry) claiming
    a (10**6, 10**6, 4) array inside a small member."""
    parts = members(blob)
    big = np.lib.format.header_data_from_array_1_0(np.zeros((3, 4, 4)))
    big["shape"] = (10**6, 10**6, 4)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, big)
    parts["weights.npy"] = buf.getvalue() + b"\0" * 64
    head = header_of(blob)
    head["arrays"]["weights"]["shape"] = [10**6, 10**6, 4]
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    return archive(parts)


def junk_between_members(blob: bytes) -> bytes:
    """The model file ``blob`` rebuilt with four junk bytes between its first two members
    (an otherwise consistent zip: its directory knows)."""
    parts = members(blob)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for i, (name, raw) in enumerate(parts.items()):
            if i == 1:
                buf.write(b"junk")
                z.start_dir = buf.tell()  # the next member starts after the junk
            z.writestr(name, raw)
    return buf.getvalue()


def test_round_trip_is_bit_exact(model, tmp_path):
    path = psom.save(model, tmp_path / "m.npz")
    back = psom.load(path)
    assert type(back) is PSOM and same(back, model)
    assert back.metric_weights.tobytes() == model.metric_weights.tobytes()
    q = np.array([[0.3, np.nan, np.nan, 2.0], [np.nan, 1.2, 0.4, np.nan]])
    assert np.array_equal(back.complete(q).x, model.complete(q).x)


def test_round_trip_without_names_and_one_axis(tmp_path):
    m = PSOM([[0.0, 1.0], [1.0, 3.0], [2.0, 2.0]], nodes=[[0.0, 0.25, 1.0]])
    back = psom.load(m.save(tmp_path / "m.npz"))
    assert back.names is None and same(back, m)


def test_local_psom_round_trip_keeps_its_window_rule(tmp_path):
    from psom._local import LocalPSOM

    m = LocalPSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) + q[:, 1] ** 2],
                                [(0.0, 3.0), (-1.0, 1.0)], (6, 5), subgrid=(4, 2),
                                selection="shift", spacing="chebyshev", names=["a", "b", "y"])
    back = psom.load(m.save(tmp_path / "local.npz"))
    assert type(back) is LocalPSOM and same(back, m)
    assert back.subgrid == (4, 2) and back.selection == "shift"
    q = np.array([[np.nan, 0.2, 1.1], [2.5, np.nan, 0.4]])
    assert back.complete(q).x.tobytes() == m.complete(q).x.tobytes()


def test_meta_psom_round_trip(tmp_path):
    from psom._meta import MetaPSOM

    c = np.array([[0.0], [1.0], [2.0]])
    meta = MetaPSOM.invest(c, np.hstack([1 + c, c ** 2]))
    back = psom.load(psom.save(meta, tmp_path / "meta.npz"))
    assert type(back) is MetaPSOM and back.n_context == 1 and same(back.psom, meta.psom)
    assert np.array_equal(back.predict([0.5])[0], meta.predict([0.5])[0])


def test_save_writes_no_pickle_and_numpy_reads_it_safely(model, blob):
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        assert set(z.files) == {"header", "weights", "domain", "node0", "node1"}
        assert np.array_equal(z["weights"], model.weights)
    head = header_of(blob)
    assert head["version"] == FORMAT_VERSION and head["class"] == "PSOM"
    assert head["state"]["names"] == ["a", "b", "y1", "y2"]


def test_save_rejects_unregistered_class(tmp_path):
    class Other:
        pass

    with pytest.raises(TypeError, match="no persistence codec"):
        psom.save(Other(), tmp_path / "o.npz")


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        psom.load(tmp_path / "nope.npz")


@pytest.mark.parametrize("data, match", [
    (b"", "not a psom model file"),
    (b"hello world, not a zip archive", "not a psom model file"),
    (archive({"weights.npy": npy(np.zeros((2, 2)))}), "no header member"),
    (archive({"header.npy": npy(np.frombuffer(b'{"format": "other"}', np.uint8))}),
     "header format"),
    (archive({"header.npy": npy(np.frombuffer(b"\xff\xfe{", np.uint8))}), "not valid JSON"),
    (archive({"notes.txt": b"hi"}), "unexpected archive member"),
])
def test_non_model_files_are_rejected(data, match, tmp_path):
    with pytest.raises(ModelFileError, match=match):
        load_bytes(data, tmp_path)


def test_plain_npz_of_arrays_is_rejected(tmp_path):
    np.savez(tmp_path / "plain.npz", weights=np.zeros((3, 2)), node0=np.arange(3.0))
    with pytest.raises(ModelFileError, match="no header member"):
        psom.load(tmp_path / "plain.npz")


def test_future_version_is_rejected(blob, tmp_path):
    head = header_of(blob)
    head["version"] = FORMAT_VERSION + 1
    with pytest.raises(ModelFileError, match="newer than this psom reads"):
        load_bytes(with_header(blob, head), tmp_path)


def test_unknown_class_is_rejected(blob, tmp_path):
    head = header_of(blob)
    head["class"] = "os.system"
    with pytest.raises(ModelFileError, match="unknown model class"):
        load_bytes(with_header(blob, head), tmp_path)


def test_tampered_array_fails_its_checksum(blob, tmp_path):
    parts = members(blob)
    W = np.load(io.BytesIO(parts["weights.npy"])).copy()
    W[0, 0, 2] += 1e-12
    parts["weights.npy"] = npy(W)  # a consistent zip (fresh CRC), but the header hash is stale
    with pytest.raises(ModelFileError, match="checksum"):
        load_bytes(archive(parts), tmp_path)


def test_absurd_shape_in_header_allocates_nothing(blob, tmp_path):
    head = header_of(blob)
    head["arrays"]["weights"]["shape"] = [10**9, 10**9, 4]
    with pytest.raises(ModelFileError, match="shape"):
        load_bytes(with_header(blob, head), tmp_path)
    with pytest.raises(ModelFileError, match="declares"):
        load_bytes(forged_npy_size(blob), tmp_path)


def test_object_array_member_is_rejected_without_unpickling(blob, tmp_path):
    parts = members(blob)
    parts["weights.npy"] = npy(np.array([{"evil": 1}], dtype=object))
    with pytest.raises(ModelFileError):
        load_bytes(archive(parts), tmp_path)


def test_inconsistent_content_is_reported(blob, tmp_path):
    parts = members(blob)
    bad = np.array([0.0, 1.0, 0.5, 2.0])  # not increasing: the PSOM's own validation says no
    parts["node1.npy"] = npy(bad)
    head = header_of(blob)

    head["arrays"]["node1"]["sha256"] = hashlib.sha256(bad.tobytes()).hexdigest()
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    with pytest.raises(ModelFileError, match="inconsistent PSOM"):
        load_bytes(archive(parts), tmp_path)
    head["state"]["names"] = ["a", "b"]
    head["arrays"]["node1"] = header_of(blob)["arrays"]["node1"]
    parts = members(blob)
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    with pytest.raises(ModelFileError, match="inconsistent PSOM"):
        load_bytes(archive(parts), tmp_path)


_fast = settings(max_examples=150, deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


@_fast
@given(data=st.data())
def test_random_byte_corruption_is_detected_or_harmless(model, blob, tmp_path, data):
    flips = data.draw(st.lists(st.tuples(st.integers(0, len(blob) - 1), st.integers(1, 255)),
                               min_size=1, max_size=4))
    raw = bytearray(blob)
    for pos, xor in flips:
        raw[pos] ^= xor
    try:
        back = load_bytes(bytes(raw), tmp_path)
    except ModelFileError:
        return
    # a flip in bytes no reader uses (timestamps, ...) may leave the model intact, never altered
    assert same(back, model)


@_fast
@given(cut=st.integers(0, 10**6))
def test_truncation_is_detected(blob, tmp_path, cut):
    with pytest.raises(ModelFileError):
        load_bytes(blob[:cut % len(blob)], tmp_path)


@_fast
@given(data=st.data())
def test_inserted_bytes_are_detected_or_harmless(model, blob, tmp_path, data):
    pos = data.draw(st.integers(0, len(blob)))
    junk = data.draw(st.binary(min_size=1, max_size=16))
    try:
        back = load_bytes(blob[:pos] + junk + blob[pos:], tmp_path)
    except ModelFileError:
        return
    assert same(back, model)


# ---------------------------------------------------------------------- format version 2
DATA = __import__("pathlib").Path(__file__).parent / "data"


def test_domain_is_persisted(tmp_path):
    m = PSOM.from_function(np.sin, [(0.0, 2.0)], [4], spacing="chebyshev")
    assert m.domain.tolist() != [[m.nodes[0][0], m.nodes[0][-1]]]  # ranges, not the node box
    back = psom.load(m.save(tmp_path / "m.npz"))
    assert back.domain.tobytes() == m.domain.tobytes()
    assert header_of((tmp_path / "m.npz").read_bytes())["version"] == 2


def test_meta_psom_keeps_the_domain_of_its_psom(tmp_path):
    from psom._meta import MetaPSOM

    inner = PSOM([[0.0, 1.0], [1.0, 2.0], [2.0, 5.0]], domain=[(-0.5, 0.5)])
    back = psom.load(psom.save(MetaPSOM(inner, 1), tmp_path / "meta.npz"))
    assert back.psom.domain.tolist() == [[-0.5, 0.5]]


@pytest.mark.parametrize("name, cls", [("model_v1.npz", "PSOM"), ("local_v1.npz", "LocalPSOM"),
                                       ("meta_v1.npz", "MetaPSOM")])
def test_version_1_files_load_with_the_node_box_as_domain(name, cls):
    """Files written by psom before the domain was persisted (format version 1)."""
    raw = (DATA / name).read_bytes()
    assert header_of(raw)["version"] == 1 and "domain" not in header_of(raw)["arrays"]
    back = psom.load(DATA / name)
    assert type(back).__name__ == cls
    inner = getattr(back, "psom", back)
    assert inner.domain.tolist() == [[a[0], a[-1]] for a in inner.nodes]


def test_version_1_file_reproduces_the_model_it_was_written_from():
    m = PSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]) * q[:, 1]],
                           [(0.0, 1.0), (-0.5, 2.0)], (3, 4), spacing="chebyshev",
                           names=["a", "b", "y"])
    back = psom.load(DATA / "model_v1.npz")
    assert back.weights.tobytes() == m.weights.tobytes() and back.names == m.names


def test_version_2_file_without_domain_is_refused(blob, tmp_path):
    parts = members(blob)
    del parts["domain.npy"]
    head = header_of(blob)
    del head["arrays"]["domain"]
    parts["header.npy"] = npy(np.frombuffer(json.dumps(head).encode(), np.uint8))
    with pytest.raises(ModelFileError, match="domain"):
        load_bytes(archive(parts), tmp_path)


# ---------------------------------------------------------------------- what is read
def test_junk_between_members_is_refused(blob, tmp_path):
    """A gap between two members of an otherwise consistent zip (its directory knows)."""
    data = junk_between_members(blob)
    assert members(data) == members(blob)
    with pytest.raises(ModelFileError, match="unexpected data at byte"):
        load_bytes(data, tmp_path)


@pytest.mark.skipif(os.name != "posix", reason="needs sparse files")
def test_big_sparse_prefix_is_refused_without_reading_it(blob, tmp_path):
    """A 3 GiB hole followed by a model: refused from the end record, nothing read."""
    path = tmp_path / "sparse.npz"
    with open(path, "wb") as fh:
        fh.truncate(3 * 2 ** 30)
        fh.seek(0, 2)
        fh.write(blob)
    import time
    import tracemalloc

    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ModelFileError, match="does not span"):
            psom.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 ** 20
    assert time.perf_counter() - start < 5.0  # seconds, not the 16 s of reading it all


def test_load_peaks_at_about_twice_the_model(tmp_path):
    """Members are read straight into their arrays: the file is never held in memory."""
    import tracemalloc

    m = PSOM(np.random.default_rng(0).normal(size=(64, 64, 256)))  # 8 MiB of weights
    path = m.save(tmp_path / "big.npz")
    tracemalloc.start()
    try:
        back = psom.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert back.weights.tobytes() == m.weights.tobytes()
    assert peak <= 2 * path.stat().st_size + 2 ** 20  # the copy the model owns, plus a chunk
