// psom/local.hpp: the Local-PSOM search (psom.local.LocalPSOM): each query's search runs on
// a window of n' consecutive nodes per axis; under every selection rule the window is
// re-selected at s*, moves one node towards the window s* selects and the search goes on,
// and the answer is w(s*) on the window s* selects (the one manifold model(s) defines).
// Header-only, C++17.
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
#include "threads.hpp"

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

    /// The search over these (borrowed) arrays, each field as named above.
    static LocalSearch over(const SlidingAxis* axes, index_t m, const std::int64_t* strides,
                            const std::int64_t* offsets2, WindowRule rule, int rounds,
                            const double* weights, index_t k, const double* output_weights,
                            index_t d, const double* spans, const double* lower,
                            const double* upper, const double* reference,
                            const CompletionOptions& options) {
        LocalSearch ls;
        ls.axes = axes;
        ls.m = m;
        ls.strides = strides;
        ls.offsets2 = offsets2;
        ls.rule = rule;
        ls.rounds = rounds;
        ls.weights = weights;
        ls.k = k;
        ls.output_weights = output_weights;
        ls.d = d;
        ls.spans = spans;
        ls.lower = lower;
        ls.upper = upper;
        ls.reference = reference;
        ls.options = options;
        return ls;
    }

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

        const TensorShape t = window_shape();
        // W, W_out, ps, the search's scratch, the evaluation's (with second derivatives
        // for the full Hessian), the check's values
        const std::size_t eval = std::max(
            options.full_hessian ? std::max(t.work_size(k), t.hessian_work_size(k))
                                 : t.work_size(k),
            t.work_size(d));
        return static_cast<std::size_t>(t.N2 * t.N1 * (k + d) + 2 * k) +
               search_scratch(m, k) + eval;
    }

    /// One query: x, p (k), s (m: its start, then s*), window (m: its first node per axis,
    /// then the window s* selects); w_out (d) = w(s*) on that window, model(s*). Returns the
    /// outcome: the cost in the caller's metric, of w_out; converged is the
    /// last search's, and false for an interval rule whose window still moved after the last
    /// round (a centred window can alternate between two nodes where the piecewise manifold
    /// jumps: there the residual of model(s*) decides). ``work``: work_size() doubles.
    /// Allocation-free. This is the one Local-PSOM rule: psom.LocalPSOM's compiled engine and
    /// LocalCompletion run it, and LocalPSOM's NumPy loop is its reference.
    SearchOutcome search(const double* x, const double* p, double* s, std::int64_t* window,
                         double* w_out, double* work) const {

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
        SearchOutcome total{std::numeric_limits<double>::infinity(), 0, false, false, false};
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
            total.cost = found.cost * scale;
            total.converged = found.converged;
            total.iterations += found.iterations;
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
        // One manifold: where the window still moved after the last round, the answer is
        // model(s*), w(s*) on the window s* selects, and its cost is that of this w (not the
        // last search's, on the window before): the residual there decides the status.
        if (!settled) {
            for (index_t v = 0; v < m; ++v) {
                const SlidingAxis& a = axes[v];
                window[v] = window_start(s[v], a.nodes.data(),
                                         static_cast<index_t>(a.nodes.size()), a.width, rule);
            }
            load(window, weights, k, W, bases);
            WindowEvaluator(bases, shape, W, k).evaluate(s, values, nullptr, ework);
            double c = 0.0;
            for (index_t kk = 0; kk < k; ++kk) {
                const double r = x[kk] - values[kk];
                c += p[kk] * r * r;
            }
            total.cost = 0.5 * c;
        }
        load(window, output_weights, d, W_out, bases);
        WindowEvaluator out(bases, shape, W_out, d);
        out.evaluate(s, w_out, nullptr, ework);
        total.converged = total.converged && (settled || rule == WindowRule::centred);
        return total;
    }

    /// w and Jt (m x k) of the searched components at s on the windows that the rule
    /// selects for s itself (LocalPSOM's evaluator without explicit windows: the
    /// piecewise-polynomial L-PSOM manifold). ``work``: work_size() doubles.
    void evaluate_at(const double* s, double* w, double* Jt, double* work) const {
        std::int64_t window[32];
        const LagrangeAxis* bases[32];
        for (index_t v = 0; v < m; ++v) {
            const SlidingAxis& a = axes[v];
            window[v] = window_start(s[v], a.nodes.data(), static_cast<index_t>(a.nodes.size()),
                                     a.width, rule);
        }
        const TensorShape shape = window_shape();
        double* W = work;
        load(window, weights, k, W, bases);
        WindowEvaluator(bases, shape, W, k).evaluate(s, w, Jt, W + shape.N2 * k * shape.N1);
    }

    /// w and Jt (m x k; null: values only) of the searched components at s on the given
    /// window (m: its first node per axis), the window a caller already holds (the one the
    /// search settled on, or that the error bars' sigma table was read on), so that the
    /// values and the sigma come from one window. ``work``: work_size() doubles.
    /// Allocation-free.
    void evaluate_on(const std::int64_t* window, const double* s, double* w, double* Jt,
                     double* work) const {
        const LagrangeAxis* bases[32];
        if (m > 32) throw std::invalid_argument("LocalSearch: at most 32 axes");
        const TensorShape shape = window_shape();
        double* W = work;
        load(window, weights, k, W, bases);
        WindowEvaluator(bases, shape, W, k).evaluate(s, w, Jt, W + shape.N2 * k * shape.N1);
    }

 private:
    // The window's bases and its weights W (N2 x N1 c, components fastest, as
    // tensor_evaluate reads them).
    void load(const std::int64_t* window, const double* flat, index_t c, double* W,
              const LagrangeAxis** bases) const {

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
                    W[(a2 * N1 + a1) * c + kk] = flat[(first + offsets2[a2 * N1 + a1]) * c + kk];
    }

    // tensor_evaluate on one window's bases and weights, as an Evaluator for the search;
    // with every window basis' D^2 table also tensor_evaluate_hessian, so that
    // levenberg_marquardt runs its full-Hessian rule (CompletionOptions::full_hessian) on
    // the window exactly as PreparedCompletion does on the whole lattice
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
        bool has_hessian() const override {
            for (index_t v = 0; v < shape.m; ++v)
                if (bases[v]->diff2.size() != static_cast<std::size_t>(bases[v]->size() * bases[v]->size()))
                    return false;
            return true;
        }
        std::size_t hessian_work_size() const override { return shape.hessian_work_size(k); }
        void evaluate_hessian(const double* s, double* w, double* Jt, double* H,
                              double* work) const override {
            tensor_evaluate_hessian(bases, shape, W, k, s, w, Jt, H, work);
        }
        const LagrangeAxis* const* bases;
        TensorShape shape;
        const double* W;
        index_t k;
    };
};


/// A Local-PSOM completion from plain arrays, owning its tables: psom.LocalPSOM.complete with
/// its default starts (the nearest node, unshifted; the window centred on it), the windowed
/// search with the selection rule's walk, w(s*) on the final windows and the fate
/// (psom::assess; the box-face rule with the Jacobian on the windows s* selects).
class LocalCompletion {
 public:
    /// ``axes``: node coordinates per axis; ``subgrid``: window width n' per axis (2 <= n' <=
    /// nodes); ``weights``: N x d (lattice in C order); ``inputs``: the given components;
    /// ``lower`` / ``upper``: the search box; ``reference``: the default metric of the inputs.
    LocalCompletion(std::vector<std::vector<double>> axes, const std::vector<index_t>& subgrid,
                    WindowRule rule, std::vector<double> weights, index_t d,
                    std::vector<index_t> inputs, std::vector<double> domain_lo,
                    std::vector<double> domain_hi, std::vector<double> lower,
                    std::vector<double> upper, std::vector<double> reference,
                    CompletionOptions options)
        : weights_(std::move(weights)), position_(std::move(inputs)),
          dom_lo_(std::move(domain_lo)), dom_hi_(std::move(domain_hi)), lower_(std::move(lower)),
          upper_(std::move(upper)), reference_(std::move(reference)), d_(d) {
        m_ = static_cast<index_t>(axes.size());
        k_ = static_cast<index_t>(position_.size());
        auto need = [](bool ok, const char* what) {
            if (!ok) throw std::invalid_argument(what);
        };
        need(m_ >= 1 && m_ < 32, "axes: 1 to 31 node axes");
        need(static_cast<index_t>(subgrid.size()) == m_, "subgrid: one width per axis");
        for (auto* v : {&dom_lo_, &dom_hi_, &lower_, &upper_})
            need(static_cast<index_t>(v->size()) == m_, "domain / box: one per axis");
        need(static_cast<index_t>(reference_.size()) == k_, "reference: one per input");
        N_ = 1;
        for (index_t v = 0; v < m_; ++v) N_ *= static_cast<index_t>(axes[v].size());
        need(static_cast<index_t>(weights_.size()) == N_ * d_, "weights: N x d");
        for (index_t c : position_) need(c >= 0 && c < d_, "inputs: component indices < d");
        index_t longest = 0;
        for (index_t v = 0; v < m_; ++v) {
            const index_t n = static_cast<index_t>(axes[v].size()), w = subgrid[v];
            need(w >= 2 && w <= n, "subgrid: 2 <= n' <= nodes on every axis");
            SlidingAxis a;
            a.nodes = axes[v];
            a.width = w;
            for (index_t c = 0; c + w <= n; ++c)
                a.windows.push_back(LagrangeAxis::from_nodes(a.nodes.data() + c, w));
            axes_.push_back(std::move(a));
            spans_.push_back(axes[v].back() - axes[v].front());
            longest = std::max(longest, n);
        }
        rule_ = rule;
        // a window move is followed by a new search; the window walks at most across the grid
        rounds_ = static_cast<int>(longest) + 1;
        options_ = options;
        strides_.assign(m_, 1);
        for (index_t v = m_ - 2; v >= 0; --v)
            strides_[v] = strides_[v + 1] * static_cast<index_t>(axes_[v + 1].nodes.size());
        // offsets2[a2 N1 + a1]: the window node (a1 of group 1, a2 of group 2), C order each
        const index_t split = (m_ + 1) / 2;
        index_t N1 = 1, N2 = 1;
        for (index_t v = 0; v < m_; ++v) (v < split ? N1 : N2) *= axes_[v].width;
        offsets2_.assign(N1 * N2, 0);
        for (index_t flat = 0; flat < N1 * N2; ++flat) {  // flat = a1 N2 + a2, C order
            index_t rest = flat, offset = 0;
            for (index_t v = m_ - 1; v >= 0; --v) {
                offset += (rest % axes_[v].width) * strides_[v];
                rest /= axes_[v].width;
            }
            offsets2_[(flat % N2) * N1 + flat / N2] = offset;
        }
        searched_.resize(N_ * k_);
        WT_.resize(k_ * N_);
        for (index_t a = 0; a < N_; ++a)
            for (index_t kk = 0; kk < k_; ++kk) {
                searched_[a * k_ + kk] = weights_[a * d_ + position_[kk]];
                WT_[kk * N_ + a] = searched_[a * k_ + kk];
            }
    }

    index_t dims() const { return m_; }
    index_t components() const { return d_; }
    index_t searched() const { return k_; }
    RowLayout layout() const { return {d_, m_}; }
    index_t width() const { return layout().width(); }

    /// Scratch for complete() (allocate once per thread).
    Workspace workspace() const {
        return Workspace{std::vector<double>(view().work_size() + 2 * m_ + 2 * k_ + d_ + m_ * k_)};
    }

    /// One query (x, p: k values of the inputs) into one result row (width() doubles).
    void complete(const double* x, const double* p, double* row, Workspace& ws) const {
        const LocalSearch ls = view();
        const std::size_t need = ls.work_size() + 2 * m_ + 2 * k_ + d_ + m_ * k_;
        if (ws.data.size() < need) ws.data.resize(need);
        double* work = ws.data.data();
        double* pf = work + ls.work_size();
        double* s = pf + k_;
        double* ps = s + m_;
        double* w_full = ps + k_;
        double* Jt = w_full + d_;
        double* w = s + m_;  // (ps is not live when the Jacobian's values are written)
        std::int64_t window[32];
        // the nearest node, unshifted: the ranking of every other start (PreparedCompletion,
        // psom._search.ranked_nodes): distances summed directly, ties to the lower index, a
        // target whose squared distances would overflow ranked in p / f^2
        const double f = rules::distance_scale(x, p, k_);
        for (index_t kk = 0; kk < k_; ++kk) pf[kk] = p[kk] / f / f;
        std::int64_t best = 0;
        double best_dist = 0.0;
        nearest_nodes(WT_.data(), k_, N_, x, pf, 1, &best, &best_dist);
        index_t rest = static_cast<index_t>(best);
        for (index_t v = m_ - 1; v >= 0; --v) {
            const SlidingAxis& a = axes_[v];
            const index_t n = static_cast<index_t>(a.nodes.size());
            const index_t digit = rest % n;
            rest /= n;
            s[v] = a.nodes[digit];
            window[v] = std::min(std::max(digit - (a.width - 1) / 2, index_t(0)), n - a.width);
        }
        const SearchOutcome found = ls.search(x, p, s, window, w_full, work);
        const double scale = rules::metric_scale(p, reference_.data(), k_);
        for (index_t kk = 0; kk < k_; ++kk) ps[kk] = p[kk] / scale;
        Fate fate = assess(ps, reference_.data(), k_, found.cost / scale, found.converged, s,
                           m_, lower_.data(), upper_.data(), dom_lo_.data(), dom_hi_.data(),
                           options_.residual_tol);
        if (fate.check_faces) {
            ls.evaluate_at(s, w, Jt, work);
            if (pinned_at_bounds(x, p, w_full, position_.data(), Jt, k_, s, m_, lower_.data(),
                                 upper_.data(), options_.xtol))
                fate.status = Status::nearest;
        }
        write_row(row, layout(), x, p, position_.data(), k_, s, w_full, found.cost,
                  found.iterations, found.converged, fate);
    }

    /// B queries over ``workers`` threads (as PreparedCompletion::complete_batch).
    void complete_batch(index_t B, const double* X, const double* P, bool shared_metric,
                        double* R, int workers = 1) const {
        parallel_slices(B, workers, [&](index_t lo, index_t hi) {
            Workspace ws = workspace();
            for (index_t b = lo; b < hi; ++b)
                complete(X + b * k_, shared_metric ? P : P + b * k_, R + b * width(), ws);
        });
    }

 private:
    LocalSearch view() const {
        return LocalSearch::over(axes_.data(), m_, strides_.data(), offsets2_.data(), rule_,
                                 rounds_, searched_.data(), k_, weights_.data(), d_,
                                 spans_.data(), lower_.data(), upper_.data(),
                                 reference_.data(), options_);
    }

    std::vector<SlidingAxis> axes_;
    std::vector<std::int64_t> strides_, offsets2_;
    std::vector<double> weights_, searched_, WT_;
    std::vector<index_t> position_;
    std::vector<double> dom_lo_, dom_hi_, lower_, upper_, reference_, spans_;
    WindowRule rule_ = WindowRule::centred;
    int rounds_ = 1;
    CompletionOptions options_;
    index_t m_ = 0, k_ = 0, d_ = 0, N_ = 0;
};

}  // namespace psom

#endif  // PSOM_LOCAL_HPP
