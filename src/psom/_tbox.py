"""Transformation boxes (T-Boxes, Sect. 9.1): mappings whose parameter vector omega is exposed.

A T-Box is anything with a flat parameter vector ``omega`` that can be read and
replaced from outside ([`TBox`][psom.TBox]). The Meta-PSOM of `psom._meta` learns
omega as a function of the context and re-parameterizes a T-Box in place.

- [`PSOMTBox`][psom.PSOMTBox]: a PSOM (the "T-PSOM") whose reference vectors, or a chosen
  subset of their components, are omega. After re-parameterization it maps in
  every direction the PSOM allows (``tbox.psom.complete`` / ``mapping``), and
  [`PSOMTBox.fine_tune`][psom.PSOMTBox.fine_tune] refines omega on-line with further
  observations.
- [`FunctionTBox`][psom.FunctionTBox]: a user-supplied parametric function ``f(x, omega)``, e.g. a
  chain of homogeneous transforms.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _summary
from ._options import renamed_metric
from .errors import NonFiniteError, ShapeError
from ._manifold import PSOM
from ._search import SearchOptions

if TYPE_CHECKING:
    from ._learning import Adaptation

__all__ = ["TBox", "PSOMTBox", "FunctionTBox", "as_omega"]


@runtime_checkable
class TBox(Protocol):
    """What a Meta-PSOM needs from a T-Box: a readable and replaceable flat omega."""

    @property
    def omega(self) -> NDArray[np.float64]:
        """The current parameter vector, shape (n_omega,) (a copy or read-only view)."""
        ...

    def set_omega(self, omega: ArrayLike) -> None:
        """Install a new parameter vector of the same size."""
        ...


def as_omega(omega: ArrayLike, size: int | None = None) -> NDArray[np.float64]:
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
        The T-PSOM. It is re-parameterized in place (through ``PSOM.set_weights``), so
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
        self.components = psom.component_indices(components)
        if len(set(self.components.tolist())) != self.components.size:
            raise ShapeError(f"components repeat: {self.components.tolist()}")
        self.n_nodes = int(np.prod(psom.shape))

    @property
    def n_omega(self) -> int:
        return self.n_nodes * self.components.size

    @property
    def omega(self) -> NDArray[np.float64]:
        return np.ascontiguousarray(self.psom.flat_weights[:, self.components].T).ravel()

    def set_omega(self, omega: ArrayLike) -> None:
        w = as_omega(omega, self.n_omega)
        with self.psom.update_lock:
            flat = self.psom.flat_weights.copy()
            flat[:, self.components] = w.reshape(self.components.size, self.n_nodes).T
            self.psom.set_weights(flat.reshape(self.psom.weights.shape))

    def fine_tune(self, x: ArrayLike, metric: ArrayLike | None = None, *, rate: ArrayLike,
                  rule: str = "walter", weights: ArrayLike | None = None,
                  **options: Any) -> Adaptation:
        """On-line fine-tuning of omega with further observations (Eq. 4.14), in place.

        After one-shot adaptation ([`psom.MetaPSOM.adapt`][psom.MetaPSOM.adapt]) the T-PSOM
        keeps learning from each new observation of the same context: find the best match
        s* and move every reference vector by ``eps H(a, s*) (x - w(s*))``
        ([`psom.adapt`][]), but only in the omega components; the others
        (e.g. the robot positions shared by every context) stay fixed.

        Parameters
        ----------
        x : array_like, shape (d,) or (B, d)
            Observations of all T-PSOM components, applied in order (NaN: not measured).
        metric : array_like, shape (d,) or (B, d), optional
            Metric of the best-match search. By default p_k of Eq. 8.3 on the known
            components that are *not* part of omega (they locate the observation, the
            omega components are what is learnt); on all known components when omega
            covers every component.
        rate : float or array_like
            Learning rate in (0, 1]: a scalar, or per step of shape (B, 1), applied to
            the omega components; a (d,) or (B, d) rate is masked to them likewise.
        rule : {"walter", "ritter"}
            Eq. 4.14 (stable, default) or Eq. 4.15 (for comparison only).
        **options
            [`psom.SearchOptions`][] fields.
        weights : array_like, optional
            Deprecated name of ``metric``.

        Returns
        -------
        psom.Adaptation
            Per observation: best match, error before and after its step.

        Examples
        --------
        The image of a 1-D T-PSOM (position p -> pixel u) after the camera moved:

        >>> t = PSOMTBox(PSOM([[0.0, 0.0], [1.0, 10.0], [2.0, 20.0]]), components=[1])
        >>> p = np.random.default_rng(0).uniform(0.0, 2.0, 200)
        >>> res = t.fine_tune(np.column_stack([p, 10.0 * p + 3.0]), rate=0.5)
        >>> np.round(t.omega, 2), t.psom.weights[:, 0]
        (array([ 3., 13., 23.]), array([0., 1., 2.]))
        """
        metric = renamed_metric(metric, weights)
        if options:
            SearchOptions.check_keywords(options, self.fine_tune)
        d = self.psom.d
        R = np.asarray(rate, dtype=float)
        if R.ndim > 2 or (R.ndim >= 1 and R.shape[-1] not in (1, d)):
            raise ShapeError(f"rate must be a scalar, per step (B, 1), or per component ({d},) "
                             f"/ (B, {d}); got shape {R.shape}")
        mask = np.zeros(d)
        mask[self.components] = 1.0
        if metric is None and self.components.size < d:
            X, P, _ = self.psom.query_arrays(x, None)
            metric = np.where(mask > 0, 0.0, P)
            x = X
        return self.psom.adapt(x, metric, rate=R * mask, rule=rule, **options)

    def part(self, components: Sequence[int | str]) -> PSOMTBox:
        """A T-Box over some components of the same PSOM (one factor of omega)."""
        return PSOMTBox(self.psom, components)

    def __repr__(self) -> str:
        head, _ = _summary.model_summary(self.psom)
        return f"PSOMTBox({head}, components={self.components.tolist()})"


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

    def __init__(self, f: Callable[[NDArray[np.float64], NDArray[np.float64]], ArrayLike],
                 omega: ArrayLike) -> None:
        self.f = f
        self._omega = as_omega(omega)

    @property
    def n_omega(self) -> int:
        return self._omega.size

    @property
    def omega(self) -> NDArray[np.float64]:
        return self._omega.copy()

    def set_omega(self, omega: ArrayLike) -> None:
        self._omega = as_omega(omega, self.n_omega)

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(self.f(np.asarray(x, dtype=float), self._omega))

    def __repr__(self) -> str:
        return f"FunctionTBox({getattr(self.f, '__name__', 'f')}, n_omega={self.n_omega})"
