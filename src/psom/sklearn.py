"""A scikit-learn regressor backed by a PSOM (the ``[sklearn]`` extra).

The PSOM's embedding space is ``[X columns, y columns]``: ``predict`` completes y
from X, and because the same fitted manifold maps in every direction,
:meth:`PSOMRegressor.inverse` completes X from y and :meth:`PSOMRegressor.complete`
accepts any pattern of known and unknown components.

Three ways to build the lattice (``layout``):

``"grid"``
    The rows of (X, y) are the reference vectors of a ``grid_shape`` lattice in C
    order (the book's actively sampled training sets: 27 samples for a 3x3x3 PSOM).
``"scattered"``
    The rows are scattered samples and X holds their parameter locations: the
    reference vectors come from the least-squares fit :func:`psom.fitting.fit`, with
    an optional second-difference penalty (``smoothing``).
``"self-organize"``
    The rows are unordered and their parameter locations unknown: Kohonen's rule
    (:func:`psom.learning.self_organize`) orders the lattice first.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import ShapeError
from .manifold import PSOM
from .search import Completion, renamed_metric

try:
    from sklearn.base import BaseEstimator, RegressorMixin
    from sklearn.utils.validation import check_is_fitted, validate_data
except ImportError as exc:  # pragma: no cover - the extra is installed in CI
    raise ImportError("psom.sklearn needs scikit-learn: pip install 'psom[sklearn]'") from exc

__all__ = ["PSOMRegressor"]

_LAYOUTS = ("auto", "grid", "scattered", "self-organize")
#: Above this many nodes a lattice is refused: PSOMs are for low-dimensional manifolds, and
#: the default lattice (``n_nodes`` per feature) grows as n_nodes ** n_features.
MAX_NODES = 1024


class PSOMRegressor(RegressorMixin, BaseEstimator):
    """Regression with a Parameterized Self-Organizing Map.

    Parameters
    ----------
    grid_shape : tuple of int, optional
        Lattice shape (n_1, ..., n_m). Default: ``n_nodes`` nodes per input feature.
    layout : {"auto", "grid", "scattered", "self-organize"}
        How the training rows define the lattice (see the module docs); "auto" is
        "grid" when ``grid_shape`` is given and "scattered" otherwise.
    nodes : "auto", "equidistant", "chebyshev" or sequence of m arrays
        Node axes. "auto": for "grid", read from X when the rows form a tensor grid
        of the m input features (X[..., v] varies along axis v only), else
        equidistant on [-1, 1]; for "scattered", equidistant over the bounding box
        of X. The strings place nodes over the bounding box ("scattered") or
        on [-1, 1] ("grid", "self-organize").
    n_nodes : int
        Nodes per input feature when ``grid_shape`` is None.
    smoothing : float
        Second-difference penalty of the scattered fit (>= 0); the small default keeps
        the fit well posed with fewer samples than nodes.
    learning_rate : float
        Rate in (0, 1] of the on-line adaptation (Eq. 4.14) in :meth:`partial_fit`.
    max_search_iter : int
        Largest number of Levenberg-Marquardt steps per completion (``max_iter`` of
        :class:`psom.search.SearchOptions`; named apart from a fitting iteration count).
    margin : float or None
        How far (fraction of each axis span) a best match may leave the node box.
    random_state : None, int or numpy.random.Generator
        Seed of the self-organization (the other layouts are deterministic).

    Attributes
    ----------
    model_ : PSOM
        The fitted PSOM over the components [X columns, y columns].
    n_features_in_ : int
    n_outputs_ : int
    layout_ : str
        The layout used ("grid", "scattered", "self-organize", or "online" when
        :meth:`partial_fit` started from a blank lattice).

    Examples
    --------
    A 3x3 grid of samples of y = x1 * x2 + x1, completed in both directions:

    >>> g = np.linspace(0.0, 1.0, 3)
    >>> X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    >>> y = X[:, 0] * X[:, 1] + X[:, 0]
    >>> reg = PSOMRegressor(grid_shape=(3, 3)).fit(X, y)
    >>> np.round(reg.predict([[0.5, 0.5]]), 6)
    array([0.75])
    >>> x1 = reg.complete([[np.nan, 0.5, 0.75]]).x[0, 0]   # x1 from x2 and y
    >>> round(float(x1), 6)
    0.5
    """

    def __init__(self, grid_shape: Sequence[int] | None = None, layout: str = "auto",
                 nodes="auto", n_nodes: int = 3, smoothing: float = 1e-6,
                 learning_rate: float = 0.5, max_search_iter: int = 50, margin: float | None = 0.5,
                 random_state=None) -> None:
        self.grid_shape = grid_shape
        self.layout = layout
        self.nodes = nodes
        self.n_nodes = n_nodes
        self.smoothing = smoothing
        self.learning_rate = learning_rate
        self.max_search_iter = max_search_iter
        self.margin = margin
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y) -> "PSOMRegressor":
        """Build the PSOM from training rows.

        Parameters
        ----------
        X : array_like, shape (N, n_features)
        y : array_like, shape (N,) or (N, n_outputs)

        Returns
        -------
        self
        """
        X, Y = self._validate(X, y, reset=True)
        shape = self._shape(X.shape[1])
        layout = self._layout()
        data = np.concatenate([X, Y], axis=1)
        if layout == "grid":
            size = int(np.prod(shape))
            if X.shape[0] != size:
                raise ShapeError(f"grid_shape {shape} needs {size} rows (one per node, in C "
                                 f"order of the grid), got {X.shape[0]}")
            W = data.reshape(shape + (data.shape[1],))
            model = PSOM(W, self._grid_nodes(X, shape))
        elif layout == "scattered":
            from .fitting import fit

            if X.shape[1] != len(shape):
                raise ShapeError(f"the scattered layout uses X as parameter locations, so it "
                                 f"needs one lattice axis per feature: grid_shape {shape} for "
                                 f"{X.shape[1]} features")
            nodes = None if isinstance(self.nodes, str) and self.nodes == "auto" else self.nodes
            model = fit(X, data, shape, nodes, smoothing=self.smoothing)
        else:
            from .learning import self_organize

            nodes = None if isinstance(self.nodes, str) and self.nodes == "auto" else self.nodes
            model = self_organize(data, shape, nodes=nodes,
                                  random_state=self.random_state).model
        self.model_ = model
        self.layout_ = layout
        return self

    def partial_fit(self, X, y) -> "PSOMRegressor":
        """On-line adaptation (Eq. 4.14) to a batch of examples, applied in order.

        On the first call, the lattice (``grid_shape``, default ``n_nodes`` per feature)
        is laid over the bounding box of this batch's X with zero outputs, and the
        outputs are learned from there; with ``layout="self-organize"`` (parameter
        locations unknown) the first batch is self-organized instead, as in :meth:`fit`.
        Later calls adapt the fitted model in place.

        Parameters
        ----------
        X : array_like, shape (N, n_features)
        y : array_like, shape (N,) or (N, n_outputs)

        Returns
        -------
        self

        Examples
        --------
        >>> rng = np.random.default_rng(0)
        >>> reg = PSOMRegressor(grid_shape=(3,), learning_rate=0.9)
        >>> for _ in range(3):
        ...     x = rng.uniform(-1.0, 1.0, (50, 1))
        ...     reg = reg.partial_fit(x, 2.0 * x[:, 0] + 1.0)
        >>> bool(abs(reg.predict([[0.3]])[0] - 1.6) < 0.01)
        True
        """
        first = not hasattr(self, "model_")
        X, Y = self._validate(X, y, reset=first)
        if not first and Y.shape[1] != self.n_outputs_:
            raise ShapeError(f"y has {Y.shape[1]} outputs, the model was fitted with "
                             f"{self.n_outputs_}")
        if first and self._layout() == "self-organize":
            return self.fit(X, y)
        if first:
            self.model_ = self._blank_lattice(X, Y.shape[1])
            self.layout_ = "online"
        k = X.shape[1]
        P = np.zeros(self.model_.d)
        P[:k] = self.model_.metric_weights[:k]
        self.model_.adapt(np.concatenate([X, Y], axis=1), P, rate=self.learning_rate,
                          **self._options())
        return self

    def _blank_lattice(self, X: np.ndarray, n_outputs: int) -> PSOM:
        shape = self._shape(X.shape[1])
        if X.shape[1] != len(shape):
            raise ShapeError(f"partial_fit lays the lattice over X, so it needs one axis per "
                             f"feature: grid_shape {shape} for {X.shape[1]} features")
        lo, hi = X.min(axis=0), X.max(axis=0)
        pad = np.where(hi > lo, 0.0, 0.5)  # a constant feature still needs an interval
        spacing = self.nodes if self.nodes in ("equidistant", "chebyshev") else "equidistant"
        return PSOM.from_function(lambda s: np.zeros((len(s), n_outputs)),
                                  np.stack([lo - pad, hi + pad], axis=1), shape,
                                  spacing=spacing)

    # ------------------------------------------------------------------ prediction
    def predict(self, X) -> np.ndarray:
        """Complete the outputs from the inputs.

        Parameters
        ----------
        X : array_like, shape (N, n_features)

        Returns
        -------
        ndarray, shape (N,) or (N, n_outputs)
            1-D when the estimator was fitted with a 1-D y.
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        k = self.n_features_in_
        full = np.full((X.shape[0], self.model_.d), np.nan)
        full[:, :k] = X
        out = self.model_.complete(full, **self._options()).x[:, k:]
        return out[:, 0] if self._y_1d else out

    def inverse(self, y, X=None) -> np.ndarray:
        """Complete the inputs from the outputs (the mapping run backwards).

        Parameters
        ----------
        y : array_like, shape (N,) or (N, n_outputs)
        X : array_like, shape (N, n_features), optional
            Inputs already known (NaN for the unknown ones), used as further
            constraints of the search.

        Returns
        -------
        ndarray, shape (N, n_features)

        Examples
        --------
        >>> X = np.linspace(0.0, 1.0, 4)[:, None]
        >>> reg = PSOMRegressor(grid_shape=(4,)).fit(X, np.exp(X[:, 0]))
        >>> np.round(reg.inverse([np.e ** 0.5]), 3)    # the logarithm, by completion
        array([[0.5]])
        """
        check_is_fitted(self)
        Y = np.asarray(y, dtype=float)
        Y = Y.reshape(-1, 1) if Y.ndim == 1 and self.n_outputs_ == 1 else np.atleast_2d(Y)
        if Y.ndim != 2 or Y.shape[1] != self.n_outputs_:
            raise ShapeError(f"y must have shape (N, {self.n_outputs_}), got {np.shape(y)}")
        full = np.full((Y.shape[0], self.model_.d), np.nan)
        full[:, self.n_features_in_:] = Y
        if X is not None:
            full[:, :self.n_features_in_] = np.asarray(X, dtype=float)
        return self.model_.complete(full, **self._options()).x[:, :self.n_features_in_]

    def complete(self, Z, metric=None, *, weights=None, **options) -> Completion:
        """Associative completion in the joint space [X columns, y columns].

        Parameters
        ----------
        Z : array_like, shape (N, n_features + n_outputs)
            NaN marks the unknown components.
        metric : array_like, shape (n_features + n_outputs,) or (N, ...), optional
            Metric diagonal, as in `psom.PSOM.complete` (``weights=`` is its deprecated
            name).
        **options
            Search options overriding the estimator's ``max_search_iter`` and ``margin``.

        Returns
        -------
        Completion

        Examples
        --------
        >>> g = np.linspace(0.0, 1.0, 3)
        >>> X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
        >>> reg = PSOMRegressor(grid_shape=(3, 3)).fit(X, X.sum(axis=1))
        >>> r = reg.complete([[0.25, np.nan, 1.0]])            # x2 from x1 and y
        >>> round(float(r.x[0, 1]), 6), bool(r.converged[0])
        (0.75, True)
        """
        metric = renamed_metric(metric, weights)
        check_is_fitted(self)
        return self.model_.complete(Z, metric, **{**self._options(), **options})

    # ------------------------------------------------------------------ helpers
    def _validate(self, X, y, *, reset: bool) -> tuple[np.ndarray, np.ndarray]:
        X, y = validate_data(self, X, y, reset=reset, multi_output=True, y_numeric=True,
                             dtype=np.float64)
        if X.shape[0] < 2:
            raise ValueError(f"a PSOM needs at least 2 samples; got n_samples = {X.shape[0]} "
                             "(1 sample)")
        if reset:
            self._y_1d = y.ndim == 1
        Y = y.reshape(-1, 1) if y.ndim == 1 else y
        if reset:
            self.n_outputs_ = Y.shape[1]
        return X, Y.astype(float)

    def _layout(self) -> str:
        if self.layout not in _LAYOUTS:
            raise ValueError(f"layout must be one of {_LAYOUTS}, got {self.layout!r}")
        if self.layout == "auto":
            return "grid" if self.grid_shape is not None else "scattered"
        return self.layout

    def _shape(self, n_features: int) -> tuple[int, ...]:
        if self.grid_shape is None:
            shape = (int(self.n_nodes),) * n_features
        else:
            shape = tuple(int(n) for n in np.atleast_1d(self.grid_shape))
        if any(n < 2 for n in shape) or not shape:
            raise ShapeError(f"every lattice axis needs >= 2 nodes, got {shape}")
        if np.prod(shape, dtype=float) > MAX_NODES:
            raise ShapeError(f"lattice {shape} has {int(np.prod(shape, dtype=float))} nodes, "
                             f"more than {MAX_NODES}; a PSOM models a low-dimensional manifold: "
                             "pass a smaller grid_shape (or reduce the number of features)")
        return shape

    def _grid_nodes(self, X: np.ndarray, shape: tuple[int, ...]):
        if not (isinstance(self.nodes, str) and self.nodes == "auto"):
            return self.nodes
        m = len(shape)
        if X.shape[1] != m:
            return None
        G = X.reshape(shape + (m,))
        axes = []
        for v in range(m):
            axis = G[(0,) * v + (slice(None),) + (0,) * (m - v - 1) + (v,)]
            tensor = np.all(G[..., v] == axis.reshape((1,) * v + (-1,) + (1,) * (m - v - 1)))
            if not tensor or np.any(np.diff(axis) <= 0):
                return None
            axes.append(axis)
        return axes

    def _options(self) -> dict:
        return {"max_iter": self.max_search_iter, "margin": self.margin}

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        tags.regressor_tags.poor_score = True
        return tags
