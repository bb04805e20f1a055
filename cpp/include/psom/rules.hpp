// psom/rules.hpp: the constants and the small decision rules of the best-match search,
// mirrored from psom.rules (the one Python definition). tests/test_core.py checks that every
// constant here equals its psom.rules counterpart, so the two cannot drift apart.
#ifndef PSOM_RULES_HPP
#define PSOM_RULES_HPP

#include <algorithm>
#include <cmath>

#include "linalg.hpp"

namespace psom {
namespace rules {

/// A cost at most COST_ROUNDING * sum_k p_k x_k^2 is an exact match to rounding.
constexpr double COST_ROUNDING = 1e-30;
/// A query within EXACT_START * sum_k p_k x_k^2 of its start node matches it (no Eq. 5.2 shift).
constexpr double EXACT_START = 1e-13;
/// Lambda / LAMBDA_FACTOR after a step that lowers the cost, * LAMBDA_FACTOR otherwise.
constexpr double LAMBDA_FACTOR = 10.0;
/// Lower limit of lambda.
constexpr double LAMBDA_MIN = 1e-15;
/// A failed step with lambda above LAMBDA_MAX: a minimum to working precision (converged).
constexpr double LAMBDA_MAX = 1e12;
/// The damping of axis u is lambda max(|A_uu|, DAMPING_FLOOR max_v |A_vv|).
constexpr double DAMPING_FLOOR = 1e-12;
/// An axis with A_uu <= FREE_AXIS max_v A_vv is free: the given components do not depend on
/// it beyond rounding, and the step leaves it where it is (least norm).
constexpr double FREE_AXIS = 1e-20;
/// How far (a fraction of the domain span) s* may lie outside the domain and count as inside.
constexpr double DOMAIN_TOLERANCE = 0.05;

/// psom.rules.metric_scale of one query: 2^e close to max_k p_k / reference_k, else 1.
inline double metric_scale(const double* p, const double* reference, index_t k) {
    double ratio = 0.0;
    for (index_t kk = 0; kk < k; ++kk) ratio = std::max(ratio, p[kk] / reference[kk]);
    if (!(std::isfinite(ratio) && ratio > 0.0)) return 1.0;
    int exponent = 0;
    std::frexp(ratio, &exponent);
    return std::ldexp(1.0, exponent - 1);
}

/// psom.rules.distance_scale of one query: a power of two f that keeps the squared
/// distances finite (near max_k sqrt(p_k) |x_k| beyond 2^500), else 1.
inline double distance_scale(const double* x, const double* p, index_t k) {
    double size = 0.0;
    for (index_t kk = 0; kk < k; ++kk) size = std::max(size, std::sqrt(p[kk]) * std::abs(x[kk]));
    if (!std::isfinite(size)) return 1.0;
    int exponent = 0;
    std::frexp(size, &exponent);
    return exponent > 500 ? std::ldexp(1.0, exponent) : 1.0;
}

/// psom.rules.border_shifts: how far Eq. 5.2 moves a start on the first / last node inward.
inline void border_shifts(const double* axis, index_t n, double& low, double& high) {
    if (n < 2) {
        low = high = 0.0;
        return;
    }
    const double span = axis[n - 1] - axis[0];
    low = std::min(span / 3.0, axis[1] - axis[0]);
    high = std::min(span / 3.0, axis[n - 1] - axis[n - 2]);
}

/// The held-axes rule (psom._rules notes; tests/reference_engine.py held_axes) for one axis:
/// on a face of the box with a step out of it.
inline bool held_axis(double s, double delta, double lower, double upper) {
    return (s <= lower && delta < 0.0) || (s >= upper && delta > 0.0);
}

}  // namespace rules
}  // namespace psom

#endif  // PSOM_RULES_HPP
