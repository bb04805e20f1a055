"""The small illustration PSOMs of Sect. 5.1, 5.4 and 5.5 (Fig. 5.1-5.4, 5.7, 5.8).

The 4-D example: X = X_12 x X_34 with X_12 = the node location s in [0, 1]^2 (the
visualisation trick of Sect. 5.1) and X_34 = f(s), a curved map. Our f bends the unit
square into a quarter annulus (the book's coordinates are not given):

    x3 = (1 + x2) cos(pi x1 / 2),   x4 = (1 + x2) sin(pi x1 / 2).

A 3x3 lattice samples it with a mid node per axis (curvature available), a 2x2 only at
the corners (Fig. 5.2: bilinear, "any bending has disappeared").
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["annulus", "corners_3d", "cube_corners_3d", "grid_4d", "s_grid", "swap_nodes"]


def annulus(s: ArrayLike) -> NDArray[np.float64]:
    """The target X_34 = f(s) of the 4-D example: (..., 2) -> (..., 2).

    Examples
    --------
    >>> np.round(annulus([1.0, 1.0]), 12)
    array([0., 2.])
    """
    s = np.asarray(s, dtype=float)
    r = 1.0 + s[..., 1]
    a = 0.5 * np.pi * s[..., 0]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)


def grid_4d(n: int) -> NDArray[np.float64]:
    """Reference vectors (n, n, 4) of the 4-D example: (s1, s2, f(s)) on an n x n lattice."""
    a = np.linspace(0.0, 1.0, n)
    s = np.stack(np.meshgrid(a, a, indexing="ij"), axis=-1)
    return np.concatenate([s, annulus(s)], axis=-1)


def corners_3d() -> NDArray[np.float64]:
    """Four non-coplanar corners (2, 2, 3) spanning the soap film of Fig. 5.3."""
    return np.array([[[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]],
                     [[1.0, 0.0, 1.0], [1.0, 1.0, 0.0]]])


def cube_corners_3d(twist: float = 0.5) -> NDArray[np.float64]:
    """Eight corners (2, 2, 2, 3) of a unit cube, its top face twisted by ``twist`` rad (Fig. 5.4).

    The twist makes the trilinear 2x2x2 manifold visibly curved.
    """
    c = np.array([[[[i, j, k] for k in (0.0, 1.0)] for j in (0.0, 1.0)] for i in (0.0, 1.0)])
    top = c[..., 2] == 1.0
    xy = c[..., :2] - 0.5
    cs, sn = np.cos(twist), np.sin(twist)
    rot = np.stack([cs * xy[..., 0] - sn * xy[..., 1], sn * xy[..., 0] + cs * xy[..., 1]], -1)
    c[..., :2] = np.where(top[..., None], rot, xy) + 0.5
    return c


def swap_nodes(weights: ArrayLike, a: Iterable[int], b: Iterable[int]) -> NDArray[np.float64]:
    """A "topological defect" (Sect. 5.4): swap the reference vectors of nodes ``a`` and ``b``.

    Only the output components X_34 are swapped (columns 2 and 3 of the 4-D example), the
    node-location components stay, so the defect is a wrong input-output correspondence.
    """
    W = np.array(weights, dtype=float)
    a, b = tuple(a), tuple(b)
    W[a + (slice(2, None),)], W[b + (slice(2, None),)] = (W[b + (slice(2, None),)].copy(),
                                                          W[a + (slice(2, None),)].copy())
    return W


def s_grid(k: int = 15, scale: float = 1.0) -> NDArray[np.float64]:
    """A k x k test grid in S = [0, 1]^2 enlarged by ``scale`` about its centre: (k*k, 2)."""
    a = 0.5 + scale * (np.linspace(0.0, 1.0, k) - 0.5)
    return np.stack(np.meshgrid(a, a, indexing="ij"), axis=-1).reshape(-1, 2)
