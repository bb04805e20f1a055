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
};

/// The PSOM manifold w(s) = sum_a prod_v l_{a_v}(s_v) w_a on a tensor-product lattice
/// (psom.evaluation.ManifoldEvaluator), for k chosen components.
///
/// The axes split into group 1 (the first (m + 1) / 2) and group 2 (the rest); with U_g
/// the group's tensor basis and its first derivatives,
///     R[c2, (kk, a1)] = sum_a2 U2[c2, a2] W[a2, (kk, a1)]   (one small GEMM),
///     w_kk = sum_a1 R[0, kk, a1] U1[0, a1], a derivative swapping in one derivative row.
/// The weights are packed as ManifoldEvaluator.packed_weights: W[a2, kk * N1 + a1].
class TensorEvaluator final : public Evaluator {
 public:
    TensorEvaluator() = default;

    /// From the axes' bases and packed weights (N2 x k N1, as ManifoldEvaluator packs them).
    TensorEvaluator(std::vector<LagrangeAxis> axes, const double* packed, index_t k)
        : axes_(std::move(axes)), k_(k) {
        init();
        W_.assign(packed, packed + N2_ * k_ * N1_);
    }

    /// From lattice weights (N x d, nodes in C order over the axes) and the components to
    /// evaluate (``columns``, k of them, each < d).
    static TensorEvaluator from_lattice(std::vector<LagrangeAxis> axes, const double* weights,
                                        index_t d, const std::vector<index_t>& columns) {
        TensorEvaluator e;
        e.axes_ = std::move(axes);
        e.k_ = static_cast<index_t>(columns.size());
        e.init();
        e.W_.assign(e.N2_ * e.k_ * e.N1_, 0.0);
        for (index_t a1 = 0; a1 < e.N1_; ++a1)
            for (index_t a2 = 0; a2 < e.N2_; ++a2)
                for (index_t kk = 0; kk < e.k_; ++kk) {
                    if (columns[kk] < 0 || columns[kk] >= d)
                        throw std::out_of_range("component index out of range");
                    e.W_[a2 * e.k_ * e.N1_ + kk * e.N1_ + a1] =
                        weights[(a1 * e.N2_ + a2) * d + columns[kk]];
                }
        return e;
    }

    index_t dims() const override { return m_; }
    index_t components() const override { return k_; }
    std::size_t work_size() const override {
        // values, slopes (m x n_max), U1 (C1 x N1), U2 (C2 x N2), R (C2 x k N1)
        return static_cast<std::size_t>(2 * m_ * n_max_ + (1 + split_) * N1_ +
                                        (1 + m_ - split_) * (N2_ + k_ * N1_));
    }
    const std::vector<LagrangeAxis>& axes() const { return axes_; }
    index_t split() const { return split_; }
    const std::vector<double>& packed_weights() const { return W_; }

    void evaluate(const double* s, double* w, double* Jt, double* work) const override {
        const bool derivatives = Jt != nullptr;
        const index_t C1 = derivatives ? 1 + split_ : 1;
        const index_t C2 = derivatives ? 1 + m_ - split_ : 1;
        double* values = work;
        double* slopes = values + m_ * n_max_;
        double* U1 = slopes + m_ * n_max_;
        double* U2 = U1 + (1 + split_) * N1_;
        double* R = U2 + (1 + m_ - split_) * N2_;
        for (index_t v = 0; v < m_; ++v)
            axes_[v].evaluate(s[v], values + v * n_max_, derivatives ? slopes + v * n_max_ : nullptr);
        stack(split_, m_ - split_, values, slopes, U2, N2_, derivatives);
        stack(0, split_, values, slopes, U1, N1_, derivatives);
        // R[:C2] = U2[:C2] W, the inner loop over W's contiguous rows
        const index_t cols = k_ * N1_;
        for (index_t c = 0; c < C2; ++c) {
            double* Rc = R + c * cols;
            for (index_t j = 0; j < cols; ++j) Rc[j] = 0.0;
            for (index_t a = 0; a < N2_; ++a) {
                const double u = U2[c * N2_ + a];
                const double* Wa = W_.data() + a * cols;
                for (index_t j = 0; j < cols; ++j) Rc[j] += u * Wa[j];
            }
        }
        for (index_t kk = 0; kk < k_; ++kk) {
            const double* R0 = R + kk * N1_;
            w[kk] = dot(R0, U1, N1_);
            for (index_t c = 1; c < C1; ++c) Jt[(c - 1) * k_ + kk] = dot(R0, U1 + c * N1_, N1_);
            for (index_t c2 = 1; c2 < C2; ++c2)
                Jt[(split_ + c2 - 1) * k_ + kk] = dot(R + c2 * cols + kk * N1_, U1, N1_);
        }
    }

 private:
    void init() {
        m_ = static_cast<index_t>(axes_.size());
        if (m_ < 1) throw std::invalid_argument("a manifold needs at least one axis");
        split_ = (m_ + 1) / 2;
        N1_ = N2_ = 1;
        n_max_ = 0;
        for (index_t v = 0; v < m_; ++v) {
            const index_t n = axes_[v].size();
            (v < split_ ? N1_ : N2_) *= n;
            n_max_ = std::max(n_max_, n);
        }
    }

    // U[0, a] = H(a) over axes first .. first + count - 1 (C order), U[1 + u, a] = dH/ds_u;
    // grown axis by axis as an outer product in place (backwards: no unread entry is
    // overwritten). Row stride ``ld``.
    void stack(index_t first, index_t count, const double* values, const double* slopes,
               double* U, index_t ld, bool derivatives) const {
        U[0] = 1.0;
        index_t size = 1;
        for (index_t i = 0; i < count; ++i) {
            const index_t v = first + i;
            const index_t n = axes_[v].size();
            const double* val = values + v * n_max_;
            const double* slo = slopes + v * n_max_;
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

    std::vector<LagrangeAxis> axes_;
    std::vector<double> W_;
    index_t m_ = 0, k_ = 0, split_ = 0, N1_ = 1, N2_ = 1, n_max_ = 0;
};

}  // namespace psom

#endif  // PSOM_EVALUATION_HPP
