"""The constants and scale rules of the best-match search.

The search runs in psom's C++ core (`psom._compiled`, ``cpp/include/psom/completion.hpp``),
the one implementation of its decisions. Its constants live here and in
``cpp/include/psom/rules.hpp`` (compiled at install time, for C++ callers without Python
too); tests/test_core.py checks that every constant there equals the one here, so a
change here fails the tests until the header follows. The scale rules that the Python
side applies before or after the core's search (the metric scale, the distance scale of
the start ranking, the Eq. 5.2 start shift, the residual) are the functions below.

Every threshold is relative to the query's own scale, so that a uniform rescaling of
the metric, or of the components and the data together, changes no decision:

- costs are compared with the query's own cost scale sum_k p_k x_k^2
  (`COST_ROUNDING`, `EXACT_START`);
- the damping is a multiple of the diagonal of the normal matrix (Marquardt's
  scaling), and its floor a fraction of the largest diagonal entry
  (`DAMPING_FLOOR`); lambda itself is dimensionless;
- the metric of each query is rescaled by a power of two (exact) before the search,
  [`metric_scale`][psom._rules.metric_scale], so that the search sees the same numbers at
  any metric scale;
- step lengths are fractions of the node spans (``SearchOptions.xtol``).

Two decisions of the damped step have no constant of their own: an axis that lies on a
face of the search box while its step points out of it is held on the face (the step is
solved again with its row and column of the normal matrix decoupled and its gradient
entry zero, instead of clipping a step whose other components were computed for the move
across the face), and an axis the given components do not determine (`FREE_AXIS`) is
decoupled the same way, so it stays where the search started (the least-norm step).
"""

from __future__ import annotations

import numpy as np

__all__ = ["COST_ROUNDING", "DAMPING_FLOOR", "DOMAIN_TOLERANCE", "EXACT_START", "FREE_AXIS",
           "LAMBDA_FACTOR", "LAMBDA_MAX", "LAMBDA_MIN", "border_shifts", "distance_scale",
           "metric_scale", "residuals"]

#: A cost E(s) <= COST_ROUNDING * sum_k p_k x_k^2 is an exact match to rounding (the squared
#: relative precision of the targets is about 5e-32): the search stops there.
COST_ROUNDING = 1e-30

#: A query whose weighted squared distance to its start node is at most EXACT_START times
#: sum_k p_k x_k^2 matches that node: the distance table |x|^2 - 2 x.w + |w|^2 carries a few
#: ulps of |x|^2 of roundoff. Such a start is not shifted inward (Eq. 5.2).
EXACT_START = 1e-13

#: Lambda is divided by LAMBDA_FACTOR after a step that lowers the cost and multiplied by it
#: after one that does not (Eq. 4.13).
LAMBDA_FACTOR = 10.0

#: Lower limit of lambda: below it the damping is lost in the rounding of the diagonal.
LAMBDA_MIN = 1e-15

#: A failed step once lambda exceeds LAMBDA_MAX is a vanishing gradient step: the search
#: has reached a minimum to working precision and stops (converged).
LAMBDA_MAX = 1e12

#: The damping of an axis is lambda max(|A_uu|, DAMPING_FLOOR max_v |A_vv|): an axis that
#: barely moves the searched components still gets a finite, scale-free damping.
DAMPING_FLOOR = 1e-12

#: An axis whose normal-matrix diagonal A_uu = sum_k p_k (dw_k/ds_u)^2 is at most FREE_AXIS
#: times the largest one is free: the given components do not depend on s_u beyond the
#: rounding of the interpolation (its Jacobian column is below 1e-10 of the largest, and
#: rounding leaves ~1e-14). The step leaves a free axis where it is (its row and column of
#: the normal matrix decoupled, its gradient entry zero: the least-norm step), so a parameter
#: that the given components do not determine stays where the search started, in every
#: batching, instead of following the rounding of its derivative.
FREE_AXIS = 1e-20

#: How far (a fraction of the domain span) s* may lie outside the domain and still count as
#: inside: the search stops within its step tolerance of a target on the domain border.
DOMAIN_TOLERANCE = 0.05


def metric_scale(p: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The power of two per query by which the search divides its metric.

    Parameters
    ----------
    p : ndarray, shape (B, k)
        Metric weights of the searched components.
    reference : ndarray, shape (k,)
        The model's default metric of those components (Eq. 8.3, span^-2): the scale
        that makes the metric dimensionless.

    Returns
    -------
    ndarray, shape (B,)
        2^e with 2^e close to max_k p_k / reference_k; exactly 1 for the default metric,
        so default-metric searches see their metric unchanged. Dividing by a power of two
        is exact, so a metric scaled by c gives the search the same numbers up to the
        rounding of c itself.
    """
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        ratio = np.max(p / reference, axis=1, initial=0.0)
    exponent = np.frexp(ratio)[1] - 1  # ratio / 2^exponent in [1, 2)
    exponent[~(np.isfinite(ratio) & (ratio > 0))] = 0
    return np.ldexp(1.0, exponent)


def distance_scale(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """A power of two f per query that keeps its squared distances finite, else 1.

    The nearest-node ranking sums p_k (x_k - w_k)^2; for a target so far away that
    p_k x_k^2 would overflow, the ranking uses the metric p / f^2 with f near
    max_k sqrt(p_k) |x_k| (exact, and the ranking does not depend on a common factor).
    Ordinary queries (below 2^500) keep their metric as it is (f = 1).

    Parameters
    ----------
    x, p : ndarray, shape (B, k)
    """
    with np.errstate(over="ignore", invalid="ignore"):
        size = np.max(np.sqrt(p) * np.abs(x), axis=1, initial=0.0)
    exponent = np.frexp(size)[1]
    exponent[~(np.isfinite(size) & (exponent > 500))] = 0
    return np.ldexp(1.0, exponent)


def residuals(cost: np.ndarray, p: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """sqrt(E(s*) / sum_k p_k span_k^2): the RMS mismatch as a fraction of the spans.

    ``reference`` (the default metric, span^-2 per component) turns each weight p_k into
    the dimensionless p_k span_k^2; for the default metric that is 1, and the residual is
    sqrt(E / k), the RMS relative mismatch over sqrt(2). It does not change when the
    metric, or the components and the data together, are rescaled.

    Parameters
    ----------
    cost : ndarray, shape (B,)
    p : ndarray, shape (B, d)
        Metric weights (0 for unknown components).
    reference : ndarray, shape (d,)
    """
    scale = metric_scale(p, reference)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        weight = np.sum((p / scale[:, None]) / reference, axis=1)
        return np.sqrt((cost / scale) / weight)


def border_shifts(axis: np.ndarray) -> tuple[float, float]:
    """How far Eq. 5.2 moves a start on the first / last node of ``axis`` inward.

    One third of the axis span, at most one inter-node distance.
    """
    span = axis[-1] - axis[0]
    return min(span / 3.0, axis[1] - axis[0]), min(span / 3.0, axis[-1] - axis[-2])
