"""Cube pose identification of Sect. 7.2: eight corner "virtual sensors" seen by a pinhole camera.

A cube of edge L = 1 is rotated by roll, pitch, yaw (phi, theta, psi) about its centre
and placed at depth z on the optical axis (``camera.pose``: Trans(0, 0, z) Rz Ry Rx,
applied right to left psi, theta, phi, z as in Fig. 7.2). A pinhole camera with focal
length lambda = L at the origin looks along +z; each corner P_i gives an image point
u_Pi = lambda (x, y) / z in units of L.

The embedding space (d = 26) is

    x = (phi, theta, psi, z, u_P1 (2), ..., u_P8 (2), n (3), o (3)),

where n and o are the first two columns of the rotation matrix (Table 7.1 reports
their deviations and n . o as an orthogonality check, so the PSOM completes them as
components of their own). The corners are numbered so that P1..P4 are non-coplanar
(one corner and its three neighbours): they are the four inputs of Table 7.1, and
P5, P6 are two of the predicted corners.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import pose, project, rpy, transform

__all__ = [
    "ANGLES",
    "CORNERS",
    "DEPTH",
    "EDGE",
    "FOCAL",
    "NAMES",
    "N_COLUMNS",
    "O_COLUMNS",
    "U_COLUMNS",
    "corner_images",
    "embedding",
]

EDGE = 1.0
FOCAL = EDGE

#: Corners in the object frame; P1..P4 = (-,-,-), (+,-,-), (-,+,-), (-,-,+) are non-coplanar.
CORNERS = 0.5 * EDGE * np.array([
    [-1, -1, -1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1],
    [1, 1, -1], [1, -1, 1], [-1, 1, 1], [1, 1, 1]], dtype=float)

NAMES = (("phi", "theta", "psi", "z") + tuple(f"{c}{i}" for i in range(1, 9) for c in "uv")
         + ("n_x", "n_y", "n_z", "o_x", "o_y", "o_z"))
ANGLES = slice(0, 3)
DEPTH = 3
U_COLUMNS = slice(4, 20)
N_COLUMNS = slice(20, 23)
O_COLUMNS = slice(23, 26)


def corner_images(params: ArrayLike) -> NDArray[np.float64]:
    """Image points (N, 8, 2) of the corners for poses (N, 4) = (phi, theta, psi, z), radians.

    Examples
    --------
    >>> u = corner_images([[0.0, 0.0, 0.0, 2.0]])
    >>> u[0, 0]            # corner (-1/2, -1/2, -1/2) at depth 2 - 1/2
    array([-0.33333333, -0.33333333])
    """
    p = np.atleast_2d(np.asarray(params, dtype=float))
    T = pose(p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    pts = transform(T[:, None], CORNERS)
    return project(pts, FOCAL)


def embedding(params: ArrayLike) -> NDArray[np.float64]:
    """Full vectors (N, 26) for poses (N, 4) = (phi, theta, psi, z); see the module docstring."""
    p = np.atleast_2d(np.asarray(params, dtype=float))
    R = rpy(p[:, 0], p[:, 1], p[:, 2])
    u = corner_images(p).reshape(len(p), 16)
    return np.concatenate([p, u, R[:, :, 0], R[:, :, 1]], axis=1)
