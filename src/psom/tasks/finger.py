"""A robot finger with the structure of the TUM finger (Sect. 2.2, 8.1): our geometry.

The book gives the structure, not the dimensions, so this is a documented model of
our own (numbers comparable in kind, not digit for digit):

- a cardanic base joint: sideways gyring theta3 in [-15, 15] degrees about the palm
  normal z, then adduction (flexion) theta4 in [0, 90] degrees about the rotated x axis;
- two coupled joints theta5 = theta6 in [0, 90] degrees about parallel x axes;
- links l1 = 48, l2 = 30, l3 = 22 mm (a workspace about 160 mm long, as the book's);
  the straight finger points along +y and flexes towards -z (the palm side).

At full adduction with the distal joints straight (theta4 = 90, theta5 = 0) the finger
points along the theta3 axis, so the sideways edge of the workspace contracts to a
point: the "banana tip" point singularity of Fig. 8.1.

Pistons: each joint is driven by a cylinder spanning a triangle with the joint axis,
anchored at distances a and b from it with a rest angle alpha0 (law of cosines):
``c = sqrt(a^2 + b^2 - 2 a b cos(alpha0 + theta)) - c0``, with the displacement
measured from the stroke at the lower joint limit. theta5 and theta6 share one cylinder.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LINKS", "NAMES", "RANGES", "embedding", "forward", "pistons", "workspace_length"]

#: Link lengths l1, l2, l3 in mm.
LINKS = (48.0, 30.0, 22.0)
#: Joint ranges (theta3, theta4, theta5 = theta6) in degrees.
RANGES = np.array([[-15.0, 15.0], [0.0, 90.0], [0.0, 90.0]])
#: Cylinder linkages (a, b in mm, alpha0 in degrees) for theta3, theta4, theta5.
_LINKAGE = np.array([[8.0, 12.0, 90.0], [9.0, 20.0, 45.0], [6.0, 14.0, 40.0]])

NAMES = ("theta3", "theta4", "theta5", "c3", "c4", "c5", "x", "y", "z")


def forward(theta_deg: ArrayLike, links: Sequence[float] = LINKS
            ) -> NDArray[np.float64]:
    """Finger tip position r (..., 3) in mm for joint angles (..., 3) = (theta3, theta4, theta5).

    ``links``: the lengths l1, l2, l3 in mm (default `LINKS`), for fingers of other
    proportions.

    Examples
    --------
    >>> forward([0.0, 0.0, 0.0]) + 0.0          # straight finger along +y
    array([  0., 100.,   0.])
    >>> np.round(forward([10.0, 90.0, 0.0]), 9) + 0.0   # the point singularity: theta3 is lost
    array([   0.,    0., -100.])
    """
    t = np.radians(np.asarray(theta_deg, dtype=float))
    t3, t4, t5 = t[..., 0], t[..., 1], t[..., 2]
    l1, l2, l3 = links
    # Reach in the finger plane: distance along the plane's "straight" axis and towards -z.
    along = l1 * np.cos(t4) + l2 * np.cos(t4 + t5) + l3 * np.cos(t4 + 2 * t5)
    down = l1 * np.sin(t4) + l2 * np.sin(t4 + t5) + l3 * np.sin(t4 + 2 * t5)
    return np.stack([-along * np.sin(t3), along * np.cos(t3), -down], axis=-1)


def pistons(theta_deg: ArrayLike) -> NDArray[np.float64]:
    """Piston displacements c (..., 3) in mm for joint angles (..., 3) in degrees."""
    t = np.radians(np.asarray(theta_deg, dtype=float))
    a, b, alpha0 = _LINKAGE[:, 0], _LINKAGE[:, 1], np.radians(_LINKAGE[:, 2])
    lo = np.radians(RANGES[:, 0])

    def stroke(angle: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.sqrt(a ** 2 + b ** 2 - 2 * a * b * np.cos(alpha0 + angle))

    return stroke(t) - stroke(lo)


def embedding(theta_deg: ArrayLike) -> NDArray[np.float64]:
    """Nine-dimensional tuples (theta, c, r) (N, 9) for joint angles (N, 3) in degrees."""
    t = np.asarray(theta_deg, dtype=float)
    return np.concatenate([t, pistons(t), forward(t)], axis=-1)


def workspace_length(k: int = 21, *, links: Sequence[float] = LINKS,
                     ranges: NDArray[np.float64] = RANGES) -> float:
    """Largest distance between two tip positions on a k^3 joint grid over ``ranges`` (mm)."""
    axes = [np.linspace(lo, hi, k) for lo, hi in ranges]
    r = forward(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3), links)
    hull = r[np.unique(np.r_[np.argmin(r, 0), np.argmax(r, 0)])]
    d = np.linalg.norm(r[:, None, :] - hull[None], axis=-1)
    return float(d.max())
