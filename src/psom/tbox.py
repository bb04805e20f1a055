"""Transformation boxes (T-Boxes, Sect. 9.1): mappings whose parameter vector omega is exposed.

A T-Box is anything with a flat parameter vector ``omega`` that can be read and
replaced from outside (:class:`TBox`). The Meta-PSOM of :mod:`psom.meta` learns
omega as a function of the context and re-parameterizes a T-Box in place.

- :class:`PSOMTBox`: a PSOM (the "T-PSOM") whose reference vectors, or a chosen
  subset of their components, are omega. After re-parameterization it maps in
  every direction the PSOM allows (``tbox.psom.complete`` / ``mapping``).
- :class:`FunctionTBox`: a user-supplied parametric function ``f(x, omega)``, e.g. a
  chain of homogeneous transforms.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from .errors import NonFiniteError, ShapeError
from .manifold import PSOM

__all__ = ["TBox", "PSOMTBox", "FunctionTBox", "as_omega"]


@runtime_checkable
class TBox(Protocol):
    """What a Meta-PSOM needs from a T-Box: a readable and replaceable flat omega."""

    @property
    def omega(self) -> np.ndarray:
        """The current parameter vector, shape (n_omega,) (a copy or read-only view)."""
        ...

    def set_omega(self, omega) -> None:
        """Install a new parameter vector of the same size."""
        ...


def as_omega(omega, size: int | None = None) -> np.ndarray:
    """Check and copy a parameter vector: 1-D, finite and (if given) of length ``size``."""
    w = np.array(omega, dtype=float)
    if w.ndim != 1:
        raise ShapeError(f"omega must be a 1-D parameter vector, got shape {w.shape}")
    if size is not None and w.size != size:
        raise ShapeError(f"omega has {w.size} entries; this T-Box expects {size}")
    if not np.all(np.isfinite(w)):
        raise NonFiniteError("omega holds NaN or infinity")
    return w


class PSOMTBox:
    """A PSOM as T-Box: omega is its reference vectors, restricted to some components.

    Parameters
    ----------
    psom : PSOM
        The T-PSOM. It is re-parameterized in place (through ``PSOM._set_weights``), so
        every mapping obtained from it afterwards uses the new weights.
    components : sequence of int or str, optional
        The components that form omega (all d by default). The others (e.g. robot
        positions shared by every context) stay fixed.

    Notes
    -----
    omega is laid out component-major: ``omega[j * N + a]`` is component
    ``components[j]`` of node ``a`` (nodes in C order, N nodes). So the omega of
    ``PSOMTBox(psom, A + B)`` is the concatenation of those of ``(psom, A)`` and
    ``(psom, B)``, which is what a factorized Meta-PSOM delivers.

    Examples
    --------
    >>> t = PSOMTBox(PSOM([[0.0, 1.0], [1.0, 3.0]]), components=[1])
    >>> t.omega
    array([1., 3.])
    >>> t.set_omega([2.0, 4.0]); t.psom.weights[:, 1]
    array([2., 4.])
    """

    def __init__(self, psom: PSOM, components: Sequence[int | str] | None = None) -> None:
        if not isinstance(psom, PSOM):
            raise TypeError(f"PSOMTBox needs a PSOM, got {type(psom).__name__}")
        self.psom = psom
        self.components = psom._columns(components)
        if len(set(self.components.tolist())) != self.components.size:
            raise ShapeError(f"components repeat: {self.components.tolist()}")
        self.n_nodes = int(np.prod(psom.shape))

    @property
    def n_omega(self) -> int:
        return self.n_nodes * self.components.size

    @property
    def omega(self) -> np.ndarray:
        return np.ascontiguousarray(self.psom._flat[:, self.components].T).ravel()

    def set_omega(self, omega) -> None:
        w = as_omega(omega, self.n_omega)
        flat = self.psom._flat.copy()
        flat[:, self.components] = w.reshape(self.components.size, self.n_nodes).T
        self.psom._set_weights(flat.reshape(self.psom.weights.shape))

    def part(self, components: Sequence[int | str]) -> "PSOMTBox":
        """A T-Box over some components of the same PSOM (one factor of omega)."""
        return PSOMTBox(self.psom, components)

    def __repr__(self) -> str:
        return f"PSOMTBox({self.psom!r}, components={self.components.tolist()})"


class FunctionTBox:
    """A parametric function as T-Box: ``y = f(x, omega)``.

    Parameters
    ----------
    f : callable
        ``f(x, omega) -> y`` for a batch x of shape (B, ...) and omega of shape (n_omega,).
    omega : array_like, shape (n_omega,)
        Initial parameters.

    Examples
    --------
    >>> line = FunctionTBox(lambda x, w: w[0] * x + w[1], [2.0, 1.0])
    >>> line(np.array([0.0, 1.0]))
    array([1., 3.])
    """

    def __init__(self, f: Callable[[np.ndarray, np.ndarray], np.ndarray], omega) -> None:
        self.f = f
        self._omega = as_omega(omega)

    @property
    def n_omega(self) -> int:
        return self._omega.size

    @property
    def omega(self) -> np.ndarray:
        return self._omega.copy()

    def set_omega(self, omega) -> None:
        self._omega = as_omega(omega, self.n_omega)

    def __call__(self, x) -> np.ndarray:
        return np.asarray(self.f(np.asarray(x, dtype=float), self._omega))

    def __repr__(self) -> str:
        return f"FunctionTBox({getattr(self.f, '__name__', 'f')}, n_omega={self.n_omega})"
