"""Learning the reference vectors: self-organization (Eq. 3.10) and on-line adaptation (Eq. 4.14).

Two learning phases of Sect. 4.4:

* :func:`self_organize` finds a topologically ordered lattice of reference vectors for
  data whose order is unknown, with Kohonen's rule Eq. 3.10 (on-line) or its batch
  fixed-point form (all samples at once, fully vectorised).
* :func:`adapt` fine-tunes a PSOM with a sequence of training vectors: the best match
  s* is found under the input metric and every node moves by
  ``eps H(a, s*) (x - w(s*))`` (Eq. 4.14). The rule of Eq. 4.15 (``x - w_a`` instead of
  ``x - w(s*)``) is available for comparison; it is unstable (Fig. 4.9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import NonFiniteError, PSOMError, ShapeError
from .evaluation import ManifoldEvaluator
from .manifold import PSOM
from .search import SearchOptions, levenberg_marquardt, searched_components, start_points
from .utils import lattice_coordinates, squared_distances, tensor_basis

__all__ = ["SelfOrganized", "Adaptation", "self_organize", "adapt", "lattice_coordinates",
           "tensor_basis"]


def _check_data(X, name: str = "X") -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1:
        raise ShapeError(f"{name} must have shape (N, d) with N >= 1, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise NonFiniteError(f"{name} holds NaN or infinity; every sample must be finite")
    return X


def _schedule(pair, steps: int, name: str, *, upper: float | None = None) -> np.ndarray:
    """Exponential decay from pair[0] to pair[1] over ``steps`` values (a constant if scalar)."""
    start, end = (pair, pair) if np.ndim(pair) == 0 else pair
    start, end = float(start), float(end)
    for v in (start, end):
        if not (np.isfinite(v) and v > 0 and (upper is None or v <= upper)):
            bound = "(0, 1]" if upper == 1.0 else "(0, inf)"
            raise PSOMError(f"{name} must lie in {bound}, got {pair!r}")
    if steps == 1:
        return np.array([start])
    return start * (end / start) ** (np.arange(steps) / (steps - 1))


@dataclass
class SelfOrganized:
    """The outcome of :func:`self_organize`.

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
    """

    model: PSOM
    weights: np.ndarray
    winners: np.ndarray
    quantization_error: float


def _initial_weights(X: np.ndarray, shape, init: str, rng: np.random.Generator) -> np.ndarray:
    N = int(np.prod(shape))
    if init == "random":
        pick = rng.choice(X.shape[0], size=N, replace=X.shape[0] < N)
        return X[pick] + 1e-9 * rng.standard_normal((N, X.shape[1]))
    if init != "pca":
        raise ValueError(f"init must be 'pca' or 'random', got {init!r}")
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


def self_organize(X, shape, *, nodes=None, method: str = "batch", steps: int | None = None,
                  rate=(0.5, 0.01), sigma=None, init: str = "pca", random_state=None,
                  names=None) -> SelfOrganized:
    """Order a lattice of reference vectors on data of unknown topology (Kohonen, Eq. 3.10).

    Parameters
    ----------
    X : array_like, shape (N, d)
        Training samples in the embedding space.
    shape : sequence of m int
        Lattice shape (n_1, ..., n_m).
    nodes : optional
        Node axes of the resulting PSOM (see :class:`psom.PSOM`); equidistant on [-1, 1]
        by default. The neighbourhood always uses integer lattice distances.
    method : {"batch", "online"}
        "online": Eq. 3.10 one sample at a time, w_a += eps h(a, a*) (x - w_a), each step
        vectorised over the nodes. "batch": the batch map, the fixed point of Eq. 3.10
        averaged over all samples, w_a = sum_j h(a, a*_j) x_j / sum_j h(a, a*_j), one
        fully vectorised update per step (no learning rate).
    steps : int, optional
        Number of updates: passes over the data ("batch", default 60) or single
        samples ("online", default 50 N).
    rate : float or (float, float)
        Learning rate eps of the on-line rule, decaying exponentially from the first
        to the second value; must lie in (0, 1]. Ignored by "batch".
    sigma : float or (float, float), optional
        Width of the Gaussian neighbourhood h(a, a*) = exp(-|a - a*|^2 / (2 sigma^2)) in
        lattice units, decaying exponentially; default (max(shape) / 2, 0.2).
    init : {"pca", "random"}
        Start on the plane of the m principal components, or at random samples.
    random_state : None, int or numpy.random.Generator
        Seed of the initialisation and the sample order (``np.random.default_rng``).
    names : sequence of d str, optional
        Component names of the returned PSOM.

    Returns
    -------
    SelfOrganized
        ``model`` (the PSOM), ``weights``, ``winners`` and ``quantization_error``.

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
    shape = tuple(int(n) for n in np.atleast_1d(shape))
    if len(shape) < 1 or any(n < 2 for n in shape):
        raise ShapeError(f"shape must list at least one axis of >= 2 nodes, got {shape}")
    if method not in ("batch", "online"):
        raise ValueError(f"method must be 'batch' or 'online', got {method!r}")
    if steps is None:
        steps = 60 if method == "batch" else 50 * X.shape[0]
    if int(steps) != steps or steps < 1:
        raise PSOMError(f"steps must be a positive integer, got {steps!r}")
    steps = int(steps)
    rng = np.random.default_rng(random_state)
    sig = _schedule((max(shape) / 2.0, 0.2) if sigma is None else sigma, steps, "sigma")
    lat = lattice_coordinates(shape).astype(float)
    lat_sq = squared_distances(lat, lat)  # (N, N), exact for integer coordinates
    W = _initial_weights(X, shape, init, rng)
    if method == "batch":
        for t in range(steps):
            win = np.argmin(squared_distances(X, W), axis=1)
            h = np.exp(-lat_sq[:, win] / (2.0 * sig[t] ** 2))  # (nodes, samples)
            mass = h.sum(axis=1)
            # A node far from every winner (mass underflows) keeps its place.
            hit = mass > 1e-300
            W[hit] = (h[hit] @ X) / mass[hit, None]
    else:
        eps = _schedule(rate, steps, "rate", upper=1.0)
        order = np.concatenate([rng.permutation(X.shape[0])
                                for _ in range(-(-steps // X.shape[0]))])[:steps]
        Wsq = np.sum(W * W, axis=1)
        for t, j in enumerate(order):
            x = X[j]
            win = np.argmin(Wsq - 2.0 * (W @ x))
            h = eps[t] * np.exp(-lat_sq[win] / (2.0 * sig[t] ** 2))
            W += h[:, None] * (x - W)
            Wsq = np.sum(W * W, axis=1)
    dist = squared_distances(X, W)
    win = np.argmin(dist, axis=1)
    qe = float(np.mean(np.sqrt(dist[np.arange(X.shape[0]), win])))
    model = PSOM(W.reshape(shape + (X.shape[1],)), nodes, names=names)
    return SelfOrganized(model, model.weights, win, qe)


@dataclass
class Adaptation:
    """What :func:`adapt` did, one entry per training vector (in the order applied).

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

    s: np.ndarray
    error: np.ndarray
    error_after: np.ndarray
    converged: np.ndarray


def _rates(rate, B: int, d: int) -> np.ndarray:
    """Learning rates as a (B, d) array: scalar, per-component (d,), or per step (B, 1)/(B, d)."""
    R = np.asarray(rate, dtype=float)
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


def adapt(model: PSOM, x, weights=None, *, rate, rule: str = "walter",
          **options) -> Adaptation:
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
        Adapted in place (the new weights are installed with ``model._set_weights``).
    x : array_like, shape (d,) or (B, d)
        Training vectors, applied in order. NaN marks a component not measured in that
        example: it is neither used in the search nor adapted.
    weights : array_like, shape (d,) or (B, d), optional
        Input metric (diagonal of P) of the best-match search, as in
        :meth:`PSOM.complete`; by default p_k of Eq. 8.3 (of the weights at the time of
        the call) on all known components. To learn output components from scratch,
        give positive weights on the inputs only.
    rate : float or array_like
        Learning rate eps in (0, 1]: a scalar, a per-component diagonal of shape (d,)
        (entries in [0, 1]; Sect. 4.4), or per-step rates of shape (B, 1) or (B, d)
        for a schedule.
    rule : {"walter", "ritter"}
        Eq. 4.14 (stable) or Eq. 4.15 (unstable, for comparison).
    **options
        :class:`psom.search.SearchOptions` fields for the best-match search.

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
    if rule not in ("walter", "ritter"):
        raise ValueError(f"rule must be 'walter' (Eq. 4.14) or 'ritter' (Eq. 4.15), got {rule!r}")
    with model._update_lock:  # concurrent adaptations of one model apply one after another
        return _adapt_locked(model, x, weights, rate, rule, options)


def _adapt_locked(model: PSOM, x, weights, rate, rule: str, options: dict) -> "Adaptation":
    X, P, single = model._query(x, weights)
    B, d = X.shape
    R = _rates(rate, B, d)
    opts = SearchOptions(**options).validate()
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
    for t in range(B):
        xt, pt = Xz[t:t + 1, inputs], Pin[t:t + 1]
        ev = ManifoldEvaluator(model.bases, W.reshape(grid_shape), inputs)
        s0 = start_points(W[:, inputs], xt, pt, model.nodes, border_shift=opts.border_shift,
                          engine=opts.engine)
        found = levenberg_marquardt(ev, xt, pt, s0, spans, lower, upper, opts,
                                    reference=model.metric_weights[inputs])
        s, ok = found.s, found.converged
        h = tensor_basis(model.bases, s)[0]
        r = np.where(known[t], Xz[t] - h @ W, 0.0)
        step = R[t] * r
        if rule == "walter":
            W += np.outer(h, step)
            # w(s*) moves by step * sum_a H_a^2, so the new residual is known in closed form.
            r_after = r - step * (h @ h)
        else:
            W += h[:, None] * (R[t] * np.where(known[t], Xz[t] - W, 0.0))
            r_after = np.where(known[t], Xz[t] - h @ W, 0.0)
        S[t], conv[t] = s[0], ok[0]
        err[t] = np.sqrt(r @ r)
        err_after[t] = np.sqrt(r_after @ r_after)
    model._set_weights(W.reshape(grid_shape))
    return Adaptation(S, err, err_after, conv)
