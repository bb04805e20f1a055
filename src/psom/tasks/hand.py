"""A synthetic image ensemble for the finger-tip finder of Sect. 7.3.

The book photographed a wooden hand replica; we render a hand-like articulated
shape instead (our geometry, so the errors are comparable in kind, not digit for digit):

- the shape is a union of capsules (line segments with a radius) in a hand frame with
  the arm axis along +y and the palm facing -z: an arm, a palm of four parallel
  capsules, four three-phalanx fingers and a two-segment thumb;
- ``closure`` c in [0, 1] flexes every finger joint by the same fraction of its range
  (MCP 80, PIP 100, DIP 60 degrees, curling towards the palm side); the thumb follows a
  linear blend between an open and a closed pose;
- ``rotation`` omega (degrees) turns the hand about the arm axis;
- an orthographic camera looks along +z; an 80x80 image is rendered with 4x4
  supersampling into 8-bit intensities, then thresholded at 20 and binarised as in
  the book (Fig. 7.5b);
- the nine features are the scalar products of the binary image with Gaussians at the
  vertices of a 3x3 lattice centred on the hand (Fig. 7.5c), normalised by each
  Gaussian's sum, so every feature lies in [0, 1].

The label is the image position (u = column, v = row, pixels) of the index finger tip,
computed from the model instead of marked by a human observer.
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CLOSURES",
    "MASK_CENTRES",
    "MASK_SIGMA",
    "SIZE",
    "VIEWS",
    "ensemble",
    "features",
    "fingertip",
    "render",
]

SIZE = 80
#: Four hand postures (fully open ... fully closed) and seven views 30 degrees apart (Sect. 7.3).
CLOSURES = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
VIEWS = np.arange(-90.0, 91.0, 30.0)

_ORIGIN = np.array([40.0, 46.0])      # image position (u, v) of the hand-frame origin
_SUPER = 4
_THRESHOLD = 20

#: Gaussian masks: 3x3 lattice of centres (u, v) in pixels and their width.
MASK_CENTRES = np.array([[u, v] for v in (20.0, 38.0, 56.0) for u in (22.0, 40.0, 58.0)])
MASK_SIGMA = 10.0

# Fingers: knuckle x position, phalanx lengths, radius (index first, next to the thumb).
_FINGERS = [(-7.5, (11.0, 8.0, 6.0), 2.6), (-2.5, (12.0, 8.5, 6.5), 2.7),
            (2.5, (11.0, 8.0, 6.0), 2.6), (7.5, (9.0, 6.0, 5.0), 2.2)]
_KNUCKLE_Y = 12.0
_FLEX = np.radians([80.0, 100.0, 60.0])
_THUMB_OPEN = np.array([[-9.0, -4.0, -2.0], [-16.0, 3.0, -4.0], [-19.0, 10.0, -5.0]])
_THUMB_CLOSED = np.array([[-9.0, -4.0, -2.0], [-12.0, 2.0, -8.0], [-4.0, 6.0, -11.0]])


def _skeleton(closure: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Capsules of the posture: start points (S, 3), end points (S, 3), radii (S,).

    Order: the arm, four palm capsules, three phalanges per finger (index first), the thumb.
    """
    starts: list[ArrayLike]
    ends: list[ArrayLike]
    starts, ends, radii = [[0.0, -45.0, 0.0]], [[0.0, -12.0, 0.0]], [7.0]   # the arm
    for x, _lengths, _r in _FINGERS:                                           # the palm
        starts.append([x, -10.0, 0.0])
        ends.append([x, _KNUCKLE_Y, 0.0])
        radii.append(3.6)
    for x, lengths, r in _FINGERS:
        p = np.array([x, _KNUCKLE_Y, 0.0])
        angle = 0.0
        for length, flex in zip(lengths, _FLEX):
            angle += closure * flex
            q = p + length * np.array([0.0, np.cos(angle), -np.sin(angle)])
            starts.append(p)
            ends.append(q)
            radii.append(r)
            p = q
    thumb = (1.0 - closure) * _THUMB_OPEN + closure * _THUMB_CLOSED
    starts += [thumb[0], thumb[1]]
    ends += [thumb[1], thumb[2]]
    radii += [3.0, 2.8]
    return np.array(starts, float), np.array(ends, float), np.array(radii, float)


def _to_image(points: np.ndarray, rotation_deg: float) -> NDArray[np.float64]:
    """Hand-frame points (..., 3) -> image (u, v) after turning about the arm (y) axis."""
    w = np.radians(rotation_deg)
    x = np.cos(w) * points[..., 0] + np.sin(w) * points[..., 2]
    return np.stack([_ORIGIN[0] + x, _ORIGIN[1] - points[..., 1]], axis=-1)


def fingertip(closure: float, rotation_deg: float) -> NDArray[np.float64]:
    """Image position (u, v) of the index finger tip (the end of its distal phalanx).

    Examples
    --------
    >>> np.round(fingertip(0.0, 0.0), 6)     # open hand, palm view: straight up
    array([32.5,  9. ])
    """
    _, ends, _ = _skeleton(closure)
    return _to_image(ends[1 + 4 + 2], rotation_deg)    # after the arm and the palm


def render(closure: float, rotation_deg: float) -> NDArray[np.bool_]:
    """Binary 80x80 image (bool, rows = v, columns = u) of the hand posture.

    Each pixel's 8-bit intensity is 255 times the covered fraction of its 4x4
    sub-samples; the binary image is intensity > 20 (Fig. 7.5b).
    """
    starts, ends, radii = _skeleton(closure)
    a, b = _to_image(starts, rotation_deg), _to_image(ends, rotation_deg)
    sub = (np.arange(SIZE * _SUPER, dtype=np.float32) + 0.5) / _SUPER
    uu, vv = np.meshgrid(sub, sub)                         # rows = v, columns = u
    inside = np.zeros(uu.shape, dtype=bool)
    # One pass per capsule (about 20) keeps the working set at one sub-sampled image.
    for (au, av), (du, dv), r in zip(a, b - a, radii):
        t = np.clip(((uu - au) * du + (vv - av) * dv) / max(du * du + dv * dv, 1e-12), 0, 1)
        inside |= (uu - au - t * du) ** 2 + (vv - av - t * dv) ** 2 <= r * r
    cover = inside.reshape(SIZE, _SUPER, SIZE, _SUPER).mean(axis=(1, 3))
    return np.floor(255.0 * cover) > _THRESHOLD


def _masks() -> NDArray[np.float64]:
    c = np.arange(SIZE) + 0.5
    uu, vv = np.meshgrid(c, c)
    g = np.exp(-((uu[None] - MASK_CENTRES[:, 0, None, None]) ** 2
                 + (vv[None] - MASK_CENTRES[:, 1, None, None]) ** 2) / (2 * MASK_SIGMA ** 2))
    return g / g.sum(axis=(1, 2), keepdims=True)


def features(images: ArrayLike) -> NDArray[np.float64]:
    """Nine Gaussian-mask features (..., 9) of binary images (..., 80, 80)."""
    return np.einsum("...ij,kij->...k", np.asarray(images, dtype=float), _masks())


def ensemble(closures: Collection[float] = CLOSURES, views: Collection[float] = VIEWS
             ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Render the image ensemble on the closure x view lattice.

    Returns
    -------
    images : ndarray of bool, shape (len(closures), len(views), 80, 80)
    feats : ndarray, shape (len(closures), len(views), 9)
    tips : ndarray, shape (len(closures), len(views), 2)
        Index finger tip (u, v) in pixels.
    """
    images = np.array([[render(c, w) for w in views] for c in closures])
    tips = np.array([[fingertip(c, w) for w in views] for c in closures])
    return images, features(images), tips
