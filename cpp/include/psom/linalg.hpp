// psom/linalg.hpp: the small dense kernels shared by the completion engine and the robot
// refinement. Header-only, C++17, no allocation, no third-party dependencies.
//
// Matrices are row-major views over caller-owned storage (`MatrixRef` / `ConstMatrixRef`,
// a pointer, the shape and a leading dimension), so a workspace allocated once per thread
// serves every query. The loops sum in the index order of the Python kernels they replace
// (psom.compiled, psom._robotics_compiled), so answers agree with them to rounding.
#ifndef PSOM_LINALG_HPP
#define PSOM_LINALG_HPP

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <utility>

namespace psom {

using index_t = std::ptrdiff_t;

/// A mutable row-major matrix view: element (r, c) at data[r * ld + c].
struct MatrixRef {
    double* data = nullptr;
    index_t rows = 0;
    index_t cols = 0;
    index_t ld = 0;  ///< leading dimension (>= cols)

    MatrixRef() = default;
    MatrixRef(double* d, index_t r, index_t c) : data(d), rows(r), cols(c), ld(c) {}
    MatrixRef(double* d, index_t r, index_t c, index_t l) : data(d), rows(r), cols(c), ld(l) {}
    double& operator()(index_t r, index_t c) const { return data[r * ld + c]; }
    double* row(index_t r) const { return data + r * ld; }
};

/// A read-only row-major matrix view.
struct ConstMatrixRef {
    const double* data = nullptr;
    index_t rows = 0;
    index_t cols = 0;
    index_t ld = 0;

    ConstMatrixRef() = default;
    ConstMatrixRef(const double* d, index_t r, index_t c) : data(d), rows(r), cols(c), ld(c) {}
    ConstMatrixRef(const double* d, index_t r, index_t c, index_t l)
        : data(d), rows(r), cols(c), ld(l) {}
    ConstMatrixRef(const MatrixRef& m)  // NOLINT(google-explicit-constructor): a view narrows
        : data(m.data), rows(m.rows), cols(m.cols), ld(m.ld) {}
    double operator()(index_t r, index_t c) const { return data[r * ld + c]; }
    const double* row(index_t r) const { return data + r * ld; }
};

/// x := M^-1 x by Gaussian elimination with partial pivoting; M (m x m) is overwritten.
///
/// A column without a nonzero pivot (M singular) gets x_c = 0, the minimum-norm answer
/// along that null direction, and the result is then false. Same semantics and
/// operation order as psom.compiled.pivoted_solve.
inline bool pivoted_solve(MatrixRef M, double* x) {
    const index_t m = M.rows;
    bool regular = true;
    for (index_t c = 0; c < m; ++c) {
        index_t pivot = c;
        for (index_t r = c + 1; r < m; ++r)
            if (std::abs(M(r, c)) > std::abs(M(pivot, c))) pivot = r;
        if (M(pivot, c) == 0.0) {  // then M(c, c) stays 0: no step along c
            regular = false;
            continue;
        }
        if (pivot != c) {
            for (index_t v = 0; v < m; ++v) std::swap(M(c, v), M(pivot, v));
            std::swap(x[c], x[pivot]);
        }
        for (index_t r = c + 1; r < m; ++r) {
            const double f = M(r, c) / M(c, c);
            for (index_t v = c; v < m; ++v) M(r, v) -= f * M(c, v);
            x[r] -= f * x[c];
        }
    }
    for (index_t c = m - 1; c >= 0; --c) {
        if (M(c, c) == 0.0) {
            x[c] = 0.0;
            continue;
        }
        double acc = x[c];
        for (index_t v = c + 1; v < m; ++v) acc -= M(c, v) * x[v];
        x[c] = acc / M(c, c);
    }
    return regular;
}

/// The same on a dense m x m array (leading dimension m).
inline bool pivoted_solve(double* M, double* x, index_t m) {
    return pivoted_solve(MatrixRef(M, m, m), x);
}

/// target[i] := source[i], i < n.
inline void copy_vector(const double* source, double* target, index_t n) {
    for (index_t i = 0; i < n; ++i) target[i] = source[i];
}

/// sum_i a[i] b[i], summed in index order.
inline double dot(const double* a, const double* b, index_t n) {
    double acc = 0.0;
    for (index_t i = 0; i < n; ++i) acc += a[i] * b[i];
    return acc;
}

/// M := A + lam * max(|A_uu|, floor) on the diagonal (the engine's scale-aware damping).
inline void damped(ConstMatrixRef A, double lam, double floor, MatrixRef M) {
    const index_t m = A.rows;
    for (index_t u = 0; u < m; ++u) {
        for (index_t v = 0; v < m; ++v) M(u, v) = A(u, v);
        M(u, u) += lam * std::max(std::abs(A(u, u)), floor);
    }
}

/// Normal equations over the ROWS of Jt (m x k): A = Jt P Jt^T (m x m, symmetric) and
/// g = Jt P r, with P = diag(p) (k), r (k). Each sum runs over kk in order.
inline void row_normal_equations(ConstMatrixRef Jt, const double* p, const double* r,
                                 MatrixRef A, double* g) {
    const index_t m = Jt.rows, k = Jt.cols;
    for (index_t u = 0; u < m; ++u) {
        const double* ju = Jt.row(u);
        double acc = 0.0;
        for (index_t kk = 0; kk < k; ++kk) acc += ju[kk] * p[kk] * r[kk];
        g[u] = acc;
        for (index_t v = 0; v <= u; ++v) {
            const double* jv = Jt.row(v);
            double s = 0.0;
            for (index_t kk = 0; kk < k; ++kk) s += ju[kk] * p[kk] * jv[kk];
            A(u, v) = s;
            A(v, u) = s;
        }
    }
}

/// Normal equations over the COLUMNS of J (k x m): A = J^T P J and g = J^T P r, the layout
/// of a robot Jacobian (6 x n). Each sum runs over the rows of J in order.
inline void column_normal_equations(ConstMatrixRef J, const double* p, const double* r,
                                    MatrixRef A, double* g) {
    const index_t k = J.rows, m = J.cols;
    for (index_t i = 0; i < m; ++i) {
        double acc = 0.0;
        for (index_t kk = 0; kk < k; ++kk) acc += J(kk, i) * p[kk] * r[kk];
        g[i] = acc;
        for (index_t c = i; c < m; ++c) {
            double s = 0.0;
            for (index_t kk = 0; kk < k; ++kk) s += J(kk, i) * p[kk] * J(kk, c);
            A(i, c) = s;
            A(c, i) = s;
        }
    }
}

}  // namespace psom

#endif  // PSOM_LINALG_HPP
