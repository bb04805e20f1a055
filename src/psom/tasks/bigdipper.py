"""The Big Dipper of Sect. 7.1: 2-D image completion invariant to shift and rotation.

The seven stars alpha ... eta of Ursa Major (Dubhe, Merak, Phecda, Megrez, Alioth,
Mizar, Alkaid) are placed by a gnomonic projection of their J2000 right ascension and
declination about the constellation's centre (our "large photograph"; 1 unit = 1 rad
on the sky, roughly 10 units span the asterism after scaling by `SCALE`).

A view is a shift (xc, yc) of the centre of gravity and a rotation phi of the image;
the embedding space is x = (xc, yc, phi, x_alpha, y_alpha, ..., x_eta, y_eta), d = 17.
The rotation angle phi is measured against the training view's major axis
(beta -> zeta), so phi = 0 is the catalogue orientation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["NAMES", "RA_DEC", "SCALE", "STARS", "embedding", "star_chart", "view"]

STARS = ("alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta")

#: (right ascension, declination) in degrees, J2000.
RA_DEC = np.array([
    [165.932, 61.751],   # alpha Dubhe
    [165.460, 56.382],   # beta Merak
    [178.458, 53.695],   # gamma Phecda
    [183.857, 57.033],   # delta Megrez
    [193.507, 55.960],   # epsilon Alioth
    [200.981, 54.925],   # zeta Mizar
    [206.885, 49.313],   # eta Alkaid
])

#: Image units per radian on the sky: the asterism spans about 10 units.
SCALE = 18.0

#: Component names of the embedding space.
NAMES = ("xc", "yc", "phi") + tuple(f"{c}_{s}" for s in STARS for c in ("x", "y"))


def star_chart() -> NDArray[np.float64]:
    """Star positions (7, 2) relative to their centre of gravity, east to the left as on the sky.

    Gnomonic (tangent-plane) projection about the mean RA/Dec, then centred on the
    centre of gravity and scaled by `SCALE`.

    Examples
    --------
    >>> bool(np.allclose(star_chart().mean(axis=0), 0.0))
    True
    """
    ra, dec = np.radians(RA_DEC).T
    ra0, dec0 = ra.mean(), dec.mean()
    cosc = np.sin(dec0) * np.sin(dec) + np.cos(dec0) * np.cos(dec) * np.cos(ra - ra0)
    x = -np.cos(dec) * np.sin(ra - ra0) / cosc
    y = (np.cos(dec0) * np.sin(dec) - np.sin(dec0) * np.cos(dec) * np.cos(ra - ra0)) / cosc
    p = SCALE * np.stack([x, y], axis=-1)
    return p - p.mean(axis=0)


def view(xc: ArrayLike, yc: ArrayLike, phi: ArrayLike) -> NDArray[np.float64]:
    """Star images for views (xc, yc, phi): arrays broadcasting to (...) -> (..., 7, 2).

    Stars are rotated by phi (radians, counter-clockwise) about the centre of gravity,
    then shifted to (xc, yc).
    """
    xc, yc, phi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (xc, yc, phi)))
    c, s = np.cos(phi)[..., None], np.sin(phi)[..., None]
    p = star_chart()
    x = c * p[:, 0] - s * p[:, 1] + xc[..., None]
    y = s * p[:, 0] + c * p[:, 1] + yc[..., None]
    return np.stack([x, y], axis=-1)


def embedding(params: ArrayLike) -> NDArray[np.float64]:
    """Full vectors x (N, 17) from view parameters (N, 3) = (xc, yc, phi)."""
    params = np.asarray(params, dtype=float)
    stars = view(params[:, 0], params[:, 1], params[:, 2]).reshape(len(params), -1)
    return np.concatenate([params, stars], axis=1)
