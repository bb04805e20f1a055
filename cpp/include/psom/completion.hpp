// psom/completion.hpp: the PSOM completion (best-match search) in C++17, header-only.
//
// A PreparedCompletion holds everything of a completion that does not depend on the
// query: the evaluator of the searched (given) components, the evaluator of the output
// components, the start-point rule (nearest node, Eq. 4.7, shifted inward by Eq. 5.2), the
// search box, the domain and the options. complete() answers one query without allocating
// (all scratch lives in a Workspace the caller keeps); complete_batch() answers many,
// over std::thread with a deterministic partition.
//
// Each query is searched on its own (no arithmetic is shared between queries), so its
// answer is the same bits whatever batch it is in, with any number of workers.
//
// The rules (psom.rules, mirrored in rules.hpp; psom.search.levenberg_marquardt):
//  - the metric is divided by rules::metric_scale (a power of two: exact);
//  - Levenberg-Marquardt on E(s) = 1/2 sum_k p_k (x_k - w_k(s))^2 with Gauss-Newton normal
//    equations (or the full Hessian, CompletionOptions::full_hessian), damping lam max(|A_uu|, DAMPING_FLOOR max_v |A_vv|) (Marquardt), lam / 10
//    after an accepted step (not below LAMBDA_MIN), * 10 after a rejected one (or, with
//    CompletionOptions::gain_ratio, the kernel manifold's gain-ratio update);
//  - axes on a face of the search box whose step points out are held on the face;
//  - converged: cost <= COST_ROUNDING sum p x^2, a step below xtol (of the node span), a
//    gain <= ftol * cost, or lam > LAMBDA_MAX; a lightly damped step below xtol is valued
//    in the outputs (values only) and taken if it does not raise the cost;
//  - status (psom.search.assess): NOT_CONVERGED unless converged with a finite cost and s;
//    NEAREST if the residual sqrt(E / sum_k p_k / reference_k) exceeds residual_tol, or if
//    a box face stopped the search (psom.search.pinned_at_bounds); EXTRAPOLATED if s*
//    lies outside the domain by more than DOMAIN_TOLERANCE of a span; else MATCHED.
//
// A parameter that the given components do not determine (a free axis: its normal-matrix
// diagonal at most rules::FREE_AXIS times the largest, a Jacobian column at the rounding
// level) gets no step: damped_step decouples it and zeroes its gradient entry, so it stays
// exactly where the search started (the least-norm step). A direction that is free only
// as a combination of several axes is not detected.
#ifndef PSOM_COMPLETION_HPP
#define PSOM_COMPLETION_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <utility>
#include <vector>

#include "evaluation.hpp"
#include "linalg.hpp"
#include "rules.hpp"
#include "threads.hpp"

namespace psom {

/// The fate of one query (psom.Status; the same codes).
enum class Status : int { matched = 0, extrapolated = 1, nearest = 2, not_converged = 3 };

/// The search options that reach the engine (psom.SearchOptions; the same defaults).
struct CompletionOptions {
    int max_iter = 50;           ///< trial steps at most
    double xtol = 1e-4;          ///< step tolerance, a fraction of each axis' node span
    double ftol = 1e-10;         ///< relative cost-gain tolerance
    double lambda0 = 1e-2;       ///< initial damping
    double residual_tol = 0.02;  ///< largest residual of a match
    bool border_shift = true;    ///< Eq. 5.2: move a start on a border node inward
    /// the full Hessian J^T P J - sum_k p_k r_k H_k instead of Gauss-Newton's J^T P J (the
    /// search evaluator must have second derivatives: Evaluator::has_hessian)
    bool full_hessian = false;
    /// how lambda moves between steps: false, the psom.rules factor (/ LAMBDA_FACTOR after an
    /// accepted step, * LAMBDA_FACTOR after a rejected one; the lattice PSOM and the book's
    /// runs); true, the gain ratio rho = actual / predicted reduction (Nielsen 1999: lam *=
    /// max(1/3, 1 - (2 rho - 1)^3) after an accepted step, * nu after a rejected one, nu
    /// doubling per rejection in a row). On an ill-conditioned map the factor rule
    /// alternates accepted steps at lam and rejected ones at lam / 10 in a curved valley
    /// (half the steps wasted); the ratio settles lam where the model holds. The kernel
    /// manifold's search (kernel_completion) uses it.
    bool gain_ratio = false;
};

/// Everything a PreparedCompletion is built from. The pointers are copied from; nothing
/// is referenced after the constructor returns except the two evaluators (shared).
struct CompletionSpec {
    /// w of the k searched components (the given ones), with Jacobian.
    std::shared_ptr<const Evaluator> search;
    /// w of the output components that are evaluated (``evaluated``, in that order);
    /// may be the same object as ``search`` when those are exactly the searched ones.
    std::shared_ptr<const Evaluator> output;
    index_t d = 0;                    ///< components of a result row's x and w
    std::vector<index_t> position;    ///< per searched component, its column (< d)
    std::vector<index_t> evaluated;   ///< the columns that ``output`` evaluates
    /// per column j < d: the axis whose coordinate it is at every node (a parameter
    /// component: w_j(s) = s_v exactly, copied), or -1 (evaluated)
    std::vector<index_t> parameter;
    std::vector<std::vector<double>> axes;  ///< node coordinates per axis (start points)
    /// node weights of the searched components (N x k, lattice in C order) for the
    /// nearest-node start; empty: the caller gives each query's start point
    std::vector<double> node_weights;
    /// the nodes' coordinates (N x m) when they are not the lattice of ``axes`` (a kernel
    /// manifold's scattered centres): a start is then the nearest node's coordinates, in
    /// the box, never shifted (Eq. 5.2 is a lattice rule); empty: the lattice of ``axes``
    std::vector<double> start_nodes;
    std::vector<double> spans;         ///< node span per axis (step tolerance)
    std::vector<double> lower, upper;  ///< the search box per axis (may be infinite)
    std::vector<double> domain_lo, domain_hi;  ///< the domain per axis
    /// the model's default metric of the searched components (span^-2, Eq. 8.3); empty:
    /// the metric is used as given (no scaling; residual and status then not meaningful)
    std::vector<double> reference;
    CompletionOptions options;
};

/// One query's answer, the layout of a result row (width() doubles):
/// x (d; the given value where p > 0, else w), s* (m), w(s*) (d), cost, iterations,
/// converged, extrapolated, residual, status.
struct RowLayout {
    index_t d, m;
    index_t x() const { return 0; }
    index_t s() const { return d; }
    index_t w() const { return d + m; }
    index_t stats() const { return 2 * d + m; }
    index_t width() const { return 2 * d + m + 6; }
};

/// Per-thread scratch of a PreparedCompletion (make one with PreparedCompletion::workspace()).
struct Workspace {
    std::vector<double> data;
};

/// The outcome of one Levenberg-Marquardt search (levenberg_marquardt).
struct SearchOutcome {
    double cost;     ///< E(s*) in the metric the search saw
    int iterations;  ///< trial steps taken
    bool converged;  ///< a stopping rule fired
    bool ready;      ///< the last check valued s* in the outputs already (check() below)
    /// the search's last evaluation (w, Jt in the scratch) was at s*: its values are w(s*)
    bool evaluated_at_s;
};

/// The Levenberg-Marquardt step: solve (A + lam max(|A_uu|, DAMPING_FLOOR max_v |A_vv|)) delta
/// = g (A: m x m) by LU with partial pivoting; M (m x m) is scratch. A free axis
/// (|A_uu| <= FREE_AXIS max_v |A_vv|: the given components do not depend on s_u beyond
/// rounding) is decoupled with g_u = 0, so it gets no step, exactly: the least-norm step.
inline void damped_step(const double* A, const double* g, double lam, index_t m, double* M,
                        double* delta) {
    double largest = 0.0;
    for (index_t u = 0; u < m; ++u) largest = std::max(largest, std::abs(A[u * m + u]));
    const double floor = rules::DAMPING_FLOOR * largest, free = rules::FREE_AXIS * largest;
    for (index_t u = 0; u < m; ++u) {
        const bool fu = std::abs(A[u * m + u]) <= free;
        for (index_t v = 0; v < m; ++v)
            M[u * m + v] = (u != v && (fu || std::abs(A[v * m + v]) <= free)) ? 0.0 : A[u * m + v];
        M[u * m + u] += lam * std::max(std::abs(A[u * m + u]), floor);
        delta[u] = fu ? 0.0 : g[u];
    }
    pivoted_solve(M, delta, m);
}

/// Doubles of scratch levenberg_marquardt needs besides the evaluator's own.
inline std::size_t search_scratch(index_t m, index_t k) {
    // trial, w, Jt, A, g, M, delta, A_free, g_free, H (full Hessian)
    return static_cast<std::size_t>(m + k + m * k + 3 * m * m + 3 * m + m * m * k);
}

/// Doubles of scratch the evaluator needs in a search with these options.
inline std::size_t evaluator_scratch(const Evaluator& e, const CompletionOptions& o) {
    return o.full_hessian ? std::max(e.work_size(), e.hessian_work_size()) : e.work_size();
}

/// One query's Levenberg-Marquardt search from s (m, inside the box [lower, upper]) on
/// E(s) = 1/2 sum_k p_k (x_k - w_k(s))^2, with the rules above; s becomes s*.
///
/// ``start_w`` / ``start_Jt`` (optional): w and Jt at the start s, when the caller has them
/// (a table of the default starts); the first evaluation is then skipped, with the same result.
/// ``check(trial, cost_out)`` values a lightly damped step below the tolerance (values
/// only) in whatever the caller evaluates last (the output components); it returns the
/// cost there, and the step is taken if that does not raise the cost (then ``ready``: the
/// caller's outputs hold w(s*)). ``scratch``: search_scratch(m, k) doubles, ``work`` the
/// evaluator's work_size(). Allocation-free. On return w / Jt (the first m k + k doubles
/// after the trial point in ``scratch``) hold the last evaluation, not necessarily at s*.
template <class Check>
SearchOutcome levenberg_marquardt(const Evaluator& search, const double* x, const double* p,
                                  double* s, const double* lower, const double* upper,
                                  const double* spans, const CompletionOptions& o,
                                  double* scratch, double* work, Check&& check,
                                  const double* start_w = nullptr,
                                  const double* start_Jt = nullptr) {
    const index_t m = search.dims(), k = search.components();
    double* trial = scratch;
    double* w = trial + m;
    double* Jt = w + k;
    double* A = Jt + m * k;
    double* g = A + m * m;
    double* M = g + m;
    double* delta = M + m * m;
    double* A_free = delta + m;
    double* g_free = A_free + m * m;
    double* H = g_free + m;
    const bool full = o.full_hessian;
    if (full && !search.has_hessian())
        throw std::invalid_argument("full_hessian: the search evaluator has no second derivatives");
    auto derivatives = [&](const double* at) {
        if (full)
            search.evaluate_hessian(at, w, Jt, H, work);
        else
            search.evaluate(at, w, Jt, work);
    };
    auto cost_of = [&]() {
        double total = 0.0;
        for (index_t kk = 0; kk < k; ++kk) {
            const double r = x[kk] - w[kk];
            total += p[kk] * r * r;
        }
        return 0.5 * total;
    };
    auto normal_equations = [&]() {  // g = J^T P r, A = J^T P J
        for (index_t u = 0; u < m; ++u) {
            double acc = 0.0;
            for (index_t kk = 0; kk < k; ++kk) acc += Jt[u * k + kk] * p[kk] * (x[kk] - w[kk]);
            g[u] = acc;
            for (index_t v = 0; v <= u; ++v) {
                double a = 0.0;
                for (index_t kk = 0; kk < k; ++kk) a += Jt[u * k + kk] * p[kk] * Jt[v * k + kk];
                A[u * m + v] = a;
                A[v * m + u] = a;
            }
        }
        if (full) {  // the full Hessian of E: minus sum_k p_k r_k d2w_k/ds_u ds_v
            for (index_t u = 0; u < m; ++u)
                for (index_t v = 0; v < m; ++v) {
                    double c = 0.0;
                    for (index_t kk = 0; kk < k; ++kk)
                        c += p[kk] * (x[kk] - w[kk]) * H[(u * m + v) * k + kk];
                    A[u * m + v] -= c;
                }
        }
    };
    double exact = 0.0;
    for (index_t kk = 0; kk < k; ++kk) exact += p[kk] * x[kk] * x[kk];
    exact *= rules::COST_ROUNDING;
    double lam = o.lambda0;
    double nu = 2.0;  // gain_ratio: the growth of lam per rejected step
    SearchOutcome out{0.0, 0, false, false, true};

    if (start_w != nullptr && !full) {  // the first evaluation looked up (tabulated)
        copy_vector(start_w, w, k);
        copy_vector(start_Jt, Jt, m * k);
    } else {
        derivatives(s);
    }
    double cost = cost_of();
    normal_equations();
    out.converged = std::isfinite(cost) && cost <= exact;
    // a start whose cost overflows: nothing to descend from, the query stops there
    bool done = out.converged || !std::isfinite(cost);
    while (!done && out.iterations < o.max_iter) {
        damped_step(A, g, lam, m, M, delta);
        bool any_held = false;
        for (index_t v = 0; v < m; ++v)
            any_held = any_held || rules::held_axis(s[v], delta[v], lower[v], upper[v]);
        if (any_held) {
            // The step again with those axes held on their face: their rows and columns
            // of the normal matrix decoupled, their gradient entries zero (rather than
            // clipping a step whose other components were computed for the move across
            // the face). ``trial`` holds the held mask until the step is known.
            for (index_t u = 0; u < m; ++u) {
                const bool hu = rules::held_axis(s[u], delta[u], lower[u], upper[u]);
                g_free[u] = hu ? 0.0 : g[u];
                trial[u] = hu ? 1.0 : 0.0;
            }
            for (index_t u = 0; u < m; ++u)
                for (index_t v = 0; v < m; ++v)
                    A_free[u * m + v] =
                        (u != v && (trial[u] != 0.0 || trial[v] != 0.0)) ? 0.0 : A[u * m + v];
            damped_step(A_free, g_free, lam, m, M, delta);
        }
        double moved = 0.0;
        for (index_t v = 0; v < m; ++v) {
            trial[v] = std::min(std::max(s[v] + delta[v], lower[v]), upper[v]);
            moved = std::max(moved, std::abs(trial[v] - s[v]) / spans[v]);
        }
        if (moved < o.xtol && lam <= o.lambda0) {
            // Converged: a lightly damped step below the tolerance. Take it if it does not
            // raise the cost, valued in the outputs (values only).
            const double new_cost = check(static_cast<const double*>(trial));
            if (new_cost <= cost) {
                copy_vector(trial, s, m);
                cost = new_cost;
                out.ready = true;
            }
            out.converged = true;
            break;
        }
        derivatives(trial);
        const double trial_cost = cost_of();
        ++out.iterations;
        out.evaluated_at_s = trial_cost < cost;  // accepted: s becomes the trial
        if (trial_cost < cost) {
            const double gain = cost - trial_cost;
            // (the factor rule divides: lam / 10, not lam * 0.1, whose bits differ)
            double next = lam / rules::LAMBDA_FACTOR;
            if (o.gain_ratio) {
                // the quadratic model's reduction g.d - d.A d / 2 for the step d taken
                // (clipped to the box), A and g still those of s
                double predicted = 0.0;
                for (index_t u = 0; u < m; ++u) {
                    const double du = trial[u] - s[u];
                    double Ad = 0.0;
                    for (index_t v = 0; v < m; ++v) Ad += A[u * m + v] * (trial[v] - s[v]);
                    predicted += du * (g[u] - 0.5 * Ad);
                }
                const double rho = predicted > 0.0 ? gain / predicted : 0.0;
                const double t = 2.0 * rho - 1.0;
                next = lam * std::max(1.0 / 3.0, 1.0 - t * t * t);
                nu = 2.0;
            }
            copy_vector(trial, s, m);
            cost = trial_cost;
            normal_equations();
            lam = std::max(next, rules::LAMBDA_MIN);
            out.converged = cost <= exact || moved < o.xtol || gain <= o.ftol * trial_cost;
        } else if (o.gain_ratio) {
            lam *= nu;
            nu *= 2.0;
            out.converged = lam > rules::LAMBDA_MAX;
        } else {
            lam *= rules::LAMBDA_FACTOR;
            // the damping has turned the step into a vanishing gradient step
            out.converged = lam > rules::LAMBDA_MAX;
        }
        done = out.converged;
    }
    out.cost = cost;
    return out;
}

namespace detail {

// A node's distance to x: sum_kk p_kk (x_kk - WT[kk N + a])^2 over the N node weights WT
// (component-major, k x N), summed directly over kk in order, each term (p r) r rounded as
// written (no |x|^2 - 2 x.w + |w|^2 cancellation); the AVX2 pass does the same operations on
// four nodes at a time (no fused multiply-add): the same bits on every CPU, so every CPU
// picks the same start node.
//
// The running list of the best ``count`` nodes (nearest first, equal distances in index
// order) that the ranking offers each candidate to; ``last`` is its worst distance once full.
struct NearestList {
    index_t count;
    std::int64_t* index;
    double* dist;
    index_t filled = 0;
    // whether node distance d may enter: while not full any may; then only one not
    // >= the worst kept (strict, so a tie keeps the lower index already there)
    bool wants(double d) const { return filled < count || !(d >= dist[count - 1]); }
    void offer(index_t a, double d) {
        if (!wants(d)) return;
        index_t c = std::min(filled, count - 1);
        while (c > 0 && d < dist[c - 1]) {  // insertion: strict < keeps ties in index order
            dist[c] = dist[c - 1];
            index[c] = index[c - 1];
            --c;
        }
        dist[c] = d;
        index[c] = a;
        filled = std::min(filled + 1, count);
    }
};

// The ranking in one pass over the nodes: the distances of a block of nodes are formed in
// registers (the same operations in both passes, so the same bits) and the block is offered
// node by node only where one of them may enter the list: O(N k) with no store of N
// distances and no per-node branch once the list is full (it rarely changes after that).
inline void rank_plain(const double* WT, index_t k, index_t N, const double* x,
                       const double* p, NearestList& list) {
    constexpr index_t block = 16;
    double d[block];
    for (index_t a0 = 0; a0 < N; a0 += block) {
        const index_t len = std::min(block, N - a0);
        for (index_t j = 0; j < len; ++j) d[j] = 0.0;
        for (index_t kk = 0; kk < k; ++kk) {
            const double xk = x[kk], pk = p[kk];
            const double* row = WT + kk * N + a0;
            for (index_t j = 0; j < len; ++j) {
                const double r = xk - row[j];
                d[j] += pk * r * r;
            }
        }
        bool any = false;
        for (index_t j = 0; j < len; ++j) any |= list.wants(d[j]);
        if (any)
            for (index_t j = 0; j < len; ++j) list.offer(a0 + j, d[j]);
    }
}

#ifdef PSOM_FMA_KERNELS
__attribute__((target("avx2"))) inline void rank_avx2(const double* WT, index_t k, index_t N,
                                                      const double* x, const double* p,
                                                      NearestList& list) {
    index_t a = 0;
    alignas(32) double d[16];
    for (; a + 16 <= N; a += 16) {  // a block's sums compared in place
        __m256d acc0 = _mm256_setzero_pd(), acc1 = acc0, acc2 = acc0, acc3 = acc0;
        for (index_t kk = 0; kk < k; ++kk) {
            const __m256d xk = _mm256_set1_pd(x[kk]), pk = _mm256_set1_pd(p[kk]);
            const double* row = WT + kk * N + a;
            const __m256d r0 = _mm256_sub_pd(xk, _mm256_loadu_pd(row));
            const __m256d r1 = _mm256_sub_pd(xk, _mm256_loadu_pd(row + 4));
            const __m256d r2 = _mm256_sub_pd(xk, _mm256_loadu_pd(row + 8));
            const __m256d r3 = _mm256_sub_pd(xk, _mm256_loadu_pd(row + 12));
            acc0 = _mm256_add_pd(acc0, _mm256_mul_pd(_mm256_mul_pd(pk, r0), r0));
            acc1 = _mm256_add_pd(acc1, _mm256_mul_pd(_mm256_mul_pd(pk, r1), r1));
            acc2 = _mm256_add_pd(acc2, _mm256_mul_pd(_mm256_mul_pd(pk, r2), r2));
            acc3 = _mm256_add_pd(acc3, _mm256_mul_pd(_mm256_mul_pd(pk, r3), r3));
        }
        if (list.filled == list.count) {
            // wants(): not >= the worst kept (unordered counts as "may enter", as there)
            const __m256d worst = _mm256_set1_pd(list.dist[list.count - 1]);
            const __m256d enter = _mm256_or_pd(
                _mm256_or_pd(_mm256_cmp_pd(acc0, worst, _CMP_NGE_UQ),
                             _mm256_cmp_pd(acc1, worst, _CMP_NGE_UQ)),
                _mm256_or_pd(_mm256_cmp_pd(acc2, worst, _CMP_NGE_UQ),
                             _mm256_cmp_pd(acc3, worst, _CMP_NGE_UQ)));
            if (_mm256_movemask_pd(enter) == 0) continue;
        }
        _mm256_store_pd(d, acc0);
        _mm256_store_pd(d + 4, acc1);
        _mm256_store_pd(d + 8, acc2);
        _mm256_store_pd(d + 12, acc3);
        for (index_t j = 0; j < 16; ++j) list.offer(a + j, d[j]);
    }
    for (; a < N; ++a) {  // the tail as rank_plain's
        double acc = 0.0;
        for (index_t kk = 0; kk < k; ++kk) {
            const double r = x[kk] - WT[kk * N + a];
            acc += p[kk] * r * r;
        }
        list.offer(a, acc);
    }
}
#endif

}  // namespace detail

/// The ``count`` nodes nearest to x in the metric p (distances over the N node weights WT,
/// component-major k x N, summed directly in component order, the same bits on every CPU),
/// nearest first; of equally distant nodes the lower index first. One pass, O(N k), no
/// scratch: the distances are compared as they are formed.
inline void nearest_nodes(const double* WT, index_t k, index_t N, const double* x,
                          const double* p, index_t count, std::int64_t* index,
                          double* dist_out) {
    detail::NearestList list{count, index, dist_out};
#ifdef PSOM_FMA_KERNELS
    if (detail::fused()) return detail::rank_avx2(WT, k, N, x, p, list);
#endif
    detail::rank_plain(WT, k, N, x, p, list);
}

/// The fate of a finished search (psom.search.assess, psom.rules.residuals), but the box-face
/// rule, which needs the Jacobian at s* (pinned_at_bounds): ``check_faces`` says whether it
/// must still be applied (s* on a face of the box and a match so far).
struct Fate {
    Status status;
    double residual;
    bool extrapolated;
    bool check_faces;
};

/// ``cost`` and ``ps`` in the metric the search saw (k searched components), ``reference``
/// their default metric (null: 1); s* (m) against the box and the domain.
inline Fate assess(const double* ps, const double* reference, index_t k, double cost,
                   bool converged, const double* s, index_t m, const double* lower,
                   const double* upper, const double* dom_lo, const double* dom_hi,
                   double residual_tol) {
    double weight = 0.0;
    for (index_t kk = 0; kk < k; ++kk) weight += ps[kk] / (reference ? reference[kk] : 1.0);
    Fate f{Status::matched, std::sqrt(cost / weight), false, false};
    bool on_face = false, finite = true;
    for (index_t v = 0; v < m; ++v) {
        const double tol = rules::DOMAIN_TOLERANCE * (dom_hi[v] - dom_lo[v]);
        if (s[v] < dom_lo[v] - tol || s[v] > dom_hi[v] + tol) f.extrapolated = true;
        if (s[v] <= lower[v] || s[v] >= upper[v]) on_face = true;
        if (!std::isfinite(s[v])) finite = false;
    }
    f.status = f.extrapolated ? Status::extrapolated : Status::matched;
    if (!(f.residual <= residual_tol)) f.status = Status::nearest;
    if (!converged || !std::isfinite(cost) || !finite)
        f.status = Status::not_converged;
    else  // the face rule can only turn a match into NEAREST
        f.check_faces = on_face && f.status != Status::nearest;
    return f;
}

/// Whether a face of the search box stopped the search (psom.search.pinned_at_bounds): the
/// one-axis Gauss-Newton step at s* points out of a face it lies on by more than xtol of the
/// box span. x, p (k), w (the k searched components at s*, ``w[position[kk]]``; position null:
/// w[kk]), Jt (m x k) at s*.
inline bool pinned_at_bounds(const double* x, const double* p, const double* w,
                             const index_t* position, const double* Jt, index_t k,
                             const double* s, index_t m, const double* lower,
                             const double* upper, double xtol) {
    for (index_t v = 0; v < m; ++v) {
        double descent = 0.0, curvature = 0.0;
        for (index_t kk = 0; kk < k; ++kk) {
            const double Jp = Jt[v * k + kk] * p[kk];
            descent += Jp * (x[kk] - w[position ? position[kk] : kk]);
            curvature += Jp * Jt[v * k + kk];
        }
        double step;
        if (curvature != 0.0)
            step = descent / curvature;
        else if (descent != 0.0)
            step = descent > 0.0 ? std::numeric_limits<double>::infinity()
                                 : -std::numeric_limits<double>::infinity();
        else
            continue;  // 0 / 0: no direction
        const double span = upper[v] - lower[v];
        const double reach = xtol * (std::isfinite(span) ? span : 1.0);
        if ((s[v] <= lower[v] && step < -reach) || (s[v] >= upper[v] && step > reach)) return true;
    }
    return false;
}

/// A result row (RowLayout): x (given where p > 0, else w), s*, w(s*) (d), then cost (in the
/// caller's metric), iterations, converged, extrapolated, residual, status.
inline void write_row(double* row, const RowLayout& L, const double* x, const double* p,
                      const index_t* position, index_t k, const double* s,
                      const double* w_full, double cost, int iterations, bool converged,
                      const Fate& f) {
    for (index_t j = 0; j < L.d; ++j) {
        row[L.x() + j] = w_full[j];
        row[L.w() + j] = w_full[j];
    }
    for (index_t kk = 0; kk < k; ++kk)
        if (p[kk] > 0.0) row[L.x() + position[kk]] = x[kk];
    for (index_t v = 0; v < L.m; ++v) row[L.s() + v] = s[v];
    double* stats = row + L.stats();
    stats[0] = cost;
    stats[1] = iterations;
    stats[2] = converged ? 1.0 : 0.0;
    stats[3] = f.extrapolated ? 1.0 : 0.0;
    stats[4] = f.residual;
    stats[5] = static_cast<double>(static_cast<int>(f.status));
}

class PreparedCompletion {
 public:
    explicit PreparedCompletion(CompletionSpec spec);

    index_t dims() const { return m_; }                ///< m
    index_t searched() const { return k_; }            ///< k (given components)
    index_t components() const { return spec_.d; }     ///< d
    RowLayout layout() const { return {spec_.d, m_}; }
    index_t width() const { return layout().width(); }
    const CompletionSpec& spec() const { return spec_; }

    /// Scratch for complete() (allocate once per thread, reuse for every query).
    Workspace workspace() const { return Workspace{std::vector<double>(work_size_)}; }

    /// Complete one query: x (k, finite where p > 0), metric p (k, >= 0) of the searched
    /// components; writes one result row (width() doubles). With no node weights in the
    /// spec the start point is read from the row's s slot. Allocation-free.
    void complete(const double* x, const double* p, double* row, Workspace& ws) const;

    /// Tabulate w and the Jacobian at every node's default start point (Eq. 5.2 shift
    /// included): most searches start there, and their first evaluation becomes a look-up
    /// (the same numbers). One evaluation per node, N (k + m k) doubles; call it before the
    /// completion is shared between threads. Without node weights it does nothing.
    void tabulate_starts();
    bool has_start_table() const { return !table_w_.empty(); }

    /// Complete B queries X (B x k) with metrics P (B x k, or 1 x k shared by all when
    /// ``shared_metric``) into rows R (B x width()), over ``workers`` threads (contiguous
    /// equal slices; each query's answer does not depend on the partition).
    void complete_batch(index_t B, const double* X, const double* P, bool shared_metric,
                        double* R, int workers = 1) const;

 private:
    index_t start_point(const double* x, const double* p, double* s, double* pf) const;
    void node_start(index_t node, bool shift, double* s) const;
    void outputs(const double* s, double* w_full, double* work) const;

    CompletionSpec spec_;
    index_t m_ = 0, k_ = 0, d_out_ = 0, N_ = 0;
    std::vector<double> low_, high_;  // Eq. 5.2 shifts per axis
    std::vector<double> WT_;          // node weights, component-major (k x N)
    std::vector<double> table_w_, table_Jt_;  // tabulate_starts(): N x k, N x m x k
    std::size_t work_size_ = 0;
};


/// A PSOM model as C++ callers hold it (psom.PSOM's state): the node axes, the lattice
/// weights (N x d, nodes in C order over the axes) and the domain. prepare() builds the
/// PreparedCompletion from chosen given components exactly as psom.PSOM.mapping /
/// PSOM.complete prepare it (default metric span^-2 per component, Eq. 8.3; the margin
/// box around the domain, optionally intersected with bounds; parameter components copied).
class Manifold {
 public:
    /// ``axes``: node coordinates per axis (each strictly increasing); ``weights``: N x d;
    /// ``domain_lo`` / ``domain_hi``: the domain per axis (empty: the node box).
    Manifold(std::vector<std::vector<double>> axes, std::vector<double> weights, index_t d,
             std::vector<double> domain_lo = {}, std::vector<double> domain_hi = {});

    index_t dims() const { return static_cast<index_t>(axes_.size()); }
    index_t components() const { return d_; }
    const std::vector<std::vector<double>>& axes() const { return axes_; }
    const std::vector<double>& weights() const { return weights_; }
    /// The default metric (Eq. 8.3): 1 / span^2 of each component over the nodes (1 where
    /// the component is constant).
    const std::vector<double>& metric_weights() const { return metric_; }

    /// The completion from the given components ``inputs`` (column indices < d).
    /// ``margin`` < 0: no margin box (unbounded search); ``bounds_lo`` / ``bounds_hi``
    /// (empty or one per axis) intersect the box.
    PreparedCompletion prepare(const std::vector<index_t>& inputs,
                               const CompletionOptions& options = {}, double margin = 0.1,
                               const std::vector<double>& bounds_lo = {},
                               const std::vector<double>& bounds_hi = {}) const;

 private:
    std::vector<std::vector<double>> axes_;
    std::vector<LagrangeAxis> bases_;
    std::vector<double> weights_, metric_, dom_lo_, dom_hi_;
    index_t d_ = 0;
};

// ------------------------------------------------------------------ implementation

inline PreparedCompletion::PreparedCompletion(CompletionSpec spec) : spec_(std::move(spec)) {
    if (!spec_.search) throw std::invalid_argument("CompletionSpec.search is required");
    if (!spec_.output) spec_.output = spec_.search;
    m_ = spec_.search->dims();
    k_ = spec_.search->components();
    d_out_ = static_cast<index_t>(spec_.evaluated.size());
    const index_t d = spec_.d;
    auto need = [](bool ok, const char* what) {
        if (!ok) throw std::invalid_argument(what);
    };
    need(spec_.output->dims() == m_, "output evaluator: dims differ from the search's");
    need(spec_.output->components() == d_out_, "output evaluator: components != evaluated");
    need(static_cast<index_t>(spec_.position.size()) == k_, "position: one per searched component");
    need(static_cast<index_t>(spec_.parameter.size()) == d, "parameter: one per component");
    need(static_cast<index_t>(spec_.axes.size()) == m_, "axes: one per dimension");
    for (auto* v : {&spec_.spans, &spec_.lower, &spec_.upper, &spec_.domain_lo, &spec_.domain_hi})
        need(static_cast<index_t>(v->size()) == m_, "spans / box / domain: one per dimension");
    for (index_t c : spec_.position) need(c >= 0 && c < d, "position out of range");
    for (index_t c : spec_.evaluated) need(c >= 0 && c < d, "evaluated out of range");
    for (index_t a : spec_.parameter) need(a >= -1 && a < m_, "parameter axis out of range");
    need(spec_.reference.empty() || static_cast<index_t>(spec_.reference.size()) == k_,
         "reference: one per searched component");
    index_t N = 1;
    for (const auto& a : spec_.axes) N *= static_cast<index_t>(a.size());
    if (!spec_.start_nodes.empty()) {  // scattered nodes: their own count, no border shift
        N = static_cast<index_t>(spec_.start_nodes.size()) / std::max<index_t>(m_, 1);
        need(N * m_ == static_cast<index_t>(spec_.start_nodes.size()), "start_nodes: N x m");
        spec_.options.border_shift = false;
    }
    N_ = spec_.node_weights.empty() ? 0 : N;
    need(spec_.node_weights.empty() || static_cast<index_t>(spec_.node_weights.size()) == N * k_,
         "node_weights: N x k");
    WT_.resize(N_ * k_);
    for (index_t a = 0; a < N_; ++a)
        for (index_t kk = 0; kk < k_; ++kk) WT_[kk * N_ + a] = spec_.node_weights[a * k_ + kk];
    low_.resize(m_);
    high_.resize(m_);
    for (index_t v = 0; v < m_; ++v)
        rules::border_shifts(spec_.axes[v].data(), static_cast<index_t>(spec_.axes[v].size()),
                             low_[v], high_[v]);
    const std::size_t eval =
        std::max(evaluator_scratch(*spec_.search, spec_.options), spec_.output->work_size());
    need(!spec_.options.full_hessian || spec_.search->has_hessian(),
         "full_hessian: the search evaluator has no second derivatives");
    // s, ps, the search's scratch, w_full, w_out, dist, pf, the evaluators' scratch
    work_size_ = static_cast<std::size_t>(m_ + k_ + d + d_out_ + N_ + k_) +
                 search_scratch(m_, k_) + eval;
}

inline index_t PreparedCompletion::start_point(const double* x, const double* p, double* s,
                                              double* pf) const {
    // The nearest node (ties to the lower index), shifted off the border unless the query
    // matches it, in the search box (psom.search.start_points). A target whose squared
    // distances would overflow is ranked in the metric p / f^2 (rules::distance_scale).
    const double f = rules::distance_scale(x, p, k_);
    for (index_t kk = 0; kk < k_; ++kk) pf[kk] = p[kk] / f / f;
    std::int64_t nearest_index = 0;
    double nearest = 0.0;
    nearest_nodes(WT_.data(), k_, N_, x, pf, 1, &nearest_index, &nearest);  // the one ranking
    const index_t best = static_cast<index_t>(nearest_index);
    double total = 0.0;
    for (index_t kk = 0; kk < k_; ++kk) total += pf[kk] * x[kk] * x[kk];
    const bool exact = nearest * f * f / f / f <= rules::EXACT_START * total;
    const bool shift = spec_.options.border_shift && !exact;
    node_start(best, shift, s);
    if (table_w_.empty()) return -1;
    if (shift == spec_.options.border_shift) return best;  // the tabulated start
    // an exact match starts on its node unshifted: tabulated only if no digit is a border
    index_t rest = best;
    for (index_t v = m_ - 1; v >= 0; --v) {
        const index_t n = static_cast<index_t>(spec_.axes[v].size());
        const index_t digit = rest % n;
        rest /= n;
        if (n > 1 && (digit == 0 || digit == n - 1)) return -1;
    }
    return best;
}

inline void PreparedCompletion::node_start(index_t node, bool shift, double* s) const {
    if (!spec_.start_nodes.empty()) {  // a scattered node: its coordinates, in the box
        for (index_t v = 0; v < m_; ++v)
            s[v] = std::min(std::max(spec_.start_nodes[node * m_ + v], spec_.lower[v]),
                            spec_.upper[v]);
        return;
    }
    // node (C order) -> its coordinates, moved inward by Eq. 5.2 on a border, in the box
    index_t rest = node;
    for (index_t v = m_ - 1; v >= 0; --v) {
        const index_t n = static_cast<index_t>(spec_.axes[v].size());
        const index_t digit = rest % n;
        rest /= n;
        double t = spec_.axes[v][digit];
        if (shift && n > 1) {
            if (digit == 0) t += low_[v];
            if (digit == n - 1) t -= high_[v];
        }
        s[v] = std::min(std::max(t, spec_.lower[v]), spec_.upper[v]);
    }
}

inline void PreparedCompletion::tabulate_starts() {
    // (a full-Hessian search evaluates its second derivatives at the start too: no table)
    if (N_ == 0 || !table_w_.empty() || spec_.options.full_hessian) return;
    std::vector<double> w(N_ * k_), Jt(N_ * m_ * k_), s(m_), work(spec_.search->work_size());
    for (index_t a = 0; a < N_; ++a) {
        node_start(a, spec_.options.border_shift, s.data());
        spec_.search->evaluate(s.data(), w.data() + a * k_, Jt.data() + a * m_ * k_, work.data());
    }
    table_w_ = std::move(w);
    table_Jt_ = std::move(Jt);
}

inline void PreparedCompletion::outputs(const double* s, double* w_full, double* work) const {
    // the evaluated columns from the output evaluator, each parameter component copied
    // from its axis' coordinate (it interpolates that coordinate exactly)
    double* w_out = work;
    if (d_out_ > 0) spec_.output->evaluate(s, w_out, nullptr, work + d_out_);
    for (index_t j = 0; j < d_out_; ++j) w_full[spec_.evaluated[j]] = w_out[j];
    for (index_t j = 0; j < spec_.d; ++j)
        if (spec_.parameter[j] >= 0) w_full[j] = s[spec_.parameter[j]];
}

inline void PreparedCompletion::complete(const double* x, const double* p, double* row,
                                         Workspace& ws) const {
    if (ws.data.size() < work_size_) ws.data.resize(work_size_);
    const index_t m = m_, k = k_, d = spec_.d;
    const CompletionOptions& o = spec_.options;
    double* s = ws.data.data();
    double* ps = s + m;
    double* scratch = ps + k;  // search_scratch(m, k): trial, w, Jt, ...
    double* w_full = scratch + search_scratch(m, k);
    // outputs() writes w_out and uses what follows it (N_ doubles, pf, work) as its
    // scratch: the start ranking and the search's evaluation are not live then
    double* w_out = w_full + d;
    double* pf = w_out + d_out_ + N_;
    double* work = pf + k;
    const RowLayout L = layout();

    // the search sees the metric divided by a power of two (rules::metric_scale)
    const bool scale_metric = !spec_.reference.empty();
    const double scale = scale_metric ? rules::metric_scale(p, spec_.reference.data(), k) : 1.0;
    for (index_t kk = 0; kk < k; ++kk) ps[kk] = p[kk] / scale;
    index_t table_row = -1;
    if (N_ == 0) {  // no node weights: the start point is given in the row
        for (index_t v = 0; v < m; ++v)
            s[v] = std::min(std::max(row[L.s() + v], spec_.lower[v]), spec_.upper[v]);
    } else {
        table_row = start_point(x, p, s, pf);
    }
    const SearchOutcome found = levenberg_marquardt(
        *spec_.search, x, ps, s, spec_.lower.data(), spec_.upper.data(), spec_.spans.data(), o,
        scratch, work, [&](const double* trial) {
            outputs(trial, w_full, w_out);
            double total = 0.0;
            for (index_t kk = 0; kk < k; ++kk) {
                const double r = x[kk] - w_full[spec_.position[kk]];
                total += ps[kk] * r * r;
            }
            return 0.5 * total;
        },
        table_row >= 0 ? table_w_.data() + table_row * k : nullptr,
        table_row >= 0 ? table_Jt_.data() + table_row * m * k : nullptr);
    const double cost = found.cost;
    const bool converged = found.converged;
    if (!found.ready) {
        if (found.evaluated_at_s && spec_.output == spec_.search) {
            // the output components are the searched ones and the search's last evaluation
            // was at s*: its values are w(s*), the same bits as a values-only evaluation
            // (every sum runs in the same order with or without the derivative rows)
            const double* w_search = scratch + m;
            for (index_t j = 0; j < d_out_; ++j) w_full[spec_.evaluated[j]] = w_search[j];
            for (index_t j = 0; j < spec_.d; ++j)
                if (spec_.parameter[j] >= 0) w_full[j] = s[spec_.parameter[j]];
        } else {
            outputs(s, w_full, w_out);
        }
    }

    Fate fate = assess(ps, scale_metric ? spec_.reference.data() : nullptr, k, cost, converged, s,
                       m, spec_.lower.data(), spec_.upper.data(), spec_.domain_lo.data(),
                       spec_.domain_hi.data(), o.residual_tol);
    if (fate.check_faces) {  // the Jacobian at s* decides
        double* w = scratch + m;
        double* Jt = w + k;
        spec_.search->evaluate(s, w, Jt, work);
        if (pinned_at_bounds(x, p, w_full, spec_.position.data(), Jt, k, s, m, spec_.lower.data(),
                             spec_.upper.data(), o.xtol))
            fate.status = Status::nearest;
    }
    write_row(row, L, x, p, spec_.position.data(), k, s, w_full, cost * scale, found.iterations,
              converged, fate);
}

inline void PreparedCompletion::complete_batch(index_t B, const double* X, const double* P,
                                               bool shared_metric, double* R, int workers) const {
    const index_t k = k_, width = this->width();
    parallel_slices(B, workers, [&](index_t lo, index_t hi) {
        Workspace ws = workspace();
        for (index_t b = lo; b < hi; ++b)
            complete(X + b * k, shared_metric ? P : P + b * k, R + b * width, ws);
    });
}


inline Manifold::Manifold(std::vector<std::vector<double>> axes, std::vector<double> weights,
                          index_t d, std::vector<double> domain_lo, std::vector<double> domain_hi)
    : axes_(std::move(axes)), weights_(std::move(weights)), dom_lo_(std::move(domain_lo)),
      dom_hi_(std::move(domain_hi)), d_(d) {
    if (axes_.empty()) throw std::invalid_argument("axes: at least one node axis");
    if (d_ < 1) throw std::invalid_argument("d: at least one component");
    index_t N = 1;
    for (const auto& a : axes_) {
        bases_.push_back(LagrangeAxis::from_nodes(a.data(), static_cast<index_t>(a.size())));
        N *= static_cast<index_t>(a.size());
    }
    if (static_cast<index_t>(weights_.size()) != N * d_)
        throw std::invalid_argument("weights: N x d values (N = product of the axis sizes)");
    const index_t m = dims();
    if (dom_lo_.empty()) {
        for (const auto& a : axes_) {
            dom_lo_.push_back(a.front());
            dom_hi_.push_back(a.back());
        }
    }
    if (static_cast<index_t>(dom_lo_.size()) != m || static_cast<index_t>(dom_hi_.size()) != m)
        throw std::invalid_argument("domain: one (lo, hi) per axis");
    metric_.assign(d_, 1.0);
    for (index_t j = 0; j < d_; ++j) {
        double lo = weights_[j], hi = weights_[j];
        for (index_t a = 1; a < N; ++a) {
            lo = std::min(lo, weights_[a * d_ + j]);
            hi = std::max(hi, weights_[a * d_ + j]);
        }
        const double span = hi - lo;
        if (span > 0) metric_[j] = 1.0 / (span * span);
    }
}

inline PreparedCompletion Manifold::prepare(const std::vector<index_t>& inputs,
                                            const CompletionOptions& options, double margin,
                                            const std::vector<double>& bounds_lo,
                                            const std::vector<double>& bounds_hi) const {
    const index_t m = dims(), k = static_cast<index_t>(inputs.size());
    index_t N = 1;
    for (const auto& a : axes_) N *= static_cast<index_t>(a.size());
    CompletionSpec spec;
    spec.d = d_;
    spec.position = inputs;
    spec.axes = axes_;
    spec.options = options;
    for (index_t c : inputs)
        if (c < 0 || c >= d_) throw std::out_of_range("inputs: a component index < d");
    // parameter components: the node coordinate of one axis at every node
    spec.parameter.assign(d_, -1);
    for (index_t j = 0; j < d_; ++j)
        for (index_t v = 0; v < m && spec.parameter[j] < 0; ++v) {
            bool same = true;
            index_t stride = 1;
            for (index_t u = m - 1; u > v; --u) stride *= static_cast<index_t>(axes_[u].size());
            const index_t n = static_cast<index_t>(axes_[v].size());
            for (index_t a = 0; a < N && same; ++a)
                same = weights_[a * d_ + j] == axes_[v][(a / stride) % n];
            if (same) spec.parameter[j] = v;
        }
    for (index_t j = 0; j < d_; ++j)
        if (spec.parameter[j] < 0) spec.evaluated.push_back(j);
    spec.search = std::make_shared<TensorEvaluator>(
        TensorEvaluator::from_lattice(bases_, weights_.data(), d_, inputs));
    spec.output = std::make_shared<TensorEvaluator>(
        TensorEvaluator::from_lattice(bases_, weights_.data(), d_, spec.evaluated));
    spec.node_weights.resize(N * k);
    for (index_t a = 0; a < N; ++a)
        for (index_t kk = 0; kk < k; ++kk) spec.node_weights[a * k + kk] = weights_[a * d_ + inputs[kk]];
    const double inf = std::numeric_limits<double>::infinity();
    for (index_t v = 0; v < m; ++v) {
        spec.spans.push_back(axes_[v].back() - axes_[v].front());
        const double span = dom_hi_[v] - dom_lo_[v];
        double lo = margin < 0 ? -inf : dom_lo_[v] - margin * span;
        double hi = margin < 0 ? inf : dom_hi_[v] + margin * span;
        if (!bounds_lo.empty()) lo = std::max(lo, bounds_lo.at(v));
        if (!bounds_hi.empty()) hi = std::min(hi, bounds_hi.at(v));
        if (lo > hi) throw std::invalid_argument("bounds do not overlap the search box");
        spec.lower.push_back(lo);
        spec.upper.push_back(hi);
    }
    spec.domain_lo = dom_lo_;
    spec.domain_hi = dom_hi_;
    for (index_t c : inputs) spec.reference.push_back(metric_[c]);
    return PreparedCompletion(std::move(spec));
}

}  // namespace psom

#endif  // PSOM_COMPLETION_HPP
