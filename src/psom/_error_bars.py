"""Error bars: one standard deviation of w(s) per component, forward and for inverse answers.

Lattice PSOMs (`truncation_table`, `truncation_sigma`). Along axis v the manifold is the
polynomial that interpolates the n nodes, and the interpolation error of a smooth f is
dominated by the first Chebyshev term the n nodes cannot hold: with t in [-1, 1] over the
node box and f = sum_j a_j T_j(t),

    f(t) - p(t) ~ a_n (T_n(t) - I_n T_n(t)) = a_n 2^(n-1) omega(t),  omega(t) = prod_j (t - t_j),

for any node set (T_n - I_n T_n is 2^(n-1) times the monic node polynomial, since I_n
reproduces every lower degree). omega is zero at the nodes and grows between them and
beyond the box, which is where interpolation error lives. The unknown a_n is predicted
from the decay of the coefficients the lattice does hold: per axis and component, the
root mean square over the other axes' nodes of the interpolant's Chebyshev coefficients
a_1 .. a_(n-1) of the map less its least-squares affine part over the nodes (a_0 is the
mean, and the affine part is interpolated exactly: neither says anything about the error)
is fitted by a geometric decay a_j ~ A rho^j in the least-squares sense on log |a_j|
(rho <= 1) and extrapolated one degree. That amplitude is spread over the other axes as
the lines of nodes along v carry it: each line's own coefficients of degree >= 2 give its
share (root mean square 1 over the lines), interpolated multilinearly between the nodes,
so sigma grows where the map's error along v does (a kinematic chain's error along one
joint grows with the reach another sets). The axes' contributions add in quadrature.
(Two choices were made on maps of other families than the tests' -- exp of quadratics,
rational bumps, tanh and log-cosh ridges -- by coverage there: the affine part removed,
0.78-0.89 -> 0.96 of errors within 2 sigma, and no tail sum beyond a_n, the same
coverage with 10 % narrower bars.) The spread was
chosen on other maps again (benchmarks/design_calibration.py), where it lowered the median
sigma / |error| at the same or higher coverage. Everything but omega and the
interpolation is fixed by the weights, so it is tabulated once per weight set (all the
windows of a Local-PSOM at once); a batch of queries is m products over the nodes and
2^(m-1) gathers per axis, array operations without a loop over queries.

Inverse answers (`answer_error`): the given components' model errors at s* move the
solution as the implicit function theorem says, ds = -(J^T P J)^+ J^T P dw over the given
rows; a completed component j then carries Var(w_j(s*)) + J_j Var(s*) J_j^T.
"""

from __future__ import annotations

import numpy as np

class TruncationTable:
    """Per axis: the nodes mapped to [-1, 1] and the amplitude a_n 2^(n-1) per component
    (m, d); ``windows`` the same as the `WindowTable` of one window (with the amplitude's
    shape over the other axes), which `truncation_sigma` evaluates."""

    __slots__ = ("offset", "half", "t_nodes", "amplitude", "windows")

    def __init__(self, offset: np.ndarray, half: np.ndarray, t_nodes: list[np.ndarray],
                 amplitude: np.ndarray, windows: WindowTable) -> None:
        self.offset, self.half, self.t_nodes, self.amplitude = offset, half, t_nodes, amplitude
        self.windows = windows


def _node_maps(nodes: np.ndarray) -> tuple[np.ndarray, ...]:
    """For node sets (W, n) (the windows of a Local-PSOM along one axis; a lattice: W = 1):
    offset (W,), half width (W,), the nodes on [-1, 1] (W, n) and the inverse
    Chebyshev-Vandermonde matrices (W, n, n), values at the nodes to coefficients."""
    offset = 0.5 * (nodes[:, 0] + nodes[:, -1])
    half = 0.5 * (nodes[:, -1] - nodes[:, 0])
    t = (nodes - offset[:, None]) / half[:, None]
    vander = np.polynomial.chebyshev.chebvander(t, nodes.shape[1] - 1)  # (W, n, n)
    return offset, half, t, np.linalg.inv(vander)


def _amplitudes(nodes: list[np.ndarray], inverse: list[np.ndarray],
                values: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """The amplitudes a_n 2^(n-1) (W_1, ..., W_m, m, d) of every window and component, and
    per axis v their shape over the other axes' nodes (W_1, ..., W_m, n_u (u != v) ..., d),
    root mean square 1 over those nodes.

    ``values`` (W_1, ..., W_m, n_1, ..., n_m, d): each window's node values (a lattice: one
    window); ``nodes[v]`` (W_v, n_v) the windows' nodes on axis v and ``inverse[v]``
    (W_v, n_v, n_v) their inverse Vandermonde matrices. Array operations over all windows
    and components at once: the loops run over the m axes.
    """
    m = len(nodes)
    W, ns, d = values.shape[:m], values.shape[m:2 * m], values.shape[-1]
    N = int(np.prod(ns))
    flat = values.reshape(W + (N, d))
    # a coefficient below rounding of the window's component scale counts as zero (floor
    # of the logs)
    floor = 1e-15 * np.maximum(np.abs(flat).max(axis=-2), 1e-300)  # (W.., d)
    # the affine part of the map is reproduced exactly by any lattice interpolant, so it
    # says nothing about the error; left in, a large linear trend (a near-identity map, a
    # kinematic chain's first-order term) would make a_1 dwarf a_2 .. a_(n-1) and the
    # coefficients look as if they decayed fast (measured: bars 2-3x too small). Removed
    # by least squares over each window's nodes: one batched pseudo-inverse
    design = np.ones(W + ns + (m + 1,))
    for v in range(m):
        shape = [1] * (2 * m)
        shape[v], shape[m + v] = W[v], ns[v]
        design[..., v + 1] = nodes[v].reshape(shape)
    design = design.reshape(W + (N, m + 1))
    beta = np.linalg.pinv(design) @ flat  # (W.., m + 1, d)
    nonaffine = (flat - design @ beta).reshape(values.shape)
    amplitude = np.zeros(W + (m, d))
    shapes = []
    for v in range(m):
        n = ns[v]
        # the Chebyshev coefficients along v of every line of nodes, (W_v, ..., n_v) last
        x = np.moveaxis(nonaffine, (v, m + v), (0, 2 * m))
        a = np.einsum("w...j,wkj->w...k", x, inverse[v])
        a = np.moveaxis(a, (0, 2 * m), (v, 2 * m))  # (W.., other n's.., d, n_v)
        others = tuple(range(m, 2 * m - 1))
        rms = np.sqrt(np.mean(a * a, axis=others))  # (W.., d, n)
        if n >= 3:
            j = np.arange(1, n, dtype=float)
            logs = np.log(np.maximum(rms[..., 1:], floor[..., None]))
            jc = j - j.mean()
            slope = ((logs - logs.mean(axis=-1, keepdims=True)) @ jc) / (jc ** 2).sum()
            # growing coefficients (an unresolved axis) are taken as not decaying: the
            # next one as large as the last one held, not extrapolated upwards
            rho = np.minimum(np.exp(slope), 1.0)
        else:  # two nodes: no decay to measure; a_2 is taken as large as a_1
            rho = np.ones(rms.shape[:-1])
        last = rms[..., n - 1]
        amplitude[..., v, :] = np.where(last > floor, last * rho * 2.0 ** (n - 1), 0.0)
        # Where along the other axes the error lives: the next coefficient of each line of
        # nodes along v, from that line's own coefficients of degree >= 2 (their envelope
        # carried to degree n - 1 at the axis' rate, so that one vanishing coefficient does
        # not zero a line), relative to their root mean square over the lines. The
        # amplitude above stays the pooled estimate; this distributes it over the other
        # axes (a kinematic chain's error along one joint grows with the arm's reach along
        # another). Measured on the design maps (benchmarks/design_calibration.py): the
        # median sigma / |error| 2.06-4.29 -> 1.91-3.36 at the same or higher coverage.
        j = np.arange(2, n)
        if j.size:
            decay = rho[(slice(None),) * len(W) + (None,) * (m - 1) + (slice(None), None)]
            env = (np.abs(a[..., 2:]) * decay ** (n - 1 - j)).max(axis=-1)  # (W.., others.., d)
            norm = np.sqrt(np.mean(env * env, axis=others, keepdims=True))
            spread = np.where(norm > 0, env / np.where(norm > 0, norm, 1.0), 1.0)
        else:  # two nodes: no coefficient beyond the affine part; evenly
            spread = np.ones(a.shape[:-1])
        shapes.append(spread)
    return amplitude, shapes


def truncation_table(nodes: tuple[np.ndarray, ...], weights: np.ndarray,
                     exact: tuple[int | None, ...]) -> TruncationTable:
    """The tables of `truncation_sigma` for a lattice of ``nodes`` and ``weights``
    (n_1, ..., n_m, d); the components ``exact`` (parameter components) get amplitude 0."""
    m = len(nodes)
    windows = window_table(tuple(np.asarray(x, dtype=float) for x in nodes), weights,
                           tuple(np.size(x) for x in nodes), exact)  # one window
    return TruncationTable(np.array([o[0] for o in windows.offset]),
                           np.array([h[0] for h in windows.half]),
                           [t[0] for t in windows.t_nodes], windows.amplitude[(0,) * m],
                           windows)


def truncation_sigma(table: TruncationTable, s: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """sigma (B, len(cols)) at parameter points s (B, m)."""
    return window_sigma(table.windows, s, np.zeros(s.shape, dtype=np.intp), cols)


class WindowTable:
    """`TruncationTable`s of every window of a Local-PSOM, gathered per query."""

    __slots__ = ("offset", "half", "t_nodes", "amplitude", "shapes")

    def __init__(self, offset: list[np.ndarray], half: list[np.ndarray],
                 t_nodes: list[np.ndarray], amplitude: np.ndarray,
                 shapes: list[np.ndarray]) -> None:
        #: per axis v, indexed by the window start on v: (W_v,), (W_v,), (W_v, n'_v)
        self.offset, self.half, self.t_nodes = offset, half, t_nodes
        #: (W_1, ..., W_m, m, d)
        self.amplitude = amplitude
        #: per axis v: the amplitude's shape over the other axes' nodes
        #: (W_1, ..., W_m, n'_u (u != v) ..., d), interpolated multilinearly
        self.shapes = shapes


def window_table(nodes: tuple[np.ndarray, ...], weights: np.ndarray,
                 subgrid: tuple[int, ...], exact: tuple[int | None, ...]) -> WindowTable:
    """The truncation tables of every n'_1 x ... x n'_m window of the lattice.

    Built once per weight set for all windows at once (`_amplitudes` on the stacked
    windows: array operations, no loop over windows or queries; the same numbers as one
    `truncation_table` per window); the queries then gather their window's row
    (`window_sigma`)."""
    m = len(nodes)
    counts = [a.size - w + 1 for a, w in zip(nodes, subgrid)]
    windows, offset, half, t_nodes, inverse = [], [], [], [], []
    for v, (a, w) in enumerate(zip(nodes, subgrid)):
        window = np.asarray(a, dtype=float)[np.arange(counts[v])[:, None] + np.arange(w)]
        o, h, t, inv = _node_maps(window)  # (W_v,), (W_v,), (W_v, n'_v), (W_v, n'_v, n'_v)
        windows.append(window)
        offset.append(o)
        half.append(h)
        t_nodes.append(t)
        inverse.append(inv)
    # (W_1, ..., W_m, n'_1, ..., n'_m, d): every window's node values (a strided view)
    values = np.lib.stride_tricks.sliding_window_view(weights, tuple(subgrid),
                                                      axis=tuple(range(m)))
    values = np.moveaxis(values, m, -1)
    amplitude, shapes = _amplitudes(windows, inverse, values)
    for k in exact:
        if k is not None:
            amplitude[..., k] = 0.0
    return WindowTable(offset, half, t_nodes, amplitude, shapes)


def window_sigma(table: WindowTable, s: np.ndarray, starts: np.ndarray,
                 cols: np.ndarray) -> np.ndarray:
    """sigma (B, len(cols)) at s (B, m) on the windows with the given starts (B, m).

    Per axis v: |omega_v(t_v)| times the amplitude times its shape at the other axes'
    coordinates (multilinear between the window's nodes, constant beyond them); the axes
    add in quadrature. Array operations over the queries: the loops run over the m axes
    and the 2^(m-1) corners of a cell."""
    import itertools

    B, m = s.shape
    amp = table.amplitude[tuple(starts.T)][:, :, cols]  # (B, m, k)
    t, tn, cell, frac = [], [], [], []
    for v in range(m):
        j = starts[:, v]
        tv = (s[:, v] - table.offset[v][j]) / table.half[v][j]
        nodes = table.t_nodes[v][j]  # (B, n'_v), increasing
        n = nodes.shape[1]
        clamped = np.clip(tv, nodes[:, 0], nodes[:, -1])
        i = np.clip((nodes < clamped[:, None]).sum(axis=1) - 1, 0, n - 2)
        lo = np.take_along_axis(nodes, i[:, None], 1)[:, 0]
        hi = np.take_along_axis(nodes, i[:, None] + 1, 1)[:, 0]
        t.append(tv)
        tn.append(nodes)
        cell.append(i)
        frac.append((clamped - lo) / (hi - lo))
    var = np.zeros((B, cols.size))
    window = tuple(starts.T)
    for v in range(m):
        omega = np.abs(np.prod(t[v][:, None] - tn[v], axis=1))
        others = [u for u in range(m) if u != v]
        shape = np.zeros((B, cols.size))
        for corner in itertools.product((0, 1), repeat=len(others)):
            weight = np.ones(B)
            index = []
            for u, c in zip(others, corner):
                weight = weight * (frac[u] if c else 1.0 - frac[u])
                index.append(cell[u] + c)
            shape += weight[:, None] * table.shapes[v][window + tuple(index)][:, cols]
        var += (omega[:, None] * amp[:, v, :] * shape) ** 2
    return np.sqrt(var)


def _pseudo_inverse(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For symmetric positive semi-definite A (B, m, m): the pseudo-inverse (B, m, m) and
    the free directions (B, m, m: the eigenvectors of the eigenvalues at most 1e-12 of the
    largest as columns, zero columns elsewhere), every query at once.

    The rows that are well conditioned (Frobenius condition below 1e12, which bounds the
    2-norm one, so none of their eigenvalues is that small) take the batched inverse; the
    rest the eigendecomposition (25x slower per matrix measured: 0.4 against 9.5 us at
    m = 3), so a batch pays it only where a parameter is undetermined."""
    B = A.shape[0]
    Ainv = np.zeros_like(A)
    free = np.zeros_like(A)
    ok = np.zeros(B, dtype=bool)
    try:
        inverse = np.linalg.inv(A)
        with np.errstate(over="ignore", invalid="ignore"):
            condition = np.linalg.norm(A, axis=(1, 2)) * np.linalg.norm(inverse, axis=(1, 2))
        ok = np.isfinite(condition) & (condition < 1e12)
        Ainv[ok] = inverse[ok]
    except np.linalg.LinAlgError:  # an exactly singular A in the batch: all by eigenpairs
        pass
    rest = np.flatnonzero(~ok)
    if rest.size:
        w, Q = np.linalg.eigh(A[rest])  # (R, m), (R, m, m)
        big = w > 1e-12 * np.maximum(w.max(axis=1), 1e-300)[:, None]
        inverse_w = np.where(big, 1.0 / np.where(big, w, 1.0), 0.0)
        Ainv[rest] = (Q * inverse_w[:, None, :]) @ np.transpose(Q, (0, 2, 1))
        free[rest] = Q * (~big)[:, None, :]
    return Ainv, free


def answer_error(sigma: np.ndarray, J: np.ndarray, P: np.ndarray) -> np.ndarray:
    """`propagate` (the statement below), every query in one compiled call
    (psom::answer_error) but those whose J^T P J is singular or ill-conditioned, which
    `propagate` takes (its pseudo-inverse and the NaN of what a free direction moves).
    The same numbers as `propagate` alone to rounding (carried through (J^T P J)^-1)."""
    from . import _core

    B, d, m = J.shape
    e = np.empty((B, d))
    ok = np.zeros(B, dtype=np.bool_)
    # J is usually the transposed view of the core's Jt (B, m, d): no copy
    Jt = np.ascontiguousarray(np.transpose(J, (0, 2, 1)), dtype=float).reshape(B, m * d)
    _core.answer_error(np.ascontiguousarray(sigma, dtype=float), Jt,
                       np.ascontiguousarray(P, dtype=float), m, e, ok)
    rest = np.flatnonzero(~ok)
    if rest.size:
        e[rest] = propagate(sigma[rest], J[rest], P[rest])
    return e


def propagate(sigma: np.ndarray, J: np.ndarray, P: np.ndarray) -> np.ndarray:
    """One standard deviation per component of each answer x (B, d), from the model's
    forward sigma (B, d) and Jacobian J (B, d, m) at the answers' s* and the metric P (B, d).

    The given components (weight > 0) are as given: 0. A completed component j at s*
    moves with the model's own error there, sigma_j(s*), and with s*: the given
    components' model errors move s* as the implicit function theorem says,
    ds = -(J^T P J)^+ J^T P dw over the given rows, so Var(s*) = G diag(sigma_g^2) G^T
    with G = (J^T P J)^+ J^T P, and var_j = sigma_j^2 + J_j Var(s*) J_j^T (the components'
    errors independent, as the model treats them). A parameter that the given
    components leave undetermined (a free axis of J^T P J) leaves the answer without an
    error estimate: NaN in the components that depend on it.
    """
    given = P > 0
    Pg = np.where(given, P, 0.0)
    JtP = np.transpose(J, (0, 2, 1)) * Pg[:, None, :]  # (B, m, d)
    A = JtP @ J  # (B, m, m)
    Ainv, free = _pseudo_inverse(A)
    G = Ainv @ JtP  # (B, m, d): ds per given dw
    cov_s = (G * (sigma ** 2)[:, None, :]) @ np.transpose(G, (0, 2, 1))
    var = sigma ** 2 + np.einsum("bjm,bmn,bjn->bj", J, cov_s, J)
    e = np.sqrt(np.maximum(var, 0.0))
    # components that move along a free direction have no error estimate
    scale = np.abs(J).reshape(J.shape[0], -1).max(axis=1) + 1e-300
    moves = np.abs(J @ free).max(axis=2) > 1e-9 * scale[:, None]
    e = np.where(moves, np.nan, e)
    return np.where(given, 0.0, e)
