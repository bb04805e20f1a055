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

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "evaluation.hpp"
#include "linalg.hpp"

namespace psom {

/// The radial functions (psom._kernel.FAMILIES: the same codes).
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
// (the AVX2 contraction below keeps exactly these four sums, one per lane)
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

// exp(x) for x <= 0 (NaN stays NaN), in operations the AVX2 lanes below repeat one for one
// (separate multiplies and adds, no libm), so both give the same bits: x = n ln2 + r with
// |r| <= ln2 / 2 (Cody-Waite, ln2 in two parts), exp(r) by its Taylor polynomial of
// degree 13 (truncation below 5e-18 relative) in Estrin's scheme (a dependency chain of
// four multiply-adds instead of Horner's thirteen: the evaluation is latency-bound), times
// 2^n as two powers of two (each a normal number down to n = -1076, so the subnormal
// results round once more; below about -745 the product is 0). Within 2 ulp of the
// correctly rounded value where the result is normal (tests/cpp/kernel_bits.cpp checks).
constexpr double kExpLog2e = 1.4426950408889634074;
constexpr double kExpLn2Hi = 6.93147180369123816490e-01;  // 32 significant bits: n ln2_hi exact
constexpr double kExpLn2Lo = 1.90821492927058770002e-10;
constexpr double kExpFloor = -746.0;                        // exp(-746) = 0 in double
constexpr double kExpShift = 4503599627370496.0;            // 2^52: integer bits of e + 2^52
// 1 / j!, j = 0 .. 13
constexpr double kExpCoef[14] = {1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0,
                                 1.0 / 720.0, 1.0 / 5040.0, 1.0 / 40320.0, 1.0 / 362880.0,
                                 1.0 / 3628800.0, 1.0 / 39916800.0, 1.0 / 479001600.0,
                                 1.0 / 6227020800.0};

inline double pow2_of_integral(double e_biased) {  // 2^(e - 1023) for integral e in [1, 2046]
    const double t = e_biased + kExpShift;
    std::uint64_t bits;
    std::memcpy(&bits, &t, 8);
    bits <<= 52;
    double out;
    std::memcpy(&out, &bits, 8);
    return out;
}

inline double exp_nonpositive(double x) {
    x = kExpFloor > x ? kExpFloor : x;  // NaN passes (as _mm256_max_pd(floor, x) lets it)
    const double n = std::nearbyint(x * kExpLog2e);
    const double r = (x - n * kExpLn2Hi) - n * kExpLn2Lo;
    const double* c = kExpCoef;
    const double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
    const double a0 = c[0] + r * c[1], a1 = c[2] + r * c[3], a2 = c[4] + r * c[5],
                 a3 = c[6] + r * c[7], a4 = c[8] + r * c[9], a5 = c[10] + r * c[11],
                 a6 = c[12] + r * c[13];
    const double b0 = a0 + r2 * a1, b1 = a2 + r2 * a3, b2 = a4 + r2 * a5;
    const double p = (b0 + r4 * b1) + r8 * (b2 + r4 * a6);
    const double n1 = std::trunc(n * 0.5), n2 = n - n1;
    return (p * pow2_of_integral(n1 + 1023.0)) * pow2_of_integral(n2 + 1023.0);
}

}  // namespace detail

/// phi(r) and psi(r) = phi'(r) / r from r^2 (psi's limit at r = 0 where it has one; the
/// thin plate's psi = 2 log r + 1 diverges there, but psi (s_v - z_v) -> 0, so 0 is used).
/// The exponentials are detail::exp_nonpositive's (the AVX2 path computes the same bits).
inline void kernel_radial(KernelFamily f, double r2, double& phi, double& psi) {
    switch (f) {
        case KernelFamily::gaussian: {
            phi = detail::exp_nonpositive(-0.5 * r2);
            psi = -phi;
            return;
        }
        case KernelFamily::matern32: {
            const double a = std::sqrt(3.0 * r2), e = detail::exp_nonpositive(-a);
            phi = (1.0 + a) * e;
            psi = -3.0 * e;
            return;
        }
        case KernelFamily::matern52: {
            const double a = std::sqrt(5.0 * r2), e = detail::exp_nonpositive(-a);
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

namespace detail {

// One evaluation in two passes over the centres, each the same arithmetic in the portable
// code and in the AVX2 code (chosen at run time; four centres per register, lane l doing
// what the portable code does for centre i = l mod 4):
//  1. per centre i: r2 (axes in order), phi_i and, with the Jacobian, the rows
//     G[u, i] = psi_i (s_u - z_ui) / l_u^2 (centres axis-major, so both are contiguous);
//  2. the contraction: w_j = phi . c_j and Jt[u, j] = G_u . c_j (c_j: component j's
//     coefficients, contiguous), each dot in kernel_dot's four partial sums.
// No fused multiply-add anywhere (the generic build of the package has none), so the
// answers do not depend on the CPU. Pass 2 is (1 + m) k N multiply-adds, the bulk of it.
struct KernelTables {
    KernelFamily family;
    index_t N, m, k;
    const double* Z;      // m x N, axis-major
    const double* inv_l2; // m
    const double* CE;     // k x N (the expanded components)
};

// phi_i = phi(r_i) of centre i at s and, unless G is null, its gradient entries
// G[u, i] = psi(r_i) (s_u - z_ui) / l_u^2: the portable pass, and the AVX2 pass's tail
inline void radial_entry(const KernelTables& t, const double* s, index_t i, double* phi,
                         double* G) {
    const index_t N = t.N, m = t.m;
    double r2 = 0.0;
    for (index_t v = 0; v < m; ++v) {
        const double dv = s[v] - t.Z[v * N + i];
        r2 += dv * dv * t.inv_l2[v];
    }
    double psi;
    kernel_radial(t.family, r2, phi[i], psi);
    if (G != nullptr)
        for (index_t u = 0; u < m; ++u)
            G[u * N + i] = psi * (s[u] - t.Z[u * N + i]) * t.inv_l2[u];
}

inline void radial_pass_portable(const KernelTables& t, const double* s, double* phi,
                                 double* G) {
    for (index_t i = 0; i < t.N; ++i) radial_entry(t, s, i, phi, G);
}

// out[r * ldo + j] = rows_r . CT_j for r < R rows (each N long, row stride N), j < k
inline void contract_portable(const double* rows, index_t R, const double* CT, index_t N,
                              index_t k, double* out, index_t ldo) {
    for (index_t r = 0; r < R; ++r)
        for (index_t j = 0; j < k; ++j) out[r * ldo + j] = kernel_dot(rows + r * N, CT + j * N, N);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(PSOM_NO_AVX2)
#define PSOM_AVX2_KERNEL 1

// a + b c, rounded twice (no fused multiply-add), and the same with constants a, c
__attribute__((target("avx2"))) inline __m256d madd(__m256d a, __m256d b, __m256d c) {
    return _mm256_add_pd(a, _mm256_mul_pd(b, c));
}
__attribute__((target("avx2"))) inline __m256d madd_c(double a, __m256d b, double c) {
    return _mm256_add_pd(_mm256_set1_pd(a), _mm256_mul_pd(b, _mm256_set1_pd(c)));
}

__attribute__((target("avx2"))) inline __m256d exp_nonpositive_avx2(__m256d x) {
    x = _mm256_max_pd(_mm256_set1_pd(kExpFloor), x);  // floor > x ? floor : x; NaN passes
    const __m256d n = _mm256_round_pd(_mm256_mul_pd(x, _mm256_set1_pd(kExpLog2e)),
                                      _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const __m256d r = _mm256_sub_pd(_mm256_sub_pd(x, _mm256_mul_pd(n, _mm256_set1_pd(kExpLn2Hi))),
                                    _mm256_mul_pd(n, _mm256_set1_pd(kExpLn2Lo)));
    auto C = [](int j) { return kExpCoef[j]; };
    const __m256d r2 = _mm256_mul_pd(r, r), r4 = _mm256_mul_pd(r2, r2), r8 = _mm256_mul_pd(r4, r4);
    const __m256d a0 = madd_c(C(0), r, C(1)), a1 = madd_c(C(2), r, C(3)), a2 = madd_c(C(4), r, C(5)),
                  a3 = madd_c(C(6), r, C(7)), a4 = madd_c(C(8), r, C(9)),
                  a5 = madd_c(C(10), r, C(11)), a6 = madd_c(C(12), r, C(13));
    const __m256d b0 = madd(a0, r2, a1), b1 = madd(a2, r2, a3), b2 = madd(a4, r2, a5);
    const __m256d p = madd(madd(b0, r4, b1), r8, madd(b2, r4, a6));
    const __m256d n1 = _mm256_round_pd(_mm256_mul_pd(n, _mm256_set1_pd(0.5)),
                                       _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
    const __m256d n2 = _mm256_sub_pd(n, n1);
    const __m256d bias = _mm256_set1_pd(1023.0), shift = _mm256_set1_pd(kExpShift);
    const __m256d p1 = _mm256_castsi256_pd(_mm256_slli_epi64(
        _mm256_castpd_si256(_mm256_add_pd(_mm256_add_pd(n1, bias), shift)), 52));
    const __m256d p2 = _mm256_castsi256_pd(_mm256_slli_epi64(
        _mm256_castpd_si256(_mm256_add_pd(_mm256_add_pd(n2, bias), shift)), 52));
    return _mm256_mul_pd(_mm256_mul_pd(p, p1), p2);
}

// pass 1, four centres at a time (the thin plate's logarithm stays libm's, lane by lane
// through kernel_radial, as the portable code computes it); the last N mod 4 centres as
// the portable code does
__attribute__((target("avx2"))) inline void radial_pass_avx2(const KernelTables& t,
                                                             const double* s, double* phi,
                                                             double* G) {
    const index_t N = t.N, m = t.m;
    index_t i = 0;
    for (; i + 4 <= N; i += 4) {
        __m256d r2 = _mm256_setzero_pd();
        for (index_t v = 0; v < m; ++v) {
            const __m256d dv = _mm256_sub_pd(_mm256_set1_pd(s[v]), _mm256_loadu_pd(t.Z + v * N + i));
            r2 = _mm256_add_pd(r2, _mm256_mul_pd(_mm256_mul_pd(dv, dv), _mm256_set1_pd(t.inv_l2[v])));
        }
        __m256d ph, ps;
        switch (t.family) {
            case KernelFamily::gaussian:
                ph = exp_nonpositive_avx2(_mm256_mul_pd(_mm256_set1_pd(-0.5), r2));
                ps = _mm256_sub_pd(_mm256_setzero_pd(), ph);
                break;
            case KernelFamily::matern32: {
                const __m256d a = _mm256_sqrt_pd(_mm256_mul_pd(_mm256_set1_pd(3.0), r2));
                const __m256d e = exp_nonpositive_avx2(_mm256_sub_pd(_mm256_setzero_pd(), a));
                ph = _mm256_mul_pd(_mm256_add_pd(_mm256_set1_pd(1.0), a), e);
                ps = _mm256_mul_pd(_mm256_set1_pd(-3.0), e);
                break;
            }
            case KernelFamily::matern52: {
                const __m256d a = _mm256_sqrt_pd(_mm256_mul_pd(_mm256_set1_pd(5.0), r2));
                const __m256d e = exp_nonpositive_avx2(_mm256_sub_pd(_mm256_setzero_pd(), a));
                const __m256d one = _mm256_set1_pd(1.0);
                ph = _mm256_mul_pd(_mm256_add_pd(_mm256_add_pd(one, a),
                                                 _mm256_mul_pd(_mm256_set1_pd(5.0 / 3.0), r2)), e);
                ps = _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(-(5.0 / 3.0)),
                                                 _mm256_add_pd(one, a)), e);
                break;
            }
            case KernelFamily::cubic: {
                const __m256d r = _mm256_sqrt_pd(r2);
                ph = _mm256_mul_pd(r2, r);
                ps = _mm256_mul_pd(_mm256_set1_pd(3.0), r);
                break;
            }
            default: {
                alignas(32) double q[4], a[4], b[4];
                _mm256_store_pd(q, r2);
                for (int l = 0; l < 4; ++l) kernel_radial(t.family, q[l], a[l], b[l]);
                ph = _mm256_load_pd(a);
                ps = _mm256_load_pd(b);
            }
        }
        _mm256_storeu_pd(phi + i, ph);
        if (G != nullptr)
            for (index_t u = 0; u < m; ++u) {
                const __m256d du = _mm256_sub_pd(_mm256_set1_pd(s[u]), _mm256_loadu_pd(t.Z + u * N + i));
                _mm256_storeu_pd(G + u * N + i,
                                 _mm256_mul_pd(_mm256_mul_pd(ps, du), _mm256_set1_pd(t.inv_l2[u])));
            }
    }
    for (; i < N; ++i) radial_entry(t, s, i, phi, G);
}

// R rows x J components of the contraction at once (R J accumulators of four lanes, the
// rows and coefficients loaded once per block of four centres)
template <int R, int J>
__attribute__((target("avx2"))) inline void contract_block_avx2(const double* rows,
                                                                const double* CT, index_t N,
                                                                double* out, index_t ldo) {
    __m256d acc[R][J];
    for (int r = 0; r < R; ++r)
        for (int j = 0; j < J; ++j) acc[r][j] = _mm256_setzero_pd();
    index_t i = 0;
    for (; i + 4 <= N; i += 4) {
        __m256d c[J];
        for (int j = 0; j < J; ++j) c[j] = _mm256_loadu_pd(CT + j * N + i);
        for (int r = 0; r < R; ++r) {
            const __m256d a = _mm256_loadu_pd(rows + r * N + i);
            for (int j = 0; j < J; ++j) acc[r][j] = _mm256_add_pd(acc[r][j], _mm256_mul_pd(a, c[j]));
        }
    }
    for (int r = 0; r < R; ++r)
        for (int j = 0; j < J; ++j) {
            alignas(32) double lane[4];
            _mm256_store_pd(lane, acc[r][j]);
            for (index_t t = i; t < N; ++t) lane[0] += rows[r * N + t] * CT[j * N + t];
            out[r * ldo + j] = (lane[0] + lane[1]) + (lane[2] + lane[3]);
        }
}

template <int R>
__attribute__((target("avx2"))) inline void contract_rows_avx2(const double* rows,
                                                               const double* CT, index_t N,
                                                               index_t k, double* out,
                                                               index_t ldo) {
    index_t j = 0;
    for (; j + 2 <= k; j += 2) contract_block_avx2<R, 2>(rows, CT + j * N, N, out + j, ldo);
    if (j < k) contract_block_avx2<R, 1>(rows, CT + j * N, N, out + j, ldo);
}

__attribute__((target("avx2"))) inline void contract_avx2(const double* rows, index_t R,
                                                          const double* CT, index_t N,
                                                          index_t k, double* out, index_t ldo) {
    index_t r = 0;
    for (; r + 4 <= R; r += 4) contract_rows_avx2<4>(rows + r * N, CT, N, k, out + r * ldo, ldo);
    switch (R - r) {
        case 3: contract_rows_avx2<3>(rows + r * N, CT, N, k, out + r * ldo, ldo); break;
        case 2: contract_rows_avx2<2>(rows + r * N, CT, N, k, out + r * ldo, ldo); break;
        case 1: contract_rows_avx2<1>(rows + r * N, CT, N, k, out + r * ldo, ldo); break;
        default: break;
    }
}

// whether this CPU (and the OS) runs AVX2; asked once
inline bool kernel_avx2() {
    static const bool yes = [] {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") != 0;
    }();
    return yes;
}
#endif

// The tensor form's first contraction (kernel_lattice_evaluate), each entry one chain over
// the summation index in order, 0 + u_0 w_0 + u_1 w_1 + ..., every product and sum rounded
// on its own (no fused multiply-add): the portable loops and the AVX2 ones (four entries
// per register, chosen at run time) give the same bits.
//
// R (rows x cols) = U (rows x n) W (n x cols), row-major; blocks of up to 4 rows
template <int Rows>
inline void kernel_gemm_rows(const double* U, index_t n, const double* W, index_t cols,
                             double* R, index_t j0) {
    for (index_t j = j0; j < cols; ++j) {
        double acc[Rows] = {};
        for (index_t a = 0; a < n; ++a)
            for (int r = 0; r < Rows; ++r) acc[r] += U[r * n + a] * W[a * cols + j];
        for (int r = 0; r < Rows; ++r) R[r * cols + j] = acc[r];
    }
}

#ifdef PSOM_AVX2_KERNEL
// Rows x 2 vectors of R's columns j .. j + 8, the accumulators in registers while W streams
template <int Rows, int V>
__attribute__((target("avx2"))) inline void kernel_gemm_block_avx2(const double* U, index_t n,
                                                                   const double* W, index_t cols,
                                                                   double* R, index_t j) {
    // (every loop over the register block unrolled: GCC keeps an accumulator array indexed
    // by a rolled loop in memory)
    __m256d acc[Rows][V];
    _Pragma("GCC unroll 16") for (int r = 0; r < Rows; ++r)
        _Pragma("GCC unroll 16") for (int v = 0; v < V; ++v) acc[r][v] = _mm256_setzero_pd();
    for (index_t a = 0; a < n; ++a) {
        __m256d w[V];
        _Pragma("GCC unroll 16") for (int v = 0; v < V; ++v)
            w[v] = _mm256_loadu_pd(W + a * cols + j + 4 * v);
        _Pragma("GCC unroll 16") for (int r = 0; r < Rows; ++r) {
            const __m256d x = _mm256_broadcast_sd(U + r * n + a);
            _Pragma("GCC unroll 16") for (int v = 0; v < V; ++v)
                acc[r][v] = _mm256_add_pd(acc[r][v], _mm256_mul_pd(x, w[v]));
        }
    }
    _Pragma("GCC unroll 16") for (int r = 0; r < Rows; ++r)
        _Pragma("GCC unroll 16") for (int v = 0; v < V; ++v)
            _mm256_storeu_pd(R + r * cols + j + 4 * v, acc[r][v]);
}

template <int Rows>
__attribute__((target("avx2"))) inline void kernel_gemm_rows_avx2(const double* U, index_t n,
                                                                  const double* W, index_t cols,
                                                                  double* R) {
    index_t j = 0;
    for (; j + 8 <= cols; j += 8) kernel_gemm_block_avx2<Rows, 2>(U, n, W, cols, R, j);
    for (; j + 4 <= cols; j += 4) kernel_gemm_block_avx2<Rows, 1>(U, n, W, cols, R, j);
    kernel_gemm_rows<Rows>(U, n, W, cols, R, j);  // the last cols mod 4 columns
}

#endif

inline void kernel_gemm(const double* U, index_t rows, index_t n, const double* W, index_t cols,
                        double* R) {
    index_t r = 0;
#ifdef PSOM_AVX2_KERNEL
    if (kernel_avx2()) {
        for (; r + 4 <= rows; r += 4) kernel_gemm_rows_avx2<4>(U + r * n, n, W, cols, R + r * cols);
        switch (rows - r) {
            case 3: kernel_gemm_rows_avx2<3>(U + r * n, n, W, cols, R + r * cols); break;
            case 2: kernel_gemm_rows_avx2<2>(U + r * n, n, W, cols, R + r * cols); break;
            case 1: kernel_gemm_rows_avx2<1>(U + r * n, n, W, cols, R + r * cols); break;
            default: break;
        }
        return;
    }
#endif
    for (; r + 4 <= rows; r += 4) kernel_gemm_rows<4>(U + r * n, n, W, cols, R + r * cols, 0);
    switch (rows - r) {
        case 3: kernel_gemm_rows<3>(U + r * n, n, W, cols, R + r * cols, 0); break;
        case 2: kernel_gemm_rows<2>(U + r * n, n, W, cols, R + r * cols, 0); break;
        case 1: kernel_gemm_rows<1>(U + r * n, n, W, cols, R + r * cols, 0); break;
        default: break;
    }
}

// out[r * ldo + j] = rows_r . CT_j (kernel_dot's four partial sums; contract_avx2 where the
// CPU has AVX2: the same bits)
inline void kernel_contract(const double* rows, index_t R, const double* CT, index_t N,
                            index_t k, double* out, index_t ldo) {
#ifdef PSOM_AVX2_KERNEL
    if (kernel_avx2()) return contract_avx2(rows, R, CT, N, k, out, ldo);
#endif
    contract_portable(rows, R, CT, N, k, out, ldo);
}

// The tensor form of a Gaussian over a lattice of centres (KernelEvaluator's lattice mode).
// exp(-r^2 / 2) = prod_v exp(-(s_v - z_v)^2 / (2 l_v^2)), so on centres that form a full
// lattice (z_i = (x_{1 a_1}, ..., x_{m a_m})) the expansion is a tensor-product contraction,
// the lattice PSOM's with 1-D factors e_vj(s_v) = exp(-(s_v - x_vj)^2 / (2 l_v^2)) for the
// Lagrange polynomials and the coefficients for the weights: sum_v n_v exponentials
// instead of N, and about (1 + m - split) k N multiply-adds instead of (1 + m) k N plus
// the radial pass. The axes split into group 1 (the first ``split``, N1 nodes) and group 2
// (N2); with U_g the group's tensor factors and their first derivatives
//     T[c2, (e, a1)] = sum_a2 U2[c2, a2] W[a2, (e, a1)]   (kernel_gemm: one chain each),
//     w_e = U1[0] . T[0, e]                             (kernel_dot's partial sums),
// a derivative swapping in one derivative row of U1 or T.
struct KernelLattice {
    index_t split = 0, N1 = 1, N2 = 1, n_max = 0;
    std::vector<index_t> n;       // nodes per axis
    std::vector<double> x;        // node coordinates, axis v at x[v * n_max ..]
    std::vector<double> W;        // N2 x ke x N1: W[(a2 ke + e) N1 + a1]
    /// doubles of scratch for ke components: values, slopes (m x n_max), U1, U2, T
    std::size_t work_size(index_t m, index_t ke) const {
        return static_cast<std::size_t>(2 * m * n_max + (1 + split) * N1 +
                                        (1 + m - split) * (N2 + ke * N1));
    }
};

// rows of a group's tensor factors (axes first .. first + count - 1, C order; row stride
// ld): row 0 the product of the values, row 1 + u the same with axis u's slopes
inline void kernel_stack(const KernelLattice& L, const double* values, const double* slopes,
                         index_t first, index_t count, bool derivatives, double* U, index_t ld) {
    const index_t rows = derivatives ? 1 + count : 1;
    for (index_t r = 0; r < rows; ++r) {
        double* row = U + r * ld;
        row[0] = 1.0;
        index_t size = 1;
        for (index_t l = 0; l < count; ++l) {
            const index_t v = first + l, n = L.n[v];
            const double* f = (r == 1 + l ? slopes : values) + v * L.n_max;
            for (index_t a = size - 1; a >= 0; --a) {  // backwards: in place
                const double x0 = row[a];
                for (index_t j = n - 1; j >= 0; --j) row[a * n + j] = x0 * f[j];
            }
            size *= n;
        }
    }
}

// R (1 + m) x ke: row 0 the expansion's values, row 1 + u its derivatives along s_u
inline void kernel_lattice_evaluate(const KernelLattice& L, index_t m, index_t ke,
                                    const double* inv_l2, const double* s, bool derivatives,
                                    double* R, double* work) {
    const index_t split = L.split, N1 = L.N1, N2 = L.N2, n_max = L.n_max;
    double* values = work;
    double* slopes = values + m * n_max;
    double* U1 = slopes + m * n_max;
    double* U2 = U1 + (1 + split) * N1;
    double* T = U2 + (1 + m - split) * N2;  // (1 + m - split) x ke x N1
    for (index_t v = 0; v < m; ++v)
        for (index_t j = 0; j < L.n[v]; ++j) {
            const double d = s[v] - L.x[v * n_max + j];
            const double e = exp_nonpositive(-0.5 * (d * d * inv_l2[v]));
            values[v * n_max + j] = e;
            slopes[v * n_max + j] = -(d * inv_l2[v]) * e;
        }
    kernel_stack(L, values, slopes, split, m - split, derivatives, U2, N2);
    kernel_stack(L, values, slopes, 0, split, derivatives, U1, N1);
    const index_t C2 = derivatives ? 1 + m - split : 1, cols = ke * N1;
    kernel_gemm(U2, C2, N2, L.W.data(), cols, T);
    // w and the derivatives along group 1's axes: U1's rows against T[0]
    kernel_contract(U1, derivatives ? 1 + split : 1, T, N1, ke, R, ke);
    for (index_t c2 = 1; c2 < C2; ++c2)  // along group 2's: U1's value row against T[c2]
        kernel_contract(U1, 1, T + c2 * cols, N1, ke, R + (split + c2) * ke, ke);
}

}  // namespace detail

/// The kernel manifold's evaluation (immutable, thread-safe, allocation-free).
class KernelEvaluator final : public Evaluator {
 public:
    /// ``centres`` (N x m), ``scales`` l (m, > 0), ``coefficients`` C (N x k, row i the c_i
    /// of every component), ``poly`` B (q x k, q = 0, 1 or 1 + m: none, constant, linear)
    /// with the monomials' offset o and half-width h (m each), ``axis_of`` (k): the axis
    /// a parameter component copies, or -1 (the expansion). All row-major, copied.
    /// ``tensor``: evaluate a Gaussian over a lattice of centres in tensor form (lattice());
    /// false: always summed over the centres (the reference the tests compare it with).
    KernelEvaluator(KernelFamily family, index_t N, index_t m, index_t k, const double* centres,
                    const double* scales, const double* coefficients, index_t q,
                    const double* poly, const double* offset, const double* half,
                    const index_t* axis_of, bool tensor = true)
        : family_(family), N_(N), m_(m), k_(k), q_(q) {
        if (N < 1 || m < 1 || k < 1)
            throw std::invalid_argument("KernelEvaluator: N, m, k must be >= 1");
        if (q != 0 && q != 1 && q != 1 + m)
            throw std::invalid_argument("KernelEvaluator: q must be 0, 1 or 1 + m");
        if (static_cast<int>(family) < 0 || static_cast<int>(family) > 4)
            throw std::invalid_argument("KernelEvaluator: unknown kernel family");
        Z_.resize(static_cast<std::size_t>(N * m));
        inv_l2_.resize(m);
        B_.assign(poly, poly + q * k);
        offset_.assign(offset, offset + m);
        inv_h_.resize(m);
        axis_of_.assign(axis_of, axis_of + k);
        for (index_t v = 0; v < m; ++v) {
            if (!(scales[v] > 0.0) || !std::isfinite(scales[v]) || !(half[v] > 0.0))
                throw std::invalid_argument("KernelEvaluator: scales and half-widths must be > 0");
            inv_l2_[v] = 1.0 / (scales[v] * scales[v]);
            inv_h_[v] = 1.0 / half[v];
        }
        for (index_t j = 0; j < k; ++j)
            if (axis_of_[j] < -1 || axis_of_[j] >= m)
                throw std::invalid_argument("KernelEvaluator: axis_of must be -1 or an axis");
        // axis-major centres and component-major coefficients: every loop over the centres
        // below reads contiguous memory
        for (index_t i = 0; i < N; ++i)
            for (index_t v = 0; v < m; ++v) Z_[v * N + i] = centres[i * m + v];
        // the expansion's components (the parameter ones are copies of s, never summed)
        for (index_t j = 0; j < k; ++j)
            if (axis_of_[j] < 0) expanded_.push_back(j);
        ke_ = static_cast<index_t>(expanded_.size());
        CE_.resize(static_cast<std::size_t>(ke_ * N));
        for (index_t e = 0; e < ke_; ++e)
            for (index_t i = 0; i < N; ++i) CE_[e * N + i] = coefficients[i * k + expanded_[e]];
        if (tensor && family == KernelFamily::gaussian && ke_ > 0) detect_lattice(centres);
    }

    index_t dims() const override { return m_; }
    index_t components() const override { return k_; }
    index_t centres() const { return N_; }
    KernelFamily family() const { return family_; }
    /// Whether the centres form a full lattice and the family is separable (the Gaussian),
    /// so the expansion is evaluated in tensor form (detail::KernelLattice): the same
    /// function, to rounding, at a fraction of the cost.
    bool lattice() const { return lattice_; }
    /// phi (N), G (m x N): G[u, i] = dphi_i / ds_u, or the tensor form's scratch, and the
    /// contraction's (1 + m) x k
    std::size_t work_size() const override {
        const std::size_t direct = static_cast<std::size_t>((1 + m_) * N_);
        return (lattice_ ? L_.work_size(m_, ke_) : direct) + static_cast<std::size_t>((1 + m_) * k_);
    }

    void evaluate(const double* s, double* w, double* Jt, double* work) const override {
        const index_t N = N_, m = m_, ke = ke_;
        // R: (1 + m) x ke, row 0 the values, row 1 + u dw/ds_u
        double* R = work + (lattice_ ? L_.work_size(m, ke) : static_cast<std::size_t>((1 + m) * N));
        if (lattice_) {
            detail::kernel_lattice_evaluate(L_, m, ke, inv_l2_.data(), s, Jt != nullptr, R, work);
        } else if (ke > 0) {
            direct(s, Jt != nullptr, R, work);
        }
        finish(s, w, Jt, R);
    }

 private:
    // the expansion summed over the centres (every family, any centres)
    void direct(const double* s, bool derivatives, double* R, double* work) const {
        const index_t N = N_, m = m_, ke = ke_;
        double* phi = work;
        double* G = derivatives ? work + N : nullptr;
        const detail::KernelTables t{family_, N, m, ke, Z_.data(), inv_l2_.data(), CE_.data()};
        const index_t rows = derivatives ? 1 + m : 1;
        // phi and G are rows 0 .. m of work (G follows phi): one contraction for all
        {
#ifdef PSOM_AVX2_KERNEL
            if (detail::kernel_avx2()) {
                detail::radial_pass_avx2(t, s, phi, G);
                detail::contract_avx2(work, rows, CE_.data(), N, ke, R, ke);
            } else
#endif
            {
                detail::radial_pass_portable(t, s, phi, G);
                detail::contract_portable(work, rows, CE_.data(), N, ke, R, ke);
            }
        }
    }

    // w and Jt from the expansion's R, plus the polynomial, and the parameter components
    void finish(const double* s, double* w, double* Jt, const double* R) const {
        const index_t m = m_, k = k_, ke = ke_;
        for (index_t e = 0; e < ke; ++e) w[expanded_[e]] = R[e];
        if (Jt != nullptr)
            for (index_t u = 0; u < m; ++u)
                for (index_t e = 0; e < ke; ++e) Jt[u * k + expanded_[e]] = R[(1 + u) * ke + e];
        // the polynomial: w_j += b_0j + sum_v t_v b_vj, t_v = (s_v - o_v) / h_v
        if (q_ > 0) {
            for (index_t e = 0; e < ke; ++e) w[expanded_[e]] += B_[expanded_[e]];
            if (q_ > 1)
                for (index_t v = 0; v < m; ++v) {
                    const double tv = (s[v] - offset_[v]) * inv_h_[v];
                    const double* b = B_.data() + (1 + v) * k;
                    for (index_t e = 0; e < ke; ++e) w[expanded_[e]] += tv * b[expanded_[e]];
                }
        }
        if (Jt != nullptr && q_ > 1)
            for (index_t u = 0; u < m; ++u) {
                const double* b = B_.data() + (1 + u) * k;
                for (index_t e = 0; e < ke; ++e) Jt[u * k + expanded_[e]] += inv_h_[u] * b[expanded_[e]];
            }
        for (index_t j = 0; j < k; ++j) {  // parameter components: s_v exactly
            const index_t v = axis_of_[j];
            if (v < 0) continue;
            w[j] = s[v];
            if (Jt != nullptr)
                for (index_t u = 0; u < m; ++u) Jt[u * k + j] = u == v ? 1.0 : 0.0;
        }
    }

    // The tensor form when the centres (N x m, row-major) are a full lattice of at least
    // two nodes on every axis in some order and it saves work (sum_v n_v < N: always for
    // m >= 2), else nothing changes. The nodes of axis v are the distinct values of the
    // centres' coordinate v; every centre must be a distinct lattice point.
    void detect_lattice(const double* centres) {
        const index_t N = N_, m = m_;
        if (m >= 33) return;
        detail::KernelLattice L;
        std::vector<std::vector<double>> axes(m);
        index_t product = 1, total = 0;
        for (index_t v = 0; v < m; ++v) {
            std::vector<double>& a = axes[v];
            for (index_t i = 0; i < N; ++i) a.push_back(centres[i * m + v]);
            std::sort(a.begin(), a.end());
            a.erase(std::unique(a.begin(), a.end()), a.end());
            const index_t n = static_cast<index_t>(a.size());
            if (n < 2 || product > N / n) return;  // not a lattice (or one axis' worth)
            product *= n;
            total += n;
            L.n.push_back(n);
            L.n_max = std::max(L.n_max, n);
        }
        if (product != N || total >= N) return;
        // the split that needs the fewest multiply-adds: (1 + m - split) k N in the first
        // contraction, (1 + m) k N1 in the second
        index_t best = 0;
        double cost = 0.0;
        for (index_t split = 1; split < m; ++split) {
            index_t N1 = 1;
            for (index_t v = 0; v < split; ++v) N1 *= L.n[v];
            const double c = static_cast<double>(1 + m - split) * static_cast<double>(N) +
                             static_cast<double>(1 + m) * static_cast<double>(N1);
            if (best == 0 || c < cost) best = split, cost = c;
        }
        L.split = best;
        for (index_t v = 0; v < m; ++v) (v < best ? L.N1 : L.N2) *= L.n[v];
        L.x.assign(static_cast<std::size_t>(m * L.n_max), 0.0);
        for (index_t v = 0; v < m; ++v) std::copy(axes[v].begin(), axes[v].end(), L.x.begin() + v * L.n_max);
        // each centre's lattice position (C order), all distinct
        std::vector<index_t> at(static_cast<std::size_t>(N), -1);
        for (index_t i = 0; i < N; ++i) {
            index_t flat = 0;
            for (index_t v = 0; v < m; ++v) {
                const auto& a = axes[v];
                const index_t digit = static_cast<index_t>(
                    std::lower_bound(a.begin(), a.end(), centres[i * m + v]) - a.begin());
                flat = flat * L.n[v] + digit;
            }
            if (at[flat] >= 0) return;  // a repeated lattice point: not a full lattice
            at[flat] = i;
        }
        L.W.assign(static_cast<std::size_t>(ke_ * N), 0.0);
        for (index_t e = 0; e < ke_; ++e)
            for (index_t a1 = 0; a1 < L.N1; ++a1)
                for (index_t a2 = 0; a2 < L.N2; ++a2)
                    L.W[(a2 * ke_ + e) * L.N1 + a1] = CE_[e * N + at[a1 * L.N2 + a2]];
        L_ = std::move(L);
        lattice_ = true;
    }

    KernelFamily family_;
    index_t N_, m_, k_, q_, ke_ = 0;
    std::vector<double> Z_, inv_l2_, B_, offset_, inv_h_, CE_;  // CE_: ke x N
    std::vector<index_t> axis_of_, expanded_;
    bool lattice_ = false;
    detail::KernelLattice L_;
};

/// Whether a family is positive definite (a Gaussian-process covariance: psom._kernel's
/// POSITIVE_DEFINITE); the others need the linear polynomial.
inline bool kernel_positive_definite(KernelFamily f) {
    return f == KernelFamily::gaussian || f == KernelFamily::matern32 ||
           f == KernelFamily::matern52;
}

/// psom._kernel's selection limits that decide whether a solved system is a model
/// (_JITTER, _SOLVE_TOL, _GROWTH_MAX; tests/test_kernel.py checks they agree).
namespace kernel_rules {
constexpr double JITTER = 1e-12;
constexpr double SOLVE_TOL = 1e-7;
constexpr double GROWTH_MAX = 1e10;
}  // namespace kernel_rules

/// The expansion of samples (psom._kernel._Solved, the same formulas, its checks): the saddle
/// system [K + lambda I, P; P^T, 0] [c; b] = [Y; 0] over the samples' unit-box coordinates,
/// solved by LU with partial pivoting. A C++ program that loads a KernelPSOM file
/// (psom::load_model) solves it again from the stored samples, as psom.load does.
struct KernelFit {
    bool ok = false;
    std::string why;          ///< why not, when not ok
    index_t q = 0;            ///< polynomial terms: 1 or 1 + m
    std::vector<double> C;    ///< N x k kernel coefficients of the fitted columns
    std::vector<double> B;    ///< q x k polynomial coefficients
};

/// ``U`` (N x m) the samples in the unit box, ``Y`` (N x k) the fitted components' values,
/// ``inv_l`` (m) inverse length scales in unit-box widths, ``noise`` the nugget (relative
/// to phi(0) or mean |K|), ``degree`` 0 or 1 (polyharmonic families: always 1).
/// O((N + q)^3); allocates (a load-time computation).
inline KernelFit fit_kernel(KernelFamily family, index_t N, index_t m, index_t k,
                            const double* U, const double* Y, const double* inv_l, double noise,
                            int degree) {
    KernelFit fit;
    const bool positive = kernel_positive_definite(family);
    const int deg = positive ? degree : 1;
    const index_t q = deg >= 1 ? 1 + m : 1, n = N + q;
    std::vector<double> A(static_cast<std::size_t>(n * n), 0.0);
    double mean_abs = 0.0;
    for (index_t i = 0; i < N; ++i)
        for (index_t j = 0; j < N; ++j) {
            double r2 = 0.0;
            for (index_t v = 0; v < m; ++v) {
                const double t = (U[i * m + v] - U[j * m + v]) * inv_l[v];
                r2 += t * t;
            }
            double phi, psi;
            kernel_radial(family, r2, phi, psi);
            A[i * n + j] = phi;
            mean_abs += std::abs(phi);
        }
    mean_abs /= static_cast<double>(N) * static_cast<double>(N);
    const double diag = positive ? 1.0 : std::max(mean_abs, 1e-300);
    for (index_t i = 0; i < N; ++i)
        A[i * n + i] += (noise + (positive ? kernel_rules::JITTER : 0.0)) * diag;
    for (index_t i = 0; i < N; ++i) {  // the monomials 1 and t_v = 2 u_v - 1
        A[i * n + N] = A[N * n + i] = 1.0;
        if (deg >= 1)
            for (index_t v = 0; v < m; ++v)
                A[i * n + N + 1 + v] = A[(N + 1 + v) * n + i] = 2.0 * U[i * m + v] - 1.0;
    }
    // LU with partial pivoting, L and U in place, the row order in perm
    std::vector<double> LU(A);
    std::vector<index_t> perm(static_cast<std::size_t>(n));
    for (index_t i = 0; i < n; ++i) perm[i] = i;
    for (index_t c = 0; c < n; ++c) {
        index_t p = c;
        for (index_t r = c + 1; r < n; ++r)
            if (std::abs(LU[r * n + c]) > std::abs(LU[p * n + c])) p = r;
        if (!(LU[p * n + c] != 0.0) || !std::isfinite(LU[p * n + c])) {
            fit.why = "the kernel system is singular";
            return fit;
        }
        if (p != c) {
            for (index_t j = 0; j < n; ++j) std::swap(LU[c * n + j], LU[p * n + j]);
            std::swap(perm[c], perm[p]);
        }
        const double inv = 1.0 / LU[c * n + c];
        for (index_t r = c + 1; r < n; ++r) {
            const double f = LU[r * n + c] * inv;
            LU[r * n + c] = f;
            if (f == 0.0) continue;
            for (index_t j = c + 1; j < n; ++j) LU[r * n + j] -= f * LU[c * n + j];
        }
    }
    auto solve = [&](double* x) {  // x := A^-1 x (one right-hand side)
        std::vector<double> y(static_cast<std::size_t>(n));
        for (index_t i = 0; i < n; ++i) y[i] = x[perm[i]];
        for (index_t i = 0; i < n; ++i)
            for (index_t j = 0; j < i; ++j) y[i] -= LU[i * n + j] * y[j];
        for (index_t i = n - 1; i >= 0; --i) {
            for (index_t j = i + 1; j < n; ++j) y[i] -= LU[i * n + j] * y[j];
            y[i] /= LU[i * n + i];
        }
        for (index_t i = 0; i < n; ++i) x[i] = y[i];
    };
    std::vector<double> coef(static_cast<std::size_t>(n * k)), col(static_cast<std::size_t>(n));
    std::vector<double> spread(static_cast<std::size_t>(k));
    for (index_t j = 0; j < k; ++j) {
        double mean = 0.0, var = 0.0;
        for (index_t i = 0; i < N; ++i) mean += Y[i * k + j];
        mean /= static_cast<double>(N);
        for (index_t i = 0; i < N; ++i) var += (Y[i * k + j] - mean) * (Y[i * k + j] - mean);
        const double sd = std::sqrt(var / static_cast<double>(N));
        spread[j] = sd > 0 ? sd : 1.0;
        for (index_t i = 0; i < n; ++i) col[i] = i < N ? Y[i * k + j] : 0.0;
        solve(col.data());
        for (index_t i = 0; i < n; ++i) {
            if (!std::isfinite(col[i])) {
                fit.why = "the kernel system's solution is not finite";
                return fit;
            }
            coef[i * k + j] = col[i];
        }
    }
    // the diagonal of A^-1 over the samples: positive for a model (the leave-one-out
    // variances 1 / (A^-1)_ii, psom._kernel._Solved)
    std::vector<double> e(static_cast<std::size_t>(n));
    double worst_loo = 0.0;
    for (index_t i = 0; i < N; ++i) {
        std::fill(e.begin(), e.end(), 0.0);
        e[i] = 1.0;
        solve(e.data());
        if (!(e[i] > 0.0)) {
            fit.why = "the kernel system has no leave-one-out variance at sample " +
                      std::to_string(i);
            return fit;
        }
        for (index_t j = 0; j < k; ++j) worst_loo = std::max(worst_loo, std::abs(coef[i * k + j] / e[i]));
    }
    if (!std::isfinite(worst_loo)) {
        fit.why = "the kernel system's leave-one-out errors are not finite";
        return fit;
    }
    // a system too ill-conditioned to reproduce its samples, or whose expansion cancels
    for (index_t i = 0; i < N; ++i)
        for (index_t j = 0; j < k; ++j) {
            double r = -Y[i * k + j], g = 0.0;
            for (index_t c = 0; c < n; ++c) {
                r += A[i * n + c] * coef[c * k + j];
                g += std::abs(A[i * n + c]) * std::abs(coef[c * k + j]);
            }
            if (!(std::abs(r) / spread[j] <= kernel_rules::SOLVE_TOL)) {
                fit.why = "the kernel system does not reproduce its samples (too ill-conditioned)";
                return fit;
            }
            if (!(g / spread[j] <= kernel_rules::GROWTH_MAX)) {
                fit.why = "the kernel expansion cancels beyond rounding (coefficient growth)";
                return fit;
            }
        }
    fit.ok = true;
    fit.q = q;
    fit.C.assign(coef.begin(), coef.begin() + N * k);
    fit.B.assign(coef.begin() + N * k, coef.end());
    return fit;
}

}  // namespace psom

#endif  // PSOM_KERNEL_HPP
