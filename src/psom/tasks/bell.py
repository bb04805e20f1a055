"""The Gaussian bell of Eq. 6.1, the test function of Sect. 6.3.1 and 6.5.

x3 = exp(-(x1^2 + x2^2) / lambda^2) on the square [-1, 1]^2; lambda = 0.3 is
"sharply", lambda = 0.5 "medium sharp" curved.

Examples
--------
>>> float(bell(np.zeros((1, 2)), 0.5)[0, 0])
1.0
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import PSOMError, ShapeError

__all__ = ["bell", "RANGE", "random_points"]

#: The square of Sect. 6.3.1, per input axis.
RANGE = (-1.0, 1.0)


def bell(x12: ArrayLike, lam: float) -> NDArray[np.float64]:
    """Eq. 6.1: (N, 2) points (x1, x2) to (N, 1) values x3."""
    x12 = np.asarray(x12, dtype=float)
    if x12.ndim != 2 or x12.shape[1] != 2:
        raise ShapeError(f"bell expects points of shape (N, 2), got {x12.shape}")
    if not (np.isfinite(lam) and lam > 0):
        raise PSOMError(f"lambda must be a positive number, got {lam!r}")
    return np.exp(-(x12[:, 0] ** 2 + x12[:, 1] ** 2) / lam ** 2)[:, None]


def random_points(n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``n`` points drawn uniformly in the square, shape (n, 2)."""
    return rng.uniform(RANGE[0], RANGE[1], (int(n), 2))
