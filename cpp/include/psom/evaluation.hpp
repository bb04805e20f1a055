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

// U[0, a] = H(a) over axes first .. first + count - 1 (C order), U[1 + u, a] = dH/ds_u;
// grown axis by axis as an outer product in place (backwards: no unread entry is
// overwritten). Row stride ld.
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
        for (index_t a = size - 1; a >= 0; --a) {
            const index_t base = a * n;
            const double x0 = U[a];
            if (derivatives) {
                for (index_t u = 0; u < i; ++u) {
                    const double x = U[(1 + u) * ld + a];
                    for (index_t j = 0; j < n; ++j) U[(1 + u) * ld + base + j] = x * val[j];
                }
                for (index_t j = 0; j < n; ++j) U[(1 + i) * ld + base + j] = x0 * slo[j];
            }
            for (index_t j = 0; j < n; ++j) U[base + j] = x0 * val[j];
        }
        size *= n;
    }
}

// R (rows x cols) = U (rows x n) W (n x cols), all row-major and contiguous. Each entry
// sums over a = 0 .. n - 1 in order (the same bits as the plain triple loop); blocks of up
// to 4 rows x 8 columns are accumulated in registers, so W streams from cache once per 4
// rows instead of once per row.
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

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(PSOM_NO_AVX2)
#define PSOM_AVX2_GEMM 1
// The same blocks with AVX2 registers, for CPUs that have them (chosen at run time, so the
// package needs no -march). Every entry is still 0 + u_0 w_0 + u_1 w_1 + ... in order, each
// product rounded and then added (separate multiply and add, never a fused one): the same
// bits as gemm_rows on any CPU.
template <int Rows>
__attribute__((target("avx2"))) inline void gemm_rows_avx2(const double* U, index_t n,
                                                            const double* W, index_t cols,
                                                            double* R) {
    index_t j = 0;
    for (; j + 8 <= cols; j += 8) {
        __m256d lo[Rows], hi[Rows];
        for (int r = 0; r < Rows; ++r) lo[r] = hi[r] = _mm256_setzero_pd();
        for (index_t a = 0; a < n; ++a) {
            const double* Wa = W + a * cols + j;
            const __m256d w0 = _mm256_loadu_pd(Wa), w1 = _mm256_loadu_pd(Wa + 4);
            for (int r = 0; r < Rows; ++r) {
                const __m256d u = _mm256_set1_pd(U[r * n + a]);
                lo[r] = _mm256_add_pd(lo[r], _mm256_mul_pd(u, w0));
                hi[r] = _mm256_add_pd(hi[r], _mm256_mul_pd(u, w1));
            }
        }
        for (int r = 0; r < Rows; ++r) {
            _mm256_storeu_pd(R + r * cols + j, lo[r]);
            _mm256_storeu_pd(R + r * cols + j + 4, hi[r]);
        }
    }
    for (; j < cols; ++j) {
        double acc[Rows] = {};
        for (index_t a = 0; a < n; ++a)
            for (int r = 0; r < Rows; ++r) acc[r] += U[r * n + a] * W[a * cols + j];
        for (int r = 0; r < Rows; ++r) R[r * cols + j] = acc[r];
    }
}

// whether this CPU (and the OS, which must save the AVX registers) runs AVX2; asked once
inline bool has_avx2() {
    static const bool yes = [] {
        __builtin_cpu_init();  // (needed only before static constructors have run)
        return __builtin_cpu_supports("avx2") != 0;
    }();
    return yes;
}
#endif

// R = U W over rows: blocks of four rows, then the 1 to 3 left over, each block by the row
// kernel Kernel<Rows> (Kernel::template run<Rows>(U, n, W, cols, R)).
template <class Kernel>
inline void gemm_row_blocks(const double* U, index_t rows, index_t n, const double* W,
                            index_t cols, double* R) {
    index_t r = 0;
    for (; r + 4 <= rows; r += 4) Kernel::template run<4>(U + r * n, n, W, cols, R + r * cols);
    switch (rows - r) {
        case 3: Kernel::template run<3>(U + r * n, n, W, cols, R + r * cols); break;
        case 2: Kernel::template run<2>(U + r * n, n, W, cols, R + r * cols); break;
        case 1: Kernel::template run<1>(U + r * n, n, W, cols, R + r * cols); break;
        default: break;
    }
}

struct PlainRows {
    template <int Rows>
    static void run(const double* U, index_t n, const double* W, index_t cols, double* R) {
        gemm_rows<Rows>(U, n, W, cols, R);
    }
};

#ifdef PSOM_AVX2_GEMM
struct Avx2Rows {
    template <int Rows>
    static void run(const double* U, index_t n, const double* W, index_t cols, double* R) {
        gemm_rows_avx2<Rows>(U, n, W, cols, R);
    }
};
#endif

inline void small_gemm(const double* U, index_t rows, index_t n, const double* W, index_t cols,
                       double* R) {
#ifdef PSOM_AVX2_GEMM
    if (has_avx2()) return gemm_row_blocks<Avx2Rows>(U, rows, n, W, cols, R);
#endif
    gemm_row_blocks<PlainRows>(U, rows, n, W, cols, R);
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
    // w_kk = sum_a1 R[0, a1, kk] U1[0, a1] and its m derivatives, each summed over a1 in
    // order; R holds the components fastest (W's layout), so each step over a1 updates all
    // k components of a row at once (vectorised across components, the order of every sum
    // unchanged)
    for (index_t kk = 0; kk < k; ++kk) w[kk] = 0.0;
    if (derivatives)
        for (index_t i = 0; i < m * k; ++i) Jt[i] = 0.0;
    for (index_t a = 0; a < N1; ++a) {
        const double* R0 = R + a * k;
        const double u0 = U1[a];
        for (index_t kk = 0; kk < k; ++kk) w[kk] += R0[kk] * u0;
        if (!derivatives) continue;
        for (index_t c = 1; c < C1; ++c) {  // d/ds_u, u in group 1: a derivative row of U1
            const double uc = U1[c * N1 + a];
            double* J = Jt + (c - 1) * k;
            for (index_t kk = 0; kk < k; ++kk) J[kk] += R0[kk] * uc;
        }
        for (index_t c2 = 1; c2 < C2; ++c2) {  // u in group 2: a derivative row of R
            const double* Rc = R + c2 * cols + a * k;
            double* J = Jt + (split + c2 - 1) * k;
            for (index_t kk = 0; kk < k; ++kk) J[kk] += Rc[kk] * u0;
        }
    }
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
    // entry (c2, c1) of component kk: sum_a1 R[c2, a1, kk] U1[c1, a1], in order over a1
    auto entry = [&](index_t c2, index_t c1, index_t kk) {
        const double* Rc = R + c2 * cols + kk;
        const double* Uc = U1 + c1 * N1;
        double acc = 0.0;
        for (index_t a = 0; a < N1; ++a) acc += Rc[a * k] * Uc[a];
        return acc;
    };
    for (index_t kk = 0; kk < k; ++kk) {
        w[kk] = entry(0, 0, kk);
        for (index_t i = 0; i < p; ++i) Jt[i * k + kk] = entry(0, 1 + i, kk);
        for (index_t j = 0; j < q; ++j) Jt[(p + j) * k + kk] = entry(1 + j, 0, kk);
        for (index_t u = 0; u < m; ++u)
            for (index_t v = u; v < m; ++v) {
                double h;
                if (v < p)
                    h = entry(0, detail::pair_row(u, v, p), kk);
                else if (u >= p)
                    h = entry(detail::pair_row(u - p, v - p, q), 0, kk);
                else
                    h = entry(1 + (v - p), 1 + u, kk);
                H[(u * m + v) * k + kk] = h;
                H[(v * m + u) * k + kk] = h;
            }
    }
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
