"""Baseline of Sect. 3.8: a discrete SOM with Local Linear Maps (LLM, Eq. 3.12).

Each node a holds an input prototype w_a, an output y_a and a local Jacobian B_a; the
winner a* (Eq. 3.9) answers F(x) = y_a* + B_a* (x - w_a*) (Eq. 3.12). The soft-max
option replaces winner-takes-all by a normalised Gaussian blend of all units' local
maps (Eq. 3.6): over the lattice distance to a* as in the book ("lattice"), or over
the input distance |x - w_a| ("input"). Only the input-space blend is continuous; the
lattice blend still jumps wherever the winner changes, as the plain LLM does.

Training, in batch form: the prototypes self-organise on the inputs
([`psom.self_organize`][]); then (y_a, B_a) solve, for every node at once,
the least-squares problem weighted by the lattice neighbourhood of each sample's
winner, the fixed point of the on-line LLM output rule of Ritter, Martinetz &
Schulten (1989).
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._options import check_keywords
from ._typing import Seed
from .errors import NonFiniteError, PSOMError, ShapeError
from ._learning import self_organize
from ._utils import lattice_coordinates, squared_distances

__all__ = ["LocalLinearMap"]


class LocalLinearMap:
    """SOM + local linear maps regressor (Eq. 3.12), with an optional soft-max output.

    Parameters
    ----------
    shape : sequence of int
        SOM lattice shape; ``np.prod(shape)`` units.
    softmax : float or None
        Width of the soft-max blend of the units' outputs (lattice units for
        ``blend="lattice"``, input units for ``blend="input"``); None for the plain
        winner-takes-all LLM.
    blend : {"lattice", "input"}
        Distance the soft-max weights decay with (see the module notes).
    sigma_fit : float
        Lattice neighbourhood width used when fitting (y_a, B_a).
    ridge : float
        Tikhonov term on the B_a (keeps units with few samples well-posed).
    **som_options
        Passed to [`psom.self_organize`][] (``steps``, ``sigma``, ``init``, ...).

    Examples
    --------
    >>> x = np.linspace(-1, 1, 400)[:, None]
    >>> llm = LocalLinearMap((8,), random_state=0).fit(x, x ** 2)
    >>> bool(np.max(np.abs(llm.predict(x) - x ** 2)) < 0.05)
    True
    """

    def __init__(self, shape: int | Sequence[int], *, softmax: float | None = None,
                 blend: str = "lattice", sigma_fit: float = 0.5, ridge: float = 1e-8,
                 random_state: Seed = None, **som_options: Any) -> None:
        self.shape = tuple(int(n) for n in np.atleast_1d(shape))
        if blend not in ("lattice", "input"):
            raise ValueError(f"blend must be 'lattice' or 'input', got {blend!r}")
        self.blend = blend
        for name, value in (("sigma_fit", sigma_fit), ("ridge", ridge)) + (
                () if softmax is None else (("softmax", softmax),)):
            if not (np.isfinite(value) and value >= 0 and (name == "ridge" or value > 0)):
                raise PSOMError(f"{name} must be a positive finite number, got {value!r}")
        self.softmax = softmax
        self.sigma_fit = float(sigma_fit)
        self.ridge = float(ridge)
        self.random_state = random_state
        # refused now, not at fit: the keywords of self_organize but its data and seed
        som_keywords = set(inspect.signature(self_organize).parameters) - {"X", "shape",
                                                                            "random_state"}
        check_keywords(som_options, som_keywords, type(self))
        self.som_options = som_options
        lat = lattice_coordinates(self.shape).astype(float)
        self._lat_sq = squared_distances(lat, lat)

    @property
    def n_units(self) -> int:
        return int(np.prod(self.shape))

    def _check(self, X: ArrayLike, name: str, k: int | None = None) -> NDArray[np.float64]:
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[:, None]
        if X.ndim != 2 or (k is not None and X.shape[1] != k):
            want = f"(N, {k})" if k is not None else "(N, p)"
            raise ShapeError(f"{name} must have shape {want}, got {np.shape(X)}")
        if not np.all(np.isfinite(X)):
            raise NonFiniteError(f"{name} holds NaN or infinity")
        return X

    def fit(self, X: ArrayLike, Y: ArrayLike) -> LocalLinearMap:
        """Learn prototypes, outputs and Jacobians from inputs X (N, p) and targets Y (N, q)."""
        X = self._check(X, "X")
        Y = self._check(Y, "Y")
        if Y.shape[0] != X.shape[0]:
            raise ShapeError(f"X and Y need the same number of rows, got {X.shape[0]} and "
                             f"{Y.shape[0]}")
        som = self_organize(X, self.shape, random_state=self.random_state, **self.som_options)
        Wp = som.weights.reshape(-1, X.shape[1])
        h = np.exp(-self._lat_sq[:, som.winners] / (2.0 * self.sigma_fit ** 2))  # (units, N)
        p, q = X.shape[1], Y.shape[1]
        # Weighted moments, then centred at each prototype: z = (1, x - w_a).
        m0 = h.sum(axis=1)
        mx = h @ X
        mxx = (h @ (X[:, :, None] * X[:, None, :]).reshape(X.shape[0], -1)).reshape(-1, p, p)
        my = h @ Y
        mxy = (h @ (X[:, :, None] * Y[:, None, :]).reshape(X.shape[0], -1)).reshape(-1, p, q)
        cx = mx - m0[:, None] * Wp
        cxx = (mxx - mx[:, :, None] * Wp[:, None, :] - Wp[:, :, None] * mx[:, None, :]
               + m0[:, None, None] * Wp[:, :, None] * Wp[:, None, :])
        cxy = mxy - Wp[:, :, None] * my[:, None, :]
        G = np.empty((Wp.shape[0], p + 1, p + 1))
        G[:, 0, 0], G[:, 0, 1:], G[:, 1:, 0], G[:, 1:, 1:] = m0, cx, cx, cxx
        G[:, 1:, 1:] += (self.ridge * np.maximum(m0, 1.0))[:, None, None] * np.eye(p)
        rhs = np.concatenate([my[:, None, :], cxy], axis=1)  # (units, p + 1, q)
        coef = np.linalg.pinv(G) @ rhs
        self.prototypes_ = Wp
        self.outputs_ = coef[:, 0, :]
        self.jacobians_ = coef[:, 1:, :].transpose(0, 2, 1)  # (units, q, p)
        self.quantization_error_ = som.quantization_error
        return self

    def predict(self, X: ArrayLike) -> NDArray[np.float64]:
        """F(x) of Eq. 3.12 (or its soft-max blend) for X (B, p); returns (B, q)."""
        if not hasattr(self, "prototypes_"):
            raise PSOMError("this LocalLinearMap is not fitted yet; call fit(X, Y) first")
        X = self._check(X, "X", self.prototypes_.shape[1])
        dist = squared_distances(X, self.prototypes_)
        win = np.argmin(dist, axis=1)
        if self.softmax is None:
            dx = X - self.prototypes_[win]
            return self.outputs_[win] + np.einsum("bqp,bp->bq", self.jacobians_[win], dx)
        base = self._lat_sq[win] if self.blend == "lattice" else dist - dist[np.arange(
            X.shape[0]), win][:, None]  # shifted by the winner's distance against underflow
        g = np.exp(-base / (2.0 * self.softmax ** 2))  # (B, units)
        g /= g.sum(axis=1, keepdims=True)
        # sum_a g_a (y_a - B_a w_a) + (sum_a g_a B_a) x
        offset = self.outputs_ - np.einsum("aqp,ap->aq", self.jacobians_, self.prototypes_)
        slope = np.einsum("ba,aqp->bqp", g, self.jacobians_)
        return g @ offset + np.einsum("bqp,bp->bq", slope, X)
