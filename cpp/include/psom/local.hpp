// psom/local.hpp: the Local-PSOM search (psom.local.LocalPSOM): each query's search runs on
// a window of n' consecutive nodes per axis, and the interval rules move the window one node
// towards s* and search again until the window holds s*. Header-only, C++17.
#ifndef PSOM_LOCAL_HPP
#define PSOM_LOCAL_HPP

#include <algorithm>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "basis.hpp"
#include "completion.hpp"
#include "evaluation.hpp"
#include "linalg.hpp"
#include "rules.hpp"

namespace psom {

/// Window selection rules of psom.local (the codes of psom.compiled's local search).
enum class WindowRule : int { centred = 0, shift = 1, lower = 2, upper = 3 };

/// First node of the window that ``rule`` assigns to t on one axis of n nodes
/// (LocalPSOM._windows_from_s).
inline index_t window_start(double t, const double* axis, index_t n, index_t width,
                            WindowRule rule) {
    index_t start;
    if (rule == WindowRule::centred) {  // centred on the nearest node
        index_t j = 0;
        while (j < n && axis[j] < t) ++j;  // searchsorted, side "left"
        j = std::min(std::max(j, index_t(1)), n - 1);
        const index_t nearest = t - axis[j - 1] < axis[j] - t ? j - 1 : j;
        start = nearest - (width - 1) / 2;
    } else {  // around the node interval that holds t
        index_t j = 0;
        while (j < n && axis[j] <= t) ++j;  // searchsorted, side "right"
        const index_t interval = std::min(std::max(j - 1, index_t(0)), n - 2);
        index_t below;
        if (rule == WindowRule::shift)
            below = width / 2 - 1;
        else if (rule == WindowRule::lower)
            below = (width - 1) / 2;
        else
            below = (width - 3) / 2;
        start = interval - below;
    }
    return std::min(std::max(start, index_t(0)), n - width);
}

/// A Local-PSOM search: views of its query-independent tables (the sliding windows of
/// every axis, the lattice strides, the window's node offsets, the node weights, the box).
///
/// Nothing is copied: every pointer must outlive the LocalSearch (a view, built per batch;
/// the windows' bases, which do not change with the weights, are built once per model).
struct LocalSearch {
    const SlidingAxis* axes = nullptr;  ///< m axes
    index_t m = 0;
    const std::int64_t* strides = nullptr;  ///< flat-lattice stride per axis
    /// offsets2[a2 N1 + a1]: flat offset of the window node with group indices (a1, a2)
    /// from the window's first node
    const std::int64_t* offsets2 = nullptr;
    WindowRule rule = WindowRule::centred;
    int rounds = 1;                       ///< searches per query at most
    const double* weights = nullptr;      ///< N x k, the searched components
    index_t k = 0;
    const double* output_weights = nullptr;  ///< N x d, the components evaluated at s*
    index_t d = 0;
    const double* spans = nullptr;      ///< m
    const double* lower = nullptr;      ///< m
    const double* upper = nullptr;      ///< m
    const double* reference = nullptr;  ///< k: the default metric of the searched components
    CompletionOptions options;

    index_t dims() const { return m; }

    /// The shape of every window (n' nodes per axis).
    TensorShape window_shape() const {
        TensorShape t;
        t.m = dims();
        t.split = (t.m + 1) / 2;
        for (index_t v = 0; v < t.m; ++v) {
            (v < t.split ? t.N1 : t.N2) *= axes[v].width;
            t.n_max = std::max(t.n_max, axes[v].width);
        }
        return t;
    }

    /// Doubles of scratch of one search().
    std::size_t work_size() const {
        const index_t m = dims();
        const TensorShape t = window_shape();
        // W, W_out, ps, the search's scratch, the evaluation's, the check's values
        return static_cast<std::size_t>(t.N2 * t.N1 * (k + d) + 2 * k) +
               search_scratch(m, k) + std::max(t.work_size(k), t.work_size(d));
    }

    /// One query: x, p (k), s (m: its start, then s*), window (m: its first node per axis,
    /// then the final one); w_out (d) = w(s*) on the final window. Returns the outcome
    /// (cost in the caller's metric; converged is false where the window still moved after
    /// the last round). ``work``: work_size() doubles. Allocation-free.
    SearchOutcome search(const double* x, const double* p, double* s, std::int64_t* window,
                         double* w_out, double* work) const {
        const index_t m = dims();
        const TensorShape shape = window_shape();
        const index_t N1 = shape.N1, N2 = shape.N2;
        double* W = work;
        double* W_out = W + N2 * k * N1;
        double* ps = W_out + N2 * d * N1;
        double* values = ps + k;  // the check's w (k)
        double* scratch = values + k;
        double* ework = scratch + search_scratch(m, k);
        const LagrangeAxis* bases[32];
        if (m > 32) throw std::invalid_argument("LocalSearch: at most 32 axes");

        const double scale = rules::metric_scale(p, reference, k);
        for (index_t kk = 0; kk < k; ++kk) ps[kk] = p[kk] / scale;
        SearchOutcome total{std::numeric_limits<double>::infinity(), 0, false, false};
        bool settled = false;
        for (int round = 0; round < rounds; ++round) {
            load(window, weights, k, W, bases);
            for (index_t v = 0; v < m; ++v) s[v] = std::min(std::max(s[v], lower[v]), upper[v]);
            WindowEvaluator ev(bases, shape, W, k);
            const SearchOutcome found = levenberg_marquardt(
                ev, x, ps, s, lower, upper, spans, options, scratch, ework,
                [&](const double* trial) {
                    // the check values the searched components themselves at the trial
                    ev.evaluate(trial, values, nullptr, ework);
                    double c = 0.0;
                    for (index_t kk = 0; kk < k; ++kk) {
                        const double r = x[kk] - values[kk];
                        c += ps[kk] * r * r;
                    }
                    return 0.5 * c;
                });
            total.cost = found.cost;
            total.converged = found.converged;
            total.iterations += found.iterations;
            if (rule == WindowRule::centred) {
                settled = true;
                break;
            }
            bool moved = false;
            for (index_t v = 0; v < m; ++v) {
                const SlidingAxis& a = axes[v];
                const index_t n = static_cast<index_t>(a.nodes.size());
                const index_t target = window_start(s[v], a.nodes.data(), n, a.width, rule);
                if (target != window[v]) {
                    moved = true;
                    window[v] += target > window[v] ? 1 : -1;
                }
            }
            if (!moved) {
                settled = true;
                break;
            }
            // walk one node per round towards s* and continue from s* clipped into the new
            // window: a far extrapolation of one window must not decide the next one
            for (index_t v = 0; v < m; ++v) {
                const SlidingAxis& a = axes[v];
                s[v] = std::min(std::max(s[v], a.nodes[window[v]]), a.nodes[window[v] + a.width - 1]);
            }
        }
        load(window, output_weights, d, W_out, bases);
        WindowEvaluator out(bases, shape, W_out, d);
        out.evaluate(s, w_out, nullptr, ework);
        total.cost *= scale;
        total.converged = total.converged && settled;
        return total;
    }

 private:
    // The window's bases and its weights W (N2 x c N1, packed as ManifoldEvaluator packs).
    void load(const std::int64_t* window, const double* flat, index_t c, double* W,
              const LagrangeAxis** bases) const {
        const index_t m = dims();
        index_t first = 0;
        for (index_t v = 0; v < m; ++v) {
            first += window[v] * strides[v];
            bases[v] = &axes[v].windows[window[v]];
        }
        const TensorShape shape = window_shape();
        const index_t N1 = shape.N1, N2 = shape.N2;
        for (index_t a2 = 0; a2 < N2; ++a2)
            for (index_t kk = 0; kk < c; ++kk)
                for (index_t a1 = 0; a1 < N1; ++a1)
                    W[a2 * c * N1 + kk * N1 + a1] = flat[(first + offsets2[a2 * N1 + a1]) * c + kk];
    }

    // tensor_evaluate on one window's bases and weights, as an Evaluator for the search
    struct WindowEvaluator final : Evaluator {
        WindowEvaluator(const LagrangeAxis* const* b, const TensorShape& s, const double* w,
                        index_t c)
            : bases(b), shape(s), W(w), k(c) {}
        index_t dims() const override { return shape.m; }
        index_t components() const override { return k; }
        std::size_t work_size() const override { return shape.work_size(k); }
        void evaluate(const double* s, double* w, double* Jt, double* work) const override {
            tensor_evaluate(bases, shape, W, k, s, w, Jt, work);
        }
        const LagrangeAxis* const* bases;
        TensorShape shape;
        const double* W;
        index_t k;
    };
};

}  // namespace psom

#endif  // PSOM_LOCAL_HPP
