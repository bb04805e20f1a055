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
(rho <= 1) and extrapolated one degree. The axes' contributions add in quadrature.
(Two choices were made on maps of other families than the tests' -- exp of quadratics,
rational bumps, tanh and log-cosh ridges -- by coverage there: the affine part removed,
0.78-0.89 -> 0.96 of errors within 2 sigma, and no tail sum beyond a_n, the same
coverage with 10 % narrower bars.) Everything but
omega is fixed by the weights, so it is tabulated once per weight set; a batch of
queries is m products over the nodes, array operations without a loop over queries.

Inverse answers (`answer_error`): the given components' model errors at s* move the
solution as the implicit function theorem says, ds = -(J^T P J)^+ J^T P dw over the given
rows; a completed component j then carries Var(w_j(s*)) + J_j Var(s*) J_j^T.
"""

from __future__ import annotations

import numpy as np

class TruncationTable:
    """Per axis: the nodes mapped to [-1, 1] and the amplitude a_n 2^(n-1) per component."""

    __slots__ = ("offset", "half", "t_nodes", "amplitude")

    def __init__(self, offset: np.ndarray, half: np.ndarray, t_nodes: list[np.ndarray],
                 amplitude: np.ndarray) -> None:
        self.offset, self.half, self.t_nodes, self.amplitude = offset, half, t_nodes, amplitude


def _chebyshev_coefficients(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Coefficients (n, ...) of the polynomial through (t_j, values[j, ...]) in T_0..T_(n-1)."""
    V = np.polynomial.chebyshev.chebvander(t, t.size - 1)
    flat = values.reshape(t.size, -1)
    return np.linalg.solve(V, flat).reshape(values.shape)


def truncation_table(nodes: tuple[np.ndarray, ...], weights: np.ndarray,
                     exact: tuple[int | None, ...]) -> TruncationTable:
    """The tables of `truncation_sigma` for a lattice of ``nodes`` and ``weights``
    (n_1, ..., n_m, d); the components ``exact`` (parameter components) get amplitude 0."""
    m, d = len(nodes), weights.shape[-1]
    amplitude = np.zeros((m, d))
    t_nodes, offset, half = [], np.empty(m), np.empty(m)
    # a coefficient below rounding of the component's scale counts as zero (floor of the logs)
    floor = 1e-15 * np.maximum(np.abs(weights.reshape(-1, d)).max(axis=0), 1e-300)
    # the affine part of the map is reproduced exactly by any lattice interpolant, so it
    # says nothing about the error; left in, a large linear trend (a near-identity map, a
    # kinematic chain's first-order term) would make a_1 dwarf a_2 .. a_(n-1) and the
    # coefficients look as if they decayed fast (measured: bars 2-3x too small)
    grid = np.stack(np.meshgrid(*nodes, indexing="ij"), axis=-1).reshape(-1, m)
    design = np.concatenate([np.ones((grid.shape[0], 1)), grid], axis=1)
    flat = weights.reshape(-1, d)
    beta = np.linalg.lstsq(design, flat, rcond=None)[0]
    nonaffine = (flat - design @ beta).reshape(weights.shape)
    for v, x in enumerate(nodes):
        n = x.size
        offset[v], half[v] = 0.5 * (x[0] + x[-1]), 0.5 * (x[-1] - x[0])
        t = (x - offset[v]) / half[v]
        t_nodes.append(t)
        a = _chebyshev_coefficients(t, np.moveaxis(nonaffine, v, 0))  # (n, ..., d)
        rms = np.sqrt(np.mean(a.reshape(n, -1, d) ** 2, axis=1))  # (n, d)
        if n >= 3:
            j = np.arange(1, n, dtype=float)
            logs = np.log(np.maximum(rms[1:], floor))
            jc = j - j.mean()
            slope = (jc[:, None] * (logs - logs.mean(axis=0))).sum(axis=0) / (jc ** 2).sum()
            # growing coefficients (an unresolved axis) are taken as not decaying: the
            # next one as large as the last one held, not extrapolated upwards
            rho = np.minimum(np.exp(slope), 1.0)
        else:  # two nodes: no decay to measure; a_2 is taken as large as a_1
            rho = np.ones(d)
        amplitude[v] = rms[n - 1] * rho * 2.0 ** (n - 1)
        amplitude[v] = np.where(rms[n - 1] > floor, amplitude[v], 0.0)
    for k in exact:
        if k is not None:
            amplitude[:, k] = 0.0
    return TruncationTable(offset, half, t_nodes, amplitude)


def truncation_sigma(table: TruncationTable, s: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """sigma (B, len(cols)) at parameter points s (B, m)."""
    var = np.zeros((s.shape[0], cols.size))
    amp = table.amplitude[:, cols]
    for v, tn in enumerate(table.t_nodes):  # m axes; each a (B, n) product
        t = (s[:, v] - table.offset[v]) / table.half[v]
        omega = np.abs(np.prod(t[:, None] - tn[None, :], axis=1))
        var += (omega[:, None] * amp[v][None, :]) ** 2
    return np.sqrt(var)


class WindowTable:
    """`TruncationTable`s of every window of a Local-PSOM, gathered per query."""

    __slots__ = ("offset", "half", "t_nodes", "amplitude")

    def __init__(self, offset: list[np.ndarray], half: list[np.ndarray],
                 t_nodes: list[np.ndarray], amplitude: np.ndarray) -> None:
        #: per axis v, indexed by the window start on v: (W_v,), (W_v,), (W_v, n'_v)
        self.offset, self.half, self.t_nodes = offset, half, t_nodes
        #: (W_1, ..., W_m, m, d)
        self.amplitude = amplitude


def window_table(nodes: tuple[np.ndarray, ...], weights: np.ndarray,
                 subgrid: tuple[int, ...], exact: tuple[int | None, ...]) -> WindowTable:
    """The truncation tables of every n'_1 x ... x n'_m window of the lattice.

    Built once per weight set with one `truncation_table` per window (a loop over the
    windows, not over queries: a 10^3 lattice with 3^3 windows takes 512 small tables);
    the queries then gather their window's row (`window_sigma`)."""
    import itertools

    m, d = len(nodes), weights.shape[-1]
    counts = [a.size - w + 1 for a, w in zip(nodes, subgrid)]
    amplitude = np.zeros((*counts, m, d))
    offset, half, t_nodes = [], [], []
    for v, (a, w) in enumerate(zip(nodes, subgrid)):
        starts = np.arange(counts[v])
        window = a[starts[:, None] + np.arange(w)[None, :]]  # (W_v, n'_v)
        offset.append(0.5 * (window[:, 0] + window[:, -1]))
        half.append(0.5 * (window[:, -1] - window[:, 0]))
        t_nodes.append((window - offset[v][:, None]) / half[v][:, None])
    for p in itertools.product(*(range(c) for c in counts)):
        sub = tuple(a[q:q + w] for a, q, w in zip(nodes, p, subgrid))
        block = weights[tuple(slice(q, q + w) for q, w in zip(p, subgrid))]
        amplitude[p] = truncation_table(sub, block, exact).amplitude
    return WindowTable(offset, half, t_nodes, amplitude)


def window_sigma(table: WindowTable, s: np.ndarray, starts: np.ndarray,
                 cols: np.ndarray) -> np.ndarray:
    """sigma (B, len(cols)) at s (B, m) on the windows with the given starts (B, m)."""
    amp = table.amplitude[tuple(starts.T)][:, :, cols]  # (B, m, k)
    var = np.zeros((s.shape[0], cols.size))
    for v in range(s.shape[1]):  # m axes; each a (B, n'_v) product
        j = starts[:, v]
        t = (s[:, v] - table.offset[v][j]) / table.half[v][j]
        omega = np.abs(np.prod(t[:, None] - table.t_nodes[v][j], axis=1))
        var += (omega[:, None] * amp[:, v, :]) ** 2
    return np.sqrt(var)


def answer_error(sigma: np.ndarray, J: np.ndarray, P: np.ndarray) -> np.ndarray:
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
    # every query at once: a pseudo-inverse of each (m, m) A from its eigenpairs
    w, Q = np.linalg.eigh(A)  # (B, m), (B, m, m)
    big = w > 1e-12 * np.maximum(w.max(axis=1), 1e-300)[:, None]
    inverse_w = np.where(big, 1.0 / np.where(big, w, 1.0), 0.0)
    Ainv = (Q * inverse_w[:, None, :]) @ np.transpose(Q, (0, 2, 1))
    G = Ainv @ JtP  # (B, m, d): ds per given dw
    cov_s = (G * (sigma ** 2)[:, None, :]) @ np.transpose(G, (0, 2, 1))
    var = sigma ** 2 + np.einsum("bjm,bmn,bjn->bj", J, cov_s, J)
    e = np.sqrt(np.maximum(var, 0.0))
    # free directions (the columns of Q that are not big): components that move along
    # them have no error estimate
    free = Q * (~big)[:, None, :]
    scale = np.abs(J).max(axis=(1, 2)) + 1e-300
    moves = np.abs(J @ free).max(axis=2) > 1e-9 * scale[:, None]
    e = np.where(moves, np.nan, e)
    return np.where(given, 0.0, e)
