"""Cost-function modulation (Sect. 6.2, 8.4): auxiliary goals that fade out during the search.

The embedding space can be augmented with auxiliary components, functions of the
training vectors such as the joint "discomfort" c_j(theta_j) of Fig. 8.9. While
their metric weight is 0 they change nothing and cost nothing (only components of
positive weight are evaluated during a search). Given a positive weight and a
target value they pull the best match towards a secondary goal; to satisfy the
primary goal without compromise their weights follow a schedule that decays to
exactly 0, so the last search stage uses the primary weights alone (the two
rules of Sect. 8.4).

The schedule runs as warm-started search stages: stage t minimises E with the
weights p + f_t q (p primary, q auxiliary) from the s* of stage t - 1.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import MetricError, NameMismatchError, PSOMError, ShapeError
from ._search import SearchOptions, renamed_metric

if TYPE_CHECKING:
    from ._manifold import PSOM

__all__ = ["discomfort", "augment", "WeightSchedule", "complete_modulated"]


def discomfort(theta: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """The discomfort c(theta) = (2 (theta - theta_mid) / (theta_max - theta_min))^2 of Fig. 8.9.

    0 at the middle of the range [lo, hi], 1 at its limits.

    Examples
    --------
    >>> discomfort(np.array([0.0, 0.5, 1.0]), 0.0, 1.0)
    array([1., 0., 1.])
    """
    theta = np.asarray(theta, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if np.any(hi <= lo):
        raise PSOMError(f"discomfort needs lo < hi, got lo={lo}, hi={hi}")
    return (2.0 * (theta - 0.5 * (lo + hi)) / (hi - lo)) ** 2


def augment(model: PSOM, functions: Mapping[str, Callable[[np.ndarray], np.ndarray]]) -> PSOM:
    """A copy of ``model`` whose embedding space holds extra components.

    Parameters
    ----------
    model : PSOM or LocalPSOM
        A model with component names.
    functions : mapping {name: f}
        Each f maps the (N, d) training vectors to the (N,) values of the new
        component; the components are appended in the mapping's order.

    Returns
    -------
    Same type as ``model``, with d + len(functions) components, the same nodes
    and (for a Local-PSOM) the same sub-grid settings.

    Examples
    --------
    >>> from psom import PSOM
    >>> model = PSOM.from_function(lambda q: q ** 2, [(0.0, 2.0)], [3], names=["q", "y"])
    >>> aug = augment(model, {"c": lambda w: discomfort(w[:, 0], 0.0, 2.0)})
    >>> aug.names, aug.weights[:, 2]
    (('q', 'y', 'c'), array([1., 0., 1.]))
    """
    if model.names is None:
        raise NameMismatchError("augment needs a model with component names (give names=...)")
    if not functions:
        raise PSOMError("augment needs at least one auxiliary component")
    new = [str(k) for k in functions]
    clash = sorted(set(new) & set(model.names))
    if clash:
        raise NameMismatchError(f"auxiliary component names {clash} clash with the model's "
                                f"components {list(model.names)}")
    flat = np.array(model.flat_weights)
    extra = []
    for name, f in functions.items():
        values = np.asarray(f(flat), dtype=float)
        if values.shape not in ((flat.shape[0],), (flat.shape[0], 1)):
            raise ShapeError(f"auxiliary component {name!r}: f must return {flat.shape[0]} "
                             f"values, one per training vector, got shape {values.shape}")
        extra.append(values.reshape(-1))
    W = np.concatenate([flat, np.stack(extra, axis=1)], axis=1).reshape(model.shape + (-1,))
    return type(model)(W, model.nodes, names=model.names + tuple(new), **model.config)


class WeightSchedule:
    """Factors f_1, ..., f_T multiplying the auxiliary weights in successive search stages.

    Parameters
    ----------
    factors : sequence of float
        Finite, >= 0, at least two, the last exactly 0 (the final stage serves the
        primary goal alone).

    Examples
    --------
    >>> WeightSchedule.geometric(4).factors
    (1.0, 0.5, 0.25, 0.0)
    """

    def __init__(self, factors: Sequence[float]) -> None:
        f = np.asarray(factors, dtype=float)
        if f.ndim != 1 or f.size < 2:
            raise PSOMError(f"a schedule needs at least two stage factors, got {factors!r}")
        if not np.all(np.isfinite(f)) or np.any(f < 0):
            raise PSOMError(f"schedule factors must be finite and >= 0, got {factors!r}")
        if f[-1] != 0.0:
            raise PSOMError(f"a schedule must end at exactly 0 so the last stage ignores the "
                            f"auxiliary goals, got last factor {f[-1]!r}")
        self.factors = tuple(float(v) for v in f)

    @classmethod
    def geometric(cls, stages: int = 8, ratio: float = 0.5) -> WeightSchedule:
        """1, ratio, ratio^2, ... for ``stages - 1`` stages, then 0."""
        if int(stages) != stages or stages < 2:
            raise PSOMError(f"stages must be an integer >= 2, got {stages!r}")
        if not 0 < ratio <= 1:
            raise PSOMError(f"ratio must lie in (0, 1], got {ratio!r}")
        return cls([ratio ** t for t in range(int(stages) - 1)] + [0.0])

    def __len__(self) -> int:
        return len(self.factors)

    def __repr__(self) -> str:
        return f"WeightSchedule({list(self.factors)})"


def _auxiliary_weights(model: PSOM, aux: ArrayLike | Mapping[str, float],
                       X: np.ndarray) -> np.ndarray:
    if isinstance(aux, Mapping):
        q = np.zeros(model.d)
        for name, value in aux.items():
            q[model.component_index(name)] = float(value)
    else:
        q = np.asarray(aux, dtype=float)
    if q.ndim not in (1, 2) or q.shape[-1] != model.d or (q.ndim == 2 and q.shape[0] != X.shape[0]):
        raise ShapeError(f"auxiliary weights must have shape ({model.d},) or ({X.shape[0]}, "
                         f"{model.d}), got {q.shape}")
    if not np.all(np.isfinite(q)) or np.any(q < 0):
        raise MetricError("auxiliary weights must be finite and >= 0")
    q = np.broadcast_to(q, X.shape)
    if np.any((q > 0) & np.isnan(X)):
        b, k = np.argwhere((q > 0) & np.isnan(X))[0]
        raise MetricError(f"query {b}: auxiliary component {k} has weight {q[b, k]} but no "
                          "target value (NaN); give the value it should attain")
    return q


def complete_modulated(model: PSOM, x: ArrayLike | Mapping[str, ArrayLike],
                       metric: ArrayLike | None = None, *,
                       auxiliary: ArrayLike | Mapping[str, float],
                       schedule: WeightSchedule | None = None, s0: ArrayLike | None = None,
                       stage_iter: int = 3, return_path: bool = False,
                       weights: ArrayLike | None = None,
                       **options: Any) -> Any:
    """Completion with auxiliary goals whose weights decay to 0 (Sect. 6.2, 8.4).

    Parameters
    ----------
    model : PSOM or LocalPSOM
    x : array_like, shape (d,) or (B, d), or mapping
        Queries: the primary inputs and the target values of the auxiliary
        components (e.g. 0 for discomfort); NaN elsewhere.
    metric : array_like, shape (d,) or (B, d), optional
        Primary metric weights. None: Eq. 8.3 on the known components that are not
        auxiliary. (``weights=`` is its deprecated name.)
    auxiliary : mapping {name or index: weight} or array_like, shape (d,) or (B, d)
        Auxiliary weights q at schedule factor 1; they must be 0 on primary components.
    schedule : WeightSchedule, optional
        Stage factors; default ``WeightSchedule.geometric(8)``.
    s0 : array_like, shape (m,) or (B, m), optional
        Start of the first stage (e.g. the current configuration).
    stage_iter : int
        LM trial steps per stage before the last one (which runs to convergence).
    return_path : bool
        Also return s after each stage.
    **options
        Fields of [`psom.SearchOptions`][].

    Returns
    -------
    Completion
        The last stage (primary weights only); ``iterations`` counts all stages.
    path : ndarray, shape (len(schedule) + 1, B, m) or (len(schedule) + 1, m)
        With ``return_path``: the start point, then s* after each stage.

    Examples
    --------
    A redundant 2-parameter plane with one input: the auxiliary component pulls
    the free parameter to 0.5 while the input stays exactly met.

    >>> from psom import PSOM
    >>> f = lambda q: (q[:, 0] + q[:, 1])[:, None]
    >>> model = PSOM.from_function(f, [(0.0, 1.0), (0.0, 1.0)], [3, 3], names=["a", "b", "y"])
    >>> model = augment(model, {"c": lambda w: (w[:, 1] - 0.5) ** 2})
    >>> r = complete_modulated(model, {"y": 1.2, "c": 0.0}, auxiliary={"c": 0.1},
    ...                        s0=[0.2, 1.0])
    >>> round(float(r.x[2]), 6), round(float(r.x[1]), 1)
    (1.2, 0.5)
    """
    schedule = WeightSchedule.geometric(8) if schedule is None else schedule
    if not isinstance(schedule, WeightSchedule):
        schedule = WeightSchedule(schedule)
    if int(stage_iter) != stage_iter or stage_iter < 1:
        raise PSOMError(f"stage_iter must be an integer >= 1, got {stage_iter!r}")
    metric = renamed_metric(metric, weights)
    SearchOptions.check_keywords(options, complete_modulated)
    model = model.snapshot()  # every stage on the same weights
    X, P, single = model.query_arrays(x, metric)
    q = _auxiliary_weights(model, auxiliary, X)
    if metric is None:
        P = np.where(q > 0, 0.0, P)
    elif np.any((P > 0) & (q > 0)):
        k = int(np.argwhere((P > 0) & (q > 0))[0, 1])
        raise MetricError(f"component {k} has both a primary and an auxiliary weight; an "
                          "auxiliary goal must not be a primary input")
    if not np.any(P > 0, axis=1).all():
        raise MetricError("every query needs a primary input component besides the auxiliary ones")
    if s0 is None:
        opts = SearchOptions(**options).validate()
        s = model.ranked_starts(X, P + schedule.factors[0] * q, 0, opts)
    else:
        s = model.check_starts(s0, X.shape[0])
    steps = [s]
    its = np.zeros(X.shape[0], dtype=np.intp)
    for t, factor in enumerate(schedule.factors):
        last = t == len(schedule) - 1
        stage_opts = dict(options) if last else {**options, "max_iter": int(stage_iter)}
        result = model.complete(X, P + factor * q, s0=steps[-1], **stage_opts)
        its += result.iterations
        steps.append(result.s)
    final = dataclasses.replace(result, iterations=its)
    path = np.stack(steps)
    if single:
        final, path = final.single(), path[:, 0]
    return (final, path) if return_path else final
