"""A kernel manifold: w(s) = sum_i c_i k(s, s_i) + a polynomial of degree <= 1 (beyond the book).

A lattice PSOM interpolates its nodes with a tensor product of Lagrange polynomials. From
the same samples, on a lattice or scattered, a radial-basis (kernel) expansion whose shape
is chosen from the data is often more accurate. [`KernelPSOM`][psom.KernelPSOM] fits

    w(s) = sum_i c_i phi(r_i(s)) + b_0 + sum_v b_v t_v,   r_i(s)^2 = sum_v ((s_v - s_iv) / l_v)^2

to samples (s_i, w_i), with t_v = (s_v - o_v) / h_v the parameter scaled to [-1, 1] over
the samples' box, and solves the saddle system

    [K + lambda I   P] [c]   [W]
    [P^T            0] [b] = [0]

(K_ij = phi(r_i(s_j)), P the monomials at the samples). The radial family (Gaussian,
Matern 3/2 and 5/2, cubic and thin-plate polyharmonic), the per-axis length scales l and
optionally the nugget lambda are chosen by the model: by the closed-form leave-one-out
error of Rippa (1999), e_i = c_i / (A^-1)_ii for the saddle matrix A, or by the restricted
Gaussian-process likelihood (positive definite families).

The model answers like a PSOM: `complete`, `mapping`, restarts, `solutions`, bounds,
metric, status and residual all run through the same compiled search (the C++
``psom::KernelEvaluator`` of ``cpp/include/psom/kernel.hpp`` is another
``psom::Evaluator``). Its domain is the samples' box, so an answer beyond it is
``EXTRAPOLATED``, never ``MATCHED``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from . import _core
from . import _validation as check
from ._compiled import PreparedCompletion
from .errors import NonFiniteError, OptionError, PSOMError, ShapeError
from ._manifold import PSOM, check_domain, sample_function
from ._search import Completion, SearchOptions, searched_components

__all__ = ["FAMILIES", "KernelPSOM", "KernelChoice", "suggest"]

#: The radial families by name, with their codes in psom::KernelFamily.
FAMILIES = {"gaussian": 0, "matern32": 1, "matern52": 2, "cubic": 3, "thin_plate": 4}
#: Positive definite families (a Gaussian-process covariance); the others are
#: conditionally positive definite of order 2 and need the linear polynomial.
POSITIVE_DEFINITE = ("gaussian", "matern32", "matern52")
#: Length scales tried for the positive definite families, in units of the mean sample
#: spacing per axis.
_SCALE_GRID = np.geomspace(0.5, 24.0, 12)
#: Longest isotropic length scale tried for a positive definite family, in widths of the
#: samples' box. Towards the flat limit the interpolant's coefficients grow and cancel at
#: the samples, and the leave-one-out error can stay small while the expansion strays
#: between them; the per-axis sweeps below went there (measured: a 3^3 grid of an arm map,
#: one axis swept to 7.6 box widths: LOO 2 mm, 290 mm RMS between the samples; with the
#: sweep limit: 6.9 mm).
_MAX_SCALE = 8.0
#: ... and for the per-axis sweeps: no axis longer than the isotropic choice or one box
#: width, whichever is longer (see the measurement above).
_SWEEP_SCALE = 1.0
#: Per-axis factors of the anisotropy sweeps.
_AXIS_FACTORS = (0.5, 0.7, 1.4, 2.0)
#: The likelihood's check against its flat limit: where an axis's length scale comes out
#: longer than `_SWEEP_SCALE` box widths, the likelihood is fitted again with every scale
#: bounded by that, and the two are scored by a two-fold cross-validation (the block form of
#: Rippa's formula on seeded random halves of the samples); the bounded fit replaces the
#: free one only if its error is below `_CHECK_MARGIN` times the free one's. The likelihood
#: of a deterministic map sampled at few levels per axis can keep growing towards the
#: flat limit, where the expansion strays between the samples while every leave-one-out
#: residual stays small (measured: Puma 3^6 inverse, free scales 0.7-6.4 box widths,
#: leave-one-out error 1.1e-4, forward error between the samples 3.6e-2 of the spread,
#: median inverse error 15.7 mm; bounded: 1.1e-2 and 5.8 mm; the leave-one-out error
#: ranked the free fit first, the two-fold one the bounded). Halves, not single samples:
#: a held-out half leaves gaps of the size the answers between the samples have to bridge.
_CHECK_MARGIN = 0.95
#: The check scores on all samples up to this count (one N-square factorisation per
#: candidate), above it on the likelihood's selection subset.
_CHECK_MAX = 1500
#: Nuggets tried by noise="auto", relative to phi(0) (positive definite) or mean |K|.
_NOISE_GRID = (0.0, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1)
#: Relative jitter on the diagonal of a positive definite kernel matrix: a Gaussian with a
#: long length scale is numerically singular (its eigenvalues fall below rounding).
_JITTER = 1e-12
#: Largest residual of the solved system on the samples, relative to each component's
#: spread, for a choice to count as solvable.
_SOLVE_TOL = 1e-7
#: Largest cancellation sum_i |c_i phi_i| / spread of an expansion (1e10 * 2.2e-16: a few
#: 1e-6 of the spread lost to rounding at most).
_GROWTH_MAX = 1e10


def _radial(family: str, r2: np.ndarray) -> np.ndarray:
    """phi(r) from r^2 (psom::kernel_radial; the same formulas)."""
    if family == "gaussian":
        return np.exp(-0.5 * r2)
    if family == "matern32":
        a = np.sqrt(3.0 * r2)
        return (1.0 + a) * np.exp(-a)
    if family == "matern52":
        a = np.sqrt(5.0 * r2)
        return (1.0 + a + (5.0 / 3.0) * r2) * np.exp(-a)
    if family == "cubic":
        return r2 * np.sqrt(r2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r2 > 0, 0.5 * r2 * np.log(np.where(r2 > 0, r2, 1.0)), 0.0)


def _sq_dist(A: np.ndarray, B: np.ndarray, inv_l: np.ndarray) -> np.ndarray:
    """Squared scaled distances (len(A), len(B)), never negative."""
    a, b = A * inv_l, B * inv_l
    r2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.maximum(r2, 0.0)


@dataclass(frozen=True)
class KernelChoice:
    """The kernel a `KernelPSOM` chose, and why.

    Attributes
    ----------
    family : str
        One of `FAMILIES`.
    scales : tuple of float
        Length scale per axis, in parameter units.
    noise : float
        The nugget lambda added to the kernel matrix's diagonal (0: interpolation).
    degree : int
        Degree of the polynomial part (0: a constant, 1: linear).
    criterion : str
        "loo" or "likelihood": how the choice was made ("given" if nothing was chosen).
    score : float
        The leave-one-out RMS error relative to each component's spread, averaged over the
        fitted components (for any criterion: comparable between models).
    reason : str
        Under the likelihood: the outcome of its check against the flat limit (see
        `KernelPSOM`), "" where none ran.
    """

    family: str
    scales: tuple[float, ...]
    noise: float
    degree: int
    criterion: str
    score: float
    reason: str = ""


class _Solved:
    """One solve of the saddle system with everything derived from it."""

    def __init__(self, family: str, U: np.ndarray, Y: np.ndarray, inv_l: np.ndarray,
                 noise: float, degree: int) -> None:
        N, m = U.shape
        K = _radial(family, _sq_dist(U, U, inv_l))
        positive = family in POSITIVE_DEFINITE
        diag = 1.0 if positive else max(float(np.abs(K).mean()), 1e-300)
        K[np.diag_indices(N)] += (noise + (_JITTER if positive else 0.0)) * diag
        P = _monomials(U, degree)
        q = P.shape[1]
        A = np.zeros((N + q, N + q))
        A[:N, :N], A[:N, N:], A[N:, :N] = K, P, P.T
        self.ok = False
        try:
            with np.errstate(all="ignore"):
                lu = scipy.linalg.lu_factor(A, check_finite=False)
                Ainv = scipy.linalg.lu_solve(lu, np.eye(N + q), check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return
        Ainv = 0.5 * (Ainv + Ainv.T)
        rhs = np.zeros((N + q, Y.shape[1]))
        rhs[:N] = Y
        coef = scipy.linalg.lu_solve(lu, rhs, check_finite=False)
        dA = np.diag(Ainv)[:N]
        if not (np.all(np.isfinite(coef)) and np.all(dA > 0)):
            return
        # a system too ill-conditioned to reproduce its own right-hand side (a Gaussian
        # with a long length scale) is not a model: its expansion cancels in rounding
        spread = Y.std(axis=0)
        spread = np.where(spread > 0, spread, 1.0)
        if np.max(np.abs(A @ coef - rhs)[:N] / spread) > _SOLVE_TOL:
            return
        # nor is one whose expansion cancels: sum_i |c_i phi_i| far above the values loses
        # that factor of digits in any evaluation order (the residual above, computed in
        # the solver's own order, does not show it)
        growth = (np.abs(A[:N]) @ np.abs(coef)) / spread
        if float(growth.max()) > _GROWTH_MAX:
            return
        self.ok = True
        self.Ainv, self.coef, self.q = Ainv, coef, q
        #: leave-one-out residuals (N, k) and their predictive variances' factor 1 / (A^-1)_ii
        self.loo = coef[:N] / dA[:, None]
        self.loo_var = 1.0 / dA
        self.score = float(np.mean(np.sqrt(np.mean(self.loo ** 2, axis=0)) / spread))
        if not math.isfinite(self.score):
            self.ok = False
            return
        # the process variance per component, calibrated on the leave-one-out residuals:
        # E[e_i^2] = sigma^2 / (A^-1)_ii for a Gaussian process, so its mean ratio is sigma^2
        z2 = self.loo ** 2 * dA[:, None]
        self.sigma2 = np.mean(z2, axis=0)
        self.K_diag = diag
        #: phi(0) as the kernel matrix holds it (without the nugget: the variance of the
        #: noise-free manifold)
        self.k0 = float(_radial(family, np.zeros(1))[0])
        self.family, self.U, self.inv_l, self.degree = family, U, inv_l, degree
        self.lu = lu
        self.chol: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if positive:
            # the variance from triangular solves (k0 - |L^-1 k|^2 plus the polynomial's
            # term), not from the explicit inverse: k0 - v^T A^-1 v cancels to rounding
            # noise times cond(A) for a long Gaussian, the triangular form to about its root
            try:
                L = scipy.linalg.cholesky(K, lower=True, check_finite=False)
                Bm = scipy.linalg.solve_triangular(L, P, lower=True, check_finite=False)
                R = np.asarray(np.linalg.qr(Bm, mode="r")) if q else np.zeros((0, 0))
                self.chol = (L, Bm, R)
            except (np.linalg.LinAlgError, ValueError):
                self.chol = None

    def unit_variance(self, V: np.ndarray) -> np.ndarray:
        """The posterior variance over sigma^2 at unit-box points V (B, m): phi(0) minus
        v^T A^-1 v with v = [phi(r_i), p(V)] (the kriging variance; for the polyharmonic
        families the power function). Never negative (rounding can make it so near a
        sample). Chunked: B x (N + q) doubles at a time at most ~ 2^22."""
        out = np.empty(V.shape[0])
        step = max(1, (1 << 22) // (self.Ainv.shape[0]))
        for lo in range(0, V.shape[0], step):
            Vb = V[lo:lo + step]
            k = _radial(self.family, _sq_dist(Vb, self.U, self.inv_l))
            p = _monomials(Vb, self.degree)
            if self.chol is not None:
                L, Bm, R = self.chol
                a = scipy.linalg.solve_triangular(L, k.T, lower=True, check_finite=False)
                var = self.k0 - np.einsum("ib,ib->b", a, a)
                if R.size:
                    c = scipy.linalg.solve_triangular(R, (p - (Bm.T @ a).T).T, trans="T",
                                                      check_finite=False)
                    var = var + np.einsum("ib,ib->b", c, c)
            else:
                v = np.concatenate([k, p], axis=1)
                z = scipy.linalg.lu_solve(self.lu, v.T, check_finite=False)
                var = self.k0 - np.einsum("ib,ib->b", v.T, z)
            out[lo:lo + step] = var
        return np.maximum(out, 0.0)


def _monomials(U: np.ndarray, degree: int) -> np.ndarray:
    """The polynomial block: 1 and (for degree 1) t_v = 2 u_v - 1 (u in the unit box)."""
    if degree < 0:
        return np.zeros((U.shape[0], 0))
    cols = [np.ones((U.shape[0], 1))]
    if degree >= 1:
        cols.append(2.0 * U - 1.0)
    return np.concatenate(cols, axis=1)


def _restricted_nll(family: str, U: np.ndarray, Y: np.ndarray, inv_l: np.ndarray,
                    noise: float, degree: int) -> float:
    """Restricted negative log likelihood of a Gaussian process with a polynomial mean,
    the process variance profiled out per component (summed over components)."""
    N = U.shape[0]
    K = _radial(family, _sq_dist(U, U, inv_l))
    K[np.diag_indices(N)] += noise + _JITTER
    try:
        L = scipy.linalg.cholesky(K, lower=True, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return math.inf
    P = _monomials(U, degree)
    q = P.shape[1]
    Ki = scipy.linalg.cho_solve((L, True), np.concatenate([Y, P], axis=1), check_finite=False)
    KiY, KiP = Ki[:, :Y.shape[1]], Ki[:, Y.shape[1]:]
    G = P.T @ KiP
    try:
        Lg = scipy.linalg.cholesky(G, lower=True, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return math.inf
    beta = scipy.linalg.cho_solve((Lg, True), P.T @ KiY, check_finite=False)
    quad = np.sum(Y * (KiY - KiP @ beta), axis=0)  # y^T Pi y per component
    dof = N - q
    if dof <= 0 or np.any(quad <= 0):
        return math.inf
    logdet = 2.0 * np.log(np.diag(L)).sum() + 2.0 * np.log(np.diag(Lg)).sum()
    return float(np.sum(0.5 * dof * np.log(quad / dof)) + 0.5 * Y.shape[1] * logdet)


def _radial_slope(family: str, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi(r) and d phi / d(r^2) from r^2, for the positive definite families (their
    slopes are finite at r = 0, unlike d phi / dr's chain factor)."""
    if family == "gaussian":
        e = np.exp(-0.5 * r2)
        return e, -0.5 * e
    if family == "matern32":
        a = np.sqrt(3.0 * r2)
        e = np.exp(-a)
        return (1.0 + a) * e, -1.5 * e
    a = np.sqrt(5.0 * r2)
    e = np.exp(-a)
    return (1.0 + a + (5.0 / 3.0) * r2) * e, -(5.0 / 6.0) * (1.0 + a) * e


def _single_threaded_blas_below(N: int) -> Any:
    """One BLAS thread for matrices of at most 1000 rows: the likelihood fit factors
    hundreds of them, where threads cost more than they give (measured on a loaded 2-core
    machine: 27 samples 1.9 s threaded, 0.2 s not; 729 samples, the whole fit 9-13 s
    threaded, 1.9-3.6 s not)."""
    import contextlib

    from ._utils import single_threaded_blas

    return single_threaded_blas() if N <= 1000 else contextlib.nullcontext()


#: Starting length scales of the likelihood fit, in mean sample spacings (isotropic; each
#: start is one L-BFGS run, the lowest end wins).
_ML_STARTS = (1.0, 4.0)
#: Shortest length scale the likelihood fit may take, in mean sample spacings: shorter,
#: the kernel matrix is nearly the identity and the expansion a set of spikes.
_ML_MIN_SCALE = 0.2
#: L-BFGS iterations per start (on the selection subset), and of the polish on all samples.
_ML_ITER, _ML_POLISH = 40, 5


def _likelihood_terms(family: str, theta: np.ndarray, diffs: np.ndarray, Y: np.ndarray,
                      P: np.ndarray, fit_noise: bool, need_gradient: bool, nugget: float = 0.0
                      ) -> tuple[float, np.ndarray]:
    """The restricted negative log likelihood of a zero-mean-plus-polynomial Gaussian
    process and its gradient in theta = (log 1/l_v ..., [log lambda]).

    With K = phi(r) + (lambda + jitter) I, G = P^T K^-1 P and Pi = K^-1 - K^-1 P G^-1
    P^T K^-1 (the projection that removes the polynomial mean), the process variance
    profiled out per component (sigma_k^2 = y_k^T Pi y_k / (N - q)):

        nll = sum_k (N - q) / 2 log(y_k^T Pi y_k / (N - q)) + k / 2 (log|K| + log|G|),

    d nll = sum(M * dK) with M = (k Pi - sum_k a_k a_k^T (N - q) / q_k) / 2, a_k = Pi y_k,
    q_k = y_k^T a_k (the derivative of log|K| + log|G| is tr(Pi dK)). dK / d theta_v =
    phi'(r^2) 2 r_v^2 for the squared scaled distance r_v^2 along axis v; d / d log lambda
    is lambda I. Returns (inf, 0) where K or G is not positive definite in floating point.
    """
    m = diffs.shape[0]
    N, k = Y.shape
    inv_l2 = np.exp(2.0 * theta[:m])
    lam = (math.exp(theta[m]) if fit_noise else nugget) + _JITTER
    r2 = np.tensordot(inv_l2, diffs, axes=1)
    K, slope = _radial_slope(family, r2)
    K[np.diag_indices(N)] += lam
    zero = np.zeros_like(theta)
    try:
        L = scipy.linalg.cholesky(K, lower=True, check_finite=False)
        # K^-1 from the factor (LAPACK potri: a third of the flops of solving for I)
        Ki, info = scipy.linalg.lapack.dpotri(L, lower=1)
        if info != 0:
            return math.inf, zero
        Ki = np.tril(Ki) + np.tril(Ki, -1).T
        KiP = Ki @ P
        Lg = scipy.linalg.cholesky(P.T @ KiP, lower=True, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return math.inf, zero
    Pi = Ki - KiP @ scipy.linalg.cho_solve((Lg, True), KiP.T, check_finite=False)
    alpha = Pi @ Y
    quad = np.sum(Y * alpha, axis=0)
    dof = N - P.shape[1]
    if dof <= 0 or not np.all(quad > 0):
        return math.inf, zero
    logdet = 2.0 * np.log(np.diag(L)).sum() + 2.0 * np.log(np.diag(Lg)).sum()
    value = float(np.sum(0.5 * dof * np.log(quad / dof)) + 0.5 * k * logdet)
    if not (need_gradient and math.isfinite(value)):
        return value, zero
    M = 0.5 * (k * Pi - (alpha * (dof / quad)) @ alpha.T)
    grad = np.empty_like(theta)
    grad[:m] = 2.0 * inv_l2 * (diffs.reshape(m, -1) @ (M * slope).ravel())
    if fit_noise:
        grad[m] = float(np.trace(M)) * math.exp(theta[m])
    return value, grad


def _likelihood_fit(family: str, U: np.ndarray, Y: np.ndarray, degree: int, fit_noise: bool,
                    starts: Sequence[np.ndarray], max_iter: int, nugget: float = 0.0,
                    max_scale: float = _MAX_SCALE) -> tuple[float, np.ndarray]:
    """Minimise `_likelihood_terms` by L-BFGS-B from each start; the lowest (value, theta).

    The bounds: length scales from _ML_MIN_SCALE mean sample spacings to ``max_scale`` box
    widths (default _MAX_SCALE, see there), the nugget from 1e-12 to 1 of phi(0)."""
    import scipy.optimize

    N, m = U.shape
    diffs = (U.T[:, :, None] - U.T[:, None, :]) ** 2
    P = _monomials(U, degree)
    spacing = N ** (-1.0 / m)
    bounds = [(-math.log(max_scale), -math.log(_ML_MIN_SCALE * spacing))] * m
    if fit_noise:
        bounds.append((math.log(1e-12), 0.0))
    best = (math.inf, np.asarray(starts[0], dtype=float))

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = _likelihood_terms(family, theta, diffs, Y, P, fit_noise, True, nugget)
        # a step into numerically indefinite territory: a large finite value sends the
        # line search back (L-BFGS-B cannot take inf)
        return (value, grad) if math.isfinite(value) else (1e300, np.zeros_like(theta))

    with _single_threaded_blas_below(N):  # (see there)
        for start in starts:
            x0 = np.clip(np.asarray(start, dtype=float), [b[0] for b in bounds],
                         [b[1] for b in bounds])
            with np.errstate(all="ignore"):
                res = scipy.optimize.minimize(objective, x0, jac=True, method="L-BFGS-B",
                                              bounds=bounds, options={"maxiter": max_iter})
            if math.isfinite(res.fun) and res.fun < 1e299 and res.fun < best[0]:
                best = (float(res.fun), np.asarray(res.x, dtype=float))
    return best


def _two_fold_error(family: str, U: np.ndarray, Y: np.ndarray, theta: np.ndarray, deg: int,
                    fit_noise: bool, nugget: float) -> tuple[float, np.ndarray]:
    """Two-fold cross-validation error of the hyperparameters ``theta`` (log inverse scales,
    with fit_noise the log nugget): each of two seeded random halves predicted by the
    model of the other, through the block form of Rippa's formula e_I = -((A^-1)_II)^-1 c_I
    (one factorisation); the RMS relative to each component's spread, averaged over the
    components (as `_Solved.score`), and theta, its scales shortened as `KernelPSOM._install`
    does until the system is solvable in floating point (inf where it never is)."""
    N, m = U.shape
    lam = math.exp(theta[m]) if fit_noise else nugget
    theta = np.array(theta, dtype=float)
    solved = _Solved(family, U, Y, np.exp(theta[:m]), lam, deg)
    for _ in range(30):
        if solved.ok:
            break
        theta[:m] += math.log(1.25)
        solved = _Solved(family, U, Y, np.exp(theta[:m]), lam, deg)
    if not solved.ok:
        return math.inf, theta
    half = np.random.default_rng(0).permutation(N)
    spread = Y.std(axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    sq = np.zeros(Y.shape[1])
    for fold in (np.sort(half[: N // 2]), np.sort(half[N // 2:])):
        if N - fold.size < solved.q + 1:
            return math.inf, theta
        try:
            e = scipy.linalg.solve(solved.Ainv[np.ix_(fold, fold)], solved.coef[fold],
                                   assume_a="sym", check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return math.inf, theta
        sq += np.sum(e ** 2, axis=0)
    value = float(np.mean(np.sqrt(sq / N) / spread))
    return (value if math.isfinite(value) else math.inf), theta


class KernelPSOM(PSOM):
    """A kernel manifold through samples (s_i, w_i), with the whole PSOM completion.

    Parameters
    ----------
    S : array_like, shape (N, m)
        Parameter location of each sample (a lattice or scattered).
    X : array_like, shape (N, d)
        The samples in the embedding space. A column equal to a parameter coordinate
        (``S[:, v]``) is a parameter component: w(s) gives s_v there exactly.
    family : str or sequence of str, optional
        The radial family, or the families to choose from (default: the positive definite
        ones, Gaussian and Matern 5/2 and 3/2, under the likelihood; all of `FAMILIES`
        under "loo").
    scales : float or sequence of m float, optional
        Length scales in parameter units; default: chosen by ``criterion``.
    noise : float or "auto", optional
        Nugget lambda relative to phi(0) (0: interpolate the samples); "auto" chooses it
        by ``criterion`` (under the likelihood: fitted with the length scales).
    degree : {0, 1, None}, optional
        Degree of the polynomial part; None: under the likelihood a constant (ordinary
        kriging), under "loo" linear when N >= 2 (m + 1), else a constant (the
        polyharmonic families always take the linear part).
    criterion : {"likelihood", "loo"}, optional
        "likelihood" (the default unless only polyharmonic families are asked for): per
        axis length scales (and with noise="auto" the nugget) maximise the restricted
        Gaussian-process marginal likelihood (L-BFGS with its analytic gradient, two
        starts per family), and the family with the highest likelihood wins. "loo": a
        grid and per-axis sweeps scored by the closed-form leave-one-out error of Rippa
        (1999) (any family; slower).
    names : sequence of d str, optional
    domain : array_like, shape (m, 2), optional
        Default: the samples' box.
    max_selection : int
        The hyperparameters are chosen on at most this many samples (each try factors an
        N-square matrix; under the likelihood a seeded random subset, its optimum then
        polished on all samples, under "loo" an evenly spread subset); the model is then
        fitted to all.

    Attributes
    ----------
    centres : ndarray, shape (N, m)
        The sample locations (read-only).
    choice : KernelChoice
        The family, scales, nugget and degree in use, and how they were chosen.

    Examples
    --------
    >>> import numpy as np
    >>> from psom import KernelPSOM
    >>> s = np.linspace(0.0, 1.5, 7)[:, None]
    >>> model = KernelPSOM(s, np.hstack([s, np.sin(s)]), names=["q", "y"])
    >>> r = model.complete({"y": 0.5})
    >>> r.status.name, round(float(r.x[0]), 4)
    ('MATCHED', 0.5236)
    """

    def __init__(self, S: ArrayLike, X: ArrayLike, *,
                 family: str | Sequence[str] | None = None,
                 scales: ArrayLike | None = None,
                 noise: float | str = 0.0, degree: int | None = None,
                 criterion: str | None = None, names: Sequence[str] | None = None,
                 domain: ArrayLike | None = None, max_selection: int = 200,
                 _unit_inverse_scales: np.ndarray | None = None) -> None:
        S = np.array(check.real_array(S, "S"), dtype=float)
        X = np.array(check.real_array(X, "X"), dtype=float)
        if S.ndim != 2 or S.shape[0] < 2 or S.shape[1] < 1:
            raise ShapeError(f"S must have shape (N, m) with N >= 2 and m >= 1, got {S.shape}")
        if S.shape[1] > check.MAX_AXES:
            raise ShapeError(f"S has {S.shape[1]} axes; a PSOM has at most {check.MAX_AXES}")
        if X.ndim != 2 or X.shape[0] != S.shape[0] or X.shape[1] < 1:
            raise ShapeError(f"X must have shape ({S.shape[0]}, d) with d >= 1, one row per "
                             f"sample, got {X.shape}")
        if not (np.all(np.isfinite(S)) and np.all(np.isfinite(X))):
            raise NonFiniteError("S and X must be finite (no NaN or infinity)")
        N, m = S.shape
        check.check_memory(8.0 * (N + m + 1) ** 2 * 3, "the kernel matrix and its inverse")
        lo, hi = S.min(axis=0), S.max(axis=0)
        if np.any(hi <= lo):
            v = int(np.argmax(hi <= lo))
            raise ShapeError(f"S: axis {v} has a single value {lo[v]}; the samples must "
                             f"spread over every axis")
        if np.unique(S, axis=0).shape[0] < N:
            raise ShapeError("S holds repeated parameter locations; an interpolating kernel "
                             "needs distinct samples (average repeated measurements first)")
        if criterion is None:  # the likelihood, unless only polyharmonic families are asked
            wanted = (family,) if isinstance(family, str) else family
            criterion = "loo" if wanted is not None and len(tuple(wanted)) > 0 and all(
                f in FAMILIES and f not in POSITIVE_DEFINITE for f in wanted) else "likelihood"
        criterion = check.choice(criterion, "criterion", ("loo", "likelihood"))
        families = self._families(family, criterion)
        max_selection = check.integer(max_selection, "max_selection", minimum=2)
        if degree is not None and degree not in (0, 1):
            raise OptionError(f"degree must be 0, 1 or None, got {degree!r}")
        if isinstance(noise, str):
            if noise != "auto":
                raise OptionError(f"noise must be a float >= 0 or 'auto', got {noise!r}")
        else:
            noise = check.real_number(noise, "noise", minimum=0)
        self.m, self.d = m, X.shape[1]
        self.names = check.names(names, "names", self.d)
        self._lower, self._upper = lo, hi
        self.domain = check_domain(domain, lo, hi)
        self.metadata: dict = {}
        import threading

        self._update_lock = threading.RLock()
        S.setflags(write=False)
        self.centres = S
        self.shape = (N,)
        self.set_weights(X)
        self.parameter_components = tuple(
            next((k for k in range(self.d) if np.array_equal(X[:, k], S[:, v])), None)
            for v in range(m))
        self._axis_of = np.full(self.d, -1, dtype=np.int64)
        for v, k in enumerate(self.parameter_components):
            if k is not None:
                self._axis_of[k] = v
        self._fitted = np.flatnonzero(self._axis_of < 0)
        if self._fitted.size == 0:
            raise ShapeError("X holds only parameter components; there is nothing to fit")
        self._offset, self._half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        U = (S - lo) / (hi - lo)
        Y = X[:, self._fitted]
        given_scales = None
        if scales is not None:
            arr = np.broadcast_to(check.real_array(scales, "scales"), (m,)).astype(float)
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise OptionError(f"scales must be finite and > 0, got {arr.tolist()}")
            given_scales = arr / (hi - lo)
        if _unit_inverse_scales is not None:  # psom.load: the numbers the saved model used
            inverse = np.asarray(_unit_inverse_scales, dtype=float)
            # checked before dividing: a file's 0 is refused, not turned into inf
            if inverse.shape != (m,) or not np.all(np.isfinite(inverse)) or \
                    not np.all(inverse > 0):
                raise OptionError(f"unit inverse scales must be {m} finite values > 0")
            given_scales = 1.0 / inverse
            if not np.all(np.isfinite(given_scales)):  # a subnormal inverse scale
                raise OptionError(f"unit inverse scales must be {m} finite values > 0")
            self._exact_inverse = np.asarray(_unit_inverse_scales, dtype=float)
        self._choose(U, Y, families, given_scales, noise, degree, criterion, max_selection)

    # ------------------------------------------------------------------ fitting
    @staticmethod
    def _families(family: str | Sequence[str] | None, criterion: str) -> tuple[str, ...]:
        if family is None:
            names: tuple[str, ...] = tuple(FAMILIES)
        elif isinstance(family, str):
            names = (family,)
        else:
            names = tuple(family)
        for f in names:
            if f not in FAMILIES:
                raise OptionError(f"family must be one of {sorted(FAMILIES)}, got {f!r}")
        if not names:
            raise OptionError("family: give at least one kernel family")
        if criterion == "likelihood":
            names = tuple(f for f in names if f in POSITIVE_DEFINITE)
            if not names:
                raise OptionError("criterion='likelihood' needs a positive definite family "
                                  f"({', '.join(POSITIVE_DEFINITE)})")
        return names

    def _choose(self, U: np.ndarray, Y: np.ndarray, families: tuple[str, ...],
                given_scales: np.ndarray | None, noise: float | str, degree: int | None,
                criterion: str, max_selection: int) -> None:
        N, m = U.shape
        if criterion == "likelihood" and given_scales is None:
            with _single_threaded_blas_below(N):
                self._choose_by_likelihood(U, Y, families, noise, degree, max_selection)
            return
        sub = np.arange(N)
        if N > max_selection:  # an evenly spread subset: every (N / max_selection)-th sample
            sub = np.unique(np.linspace(0, N - 1, max_selection).round().astype(int))
        Us, Ys = U[sub], Y[sub]
        spacing = len(sub) ** (-1.0 / m)  # mean sample spacing in the unit box
        best: tuple[float, str, np.ndarray, float, int] | None = None
        for family in families:
            positive = family in POSITIVE_DEFINITE
            deg = 1 if not positive else (degree if degree is not None else
                                          (1 if N >= 2 * (m + 1) else 0))
            if not positive and N < m + 2:
                continue
            lam0 = 0.0 if noise == "auto" else float(noise)

            def score(inv_l: np.ndarray, lam: float, fam: str = family, dg: int = deg) -> float:
                if criterion == "likelihood":
                    return _restricted_nll(fam, Us, Ys, inv_l, lam, dg)
                solved = _Solved(fam, Us, Ys, inv_l, lam, dg)
                return solved.score if solved.ok else math.inf

            if given_scales is not None:
                inv_l = getattr(self, "_exact_inverse", None)
                if inv_l is None:
                    inv_l = 1.0 / given_scales
                value = score(inv_l, lam0)
            else:
                grid = _SCALE_GRID if positive else np.array([1.0])
                if positive:  # at most _MAX_SCALE box widths (see there)
                    grid = grid[grid * spacing <= _MAX_SCALE]
                tries = [(score(np.full(m, 1.0 / (g * spacing)), lam0), g) for g in grid]
                value, g = min(tries, key=lambda t: (t[0], t[1]))
                inv_l = np.full(m, 1.0 / (g * spacing))
                iso = float(inv_l[0])
                if m > 1 and math.isfinite(value):
                    for _ in range(2):  # anisotropy: per-axis sweeps
                        improved = False
                        for v in range(m):
                            for f in _AXIS_FACTORS:
                                trial = inv_l.copy()
                                trial[v] /= f
                                if positive and trial[v] < min(iso, 1.0 / _SWEEP_SCALE):
                                    continue
                                t = score(trial, lam0)
                                if t < value * (1 - 1e-9):
                                    value, inv_l, improved = t, trial, True
                        if not improved:
                            break
            lam = lam0
            if noise == "auto" and math.isfinite(value):
                for cand in _NOISE_GRID[1:]:
                    t = score(inv_l, cand)
                    if t < value:
                        value, lam = t, cand
            if math.isfinite(value) and (best is None or value < best[0]):
                best = (value, family, inv_l, lam, deg)
        if best is None:
            raise PSOMError("no kernel family gives a solvable system for these samples "
                            "(too few samples, or samples in degenerate position)")
        _, family, inv_l, lam, deg = best
        crit = "given" if given_scales is not None and noise != "auto" and \
            len(families) == 1 else criterion
        self._install(U, Y, family, inv_l, lam, deg, crit)

    def _choose_by_likelihood(self, U: np.ndarray, Y: np.ndarray, families: tuple[str, ...],
                              noise: float | str, degree: int | None,
                              max_selection: int) -> None:
        """Length scales per axis (and the nugget with noise="auto") by the restricted
        marginal likelihood, maximised by L-BFGS with its analytic gradient from a few
        starts, per family; the family with the highest likelihood wins (the same samples
        and mean: comparable). The fit runs on at most ``max_selection`` samples (a seeded
        random subset: every k-th sample of a lattice in C order would be a sub-lattice
        along the last axes and a stripe pattern along the first), then the winner's
        hyperparameters are polished on all of them.

        The mean defaults to a constant (ordinary kriging): with a linear tail the
        likelihood let an axis sampled at three levels grow flat (measured: a 3^3 grid of
        an arm map, one length scale at the 8-box-width bound, 118 mm RMS against 2.0 mm
        with the constant)."""
        N, m = U.shape
        deg = 0 if degree is None else int(degree)
        fit_noise = noise == "auto"
        lam_given = 0.0 if fit_noise else float(noise)
        sub = np.arange(N)
        if N > max_selection:
            sub = np.sort(np.random.default_rng(0).choice(N, max_selection, replace=False))
        Us, Ys = U[sub], Y[sub]
        spread = Ys.std(axis=0)
        Ys = (Ys - Ys.mean(axis=0)) / np.where(spread > 0, spread, 1.0)
        spacing = len(sub) ** (-1.0 / m)
        starts = [np.full(m, -math.log(g * spacing)) for g in _ML_STARTS]
        if fit_noise:
            starts = [np.append(t, math.log(1e-6)) for t in starts]
        scored: dict[str, tuple[float, np.ndarray]] = {}
        for family in families:
            value, theta = _likelihood_fit(family, Us, Ys, deg, fit_noise, starts,
                                           _ML_ITER, lam_given)
            if math.isfinite(value):
                scored[family] = (value, theta)
        if not scored:
            raise PSOMError("no kernel family gives a positive definite kernel matrix for "
                            "these samples (samples in degenerate position?)")
        family = min(scored, key=lambda f: scored[f][0])
        theta = scored[family][1]
        spread = Y.std(axis=0)
        Yall = (Y - Y.mean(axis=0)) / np.where(spread > 0, spread, 1.0)

        def polish(theta: np.ndarray, max_scale: float) -> np.ndarray:
            if len(sub) < N:  # polish on all samples, from the subset's optimum
                value, polished = _likelihood_fit(family, U, Yall, deg, fit_noise, [theta],
                                                  _ML_POLISH, lam_given, max_scale)
                if math.isfinite(value):
                    return polished
            return theta

        theta = polish(theta, _MAX_SCALE)
        self._likelihoods = {f: v for f, (v, _) in scored.items()}
        reason = ""
        if np.any(theta[:m] < -math.log(_SWEEP_SCALE) - 1e-9):
            # an axis longer than _SWEEP_SCALE box widths: the check against the flat
            # limit (see _CHECK_MARGIN)
            cap = -math.log(_SWEEP_SCALE)
            start = theta.copy()
            start[:m] = np.maximum(start[:m], cap)
            value, bounded = _likelihood_fit(family, Us, Ys, deg, fit_noise, [start],
                                             _ML_ITER, lam_given, _SWEEP_SCALE)
            if math.isfinite(value):
                bounded = polish(bounded, _SWEEP_SCALE)
                idx = np.arange(N) if N <= _CHECK_MAX else sub
                free_cv, free = _two_fold_error(family, U[idx], Y[idx], theta, deg,
                                                fit_noise, lam_given)
                bounded_cv, bounded = _two_fold_error(family, U[idx], Y[idx], bounded, deg,
                                                      fit_noise, lam_given)
                theta = free
                longest = float(np.exp(-theta[:m].min()))
                if bounded_cv < _CHECK_MARGIN * free_cv:
                    reason = (f"scales bounded by {_SWEEP_SCALE:g} box width: the free "
                              f"likelihood's reach {longest:.3g} box widths, two-fold "
                              f"cross-validation error {bounded_cv:.3g} against {free_cv:.3g}")
                    theta = bounded
                else:
                    reason = (f"free likelihood scales kept (up to {longest:.3g} box widths): "
                              f"two-fold cross-validation error {free_cv:.3g}, bounded by "
                              f"{_SWEEP_SCALE:g} box width {bounded_cv:.3g}")
        inv_l = np.exp(theta[:m])
        lam = math.exp(theta[m]) if fit_noise else lam_given
        self._install(U, Y, family, inv_l, lam, deg, "likelihood", reason)

    def _install(self, U: np.ndarray, Y: np.ndarray, family: str, inv_l: np.ndarray,
                 lam: float, deg: int, crit: str, reason: str = "") -> None:
        """Solve the model for all samples with the chosen hyperparameters."""
        N = U.shape[0]
        solved = _Solved(family, U, Y, inv_l, lam, deg)
        if not solved.ok and crit != "given":
            # neither criterion knows rounding at all samples: the likelihood's length
            # scales, or those leave-one-out chose on a subset (max_selection), can be
            # longer than the system of every sample can be solved to (_SOLVE_TOL) or
            # evaluated without cancellation (_GROWTH_MAX) in floating point; shorten them
            # until it can (scales the caller or a model file gave are kept, or refused)
            for _ in range(30):
                inv_l = inv_l * 1.25
                solved = _Solved(family, U, Y, inv_l, lam, deg)
                if solved.ok:
                    break
        if not solved.ok:
            raise PSOMError(f"the {family} kernel system of all {N} samples is singular")
        if crit == "likelihood":
            # the process variance per component: the larger of the restricted
            # likelihood's y^T Pi y / (N - q) (Pi is the saddle inverse's kernel block, so
            # Pi y = the kernel coefficients) and the leave-one-out calibration _Solved
            # made; either alone was overconfident where the other saw misfit (measured on
            # exp-of-quadratic, rational-bump and tanh/log-cosh ridge maps, scattered
            # samples, m = 2, 3: 82-94 % of forward errors within 2 sigma with the
            # likelihood's, 83-86 % with the leave-one-out's, 86-95 % with the larger)
            reml = np.sum(Y * solved.coef[:N], axis=0) / max(N - solved.q, 1)
            solved.sigma2 = np.maximum(reml, solved.sigma2)
        span = self._upper - self._lower
        self._solved, self._family, self._inv_l = solved, family, inv_l
        self.choice = KernelChoice(family, tuple(float(x) for x in span / inv_l), float(lam),
                                   int(deg), crit, solved.score, reason)
        # the C++ evaluator's tables, per component: kernel coefficients (N, d) and the
        # polynomial block (q, d) in the t_v = (s_v - o_v) / h_v monomials (parameter
        # components: zero, they are evaluated as s_v)
        C = np.zeros((N, self.d))
        B = np.zeros((solved.q, self.d))
        C[:, self._fitted] = solved.coef[:N]
        B[:, self._fitted] = solved.coef[N:]
        self._C, self._B = C, B
        self._evaluator_cache: dict[tuple[int, ...], _KernelColumns] = {}
        self._completions: dict[tuple, _KernelCompletion] = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_function(cls, f: Callable[[np.ndarray], np.ndarray],  # type: ignore[override]
                      ranges: ArrayLike, shape: Sequence[int], *,
                      spacing: str = "equidistant", names: Sequence[str] | None = None,
                      **kernel: Any) -> KernelPSOM:
        """A kernel manifold through samples of ``f`` on a grid (as `PSOM.from_function`).

        The parameters are the first m components; ``kernel``: the keywords of
        `KernelPSOM` (``family``, ``scales``, ``noise``, ``degree``, ``criterion``).

        Examples
        --------
        >>> model = KernelPSOM.from_function(lambda q: q ** 2, [(0.0, 2.0)], [5])
        >>> round(float(model([1.5])[1]), 3)
        2.25
        """
        _, ranges, _, grid, values = sample_function(f, ranges, shape, spacing)
        return cls(grid, np.concatenate([grid, values], axis=1), names=names, domain=ranges,
                   **kernel)

    @property
    def config(self) -> dict:
        """Constructor keywords beyond the samples and names: the chosen kernel, its
        scales, noise and degree, and the domain."""
        c = self.choice
        return {"family": c.family, "scales": list(c.scales), "noise": c.noise,
                "degree": c.degree, "domain": self.domain}

    # ------------------------------------------------------------------ evaluation
    def _evaluator(self, columns: Sequence[int] | np.ndarray  # type: ignore[override]
                   ) -> _KernelColumns:
        key = tuple(int(c) for c in columns)
        ev = self._evaluator_cache.get(key)
        if ev is None:
            if len(self._evaluator_cache) > 64:
                self._evaluator_cache.clear()
            ev = self._evaluator_cache[key] = _KernelColumns(self, key)
        return ev

    @property
    def nodes(self) -> tuple[np.ndarray, ...]:  # type: ignore[override]
        """The samples' distinct coordinates per axis (sorted)."""
        return tuple(np.unique(self.centres[:, v]) for v in range(self.m))

    @property
    def bases(self) -> list:
        raise PSOMError("a KernelPSOM has no Lagrange bases (it is not a lattice PSOM)")

    def node_points(self) -> np.ndarray:
        """The centres (N, m): the sample locations."""
        return self.centres

    def hessian(self, s: ArrayLike, components: Any = None) -> np.ndarray:
        raise PSOMError("KernelPSOM has no Hessian; use the Gauss-Newton search")

    def adapt(self, *args: Any, **kwargs: Any) -> Any:
        raise PSOMError("KernelPSOM does not adapt on-line; refit it with the new samples")

    def error(self, s: ArrayLike, components: Any = None) -> np.ndarray:
        """One standard deviation of w(s) per component, in data units: ``s`` (..., m) to
        (..., k).

        The Gaussian-process posterior standard deviation of the expansion (for the
        polyharmonic families the power function, the same formula), its scale per
        component calibrated on the leave-one-out residuals of the samples (for a Gaussian
        process, e_i^2 (A^-1)_ii has mean sigma^2). It vanishes at the samples (to the
        jitter's floor) and grows between and beyond them. Parameter components are exact: 0.

        Calibration, measured (benchmarks/bench_accuracy.py's maps and Franke's function):
        from scattered samples |true error| <= 2 sigma for 87-98 % of points, the median
        sigma 1.5-9x the median |true error|; from samples on a lattice the bars are
        overconfident (4-30 % within 2 sigma): treat them as a lower bound there.

        Examples
        --------
        >>> s = np.linspace(0.0, 1.0, 6)[:, None]
        >>> model = KernelPSOM(s, np.hstack([s, np.sin(4 * s)]), family="matern52")
        >>> at_sample, between = model.error([[0.4], [0.5]])[:, 1]
        >>> bool(at_sample < 0.01 * between)
        True
        """
        pts, lead = self._points(s)
        cols = self.component_indices(components)
        return self._error(pts, cols).reshape(lead + (cols.size,))

    def _error(self, pts: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """sigma (B, len(cols)) at pts (B, m)."""
        sol = self._solved
        unit = sol.unit_variance((pts - self._lower) / (self._upper - self._lower))
        sigma2 = np.zeros(self.d)
        sigma2[self._fitted] = sol.sigma2
        return np.sqrt(unit[:, None] * sigma2[cols][None, :])

    def fold_residuals(self, test: ArrayLike, columns: Any = None) -> np.ndarray:
        """Prediction minus sample at the samples ``test`` (indices) of the model solved
        without them, its hyperparameters held: the block form of Rippa's leave-one-out
        formula, e_I = -((A^-1)_II)^-1 c_I for the saddle matrix A and coefficients c
        (exact for any fold that leaves at least q samples), in data units, for
        ``columns`` of X (parameter components: 0); psom.fit(method="auto") scores the
        kernel manifold with it.

        Examples
        --------
        >>> s = np.linspace(0.0, 1.0, 9)[:, None]
        >>> model = KernelPSOM(s, np.hstack([s, np.sin(3 * s)]), family="matern52")
        >>> model.fold_residuals([2, 5], [1]).shape
        (2, 1)
        """
        sol = self._solved
        N = self.centres.shape[0]
        raw = np.asarray(test)
        if raw.ndim != 1 or raw.size < 1 or not np.issubdtype(raw.dtype, np.integer):
            raise ShapeError(f"test must be a 1-D array of sample indices, got {raw!r}")
        test = raw.astype(np.intp)
        if np.any(test < 0) or np.any(test >= N) or np.unique(test).size != test.size:
            raise OptionError(f"test must hold distinct sample indices in [0, {N}), got "
                              f"{test.tolist()}")
        if N - test.size < sol.q + 1:
            raise OptionError(f"test leaves {N - test.size} samples; the polynomial part needs "
                              f"at least {sol.q + 1}")
        columns = self.component_indices(columns)
        block = sol.Ainv[np.ix_(test, test)]
        e = -scipy.linalg.solve(block, sol.coef[test], assume_a="sym", check_finite=False)
        out = np.zeros((test.size, self.d))
        out[:, self._fitted] = e
        return out[:, columns]

    def candidate_starts(self) -> np.ndarray:
        """The start points `psom.multistart.solutions` tries: the centres."""
        return self.centres

    # ------------------------------------------------------------------ search
    def ranked_starts(self, X: np.ndarray, P: np.ndarray, rank: int,
                      opts: SearchOptions) -> np.ndarray:
        """The rank-th nearest sample (in the query's metric on its given components)."""
        inputs = searched_components(P)
        index, _ = _ranked(self.flat_weights[:, inputs], np.nan_to_num(X[:, inputs]), P[:, inputs],
                           rank + 1)
        lower, upper = self.search_box(opts)
        return np.clip(self.centres[index[:, rank]], lower, upper)

    def search(self, X: np.ndarray, P: np.ndarray, start: np.ndarray | None,
               opts: SearchOptions, single: bool) -> Completion:
        """The compiled search on the kernel manifold (Gauss-Newton only), each answer with
        its error bar; starts ranked among the samples unless given."""
        if opts.hessian != "gauss-newton":
            raise OptionError("KernelPSOM searches with hessian='gauss-newton' only")
        inputs = searched_components(P)
        prepared = self.compiled_completion(inputs, opts)
        Pin = np.ascontiguousarray(P[:, inputs])
        Xin = np.where(Pin > 0, X[:, inputs], 0.0)
        workers = 1
        if X.shape[0] >= 2 * opts.chunk_size:
            from ._search import worker_count

            workers = worker_count(opts.workers)
        rows = prepared.run(Xin, Pin, workers, s0=start)
        result = prepared.completion(rows, False)
        result.error = self._answer_error(result, P)
        return result.single() if single else result

    def compiled_completion(self, inputs: Sequence[int] | np.ndarray,  # type: ignore[override]
                            options: SearchOptions, batch: float = 1) -> _KernelCompletion:
        """The completion from ``inputs`` prepared for the C++ core (cached)."""
        inputs = tuple(np.asarray(inputs).tolist())
        bounds = None if options.bounds is None else np.asarray(options.bounds, float).tobytes()
        key = (inputs, options.max_iter, options.xtol, options.ftol, options.lambda0,
               options.margin, bounds, options.residual_tol)
        found = self._completions.get(key)
        # as PSOM.compiled_completion: from as many queries as there are centres, the first
        # evaluation of every start is tabulated (N (m + 1) k values, for modest N)
        table = batch >= self.centres.shape[0] and \
            self.centres.shape[0] * (self.m + 1) * len(inputs) <= 2_000_000
        if found is None or (table and not found.start_table):
            if len(self._completions) > 64:
                self._completions.clear()
            found = self._completions[key] = _KernelCompletion(self, inputs, options, table)
        return found

    def __repr__(self) -> str:
        c = self.choice
        scales = ", ".join(f"{x:.4g}" for x in c.scales)
        return (f"KernelPSOM: {self.centres.shape[0]} centres in m = {self.m}, d = {self.d}"
                f"{'' if self.names is None else ' ' + str(list(self.names))}\n"
                f"  kernel {c.family}, scales ({scales}), noise {c.noise:g}, polynomial "
                f"degree {c.degree}\n"
                f"  chosen by {c.criterion}; leave-one-out error {c.score:.3g} of the "
                f"components' spread\n"
                + (f"  {c.reason}\n" if c.reason else "") +
                f"  domain {self.domain.tolist()} (the samples' box)"
                + (f"\n  fit: {self.metadata['fit']['method']}, {self.metadata['fit']['reason']}"
                   if isinstance(self.metadata.get("fit"), dict) else ""))

    def _repr_html_(self) -> str:
        return "<pre>" + self.__repr__() + "</pre>"


def _ranked(W: np.ndarray, X: np.ndarray, P: np.ndarray, count: int) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    index = np.empty((X.shape[0], count), dtype=np.int64)
    dist = np.empty((X.shape[0], count))
    _core.ranked_nodes(np.ascontiguousarray(W.T, dtype=float), np.ascontiguousarray(X, float),
                       np.ascontiguousarray(np.broadcast_to(P, X.shape), float), index, dist)
    return index, dist


class _KernelColumns:
    """The compiled evaluator of some components of a KernelPSOM (psom::KernelEvaluator)."""

    def __init__(self, model: KernelPSOM, columns: tuple[int, ...]) -> None:
        cols = np.asarray(columns, dtype=np.intp)
        self.columns, self.k, self.m = cols, cols.size, model.m
        c = model.choice
        self.core = _core.kernel_evaluator(
            FAMILIES[c.family], np.ascontiguousarray(model.centres),
            np.ascontiguousarray(c.scales, dtype=float),
            np.ascontiguousarray(model._C[:, cols]), np.ascontiguousarray(model._B[:, cols]),
            np.ascontiguousarray(model._offset), np.ascontiguousarray(model._half),
            np.ascontiguousarray(model._axis_of[cols]))

    def value(self, s: np.ndarray) -> np.ndarray:
        W = np.empty((s.shape[0], self.k))
        _core.kernel_evaluate(self.core, np.ascontiguousarray(s, float), W,
                              np.empty((0, self.k, self.m)))
        return W

    def value_and_jacobian(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W = np.empty((s.shape[0], self.k))
        J = np.empty((s.shape[0], self.k, self.m))
        _core.kernel_evaluate(self.core, np.ascontiguousarray(s, float), W, J)
        return W, J


class _KernelCompletion(PreparedCompletion):
    """psom._compiled.PreparedCompletion over the kernel evaluators: the same C++ search,
    started from the nearest sample in the query's metric (ranked in C++ among the
    centres, whose w_i are exact on the manifold), or from given start points."""

    def __init__(self, model: KernelPSOM, inputs: tuple[int, ...],  # noqa: D107
                 options: SearchOptions, table: bool = False, gain_ratio: bool = True) -> None:
        # gain_ratio: the kernel search's damping (psom::CompletionOptions::gain_ratio);
        # False gives the lattice PSOM's factor rule (for comparisons)
        self.m, self.k, self.d = model.m, len(inputs), model.d
        self.columns = np.asarray(inputs, dtype=np.intp)
        evaluated = np.flatnonzero(model._axis_of < 0).astype(np.int64)
        lower, upper = model.search_box(options)
        spec = (model._evaluator(inputs).core, model._evaluator(evaluated).core, self.d,
                np.asarray(inputs, dtype=np.int64), evaluated, model._axis_of.copy(),
                np.ascontiguousarray(model.node_spans, float),
                np.ascontiguousarray(lower, float), np.ascontiguousarray(upper, float),
                np.ascontiguousarray(model.domain[:, 0]), np.ascontiguousarray(model.domain[:, 1]),
                np.ascontiguousarray(model.metric_weights[list(inputs)]))
        tail = (int(options.max_iter), float(options.xtol), float(options.ftol),
                float(options.lambda0), float(options.residual_tol), bool(gain_ratio))
        #: the C++ completion that starts from the nearest centre (psom.Mapping and
        #: psom.robotics call it directly)
        self.core: Any = _core.kernel_completion(
            *spec, np.ascontiguousarray(model.flat_weights[:, list(inputs)]),
            np.ascontiguousarray(model.centres), *tail)
        if table:
            self.core.tabulate_starts()
        self.start_table = bool(self.core.has_start_table)
        # ... and the one that starts where it is told (restarts from ranked samples)
        self._given = _core.kernel_completion(*spec, np.empty((0, self.k)),
                                              np.empty((0, self.m)), *tail)

    def run(self, x: np.ndarray, p: np.ndarray, workers: int = 1,
            s0: np.ndarray | None = None) -> np.ndarray:
        out = np.empty((x.shape[0], self.width))
        if s0 is None:
            self.core.run(x, p, out, max(int(workers), 1))
        else:
            out[:, self.d:self.d + self.m] = s0
            self._given.run(x, p, out, max(int(workers), 1))
        return out


def suggest(model: KernelPSOM, k: int, *, candidates: ArrayLike | None = None,
            random_state: int = 0) -> np.ndarray:
    """The ``k`` parameter points where sampling next helps most: where the predicted error
    is largest, each pick accounting for the ones before it.

    Greedy maximum posterior variance (a pivoted Cholesky factorisation of the model's
    posterior covariance over the candidates): the first point has the largest error bar;
    each next one the largest error bar given the samples *and* the points already
    picked (the model's covariance conditioned on them, their values not needed), so the
    picks spread out instead of crowding where the error is largest. Add ``f`` at them to
    the samples and refit (`KernelPSOM.from_function`-style active sampling).

    Parameters
    ----------
    model : KernelPSOM
    k : int
        How many points (>= 1).
    candidates : array_like, shape (M, m), optional
        Where to choose from; default 256 m scrambled Halton points in the domain.
    random_state : int
        Seed of the default candidates.

    Returns
    -------
    ndarray, shape (k', m)
        k' <= k points, largest error first (fewer where the candidates run out of
        variance).

    Examples
    --------
    >>> s = np.linspace(0.0, 1.0, 5)[:, None]
    >>> model = KernelPSOM(s, np.hstack([s, np.sin(4 * s)]), family="matern52")
    >>> points = suggest(model, 3)
    >>> points.shape, bool(np.all(np.abs(points - s.T).min(axis=1) > 0.05))
    ((3, 1), True)
    """
    from .errors import ModelTypeError

    if not isinstance(model, KernelPSOM):
        raise ModelTypeError(f"suggest needs a KernelPSOM (a model with error estimates), got "
                             f"{type(model).__name__}")
    k = check.integer(k, "k", minimum=1)
    random_state = check.integer(random_state, "random_state", minimum=0)
    lo, hi = model.domain[:, 0], model.domain[:, 1]
    if candidates is None:
        from scipy.stats import qmc

        C = qmc.scale(qmc.Halton(model.m, seed=random_state).random(256 * model.m), lo, hi)
    else:
        C = np.array(check.real_array(candidates, "candidates"), dtype=float)
        if C.ndim != 2 or C.shape[1] != model.m or C.shape[0] < 1:
            raise ShapeError(f"candidates must have shape (M, {model.m}), got {C.shape}")
        if not np.all(np.isfinite(C)):
            raise NonFiniteError("candidates hold NaN or infinity")
    sol = model._solved
    V = (C - model._lower) / (model._upper - model._lower)
    var = sol.unit_variance(V)
    v = np.concatenate([_radial(sol.family, _sq_dist(V, sol.U, sol.inv_l)),
                        _monomials(V, sol.degree)], axis=1)  # (M, N + q)
    Z = v @ sol.Ainv
    picked: list[int] = []
    R: list[np.ndarray] = []
    floor = 1e-12 * max(float(var.max()), 1e-300)
    for _ in range(min(k, C.shape[0])):
        i = int(np.argmax(var))
        if var[i] <= floor:
            break
        # the covariance of every candidate with candidate i, given the samples and the
        # points picked so far
        c = _radial(sol.family, _sq_dist(V, V[i:i + 1], sol.inv_l))[:, 0] - Z @ v[i]
        for r in R:
            c = c - r * r[i]
        r = c / math.sqrt(var[i])
        var = np.maximum(var - r * r, 0.0)
        var[i] = 0.0
        R.append(r)
        picked.append(i)
    return C[picked]


# ---------------------------------------------------------------------- persistence
def _to_state(model: KernelPSOM) -> tuple[dict, dict[str, np.ndarray]]:
    import json

    c = model.choice
    state: dict = {"m": model.m, "d": model.d,
                   "names": None if model.names is None else list(model.names),
                   "family": c.family, "noise": c.noise, "degree": c.degree,
                   "criterion": c.criterion, "reason": c.reason}
    if model.metadata:
        state["metadata"] = json.loads(json.dumps(model.metadata, allow_nan=False))
    arrays = {"centres": np.asarray(model.centres), "samples": np.asarray(model.weights),
              "scales": np.asarray(c.scales, dtype=float), "domain": np.asarray(model.domain),
              "unit_inverse_scales": np.asarray(model._inv_l, dtype=float)}
    return state, arrays


def _from_state(state: dict, arrays: dict[str, np.ndarray]) -> KernelPSOM:
    from .errors import ModelFileError

    family = state["family"]
    if not isinstance(family, str) or family not in FAMILIES:
        raise ModelFileError(f"unknown kernel family {family!r}; known: {sorted(FAMILIES)}")
    degree = state["degree"]
    if degree not in (0, 1) or isinstance(degree, bool):
        raise ModelFileError(f"kernel degree must be 0 or 1, got {degree!r}")
    noise = state["noise"]
    if isinstance(noise, bool) or not isinstance(noise, (int, float)):
        raise ModelFileError(f"kernel noise must be a number, got {noise!r}")
    names = state["names"]
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) for n in names)):
        raise ModelFileError("component names must be a list of strings or null")
    S, X = arrays["centres"], arrays["samples"]
    if S.ndim != 2 or S.shape[1] != state["m"] or X.ndim != 2 or X.shape[1] != state["d"]:
        raise ModelFileError(f"centres {S.shape} / samples {X.shape} do not match "
                             f"m = {state['m']}, d = {state['d']}")
    # the coefficients are solved again from the stored samples and hyperparameters (a
    # fresh, validated construction; nothing is chosen, so the same model comes back)
    model = KernelPSOM(S, X, family=family, scales=arrays["scales"], noise=float(noise),
                       degree=degree, names=names, domain=arrays["domain"],
                       _unit_inverse_scales=arrays.get("unit_inverse_scales"))
    object.__setattr__(model, "choice", KernelChoice(
        model.choice.family, model.choice.scales, model.choice.noise, model.choice.degree,
        str(state.get("criterion", "given")), model.choice.score,
        str(state.get("reason", ""))))
    metadata = state.get("metadata", {})
    if not isinstance(metadata, dict):
        raise ModelFileError(f"metadata must be a JSON object, got {metadata!r}")
    model.metadata = metadata
    return model


def _register() -> None:
    from .persistence import register

    register(KernelPSOM, _to_state, _from_state)


_register()
# the mapping type is imported for the annotations of the inherited API only
_ = Mapping
