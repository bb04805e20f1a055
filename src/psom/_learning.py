"""Learning the reference vectors: self-organization (Eq. 3.10) and on-line adaptation (Eq. 4.14).

Two learning phases of Sect. 4.4:

* [`self_organize`][psom.self_organize] finds a topologically ordered lattice of reference vectors
  for data whose order is unknown, with Kohonen's rule Eq. 3.10 (on-line) or its batch
  fixed-point form (all samples at once, fully vectorised).
* [`adapt`][psom.adapt] fine-tunes a PSOM with a sequence of training vectors: the best match
  s* is found under the input metric and every node moves by
  ``eps H(a, s*) (x - w(s*))`` (Eq. 4.14). The rule of Eq. 4.15 (``x - w_a`` instead of
  ``x - w(s*)``) is available for comparison; it is unstable (Fig. 4.9).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validation as check
from ._options import renamed_metric
from ._progress import progress_bar
from ._typing import Seed
from .errors import NonFiniteError, OptionError, PSOMError, ShapeError
from ._evaluation import ManifoldEvaluator
from ._manifold import PSOM
from .nodes import resolve_nodes
from ._search import SearchOptions, levenberg_marquardt, searched_components, start_points
from ._utils import lattice_coordinates, squared_distances, tensor_basis

__all__ = ["SelfOrganized", "Adaptation", "self_organize", "adapt", "lattice_coordinates",
           "tensor_basis"]


def _check_data(X: ArrayLike, name: str = "X") -> NDArray[np.float64]:
    X = check.real_array(X, name)
    if X.ndim != 2 or X.shape[0] < 1:
        raise ShapeError(f"{name} must have shape (N, d) with N >= 1, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise NonFiniteError(f"{name} holds NaN or infinity; every sample must be finite")
    return X


def _schedule(pair: float | tuple[float, float], steps: int, name: str, *,
              upper: float | None = None) -> NDArray[np.float64]:
    """Exponential decay from pair[0] to pair[1] over ``steps`` values (a constant if scalar)."""
    bound = "(0, 1]" if upper == 1.0 else "(0, inf)"
    expected = f"{name} must be a number in {bound} or a (start, end) pair of them"
    if isinstance(pair, (str, bytes)) or np.ndim(pair) > 1 or np.size(pair) not in (1, 2):
        raise OptionError(f"{expected}, got {pair!r}")
    values = [pair] * 2 if np.ndim(pair) == 0 else list(cast("tuple[float, ...]", pair))
    if len(values) == 1:
        values = values * 2
    try:
        start, end = (check.real_number(v, name, positive=True, maximum=upper) for v in values)
    except OptionError as exc:
        raise OptionError(f"{expected}, got {pair!r}") from exc
    if steps == 1:
        return np.array([start])
    return start * (end / start) ** (np.arange(steps) / (steps - 1))


@dataclass
class SelfOrganized:
    """The outcome of [`self_organize`][psom.self_organize].

    Attributes
    ----------
    model : PSOM
        The PSOM built on the ordered reference vectors.
    weights : ndarray, shape (n_1, ..., n_m, d)
        The ordered reference vectors (the same array as ``model.weights``).
    winners : ndarray of int, shape (N,)
        Flat (C-order) index of each sample's best-matching node (Eq. 3.9).
    quantization_error : float
        Mean Euclidean distance of the samples to their best-matching reference vector.
    history : ndarray, shape (T + 1,)
        The quantization error of the initial lattice and after every update ("batch")
        or every full pass over the samples ("online"); the last entry is
        ``quantization_error``. Drawn by [`psom.plot.history`][].
    """

    model: PSOM
    weights: NDArray[np.float64]
    winners: NDArray[np.intp]
    quantization_error: float
    history: np.ndarray


def _mean_distance(sq_dist: np.ndarray, winners: np.ndarray) -> float:
    """Mean distance of each sample to its winner, from the (samples, nodes) squared table."""
    return float(np.mean(np.sqrt(sq_dist[np.arange(sq_dist.shape[0]), winners])))


def _initial_weights(X: np.ndarray, shape: tuple[int, ...], init: str,
                     rng: np.random.Generator) -> NDArray[np.float64]:
    N = int(np.prod(shape))
    if init == "random":
        pick = rng.choice(X.shape[0], size=N, replace=X.shape[0] < N)
        return X[pick] + 1e-9 * rng.standard_normal((N, X.shape[1]))
    m = len(shape)
    if X.shape[1] < m or X.shape[0] <= m:
        raise ShapeError(f"PCA initialisation of an m = {m} lattice needs d >= m and more than "
                         f"m samples; got X of shape {X.shape}")
    mean = X.mean(axis=0)
    _, sv, Vt = np.linalg.svd(X - mean, full_matrices=False)
    std = sv[:m] / np.sqrt(X.shape[0])
    # The longest lattice axis follows the strongest principal direction; the factor
    # sqrt(3) makes a grid on [-1, 1] span a uniform distribution of that variance.
    order = np.argsort([-n for n in shape], kind="stable")
    coords = lattice_coordinates(shape) / (np.array(shape) - 1.0) * 2.0 - 1.0
    W = np.tile(mean, (N, 1))
    for rank, v in enumerate(order):
        W += np.outer(coords[:, v], np.sqrt(3.0) * std[rank] * Vt[rank])
    return W


def self_organize(X: ArrayLike, shape: int | Sequence[int], *,
                  nodes: str | Sequence[ArrayLike] | None = None, method: str = "batch",
                  steps: int | None = None, rate: float | tuple[float, float] = (0.5, 0.01),
                  sigma: float | tuple[float, float] | None = None, init: str = "pca",
                  random_state: Seed = None, names: Sequence[str] | None = None,
                  progress: bool = False) -> SelfOrganized:
    """Order a lattice of reference vectors on data of unknown topology (Kohonen, Eq. 3.10).

    Parameters
    ----------
    X : array_like, shape (N, d)
        Training samples in the embedding space.
    shape : sequence of m int
        Lattice shape (n_1, ..., n_m).
    nodes : optional
        Node axes of the resulting PSOM (see [`psom.PSOM`][]); equidistant on [-1, 1]
        by default. The neighbourhood always uses integer lattice distances.
    method : {"batch", "online"}
        "online": Eq. 3.10 one sample at a time, ``w_a += eps h(a, a*) (x - w_a)``, each
        step vectorised over the nodes. "batch": the batch map, the fixed point of Eq. 3.10
        averaged over all samples, ``w_a = sum_j h(a, a*_j) x_j / sum_j h(a, a*_j)``, one
        fully vectorised update per step (no learning rate).
    steps : int, optional
        Number of updates: passes over the data ("batch", default 60) or single
        samples ("online", default 50 N).
    rate : float or (float, float)
        Learning rate eps of the on-line rule, decaying exponentially from the first
        to the second value; must lie in (0, 1]. Ignored by "batch".
    sigma : float or (float, float), optional
        Width of the Gaussian neighbourhood ``h(a, a*) = exp(-|a - a*|^2 / (2 sigma^2))`` in
        lattice units, decaying exponentially; default (max(shape) / 2, 0.2).
    init : {"pca", "random"}
        Start on the plane of the m principal components, or at random samples.
    random_state : None, int or numpy.random.Generator
        Seed of the initialisation and the sample order (``np.random.default_rng``).
    names : sequence of d str, optional
        Component names of the returned PSOM.
    progress : bool
        Show a progress bar over the updates (needs tqdm, the ``[progress]`` extra;
        silent without it).

    Returns
    -------
    SelfOrganized
        ``model`` (the PSOM), ``weights``, ``winners``, ``quantization_error`` and its
        ``history``.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 50)
    >>> X = np.stack([t, t ** 2], axis=1)[np.random.default_rng(0).permutation(50)]
    >>> som = self_organize(X, (5,), random_state=0)
    >>> w1 = som.weights[:, 0]
    >>> bool(np.all(np.diff(w1) > 0) or np.all(np.diff(w1) < 0))
    True
    """
    X = _check_data(X)
    shape = check.lattice_shape(shape)
    method = check.choice(method, "method", ("batch", "online"))
    check.choice(init, "init", ("pca", "random"))
    if steps is None:
        steps = 60 if method == "batch" else 50 * X.shape[0]
    steps = check.integer(steps, "steps", minimum=1)
    progress = check.boolean(progress, "progress")
    # the schedules (sigma, the rate) and the online sample order hold one value per step
    check.check_memory(8.0 * steps * (3 if method == "online" else 1),
                       f"the schedules of self_organize over steps={steps}",
                       "use fewer steps")
    nodes_count = np.prod(shape, dtype=float)
    # lattice distances (N, N), sample-node distances and neighbourhoods (N_samples, N) x 2
    check.check_memory(8.0 * nodes_count * (nodes_count + 2 * X.shape[0] + X.shape[1]),
                       f"self_organize on a lattice of {int(nodes_count)} nodes")
    axes = resolve_nodes(nodes, shape)
    names = check.names(names, "names", X.shape[1])
    try:
        rng = np.random.default_rng(random_state)
    except (TypeError, ValueError) as exc:
        raise OptionError(f"random_state must be None, an int >= 0 or a numpy Generator, got "
                          f"{random_state!r}") from exc
    sig = _schedule((max(shape) / 2.0, 0.2) if sigma is None else sigma, steps, "sigma")
    lat = lattice_coordinates(shape).astype(float)
    lat_sq = np.zeros((lat.shape[0], lat.shape[0]))  # (N, N), summed per axis
    for v in range(lat.shape[1]):
        lat_sq += (lat[:, None, v] - lat[None, :, v]) ** 2
    W = _initial_weights(X, shape, init, rng)
    history = []
    bar = progress_bar(steps, enabled=progress, desc="self-organize", unit="step")
    if method == "batch":
        for t in range(steps):
            dist = squared_distances(X, W)
            win = np.argmin(dist, axis=1)
            history.append(_mean_distance(dist, win))
            h = np.exp(-lat_sq[:, win] / (2.0 * sig[t] ** 2))  # (nodes, samples)
            mass = h.sum(axis=1)
            # A node far from every winner (mass underflows) keeps its place.
            hit = mass > 1e-300
            W[hit] = (h[hit] @ X) / mass[hit, None]
            bar.update()
    else:
        eps = _schedule(rate, steps, "rate", upper=1.0)
        order = np.concatenate([rng.permutation(X.shape[0])
                                for _ in range(-(-steps // X.shape[0]))])[:steps]
        Wsq = np.sum(W * W, axis=1)
        for t, j in enumerate(order):
            if t % X.shape[0] == 0:
                # Once per pass: the full distance table costs as much as one batch step.
                dist = squared_distances(X, W)
                history.append(_mean_distance(dist, np.argmin(dist, axis=1)))
                bar.update(min(X.shape[0], steps - t))
            x = X[j]
            win = np.argmin(Wsq - 2.0 * (W @ x))
            h = eps[t] * np.exp(-lat_sq[win] / (2.0 * sig[t] ** 2))
            W += h[:, None] * (x - W)
            Wsq = np.sum(W * W, axis=1)
    bar.close()
    dist = squared_distances(X, W)
    win = np.argmin(dist, axis=1)
    qe = _mean_distance(dist, win)
    history.append(qe)
    model = PSOM(W.reshape(shape + (X.shape[1],)), axes, names=names)
    return SelfOrganized(model, model.weights, win, qe, np.array(history))


@dataclass
class Adaptation:
    """What [`adapt`][psom.adapt] did, one entry per training vector (in the order applied).

    Attributes
    ----------
    s : ndarray, shape (B, m)
        Best-match location s* found before each step.
    error : ndarray, shape (B,)
        |x - w(s*)| over the known components before the step: the on-line prediction error.
    error_after : ndarray, shape (B,)
        The same distance right after the step, at the same s* (the new error).
    converged : ndarray of bool, shape (B,)
        Whether each best-match search converged.
    """

    s: NDArray[np.float64]
    error: NDArray[np.float64]
    error_after: NDArray[np.float64]
    converged: NDArray[np.bool_]


def _rates(rate: ArrayLike, B: int, d: int) -> NDArray[np.float64]:
    """Learning rates as a (B, d) array: scalar, per-component (d,), or per step (B, 1)/(B, d)."""
    if isinstance(rate, (bool, np.bool_)) or np.asarray(rate).dtype.kind == "b":
        raise OptionError(f"rate must be a number in (0, 1] (or an array of them), got "
                          f"{rate!r}: True is no learning rate")
    R = check.real_array(rate, "rate")
    if R.ndim == 0:
        if not (np.isfinite(R) and 0.0 < R <= 1.0):
            raise PSOMError(f"rate must lie in (0, 1], got {float(R)!r}")
    elif R.ndim == 1 and R.shape[0] != d:
        raise ShapeError(f"a 1-D rate is a per-component diagonal of length {d}; got shape "
                         f"{R.shape} (pass per-step rates as shape ({B}, 1) or ({B}, {d}))")
    elif R.ndim == 2 and (R.shape[0] != B or R.shape[1] not in (1, d)):
        raise ShapeError(f"per-step rates must have shape ({B}, 1) or ({B}, {d}), got {R.shape}")
    elif R.ndim > 2:
        raise ShapeError(f"rate must be a scalar, ({d},), ({B}, 1) or ({B}, {d}); got {R.shape}")
    R = np.broadcast_to(R if R.ndim != 1 else R[None, :], (B, d))
    if not np.all(np.isfinite(R)) or np.any(R < 0) or np.any(R > 1):
        raise PSOMError("rates must lie in [0, 1] per component (and in (0, 1] overall)")
    if np.any(np.all(R == 0, axis=1)):
        raise PSOMError("every step needs a rate > 0 in at least one component; "
                        "rates lie in (0, 1]")
    return R


def adapt(model: PSOM, x: ArrayLike, metric: ArrayLike | None = None, *, rate: ArrayLike,
          rule: str = "walter", progress: bool = False, weights: ArrayLike | None = None,
          **options: Any) -> Adaptation:
    """Supervised on-line adaptation of the reference vectors (Eq. 4.14), in place.

    For each training vector in turn: find the best match s* under the input metric,
    then move every reference vector by ``eps H(a, s*) (x - w(s*))`` (rule "walter",
    Eq. 4.14). Rule "ritter" is Eq. 4.15, ``eps H(a, s*) (x - w_a)``, kept for comparison
    only: it is unstable and corrupts even a correct map (Fig. 4.9).

    The steps depend on each other (each search sees the weights left by the previous
    step), so they run in sequence; each is O(N d) numpy work with no loop over nodes.

    Parameters
    ----------
    model : PSOM
        Adapted in place (the new weights are installed with ``model.set_weights``).
    x : array_like, shape (d,) or (B, d)
        Training vectors, applied in order. NaN marks a component not measured in that
        example: it is neither used in the search nor adapted.
    metric : array_like, shape (d,) or (B, d), optional
        Input metric (diagonal of P) of the best-match search, as in
        [`PSOM.complete`][psom.PSOM.complete]; by default p_k of Eq. 8.3 (of the weights at the time
        of the call) on all known components. To learn output components from scratch,
        give positive weights on the inputs only.
    rate : float or array_like
        Learning rate eps in (0, 1]: a scalar, a per-component diagonal of shape (d,)
        (entries in [0, 1]; Sect. 4.4), or per-step rates of shape (B, 1) or (B, d)
        for a schedule.
    rule : {"walter", "ritter"}
        Eq. 4.14 (stable) or Eq. 4.15 (unstable, for comparison).
    progress : bool
        Show a progress bar over the training vectors (needs tqdm, the ``[progress]``
        extra; silent without it).
    **options
        [`psom.SearchOptions`][] fields for the best-match search.
    weights : array_like, optional
        Deprecated name of ``metric``.

    Returns
    -------
    Adaptation
        Per-example best match, error before and after the step, and convergence.

    Examples
    --------
    Learn the outputs of a parabola PSOM from zeros:

    >>> model = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    >>> x1 = np.random.default_rng(0).uniform(-1, 1, 200)
    >>> res = adapt(model, np.stack([x1, x1 ** 2], axis=1), [1.0, 0.0], rate=0.5)
    >>> np.round(model.weights[:, 1], 3)
    array([1., 0., 1.])
    """
    metric = renamed_metric(metric, weights)
    check.choice(rule, "rule", ("walter", "ritter"))
    SearchOptions.check_keywords(options, adapt)
    progress = check.boolean(progress, "progress")
    with model.update_lock:  # concurrent adaptations of one model apply one after another
        return _adapt_locked(model, x, metric, rate, rule, progress, options)


def _adapt_locked(model: PSOM, x: Any, metric: Any, rate: Any, rule: str, progress: bool,
                  options: dict) -> Adaptation:
    X, P, single = model.query_arrays(x, metric)
    B, d = X.shape
    R = _rates(rate, B, d)
    opts = model.search_options(**options)
    known = ~np.isnan(X)
    Xz = np.where(known, X, 0.0)
    inputs = searched_components(P)
    Pin = P[:, inputs]
    spans = model.node_spans
    lower, upper = model.search_box(opts)
    W = model.flat_weights.copy()
    grid_shape = model.shape + (d,)
    S = np.empty((B, model.m))
    err = np.empty(B)
    err_after = np.empty(B)
    conv = np.empty(B, dtype=bool)
    # A model with its own manifold (LocalPSOM: each point on the window it selects) is
    # searched by its own rule and adapted through its basis at s*, the nodes w(s*)
    # depends on (Eq. 4.14 is the gradient step of |x - w(s*)|^2 in those nodes).
    local = type(model).basis_at is not PSOM.basis_at
    bar = progress_bar(B, enabled=progress, desc="adapt", unit="sample")
    for t in range(B):
        xt, pt = Xz[t:t + 1, inputs], Pin[t:t + 1]
        if local:
            view = model.snapshot()
            view.set_weights(W.reshape(grid_shape))
            found = view.search(X[t:t + 1], P[t:t + 1], None, opts, False)
            s, ok = found.s, found.converged
            nodes, h = view.basis_at(s[0])
        else:
            ev = ManifoldEvaluator(model.bases, W.reshape(grid_shape), inputs)
            s0 = start_points(W[:, inputs], xt, pt, model.nodes, border_shift=opts.border_shift)
            found_lm = levenberg_marquardt(ev, xt, pt, s0, spans, lower, upper, opts,
                                           reference=model.metric_weights[inputs])
            s, ok = found_lm.s, found_lm.converged
            nodes, h = slice(None), tensor_basis(model.bases, s)[0]
        Wn = W[nodes]
        r = np.where(known[t], Xz[t] - h @ Wn, 0.0)
        step = R[t] * r
        if rule == "walter":
            W[nodes] = Wn + np.outer(h, step)
            # w(s*) moves by step * sum_a H_a^2, so the new residual is known in closed form.
            r_after = r - step * (h @ h)
        else:
            W[nodes] = Wn + h[:, None] * (R[t] * np.where(known[t], Xz[t] - Wn, 0.0))
            r_after = np.where(known[t], Xz[t] - h @ W[nodes], 0.0)
        S[t], conv[t] = s[0], ok[0]
        err[t] = np.sqrt(r @ r)
        err_after[t] = np.sqrt(r_after @ r_after)
        bar.update()
    bar.close()
    model.set_weights(W.reshape(grid_shape))
    return Adaptation(S, err, err_after, conv)
