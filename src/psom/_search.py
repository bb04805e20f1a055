"""Best-match search: Levenberg-Marquardt minimisation of Eq. 4.10, its options and rules.

E(s) = 1/2 sum_k p_k (x_k - w_k(s))^2 is minimised for each query with its own metric p,
damping lambda and convergence state (Eq. 4.13: lambda starts at 1e-2, is divided by 10
after a successful step and multiplied by 10 after a failed one). The search itself runs
in psom's C++ core (`psom._compiled`, ``cpp/include/psom/completion.hpp``), the one
implementation of every rule; this module holds its options (`SearchOptions`), the start
points, the status rule (`assess`) and the batch helpers. (The NumPy search that the
parity tests compare the core with lives in the test suite, tests/reference_engine.py.)
"""

from __future__ import annotations

import inspect
import os
import warnings
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from . import _compiled
from . import _validation as check
from ._completion import Completion, SearchResult, Status
from ._options import check_keywords, renamed_metric
from .errors import ModelTypeError, OptionError
from ._evaluation import ManifoldEvaluator
from ._rules import (DOMAIN_TOLERANCE, EXACT_START, border_shifts, distance_scale, metric_scale,
                    residuals)

__all__ = ["Completion", "SearchOptions", "SearchResult", "Status", "assess", "border_shifts",
           "compiled_engine", "levenberg_marquardt", "pinned_at_bounds",
           "ranked_nodes", "ranked_start_table", "renamed_metric", "searched_components",
           "split_batch", "start_points", "worker_count"]


#: The values the deprecated ``engine`` option took (each warns and is ignored; others are
#: refused, as before).
ENGINES = ("auto", "numpy", "compiled")

#: Largest ``max_iter``: far beyond any search's need, and a count the C++ search's
#: int64 loop holds (2 ** 64 would overflow there).
MAX_ITERATIONS = 10 ** 9


@dataclass
class SearchOptions:
    """Options of the best-match search (all have defaults that suit the book's tasks).

    Attributes
    ----------
    max_iter : int
        Largest number of LM trial steps per query.
    xtol : float
        Convergence when an accepted step moves every axis by less than
        ``xtol`` times that axis' node span.
    ftol : float
        Convergence when an accepted step lowers the cost by less than ``ftol`` times it.
    lambda0 : float
        Initial Levenberg-Marquardt damping (Eq. 4.13: divided by 10 after a step that
        lowers the cost, multiplied by 10 after one that does not). The damping term is
        lambda times the diagonal of the Hessian (Marquardt's scaling) rather than the
        book's lambda times the identity, so that the search does not depend on the units
        of the parameter axes.
    hessian : {"gauss-newton", "full"}
        Gauss-Newton approximation J^T P J, or the full Hessian of Eq. 4.28.
    margin : float or None
        s may leave the domain (``PSOM.domain``, the sampled ranges) by this fraction of each
        axis' span (None: unbounded). Beyond the sampled ranges a polynomial manifold can
        fold back and match a target with a wrong branch, so the box is kept tight.
    bounds : ndarray, shape (m, 2), or None
        Hard limits of the search per parameter axis (e.g. joint limits), intersected with
        the margin box; ``complete(..., bounds=...)`` also takes ``{name: (lo, hi)}`` naming
        parameter components (``PSOM.parameter_components``).
    residual_tol : float
        A stopped search whose residual sqrt(E(s*) / sum_k p_k span_k^2) exceeds this is
        ``Status.NEAREST``, not a match. The residual is a fraction of the components'
        spans (with the default metric of Eq. 8.3 the RMS relative mismatch over sqrt(2)).
        The default is set by measurement on Table 8.2 (3^6 Puma PSOMs, 1000 in-range
        poses, 9 of 15 components given): in-range residuals reach 0.012 (bounded
        nodes; 0.0117 Chebyshev), the same targets with positions moved 3x out of reach
        stay above 0.030 (l_z = 200 mm; 0.087 at l_z = 0); 0.02 lies between
        (``psom reproduce table-8.2`` prints both).
    border_shift : bool
        Shift a start node lying on the lattice border inward (Eq. 5.2).
    chunk_size : int
        Size of the working set: queries stream through this many slots (keeps the
        per-iteration arrays in cache).
    workers : int
        Threads that share a batch of at least ``2 * chunk_size`` queries; -1 (the
        default): one per CPU core this process may use. Pass 1 where the caller
        parallelises itself (one completion per process or thread, Dask). The C++ core
        searches each query on its own with the GIL released, so a query's answer is the
        same bits in any batch and with any ``workers`` on one machine.
    engine : None
        Deprecated and ignored: every search runs in psom's C++ core (`psom._compiled`,
        built when the package is installed). Passing any value warns with a
        `DeprecationWarning`; a value other than "auto", "numpy" or "compiled" is still
        refused with `psom.errors.OptionError`.
    retries : int
        A query of `psom.PSOM.complete` that ends ``NEAREST`` is searched again from the
        next ``retries`` start points of its restart sequence (the next nodes in distance
        rank, Sect. 6.1; only those queries, each until one start matches), and the
        lowest-cost search is kept: ``NEAREST`` then means "no match from
        ``Completion.starts`` start points", at most ``1 + retries``. 0 reports the search
        from the nearest node alone. Prepared mappings (`psom.PSOM.mapping`) do not retry.
    """

    max_iter: int = 50
    xtol: float = 1e-4
    ftol: float = 1e-10
    lambda0: float = 1e-2
    hessian: str = "gauss-newton"
    margin: float | None = 0.1
    bounds: np.ndarray | None = None
    residual_tol: float = 0.02
    border_shift: bool = True
    chunk_size: int = 1024
    workers: int = -1
    engine: str | None = None
    retries: int = 3

    @classmethod
    def check_keywords(cls, options: dict[str, Any],
                       caller: Callable[..., Any] | None = None) -> None:
        """Refuse keywords of ``caller``'s ``**options`` that name no field: a
        `psom.errors.OptionError` naming the closest valid option (a field or a parameter
        of ``caller``)."""
        check_keywords(options, _OPTION_NAMES, caller)

    @classmethod
    def from_keywords(cls, options: dict[str, Any],
                      caller: Callable[..., Any] | None = None) -> SearchOptions:
        """Validated options from the ``**options`` of ``caller`` (unknown names refused as
        by `check_keywords`)."""
        check_keywords(options, _OPTION_NAMES, caller)
        if "engine" in options:  # given: one of the old choices (None is the unset default)
            check.choice(options["engine"], "engine", ENGINES)
        return cls(**options).validate()

    def validate(self) -> SearchOptions:
        """Check every field (raising `psom.errors.OptionError`) and return self, normalised."""
        self.hessian = check.choice(self.hessian, "hessian", ("gauss-newton", "full"))
        if self.engine is not None:
            check.choice(self.engine, "engine", ENGINES)
            warnings.warn("the engine option is deprecated and ignored: every search runs in "
                          "psom's C++ core", DeprecationWarning, stacklevel=_caller_level())
            self.engine = None  # warned once: a copy of these options does not warn again
        self.max_iter = check.integer(self.max_iter, "max_iter", minimum=1,
                                      maximum=MAX_ITERATIONS)
        for name in ("xtol", "ftol", "lambda0", "residual_tol"):
            setattr(self, name, check.real_number(getattr(self, name), name, positive=True))
        if self.margin is not None:
            self.margin = check.real_number(self.margin, "margin", minimum=0)
        if self.bounds is not None:
            if isinstance(self.bounds, Mapping):
                raise OptionError("SearchOptions(bounds=...) takes an (m, 2) array; a mapping "
                                  "{name: (lo, hi)} needs the model's names: pass it to "
                                  "complete, solutions, adapt or model.search_options")
            b = check.real_array(self.bounds, "bounds")
            if b.ndim != 2 or b.shape[1] != 2 or np.any(np.isnan(b)) or np.any(b[:, 0] > b[:, 1]):
                raise OptionError("bounds must be an (m, 2) array of (lo, hi) with lo <= hi, no "
                                  f"NaN (use -inf / inf for no limit), got {self.bounds!r}")
            self.bounds = np.array(b)  # one parsed array, as the core reads it
        self.border_shift = check.boolean(self.border_shift, "border_shift")
        self.chunk_size = check.integer(self.chunk_size, "chunk_size", minimum=1)
        self.workers = check.integer(self.workers, "workers", minimum=1, allowed=(-1,))
        self.retries = check.integer(self.retries, "retries", minimum=0)
        return self


# the fields of SearchOptions: the names **options accepts
_OPTION_NAMES = frozenset(f.name for f in fields(SearchOptions))

#: psom's own source directory: frames there are not the caller a warning points at
_PACKAGE = str(Path(__file__).resolve().parent) + os.sep


def _caller_level() -> int:
    """The ``stacklevel`` of the first frame outside psom, for a warning raised in the
    caller of this function: options reach `SearchOptions.validate` through any number of
    psom's own frames (complete, mapping, dask, the estimators), and the warning must name
    the user's line, not psom's."""
    frame = inspect.currentframe()
    frame = frame.f_back if frame is not None else None  # the function that warns: level 1
    level = 1
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    return level

def searched_components(P: np.ndarray) -> np.ndarray:
    """Indices of the components that some query gives with positive weight: the columns
    the search reads (the others have weight 0 in every query)."""
    return (P > 0).any(axis=0).nonzero()[0]


def pinned_at_bounds(s: np.ndarray, J: np.ndarray, r: np.ndarray, p: np.ndarray,
                     lower: np.ndarray, upper: np.ndarray, xtol: float) -> np.ndarray:
    """Which searches a face of the search box stopped: the cost still falls beyond it.

    A query is pinned where s* lies on a face and the Gauss-Newton step along that axis
    alone, -g_v / A_vv with g = -J^T P r and A = J^T P J, points out of the box by more
    than the step tolerance: without the face the search would have gone on.

    Parameters
    ----------
    s : ndarray, shape (B, m)
    J : ndarray, shape (B, k, m)
        Jacobian of the searched components at s.
    r, p : ndarray, shape (B, k)
        Residual x - w(s) and metric weights of the searched components.
    lower, upper : ndarray, shape (m,)
        The search box.
    xtol : float
        Step tolerance as a fraction of the box span (the search's own stopping rule).
    """
    Jp = J * p[:, :, None]
    descent = np.einsum("bkm,bk->bm", Jp, r)  # -dE/ds
    curvature = np.einsum("bkm,bkm->bm", Jp, J)
    with np.errstate(divide="ignore", invalid="ignore"):
        step = descent / curvature
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    reach = xtol * span
    at_lower = (s <= lower) & (step < -reach)
    at_upper = (s >= upper) & (step > reach)
    return np.any(at_lower | at_upper, axis=1)


def assess(s: np.ndarray, cost: np.ndarray, converged: np.ndarray, p: np.ndarray,
           reference: np.ndarray, domain: np.ndarray, residual_tol: float,
           pinned: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The residual, status and extrapolation flag of finished searches (one rule for all).

    Parameters
    ----------
    s : ndarray, shape (B, m)
        Best-match parameters.
    cost : ndarray, shape (B,)
        E(s*).
    converged : ndarray of bool, shape (B,)
        Whether a stopping rule fired.
    p : ndarray, shape (B, d)
        Metric weights (0 for the components not given).
    reference : ndarray, shape (d,)
        The model's default metric (span^-2 per component, Eq. 8.3): the residual is
        measured in fractions of the component spans ([`psom._rules.residuals`][]).
    domain : ndarray, shape (m, 2)
        The model's working range.
    residual_tol : float
    pinned : ndarray of bool, shape (B,), optional
        Searches stopped by a face of the search box (`pinned_at_bounds`): their
        answer is the nearest point inside the box, not a match.

    Returns
    -------
    residual : (B,), status : (B,) int8 of `Status`, extrapolated : (B,) bool
    """
    residual = residuals(cost, p, reference)
    tol = DOMAIN_TOLERANCE * (domain[:, 1] - domain[:, 0])
    extrapolated = np.any((s < domain[:, 0] - tol) | (s > domain[:, 1] + tol), axis=1)
    status = np.where(extrapolated, Status.EXTRAPOLATED, Status.MATCHED).astype(np.int8)
    status[~(residual <= residual_tol)] = Status.NEAREST
    if pinned is not None:
        status[pinned] = Status.NEAREST
    status[~converged | ~np.isfinite(cost) | ~np.all(np.isfinite(s), axis=1)] = \
        Status.NOT_CONVERGED
    return residual, status, extrapolated


def start_points(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                 axes: tuple[np.ndarray, ...] | list[np.ndarray], *,
                 border_shift: bool = True, rank: int = 0) -> np.ndarray:
    """Start locations: the node nearest in the weighted metric (Eq. 4.7), shifted inward.

    Parameters
    ----------
    node_weights : ndarray, shape (N, k)
        Reference vectors restricted to the searched components, lattice in C order.
    x, p : ndarray, shape (B, k)
        Query values and metric weights of those components (NaN-free).
    axes : sequence of m node arrays
    border_shift : bool
        Apply Eq. 5.2: a start node on the lattice border moves inward by
        `border_shifts`. A query that matches its start node exactly is not shifted.
    rank : int
        0 for the nearest node, 1 for the second nearest, and so on (multi-start).

    Returns
    -------
    ndarray, shape (B, m)
    """
    index, dist = ranked_nodes(node_weights, x, p, rank + 1)
    return _shifted_starts(index[:, rank], dist[:, rank], x, p, axes, border_shift)


def ranked_start_table(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                       axes: tuple[np.ndarray, ...] | list[np.ndarray], ranks: int, *,
                       border_shift: bool = True) -> np.ndarray:
    """`start_points` of ranks 0 to ``ranks`` - 1 at once, shape (B, ranks, m): one node
    ranking instead of one per rank (the long restart sequences of `psom.multistart`)."""
    index, dist = ranked_nodes(node_weights, x, p, ranks)
    return np.stack([_shifted_starts(index[:, r], dist[:, r], x, p, axes, border_shift)
                     for r in range(ranks)], axis=1)


def _shifted_starts(best: np.ndarray, dist: np.ndarray, x: np.ndarray, p: np.ndarray,
                    axes: tuple[np.ndarray, ...] | list[np.ndarray],
                    border_shift: bool) -> np.ndarray:
    """The parameter points of the nodes ``best`` (B,), shifted inward by Eq. 5.2 unless
    their weighted squared distance ``dist`` says they match their query exactly."""
    # A query that matches a node exactly starts there: shifting it would only cost iterations.
    f = distance_scale(x, p)[:, None]
    exact = dist[:, None] / f / f <= EXACT_START * np.sum(p / f / f * x * x, axis=1,
                                                          keepdims=True)
    exact = exact[:, 0]
    shape = tuple(a.size for a in axes)
    lattice_index = np.unravel_index(best, shape)
    s0 = np.stack([a[i] for a, i in zip(axes, lattice_index)], axis=1)
    if border_shift:
        for v, (a, i) in enumerate(zip(axes, lattice_index)):
            low, high = border_shifts(a)
            s0[(i == 0) & ~exact, v] += low
            s0[(i == a.size - 1) & ~exact, v] -= high
    return s0


def ranked_nodes(node_weights: np.ndarray, x: np.ndarray, p: np.ndarray,
                 count: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``count`` nodes nearest to each query in the weighted metric (Eq. 4.7).

    The core's ranking (psom::nearest_nodes, the one the compiled completion starts
    from): distances summed directly (no |x|^2 - 2 x.w + |w|^2 cancellation), of equally
    distant nodes the lower index first. A target whose squared distances would overflow
    is ranked in the metric p / f^2 ([`psom._rules.distance_scale`][]; f = 1 for every
    ordinary query), its distances reported in the metric p.

    Parameters
    ----------
    node_weights : ndarray, shape (N, k)
    x, p : ndarray, shape (B, k)
    count : int

    Returns
    -------
    index : ndarray of int, shape (B, count)
        Node indices, nearest first.
    dist : ndarray, shape (B, count)
        Their weighted squared distances.
    """
    N = node_weights.shape[0]
    if not 1 <= count <= N:
        raise ValueError(f"count must be between 1 and the number of nodes {N}, got {count}")
    f = distance_scale(x, p)[:, None]
    index, dist = _compiled.ranked_nodes(node_weights, x, p / f / f, count)
    with np.errstate(over="ignore"):
        return index, dist * f * f


def levenberg_marquardt(evaluator: ManifoldEvaluator, x: np.ndarray, p: np.ndarray,
                        s0: np.ndarray, spans: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray, options: SearchOptions,
                        output: ManifoldEvaluator | None = None,
                        reference: np.ndarray | None = None) -> SearchResult:
    """Minimise E(s) for a batch of queries from given start points, in the C++ core.

    Each query is searched on its own (`psom._compiled.levenberg_marquardt`, Gauss-Newton
    or the full Hessian as ``options.hessian`` says), so its answer does not depend on the
    batch around it.

    Parameters
    ----------
    evaluator : ManifoldEvaluator
        Evaluates the k searched components: a lattice manifold's evaluator, whose tables
        the core reads. Any other evaluator raises `psom.errors.ModelTypeError` (a model
        with its own manifold searches it itself, overriding `psom.PSOM.search`, as
        `psom.LocalPSOM` and `psom.KernelPSOM` do).
    x, p : ndarray, shape (B, k)
        Targets and metric weights of the searched components.
    s0 : ndarray, shape (B, m)
        Start points.
    spans, lower, upper : ndarray, shape (m,)
        Node span per axis (for the step tolerance) and the box s is kept in.
    output : ManifoldEvaluator, optional
        Components to evaluate at s* once the search ends (they must include the
        searched ones).
    reference : ndarray, shape (k,), optional
        The model's default metric of the searched components: each query's metric is
        divided by the power of two [`psom._rules.metric_scale`][] before the search (so
        that no decision depends on the metric's scale) and the cost multiplied back.
        Default: the largest weight of each query.

    Returns
    -------
    SearchResult
        s (B, m), cost (B,), iterations (B,) int, converged (B,) bool, and w
        (B, len(output.columns)) w(s*) in the output components (None without
        ``output``). A query whose cost is not finite at its start stops there, not
        converged.
    """
    compiled = compiled_engine(evaluator, options)
    if compiled is None:
        raise ModelTypeError(
            f"the search runs on a lattice manifold's evaluator (ManifoldEvaluator), got "
            f"{type(evaluator).__name__}: a model with its own evaluation overrides "
            "PSOM.search (as LocalPSOM and KernelPSOM do)")
    scale = metric_scale(p, np.ones(p.shape[1]) if reference is None else reference)
    p = p / scale[:, None]
    result = compiled.levenberg_marquardt(evaluator, x, p, s0, spans, lower, upper, options,
                                          output)
    return result._replace(cost=result.cost * scale)


def split_batch(B: int, workers: int, part: Callable[[int, int], None]) -> None:
    """Call ``part(lo, hi)`` on ``workers`` contiguous slices of range(B), each in its own
    thread (for work that releases the GIL, as the compiled loops do), or once on all of
    it for a batch of fewer than two queries per worker."""
    if workers <= 1 or B < 2 * workers:
        part(0, B)
        return
    bounds = np.linspace(0, B, workers + 1).astype(int)
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(lambda i: part(int(bounds[i]), int(bounds[i + 1])), range(workers)))


def worker_count(workers: int, batch: int | None = None) -> int:
    """Threads for ``SearchOptions.workers``: -1 is every CPU core this process may use.

    Never more than those cores (a thread beyond them only adds start-up and switching;
    ``workers=10**6`` must not start a million threads), nor, given the ``batch`` size,
    more than one per two queries (`split_batch`'s rule).
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        cores = os.cpu_count() or 1
    count = cores if workers == -1 else min(int(workers), cores)
    if batch is not None:
        count = min(count, max(1, int(batch) // 2))
    return max(1, count)


def compiled_engine(evaluator: object, options: SearchOptions) -> ModuleType | None:
    """The `psom._compiled` module when the core searches with ``evaluator`` (a lattice
    manifold's `psom._evaluation.ManifoldEvaluator`, either ``hessian``), else None: a
    model with another evaluator (LocalPSOM's windows) runs its own search."""
    return _compiled if _compiled.supports(evaluator, options) else None
