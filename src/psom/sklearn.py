"""scikit-learn regressors backed by a PSOM (the ``[sklearn]`` extra, scikit-learn >= 1.6).

The PSOM's embedding space is ``[X columns, y columns]``: ``predict`` completes y
from X, and because the same fitted manifold maps in every direction,
[`PSOMRegressor.inverse`][psom.sklearn.PSOMRegressor.inverse] completes X from y and
[`PSOMRegressor.complete`][psom.sklearn.PSOMRegressor.complete] accepts any pattern of known and
unknown components.

Three ways to build the lattice (``layout``):

``"grid"``
    X holds the lattice coordinates of the rows: the rows of (X, y) are the
    reference vectors of a ``grid_shape`` lattice, in any order (the book's
    actively sampled training sets: 27 samples for a 3x3x3 PSOM). Rows that miss
    some nodes, as a cross-validation fold does, are fitted by the smoothed least
    squares of [`psom.fit`][] on the same lattice; rows that lie on no lattice
    of that shape are refused. With fewer features than lattice axes the
    parameters are latent and the rows must be one per node in C order.
``"scattered"``
    The rows are scattered samples and X holds their parameter locations: the
    reference vectors come from the least-squares fit [`psom.fit`][], with
    an optional second-difference penalty (``smoothing``).
    [`PSOMRegressorCV`][psom.sklearn.PSOMRegressorCV] chooses the lattice size and the
    penalty by cross-validation.
``"self-organize"``
    The rows are unordered and their parameter locations unknown: Kohonen's rule
    ([`psom.self_organize`][]) orders the lattice first.

[`predict`][psom.sklearn.PSOMRegressor.predict] and
[`inverse`][psom.sklearn.PSOMRegressor.inverse] flag answers outside the training domain (an
[`ExtrapolationWarning`][psom.errors.ExtrapolationWarning], or an error with
``extrapolation="raise"``).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _validation as check
from .errors import (CompletionError, ConvergenceWarning, DTypeError, ExtrapolationWarning,
                     NameMismatchError, PSOMError, ShapeError)
from ._fitting import fit
from ._learning import self_organize
from ._manifold import PSOM
from .nodes import equidistant
from ._search import Completion, Status

#: The oldest scikit-learn this module runs on (``validate_data`` and ``__sklearn_tags__``
#: arrived in 1.6); the ``sklearn`` extra of pyproject.toml asks for the same.
MIN_SKLEARN_VERSION = (1, 6)
_NEEDS = "psom.sklearn needs scikit-learn >= {}.{}".format(*MIN_SKLEARN_VERSION)


def _check_sklearn_version() -> None:
    try:
        import sklearn
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise ImportError(f"{_NEEDS}, which is not installed: pip install 'psom[sklearn]'") from exc
    found = tuple(int(part) for part in re.findall(r"\d+", sklearn.__version__)[:2])
    if found < MIN_SKLEARN_VERSION:
        raise ImportError(f"{_NEEDS} (validate_data, __sklearn_tags__); found scikit-learn "
                          f"{sklearn.__version__}: upgrade it, e.g. pip install --upgrade "
                          "'scikit-learn>={}.{}'".format(*MIN_SKLEARN_VERSION))


_check_sklearn_version()

from sklearn.base import BaseEstimator, RegressorMixin  # noqa: E402
from sklearn.model_selection import GridSearchCV, KFold  # noqa: E402
from sklearn.utils import Tags  # noqa: E402
from sklearn.utils.validation import check_is_fitted, validate_data  # noqa: E402

__all__ = ["PSOMRegressor", "PSOMRegressorCV"]

#: The ``nodes`` argument: "auto", a spacing name, or one array of node values per axis.
NodesLike = str | Sequence[ArrayLike]
_LAYOUTS = ("auto", "grid", "scattered", "self-organize", "kernel", "best")
_EXTRAPOLATION = ("warn", "raise", "ignore")
#: Above this many nodes a lattice is refused: PSOMs are for low-dimensional manifolds, and
#: the default lattice (``n_nodes`` per feature) grows as n_nodes ** n_features.
MAX_NODES = 1024
#: ``n_nodes="auto"``: samples per reference vector, and the most nodes per axis.
AUTO_SAMPLES_PER_NODE = 2
AUTO_MAX_NODES_PER_AXIS = 7
#: Feature values closer than this fraction of the feature's range count as one lattice value.
LATTICE_TOL = 1e-9


def _distinct_values(column: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct values of a column (LATTICE_TOL of its range apart), each entry's rank."""
    order = np.argsort(column, kind="stable")
    ordered = column[order]
    starts = np.r_[True, np.diff(ordered) > LATTICE_TOL * (ordered[-1] - ordered[0])]
    ranks = np.empty(column.size, dtype=np.intp)
    ranks[order] = np.cumsum(starts) - 1
    return ordered[starts], ranks


def _lattice_of(X: np.ndarray, shape: tuple[int, ...]) -> tuple[list[np.ndarray], np.ndarray]:
    """The values each feature takes and every row's lattice index, for rows on a lattice.

    Rows lie on a lattice of ``shape`` when feature v takes at most ``shape[v]`` distinct
    values (and at least 2, to span the axis): they are then a subset of the product of
    those values. An affine map of the features (a StandardScaler) keeps this property.
    """
    found = [_distinct_values(X[:, v]) for v in range(X.shape[1])]
    counts = [values.size for values, _ in found]
    too_many = [f"feature {v} takes {u} distinct values (> {n})"
                for v, (u, n) in enumerate(zip(counts, shape)) if u > n]
    if too_many:
        raise ShapeError(f"grid_shape {shape}: the {X.shape[0]} rows lie on no lattice of this "
                         f"shape: {'; '.join(too_many)}. Scattered samples need "
                         "layout='scattered' (or a grid_shape with that many nodes per axis)")
    constant = [v for v, u in enumerate(counts) if u < 2]
    if constant:
        raise ShapeError(f"grid_shape {shape}: feature {constant[0]} takes a single value, so "
                         "the rows span no lattice axis there")
    return [values for values, _ in found], np.stack([rank for _, rank in found], axis=1)


def _rows(mask: np.ndarray, total: int) -> str:
    """'3 of 20 queries (rows 1, 4, 9)', the first five rows named."""
    rows = np.flatnonzero(mask)
    listed = ", ".join(str(i) for i in rows[:5]) + (", ..." if rows.size > 5 else "")
    return f"{rows.size} of {total} queries (rows {listed})"


def _is_auto(option: object) -> bool:
    return isinstance(option, str) and option == "auto"


def _default_node_count(n_samples: int, n_features: int) -> int:
    """Nodes per feature for ``n_nodes="auto"``: the largest lattice the samples determine.

    At least ``AUTO_SAMPLES_PER_NODE`` samples per reference vector, at most
    ``AUTO_MAX_NODES_PER_AXIS`` nodes per axis (polynomials of higher degree swing between
    scattered samples) and ``MAX_NODES`` in all; never fewer than 2.
    """
    budget = min(n_samples / AUTO_SAMPLES_PER_NODE, MAX_NODES)
    n = int(np.floor(budget ** (1.0 / n_features) + 1e-9))
    return int(np.clip(n, 2, AUTO_MAX_NODES_PER_AXIS))


def _check_enough_rows(n_samples: int, n_features: int, who: str) -> None:
    """Refuse fewer rows than 2^m: the multilinear part of a lattice is free of the penalty."""
    if 2.0 ** n_features > n_samples:
        raise ShapeError(f"{who}: {n_samples} rows cannot determine a lattice over {n_features} "
                         f"features, which needs at least 2^{n_features} rows (the smoothing "
                         "penalty leaves functions linear along every axis free); a PSOM models "
                         "a low-dimensional manifold: reduce the features or add rows")


def _given_names(data: Any) -> list[str] | None:
    """The column names of a DataFrame or the name of a Series (pandas or any library with
    the same attributes, so pandas is not imported), when they are all strings."""
    columns = getattr(data, "columns", None)
    names: list[Any] | None
    if columns is not None and not isinstance(data, np.ndarray):
        names = list(columns)
    else:
        name = getattr(data, "name", None) if not isinstance(data, np.ndarray) else None
        names = None if name is None else [name]
    return names if names and all(isinstance(n, str) for n in names) else None


def _scattered_model(X: np.ndarray, data: np.ndarray, shape: tuple[int, ...], nodes: NodesLike,
                     smoothing: float, names: Sequence[str] | None = None) -> PSOM:
    if X.shape[1] != len(shape):
        raise ShapeError(f"the scattered layout uses X as parameter locations, so it needs one "
                         f"lattice axis per feature: grid_shape {shape} for {X.shape[1]} "
                         "features")
    return fit(X, data, shape, None if _is_auto(nodes) else nodes, smoothing=smoothing,
               names=names)


class _PSOMEstimator(RegressorMixin, BaseEstimator):
    """Prediction and completion shared by `PSOMRegressor` and `PSOMRegressorCV`."""

    def predict(self, X: ArrayLike) -> np.ndarray:
        """Complete the outputs from the inputs.

        Parameters
        ----------
        X : array_like, shape (N, n_features)

        Returns
        -------
        ndarray, shape (N,) or (N, n_outputs)
            1-D when the estimator was fitted with a 1-D y.

        Warns
        -----
        ExtrapolationWarning
            Some rows lie outside the training domain (``extrapolation="warn"``).
        ConvergenceWarning
            Some rows inside the domain did not match (see
            [`complete`][psom.sklearn.PSOMRegressor.complete]).
        """
        check_is_fitted(self)
        queries = validate_data(self, X, reset=False)
        k = self.n_features_in_
        full = np.full((queries.shape[0], self.model_.d), np.nan)
        full[:, :k] = queries
        result = self.model_.complete(full, **self._options())
        self._check_status(result)
        out = result.x[:, k:]
        return out[:, 0] if self._y_1d else out

    def inverse(self, y: ArrayLike, X: ArrayLike | None = None) -> np.ndarray:
        """Complete the inputs from the outputs (the mapping run backwards).

        In a pipeline, call it on the last step and map the answer back through the
        transformers before it: ``pipe[:-1].inverse_transform(pipe[-1].inverse(y))``
        (scikit-learn transforms X only, so y goes in as it is).

        Parameters
        ----------
        y : array_like, shape (N,) or (N, n_outputs)
        X : array_like, shape (N, n_features), optional
            Inputs already known (NaN for the unknown ones), used as further
            constraints of the search.

        Returns
        -------
        ndarray, shape (N, n_features)

        Warns
        -----
        ExtrapolationWarning
            The best match of some rows lies outside the training domain.
        ConvergenceWarning
            Some targets are off the manifold (status ``NEAREST``: the answer is the
            input of its nearest point) or their search did not converge.

        Examples
        --------
        >>> X = np.linspace(0.0, 1.0, 4)[:, None]
        >>> reg = PSOMRegressor(grid_shape=(4,)).fit(X, np.exp(X[:, 0]))
        >>> np.round(reg.inverse([np.e ** 0.5]), 3)    # the logarithm, by completion
        array([[0.5]])

        From a fitted pipeline (StandardScaler, then a 5x5 PSOM of y = x1 * x2):

        >>> from sklearn.pipeline import make_pipeline
        >>> from sklearn.preprocessing import StandardScaler
        >>> g = np.linspace(1.0, 2.0, 5)
        >>> X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
        >>> pipe = make_pipeline(StandardScaler(), PSOMRegressor(grid_shape=(5, 5)))
        >>> pipe = pipe.fit(X, X[:, 0] * X[:, 1])
        >>> scaled = pipe[-1].inverse([3.0], X=pipe[:-1].transform([[1.5, np.nan]]))
        >>> np.round(pipe[:-1].inverse_transform(scaled), 6)    # x2 = 3 / 1.5
        array([[1.5, 2. ]])
        """
        check_is_fitted(self)
        Y = _numeric_values(y, "y")
        Y = Y.reshape(-1, 1) if Y.ndim == 1 and self.n_outputs_ == 1 else np.atleast_2d(Y)
        if Y.ndim != 2 or Y.shape[1] != self.n_outputs_:
            raise ShapeError(f"y must have shape (N, {self.n_outputs_}), got {np.shape(y)}")
        full = np.full((Y.shape[0], self.model_.d), np.nan)
        full[:, self.n_features_in_:] = Y
        if X is not None:
            # no broadcasting: one row of known inputs per target, every feature given or NaN
            known = _numeric_values(X, "X")
            expected = (Y.shape[0], self.n_features_in_)
            if known.shape != expected:
                raise ShapeError(f"X must have shape {expected} (one row per row of y, NaN for "
                                 f"the unknown features), got {known.shape}")
            full[:, :self.n_features_in_] = known
        result = self.model_.complete(full, **self._options())
        self._check_status(result)
        return result.x[:, :self.n_features_in_]

    def complete(self, Z: ArrayLike, metric: ArrayLike | None = None,
                 **options: Any) -> Completion:
        """Associative completion in the joint space [X columns, y columns].

        Parameters
        ----------
        Z : array_like, shape (N, n_features + n_outputs)
            NaN marks the unknown components.
        metric : array_like, shape (n_features + n_outputs,) or (N, ...), optional
            Metric diagonal, as in [`psom.PSOM.complete`][].
        **options
            Further arguments of [`psom.PSOM.complete`][] (``s0``, ``bounds``, ``restarts``,
            search options); search options override the estimator's ``max_search_iter``
            and ``margin``.

        Returns
        -------
        Completion
            Its ``status`` and ``extrapolated`` fields flag the answers that did not
            match or lie outside the training domain (no warning: the caller holds them).

        Examples
        --------
        >>> g = np.linspace(0.0, 1.0, 3)
        >>> X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
        >>> reg = PSOMRegressor(grid_shape=(3, 3)).fit(X, X.sum(axis=1))
        >>> r = reg.complete([[0.25, np.nan, 1.0]])            # x2 from x1 and y
        >>> round(float(r.x[0, 1]), 6), bool(r.converged[0])
        (0.75, True)
        """
        check_is_fitted(self)
        return self.model_.complete(Z, metric, **{**self._options(), **options})

    # ------------------------------------------------------------------ helpers
    def _validate(self, X: ArrayLike, y: ArrayLike, *,
                  reset: bool) -> tuple[np.ndarray, np.ndarray]:
        target_names = _given_names(y)
        inputs, target = validate_data(self, X, y, reset=reset, multi_output=True,
                                       y_numeric=True, dtype=np.float64)
        if inputs.shape[0] < 2:
            raise ValueError(f"a PSOM needs at least 2 samples; got n_samples = "
                             f"{inputs.shape[0]} (1 sample)")
        if reset:
            self._y_1d = target.ndim == 1
        Y = target.reshape(-1, 1) if target.ndim == 1 else target
        if reset:
            self.n_outputs_ = Y.shape[1]
            self._target_names = self._output_names(target_names)
        return inputs, Y.astype(float)

    def _output_names(self, given: list[str] | None) -> tuple[str, ...]:
        """The outputs' names: y's own (a named Series or DataFrame), else "y" for one
        output and "y0", "y1", ... for several (underscores prepended where a feature
        already has that name)."""
        features = self._feature_names()
        if given is not None:
            if len(given) != self.n_outputs_:
                raise NameMismatchError(f"y has {self.n_outputs_} outputs but {len(given)} "
                                        f"names {given}")
            clash = [n for n in given if n in features]
            if clash:
                raise NameMismatchError(f"y's names {clash} are also names of X's features; "
                                        "the model's components need distinct names")
            return tuple(given)
        names = ["y"] if self.n_outputs_ == 1 else [f"y{j}" for j in range(self.n_outputs_)]
        while any(n in features for n in names):
            names = ["_" + n for n in names]
        return tuple(names)

    def _feature_names(self) -> tuple[str, ...]:
        """X's column names (``feature_names_in_``), else "x0", "x1", ... as scikit-learn
        names unnamed features."""
        given = getattr(self, "feature_names_in_", None)
        if given is not None:
            return tuple(str(n) for n in given)
        return tuple(f"x{i}" for i in range(self.n_features_in_))

    def _component_names(self) -> tuple[str, ...]:
        """The fitted model's component names: the features', then the outputs'."""
        return self._feature_names() + self._target_names

    def get_feature_names_out(self, input_features: ArrayLike | None = None) -> np.ndarray:
        """Names of the outputs [`predict`][psom.sklearn.PSOMRegressor.predict] returns.

        y's own names when it was fitted with a named pandas Series or DataFrame, else
        "y" (one output) or "y0", "y1", ...; ``model_`` carries the same names after the
        features' (``feature_names_in_``, or "x0", "x1", ...), so that
        ``model_.mapping(feature_names, output_names)`` maps by name.

        Parameters
        ----------
        input_features : array_like of str, optional
            The input feature names, as a Pipeline passes them: checked against
            ``feature_names_in_`` (or their count against ``n_features_in_``).

        Returns
        -------
        ndarray of str objects, shape (n_outputs,)
        """
        check_is_fitted(self)
        if input_features is not None:
            given = [str(n) for n in np.asarray(input_features, dtype=object).ravel()]
            known = getattr(self, "feature_names_in_", None)
            if known is not None and given != [str(n) for n in known]:
                raise NameMismatchError(f"input_features {given} are not the feature names "
                                        f"seen in fit, {list(known)}")
            if len(given) != self.n_features_in_:
                raise NameMismatchError(f"input_features has {len(given)} names, the estimator "
                                        f"was fitted with {self.n_features_in_} features")
        return np.asarray(self._target_names, dtype=object)

    def _extrapolation_policy(self) -> str:
        if self.extrapolation not in _EXTRAPOLATION:
            raise PSOMError(f"extrapolation must be one of {_EXTRAPOLATION}, got "
                            f"{self.extrapolation!r}")
        return self.extrapolation

    def _check_status(self, result: Completion) -> None:
        """Flag the answers that did not match (Completion.status), by their cause.

        Answers whose best match left the training domain follow ``extrapolation``; the
        others that did not match (a target off the manifold, a search that did not
        converge) always warn, as [`psom.PSOM.mapping`][] does.
        """
        policy = self._extrapolation_policy()
        outside = np.atleast_1d(result.extrapolated)
        if policy != "ignore" and outside.any():
            message = (f"{_rows(outside, len(result))} lie outside the training domain "
                       "(their best match leaves the model's domain, model_.domain), where the "
                       "PSOM extrapolates and its answers are unreliable (extrapolation="
                       f"{policy!r}; 'ignore' silences this, 'raise' refuses such queries)")
            if policy == "raise":
                raise CompletionError(message)
            warnings.warn(message, ExtrapolationWarning, stacklevel=3)
        status = np.atleast_1d(result.status)
        unmatched = (status != Status.MATCHED) & ~outside
        if unmatched.any():
            counts = {st.name: int(np.count_nonzero(status[unmatched] == st)) for st in Status}
            causes = ", ".join(f"{n} {name}" for name, n in counts.items() if n)
            warnings.warn(f"{_rows(unmatched, len(result))} did not match ({causes}: NEAREST "
                          "targets are off the manifold and get its nearest point); call "
                          "complete() to inspect their status", ConvergenceWarning, stacklevel=3)

    def _options(self) -> dict[str, Any]:
        return {"max_iter": self.max_search_iter, "margin": self.margin}

    def __sklearn_tags__(self) -> Tags:
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        tags.regressor_tags.poor_score = True
        return tags


class PSOMRegressor(_PSOMEstimator):
    """Regression with a Parameterized Self-Organizing Map.

    Parameters
    ----------
    grid_shape : tuple of int, optional
        Lattice shape (n_1, ..., n_m). Default: ``n_nodes`` nodes per input feature.
    layout : {"auto", "grid", "scattered", "self-organize", "kernel", "best"}
        How the training rows define the lattice (see the module docs); "auto" is
        "grid" when ``grid_shape`` is given and "scattered" otherwise. "kernel": a
        [`psom.KernelPSOM`][psom.KernelPSOM] through the rows (no lattice; ``grid_shape``,
        ``nodes``, ``n_nodes`` and ``smoothing`` unused); "best": [`psom.fit`][psom.fit]'s
        ``method="auto"``, the lattice, smoothed fit or kernel manifold that
        cross-validates best on the rows (``model_.metadata["fit"]`` says which).
    nodes : "auto", "equidistant", "chebyshev" or sequence of m arrays
        Node axes. "auto": for "grid" with one feature per lattice axis, the values
        the features take (equidistant over their range along an axis where the
        rows miss some lattice values); for "grid" over latent parameters,
        equidistant on [-1, 1]; for "scattered", equidistant over the bounding box
        of X. The strings place nodes over the bounding box ("scattered") or
        on [-1, 1] ("grid", "self-organize").
    n_nodes : int or "auto"
        Nodes per input feature when ``grid_shape`` is None. "auto": with
        ``layout="grid"``, as many as the feature takes distinct values; otherwise the
        largest count (at most 7) that leaves at least 2 training rows per node (at least 2;
        in [`partial_fit`][psom.sklearn.PSOMRegressor.partial_fit], counted on the first batch).
        [`PSOMRegressorCV`][psom.sklearn.PSOMRegressorCV] chooses it by cross-validation
        instead.
    smoothing : float
        Second-difference penalty of the least-squares fit (>= 0) of the "scattered"
        layout and of "grid" rows that miss lattice nodes; the small default keeps
        the fit well posed with fewer samples than nodes.
    learning_rate : float
        Rate in (0, 1] of the on-line adaptation (Eq. 4.14) in
        [`partial_fit`][psom.sklearn.PSOMRegressor.partial_fit].
    max_search_iter : int
        Largest number of Levenberg-Marquardt steps per completion (``max_iter`` of
        [`psom.SearchOptions`][]; named apart from a fitting iteration count).
    margin : float or None
        How far (fraction of each axis span) a best match may leave the node box.
    extrapolation : {"warn", "raise", "ignore"}
        What [`predict`][psom.sklearn.PSOMRegressor.predict] and
        [`inverse`][psom.sklearn.PSOMRegressor.inverse] do with rows whose best match
        lies outside the training domain (``Completion.extrapolated``, status
        ``EXTRAPOLATED``): warn with an
        [`ExtrapolationWarning`][psom.errors.ExtrapolationWarning], raise a
        [`CompletionError`][psom.errors.CompletionError], or answer silently. Rows that
        fail to match for another reason (a target off the manifold) warn with a
        [`ConvergenceWarning`][psom.errors.ConvergenceWarning].
    random_state : None, int or numpy.random.Generator
        Seed of the self-organization (the other layouts are deterministic).

    Attributes
    ----------
    model_ : PSOM
        The fitted PSOM over the components [X columns, y columns], named after them
        (``feature_names_in_`` or "x0", "x1", ..., then
        [`get_feature_names_out`][psom.sklearn.PSOMRegressor.get_feature_names_out]), so
        ``model_.mapping(["A", "phi"], ["w"])`` maps by the DataFrame's column names.
    n_features_in_ : int
    feature_names_in_ : ndarray of str
        X's column names, when it was a DataFrame with string column names.
    n_outputs_ : int
    layout_ : str
        The layout used ("grid", "scattered", "self-organize", or "online" when
        [`partial_fit`][psom.sklearn.PSOMRegressor.partial_fit] started from a blank lattice).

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

    Rows that miss some lattice nodes (a cross-validation fold) are fitted by
    smoothed least squares on the same lattice:

    >>> reg = PSOMRegressor(grid_shape=(3, 3)).fit(X[1:], y[1:])
    >>> np.round(reg.predict([[0.5, 0.5]]), 6)
    array([0.75])
    """

    def __init__(self, grid_shape: Sequence[int] | None = None, layout: str = "auto",
                 nodes: NodesLike = "auto", n_nodes: int | str = "auto", smoothing: float = 1e-6,
                 learning_rate: float = 0.5, max_search_iter: int = 50, margin: float | None = 0.5,
                 extrapolation: str = "warn",
                 random_state: int | np.random.Generator | None = None) -> None:
        self.grid_shape = grid_shape
        self.layout = layout
        self.nodes = nodes
        self.n_nodes = n_nodes
        self.smoothing = smoothing
        self.learning_rate = learning_rate
        self.max_search_iter = max_search_iter
        self.margin = margin
        self.extrapolation = extrapolation
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, X: ArrayLike, y: ArrayLike) -> PSOMRegressor:
        """Build the PSOM from training rows.

        Parameters
        ----------
        X : array_like, shape (N, n_features)
        y : array_like, shape (N,) or (N, n_outputs)

        Returns
        -------
        self

        Raises
        ------
        ShapeError
            With the "grid" layout: rows that lie on no lattice of ``grid_shape``
            (some feature takes more distinct values than its axis has nodes), or,
            over latent parameters, not one row per node.
        """
        X, Y = self._validate(X, y, reset=True)
        self._extrapolation_policy()
        layout = self._layout()
        shape = self._shape(X) if layout not in ("kernel", "best") else (0,)
        data = np.concatenate([X, Y], axis=1)
        names = self._component_names()
        if layout in ("kernel", "best"):
            from ._fitting import fit_auto
            from ._kernel import KernelPSOM

            model = (KernelPSOM(X, data, names=names) if layout == "kernel"
                     else fit_auto(X, data, names=names))
        elif layout == "grid":
            model = self._grid_model(X, data, shape, names)
        elif layout == "scattered":
            model = _scattered_model(X, data, shape, self.nodes, self.smoothing, names)
        else:
            nodes = None if _is_auto(self.nodes) else self.nodes
            model = self_organize(data, shape, nodes=nodes, random_state=self.random_state,
                                  names=names).model
        self.model_ = model
        self.layout_ = layout
        return self

    def _grid_model(self, X: np.ndarray, data: np.ndarray, shape: tuple[int, ...],
                    names: Sequence[str]) -> PSOM:
        """The rows as reference vectors, or a fit on their lattice when nodes are missing."""
        size = int(np.prod(shape))
        auto = _is_auto(self.nodes)
        if X.shape[1] != len(shape):
            # latent lattice parameters: only the row order says where a row belongs
            if X.shape[0] != size:
                raise ShapeError(f"grid_shape {shape} over latent parameters ({X.shape[1]} "
                                 f"features for {len(shape)} lattice axes) needs {size} rows "
                                 f"(one per node, in C order of the grid), got {X.shape[0]}")
            return PSOM(data.reshape(shape + (data.shape[1],)), None if auto else self.nodes,
                        names=names)
        values, index = _lattice_of(X, shape)
        flat = np.ravel_multi_index(tuple(index.T), [v.size for v in values])
        if X.shape[0] == size and np.unique(flat).size == size:
            W = data[np.argsort(flat)].reshape(shape + (data.shape[1],))
            return PSOM(W, values if auto else self.nodes, names=names)
        nodes = ([v if v.size == n else equidistant(n, v[0], v[-1])
                  for v, n in zip(values, shape)] if auto else self.nodes)
        return fit(X, data, shape, nodes, smoothing=self.smoothing, names=names)

    def partial_fit(self, X: ArrayLike, y: ArrayLike) -> PSOMRegressor:
        """On-line adaptation (Eq. 4.14) to a batch of examples, applied in order.

        On the first call, the lattice (``grid_shape``, default ``n_nodes`` per feature)
        is laid over the bounding box of this batch's X with zero outputs, and the
        outputs are learned from there; with ``layout="self-organize"`` (parameter
        locations unknown) the first batch is self-organized instead, as in
        [`fit`][psom.sklearn.PSOMRegressor.fit].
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
            self._extrapolation_policy()
            self.model_ = self._blank_lattice(X, Y.shape[1])
            self.layout_ = "online"
        k = X.shape[1]
        P = np.zeros(self.model_.d)
        P[:k] = self.model_.metric_weights[:k]
        self.model_.adapt(np.concatenate([X, Y], axis=1), P, rate=self.learning_rate,
                          **self._options())
        return self

    def _blank_lattice(self, X: np.ndarray, n_outputs: int) -> PSOM:
        shape = self._shape(X)
        if X.shape[1] != len(shape):
            raise ShapeError(f"partial_fit lays the lattice over X, so it needs one axis per "
                             f"feature: grid_shape {shape} for {X.shape[1]} features")
        lo, hi = X.min(axis=0), X.max(axis=0)
        pad = np.where(hi > lo, 0.0, 0.5)  # a constant feature still needs an interval
        spacing = self.nodes if self.nodes in ("equidistant", "chebyshev") else "equidistant"
        return PSOM.from_function(lambda s: np.zeros((len(s), n_outputs)),
                                  np.stack([lo - pad, hi + pad], axis=1), shape,
                                  spacing=spacing, names=self._component_names())

    def _layout(self) -> str:
        if self.layout not in _LAYOUTS:
            raise ValueError(f"layout must be one of {_LAYOUTS}, got {self.layout!r}")
        if self.layout == "auto":
            return "grid" if self.grid_shape is not None else "scattered"
        return self.layout

    def _shape(self, X: np.ndarray) -> tuple[int, ...]:
        n_samples, n_features = X.shape
        if self.grid_shape is not None:
            shape = tuple(int(n) for n in np.atleast_1d(self.grid_shape))
        elif _is_auto(self.n_nodes) and self.layout == "grid":
            # the rows' own lattice: as many nodes per axis as the feature takes values
            shape = tuple(_distinct_values(X[:, v])[0].size for v in range(n_features))
        elif _is_auto(self.n_nodes):
            _check_enough_rows(n_samples, n_features, "n_nodes='auto'")
            shape = (_default_node_count(n_samples, n_features),) * n_features
        elif isinstance(self.n_nodes, (int, np.integer)):
            shape = (int(self.n_nodes),) * n_features
        else:
            raise PSOMError(f"n_nodes must be 'auto' or an int >= 2, got {self.n_nodes!r}")
        if any(n < 2 for n in shape) or not shape:
            raise ShapeError(f"every lattice axis needs >= 2 nodes, got {shape}")
        if np.prod(shape, dtype=float) > MAX_NODES:
            raise ShapeError(f"lattice {shape} has {int(np.prod(shape, dtype=float))} nodes, "
                             f"more than {MAX_NODES}; a PSOM models a low-dimensional manifold: "
                             "pass a smaller grid_shape (or reduce the number of features)")
        return shape


class PSOMRegressorCV(_PSOMEstimator):
    """PSOM regression on scattered samples, nodes and smoothing chosen by cross-validation.

    Like `sklearn.linear_model.RidgeCV`: every pair of ``n_nodes`` (nodes per input
    feature) and ``smoothing`` is scored by cross-validation of the "scattered"
    layout of [`PSOMRegressor`][psom.sklearn.PSOMRegressor], and the best pair is refitted on all
    rows.

    Parameters
    ----------
    n_nodes : sequence of int
        Candidate node counts per feature; counts whose lattice would exceed
        ``MAX_NODES`` nodes are left out.
    smoothing : sequence of float
        Candidate second-difference penalties (>= 0).
    cv : None, int, cross-validation generator or iterable
        As in `sklearn.model_selection.GridSearchCV`. None: 5-fold `KFold` with
        shuffling, seeded by ``random_state`` (unshuffled folds of sorted data would
        test extrapolation only).
    scoring : None, str or callable
        As in `GridSearchCV`; None scores by R^2.
    nodes, max_search_iter, margin, extrapolation
        As in [`PSOMRegressor`][psom.sklearn.PSOMRegressor]; the folds are scored without
        extrapolation warnings.
    n_jobs : int, optional
        Parallel fits of the search.
    random_state : None or int
        Seed of the default folds.

    Attributes
    ----------
    n_nodes_ : int
        The chosen nodes per feature.
    smoothing_ : float
        The chosen penalty.
    best_score_ : float
        Its mean cross-validated score.
    cv_results_ : dict
        The search's table, as `GridSearchCV.cv_results_`.
    model_ : PSOM
        Refitted on all rows over the components [X columns, y columns], named as in
        [`PSOMRegressor`][psom.sklearn.PSOMRegressor].
    n_features_in_, feature_names_in_, n_outputs_, layout_
        As in [`PSOMRegressor`][psom.sklearn.PSOMRegressor].

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1.0, 1.0, (120, 2))
    >>> y = np.sin(2.0 * X[:, 0]) * np.cos(X[:, 1])
    >>> reg = PSOMRegressorCV(n_nodes=(3, 5, 7), random_state=0).fit(X, y)
    >>> reg.n_nodes_, bool(reg.best_score_ > 0.999)
    (7, True)
    """

    def __init__(self, n_nodes: Sequence[int] = (2, 3, 4, 5, 6, 7),
                 smoothing: Sequence[float] = (1e-8, 1e-6, 1e-4, 1e-2, 1.0), *, cv: Any = None,
                 scoring: Any = None, nodes: NodesLike = "auto", max_search_iter: int = 50,
                 margin: float | None = 0.5, extrapolation: str = "warn",
                 n_jobs: int | None = None, random_state: int | None = None) -> None:
        self.n_nodes = n_nodes
        self.smoothing = smoothing
        self.cv = cv
        self.scoring = scoring
        self.nodes = nodes
        self.max_search_iter = max_search_iter
        self.margin = margin
        self.extrapolation = extrapolation
        self.n_jobs = n_jobs
        self.random_state = random_state

    def fit(self, X: ArrayLike, y: ArrayLike) -> PSOMRegressorCV:
        """Cross-validate every candidate, then refit the best on all rows.

        Parameters
        ----------
        X : array_like, shape (N, n_features)
        y : array_like, shape (N,) or (N, n_outputs)

        Returns
        -------
        self
        """
        X, Y = self._validate(X, y, reset=True)
        self._extrapolation_policy()
        m = X.shape[1]
        given = [int(n) for n in np.atleast_1d(self.n_nodes)]
        counts = sorted({n for n in given if n >= 2 and float(n) ** m <= MAX_NODES})
        if not counts:
            raise ShapeError(f"n_nodes {given}: no candidate of >= 2 nodes per feature keeps "
                             f"{m} features within {MAX_NODES} nodes")
        _check_enough_rows(X.shape[0], m, "PSOMRegressorCV")
        penalties = np.atleast_1d(np.asarray(self.smoothing, dtype=float))
        if penalties.size == 0 or not np.all(np.isfinite(penalties) & (penalties >= 0)):
            raise PSOMError(f"smoothing must be a non-empty sequence of finite numbers >= 0, got "
                            f"{self.smoothing!r}")
        folds = (KFold(5, shuffle=True, random_state=self.random_state) if self.cv is None
                 else self.cv)
        candidate = PSOMRegressor(layout="scattered", nodes=self.nodes,
                                  max_search_iter=self.max_search_iter, margin=self.margin,
                                  extrapolation="ignore")
        search = GridSearchCV(candidate, {"n_nodes": counts, "smoothing": list(penalties)},
                              scoring=self.scoring, cv=folds, n_jobs=self.n_jobs, refit=False,
                              error_score=np.nan)
        search.fit(X, Y[:, 0] if self._y_1d else Y)
        # GridSearchCV itself raises when every fit failed, so some score is finite
        scores = search.cv_results_["mean_test_score"]
        best = search.cv_results_["params"][int(np.nanargmax(scores))]
        self.n_nodes_ = int(best["n_nodes"])
        self.smoothing_ = float(best["smoothing"])
        self.best_score_ = float(np.nanmax(scores))
        self.cv_results_ = search.cv_results_
        self.model_ = _scattered_model(X, np.concatenate([X, Y], axis=1), (self.n_nodes_,) * m,
                                       self.nodes, self.smoothing_, self._component_names())
        self.layout_ = "scattered"
        return self


def _numeric_values(value: ArrayLike, name: str) -> np.ndarray:
    """``value`` as float64, refusing what a float conversion would silently reinterpret:
    complex (its imaginary part dropped), strings ("3" read as 3) and booleans."""
    values = check.real_array(value, name)
    if np.asarray(value).dtype.kind == "b":
        raise DTypeError(f"{name} must hold real numbers, got booleans (dtype bool)")
    return values
