// psom/evaluation.hpp: w(s) and its Jacobian behind a small interface (psom::Evaluator),
// and its tensor-product implementation, the two-group contraction of psom.evaluation.
// Header-only, C++17.
//
// The search (completion.hpp) sees a manifold only through psom::Evaluator: its dimension m,
// its number of components k, the size of the scratch one evaluation needs, and
// evaluate(s, w, Jt). A second manifold family (a kernel expansion, say) is another
// Evaluator; nothing in the search changes.
#ifndef PSOM_EVALUATION_HPP
#define PSOM_EVALUATION_HPP

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <utility>
#include <vector>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#endif

#include "basis.hpp"
#include "linalg.hpp"

namespace psom {

/// A smooth map w: R^m -> R^k that the search can evaluate with its Jacobian.
///
/// Implementations are immutable after construction and thread-safe: every call works
/// in the caller's scratch (``work``, at least work_size() doubles), so one Evaluator
/// serves any number of threads without locks or allocation.
class Evaluator {
 public:
    virtual ~Evaluator() = default;
    /// m, the number of parameters s.
    virtual index_t dims() const = 0;
    /// k, the number of components of w.
    virtual index_t components() const = 0;
    /// Doubles of scratch one evaluate() call needs.
    virtual std::size_t work_size() const = 0;
    /// w (k) at s (m) and, unless Jt is null, the transposed Jacobian Jt (m x k, row u =
    /// dw/ds_u). Allocation-free.
    virtual void evaluate(const double* s, double* w, double* Jt, double* work) const = 0;

    /// Whether evaluate_hessian is implemented (the full-Hessian search needs it).
    virtual bool has_hessian() const { return false; }
    /// Doubles of scratch one evaluate_hessian() call needs.
    virtual std::size_t hessian_work_size() const { return 0; }
    /// w, Jt and the second derivatives H (m x m x k: H[(u m + v) k + kk] =
    /// d2 w_kk / ds_u ds_v, symmetric). Allocation-free.
    virtual void evaluate_hessian(const double* s, double* w, double* Jt, double* H,
                                  double* work) const {
        (void)s, (void)w, (void)Jt, (void)H, (void)work;
        throw std::logic_error("this Evaluator has no second derivatives");
    }
};

/// The shape of a tensor-product lattice as the contraction reads it.
struct TensorShape {
    index_t m = 0;      ///< axes
    index_t split = 0;  ///< axes of group 1: the first (m + 1) / 2
    index_t N1 = 1;     ///< nodes of group 1
    index_t N2 = 1;     ///< nodes of group 2
    index_t n_max = 0;  ///< most nodes on one axis

    template <class Axes>
    static TensorShape of(const Axes& axes, index_t m) {
        TensorShape t;
        t.m = m;
        t.split = (m + 1) / 2;
        for (index_t v = 0; v < m; ++v) {
            const index_t n = axes[v]->size();
            (v < t.split ? t.N1 : t.N2) *= n;
            t.n_max = std::max(t.n_max, n);
        }
        return t;
    }
    /// Rows of a group's stack with second derivatives: value, p first, p (p + 1) / 2 second.
    static index_t combos2(index_t p) { return 1 + p + p * (p + 1) / 2; }
    /// Doubles of scratch of tensor_evaluate_hessian for k components.
    std::size_t hessian_work_size(index_t k) const {
        // values, slopes, second (m x n_max), U1 (C1 x N1), U2 (C2 x N2), R (C2 x k N1)
        const index_t C1 = combos2(split), C2 = combos2(m - split);
        return static_cast<std::size_t>(3 * m * n_max + C1 * N1 + C2 * (N2 + k * N1));
    }
    /// Doubles of scratch of tensor_evaluate for k components.
    std::size_t work_size(index_t k) const {
        // values, slopes (m x n_max), U1 (C1 x N1), U2 (C2 x N2), R (C2 x k N1)
        return static_cast<std::size_t>(2 * m * n_max + (1 + split) * N1 +
                                        (1 + m - split) * (N2 + k * N1));
    }
};

namespace detail {

// the value and the m first derivatives are contracted together (tensor_evaluate): a
// manifold has at most MAX_DOTS - 1 axes
constexpr index_t MAX_DOTS = 33;

// row[a n + j] = row[a] f[j] for a < S, j < n: one more axis of an outer product, in place
// (backwards: no unread entry is overwritten). N > 0: n == N known when compiled (the
// common small axes: the loop over j unrolled, f in registers).
template <int N = 0>
inline void expand(double* __restrict row, index_t S, const double* __restrict f, index_t n) {
    if (N > 0) n = N;
    for (index_t a = S - 1; a >= 0; --a) {
        const double x = row[a];
        double* out = row + a * n;
        for (index_t j = n - 1; j >= 0; --j) out[j] = x * f[j];
    }
}

// out[a n + j] = row[a] f[j] for a < S, j < n
template <int N = 0>
inline void outer(double* __restrict out, const double* __restrict row, index_t S,
                  const double* __restrict f, index_t n) {
    if (N > 0) n = N;
    for (index_t a = 0; a < S; ++a) {
        const double x = row[a];
        for (index_t j = 0; j < n; ++j) out[a * n + j] = x * f[j];
    }
}

// one axis of the group's stack (group_stack below), n nodes
template <int N>
inline void stack_axis(double* U, index_t ld, index_t i, index_t size, const double* val,
                       const double* slo, index_t n, bool derivatives) {
    if (derivatives) {
        for (index_t u = 0; u < i; ++u) expand<N>(U + (1 + u) * ld, size, val, n);
        outer<N>(U + (1 + i) * ld, U, size, slo, n);
    }
    expand<N>(U, size, val, n);
}

// U[0, a] = H(a) over axes first .. first + count - 1 (C order), U[1 + u, a] = dH/ds_u (row
// stride ld). Every row is the outer product of one factor per axis (its values, or its
// slopes along the row's derivative), multiplied from the first axis on, grown axis by
// axis; the row of d/ds_i starts as the value row's prefix before axis i.
inline void group_stack(const LagrangeAxis* const* axes, index_t first, index_t count,
                        index_t n_max, const double* values, const double* slopes, double* U,
                        index_t ld, bool derivatives) {
    U[0] = 1.0;
    index_t size = 1;
    for (index_t i = 0; i < count; ++i) {
        const index_t v = first + i;
        const index_t n = axes[v]->size();
        const double* val = values + v * n_max;
        const double* slo = slopes + v * n_max;
        switch (n) {
            case 2: stack_axis<2>(U, ld, i, size, val, slo, n, derivatives); break;
            case 3: stack_axis<3>(U, ld, i, size, val, slo, n, derivatives); break;
            case 4: stack_axis<4>(U, ld, i, size, val, slo, n, derivatives); break;
            case 5: stack_axis<5>(U, ld, i, size, val, slo, n, derivatives); break;
            default: stack_axis<0>(U, ld, i, size, val, slo, n, derivatives); break;
        }
        size *= n;
    }
}

// ---------------------------------------------------------------- the two small kernels
//
// The contraction is two kernels: a small GEMM, R = U W, and "dots", rows of k sums
// out[kk] = sum_a R[a k + kk] U[a]. Each comes twice, chosen once per process at run time
// (fused()): on x86-64 CPUs with AVX2 and FMA, AVX2 registers and fused multiply-adds;
// elsewhere (or built with PSOM_NO_AVX2) portable loops with separate multiply and add.
//
// Either way every entry is one chain over the summation index in order, 0 + u_0 w_0 +
// u_1 w_1 + ..., each step fused (one rounding) or not (two), whatever the call around it:
// how many rows are evaluated together, which register block or SIMD lane the entry falls
// in, the masked tail. So on one CPU an entry has the same bits in every call (the values of
// a values-only evaluation are those of an evaluation with the Jacobian or the Hessian, and
// a query's answer does not depend on its batch), and two CPUs, or the two kernels, agree to
// rounding.

// R (rows x cols) = U (rows x n) W (n x cols), all row-major and contiguous; portable:
// blocks of up to 4 rows x 8 columns accumulated in registers, so W streams from cache once
// per 4 rows instead of once per row.
template <int Rows>
inline void gemm_rows(const double* U, index_t n, const double* W, index_t cols, double* R) {
    index_t j = 0;
    for (; j + 8 <= cols; j += 8) {
        double acc[Rows][8] = {};
        for (index_t a = 0; a < n; ++a) {
            const double* Wa = W + a * cols + j;
            for (int r = 0; r < Rows; ++r) {
                const double u = U[r * n + a];
                for (int c = 0; c < 8; ++c) acc[r][c] += u * Wa[c];
            }
        }
        for (int r = 0; r < Rows; ++r)
            for (int c = 0; c < 8; ++c) R[r * cols + j + c] = acc[r][c];
    }
    for (; j < cols; ++j) {
        double acc[Rows] = {};
        for (index_t a = 0; a < n; ++a)
            for (int r = 0; r < Rows; ++r) acc[r] += U[r * n + a] * W[a * cols + j];
        for (int r = 0; r < Rows; ++r) R[r * cols + j] = acc[r];
    }
}

inline void gemm_plain(const double* U, index_t rows, index_t n, const double* W, index_t cols,
                       double* R) {
    index_t r = 0;
    for (; r + 4 <= rows; r += 4) gemm_rows<4>(U + r * n, n, W, cols, R + r * cols);
    switch (rows - r) {
        case 3: gemm_rows<3>(U + r * n, n, W, cols, R + r * cols); break;
        case 2: gemm_rows<2>(U + r * n, n, W, cols, R + r * cols); break;
        case 1: gemm_rows<1>(U + r * n, n, W, cols, R + r * cols); break;
        default: break;
    }
}

/// One row of dots: out[kk] = sum_a R[a * k + kk] U[a] for kk < k, a = 0 .. n - 1 in order.
struct Dot {
    const double* R;
    const double* U;
    double* out;
};

inline void dots_plain(const Dot* dots, index_t count, index_t n, index_t k) {
    for (index_t t = 0; t < count; ++t) {
        const Dot& d = dots[t];
        for (index_t kk = 0; kk < k; ++kk) {
            double acc = 0.0;
            for (index_t a = 0; a < n; ++a) acc += d.R[a * k + kk] * d.U[a];
            d.out[kk] = acc;
        }
    }
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(PSOM_NO_AVX2)
#define PSOM_FMA_KERNELS 1
#define PSOM_FMA_TARGET __attribute__((target("avx2,fma")))
// every loop over a register block is unrolled: an accumulator array indexed by a loop
// variable would live in memory (GCC 12 otherwise keeps some blocks' arrays on the stack,
// storing every accumulator at every step: half the speed)
#define PSOM_UNROLL _Pragma("GCC unroll 16")

// whether this CPU (and the OS, which must save the AVX registers) runs AVX2 and FMA; asked
// once per process, so every evaluation of a process takes the same kernels
inline bool fused() {
    static const bool yes = [] {
        __builtin_cpu_init();  // (needed only before static constructors have run)
        return __builtin_cpu_supports("avx2") != 0 && __builtin_cpu_supports("fma") != 0;
    }();
    return yes;
}

// the first ``valid`` (1..4) lanes of a vector
PSOM_FMA_TARGET inline __m256i lanes(index_t valid) {
    return _mm256_cmpgt_epi64(_mm256_set1_epi64x(valid), _mm256_setr_epi64x(0, 1, 2, 3));
}

// R[:Rows, 0 .. 4 V) = U[:Rows] W[:, 0 .. 4 V), the last vector's lanes ``last`` only when
// Masked (no read or write beyond them). Rows x V accumulators stay in registers while W
// streams through once.
template <int Rows, int V, bool Masked>
PSOM_FMA_TARGET inline void fma_block(const double* U, index_t n, const double* W, index_t cols,
                                      double* R, __m256i last) {
    __m256d acc[Rows][V];
    PSOM_UNROLL for (int r = 0; r < Rows; ++r)
        PSOM_UNROLL for (int v = 0; v < V; ++v) acc[r][v] = _mm256_setzero_pd();
    for (index_t a = 0; a < n; ++a) {
        const double* Wa = W + a * cols;
        __m256d w[V];
        PSOM_UNROLL for (int v = 0; v < V; ++v)
            w[v] = (Masked && v == V - 1) ? _mm256_maskload_pd(Wa + 4 * v, last)
                                          : _mm256_loadu_pd(Wa + 4 * v);
        PSOM_UNROLL for (int r = 0; r < Rows; ++r) {
            const __m256d u = _mm256_broadcast_sd(U + r * n + a);
            PSOM_UNROLL for (int v = 0; v < V; ++v) acc[r][v] = _mm256_fmadd_pd(u, w[v], acc[r][v]);
        }
    }
    PSOM_UNROLL for (int r = 0; r < Rows; ++r)
        PSOM_UNROLL for (int v = 0; v < V; ++v) {
            if (Masked && v == V - 1)
                _mm256_maskstore_pd(R + r * cols + 4 * v, last, acc[r][v]);
            else
                _mm256_storeu_pd(R + r * cols + 4 * v, acc[r][v]);
        }
}

// Rows rows of R: blocks of V vectors (Rows V accumulators: enough independent chains to
// hide the FMA latency), then single vectors, then the masked tail
template <int Rows, int V>
PSOM_FMA_TARGET inline void fma_rows(const double* U, index_t n, const double* W, index_t cols,
                                     double* R) {
    const __m256i all = _mm256_set1_epi64x(-1);
    index_t j = 0;
    for (; j + 4 * V <= cols; j += 4 * V) fma_block<Rows, V, false>(U, n, W + j, cols, R + j, all);
    if (V > 2)
        for (; j + 8 <= cols; j += 8) fma_block<Rows, 2, false>(U, n, W + j, cols, R + j, all);
    for (; j + 4 <= cols; j += 4) fma_block<Rows, 1, false>(U, n, W + j, cols, R + j, all);
    if (j < cols) fma_block<Rows, 1, true>(U, n, W + j, cols, R + j, lanes(cols - j));
}

PSOM_FMA_TARGET inline void gemm_fma(const double* U, index_t rows, index_t n, const double* W,
                                     index_t cols, double* R) {
    index_t r = 0;
    for (; r + 4 <= rows; r += 4) fma_rows<4, 3>(U + r * n, n, W, cols, R + r * cols);
    switch (rows - r) {
        case 3: fma_rows<3, 4>(U + r * n, n, W, cols, R + r * cols); break;
        case 2: fma_rows<2, 6>(U + r * n, n, W, cols, R + r * cols); break;
        case 1: fma_rows<1, 8>(U + r * n, n, W, cols, R + r * cols); break;
        default: break;
    }
}

// G dots at once over components kk0 .. kk0 + 4 V (the last vector's lanes ``last`` only
// when Masked): G V chains, each summing over a in order
template <int G, int V, bool Masked>
PSOM_FMA_TARGET inline void fma_dots_block(const Dot* dots, index_t n, index_t k, index_t kk0,
                                           __m256i last) {
    __m256d acc[G][V];
    PSOM_UNROLL for (int g = 0; g < G; ++g)
        PSOM_UNROLL for (int v = 0; v < V; ++v) acc[g][v] = _mm256_setzero_pd();
    for (index_t a = 0; a < n; ++a)
        PSOM_UNROLL for (int g = 0; g < G; ++g) {
            const __m256d u = _mm256_broadcast_sd(dots[g].U + a);
            const double* Ra = dots[g].R + a * k + kk0;
            PSOM_UNROLL for (int v = 0; v < V; ++v) {
                const __m256d x = (Masked && v == V - 1) ? _mm256_maskload_pd(Ra + 4 * v, last)
                                                         : _mm256_loadu_pd(Ra + 4 * v);
                acc[g][v] = _mm256_fmadd_pd(x, u, acc[g][v]);
            }
        }
    PSOM_UNROLL for (int g = 0; g < G; ++g)
        PSOM_UNROLL for (int v = 0; v < V; ++v) {
            double* out = dots[g].out + kk0 + 4 * v;
            if (Masked && v == V - 1)
                _mm256_maskstore_pd(out, last, acc[g][v]);
            else
                _mm256_storeu_pd(out, acc[g][v]);
        }
}

template <int G, int V>
PSOM_FMA_TARGET inline void fma_dots_group(const Dot* dots, index_t n, index_t k, index_t kk0,
                                           bool masked, __m256i last) {
    if (masked)
        fma_dots_block<G, V, true>(dots, n, k, kk0, last);
    else
        fma_dots_block<G, V, false>(dots, n, k, kk0, last);
}

template <int G>
PSOM_FMA_TARGET inline void fma_dots_group(const Dot* dots, index_t n, index_t k, index_t kk0,
                                           index_t vectors, bool masked, __m256i last) {
    switch (vectors) {
        case 1: fma_dots_group<G, 1>(dots, n, k, kk0, masked, last); break;
        case 2: fma_dots_group<G, 2>(dots, n, k, kk0, masked, last); break;
        default: fma_dots_group<G, 3>(dots, n, k, kk0, masked, last); break;
    }
}

// the dots in groups of up to 4, over the components in slices of up to 12 (at most 12
// accumulators in registers)
PSOM_FMA_TARGET inline void dots_fma(const Dot* dots, index_t count, index_t n, index_t k) {
    for (index_t kk0 = 0; kk0 < k; kk0 += 12) {
        const index_t width = std::min<index_t>(12, k - kk0);
        const index_t vectors = (width + 3) / 4;
        const bool masked = width % 4 != 0;
        const __m256i last = lanes(width - 4 * (vectors - 1));
        index_t t = 0;
        for (; t + 4 <= count; t += 4) fma_dots_group<4>(dots + t, n, k, kk0, vectors, masked, last);
        switch (count - t) {
            case 3: fma_dots_group<3>(dots + t, n, k, kk0, vectors, masked, last); break;
            case 2: fma_dots_group<2>(dots + t, n, k, kk0, vectors, masked, last); break;
            case 1: fma_dots_group<1>(dots + t, n, k, kk0, vectors, masked, last); break;
            default: break;
        }
    }
}
#endif

/// R (rows x cols) = U (rows x n) W (n x cols), row-major and contiguous.
inline void small_gemm(const double* U, index_t rows, index_t n, const double* W, index_t cols,
                       double* R) {
#ifdef PSOM_FMA_KERNELS
    if (fused()) return gemm_fma(U, rows, n, W, cols, R);
#endif
    gemm_plain(U, rows, n, W, cols, R);
}

/// Every dot (count of them) over a = 0 .. n - 1, k components each.
inline void contract_dots(const Dot* dots, index_t count, index_t n, index_t k) {
#ifdef PSOM_FMA_KERNELS
    if (fused()) return dots_fma(dots, count, n, k);
#endif
    dots_plain(dots, count, n, k);
}

/// The name of the kernels this process runs ("avx2-fma" or "portable").
inline const char* kernels() {
#ifdef PSOM_FMA_KERNELS
    if (fused()) return "avx2-fma";
#endif
    return "portable";
}

}  // namespace detail

/// w (k) at s and, unless Jt is null, Jt (m x k) of the tensor-product manifold with the
/// axes' bases ``axes`` (m pointers) and weights W (N2 x N1 k, components fastest:
/// W[a2, a1 k + kk], TensorEvaluator's layout).
/// ``work``: shape.work_size(k) doubles. Allocation-free.
///
/// The axes split into group 1 (the first (m + 1) / 2) and group 2 (the rest); with U_g
/// the group's tensor basis and its first derivatives,
///     R[c2, (a1, kk)] = sum_a2 U2[c2, a2] W[a2, (a1, kk)]   (one small GEMM),
///     w_kk = sum_a1 R[0, a1, kk] U1[0, a1], a derivative swapping in one derivative row.
inline void tensor_evaluate(const LagrangeAxis* const* axes, const TensorShape& shape,
                            const double* W, index_t k, const double* s, double* w, double* Jt,
                            double* work) {
    const index_t m = shape.m, split = shape.split, N1 = shape.N1, N2 = shape.N2;
    const index_t n_max = shape.n_max;
    const bool derivatives = Jt != nullptr;
    const index_t C1 = derivatives ? 1 + split : 1;
    const index_t C2 = derivatives ? 1 + m - split : 1;
    double* values = work;
    double* slopes = values + m * n_max;
    double* U1 = slopes + m * n_max;
    double* U2 = U1 + (1 + split) * N1;
    double* R = U2 + (1 + m - split) * N2;
    for (index_t v = 0; v < m; ++v)
        axes[v]->evaluate(s[v], values + v * n_max, derivatives ? slopes + v * n_max : nullptr);
    detail::group_stack(axes, split, m - split, n_max, values, slopes, U2, N2, derivatives);
    detail::group_stack(axes, 0, split, n_max, values, slopes, U1, N1, derivatives);
    // R[:C2] = U2[:C2] W
    const index_t cols = k * N1;
    detail::small_gemm(U2, C2, N2, W, cols, R);
    // w_kk = sum_a1 R[0, a1, kk] U1[0, a1] and its m derivatives, each a row of dots over a1
    // (R holds the components fastest, W's layout: one step over a1 updates all k
    // components of a row at once)
    detail::Dot dots[detail::MAX_DOTS];
    index_t count = 0;
    dots[count++] = {R, U1, w};
    for (index_t c = 1; c < C1; ++c)  // d/ds_u, u in group 1: a derivative row of U1
        dots[count++] = {R, U1 + c * N1, Jt + (c - 1) * k};
    for (index_t c2 = 1; c2 < C2; ++c2)  // u in group 2: a derivative row of R
        dots[count++] = {R + c2 * cols, U1, Jt + (split + c2 - 1) * k};
    detail::contract_dots(dots, count, N1, k);
}

namespace detail {

// Row ``combo`` of a group's stack with second derivatives: the tensor product over the
// group's axes of each axis' values, or its slopes / second derivatives along the axes
// that the combination differentiates (combination order: value, d/ds_i, then
// d2/ds_i ds_j for i <= j, as psom.evaluation.multi_indices).
inline void combo_stack(const LagrangeAxis* const* axes, index_t first, index_t count,
                        index_t n_max, const double* values, const double* slopes,
                        const double* second, index_t i, index_t j, double* U) {
    // i, j: the differentiated axes of the group (-1: none)
    U[0] = 1.0;
    index_t size = 1;
    for (index_t l = 0; l < count; ++l) {
        const index_t v = first + l;
        const index_t n = axes[v]->size();
        const int order = (l == i) + (l == j);
        const double* f = (order == 0 ? values : order == 1 ? slopes : second) + v * n_max;
        for (index_t a = size - 1; a >= 0; --a) {
            const double x0 = U[a];
            for (index_t c = 0; c < n; ++c) U[a * n + c] = x0 * f[c];
        }
        size *= n;
    }
}

// Every row of a group's stack with second derivatives (row stride ld).
inline void hessian_stack(const LagrangeAxis* const* axes, index_t first, index_t count,
                          index_t n_max, const double* values, const double* slopes,
                          const double* second, double* U, index_t ld) {
    index_t row = 0;
    combo_stack(axes, first, count, n_max, values, slopes, second, -1, -1, U + ld * row++);
    for (index_t i = 0; i < count; ++i)
        combo_stack(axes, first, count, n_max, values, slopes, second, i, -1, U + ld * row++);
    for (index_t i = 0; i < count; ++i)
        for (index_t j = i; j < count; ++j)
            combo_stack(axes, first, count, n_max, values, slopes, second, i, j, U + ld * row++);
}

// Row of the pair (i <= j) among p axes in a stack with second derivatives.
inline index_t pair_row(index_t i, index_t j, index_t p) {
    return 1 + p + i * p - i * (i - 1) / 2 + (j - i);
}

}  // namespace detail

/// tensor_evaluate with the second derivatives too: w (k), Jt (m x k) and H (m x m x k,
/// H[(u m + v) k + kk]). ``work``: shape.hessian_work_size(k) doubles. Allocation-free.
/// Group 1 (p axes) and group 2 (q axes) stacks hold the value, the first and the second
/// derivatives; a mixed derivative across the groups is the product of a first-derivative
/// row of each.
inline void tensor_evaluate_hessian(const LagrangeAxis* const* axes, const TensorShape& shape,
                                    const double* W, index_t k, const double* s, double* w,
                                    double* Jt, double* H, double* work) {
    const index_t m = shape.m, p = shape.split, q = m - p, N1 = shape.N1, N2 = shape.N2;
    const index_t n_max = shape.n_max;
    const index_t C1 = TensorShape::combos2(p), C2 = TensorShape::combos2(q);
    double* values = work;
    double* slopes = values + m * n_max;
    double* second = slopes + m * n_max;
    double* U1 = second + m * n_max;
    double* U2 = U1 + C1 * N1;
    double* R = U2 + C2 * N2;
    for (index_t v = 0; v < m; ++v)
        axes[v]->evaluate(s[v], values + v * n_max, slopes + v * n_max, second + v * n_max);
    detail::hessian_stack(axes, p, q, n_max, values, slopes, second, U2, N2);
    detail::hessian_stack(axes, 0, p, n_max, values, slopes, second, U1, N1);
    const index_t cols = k * N1;
    detail::small_gemm(U2, C2, N2, W, cols, R);
    // entry (c2, c1): the row of dots sum_a1 R[c2, a1, kk] U1[c1, a1] over kk; H for u <= v
    // (each into H[u, v]), then mirrored
    // (contracted 64 rows at a time: no allocation for any m)
    detail::Dot dots[64];
    index_t t = 0;
    auto entry = [&](index_t c2, index_t c1, double* out) {
        dots[t++] = {R + c2 * cols, U1 + c1 * N1, out};
        if (t == 64) detail::contract_dots(dots, t, N1, k), t = 0;
    };
    entry(0, 0, w);
    for (index_t i = 0; i < p; ++i) entry(0, 1 + i, Jt + i * k);
    for (index_t j = 0; j < q; ++j) entry(1 + j, 0, Jt + (p + j) * k);
    for (index_t u = 0; u < m; ++u)
        for (index_t v = u; v < m; ++v) {
            double* h = H + (u * m + v) * k;
            if (v < p)
                entry(0, detail::pair_row(u, v, p), h);
            else if (u >= p)
                entry(detail::pair_row(u - p, v - p, q), 0, h);
            else
                entry(1 + (v - p), 1 + u, h);
        }
    detail::contract_dots(dots, t, N1, k);
    for (index_t u = 0; u < m; ++u)
        for (index_t v = u + 1; v < m; ++v)
            for (index_t kk = 0; kk < k; ++kk) H[(v * m + u) * k + kk] = H[(u * m + v) * k + kk];
}

/// The PSOM manifold w(s) = sum_a prod_v l_{a_v}(s_v) w_a on a tensor-product lattice
/// (psom.evaluation.ManifoldEvaluator) for k chosen components: tensor_evaluate on its own
/// bases and weights.
class TensorEvaluator final : public Evaluator {
 public:
    TensorEvaluator() = default;
    // copies and moves re-point the axis pointers at their own axes
    TensorEvaluator(const TensorEvaluator& o) : axes_(o.axes_), W_(o.W_), k_(o.k_) { rebind(); }
    TensorEvaluator(TensorEvaluator&& o) noexcept
        : axes_(std::move(o.axes_)), W_(std::move(o.W_)), k_(o.k_) {
        rebind();
    }
    TensorEvaluator& operator=(TensorEvaluator o) noexcept {
        axes_.swap(o.axes_);
        W_.swap(o.W_);
        k_ = o.k_;
        rebind();
        return *this;
    }

    /// From the axes' bases and packed weights (N2 x k N1, as ManifoldEvaluator packs
    /// them: packed[a2, kk N1 + a1], packed_size(axes, k) doubles); held components fastest.
    TensorEvaluator(std::vector<LagrangeAxis> axes, const double* packed, index_t k)
        : axes_(std::move(axes)), k_(k) {
        init();
        const index_t N1 = shape_.N1, N2 = shape_.N2;
        W_.assign(N2 * k_ * N1, 0.0);
        for (index_t a2 = 0; a2 < N2; ++a2)
            for (index_t kk = 0; kk < k_; ++kk)
                for (index_t a1 = 0; a1 < N1; ++a1)
                    W_[(a2 * N1 + a1) * k_ + kk] = packed[(a2 * k_ + kk) * N1 + a1];
    }

    /// Doubles of the packed weights of k components on these axes.
    static index_t packed_size(const std::vector<LagrangeAxis>& axes, index_t k) {
        index_t N = 1;
        for (const auto& a : axes) N *= a.size();
        return N * k;
    }

    /// From lattice weights (N x d, nodes in C order over the axes) and the components to
    /// evaluate (``columns``, k of them, each < d).
    static TensorEvaluator from_lattice(std::vector<LagrangeAxis> axes, const double* weights,
                                        index_t d, const std::vector<index_t>& columns) {
        TensorEvaluator e;
        e.axes_ = std::move(axes);
        e.k_ = static_cast<index_t>(columns.size());
        e.init();
        const index_t N1 = e.shape_.N1, N2 = e.shape_.N2, k = e.k_;
        for (index_t c : columns)
            if (c < 0 || c >= d) throw std::out_of_range("component index out of range");
        e.W_.assign(N2 * k * N1, 0.0);
        for (index_t a1 = 0; a1 < N1; ++a1)
            for (index_t a2 = 0; a2 < N2; ++a2)
                for (index_t kk = 0; kk < k; ++kk)
                    e.W_[(a2 * N1 + a1) * k + kk] = weights[(a1 * N2 + a2) * d + columns[kk]];
        return e;
    }

    index_t dims() const override { return shape_.m; }
    index_t components() const override { return k_; }
    std::size_t work_size() const override { return shape_.work_size(k_); }
    const std::vector<LagrangeAxis>& axes() const { return axes_; }
    const TensorShape& shape() const { return shape_; }
    /// The weights as tensor_evaluate reads them: W[a2, a1 k + kk] (N2 x N1 k).
    const std::vector<double>& weights() const { return W_; }

    void evaluate(const double* s, double* w, double* Jt, double* work) const override {
        tensor_evaluate(pointers_.data(), shape_, W_.data(), k_, s, w, Jt, work);
    }
    /// Second derivatives need every axis' D^2 table (LagrangeAxis::diff2).
    bool has_hessian() const override {
        for (const auto& a : axes_)
            if (a.diff2.size() != static_cast<std::size_t>(a.size() * a.size())) return false;
        return true;
    }
    std::size_t hessian_work_size() const override { return shape_.hessian_work_size(k_); }
    void evaluate_hessian(const double* s, double* w, double* Jt, double* H,
                          double* work) const override {
        tensor_evaluate_hessian(pointers_.data(), shape_, W_.data(), k_, s, w, Jt, H, work);
    }

 private:
    void init() {
        if (axes_.empty()) throw std::invalid_argument("a manifold needs at least one axis");
        if (static_cast<index_t>(axes_.size()) >= detail::MAX_DOTS)
            throw std::invalid_argument("a manifold has at most 32 axes");
        rebind();
    }
    void rebind() noexcept {
        pointers_.clear();
        for (const auto& a : axes_) pointers_.push_back(&a);
        shape_ = TensorShape::of(pointers_, static_cast<index_t>(axes_.size()));
    }

    std::vector<LagrangeAxis> axes_;
    std::vector<const LagrangeAxis*> pointers_;
    std::vector<double> W_;
    TensorShape shape_;
    index_t k_ = 0;
};

}  // namespace psom

#endif  // PSOM_EVALUATION_HPP
