"""Saving and loading models: one ``.npz`` archive of raw arrays plus a JSON header, never pickle.

Layout of a model file (a zip archive, members stored uncompressed):

``header.npy``
    A 1-D uint8 array holding UTF-8 JSON: ``{"format": "psom-model", "version": 2,
    "class": "PSOM", "state": {...}, "arrays": {name: {"dtype", "shape", "sha256"}}}``.
    ``state`` holds the class's scalars, names and options, and ``metadata``: the
    model's JSON ``metadata`` dict (omitted when empty; files without it load with {}).
``<name>.npy``
    One member per array listed in the header: ``weights``, the node axes ``node0``,
    ``node1``, ... and ``domain``, the (m, 2) working range (`psom.PSOM.domain`).

Versions: 2 added ``domain``. Files of version 1 still load; their domain is the node
box, the default of a model built without one.

Loading checks the file's integrity: it must be a regular file holding one zip archive
and nothing else (no data before, between or after the members); the archive must hold
exactly the members the header lists, each of the declared dtype (plain numeric only, so
no object arrays) and shape, whose byte count is checked against the member size before
anything is allocated; every member's CRC-32 and every array's SHA-256 must match, and
the class's own validation runs last. Any failure raises [`psom.errors.ModelFileError`][].
Nothing in the file is ever executed or unpickled. The checksums detect corruption, not
tampering: whoever can rewrite a file can recompute them (see [`load`][psom.persistence.load]).

Each model class contributes a codec (``to_state``/``from_state``) to a small registry
keyed by class name, so new classes are added with [`register`][psom.persistence.register].
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, BinaryIO

import numpy as np

from ._validation import check_memory
from .errors import ModelFileError, ModelTypeError, OptionError, ResourceError
from ._local import LocalPSOM
from ._manifold import PSOM

if TYPE_CHECKING:
    from ._meta import MetaPSOM

__all__ = ["save", "load", "register", "CODECS", "FORMAT", "FORMAT_VERSION"]

FORMAT = "psom-model"
FORMAT_VERSION = 2
_HEADER = "header"
_MAX_HEADER_BYTES = 1 << 20
#: A psom file has a few dozen members; their directory is a few kilobytes.
_MAX_DIRECTORY_BYTES = 1 << 20
_READ_CHUNK = 1 << 20
#: Zip records (APPNOTE 4.3): end of central directory, its zip64 form and locator, and
#: the local file header in front of each member.
_EOCD = struct.Struct("<4s4H2LH")
_ZIP64_EOCD = struct.Struct("<4sQ2H2L4Q")
_ZIP64_LOCATOR = struct.Struct("<4sLQL")
_LOCAL_HEADER = struct.Struct("<4s2B4HL2L2H")
#: Plain numeric dtypes only: an object or structured dtype in a file is rejected outright.
_DTYPES = {"<f8": np.dtype("<f8"), "<i8": np.dtype("<i8"), "|b1": np.dtype("|b1")}

State = tuple[dict, dict[str, np.ndarray]]
#: What zipfile and the .npy header parser raise on damaged bytes (found by fuzzing: a
#: flipped "version needed" byte gives NotImplementedError, a flipped flag RuntimeError).
_ZIP_ERRORS = (zipfile.BadZipFile, OSError, EOFError, ValueError, KeyError, struct.error,
               NotImplementedError, RuntimeError, OverflowError, zlib.error)


@dataclass(frozen=True)
class _Codec:
    cls: type[Any]
    to_state: Callable[[Any], State]
    from_state: Callable[[dict, dict[str, np.ndarray]], object]


#: The registered model classes by name: how each becomes a state and back (`register`).
CODECS: dict[str, _Codec] = {}


def register(cls: type, to_state: Callable[[Any], State],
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
    >>> from psom.persistence import CODECS
    >>> "PSOM" in CODECS
    True
    """
    CODECS[cls.__name__] = _Codec(cls, to_state, from_state)


# ---------------------------------------------------------------------- PSOM codecs
def _psom_to_state(model: PSOM) -> State:
    arrays = {"weights": model.weights, "domain": model.domain}
    arrays.update({f"node{v}": axis for v, axis in enumerate(model.nodes)})
    state = {"m": model.m, "d": model.d,
             "names": None if model.names is None else list(model.names)}
    metadata = saved_metadata(model.metadata)
    if metadata:
        state["metadata"] = metadata
    return state, arrays


def saved_metadata(metadata: object, name: str = "model.metadata") -> dict:
    """``metadata`` as it is saved, checked to load back equal: a dict with str keys of
    None, bool, int, finite float, str, list and such dicts (JSON's own types).

    Anything JSON would change on the way (an int key becomes a str, a tuple a list, NaN
    is no JSON) or cannot hold (objects, arrays) is refused with
    `psom.errors.OptionError` naming where it sits: saving refuses what could not load
    equal, rather than losing it or writing a file that fails to load.
    """
    if not isinstance(metadata, dict):
        raise OptionError(f"{name} must be a dict (JSON object) with str keys, got "
                          f"{type(metadata).__name__} {_short(metadata)}")
    _check_json(metadata, name)
    return json.loads(json.dumps(metadata, allow_nan=False))


def _check_json(value: object, where: str) -> None:
    if value is None or isinstance(value, (bool, str)):
        return
    if isinstance(value, (int, float)) and type(value) in (int, float):
        if isinstance(value, float) and not np.isfinite(value):
            raise OptionError(f"{where} is {value!r}; JSON holds finite numbers only")
        return
    if isinstance(value, list):
        for i, item in enumerate(value):
            _check_json(item, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise OptionError(f"{where} has the key {key!r} ({type(key).__name__}); JSON "
                                  f"object keys are strings, so it would load as "
                                  f"{str(key)!r}: use str keys")
            _check_json(item, f"{where}[{key!r}]")
        return
    hint = " (a tuple would load as a list: use a list)" if isinstance(value, tuple) else ""
    raise OptionError(f"{where} is a {type(value).__name__} {_short(value)}{hint}; metadata "
                      "holds None, bool, int, float, str, list and dict only (what JSON loads "
                      "back equal)")


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _psom_args(state: dict, arrays: dict[str, np.ndarray]) -> tuple:
    m, d = _int(state["m"], "m"), _int(state["d"], "d")
    W = arrays["weights"]
    if W.shape[-1:] != (d,) or W.ndim != m + 1:
        raise ModelFileError(f"weights of shape {W.shape} do not match m = {m}, d = {d}")
    names = state["names"]
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) for n in names)):
        raise ModelFileError("component names must be a list of strings or null")
    return W, [arrays[f"node{v}"] for v in range(m)], names, arrays["domain"]


def loaded_metadata(state: dict) -> dict:
    """The ``metadata`` of a loaded state ({} when the file has none)."""
    return _metadata(state)


def _metadata(state: dict) -> dict:
    metadata = state.get("metadata", {})
    if not isinstance(metadata, dict):
        raise ModelFileError(f"metadata must be a JSON object, got {metadata!r}")
    return metadata


def _psom_from_state(state: dict, arrays: dict[str, np.ndarray]) -> PSOM:
    W, nodes, names, domain = _psom_args(state, arrays)
    model = PSOM(W, nodes, names=names, domain=domain)
    model.metadata = _metadata(state)
    return model


def _local_to_state(model: LocalPSOM) -> State:
    state, arrays = _psom_to_state(model)
    state.update(subgrid=list(model.subgrid), selection=model.selection)
    return state, arrays


def _local_from_state(state: dict, arrays: dict[str, np.ndarray]) -> LocalPSOM:
    W, nodes, names, domain = _psom_args(state, arrays)
    subgrid = [_int(n, "subgrid size") for n in state["subgrid"]]
    if not isinstance(state["selection"], str):
        raise ModelFileError(f"selection must be a string, got {state['selection']!r}")
    model = LocalPSOM(W, nodes, subgrid=subgrid, selection=state["selection"], names=names,
                      domain=domain)
    model.metadata = _metadata(state)
    return model


register(PSOM, _psom_to_state, _psom_from_state)
register(LocalPSOM, _local_to_state, _local_from_state)


def _domain_from_nodes(state: dict, arrays: dict[str, np.ndarray]) -> State:
    """Version 1 to 2: files without a domain get the node box, the default domain."""
    axes: list[np.ndarray] = []
    while f"node{len(axes)}" in arrays:
        axes.append(arrays[f"node{len(axes)}"])
    box = np.array([[axis[0], axis[-1]] for axis in axes], dtype=float)
    return state, {**arrays, "domain": box}


#: Upgrades of a file's content from version v to v + 1, applied in turn on load.
_UPGRADES: dict[int, Callable[[dict, dict[str, np.ndarray]], State]] = {1: _domain_from_nodes}


def _int(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ModelFileError(f"{what} must be a non-negative integer, got {value!r}")
    return value


# ---------------------------------------------------------------------- writing
def save(model: object, path: str | os.PathLike) -> Path:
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
    codec = CODECS.get(type(model).__name__)
    if codec is None or codec.cls is not type(model):
        raise ModelTypeError(f"cannot save a {type(model).__name__}: no persistence codec is "
                             f"registered for it (known: {sorted(CODECS)})")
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
                       "sha256": hashlib.sha256(_raw_bytes(a)).hexdigest()}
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
def load(path: str | os.PathLike) -> PSOM | MetaPSOM | Any:
    """Read a model written by [`save`][psom.save], validating every byte that matters.

    What loading guarantees: **integrity against corruption**. A file that was truncated,
    padded, or had bytes changed, inserted or removed either fails with
    `psom.errors.ModelFileError` or (where the change hit bytes no reader uses, such as
    a timestamp) loads the identical model; nothing in the file is executed or unpickled,
    and nothing is allocated beyond what the archive's own sizes justify. Loading does
    **not** guarantee authenticity: the checksums are stored in the file itself, so someone
    who rewrites a file can recompute them. Only load files from sources you trust to
    give you the model they say it is, or verify them by other means (a signature or a
    hash kept elsewhere).

    The file is read in place, member by member (peak memory about twice the model's
    arrays, never the whole file at once). It must be a regular file holding exactly one
    zip archive: nothing before it, nothing after it, no gaps between its members.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    PSOM (or LocalPSOM), MetaPSOM, or another registered model class

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ModelFileError
        If ``path`` is not a regular file (a directory, FIFO or device), is not a psom
        model, is corrupt, truncated, has data around the archive, or was written by a
        newer format version.
    ResourceError
        If an array of the file is larger than the memory limit (`psom.set_memory_limit`).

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
    where = str(path)
    with _open_regular(path, where) as fh:
        size = os.fstat(fh.fileno()).st_size
        try:
            cd_offset = _check_archive_end(fh, size, where)
            archive = zipfile.ZipFile(fh)
        except ModelFileError:
            raise
        except _ZIP_ERRORS as exc:
            raise ModelFileError(f"{where} is not a psom model file (not an .npz archive)") \
                from exc
        try:
            with archive:
                _check_members_tile(fh, archive, cd_offset, where)
                header, arrays = _read_archive(archive, size, where)
        except (ModelFileError, ResourceError):
            raise
        except _ZIP_ERRORS as exc:
            raise ModelFileError(f"{where} is corrupt or truncated: {exc}") from exc
    codec = CODECS[header["class"]]
    state = header["state"]
    try:
        for version in range(header["version"], FORMAT_VERSION):
            state, arrays = _UPGRADES[version](state, arrays)
        model = codec.from_state(state, arrays)
    except ModelFileError as exc:
        raise ModelFileError(f"{where}: {exc}") from exc
    except ResourceError:
        raise
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise ModelFileError(f"{where} holds an inconsistent {header['class']} "
                             f"({type(exc).__name__}: {exc})") from exc
    if not isinstance(model, codec.cls):
        raise ModelFileError(f"{where}: the {header['class']} codec returned a "
                             f"{type(model).__name__}")
    return model


_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def _open_regular(path: Path, where: str) -> BinaryIO:
    """Open ``path`` for reading, refusing anything but a regular file.

    O_NONBLOCK keeps the open of a FIFO from waiting for a writer; the type is checked on
    the open descriptor, so the file cannot be swapped between the check and the read.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except IsADirectoryError as exc:
        raise ModelFileError(f"{where} is a directory, not a model file; psom reads models "
                             "from regular files only") from exc
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")
        raise ModelFileError(f"{where} is {kind}, not a model file; psom reads models from "
                             "regular files only")
    if flags & getattr(os, "O_NONBLOCK", 0):
        os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def _check_archive_end(fh: BinaryIO, size: int, where: str) -> int:
    """Check that the file ends with the archive's end record, right after its central
    directory (nothing appended, no archive comment); return the directory's offset."""
    if size < _EOCD.size:
        raise ModelFileError(f"{where} is not a psom model file (not an .npz archive)")
    fh.seek(size - _EOCD.size)
    sig, _, _, _, entries, cd_size, cd_offset, comment = _EOCD.unpack(fh.read(_EOCD.size))
    end = size - _EOCD.size
    if sig != b"PK\x05\x06" or comment:
        fh.seek(0)
        if fh.read(4) == b"PK\x03\x04":
            raise ModelFileError(f"{where}: data follows the end of the zip archive (junk "
                                 "appended, or a truncated file); psom files end with the "
                                 "archive")
        raise ModelFileError(f"{where} is not a psom model file (not an .npz archive)")
    if 0xFFFF in (entries,) or 0xFFFFFFFF in (cd_size, cd_offset):
        end = size - _EOCD.size - _ZIP64_LOCATOR.size - _ZIP64_EOCD.size
        if end < 0:
            raise ModelFileError(f"{where} is corrupt (truncated zip64 end record)")
        fh.seek(end)
        record = fh.read(_ZIP64_EOCD.size + _ZIP64_LOCATOR.size)
        sig64, _, _, _, _, _, _, _, cd_size, cd_offset = _ZIP64_EOCD.unpack(
            record[:_ZIP64_EOCD.size])
        loc_sig, _, record_at, _ = _ZIP64_LOCATOR.unpack(record[_ZIP64_EOCD.size:])
        if sig64 != b"PK\x06\x06" or loc_sig != b"PK\x06\x07" or record_at != end:
            raise ModelFileError(f"{where} is corrupt (bad zip64 end record)")
    if cd_offset + cd_size != end or cd_size > _MAX_DIRECTORY_BYTES:
        raise ModelFileError(f"{where}: the zip archive does not span the file (data before "
                             f"it, or a damaged directory: directory at {cd_offset} + "
                             f"{cd_size} bytes, end record at {end})")
    return cd_offset


def _check_members_tile(fh: BinaryIO, archive: zipfile.ZipFile, cd_offset: int,
                        where: str) -> None:
    """The members must fill the file from byte 0 to the central directory, gap-free."""
    position = 0
    for info in sorted(archive.infolist(), key=lambda i: i.header_offset):
        if info.header_offset != position:
            raise ModelFileError(f"{where}: unexpected data at byte {position} of the archive "
                                 f"(member {info.filename!r} starts at {info.header_offset})")
        fh.seek(position)
        local = fh.read(_LOCAL_HEADER.size)
        if len(local) != _LOCAL_HEADER.size:
            raise ModelFileError(f"{where} is truncated (member {info.filename!r})")
        fields = _LOCAL_HEADER.unpack(local)
        sig, flags, name_len, extra_len = fields[0], fields[3], fields[-2], fields[-1]
        if sig != b"PK\x03\x04" or flags & 0x09:
            raise ModelFileError(f"{where}: member {info.filename!r} has a bad local header "
                                 "(or is encrypted, or uses a data descriptor psom never "
                                 "writes)")
        position += _LOCAL_HEADER.size + name_len + extra_len + info.compress_size
    if position != cd_offset:
        raise ModelFileError(f"{where}: {cd_offset - position} bytes of unexpected data "
                             "between the last member and the archive's directory")


def _read_archive(archive: zipfile.ZipFile, file_size: int, where: str) -> State:
    members = {}
    for info in archive.infolist():
        if not info.filename.endswith(".npy"):
            raise ModelFileError(f"{where}: unexpected archive member {info.filename!r}")
        if info.compress_type != zipfile.ZIP_STORED or info.file_size > file_size \
                or info.compress_size != info.file_size:
            raise ModelFileError(f"{where}: member {info.filename!r} is compressed or larger "
                                 "than the file; psom writes stored members only")
        if info.filename[:-4] in members:
            raise ModelFileError(f"{where}: archive member {info.filename!r} appears twice")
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
        if hashlib.sha256(_raw_bytes(arr)).hexdigest() != spec["sha256"]:
            raise ModelFileError(f"{where}: array {name!r} does not match its checksum "
                                 "(corrupt)")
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
    if not isinstance(cls, str) or cls not in CODECS:
        raise ModelFileError(f"{where}: unknown model class {cls!r}; known: {sorted(CODECS)}")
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
        held = info.file_size - fh.tell()
        if nbytes != held:
            problem = "larger than its header declares" if held > nbytes else "truncated"
            raise ModelFileError(f"{where}: member {info.filename!r} declares {nbytes} bytes of "
                                 f"data but holds {held} ({problem})")
        check_memory(nbytes, f"array {info.filename[:-4]!r} of {where}")
        arr = np.empty(npy_shape, dtype=dtype)
        _fill(fh, _raw_bytes(arr), where, info.filename)
    return arr


def _fill(fh: IO[bytes], view: memoryview, where: str, member: str) -> None:
    """Read ``len(view)`` bytes into ``view`` in slices (no second copy of the data)."""
    position = 0
    while position < len(view):
        chunk = fh.read(min(_READ_CHUNK, len(view) - position))
        if not chunk:
            raise ModelFileError(f"{where}: member {member!r} is truncated")
        view[position:position + len(chunk)] = chunk
        position += len(chunk)
    if fh.read(1):
        raise ModelFileError(f"{where}: member {member!r} holds more data than it declares")


def _raw_bytes(arr: np.ndarray) -> memoryview:
    """The bytes of a C-contiguous array, without a copy (for hashing and reading)."""
    return arr.reshape(-1).view(np.uint8).data
