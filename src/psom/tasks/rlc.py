"""The series RLC circuit of Sect. 6.6 (Eq. 6.4-6.5) in Friedman's (1991) parameter regime.

Embedding x = (R, L, C, f, Z, Phi): resistance R in ohm, inductance L in henry,
capacitance C in microfarad, frequency f in hertz, impedance Z in ohm and phase
lag Phi in degrees. The frequency range [20, 280] Hz is Friedman's; the book's
text breaks off after "20 <= f".

Examples
--------
>>> z, phi = impedance(np.array([[100.0, 0.0, 1e12, 50.0]])).T
>>> round(float(z[0]), 6), round(float(phi[0]), 6)
(100.0, -0.0)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ShapeError

__all__ = ["RANGES", "NAMES", "impedance", "sample_inputs"]

#: (lo, hi) of R [ohm], L [H], C [uF], f [Hz].
RANGES = np.array([[0.0, 100.0], [0.0, 1.0], [1.0, 11.0], [20.0, 280.0]])
RANGES.setflags(write=False)
NAMES = ("R", "L", "C", "f", "Z", "Phi")


def impedance(rlcf: ArrayLike) -> NDArray[np.float64]:
    """Eq. 6.4-6.5: (N, 4) rows (R, L, C [uF], f) to (N, 2) rows (Z [ohm], Phi [deg])."""
    v = np.asarray(rlcf, dtype=float)
    if v.ndim != 2 or v.shape[1] != 4:
        raise ShapeError(f"impedance expects rows (R, L, C, f) of shape (N, 4), got {v.shape}")
    R, L, C, f = v.T
    omega = 2.0 * np.pi * f
    reactance = omega * L - 1.0 / (omega * C * 1e-6)
    Z = np.sqrt(R ** 2 + reactance ** 2)
    phi = np.degrees(np.arctan2(reactance, R))
    return np.stack([Z, phi], axis=1)


def sample_inputs(n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``n`` uniform random (R, L, C, f) rows in `RANGES`, shape (n, 4)."""
    lo, hi = RANGES[:, 0], RANGES[:, 1]
    return lo + (hi - lo) * rng.random((int(n), 4))
