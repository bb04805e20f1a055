"""Small helpers shared across the package: lattice indices, the tensor basis, distances,
and the BLAS thread limit for code that runs its own threads."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["lattice_coordinates", "single_threaded_blas", "squared_distances", "tensor_basis"]


def lattice_coordinates(shape: Iterable[int]) -> NDArray[np.intp]:
    """Integer lattice indices of all nodes in C order: shape (N, m).

    Examples
    --------
    >>> lattice_coordinates((2, 2))
    array([[0, 0],
           [0, 1],
           [1, 0],
           [1, 1]])
    """
    shape = tuple(int(n) for n in shape)
    return np.stack(np.unravel_index(np.arange(int(np.prod(shape))), shape), axis=1)


def tensor_basis(bases: Sequence[Any], s: ArrayLike) -> NDArray[np.float64]:
    """H(a, s) = prod_v l_{a_v}(s_v) for all nodes a: ``s`` (B, m) -> (B, N) in C order."""
    s = np.atleast_2d(s)
    H = np.ones((s.shape[0], 1))
    for v, b in enumerate(bases):
        H = (H[:, :, None] * b(s[:, v], 0)[0][:, None, :]).reshape(s.shape[0], -1)
    return H


def squared_distances(X: np.ndarray, W: np.ndarray) -> NDArray[np.float64]:
    """|x_i - w_j|^2 for all pairs, (N, d) and (M, d) -> (N, M), by one GEMM (clipped at 0).

    Examples
    --------
    >>> squared_distances(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0], [1.0, 0.0]]))
    array([[25.,  1.]])
    """
    d = np.sum(X * X, axis=1)[:, None] - 2.0 * (X @ W.T) + np.sum(W * W, axis=1)[None, :]
    return np.maximum(d, 0.0)


def single_threaded_blas() -> Any:
    """Keep BLAS to one thread while our own threads share the cores (needs threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")
