"""The "barrel" mapping of Eq. 5.1 (Sect. 5.2) and its regular and jittery training sets.

Eq. 5.1 maps the cube [-1, 1]^3 onto a barrel-shaped region of R^3:

    x4 = kappa x1 - x3 / 4,   x5 = kappa x2,   x6 = x3,
    kappa = sqrt(1 - x3^2 / 4 - sqrt(x1^2 + x2^2) / 3).

The embedding space is X = (x1, ..., x6): the inputs x1..x3 followed by the outputs
x4..x6. The book does not state the amount of jitter of Fig. 5.5; `barrel_samples`
takes it as a parameter.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._typing import Seed
from ..errors import NonFiniteError, PSOMError, ShapeError
from ..nodes import equidistant

__all__ = ["BARREL_NAMES", "barrel", "barrel_samples", "barrel_grid"]

#: Component names of the 6-D barrel embedding space.
BARREL_NAMES = ("x1", "x2", "x3", "x4", "x5", "x6")


def barrel(x: ArrayLike) -> NDArray[np.float64]:
    """The barrel mapping of Eq. 5.1: inputs (..., 3) to outputs (..., 3).

    Parameters
    ----------
    x : array_like, shape (..., 3)
        Points (x1, x2, x3), normally in [-1, 1]^3 (slightly outside works too, as long as
        the square root stays real).

    Returns
    -------
    ndarray, shape (..., 3)
        (x4, x5, x6).

    Examples
    --------
    >>> barrel([0.0, 0.0, 0.0])
    array([0., 0., 0.])
    >>> np.round(barrel([1.0, 0.0, 0.0]), 4)
    array([0.8165, 0.    , 0.    ])
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 3:
        raise ShapeError(f"barrel inputs must have shape (..., 3), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise NonFiniteError("barrel inputs hold NaN or infinity")
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    k2 = 1.0 - x3 ** 2 / 4.0 - np.sqrt(x1 ** 2 + x2 ** 2) / 3.0
    if np.any(k2 < 0):
        raise ShapeError("barrel inputs lie too far outside [-1, 1]^3: kappa^2 < 0")
    kappa = np.sqrt(k2)
    return np.stack([kappa * x1 - x3 / 4.0, kappa * x2, x3], axis=-1)


def barrel_grid(shape: Sequence[int] = (3, 3, 3)
                ) -> tuple[NDArray[np.float64], tuple[NDArray[np.float64], ...]]:
    """Regular training set on an equidistant grid of [-1, 1]^3 (Fig. 5.5a-d).

    Returns
    -------
    weights : ndarray, shape (n1, n2, n3, 6)
        Reference vectors (x1..x6) on the grid, ready for ``PSOM(weights, nodes)``.
    nodes : tuple of 3 ndarray
        The grid axes (also the values of x1, x2, x3).

    Examples
    --------
    >>> W, nodes = barrel_grid((3, 3, 3))
    >>> W.shape
    (3, 3, 3, 6)
    """
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3:
        raise ShapeError(f"the barrel lattice is 3-D; got shape {shape}")
    axes = tuple(equidistant(n) for n in shape)
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return np.concatenate([X, barrel(X)], axis=-1), axes


def barrel_samples(shape: Sequence[int] = (3, 3, 3), jitter: float = 0.0,
                   random_state: Seed = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Training samples of Eq. 5.1 taken near a regular grid, with optional jitter (Sect. 5.2).

    Each sample is taken at a grid point of [-1, 1]^3 shifted by independent uniform
    noise in [-jitter, jitter] times the node spacing per axis (Fig. 5.5e-h).

    Parameters
    ----------
    shape : sequence of 3 int
        Grid points per axis.
    jitter : float
        Shift amplitude as a fraction of the node spacing (0 gives the exact grid;
        0.5 lets neighbouring cells touch).
    random_state : None, int or numpy.random.Generator
        Seed of the jitter (``np.random.default_rng``).

    Returns
    -------
    grid : ndarray, shape (n1, n2, n3, 3)
        The nominal grid positions (the node locations a PSOM would assign).
    samples : ndarray, shape (n1, n2, n3, 6)
        The samples (x1..x6) at the jittered positions, in grid order.

    Examples
    --------
    >>> grid, X = barrel_samples((3, 3, 3), jitter=0.2, random_state=0)
    >>> X.shape, bool(np.allclose(X[..., 3:], barrel(X[..., :3])))
    ((3, 3, 3, 6), True)
    """
    W, axes = barrel_grid(shape)
    jitter = float(jitter)
    if not (np.isfinite(jitter) and 0.0 <= jitter <= 0.5):
        raise PSOMError(f"jitter must lie in [0, 0.5] (fraction of the node spacing), got {jitter}")
    grid = W[..., :3]
    spacing = np.array([a[1] - a[0] for a in axes])
    rng = np.random.default_rng(random_state)
    pos = grid + jitter * spacing * rng.uniform(-1.0, 1.0, size=grid.shape)
    return grid.copy(), np.concatenate([pos, barrel(pos)], axis=-1)
