"""Declarative checks of user input, shared by every public entry point.

Each helper takes the value and the parameter name, and either returns the value in
canonical form or raises a `psom.errors.PSOMError` subclass whose message names the
parameter, what it got and what it expects. Nothing is coerced silently: 2.7 is not
an integer, "no" is not a boolean, a complex number is not real.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import DTypeError, NameMismatchError, OptionError, ResourceError, ShapeError

#: numpy kinds that hold real numbers: bool, signed and unsigned integers, floats.
_REAL_KINDS = "biuf"
_KIND_NAMES = {"c": "complex", "M": "datetime64", "m": "timedelta64", "O": "object",
               "U": "string", "S": "bytes", "V": "structured"}

#: Most parameter axes a lattice may have (numpy's einsum and nditer stop at 32 operands).
MAX_AXES = 32

_GIB = float(2 ** 30)
_DEFAULT_MEMORY_LIMIT = 4 * 2 ** 30
_memory_limit: int | None = _DEFAULT_MEMORY_LIMIT


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# ---------------------------------------------------------------------- arrays
def is_pandas(x: object) -> bool:
    """A pandas DataFrame or Series (without importing pandas)."""
    module = type(x).__module__
    return (module.startswith("pandas") and hasattr(x, "to_numpy")
            and getattr(x, "ndim", 0) in (1, 2))


def real_array(value: Any, name: str, *, budget: str | None = None) -> np.ndarray:
    """``value`` as a float64 array; complex, datetime, object and string data are refused.

    With ``budget`` (what the array is, for the message) its float64 size is checked
    against the memory limit before a conversion to float64 copies it.

    Examples
    --------
    >>> real_array([1, 2], "x")
    array([1., 2.])
    >>> real_array([1j], "x")
    Traceback (most recent call last):
    ...
    psom.errors.DTypeError: x must hold real numbers, got complex data (dtype complex128)
    """
    if isinstance(value, (str, bytes)):
        raise DTypeError(f"{name} must hold real numbers, got the string {_show(value)}")
    try:
        arr = np.asarray(value)
    except ValueError as exc:  # ragged nested sequences
        raise ShapeError(f"{name} must be a rectangular array of real numbers, got a ragged "
                         "nested sequence (rows of different lengths)") from exc
    kind = arr.dtype.kind
    if kind not in _REAL_KINDS:
        what = _KIND_NAMES.get(kind, str(arr.dtype))
        raise DTypeError(f"{name} must hold real numbers, got {what} data (dtype {arr.dtype})")
    if budget is not None and arr.dtype != np.float64:
        check_memory(8.0 * arr.size, budget)
    return arr.astype(float, copy=False)


def _real_scalar(value: Any, name: str, expected: str) -> float:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.number)) \
            or isinstance(value, (complex, np.complexfloating)):
        raise OptionError(f"{name} must be {expected}, got {_show(value)} "
                          f"({type(value).__name__})")
    return float(value)


# ---------------------------------------------------------------------- scalars
def integer(value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None,
            allowed: Sequence[int] = ()) -> int:
    """An integral real number (3 or 3.0, not 2.7, True, "3", inf or nan) within bounds.

    Examples
    --------
    >>> integer(3.0, "n", minimum=1)
    3
    >>> integer(2.7, "n")
    Traceback (most recent call last):
    ...
    psom.errors.OptionError: n must be an integer, got 2.7 (float)
    """
    bounds = _integer_bounds(minimum, maximum, allowed)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
        n = int(value)
    else:
        number = _real_scalar(value, name, "an integer" + bounds)
        if not np.isfinite(number) or number != int(number):
            raise OptionError(f"{name} must be an integer{bounds}, got {_show(value)} "
                              f"({type(value).__name__})")
        n = int(number)
    if n in allowed:
        return n
    if (minimum is not None and n < minimum) or (maximum is not None and n > maximum):
        raise OptionError(f"{name} must be an integer{bounds}, got {n}")
    return n


def _integer_bounds(minimum: int | None, maximum: int | None, allowed: Sequence[int]) -> str:
    parts = []
    if minimum is not None and maximum is not None:
        parts.append(f"in [{minimum}, {maximum}]")
    elif minimum is not None:
        parts.append(f">= {minimum}")
    elif maximum is not None:
        parts.append(f"<= {maximum}")
    parts.extend(f"or {a}" for a in allowed)
    return "" if not parts else " " + " ".join(parts)


def real_number(value: Any, name: str, *, minimum: float | None = None, positive: bool = False,
                maximum: float | None = None) -> float:
    """A finite real number (not a bool or a string), optionally > 0 or within bounds.

    Examples
    --------
    >>> real_number(1e-4, "xtol", positive=True)
    0.0001
    """
    expected = "a finite number" + (" > 0" if positive else "") \
        + ("" if minimum is None else f" >= {minimum}") \
        + ("" if maximum is None else f" <= {maximum}")
    x = _real_scalar(value, name, expected)
    if not np.isfinite(x) or (positive and x <= 0) or (minimum is not None and x < minimum) \
            or (maximum is not None and x > maximum):
        raise OptionError(f"{name} must be {expected}, got {_show(value)}")
    return x


def boolean(value: Any, name: str) -> bool:
    """True or False (numpy booleans too); "no", 0 or None are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise OptionError(f"{name} must be True or False, got {_show(value)} "
                          f"({type(value).__name__})")
    return bool(value)


def choice(value: Any, name: str, options: Sequence[str]) -> str:
    """One of the strings ``options``."""
    if not isinstance(value, str) or value not in options:
        listed = ", ".join(repr(o) for o in options)
        raise OptionError(f"{name} must be one of {listed}, got {_show(value)}")
    return value


def restart_options(restarts: Any, restart_tol: Any) -> tuple[int, float]:
    """The multi-start options of ``complete``: extra trials (int >= 0) and a cost >= 0."""
    return (integer(restarts, "restarts", minimum=0),
            real_number(restart_tol, "restart_tol", minimum=0))


# ---------------------------------------------------------------------- sequences
def lattice_shape(value: Any, name: str = "shape") -> tuple[int, ...]:
    """A lattice shape: one int, or a non-empty sequence of at most 32 ints, each >= 2."""
    if isinstance(value, (str, bytes)) or (np.ndim(value) == 0 and not
                                           isinstance(value, (numbers.Real, np.number))):
        raise ShapeError(f"{name} must be an int or a sequence of ints (nodes per axis), got "
                         f"{_show(value)}")
    items = [value] if np.ndim(value) == 0 else list(value)
    if not items:
        raise ShapeError(f"{name} must list at least one axis, got {_show(value)}")
    if len(items) > MAX_AXES:
        raise ShapeError(f"{name} has {len(items)} axes; a lattice has at most {MAX_AXES}")
    return tuple(integer(n, f"{name}[{v}]", minimum=2) for v, n in enumerate(items))


def names(value: Any, name: str, count: int) -> tuple[str, ...] | None:
    """None, or a sequence (not a single str) of ``count`` distinct str."""
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise NameMismatchError(f"{name} must be a sequence of str (one per component), got "
                                f"{_show(value)}")
    items = tuple(value)
    bad = [n for n in items if not isinstance(n, str)]
    if bad:
        raise NameMismatchError(f"{name} must be a sequence of str; got {_show(bad[0])} "
                                f"({type(bad[0]).__name__})")
    items = tuple(str(n) for n in items)  # numpy str_ to str
    if len(items) != count:
        raise NameMismatchError(f"got {len(items)} {name} for {count} components; expected "
                                f"{count}")
    repeated = sorted({n for n in items if items.count(n) > 1})
    if repeated:
        raise NameMismatchError(f"{name} must be unique; repeated: {repeated}")
    return items


# ---------------------------------------------------------------------- resources
def set_memory_limit(limit: int | float | None) -> int | None:
    """Set the largest array psom allocates for a lattice, in bytes; return the previous limit.

    psom checks the size of its big arrays (the reference vectors, the parameter grid of
    `PSOM.from_function`, the design matrices of `fit` and `self_organize`) against this
    limit before it allocates them, and raises `psom.errors.ResourceError` instead of
    asking the operating system for more memory than intended. The default is 4 GiB;
    the environment variable ``PSOM_MEMORY_LIMIT`` (bytes) replaces the default at import.
    None removes the limit.

    Examples
    --------
    >>> import psom
    >>> previous = psom.set_memory_limit(2 ** 20)
    >>> psom.PSOM.from_function(lambda q: q, [(0.0, 1.0)] * 2, (400, 400))
    Traceback (most recent call last):
    ...
    psom.errors.ResourceError: the parameter grid of from_function would take 0.00477 GiB, ...
    >>> _ = psom.set_memory_limit(previous)
    """
    global _memory_limit
    if limit is not None:
        limit = integer(limit, "limit", minimum=1)
    previous, _memory_limit = _memory_limit, limit
    return previous


def memory_limit() -> int | None:
    """The current limit of `set_memory_limit`, in bytes (None: unlimited)."""
    return _memory_limit


def check_memory(nbytes: float, what: str, remedy: str = "use a smaller lattice") -> None:
    """Raise ResourceError when an allocation of ``nbytes`` would exceed the limit."""
    if _memory_limit is not None and nbytes > _memory_limit:
        raise ResourceError(f"{what} would take {_gib(nbytes)} GiB, above the memory limit "
                            f"of {_gib(_memory_limit)} GiB; {remedy} or raise the "
                            "limit with psom.set_memory_limit")


def _gib(nbytes: float) -> str:
    gib = nbytes / _GIB
    return f"{gib:.3g}" if gib < 1000 else f"{gib:,.0f}"


def _limit_from_environment() -> None:
    raw = os.environ.get("PSOM_MEMORY_LIMIT")
    if raw is None:
        return
    try:
        value = float(raw)
    except ValueError as exc:
        raise ResourceError(f"PSOM_MEMORY_LIMIT must be a number of bytes, got {raw!r}") from exc
    set_memory_limit(value)


_limit_from_environment()
