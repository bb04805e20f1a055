// psom/basis.hpp: the one-dimensional Lagrange basis of one node axis in barycentric form,
// with first and second derivatives (psom.basis.LagrangeBasis), and the sliding windows of
// the Local-PSOM (psom.basis.SlidingLagrangeBasis). Header-only, C++17.
//
// Inside the node box the values are the second (true) barycentric formula
//     l_j(t) = (b_j / (t - x_j)) / sum_i b_i / (t - x_i),
// exact at the nodes, and the derivatives are l'(t)^T = l(t)^T D, l''(t)^T = l(t)^T D^2
// with the barycentric differentiation matrix D. Outside the box the product form
// (the barycentric sum cancels there), as psom.basis.barycentric does.
#ifndef PSOM_BASIS_HPP
#define PSOM_BASIS_HPP

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "linalg.hpp"

namespace psom {

/// The n Lagrange polynomials of one strictly increasing node axis.
struct LagrangeAxis {
    std::vector<double> nodes;  ///< x_0 < ... < x_{n-1}
    std::vector<double> bary;   ///< barycentric weights b_j (largest |b_j| = 1)
    std::vector<double> diff;   ///< D (n x n, row-major, row-vector convention l'^T = l^T D)
    std::vector<double> diff2;  ///< D^2 (n x n)

    index_t size() const { return static_cast<index_t>(nodes.size()); }

    /// The tables from the nodes, by the formulas of psom.basis.LagrangeBasis (so a model
    /// loaded in C++ evaluates as the Python one does, to rounding).
    static LagrangeAxis from_nodes(const double* x, index_t n) {
        if (n < 1) throw std::invalid_argument("a node axis needs at least one node");
        for (index_t i = 0; i < n; ++i)
            if (!std::isfinite(x[i]) || (i > 0 && !(x[i] > x[i - 1])))
                throw std::invalid_argument("node axis must be finite and strictly increasing");
        LagrangeAxis a;
        a.nodes.assign(x, x + n);
        std::vector<double> w(n, 1.0);
        // each factor scaled by 4 / (b - a): the product neither overflows nor underflows
        const double scale = n > 1 ? 4.0 / (x[n - 1] - x[0]) : 1.0;
        double largest = 0.0;
        for (index_t j = 0; j < n; ++j) {
            double prod = 1.0;
            for (index_t i = 0; i < n; ++i)
                prod *= (i == j ? 1.0 : (x[j] - x[i])) * scale;
            w[j] = 1.0 / prod;
            largest = std::max(largest, std::abs(w[j]));
        }
        a.bary.resize(n);
        for (index_t j = 0; j < n; ++j) a.bary[j] = w[j] / largest;
        a.diff.assign(n * n, 0.0);
        for (index_t i = 0; i < n; ++i) {
            double sum = 0.0;
            for (index_t j = 0; j < n; ++j) {
                if (i == j) continue;
                const double off = (w[j] / w[i]) / (x[i] - x[j]);
                a.diff[i * n + j] = off;
                sum += off;
            }
            a.diff[i * n + i] = -sum;
        }
        a.diff2.assign(n * n, 0.0);
        for (index_t i = 0; i < n; ++i)
            for (index_t j = 0; j < n; ++j) {
                double acc = 0.0;
                for (index_t l = 0; l < n; ++l) acc += a.diff[i * n + l] * a.diff[l * n + j];
                a.diff2[i * n + j] = acc;
            }
        return a;
    }

    /// The tables as given (psom.basis.LagrangeBasis's own arrays: bit-identical bases).
    /// ``diff2`` may be null (no second derivatives then).
    static LagrangeAxis from_tables(const double* x, const double* b, const double* D,
                                    const double* D2, index_t n) {
        LagrangeAxis a;
        a.nodes.assign(x, x + n);
        a.bary.assign(b, b + n);
        a.diff.assign(D, D + n * n);
        if (D2 != nullptr) a.diff2.assign(D2, D2 + n * n);
        return a;
    }

    /// values[j] = l_j(t); slopes[j] = l_j'(t) and second[j] = l_j''(t) unless null.
    /// Allocation-free.
    void evaluate(double t, double* values, double* slopes, double* second = nullptr) const {
        const index_t n = size();
        const double* x = nodes.data();
        if (t < x[0] || t > x[n - 1]) {  // the product form outside the node box
            for (index_t j = 0; j < n; ++j) {
                double value = 1.0, first = 0.0, sq = 0.0;
                for (index_t i = 0; i < n; ++i) {
                    if (i == j) continue;
                    value *= (t - x[i]) / (x[j] - x[i]);
                    const double r = 1.0 / (t - x[i]);
                    first += r;
                    sq += r * r;
                }
                values[j] = value;
                if (slopes != nullptr) slopes[j] = value * first;
                if (second != nullptr) second[j] = value * (first * first - sq);
            }
            return;
        }
        index_t hit = -1;
        double total = 0.0;
        for (index_t j = 0; j < n; ++j) {
            const double gap = t - x[j];
            if (gap == 0.0) {
                hit = j;
                break;
            }
            values[j] = bary[j] / gap;
            total += values[j];
        }
        if (hit < 0 && (!std::isfinite(total) || total == 0.0)) {
            // the denominator over- or underflowed: t sits on a node to working precision
            hit = 0;
            for (index_t j = 1; j < n; ++j)
                if (std::abs(t - x[j]) < std::abs(t - x[hit])) hit = j;
        }
        if (hit >= 0) {
            for (index_t j = 0; j < n; ++j) values[j] = 0.0;
            values[hit] = 1.0;
        } else {
            for (index_t j = 0; j < n; ++j) values[j] /= total;
        }
        if (slopes != nullptr) row_times(values, diff.data(), n, slopes);
        if (second != nullptr) row_times(values, diff2.data(), n, second);
    }

 private:
    // out^T = v^T M, summed over i in order
    static void row_times(const double* v, const double* M, index_t n, double* out) {
        for (index_t j = 0; j < n; ++j) {
            double acc = 0.0;
            for (index_t i = 0; i < n; ++i) acc += v[i] * M[i * n + j];
            out[j] = acc;
        }
    }
};

/// The windows of n' consecutive nodes of one axis (Local-PSOM, psom.basis.
/// SlidingLagrangeBasis): window c holds nodes c .. c + n' - 1, with its own basis.
struct SlidingAxis {
    std::vector<double> nodes;          ///< the whole axis
    index_t width = 0;                  ///< n'
    std::vector<LagrangeAxis> windows;  ///< one basis per window start (nodes.size() - n' + 1)

    index_t count() const { return static_cast<index_t>(windows.size()); }
};

}  // namespace psom

#endif  // PSOM_BASIS_HPP
