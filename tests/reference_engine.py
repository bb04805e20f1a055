"""The NumPy reference of psom's search: the rules of the C++ core, stated again in NumPy.

Production runs every search in psom's C++ core (``cpp/include/psom/completion.hpp`` and
``local.hpp``, through `psom._compiled`). This module is the test suite's independent
statement of the same rules (the batched Levenberg-Marquardt loop that was psom's NumPy
engine, the start rule, the status rule and the Local-PSOM window walk), used only by the
parity tests: they compare `search` with ``model.search`` (statuses equal, s equal to
rounding on determined queries). It reads a model through its public protocol alone
(`query_arrays`, `search_options`, `search_box`, `node_spans`, `metric_weights`,
``model(s)``, `jacobian`, `hessian`, `flat_weights`, `nodes`, `shape`, `basis_at`, and a
LocalPSOM's `subgrid`), never a private member, and patches nothing in psom.
"""

from __future__ import annotations

import numpy as np

import psom
from psom._basis import SlidingLagrangeBasis
from psom._completion import SearchResult
from psom._evaluation import multi_indices
from psom._rules import (COST_ROUNDING, DAMPING_FLOOR, EXACT_START, FREE_AXIS, LAMBDA_FACTOR,
                         LAMBDA_MAX, LAMBDA_MIN, border_shifts, distance_scale, metric_scale)
from psom._search import SearchOptions, assess, pinned_at_bounds, searched_components

__all__ = ["complete", "levenberg_marquardt", "search", "start_points"]


# ---------------------------------------------------------------- the public entry points
def complete(model, x, metric=None, *, s0=None, **options):
    """One search of ``x`` from ``s0`` (or the reference's default starts), no restarts:
    what ``model.complete(x, metric, s0=s0, retries=0, **options)`` must answer."""
    X, P, single = model.query_arrays(x, metric)
    opts = model.search_options(**options)
    start = None if s0 is None else model.check_starts(s0, X.shape[0])
    return search(model, X, P, start, opts, single)


def search(model, X, P, start, opts, single=False):
    """The reference of ``model.search(X, P, start, opts, single)`` for a `psom.PSOM`
    (either ``hessian``) or a `psom.LocalPSOM` (its windows walked as psom::LocalSearch
    walks them)."""
    inputs = searched_components(P)
    Xin, Pin = np.nan_to_num(X[:, inputs]), P[:, inputs]
    lower, upper = model.search_box(opts)
    spans = model.node_spans
    reference = model.metric_weights[inputs]
    if isinstance(model, psom.LocalPSOM):
        windows = _Windows(model)
        s, w, cost, its, conv = windows.search(inputs, Xin, Pin, start, spans, lower, upper,
                                               opts, reference)
    else:
        evaluator = _ModelColumns(model, inputs)
        s0 = start_points(model, Xin, Pin, inputs, opts.border_shift) if start is None \
            else np.array(start, dtype=float)
        found = levenberg_marquardt(evaluator, Xin, Pin, s0, spans, lower, upper, opts,
                                    reference)
        s, cost, its, conv = found.s, found.cost, found.iterations, found.converged
        w = model(s)
    result = _assessed(model, X, P, s, cost, its, conv, w, opts, (lower, upper))
    return result.single() if single else result


def start_points(model, Xin, Pin, inputs, border_shift=True):
    """The default start of a PSOM's search (Eq. 4.7 and 5.2): the node nearest in the
    metric (distances summed directly, equal ones in index order, a target whose squared
    distances overflow ranked in p / f^2), shifted inward off the lattice border unless
    the query matches it exactly."""
    best, dist = _nearest(model.flat_weights[:, inputs], Xin, Pin)
    f = distance_scale(Xin, Pin)[:, None]
    exact = dist[:, None] / f / f <= EXACT_START * np.sum(Pin / f / f * Xin * Xin, axis=1,
                                                          keepdims=True)
    exact = exact[:, 0]
    index = np.unravel_index(best, model.shape)
    s0 = np.stack([a[i] for a, i in zip(model.nodes, index)], axis=1)
    if border_shift:
        for v, (a, i) in enumerate(zip(model.nodes, index)):
            low, high = border_shifts(a)
            s0[(i == 0) & ~exact, v] += low
            s0[(i == a.size - 1) & ~exact, v] -= high
    return s0


def levenberg_marquardt(evaluator, x, p, s0, spans, lower, upper, options, reference=None):
    """Minimise E(s) for a batch from the starts s0, every query's metric divided by the
    power of two `psom._rules.metric_scale` first (and the cost multiplied back)."""
    scale = metric_scale(p, np.ones(p.shape[1]) if reference is None else reference)
    result = _numpy_search(evaluator, x, p / scale[:, None], s0, spans, lower, upper,
                           options, None)
    return result._replace(cost=result.cost * scale)


# ---------------------------------------------------------------- starts and fates
def _nearest(W, x, p):
    """The nearest node per query and its weighted squared distance (ties: lower index)."""
    f = distance_scale(x, p)[:, None]
    pf = (p / f / f)[:, None, :]
    r = x[:, None, :] - W[None]
    with np.errstate(over="ignore"):
        table = np.sum(pf * r * r, axis=2)  # (pf r) r: finite where r r alone overflows
    best = np.argmin(table, axis=1)  # the first of equal minima
    with np.errstate(over="ignore"):
        return best, table[np.arange(x.shape[0]), best] * f[:, 0] * f[:, 0]


def _assessed(model, X, P, s, cost, its, conv, w, opts, box):
    """The Completion with each query's fate (`psom._search.assess`, the box faces by
    `psom._search.pinned_at_bounds`), inputs as given, the rest w(s*)."""
    lower, upper = box
    inputs = searched_components(P)
    on_face = np.flatnonzero(np.any((s <= lower) | (s >= upper), axis=1))
    pinned = np.zeros(s.shape[0], dtype=bool)
    if on_face.size:
        Xin, Pin = np.nan_to_num(X[on_face][:, inputs]), P[on_face][:, inputs]
        J = model.jacobian(s[on_face], inputs)
        pinned[on_face] = pinned_at_bounds(s[on_face], J, Xin - w[on_face][:, inputs], Pin,
                                           lower, upper, opts.xtol)
    residual, status, extrapolated = assess(s, cost, conv, P, model.metric_weights,
                                            model.domain, opts.residual_tol, pinned)
    return psom.Completion(np.where(P > 0, X, w), s, w, cost, its, conv, extrapolated,
                           residual, status)


class _ModelColumns:
    """The searched components of a PSOM through its public evaluation."""

    def __init__(self, model, columns):
        self.model, self.columns = model, np.asarray(columns)

    def value(self, s):
        return self.model(s, self.columns)

    def value_and_jacobian(self, s):
        return self.model(s, self.columns), self.model.jacobian(s, self.columns)

    def value_jacobian_hessian(self, s):
        return (self.model(s, self.columns), self.model.jacobian(s, self.columns),
                self.model.hessian(s, self.columns))


# ---------------------------------------------------------------- the rules of a step
def held_axes(s: np.ndarray, delta: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> np.ndarray:
    """Axes that lie on a face of the search box while their step points out of it.

    The search then solves the damped step again with those axes held on the face (their
    rows and columns of the normal matrix decoupled, their gradient entries zero), instead
    of clipping a step whose other components were computed for the move across the face.
    The search then settles on the face as fast as inside the box.

    Parameters
    ----------
    s, delta : ndarray, shape (..., m)
        Current points and their unconstrained steps.
    lower, upper : ndarray, shape (m,)
    """
    return ((s <= lower) & (delta < 0.0)) | ((s >= upper) & (delta > 0.0))


def free_axes(A: np.ndarray) -> np.ndarray:
    """Axes that the given components do not determine (`FREE_AXIS`).

    Parameters
    ----------
    A : ndarray, shape (..., m, m)
        Normal matrices.

    Returns
    -------
    ndarray of bool, shape (..., m)
    """
    diag = np.abs(np.diagonal(A, axis1=-2, axis2=-1))
    return diag <= FREE_AXIS * diag.max(axis=-1, keepdims=True)



# ---------------------------------------------------------------- the batched search
def _numpy_search(evaluator, x: np.ndarray, p: np.ndarray, s0: np.ndarray,
                  spans: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                  options: SearchOptions, output) -> SearchResult:
    """The batched search: queries stream through a working set of ``options.chunk_size``
    slots; a query that converges (or exhausts ``max_iter``) leaves, and the next waiting
    query takes its slot."""
    B, m = s0.shape
    full = options.hessian == "full"
    out = _Results(np.clip(s0, lower, upper))
    ws = _WorkingSet(x, p, out, min(B, options.chunk_size), options.lambda0)
    eye = np.eye(m)
    while ws.size:
        stepping = np.isfinite(ws.cost)  # False in slots just (re)filled
        trial = ws.s.copy()
        if stepping.any():
            at = ws.s[stepping]
            trial[stepping] = np.clip(
                at + _lm_step(ws.A[stepping], ws.g[stepping], ws.lam[stepping], eye, at, lower,
                              upper), lower, upper)
            # A lightly damped step that moves less than xtol: take it, and leave its
            # Jacobian unevaluated; only the cost there is computed, after the loop, in one
            # cheap value-only pass (saves about one full evaluation per query).
            settled = stepping & (np.max(np.abs(trial - ws.s) / spans, axis=1) < options.xtol)
            settled &= ws.lam <= options.lambda0
            if settled.any():
                out.converged[ws.q[settled]] = True
                out.final_step[ws.q[settled]] = trial[settled] - ws.s[settled]
                trial = ws.replace(settled, trial)
                if not ws.size:
                    break
                stepping = np.isfinite(ws.cost)
        w_t, J_t, H_t = _derivatives(evaluator, trial, full)
        r_t = ws.x - w_t
        with np.errstate(over="ignore", invalid="ignore"):
            cost_t = 0.5 * np.sum(ws.p * r_t * r_t, axis=1)
        ws.iterations += stepping
        ok = cost_t < ws.cost
        # a start whose cost overflows: nothing to descend from, the query stops there
        blown = ~stepping & ~np.isfinite(cost_t)
        if blown.any():
            ws.s[blown], ws.cost[blown] = trial[blown], cost_t[blown]
        A_t, g_t = _normal_equations(J_t, H_t, r_t, ws.p)
        moved = np.max(np.abs(trial - ws.s) / spans, axis=1)
        with np.errstate(invalid="ignore"):
            gain = ws.cost - cost_t
        if ok.all():
            ws.A, ws.g, ws.s, ws.cost = A_t, g_t, trial, cost_t
        else:
            ws.A[ok], ws.g[ok], ws.s[ok], ws.cost[ok] = A_t[ok], g_t[ok], trial[ok], cost_t[ok]
        stepped_ok = ok & stepping
        ws.lam = np.where(stepped_ok, np.maximum(ws.lam / LAMBDA_FACTOR, LAMBDA_MIN),
                          np.where(ok, ws.lam, ws.lam * LAMBDA_FACTOR))
        done = (ws.cost <= ws.exact) & ~blown
        done |= stepped_ok & ((moved < options.xtol) | (gain <= options.ftol * cost_t))
        # A failed step can only keep failing once the damping has turned it into a
        # vanishing gradient step: a minimum to working precision.
        done |= ~ok & (ws.lam > LAMBDA_MAX)
        out.converged[ws.q[done]] = True
        done |= (ws.iterations >= options.max_iter) | blown
        if done.any():
            ws.replace(done)
    _take_final_steps(evaluator, x, p, out, options.chunk_size)
    w = None
    if output is not None:
        w = np.empty((B, output.k))
        for lo in range(0, B, options.chunk_size):
            w[lo:lo + options.chunk_size] = output.value(out.s[lo:lo + options.chunk_size])
    return SearchResult(out.s, out.cost, out.iterations, out.converged, w)


class _Results:
    """Per-query outcome of the search, written as queries leave the working set."""

    def __init__(self, s0: np.ndarray) -> None:
        B, m = s0.shape
        self.s = s0
        self.cost = np.full(B, np.inf)
        self.iterations = np.zeros(B, dtype=np.intp)
        self.converged = np.zeros(B, dtype=bool)
        self.final_step = np.zeros((B, m))


class _WorkingSet:
    """The queries under search, one slot each, with their LM state held contiguously.

    Keeping the state in slots (instead of indexing full-batch arrays every iteration)
    means an iteration touches only the working set; finished queries are swapped out
    for waiting ones in `replace`.
    """

    _STATE = ("q", "x", "p", "exact", "s", "cost", "lam", "A", "g", "iterations")

    def __init__(self, x: np.ndarray, p: np.ndarray, results: _Results, capacity: int,
                 lambda0: float) -> None:
        self._x, self._p, self._out, self._lambda0 = x, p, results, float(lambda0)
        with np.errstate(over="ignore"):  # cost at rounding level
            self._exact = COST_ROUNDING * np.sum(p * x * x, axis=1)
        self._next = capacity
        m = results.s.shape[1]
        self.q = np.arange(capacity)
        self.x, self.p = x[:capacity].copy(), p[:capacity].copy()
        self.exact = self._exact[:capacity].copy()
        self.s = results.s[:capacity].copy()
        self.cost = np.full(capacity, np.inf)  # a fresh query accepts its start point
        self.lam = np.full(capacity, self._lambda0)
        self.A = np.zeros((capacity, m, m))
        self.g = np.zeros((capacity, m))
        self.iterations = np.zeros(capacity, dtype=np.intp)

    @property
    def size(self) -> int:
        return self.q.size

    def replace(self, leaving: np.ndarray,
                trial: np.ndarray | None = None) -> np.ndarray | None:
        """Record the queries in the ``leaving`` slots and refill them with waiting ones.

        Slots that find no waiting query are dropped. ``trial`` (points about to be
        evaluated) is returned rearranged the same way, refilled slots at their start.
        """
        out, q = self._out, self.q[leaving]
        out.s[q], out.cost[q] = self.s[leaving], self.cost[leaving]
        out.iterations[q] = self.iterations[leaving]
        slots = np.flatnonzero(leaving)
        new = np.arange(self._next, min(self._x.shape[0], self._next + slots.size))
        self._next += new.size
        fill, drop = slots[:new.size], slots[new.size:]
        if fill.size:
            self.q[fill] = new
            self.x[fill], self.p[fill] = self._x[new], self._p[new]
            self.exact[fill], self.s[fill] = self._exact[new], out.s[new]
            self.cost[fill], self.lam[fill], self.iterations[fill] = np.inf, self._lambda0, 0
            self.A[fill], self.g[fill] = 0.0, 0.0
            if trial is not None:
                trial[fill] = out.s[new]
        if drop.size:
            keep = np.ones(self.q.size, dtype=bool)
            keep[drop] = False
            for name in self._STATE:
                setattr(self, name, getattr(self, name)[keep])
            if trial is not None:
                trial = trial[keep]
        return trial


def _take_final_steps(evaluator, x: np.ndarray, p: np.ndarray, out: _Results,
                      chunk_size: int) -> None:
    """Apply the unevaluated last steps where they do not raise the cost (in place)."""
    idx = np.flatnonzero(np.any(out.final_step != 0.0, axis=1))
    for lo in range(0, idx.size, chunk_size):
        i = idx[lo:lo + chunk_size]
        trial = out.s[i] + out.final_step[i]
        r = x[i] - evaluator.value(trial)
        new_cost = 0.5 * np.sum(p[i] * r * r, axis=1)
        better = new_cost <= out.cost[i]
        out.s[i[better]] = trial[better]
        out.cost[i[better]] = new_cost[better]


def _lm_step(A: np.ndarray, g: np.ndarray, lam: np.ndarray, eye: np.ndarray, s: np.ndarray,
             lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Solve (A + lambda max(|diag A|, floor)) delta = g for a stack of queries (Eq. 4.13).

    An axis that lies on a face of the search box and whose step points out of it is held
    on the face ([`psom._rules.held_axes`][]): the step is solved again without it.
    """
    delta = _damped_solve(A, g, lam, eye)
    held = held_axes(s, delta, lower, upper)
    again = np.flatnonzero(held.any(axis=1))
    if again.size:
        h = held[again]
        coupled = (h[:, :, None] | h[:, None, :]) & ~eye.astype(bool)
        A_free = np.where(coupled, 0.0, A[again])
        delta[again] = _damped_solve(A_free, np.where(h, 0.0, g[again]), lam[again], eye)
    return delta


def _damped_solve(A: np.ndarray, g: np.ndarray, lam: np.ndarray, eye: np.ndarray) -> np.ndarray:
    free = free_axes(A)
    if free.any():  # no step along a free axis (psom._rules.FREE_AXIS): decoupled, g_u = 0
        coupled = ~(free[:, :, None] | free[:, None, :]) | eye.astype(bool)
        A, g = np.where(coupled, A, 0.0), np.where(free, 0.0, g)
    diag = np.abs(np.diagonal(A, axis1=1, axis2=2))
    floor = DAMPING_FLOOR * diag.max(axis=1, keepdims=True)
    M = A + (lam[:, None] * np.maximum(diag, floor))[:, :, None] * eye
    try:
        return np.linalg.solve(M, g[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return np.einsum("buv,bv->bu", np.linalg.pinv(M), g)


def _derivatives(evaluator, s: np.ndarray,
                 full: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if full:
        return evaluator.value_jacobian_hessian(s)
    w, J = evaluator.value_and_jacobian(s)
    return w, J, None


def _normal_equations(J: np.ndarray, H: np.ndarray | None, r: np.ndarray,
                      p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient-side vector g = J^T P r and the (Gauss-Newton or full) Hessian A of E."""
    Jp = J * p[:, :, None]
    g = np.einsum("bkm,bk->bm", Jp, r)
    A = np.matmul(Jp.transpose(0, 2, 1), J)
    if H is not None:
        A -= np.einsum("bk,bkuv->buv", p * r, H)
    return A, g


# ---------------------------------------------------------------- Local-PSOM windows
class _Windows:
    """A LocalPSOM's search (Sect. 6.3) stated in NumPy: each query searched on a frozen
    window, the window re-selected at s* (the model's own rule, read through `basis_at`)
    and walked one node per round towards it, up to ``rounds`` searches per query."""

    def __init__(self, model):
        self.model = model
        self.width = np.array(model.subgrid)
        self.shape = np.array(model.shape)
        self.bases = [SlidingLagrangeBasis(a, w) for a, w in zip(model.nodes, model.subgrid)]
        self.strides = np.array([int(np.prod(model.shape[v + 1:])) for v in range(model.m)])
        local = np.stack(np.meshgrid(*[np.arange(w) for w in model.subgrid], indexing="ij"),
                         axis=-1).reshape(-1, model.m)
        self.offsets = local @ self.strides

    def selected(self, s):
        """The window start (B, m) that the model's selection rule gives each point: the
        first of the nodes `basis_at` names."""
        first = np.array([self.model.basis_at(point)[0][0] for point in s], dtype=np.intp)
        return np.stack(np.unravel_index(first, self.model.shape), axis=1)

    def centred(self, index):
        """Window starts (B, m) centred on the node multi-indices ``index``."""
        return np.clip(index - (self.width - 1) // 2, 0, self.shape - self.width)

    def box(self, starts):
        nodes = self.model.nodes
        lo = np.stack([a[starts[:, v]] for v, a in enumerate(nodes)], axis=1)
        hi = np.stack([a[starts[:, v] + w - 1] for v, (a, w) in enumerate(zip(nodes, self.width))],
                      axis=1)
        return lo, hi

    def contract(self, columns, s, starts, order):
        """(B, C, k): w and its derivatives up to ``order`` on the given windows."""
        B, m = s.shape
        combos = multi_indices(m, order)
        counts = np.array([[combo.count(v) for v in range(m)] for combo in combos])
        C = len(combos)
        U = None
        for v, basis in enumerate(self.bases):
            factor = basis(s[:, v], starts[:, v], order)[counts[:, v]]  # (C, B, n'_v)
            shape = (B, C) + (1,) * v + (basis.n,) + (1,) * (m - 1 - v)
            factor = factor.transpose(1, 0, 2).reshape(shape)
            U = factor if U is None else U * factor
        W = self.model.flat_weights[:, columns]
        Wb = W[(starts @ self.strides)[:, None] + self.offsets[None, :]]  # (B, n'^m, k)
        return np.matmul(U.reshape(B, C, self.offsets.size), Wb)

    def search(self, inputs, Xin, Pin, start, spans, lower, upper, opts, reference):
        model, m = self.model, self.model.m
        if start is None:
            best, _ = _nearest(model.flat_weights[:, inputs], Xin, Pin)
            index = np.stack(np.unravel_index(best, model.shape), axis=1)
            s = np.stack([a[index[:, v]] for v, a in enumerate(model.nodes)], axis=1)
            windows = self.centred(index)
        else:
            s = np.array(start, dtype=float)
            windows = self.selected(s)
        B = s.shape[0]
        rounds = max(model.shape) + 1  # the window walks at most across the grid
        # the window starts ride along as frozen coordinates: zero derivative, unit "span"
        lower2 = np.concatenate([lower, np.zeros(m)])
        upper2 = np.concatenate([upper, self.shape - self.width])
        spans2 = np.concatenate([spans, np.ones(m)])
        framed = _FrozenWindows(self, inputs)
        cost, its = np.empty(B), np.zeros(B, dtype=np.intp)
        conv = np.zeros(B, dtype=bool)
        active = np.arange(B)
        for _ in range(rounds):
            a = active
            s2 = np.concatenate([s[a], windows[a].astype(float)], axis=1)
            found = levenberg_marquardt(framed, Xin[a], Pin[a], s2, spans2, lower2, upper2,
                                        opts, reference)
            cost[a], conv[a] = found.cost, found.converged
            s[a], its[a] = found.s[:, :m], its[a] + found.iterations
            new = self.selected(s[a])
            moved = np.any(new != windows[a], axis=1)
            # one node per round towards s*, continuing from s* clipped into the new window
            idx = a[moved]
            windows[idx] += np.clip(new[moved] - windows[idx], -1, 1)
            s[idx] = np.clip(s[idx], *self.box(windows[idx]))
            active = idx
            if active.size == 0:
                break
        if model.selection != "centred":
            conv[active] = False  # an interval rule's window still moving never settled
        # one manifold: where the window still moved, the answer is model(s*) and its cost
        w = model(s)
        r = Xin[active] - w[active][:, inputs]
        cost[active] = 0.5 * np.sum(Pin[active] * r * r, axis=1)
        return s, w, cost, its, conv


class _FrozenWindows:
    """The evaluator the LM loop sees: s = (parameters, window starts), shape (B, 2m); the
    start columns have zero derivatives, so every step leaves them where they are."""

    def __init__(self, windows, columns):
        self.windows, self.columns, self.m = windows, np.asarray(columns), windows.model.m

    def _at(self, s2, order):
        starts = np.rint(s2[:, self.m:]).astype(np.intp)
        return self.windows.contract(self.columns, s2[:, :self.m], starts, order)

    def value(self, s2):
        return self._at(s2, 0)[:, 0, :]

    def value_and_jacobian(self, s2):
        out, m = self._at(s2, 1), self.m
        J2 = np.zeros((s2.shape[0], self.columns.size, 2 * m))
        J2[:, :, :m] = out[:, 1:, :].transpose(0, 2, 1)
        return out[:, 0, :], J2

    def value_jacobian_hessian(self, s2):
        out, m = self._at(s2, 2), self.m
        w, J2 = out[:, 0, :], np.zeros((s2.shape[0], self.columns.size, 2 * m))
        J2[:, :, :m] = out[:, 1:m + 1, :].transpose(0, 2, 1)
        H2 = np.zeros((s2.shape[0], self.columns.size, 2 * m, 2 * m))
        for c, combo in enumerate(multi_indices(m, 2)):
            if len(combo) == 2:
                u, v = combo
                H2[:, :, u, v] = H2[:, :, v, u] = out[:, c, :]
        return w, J2, H2
