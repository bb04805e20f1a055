"""Investment learning with a Meta-PSOM (the "mixture-of-expertise" of Chap. 9).

Two phases (Sect. 9.2):

1. **Investment** ([`MetaPSOM.invest`][psom.MetaPSOM.invest]): in each of a lattice of
   prototypical contexts j a T-Box ([`psom._tbox`][]) has been trained; its parameters omega_j and
   the context observation c_j form the reference vector [c_j, omega_j] of one node
   of the Meta-PSOM.
2. **One-shot adaptation** ([`MetaPSOM.adapt`][psom.MetaPSOM.adapt]): one observation c_new of
   a new context is completed to omega_new = w_omega(s*) (Eq. 9.3, 9.7) and installed in
   the T-Box, which then maps in every direction it supports (Eq. 9.1-9.2, 9.4-9.6).

The best-match search runs on the context components only; omega, however many
hundreds of components it has, is evaluated once at s*. When omega splits into
parts that depend on independent contexts (two independently placed cameras),
[`FactorizedMetaPSOM`][psom.FactorizedMetaPSOM] learns each part by its own Meta-PSOM (Sect. 9.3.3).

After the one-shot step a T-PSOM keeps learning from further observations of the
same context: [`psom.PSOMTBox.fine_tune`][psom.PSOMTBox.fine_tune] applies the on-line
rule Eq. 4.14 ([`psom.adapt`][]) to the omega components only::

    meta.adapt(tbox, c_new)                        # one shot
    tbox.fine_tune(observations, rate=0.3)         # then on-line, (B, d) observations
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _summary
from . import _validation as check
from .errors import CompletionError, ConvergenceWarning, ModelTypeError, ShapeError
from ._manifold import PSOM
from ._options import renamed_metric
from .persistence import loaded_metadata, register, saved_metadata
from ._search import Completion, SearchOptions, Status
from ._tbox import TBox, as_omega

__all__ = ["MetaPSOM", "FactorizedMetaPSOM"]


def _omegas_of(tboxes: Any, count: int) -> NDArray[np.float64]:
    """(count, p) parameter matrix from T-Boxes or from an array of omegas."""
    if not isinstance(tboxes, Sequence) or not all(isinstance(t, TBox) for t in tboxes):
        W = check.real_array(tboxes, "tboxes (omegas)")
        if W.ndim < 2 or int(np.prod(W.shape[:-1])) != count:
            raise ShapeError(f"expected {count} T-Boxes or an omega array of shape ({count}, p) "
                             f"(or the lattice shape + (p,)), got shape {W.shape}")
        return W.reshape(count, -1)
    if len(tboxes) != count:
        raise ShapeError(f"got {len(tboxes)} T-Boxes for {count} prototype contexts")
    omegas = [np.asarray(t.omega, dtype=float).ravel() for t in tboxes]
    sizes = sorted({w.size for w in omegas})
    if len(sizes) != 1:
        raise ShapeError(f"the T-Boxes have omegas of different sizes {sizes}; all prototypes "
                         "must share one parameterization")
    return np.stack(omegas)


class MetaPSOM:
    """A PSOM over prototypical contexts whose reference vectors are [c_j, omega_j].

    Parameters
    ----------
    psom : PSOM
        The Meta-PSOM, components [context (n_context), omega (d - n_context)].
    n_context : int
        Number of context-observation components (the first ones).

    Attributes
    ----------
    psom : PSOM
    n_context, n_omega : int
    shape : tuple of int
        The lattice of prototype contexts.

    Examples
    --------
    Prototypes of the line y = w0 + w1 x, whose parameters depend on a context c:

    >>> c = np.array([[0.0], [1.0], [2.0]])
    >>> omegas = np.hstack([1 + c, c ** 2])           # omega(c) = (1 + c, c^2)
    >>> meta = MetaPSOM.invest(c, omegas)
    >>> omega, result = meta.predict([0.5])
    >>> np.round(omega, 6)
    array([1.5 , 0.25])
    """

    def __init__(self, psom: PSOM, n_context: int) -> None:
        if not isinstance(psom, PSOM):
            raise ModelTypeError(f"psom must be a PSOM, got a value of type {type(psom).__name__}")
        n_context = check.integer(n_context, "n_context")
        if not 1 <= n_context < psom.d:
            raise ShapeError(f"n_context must be in [1, {psom.d - 1}] for a Meta-PSOM with "
                             f"d = {psom.d}, got {n_context}")
        self.psom = psom
        self.n_context = n_context

    # ------------------------------------------------------------------ investment
    @classmethod
    def invest(cls, contexts: ArrayLike, tboxes: Sequence[TBox] | ArrayLike, *,
               shape: Sequence[int] | None = None,
               nodes: str | Sequence[ArrayLike] | None = None) -> MetaPSOM:
        """Investment phase: build the Meta-PSOM from prototype contexts and their T-Boxes.

        Parameters
        ----------
        contexts : array_like, shape (n_1, ..., n_k, c) or (J, c)
            Context observations c_j of the prototypes, on a topologically ordered
            lattice (the lattice need not be rectangular in any world coordinates).
            A (J, c) array is a 1-D lattice unless ``shape`` is given.
        tboxes : sequence of J TBox, or array_like of shape (J, p) or (n_1, ..., n_k, p)
            The trained T-Box of each prototype (its ``omega`` is read now), or the
            omegas themselves; lattice order is C order.
        shape : sequence of int, optional
            Lattice shape for flat (J, c) contexts; prod(shape) must be J.
        nodes : optional
            Node axes of the Meta-PSOM (see [`psom.PSOM`][]); default equidistant.

        Returns
        -------
        MetaPSOM

        Examples
        --------
        >>> grid = np.stack(np.meshgrid([0.0, 1.0], [0.0, 1.0], indexing="ij"), -1)
        >>> meta = MetaPSOM.invest(grid, (grid ** 2).reshape(4, 2))
        >>> meta.shape, meta.n_context, meta.n_omega
        ((2, 2), 2, 2)
        """
        C = check.real_array(contexts, "contexts")
        if C.ndim < 2:
            raise ShapeError(f"contexts must have shape (n_1, ..., n_k, c) or (J, c), "
                             f"got {C.shape}")
        if shape is not None:
            shape = check.lattice_shape(shape)
            J = int(np.prod(C.shape[:-1]))
            if int(np.prod(shape)) != J:
                raise ShapeError(f"lattice shape {shape} holds {int(np.prod(shape))} prototypes, "
                                 f"but {J} contexts were given")
            C = C.reshape(shape + C.shape[-1:])
        lattice = C.shape[:-1]
        count = int(np.prod(lattice))
        omegas = _omegas_of(tboxes, count)
        W = np.concatenate([C.reshape(count, -1), omegas], axis=1).reshape(lattice + (-1,))
        return cls(PSOM(W, nodes), C.shape[-1])

    # ------------------------------------------------------------------ properties
    @property
    def n_omega(self) -> int:
        return self.psom.d - self.n_context

    @property
    def shape(self) -> tuple[int, ...]:
        return self.psom.shape

    @property
    def contexts(self) -> NDArray[np.float64]:
        """Prototype context observations, shape (n_1, ..., n_k, n_context)."""
        return self.psom.weights[..., :self.n_context]

    @property
    def omegas(self) -> NDArray[np.float64]:
        """Prototype parameter vectors, shape (n_1, ..., n_k, n_omega)."""
        return self.psom.weights[..., self.n_context:]

    # ------------------------------------------------------------------ one-shot adaptation
    def predict(self, context: ArrayLike, metric: ArrayLike | None = None, *,
                weights: ArrayLike | None = None,
                **options: Any) -> tuple[NDArray[np.float64], Completion]:
        """omega for context observations (Eq. 9.3): the search uses the context only.

        Parameters
        ----------
        context : array_like, shape (n_context,) or (B, n_context)
            Observations; NaN marks a sensor value that is unavailable (it is then
            completed too, like omega).
        metric : array_like, shape (n_context,) or (B, n_context), optional
            Metric on the context components (default: Eq. 8.3 on the known ones).
        **options
            [`psom.SearchOptions`][] fields.
        weights : array_like, optional
            Deprecated name of ``metric``.

        Returns
        -------
        omega : ndarray, shape (n_omega,) or (B, n_omega)
        completion : Completion
            Of the Meta-PSOM (``x`` holds [context, omega]); check ``converged``.
        """
        metric = renamed_metric(metric, weights)
        if options:
            SearchOptions.check_keywords(options, self.predict)
        X, P = self._query(context, metric)
        result = self.psom.complete(X, P, **options)
        return result.x[..., self.n_context:], result

    def adapt(self, tbox: TBox, context: ArrayLike, metric: ArrayLike | None = None, *,
              strict: bool = False, weights: ArrayLike | None = None,
              **options: Any) -> Completion:
        """One-shot adaptation: re-parameterize ``tbox`` in place for one observed context.

        Parameters
        ----------
        tbox : TBox
            Its omega must have ``n_omega`` entries.
        context : array_like, shape (n_context,)
            The single observation of the new context (NaN: unavailable).
        metric, **options
            As for [`predict`][psom.MetaPSOM.predict] (``weights=``: the deprecated
            name of ``metric``).
        strict : bool
            Raise [`psom.errors.CompletionError`][] instead of installing an omega whose
            search did not match.

        Returns
        -------
        Completion
            The Meta-PSOM's single-query completion. Unless its status is ``MATCHED`` (a
            context off the prototypes' manifold, outside their range, or a search that did
            not converge) a [`ConvergenceWarning`][psom.ConvergenceWarning] names the
            status and omega is installed all the same, or with ``strict=True``
            CompletionError is raised and the T-Box is left as it was.

        See Also
        --------
        psom.PSOMTBox.fine_tune : refine the adapted T-PSOM with further observations.
        """
        metric = renamed_metric(metric, weights)
        if options:
            SearchOptions.check_keywords(options, self.adapt)
        strict = check.boolean(strict, "strict")
        c = check.real_array(context, "context")
        if c.shape != (self.n_context,):
            raise ShapeError(f"adapt takes one context observation of shape ({self.n_context},), "
                             f"got {c.shape}; use predict for batches")
        size = np.size(tbox.omega)
        if size != self.n_omega:
            raise ShapeError(f"the T-Box has {size} parameters but this Meta-PSOM supplies "
                             f"{self.n_omega}")
        omega, result = self.predict(c, metric, **options)
        _report_unmatched([result], strict, "the Meta-PSOM search for this context")
        tbox.set_omega(as_omega(omega, self.n_omega))
        return result

    def _query(self, context: ArrayLike, metric: ArrayLike | None
               ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        c = check.real_array(context, "context")
        if c.ndim not in (1, 2) or c.shape[-1] != self.n_context:
            raise ShapeError(f"context must have shape ({self.n_context},) or (B, "
                             f"{self.n_context}), got {c.shape}")
        X = np.concatenate([c, np.full(c.shape[:-1] + (self.n_omega,), np.nan)], axis=-1)
        if metric is None:
            return X, None
        p = check.real_array(metric, "metric")
        if p.ndim not in (1, 2) or p.shape[-1] != self.n_context:
            raise ShapeError(f"metric must have shape ({self.n_context},) or (B, "
                             f"{self.n_context}), got {p.shape}")
        P = np.concatenate([p, np.zeros(p.shape[:-1] + (self.n_omega,))], axis=-1)
        return X, P

    # ------------------------------------------------------------------ persistence
    def to_state(self) -> tuple[dict[str, Any], dict[str, NDArray[np.float64]]]:
        """JSON-able header and arrays that determine this Meta-PSOM exactly ([`psom.save`][]).

        ``({"n_context": c, "shape": [...]}, {"weights": (n_1..n_k, d), "domain": (k, 2),
        "node0": ..., ...})``.
        """
        arrays = {"weights": np.asarray(self.psom.weights), "domain": self.psom.domain}
        arrays.update({f"node{v}": axis for v, axis in enumerate(self.psom.nodes)})
        state: dict[str, Any] = {"n_context": self.n_context, "shape": list(self.shape)}
        # the inner PSOM's names and metadata travel too (files without them load as before)
        if self.psom.names is not None:
            state["names"] = list(self.psom.names)
        metadata = saved_metadata(self.psom.metadata, "MetaPSOM.psom.metadata")
        if metadata:
            state["metadata"] = metadata
        return state, arrays

    @classmethod
    def from_state(cls, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> MetaPSOM:
        """Rebuild from [`to_state`][psom.MetaPSOM.to_state] output (validated like a fresh
        construction)."""
        W = np.asarray(arrays["weights"], dtype=float)
        if list(W.shape[:-1]) != list(state["shape"]):
            raise ShapeError(f"weights of shape {W.shape} do not match lattice {state['shape']}")
        nodes = [arrays[f"node{v}"] for v in range(W.ndim - 1)]
        names = state.get("names")
        if names is not None and not (isinstance(names, list)
                                      and all(isinstance(n, str) for n in names)):
            raise ShapeError(f"the inner PSOM's names must be a list of strings, got {names!r}")
        inner = PSOM(W, nodes, names=names, domain=arrays["domain"])
        inner.metadata = loaded_metadata(state)
        return cls(inner, state["n_context"])

    def __repr__(self) -> str:
        return _summary.text(*_summary.meta_summary(self))

    def _repr_html_(self) -> str:
        return _summary.html_table(*_summary.meta_summary(self))


class FactorizedMetaPSOM:
    """Several Meta-PSOMs, each supplying one part of omega from its own context (Eq. 9.7).

    Parameters
    ----------
    parts : sequence of MetaPSOM
        In the order their omega parts are concatenated (e.g. left camera, right camera).

    Examples
    --------
    >>> left = MetaPSOM.invest([[0.0], [1.0]], [[0.0], [2.0]])
    >>> right = MetaPSOM.invest([[0.0], [1.0]], [[5.0], [7.0]])
    >>> omega, _ = FactorizedMetaPSOM([left, right]).predict([[0.5], [0.5]])
    >>> np.round(omega, 9)
    array([1., 6.])
    """

    def __init__(self, parts: Sequence[MetaPSOM]) -> None:
        parts = list(parts)
        if not parts or not all(isinstance(p, MetaPSOM) for p in parts):
            raise ModelTypeError(f"parts must be a non-empty sequence of MetaPSOM, got "
                                 f"{[type(p).__name__ for p in parts]}")
        self.parts = parts

    @property
    def n_omega(self) -> int:
        return sum(p.n_omega for p in self.parts)

    def predict(self, contexts: Sequence[ArrayLike], **options: Any
                ) -> tuple[NDArray[np.float64], list[Completion]]:
        """Concatenated omega from one context observation (or batch) per part.

        Parameters
        ----------
        contexts : sequence of array_like
            ``contexts[i]`` of shape (c_i,) or (B, c_i) for part i.

        Returns
        -------
        omega : ndarray, shape (n_omega,) or (B, n_omega)
        completions : list of Completion, one per part
        """
        if len(contexts) != len(self.parts):
            raise ShapeError(f"got {len(contexts)} context observations for {len(self.parts)} "
                             "Meta-PSOM parts")
        if options:
            SearchOptions.check_keywords(options, self.predict)
        out = [p.predict(c, **options) for p, c in zip(self.parts, contexts)]
        return np.concatenate([o for o, _ in out], axis=-1), [r for _, r in out]

    def adapt(self, tbox: TBox, contexts: Sequence[ArrayLike], *, strict: bool = False,
              **options: Any) -> list[Completion]:
        """One-shot adaptation of ``tbox`` whose omega is the concatenation of the parts
        (a warning, or with ``strict`` an error, unless every part's search is MATCHED, as
        in [`MetaPSOM.adapt`][psom.MetaPSOM.adapt])."""
        strict = check.boolean(strict, "strict")
        size = np.size(tbox.omega)
        if size != self.n_omega:
            raise ShapeError(f"the T-Box has {size} parameters but the factorized Meta-PSOM "
                             f"supplies {self.n_omega} ({[p.n_omega for p in self.parts]})")
        if any(np.ndim(c) != 1 for c in contexts):
            raise ShapeError("adapt takes one context observation per part; use predict for "
                             "batches")
        omega, results = self.predict(contexts, **options)
        _report_unmatched(results, strict, "a Meta-PSOM part's search for its context")
        tbox.set_omega(as_omega(omega, self.n_omega))
        return results

    def __repr__(self) -> str:
        return _summary.text(*_summary.factorized_summary(self))

    def _repr_html_(self) -> str:
        return _summary.html_table(*_summary.factorized_summary(self))


def _report_unmatched(results: Sequence[Completion], strict: bool, what: str) -> None:
    """Warn (or raise, if strict) unless every result's status is MATCHED."""
    statuses = [Status(int(r.status)) for r in results]
    failed = [st.name for st in statuses if st != Status.MATCHED]
    if not failed:
        return
    message = (f"{what} ended {', '.join(failed)}, not MATCHED: the omega it gives may be "
               "poor (see the returned Completion)")
    if strict:
        raise CompletionError(message + "; nothing was installed")
    warnings.warn(message + "; it was installed all the same", ConvergenceWarning, stacklevel=3)


register(MetaPSOM, MetaPSOM.to_state, MetaPSOM.from_state)
