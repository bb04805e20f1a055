"""The didactic 3x3 surfaces of Chapter 4: the tilted plane (Fig. 4.2, 4.5, 4.6) and the
unit-sphere octant (Fig. 4.7).

Both are nine reference vectors in X = R^3 on a 3x3 lattice A = {0, 1/2, 1}^2. The
book does not list its coordinates; ours are described in each function.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "NODES",
    "SPHERE_AZIMUTH",
    "SPHERE_POLAR",
    "plane_x2",
    "plane_x3",
    "sphere_octant",
    "tilted_plane",
]

#: Node positions of both 3x3 examples, per axis (Fig. 4.3).
NODES = np.array([0.0, 0.5, 1.0])


def tilted_plane() -> NDArray[np.float64]:
    """Nine reference vectors in the tilted plane x2 + x3 = 1 inside the unit cube.

    ``w[i, j] = (a_i, 1 - a_j, a_j)``: node axis 0 runs along x1, axis 1 climbs the
    plane from the x3 = 0 floor to the x2 = 0 wall, so both completions of the book
    are defined: (x1, x3) -> x2 (Fig. 4.5) and (x1, x2) -> x3 (Fig. 4.6).

    Returns
    -------
    ndarray, shape (3, 3, 3)

    Examples
    --------
    >>> tilted_plane()[2, 0]
    array([1., 1., 0.])
    """
    a1, a2 = np.meshgrid(NODES, NODES, indexing="ij")
    return np.stack([a1, 1.0 - a2, a2], axis=-1)


def plane_x2(x1: ArrayLike, x3: ArrayLike) -> NDArray[np.float64]:
    """The true x2 on the plane for given (x1, x3) (x1 is free)."""
    return 1.0 - np.asarray(x3, dtype=float) + 0.0 * np.asarray(x1, dtype=float)


def plane_x3(x1: ArrayLike, x2: ArrayLike) -> NDArray[np.float64]:
    """The true x3 on the plane for given (x1, x2)."""
    return 1.0 - np.asarray(x2, dtype=float) + 0.0 * np.asarray(x1, dtype=float)


#: Azimuth (about x3) and polar angle (from the x3 axis) of the sphere nodes, radians.
SPHERE_AZIMUTH = np.radians([0.0, 45.0, 90.0])
SPHERE_POLAR = np.radians([30.0, 60.0, 90.0])


def sphere_octant(azimuth: ArrayLike = SPHERE_AZIMUTH,
                  polar: ArrayLike = SPHERE_POLAR) -> NDArray[np.float64]:
    """A 3x3 SOM-like mesh on the unit sphere in the octant x1, x2, x3 >= 0 (Fig. 4.7a).

    Node (i, j) sits at azimuth ``azimuth[i]`` and polar angle ``polar[j]``: a mesh
    from the equator (polar 90 degrees) up to 30 degrees from the pole, which keeps
    the lattice free of the degenerate pole row a full octant would need.

    Returns
    -------
    ndarray, shape (3, 3, 3)

    Examples
    --------
    >>> bool(np.allclose(np.linalg.norm(sphere_octant(), axis=-1), 1.0))
    True
    """
    phi, theta = np.meshgrid(np.asarray(azimuth, float), np.asarray(polar, float), indexing="ij")
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)],
                    axis=-1)
