"""Saving and loading models: one ``.npz`` archive of raw arrays plus a JSON header, never pickle.

Layout of a model file (a zip archive, members stored uncompressed):

``header.npy``
    A 1-D uint8 array holding UTF-8 JSON: ``{"format": "psom-model", "version": 1,
    "class": "PSOM", "state": {...}, "arrays": {name: {"dtype", "shape", "sha256"}}}``.
    ``state`` holds the class's scalars, names and options.
``<name>.npy``
    One member per array listed in the header (weights, node axes, ...).

Loading trusts nothing: the archive must hold exactly the members the header lists,
each of the declared dtype (plain numeric only, so no object arrays) and shape, whose
byte count is checked against the member size before anything is allocated; every
array's SHA-256 must match the header, and the class's own validation runs last.
Any failure raises [`psom.errors.ModelFileError`][]. Nothing in the file is ever
executed or unpickled.

Each model class contributes a codec (``to_state``/``from_state``) to a small registry
keyed by class name, so new classes are added with [`register`][psom.persistence.register].
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ModelFileError
from .local import LocalPSOM
from .manifold import PSOM

__all__ = ["save", "load", "register", "FORMAT", "FORMAT_VERSION"]

FORMAT = "psom-model"
FORMAT_VERSION = 1
_HEADER = "header"
_MAX_HEADER_BYTES = 1 << 20
#: Plain numeric dtypes only: an object or structured dtype in a file is rejected outright.
_DTYPES = {"<f8": np.dtype("<f8"), "<i8": np.dtype("<i8"), "|b1": np.dtype("|b1")}

State = tuple[dict, dict[str, np.ndarray]]
#: What zipfile and the .npy header parser raise on damaged bytes (found by fuzzing: a
#: flipped "version needed" byte gives NotImplementedError, a flipped flag RuntimeError).
_ZIP_ERRORS = (zipfile.BadZipFile, OSError, EOFError, ValueError, KeyError, struct.error,
               NotImplementedError, RuntimeError, OverflowError, zlib.error)


@dataclass(frozen=True)
class _Codec:
    cls: type
    to_state: Callable[[object], State]
    from_state: Callable[[dict, dict[str, np.ndarray]], object]


_CODECS: dict[str, _Codec] = {}


def register(cls: type, to_state: Callable[[object], State],
             from_state: Callable[[dict, dict[str, np.ndarray]], object]) -> None:
    """Make a model class persistable.

    Parameters
    ----------
    cls : type
        The class; files record ``cls.__name__``.
    to_state : callable
        ``model -> (state, arrays)``: a JSON-serialisable dict and a dict of numeric
        ndarrays (float64, int64 or bool) that together determine the model exactly.
    from_state : callable
        ``(state, arrays) -> model``, validating like a fresh construction; raise
        ``ValueError`` (every [`psom.errors.PSOMError`][] is one), ``KeyError`` or
        ``TypeError`` for inconsistent content (reported as
        [`ModelFileError`][psom.errors.ModelFileError]). It must never execute anything the
        file names.

    Examples
    --------
    >>> from psom.persistence import _CODECS
    >>> "PSOM" in _CODECS
    True
    """
    _CODECS[cls.__name__] = _Codec(cls, to_state, from_state)


# ---------------------------------------------------------------------- PSOM codecs
def _psom_to_state(model: PSOM) -> State:
    arrays = {"weights": model.weights, "domain": model.domain}
    arrays.update({f"node{v}": axis for v, axis in enumerate(model.nodes)})
    state = {"m": model.m, "d": model.d,
             "names": None if model.names is None else list(model.names)}
    return state, arrays


def _psom_args(state: dict, arrays: dict[str, np.ndarray]) -> tuple:
    m, d = _int(state["m"], "m"), _int(state["d"], "d")
    W = arrays["weights"]
    if W.shape[-1:] != (d,) or W.ndim != m + 1:
        raise ModelFileError(f"weights of shape {W.shape} do not match m = {m}, d = {d}")
    names = state["names"]
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) for n in names)):
        raise ModelFileError("component names must be a list of strings or null")
    # files written before the domain was persisted: the node box, the default
    return W, [arrays[f"node{v}"] for v in range(m)], names, arrays.get("domain")


def _psom_from_state(state: dict, arrays: dict[str, np.ndarray]) -> PSOM:
    W, nodes, names, domain = _psom_args(state, arrays)
    return PSOM(W, nodes, names=names, domain=domain)


def _local_to_state(model: LocalPSOM) -> State:
    state, arrays = _psom_to_state(model)
    state.update(subgrid=list(model.subgrid), selection=model.selection)
    return state, arrays


def _local_from_state(state: dict, arrays: dict[str, np.ndarray]) -> LocalPSOM:
    W, nodes, names, domain = _psom_args(state, arrays)
    subgrid = [_int(n, "subgrid size") for n in state["subgrid"]]
    if not isinstance(state["selection"], str):
        raise ModelFileError(f"selection must be a string, got {state['selection']!r}")
    return LocalPSOM(W, nodes, subgrid=subgrid, selection=state["selection"], names=names,
                     domain=domain)


register(PSOM, _psom_to_state, _psom_from_state)
register(LocalPSOM, _local_to_state, _local_from_state)


def _int(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ModelFileError(f"{what} must be a non-negative integer, got {value!r}")
    return value


# ---------------------------------------------------------------------- writing
def save(model, path: str | os.PathLike) -> Path:
    """Write ``model`` to ``path`` as a single ``.npz`` file (no pickle).

    The file is written to a temporary name next to ``path`` and renamed, so an
    interrupted save never leaves a half-written model behind.

    Parameters
    ----------
    model : PSOM or another registered model class
    path : str or path-like
        Target file; used as given (no suffix is appended).

    Returns
    -------
    Path
        The path written.

    Examples
    --------
    >>> import tempfile, os
    >>> model = PSOM([[0.0, 1.0], [1.0, 3.0]], names=["a", "b"])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = save(model, os.path.join(tmp, "m.npz"))
    ...     np.array_equal(load(p).weights, model.weights)
    True
    """
    codec = _CODECS.get(type(model).__name__)
    if codec is None or codec.cls is not type(model):
        raise TypeError(f"cannot save a {type(model).__name__}: no persistence codec is "
                        f"registered for it (known: {sorted(_CODECS)})")
    state, arrays = codec.to_state(model)
    table = {}
    clean = {}
    for name, arr in arrays.items():
        a = np.ascontiguousarray(arr)
        key = a.dtype.str
        if key not in _DTYPES:
            raise TypeError(f"array {name!r} has dtype {a.dtype}; expected one of {list(_DTYPES)}")
        clean[name] = a
        table[name] = {"dtype": key, "shape": list(a.shape),
                       "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    header = {"format": FORMAT, "version": FORMAT_VERSION, "class": type(model).__name__,
              "state": state, "arrays": table}
    blob = np.frombuffer(json.dumps(header, sort_keys=True).encode("utf-8"), dtype=np.uint8)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, allow_pickle=False, **{_HEADER: blob}, **clean)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path


# ---------------------------------------------------------------------- reading
def load(path: str | os.PathLike):
    """Read a model written by [`save`][psom.save], validating every byte that matters.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    PSOM or another registered model class

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ModelFileError
        If the file is not a psom model, is corrupt, truncated or tampered with,
        or was written by a newer format version.

    Examples
    --------
    >>> import tempfile, os
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = os.path.join(tmp, "junk.npz")
    ...     _ = open(p, "wb").write(b"not a model")
    ...     load(p)
    Traceback (most recent call last):
    ...
    psom.errors.ModelFileError: ...junk.npz is not a psom model file (not an .npz archive)
    """
    path = Path(path)
    data = path.read_bytes()
    where = str(path)
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except _ZIP_ERRORS as exc:
        raise ModelFileError(f"{where} is not a psom model file (not an .npz archive)") from exc
    try:
        with archive:
            header, arrays = _read_archive(archive, len(data), where)
    except ModelFileError:
        raise
    except _ZIP_ERRORS as exc:
        raise ModelFileError(f"{where} is corrupt or truncated: {exc}") from exc
    codec = _CODECS[header["class"]]
    try:
        model = codec.from_state(header["state"], arrays)
    except ModelFileError as exc:
        raise ModelFileError(f"{where}: {exc}") from exc
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise ModelFileError(f"{where} holds an inconsistent {header['class']} "
                             f"({type(exc).__name__}: {exc})") from exc
    if not isinstance(model, codec.cls):
        raise ModelFileError(f"{where}: the {header['class']} codec returned a "
                             f"{type(model).__name__}")
    return model


def _read_archive(archive: zipfile.ZipFile, file_size: int, where: str) -> State:
    members = {}
    for info in archive.infolist():
        if not info.filename.endswith(".npy"):
            raise ModelFileError(f"{where}: unexpected archive member {info.filename!r}")
        if info.compress_type != zipfile.ZIP_STORED or info.file_size > file_size:
            raise ModelFileError(f"{where}: member {info.filename!r} is compressed or larger "
                                 "than the file; psom writes stored members only")
        members[info.filename[:-4]] = info
    if _HEADER not in members:
        raise ModelFileError(f"{where} is not a psom model file (no header member)")
    blob = _read_member(archive, members[_HEADER], np.dtype("|u1"), None, where)
    header = _parse_header(blob, where)
    table = header["arrays"]
    extra = set(members) - set(table) - {_HEADER}
    missing = set(table) - set(members)
    if extra or missing:
        raise ModelFileError(f"{where}: archive members do not match the header "
                             f"(missing {sorted(missing)}, unexpected {sorted(extra)})")
    arrays = {}
    for name, spec in table.items():
        arr = _read_member(archive, members[name], _DTYPES[spec["dtype"]], spec["shape"],
                           where)
        if hashlib.sha256(arr.tobytes()).hexdigest() != spec["sha256"]:
            raise ModelFileError(f"{where}: array {name!r} does not match its checksum "
                                 "(tampered or corrupt)")
        arrays[name] = arr
    return header, arrays


def _parse_header(blob: np.ndarray, where: str) -> dict:
    try:
        header = json.loads(blob.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ModelFileError(f"{where}: the header is not valid JSON ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(f"{where} is not a psom model file (header format is not "
                             f"{FORMAT!r})")
    version = header.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ModelFileError(f"{where}: invalid format version {version!r}")
    if version > FORMAT_VERSION:
        raise ModelFileError(f"{where} uses format version {version}, newer than this psom "
                             f"reads ({FORMAT_VERSION}); upgrade psom to load it")
    cls = header.get("class")
    if not isinstance(cls, str) or cls not in _CODECS:
        raise ModelFileError(f"{where}: unknown model class {cls!r}; known: {sorted(_CODECS)}")
    if not isinstance(header.get("state"), dict) or not isinstance(header.get("arrays"), dict):
        raise ModelFileError(f"{where}: header lacks the 'state' or 'arrays' table")
    for name, spec in header["arrays"].items():
        ok = (isinstance(name, str) and name != _HEADER and isinstance(spec, dict)
              and spec.get("dtype") in _DTYPES and isinstance(spec.get("shape"), list)
              and all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n
                      for n in spec["shape"])
              and len(spec["shape"]) <= 32 and isinstance(spec.get("sha256"), str))
        if not ok:
            raise ModelFileError(f"{where}: malformed header entry for array {name!r}")
    return header


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, dtype: np.dtype,
                 shape: list[int] | None, where: str) -> np.ndarray:
    """Read one .npy member, checking its declared size before allocating anything."""
    with archive.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            npy_shape, fortran, npy_dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            npy_shape, fortran, npy_dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise ModelFileError(f"{where}: member {info.filename!r} has .npy version {version}")
        if npy_dtype != dtype or fortran:
            raise ModelFileError(f"{where}: member {info.filename!r} has dtype {npy_dtype} "
                                 f"(fortran={fortran}); expected C-ordered {dtype}")
        if shape is None:
            if len(npy_shape) != 1 or npy_shape[0] > _MAX_HEADER_BYTES:
                raise ModelFileError(f"{where}: header member has shape {npy_shape}")
        elif list(npy_shape) != shape:
            raise ModelFileError(f"{where}: member {info.filename!r} has shape {npy_shape}, "
                                 f"the header says {tuple(shape)}")
        count = 1
        for n in npy_shape:
            count *= n
        nbytes = count * dtype.itemsize
        if nbytes != info.file_size - fh.tell():
            raise ModelFileError(f"{where}: member {info.filename!r} declares {nbytes} bytes of "
                                 f"data but holds {info.file_size - fh.tell()} (truncated or "
                                 "tampered)")
        raw = fh.read(nbytes)
    if len(raw) != nbytes:
        raise ModelFileError(f"{where}: member {info.filename!r} is truncated")
    return np.frombuffer(raw, dtype=dtype).reshape(npy_shape)
