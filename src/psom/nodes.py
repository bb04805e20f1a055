"""Node sets: the per-axis positions a_i of the PSOM lattice.

An axis is any strictly increasing, finite 1-D array of at least two values whose
span (last minus first node) is finite too.
[`equidistant`][psom.nodes.equidistant] and [`chebyshev`][psom.nodes.chebyshev] build the two
spacings of the book (Sect. 4.5 and 6.4).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validation as check
from .errors import NodeSetError, OptionError

__all__ = ["equidistant", "chebyshev", "as_axis", "resolve_nodes"]


def _check_count(n: int) -> int:
    try:
        return check.integer(n, "n", minimum=2)
    except OptionError as exc:
        raise NodeSetError(f"a node axis needs an integer count n >= 2, got {n!r}") from exc


def _check_interval(lo: float, hi: float) -> tuple[float, float]:
    expected = (f"a node interval needs finite numbers lo < hi with a finite span hi - lo, "
                f"got lo={lo!r}, hi={hi!r}")
    try:
        lo, hi = check.real_number(lo, "lo"), check.real_number(hi, "hi")
    except OptionError as exc:
        raise NodeSetError(expected) from exc
    if not (lo < hi and np.isfinite(hi - lo)):
        raise NodeSetError(expected)
    return lo, hi


def equidistant(n: int, lo: float = -1.0, hi: float = 1.0) -> NDArray[np.float64]:
    """Return ``n`` equidistant nodes on ``[lo, hi]``, borders included.

    Examples
    --------
    >>> equidistant(3)
    array([-1.,  0.,  1.])
    """
    n = _check_count(n)
    lo, hi = _check_interval(lo, hi)
    return np.linspace(lo, hi, n)


def chebyshev(n: int, lo: float = -1.0, hi: float = 1.0) -> NDArray[np.float64]:
    """Return the ``n`` zeros of the Chebyshev polynomial T_n (Eq. 6.3), ascending.

    The zeros ``cos((j - 1/2) pi / n)``, j = 1..n, lie inside ``(-1, 1)``; they are
    mapped affinely so that ``[-1, 1]`` becomes ``[lo, hi]``. The border nodes thus
    lie a fraction ``1 - cos(pi / (2 n))`` of the half-interval inside the borders
    (13.4 % of the half-interval for n = 3).

    Examples
    --------
    >>> np.round(chebyshev(3), 4)
    array([-0.866,  0.   ,  0.866])
    """
    n = _check_count(n)
    lo, hi = _check_interval(lo, hi)
    j = np.arange(n, 0, -1)
    zeros = np.cos((j - 0.5) * np.pi / n)
    zeros[n // 2] = 0.0 if n % 2 else zeros[n // 2]  # exact centre for odd n
    return 0.5 * (lo + hi) + 0.5 * (hi - lo) * zeros


def as_axis(values: ArrayLike, name: str = "axis") -> NDArray[np.float64]:
    """Validate one node axis and return it as a float64 array of shape ``(n,)``."""
    arr = check.real_array(values, name)
    if arr.ndim != 1:
        raise NodeSetError(f"{name} must be a 1-D array of node positions, got shape {arr.shape}")
    if arr.size < 2:
        raise NodeSetError(f"{name} needs at least 2 nodes, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise NodeSetError(f"{name} holds NaN or infinity: {arr}")
    with np.errstate(over="ignore"):  # an overflowing step or span is refused below
        steps = np.diff(arr)
        span = arr[-1] - arr[0]
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0))
        raise NodeSetError(
            f"{name} must be strictly increasing; nodes {bad} and {bad + 1} are "
            f"{arr[bad]!r} and {arr[bad + 1]!r} (repeated or decreasing)"
        )
    if not np.isfinite(span):
        raise NodeSetError(f"{name} spans {float(arr[0])!r} to {float(arr[-1])!r}; the span "
                           "overflows, expected a finite span (rescale the parameter axis)")
    # The Lagrange basis divides by products of node distances (scaled as in LagrangeBasis):
    # nodes that close (5e-324 apart on a unit span) make those weights overflow, and the
    # basis would evaluate to NaN or 0 everywhere.
    diff = arr[:, None] - arr[None, :]
    np.fill_diagonal(diff, 1.0)
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        weights = 1.0 / np.prod(diff * (4.0 / span), axis=1)
        ratio = np.max(np.abs(weights)) / np.min(np.abs(weights))
    if not (np.all(np.isfinite(weights)) and np.isfinite(ratio) and np.all(weights != 0)):
        close = int(np.argmin(steps))
        raise NodeSetError(f"{name}: nodes {close} and {close + 1} are {float(steps[close])!r} "
                           f"apart on a span of {float(span)!r}; the Lagrange basis weights of "
                           "so close nodes are not representable in float64 (spread the nodes)")
    return arr


def resolve_nodes(nodes: str | Sequence[ArrayLike] | None,
                  shape: tuple[int, ...]) -> tuple[NDArray[np.float64], ...]:
    """Turn the ``nodes`` argument of a PSOM into a tuple of validated axes.

    Parameters
    ----------
    nodes : None, "equidistant", "chebyshev" or sequence of m 1-D arrays
        None and "equidistant" give equidistant nodes on [-1, 1] per axis,
        "chebyshev" the Chebyshev zeros on [-1, 1].
    shape : tuple of int
        The lattice shape ``(n_1, ..., n_m)``.
    """
    if nodes is None or (isinstance(nodes, str) and nodes == "equidistant"):
        return tuple(equidistant(n) for n in shape)
    if isinstance(nodes, str):
        if nodes == "chebyshev":
            return tuple(chebyshev(n) for n in shape)
        raise NodeSetError(
            f"unknown node spacing {nodes!r}; expected 'equidistant', 'chebyshev' "
            "or a sequence of 1-D arrays"
        )
    try:
        axes = list(nodes)
    except TypeError as exc:
        raise NodeSetError(f"nodes must be None, 'equidistant', 'chebyshev' or a sequence of "
                           f"{len(shape)} 1-D arrays, got {nodes!r}") from exc
    if len(axes) != len(shape):
        raise NodeSetError(
            f"got {len(axes)} node axes for a lattice of {len(shape)} dimensions {shape}"
        )
    out = []
    for v, (axis, n) in enumerate(zip(axes, shape)):
        arr = as_axis(axis, name=f"node axis {v}")
        if arr.size != n:
            raise NodeSetError(
                f"node axis {v} has {arr.size} nodes but the weights have {n} along that axis"
            )
        out.append(arr)
    return tuple(out)
