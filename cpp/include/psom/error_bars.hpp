// The error bar of an inverse answer: the model's forward sigma at s* carried through the
// implicit function theorem (psom._error_bars.propagate states it in NumPy; this is its
// well-conditioned case, the one a batch almost always is).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <utility>

#include "linalg.hpp"

namespace psom {

/// Doubles of scratch of answer_error for m parameters and d components.
inline std::size_t answer_error_work(index_t m, index_t d) {
    return static_cast<std::size_t>(3 * m * m + 2 * m * d);
}

/// One query: sigma (d) the forward error bar at s*, Jt (m x d) the transposed Jacobian
/// there, p (d) the metric (weight > 0: given). Writes e (d): 0 for the given components,
/// sqrt(sigma_j^2 + J_j Var(s*) J_j^T) for the others, Var(s*) = G diag(sigma_g^2) G^T with
/// G = (J^T P J)^-1 J^T P over the given rows. Returns false (e untouched) where J^T P J is
/// singular or its Frobenius condition is not below 1e12 (which bounds the 2-norm one): there
/// a parameter may be undetermined and the caller takes the pseudo-inverse and marks what
/// depends on it (the NumPy path). ``work``: answer_error_work(m, d) doubles. Allocation-free.
inline bool answer_error(index_t m, index_t d, const double* sigma, const double* Jt,
                         const double* p, double* e, double* work) {
    double* A = work;            // m x m: J^T P J, reduced to I by Gauss-Jordan
    double* Ainv = A + m * m;    // m x m
    double* cov = Ainv + m * m;  // m x m
    double* JtP = cov + m * m;   // m x d
    double* G = JtP + m * d;     // m x d
    for (index_t v = 0; v < m; ++v)
        for (index_t j = 0; j < d; ++j) JtP[v * d + j] = p[j] > 0 ? Jt[v * d + j] * p[j] : 0.0;
    double normA = 0.0;
    for (index_t u = 0; u < m; ++u)
        for (index_t v = 0; v < m; ++v) {
            double a = 0.0;
            for (index_t j = 0; j < d; ++j) a += JtP[u * d + j] * Jt[v * d + j];
            A[u * m + v] = a;
            normA += a * a;
        }
    // Gauss-Jordan with partial pivoting on [A | I]
    for (index_t u = 0; u < m; ++u)
        for (index_t v = 0; v < m; ++v) Ainv[u * m + v] = u == v ? 1.0 : 0.0;
    for (index_t c = 0; c < m; ++c) {
        index_t piv = c;
        for (index_t r = c + 1; r < m; ++r)
            if (std::fabs(A[r * m + c]) > std::fabs(A[piv * m + c])) piv = r;
        if (!(A[piv * m + c] != 0.0)) return false;  // singular (or NaN)
        if (piv != c)
            for (index_t v = 0; v < m; ++v) {
                std::swap(A[c * m + v], A[piv * m + v]);
                std::swap(Ainv[c * m + v], Ainv[piv * m + v]);
            }
        const double inv = 1.0 / A[c * m + c];
        for (index_t v = 0; v < m; ++v) {
            A[c * m + v] *= inv;
            Ainv[c * m + v] *= inv;
        }
        for (index_t r = 0; r < m; ++r) {
            if (r == c) continue;
            const double f = A[r * m + c];
            if (f == 0.0) continue;
            for (index_t v = 0; v < m; ++v) {
                A[r * m + v] -= f * A[c * m + v];
                Ainv[r * m + v] -= f * Ainv[c * m + v];
            }
        }
    }
    double normI = 0.0;
    for (index_t i = 0; i < m * m; ++i) normI += Ainv[i] * Ainv[i];
    const double condition = std::sqrt(normA) * std::sqrt(normI);
    if (!(condition < 1e12)) return false;  // also NaN / infinity
    for (index_t u = 0; u < m; ++u)
        for (index_t j = 0; j < d; ++j) {
            double g = 0.0;
            for (index_t v = 0; v < m; ++v) g += Ainv[u * m + v] * JtP[v * d + j];
            G[u * d + j] = g;
        }
    for (index_t u = 0; u < m; ++u)
        for (index_t v = 0; v < m; ++v) {
            double c = 0.0;
            for (index_t j = 0; j < d; ++j) c += G[u * d + j] * sigma[j] * sigma[j] * G[v * d + j];
            cov[u * m + v] = c;
        }
    for (index_t j = 0; j < d; ++j) {
        if (p[j] > 0) {
            e[j] = 0.0;
            continue;
        }
        double var = sigma[j] * sigma[j];
        for (index_t u = 0; u < m; ++u) {
            double row = 0.0;
            for (index_t v = 0; v < m; ++v) row += cov[u * m + v] * Jt[v * d + j];
            var += Jt[u * d + j] * row;
        }
        e[j] = std::sqrt(std::max(var, 0.0));
    }
    return true;
}

}  // namespace psom
