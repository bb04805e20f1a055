// psom/kernel.hpp: a kernel manifold w(s) = sum_i c_i phi(r_i(s)) + sum_j b_j p_j(s) behind
// psom::Evaluator, so the completion (completion.hpp) searches it as it searches a lattice.
// Header-only, C++17.
//
// r_i(s) = sqrt(sum_v ((s_v - z_iv) / l_v)^2) is the distance to centre z_i in per-axis
// length scales l; p_j are the monomials of degree <= 1 in t_v = (s_v - o_v) / h_v (the
// constant, then t_1 .. t_m), scaled so the polynomial block stays well conditioned. Every
// family's radial derivative is written as dphi/ds_v = psi(r) (s_v - z_iv) / l_v^2 with psi
// finite at r = 0, so the Jacobian needs no division by r.
//
// A component may instead be a parameter (w_j(s) = s_v exactly: the joint angles of a
// from_function model); it is evaluated as such, never through the expansion.
#ifndef PSOM_KERNEL_HPP
#define PSOM_KERNEL_HPP

#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <vector>

#include "evaluation.hpp"
#include "linalg.hpp"

namespace psom {

/// The radial functions (psom.kernel.FAMILIES: the same codes).
enum class KernelFamily : int {
    gaussian = 0,    ///< exp(-r^2 / 2)
    matern32 = 1,    ///< (1 + sqrt3 r) exp(-sqrt3 r)
    matern52 = 2,    ///< (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)
    cubic = 3,       ///< r^3 (polyharmonic, conditionally positive definite of order 2)
    thin_plate = 4,  ///< r^2 log r (polyharmonic, order 2)
};

namespace detail {
// sum_i a_i b_i in four interleaved partial sums (i mod 4), added in a fixed order: the
// same bits on every machine, and four independent chains instead of one latency-bound one
inline double kernel_dot(const double* a, const double* b, index_t n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    index_t i = 0;
    for (; i + 4 <= n; i += 4) {
        s0 += a[i] * b[i];
        s1 += a[i + 1] * b[i + 1];
        s2 += a[i + 2] * b[i + 2];
        s3 += a[i + 3] * b[i + 3];
    }
    for (; i < n; ++i) s0 += a[i] * b[i];
    return (s0 + s1) + (s2 + s3);
}
}  // namespace detail

/// phi(r) and psi(r) = phi'(r) / r from r^2 (psi's limit at r = 0 where it has one; the
/// thin plate's psi = 2 log r + 1 diverges there, but psi (s_v - z_v) -> 0, so 0 is used).
inline void kernel_radial(KernelFamily f, double r2, double& phi, double& psi) {
    switch (f) {
        case KernelFamily::gaussian: {
            phi = std::exp(-0.5 * r2);
            psi = -phi;
            return;
        }
        case KernelFamily::matern32: {
            const double a = std::sqrt(3.0 * r2), e = std::exp(-a);
            phi = (1.0 + a) * e;
            psi = -3.0 * e;
            return;
        }
        case KernelFamily::matern52: {
            const double a = std::sqrt(5.0 * r2), e = std::exp(-a);
            phi = (1.0 + a + (5.0 / 3.0) * r2) * e;
            psi = -(5.0 / 3.0) * (1.0 + a) * e;
            return;
        }
        case KernelFamily::cubic: {
            const double r = std::sqrt(r2);
            phi = r2 * r;
            psi = 3.0 * r;
            return;
        }
        case KernelFamily::thin_plate: {
            if (r2 <= 0.0) {
                phi = 0.0;
                psi = 0.0;
                return;
            }
            const double lg = 0.5 * std::log(r2);
            phi = r2 * lg;
            psi = 2.0 * lg + 1.0;
            return;
        }
    }
    throw std::invalid_argument("psom::kernel_radial: unknown kernel family");
}

/// The kernel manifold's evaluation (immutable, thread-safe, allocation-free).
class KernelEvaluator final : public Evaluator {
 public:
    /// ``centres`` (N x m), ``scales`` l (m, > 0), ``coefficients`` C (N x k, row i the c_i
    /// of every component), ``poly`` B (q x k, q = 0, 1 or 1 + m: none, constant, linear)
    /// with the monomials' offset o and half-width h (m each), ``axis_of`` (k): the axis
    /// a parameter component copies, or -1 (the expansion). All row-major, copied.
    KernelEvaluator(KernelFamily family, index_t N, index_t m, index_t k, const double* centres,
                    const double* scales, const double* coefficients, index_t q,
                    const double* poly, const double* offset, const double* half,
                    const index_t* axis_of)
        : family_(family), N_(N), m_(m), k_(k), q_(q),
          centres_(centres, centres + N * m),
          inv_l2_(m), CT_(N * k), B_(poly, poly + q * k),
          offset_(offset, offset + m), inv_h_(m), axis_of_(axis_of, axis_of + k) {
        if (N < 1 || m < 1 || k < 1)
            throw std::invalid_argument("KernelEvaluator: N, m, k must be >= 1");
        if (q != 0 && q != 1 && q != 1 + m)
            throw std::invalid_argument("KernelEvaluator: q must be 0, 1 or 1 + m");
        for (index_t v = 0; v < m; ++v) {
            if (!(scales[v] > 0.0) || !std::isfinite(scales[v]) || !(half[v] > 0.0))
                throw std::invalid_argument("KernelEvaluator: scales and half-widths must be > 0");
            inv_l2_[v] = 1.0 / (scales[v] * scales[v]);
            inv_h_[v] = 1.0 / half[v];
        }
        for (index_t j = 0; j < k; ++j)
            if (axis_of_[j] < -1 || axis_of_[j] >= m)
                throw std::invalid_argument("KernelEvaluator: axis_of must be -1 or an axis");
        // component-major (k x N): every sum below is a contiguous dot product over centres
        for (index_t i = 0; i < N; ++i)
            for (index_t j = 0; j < k; ++j) CT_[j * N + i] = coefficients[i * k + j];
    }

    index_t dims() const override { return m_; }
    index_t components() const override { return k_; }
    index_t centres() const { return N_; }
    KernelFamily family() const { return family_; }
    /// phi (N) and G (m x N): G[u, i] = dphi_i / ds_u
    std::size_t work_size() const override { return static_cast<std::size_t>((1 + m_) * N_); }

    void evaluate(const double* s, double* w, double* Jt, double* work) const override {
        const index_t N = N_, m = m_, k = k_;
        double* phi = work;
        double* G = work + N;
        for (index_t i = 0; i < N; ++i) {
            const double* z = centres_.data() + i * m;
            double r2 = 0.0;
            for (index_t v = 0; v < m; ++v) {
                const double dv = s[v] - z[v];
                r2 += dv * dv * inv_l2_[v];
            }
            double psi;
            kernel_radial(family_, r2, phi[i], psi);
            if (Jt != nullptr)
                for (index_t u = 0; u < m; ++u) G[u * N + i] = psi * (s[u] - z[u]) * inv_l2_[u];
        }
        // w_j = sum_i C[i, j] phi_i + the polynomial
        for (index_t j = 0; j < k; ++j) w[j] = detail::kernel_dot(CT_.data() + j * N, phi, N);
        if (q_ > 0) {
            for (index_t j = 0; j < k; ++j) w[j] += B_[j];
            if (q_ > 1)
                for (index_t v = 0; v < m; ++v) {
                    const double t = (s[v] - offset_[v]) * inv_h_[v];
                    const double* b = B_.data() + (1 + v) * k;
                    for (index_t j = 0; j < k; ++j) w[j] += t * b[j];
                }
        }
        if (Jt != nullptr) {
            for (index_t u = 0; u < m; ++u) {
                double* row = Jt + u * k;
                for (index_t j = 0; j < k; ++j) row[j] = detail::kernel_dot(G + u * N, CT_.data() + j * N, N);
                if (q_ > 1) {
                    const double* b = B_.data() + (1 + u) * k;
                    for (index_t j = 0; j < k; ++j) row[j] += inv_h_[u] * b[j];
                }
            }
        }
        for (index_t j = 0; j < k; ++j) {  // parameter components: s_v exactly
            const index_t v = axis_of_[j];
            if (v < 0) continue;
            w[j] = s[v];
            if (Jt != nullptr)
                for (index_t u = 0; u < m; ++u) Jt[u * k + j] = u == v ? 1.0 : 0.0;
        }
    }

 private:
    KernelFamily family_;
    index_t N_, m_, k_, q_;
    std::vector<double> centres_, inv_l2_, CT_, B_, offset_, inv_h_;
    std::vector<index_t> axis_of_;
};

}  // namespace psom

#endif  // PSOM_KERNEL_HPP
