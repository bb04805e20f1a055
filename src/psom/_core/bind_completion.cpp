// Python bindings of psom/completion.hpp and psom/local.hpp (psom._core.PreparedCompletion,
// ranked_nodes, local_search, rules). psom.compiled validates what users pass and builds
// the tables; these functions check shapes (a wrong dtype or layout raises TypeError from
// nanobind) and release the GIL around every batch.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <psom/completion.hpp>
#include <psom/error_bars.hpp>
#include <psom/local.hpp>
#include <psom/rules.hpp>

#include "bindings.hpp"

namespace nb = nanobind;
using psom::index_t;

using CArray1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using CArray2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using CArray3 = nb::ndarray<const double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
using Array1 = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Array2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using IArray1 = nb::ndarray<const std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IArray2 = nb::ndarray<std::int64_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using CIArray2 = nb::ndarray<const std::int64_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

namespace {

std::vector<double> vec(const CArray1& a) { return {a.data(), a.data() + a.shape(0)}; }
std::vector<index_t> ivec(const IArray1& a) { return {a.data(), a.data() + a.shape(0)}; }

void require(bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
}

// The axes' bases from psom.basis.LagrangeBasis tables: nodes, bary (m, n_max), diff
// (m, n_max, n_max), counts (m): bit-identical to the Python bases.
std::vector<psom::LagrangeAxis> axes_from(const CArray2& nodes, const CArray2& bary,
                                          const CArray3& diff, const IArray1& counts,
                                          const CArray3* diff2 = nullptr) {
    const index_t m = counts.shape(0), n_max = nodes.shape(1);
    require(diff2 == nullptr || (diff2->shape(0) == diff.shape(0) && diff2->shape(1) == diff.shape(1) &&
                                 diff2->shape(2) == diff.shape(2)),
            "basis tables: diff2 (m, n_max, n_max)");
    require(nodes.shape(0) == static_cast<size_t>(m) && bary.shape(0) == nodes.shape(0) &&
                bary.shape(1) == nodes.shape(1) && diff.shape(0) == nodes.shape(0) &&
                diff.shape(1) == nodes.shape(1) && diff.shape(2) == nodes.shape(1),
            "basis tables: nodes, bary (m, n_max), diff (m, n_max, n_max)");
    std::vector<psom::LagrangeAxis> axes;
    for (index_t v = 0; v < m; ++v) {
        const index_t n = counts.data()[v];
        require(n >= 1 && n <= n_max, "basis tables: a count in 1..n_max");
        std::vector<double> D(n * n), D2(n * n);
        for (index_t i = 0; i < n; ++i)
            for (index_t j = 0; j < n; ++j) {
                D[i * n + j] = diff.data()[(v * n_max + i) * n_max + j];
                if (diff2 != nullptr) D2[i * n + j] = diff2->data()[(v * n_max + i) * n_max + j];
            }
        axes.push_back(psom::LagrangeAxis::from_tables(nodes.data() + v * n_max,
                                                       bary.data() + v * n_max, D.data(),
                                                       diff2 != nullptr ? D2.data() : nullptr, n));
    }
    return axes;
}

// psom.compiled.PreparedCompletion's compiled half: the spec from the Python tables
// (ManifoldEvaluator.packed_weights and the bases' own arrays: the same numbers as
// model(s) evaluates in Python).
psom::CompletionSpec make_spec(const CArray2& nodes, const CArray2& bary, const CArray3& diff,
                               const CArray3& diff2, const IArray1& counts,
                               const CArray2& search_packed, index_t k,
                               const CArray2& output_packed, bool same, index_t d,
                               const IArray1& position, const IArray1& evaluated,
                               const IArray1& parameter, const CArray2& node_weights,
                               const CArray1& spans, const CArray1& lower, const CArray1& upper,
                               const CArray1& dom_lo, const CArray1& dom_hi,
                               const CArray1& reference, int max_iter, double xtol, double ftol,
                               double lambda0, double residual_tol, bool border_shift,
                               bool full_hessian) {
    // the D^2 tables (empty: none) serve the full-Hessian search
    auto axes = axes_from(nodes, bary, diff, counts, diff2.size() > 0 ? &diff2 : nullptr);
    psom::CompletionSpec spec;
    for (const auto& a : axes) spec.axes.push_back(a.nodes);
    const index_t packed = psom::TensorEvaluator::packed_size(axes, k);
    require(search_packed.size() == static_cast<size_t>(packed), "search weights: N2 x k N1");
    auto search = std::make_shared<psom::TensorEvaluator>(axes, search_packed.data(), k);
    spec.search = search;
    spec.evaluated = ivec(evaluated);
    const auto d_out = static_cast<index_t>(spec.evaluated.size());
    require(same || output_packed.size() ==
                        static_cast<size_t>(psom::TensorEvaluator::packed_size(axes, d_out)),
            "output weights: N2 x d_out N1");
    if (same)
        spec.output = search;
    else
        spec.output = std::make_shared<psom::TensorEvaluator>(axes, output_packed.data(), d_out);
    spec.d = d;
    spec.position = ivec(position);
    spec.parameter = ivec(parameter);
    if (node_weights.shape(0) > 0) {
        require(node_weights.shape(1) == static_cast<size_t>(k), "node_weights: (N, k)");
        spec.node_weights.assign(node_weights.data(), node_weights.data() + node_weights.size());
    }
    psom_bind::set_box(spec, spans, lower, upper, dom_lo, dom_hi, reference,
                        psom::CompletionOptions{max_iter, xtol, ftol, lambda0, residual_tol,
                                                border_shift, full_hessian});
    return spec;
}

using SArray1 = nb::ndarray<std::int8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// Each thread's scratch for MappingRunner, kept between calls: a control loop's single query
// no longer allocates and zeroes a fresh workspace (some 30 KB for the 3^6 Puma model) per
// call. PreparedCompletion::complete sizes the workspace itself and reads nothing it has not
// written in the same query, so what an earlier call left there cannot change an answer.
struct ColumnScratch {
    psom::Workspace ws;
    std::vector<double> x, row;
};

ColumnScratch& column_scratch() {
    thread_local ColumnScratch scratch;
    return scratch;
}

// psom.Mapping's prepared call (psom._core.MappingRunner): a prepared completion with
// everything a Mapping fixes once (the metric, which query column each searched component
// reads, the result columns returned, the threads for large batches), so that a query is
// one call with the input and output arrays alone. nanobind converts each ndarray argument
// on every call (about 0.2 us each), which is most of a single query's binding cost.
class MappingRunner {
public:
    // ``order``: the query column of each searched component, in search order; a query has
    // ``query_width`` columns (-1: k, a Mapping's inputs), so a runner may also read the
    // searched components out of a full d-vector (psom.PSOM.complete's single query, whose
    // unknown components are NaN and are not read).
    MappingRunner(nb::object prepared, const CArray1& p, const IArray1& order,
                  const IArray1& columns, int workers, index_t parallel_from,
                  index_t query_width)
        : owner_(std::move(prepared)), prepared_(nb::cast<const psom::PreparedCompletion*>(owner_)),
          p_(vec(p)), order_(ivec(order)), columns_(ivec(columns)), workers_(workers),
          parallel_from_(parallel_from) {
        const index_t k = prepared_->searched(), width = prepared_->width();
        q_ = query_width < 0 ? k : query_width;
        require(p_.size() == static_cast<size_t>(k) && order_.size() == static_cast<size_t>(k),
                "p (k), order (k)");
        std::vector<bool> seen(q_, false);
        for (index_t o : order_) {
            require(o >= 0 && o < q_ && !seen[o], "order: distinct query columns < query_width");
            seen[o] = true;
        }
        for (index_t c : columns_) require(c >= 0 && c < width, "columns: row columns");
        require(workers_ >= 1, "workers >= 1");
    }

    // One query v (query_width) into out (len(columns)): its status code (0: MATCHED), or
    // -1 (nothing computed) if a searched component of v is NaN or infinite.
    int one(const CArray1& v, Array1& out) const {
        require(v.shape(0) == static_cast<size_t>(q_), "values (query_width)");
        require(out.shape(0) == columns_.size(), "out (len(columns))");
        const double* x = v.data();
        double* o = out.data();
        nb::gil_scoped_release release;
        if (!finite(x)) return -1;
        ColumnScratch& scratch = column_scratch();
        return query(x, o, scratch);
    }

    // Queries V (B x query_width) into out (B x len(columns)), each query's status code into
    // status (B) unless None: the number of queries not MATCHED, or -1 (nothing computed) if
    // a searched component of V is NaN or infinite. Threads share the batch from
    // ``parallel_from`` queries on.
    long many(const CArray2& V, Array2& out, SArray1 status) const {
        const index_t B = V.shape(0), q = q_;
        const index_t c = static_cast<index_t>(columns_.size());
        require(V.shape(1) == static_cast<size_t>(q), "values (B, query_width)");
        require(out.shape(0) == V.shape(0) && out.shape(1) == static_cast<size_t>(c),
                "out: (B, len(columns))");
        require(!status.is_valid() || status.shape(0) == V.shape(0), "status: (B)");
        const double* v = V.data();
        double* o = out.data();
        std::int8_t* st = status.is_valid() ? status.data() : nullptr;
        const int workers = B >= parallel_from_ ? workers_ : 1;
        nb::gil_scoped_release release;
        for (index_t b = 0; b < B; ++b)
            if (!finite(v + b * q)) return -1;
        std::atomic<long> failed{0};
        psom::parallel_slices(B, workers, [&](index_t lo, index_t hi) {
            ColumnScratch& scratch = column_scratch();
            long bad = 0;
            for (index_t b = lo; b < hi; ++b) {
                const int code = query(v + b * q, o + b * c, scratch);
                bad += code != 0;
                if (st != nullptr) st[b] = static_cast<std::int8_t>(code);
            }
            failed += bad;
        });
        return failed.load();
    }

    index_t query_width() const { return q_; }

    nb::object prepared() const { return owner_; }

private:
    // whether every searched component of the query v is finite
    bool finite(const double* v) const {
        for (index_t o : order_)
            if (!std::isfinite(v[o])) return false;
        return true;
    }

    // One query of the caller's columns v into o: gathered into component order, completed,
    // the chosen columns of its row copied out; returns the status code.
    int query(const double* v, double* o, ColumnScratch& scratch) const {
        const index_t k = prepared_->searched(), width = prepared_->width();
        scratch.x.resize(k);
        scratch.row.resize(width);
        for (index_t kk = 0; kk < k; ++kk) scratch.x[kk] = v[order_[kk]];
        // (a completion without node weights reads its start from the row: 0 as before)
        std::fill(scratch.row.begin(), scratch.row.end(), 0.0);
        prepared_->complete(scratch.x.data(), p_.data(), scratch.row.data(), scratch.ws);
        for (size_t j = 0; j < columns_.size(); ++j) o[j] = scratch.row[columns_[j]];
        return static_cast<int>(scratch.row[width - 1]);
    }

    nb::object owner_;  // keeps the Python PreparedCompletion (and so prepared_) alive
    const psom::PreparedCompletion* prepared_;
    std::vector<double> p_;
    std::vector<index_t> order_, columns_;
    int workers_;
    index_t parallel_from_;
    index_t q_ = 0;  // columns of a query
};

void run(const psom::PreparedCompletion& prepared, const CArray2& X, const CArray2& P,
         Array2& R, int workers) {
    const index_t B = X.shape(0), k = prepared.searched();
    require(X.shape(1) == static_cast<size_t>(k), "x: (B, k)");
    require(P.shape(1) == static_cast<size_t>(k) && (P.shape(0) == X.shape(0) || P.shape(0) == 1),
            "p: (B, k) or (1, k)");
    require(R.shape(0) == X.shape(0) && R.shape(1) == static_cast<size_t>(prepared.width()),
            "out: (B, width)");
    const double *x = X.data(), *p = P.data();
    double* r = R.data();
    nb::gil_scoped_release release;
    prepared.complete_batch(B, x, p, P.shape(0) == 1, r, workers);
}

using CArray4 = nb::ndarray<const double, nb::ndim<4>, nb::c_contig, nb::device::cpu>;
using BArray1 = nb::ndarray<bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IArray1w = nb::ndarray<std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// The sliding windows of a Local-PSOM's axes (psom.basis.SlidingLagrangeBasis tables,
// padded): built once per model, they do not change with the weights.
struct PyWindows {
    PyWindows(const CArray3& win_nodes, const CArray3& win_bary, const CArray4& win_diff,
              const CArray4& win_diff2, const CArray2& axes, const IArray1& sizes,
              const IArray1& widths) {
        const index_t m = sizes.shape(0), c_max = win_nodes.shape(1), n_max = win_nodes.shape(2);
        require(win_nodes.shape(0) == static_cast<size_t>(m) && axes.shape(0) == win_nodes.shape(0) &&
                    win_bary.shape(0) == win_nodes.shape(0) && win_bary.shape(1) == win_nodes.shape(1) &&
                    win_bary.shape(2) == win_nodes.shape(2) && win_diff.shape(0) == win_nodes.shape(0) &&
                    win_diff.shape(1) == win_nodes.shape(1) && win_diff.shape(2) == win_nodes.shape(2) &&
                    win_diff.shape(3) == win_nodes.shape(2) && widths.shape(0) == sizes.shape(0) &&
                    win_diff2.shape(0) == win_diff.shape(0) && win_diff2.shape(1) == win_diff.shape(1) &&
                    win_diff2.shape(2) == win_diff.shape(2) && win_diff2.shape(3) == win_diff.shape(3),
                "window tables: (m, c_max, n_max[, n_max]), axes (m, size_max)");
        for (index_t v = 0; v < m; ++v) {
            psom::SlidingAxis a;
            const index_t size = sizes.data()[v], n = widths.data()[v];
            require(size >= n && n >= 1 && n <= n_max && size - n + 1 <= c_max &&
                        size <= static_cast<index_t>(axes.shape(1)),
                    "window tables: sizes / widths");
            a.nodes.assign(axes.data() + v * axes.shape(1), axes.data() + v * axes.shape(1) + size);
            a.width = n;
            std::vector<double> D(n * n), D2(n * n);
            for (index_t c = 0; c < size - n + 1; ++c) {
                for (index_t i = 0; i < n; ++i)
                    for (index_t j = 0; j < n; ++j) {
                        const auto at = ((v * c_max + c) * n_max + i) * n_max + j;
                        D[i * n + j] = win_diff.data()[at];
                        D2[i * n + j] = win_diff2.data()[at];  // the full-Hessian search
                    }
                a.windows.push_back(psom::LagrangeAxis::from_tables(
                    win_nodes.data() + (v * c_max + c) * n_max,
                    win_bary.data() + (v * c_max + c) * n_max, D.data(), D2.data(), n));
            }
            axes_.push_back(std::move(a));
        }
    }
    std::vector<psom::SlidingAxis> axes_;
};

void local_search(const PyWindows& windows, const IArray1& strides, const IArray1& offsets2,
                  int rule, int rounds, const CArray2& flat, const CArray2& flat_out,
                  const CArray2& X, const CArray2& P, const CArray1& reference, Array2& S,
                  IArray2& W0, const CArray1& spans, const CArray1& lower, const CArray1& upper,
                  int max_iter, double xtol, double ftol, double lambda0, bool full_hessian,
                  Array1& cost, IArray1w& iterations, BArray1& converged, Array2& w_out) {
    const index_t m = static_cast<index_t>(windows.axes_.size()), B = X.shape(0), k = X.shape(1), d = flat_out.shape(1);
    index_t N = 1, window_nodes = 1;
    for (const auto& a : windows.axes_) {
        N *= static_cast<index_t>(a.nodes.size());
        window_nodes *= a.width;
    }
    require(rule >= 0 && rule <= 3 && rounds >= 1, "rule in 0..3, rounds >= 1");
    require(strides.shape(0) == static_cast<size_t>(m) && offsets2.shape(0) == static_cast<size_t>(window_nodes),
            "strides (m), offsets (n'^m)");
    require(flat.shape(0) == static_cast<size_t>(N) && flat.shape(1) == static_cast<size_t>(k) &&
                flat_out.shape(0) == static_cast<size_t>(N),
            "node weights: (N, k), (N, d)");
    require(P.shape(0) == X.shape(0) && P.shape(1) == X.shape(1) && reference.shape(0) == X.shape(1),
            "x, p (B, k), reference (k)");
    require(S.shape(0) == X.shape(0) && S.shape(1) == static_cast<size_t>(m) &&
                W0.shape(0) == X.shape(0) && W0.shape(1) == static_cast<size_t>(m),
            "s, windows: (B, m)");
    require(spans.shape(0) == static_cast<size_t>(m) && lower.shape(0) == spans.shape(0) &&
                upper.shape(0) == spans.shape(0),
            "spans, lower, upper: (m)");
    require(cost.shape(0) == X.shape(0) && iterations.shape(0) == X.shape(0) &&
                converged.shape(0) == X.shape(0) && w_out.shape(0) == X.shape(0) &&
                w_out.shape(1) == flat_out.shape(1),
            "outputs: (B), (B, d)");
    for (index_t v = 0; v < m; ++v)
        for (index_t b = 0; b < B; ++b) {
            const std::int64_t c = W0.data()[b * m + v];
            require(c >= 0 && c < windows.axes_[v].count(), "windows: a window start per axis");
        }
    for (index_t i = 0; i < window_nodes; ++i)
        require(offsets2.data()[i] >= 0 && offsets2.data()[i] < N, "offsets within the lattice");
    psom::CompletionOptions options;
    options.max_iter = max_iter;
    options.xtol = xtol;
    options.ftol = ftol;
    options.lambda0 = lambda0;
    options.full_hessian = full_hessian;
    const psom::LocalSearch ls = psom::LocalSearch::over(
        windows.axes_.data(), m, strides.data(), offsets2.data(),
        static_cast<psom::WindowRule>(rule), rounds, flat.data(), k, flat_out.data(), d,
        spans.data(), lower.data(), upper.data(), reference.data(), options);
    nb::gil_scoped_release release;
    std::vector<double> work(ls.work_size());
    for (index_t b = 0; b < B; ++b) {
        const psom::SearchOutcome found =
            ls.search(X.data() + b * k, P.data() + b * k, S.data() + b * m, W0.data() + b * m,
                      w_out.data() + b * d, work.data());
        cost.data()[b] = found.cost;
        iterations.data()[b] = found.iterations;
        converged.data()[b] = found.converged;
    }
}

// w and Jt of the lattice's components at each s on its own given window (psom::LocalSearch::
// evaluate_on): Completion.error's values and Jacobians at s* on a Local-PSOM, every query in
// one call with the GIL released.
void local_evaluate(const PyWindows& windows, const IArray1& strides, const IArray1& offsets2,
                    const CArray2& flat, const CArray2& S, const CIArray2& starts, Array2& w,
                    Array2& Jt) {
    const index_t m = static_cast<index_t>(windows.axes_.size()), B = S.shape(0),
                  k = flat.shape(1);
    index_t N = 1, window_nodes = 1;
    for (const auto& a : windows.axes_) {
        N *= static_cast<index_t>(a.nodes.size());
        window_nodes *= a.width;
    }
    require(strides.shape(0) == static_cast<size_t>(m) &&
                offsets2.shape(0) == static_cast<size_t>(window_nodes),
            "strides (m), offsets (n'^m)");
    require(flat.shape(0) == static_cast<size_t>(N), "node weights: (N, k)");
    const bool values_only = Jt.shape(1) == 0;
    require(S.shape(1) == static_cast<size_t>(m) && starts.shape(0) == S.shape(0) &&
                starts.shape(1) == S.shape(1) && w.shape(0) == S.shape(0) &&
                w.shape(1) == static_cast<size_t>(k) && Jt.shape(0) == S.shape(0) &&
                (values_only || Jt.shape(1) == static_cast<size_t>(m * k)),
            "s, window_starts (B, m), w (B, k), Jt (B, m k) or (B, 0)");
    for (index_t v = 0; v < m; ++v)
        for (index_t b = 0; b < B; ++b) {
            const std::int64_t c = starts.data()[b * m + v];
            require(c >= 0 && c < windows.axes_[v].count(), "windows: a window start per axis");
        }
    for (index_t i = 0; i < window_nodes; ++i)
        require(offsets2.data()[i] >= 0 && offsets2.data()[i] < N, "offsets within the lattice");
    const psom::LocalSearch ls = psom::LocalSearch::over(
        windows.axes_.data(), m, strides.data(), offsets2.data(), psom::WindowRule::centred, 1,
        flat.data(), k, flat.data(), k, nullptr, nullptr, nullptr, nullptr,
        psom::CompletionOptions{});
    nb::gil_scoped_release release;
    std::vector<double> work(ls.work_size());  // once per batch, none per query
    for (index_t b = 0; b < B; ++b)
        ls.evaluate_on(starts.data() + b * m, S.data() + b * m, w.data() + b * k,
                       values_only ? nullptr : Jt.data() + b * m * k, work.data());
}

void bind_local(nb::module_& m) {
    nb::class_<psom::LocalCompletion>(m, "LocalCompletion")
        .def("__init__",
             [](psom::LocalCompletion* self, const CArray2& nodes, const IArray1& counts,
                const IArray1& subgrid, int rule, const CArray2& weights, const IArray1& inputs,
                const CArray1& dom_lo, const CArray1& dom_hi, const CArray1& lower,
                const CArray1& upper, const CArray1& reference, int max_iter, double xtol,
                double ftol, double lambda0, double residual_tol, bool full_hessian) {
                 require(rule >= 0 && rule <= 3, "rule in 0..3");
                 const index_t m = counts.shape(0);
                 require(nodes.shape(0) == counts.shape(0), "nodes (m, n_max), counts (m)");
                 std::vector<std::vector<double>> axes;
                 for (index_t v = 0; v < m; ++v) {
                     const index_t n = counts.data()[v];
                     require(n >= 1 && n <= static_cast<index_t>(nodes.shape(1)), "counts");
                     axes.emplace_back(nodes.data() + v * nodes.shape(1),
                                       nodes.data() + v * nodes.shape(1) + n);
                 }
                 psom::CompletionOptions o;
                 o.max_iter = max_iter;
                 o.xtol = xtol;
                 o.ftol = ftol;
                 o.lambda0 = lambda0;
                 o.residual_tol = residual_tol;
                 o.full_hessian = full_hessian;
                 new (self) psom::LocalCompletion(
                     std::move(axes), ivec(subgrid), static_cast<psom::WindowRule>(rule),
                     {weights.data(), weights.data() + weights.size()},
                     static_cast<index_t>(weights.shape(1)), ivec(inputs), vec(dom_lo), vec(dom_hi),
                     vec(lower), vec(upper), vec(reference), o);
             })
        .def_prop_ro("width", &psom::LocalCompletion::width)
        .def(
            "run",
            [](const psom::LocalCompletion& c, const CArray2& X, const CArray2& P, Array2& R,
               int workers) {
                const index_t B = X.shape(0), k = c.searched();
                require(X.shape(1) == static_cast<size_t>(k) && P.shape(1) == X.shape(1) &&
                            (P.shape(0) == X.shape(0) || P.shape(0) == 1),
                        "x (B, k), p (B, k) or (1, k)");
                require(R.shape(0) == X.shape(0) && R.shape(1) == static_cast<size_t>(c.width()),
                        "out: (B, width)");
                const double *x = X.data(), *p = P.data();
                double* r = R.data();
                nb::gil_scoped_release release;
                c.complete_batch(B, x, p, P.shape(0) == 1, r, workers);
            },
            nb::arg("x"), nb::arg("p"), nb::arg("out").noconvert(), nb::arg("workers") = 1,
            "Complete the queries into rows as PreparedCompletion.run does.");

    nb::class_<PyWindows>(m, "LocalWindows")
        .def(nb::init<const CArray3&, const CArray3&, const CArray4&, const CArray4&,
                      const CArray2&, const IArray1&, const IArray1&>());
    m.def("local_search", &local_search, nb::arg("windows"), nb::arg("strides"),
          nb::arg("offsets2"), nb::arg("rule"), nb::arg("rounds"), nb::arg("flat"),
          nb::arg("flat_out"), nb::arg("x"), nb::arg("p"), nb::arg("reference"),
          nb::arg("s").noconvert(), nb::arg("window_starts").noconvert(), nb::arg("spans"),
          nb::arg("lower"), nb::arg("upper"), nb::arg("max_iter"), nb::arg("xtol"),
          nb::arg("ftol"), nb::arg("lambda0"), nb::arg("full_hessian"), nb::arg("cost").noconvert(),
          nb::arg("iterations").noconvert(), nb::arg("converged").noconvert(),
          nb::arg("w").noconvert(),
          "The Local-PSOM search of every query (psom.compiled.local_search), in place.");
    m.def("local_evaluate", &local_evaluate, nb::arg("windows"), nb::arg("strides"),
          nb::arg("offsets2"), nb::arg("flat"), nb::arg("s"), nb::arg("window_starts"),
          nb::arg("w").noconvert(), nb::arg("Jt").noconvert(),
          "w(s) (B, k) and the transposed Jacobian (B, m k; a (B, 0) Jt: values only) of a "
          "Local-PSOM's components flat (N, k) at each s (B, m) on its window (B, m: the first "
          "node per axis), every query in one call with the GIL released "
          "(psom::LocalSearch::evaluate_on; psom.compiled.local_evaluate).");
}

}  // namespace

void bind_completion(nb::module_& m) {
    nb::dict rules;
    rules["COST_ROUNDING"] = psom::rules::COST_ROUNDING;
    rules["EXACT_START"] = psom::rules::EXACT_START;
    rules["LAMBDA_FACTOR"] = psom::rules::LAMBDA_FACTOR;
    rules["LAMBDA_MIN"] = psom::rules::LAMBDA_MIN;
    rules["LAMBDA_MAX"] = psom::rules::LAMBDA_MAX;
    rules["DAMPING_FLOOR"] = psom::rules::DAMPING_FLOOR;
    rules["DOMAIN_TOLERANCE"] = psom::rules::DOMAIN_TOLERANCE;
    rules["FREE_AXIS"] = psom::rules::FREE_AXIS;
    m.attr("rules") = rules;

    nb::class_<psom::PreparedCompletion>(m, "PreparedCompletion")
        .def("__init__",
             [](psom::PreparedCompletion* self, const CArray2& nodes, const CArray2& bary,
                const CArray3& diff, const CArray3& diff2, const IArray1& counts,
                const CArray2& search_packed,
                index_t k, const CArray2& output_packed, bool same, index_t d,
                const IArray1& position, const IArray1& evaluated, const IArray1& parameter,
                const CArray2& node_weights, const CArray1& spans, const CArray1& lower,
                const CArray1& upper, const CArray1& dom_lo, const CArray1& dom_hi,
                const CArray1& reference, int max_iter, double xtol, double ftol,
                double lambda0, double residual_tol, bool border_shift, bool full_hessian) {
                 new (self) psom::PreparedCompletion(make_spec(
                     nodes, bary, diff, diff2, counts, search_packed, k, output_packed, same, d,
                     position, evaluated, parameter, node_weights, spans, lower, upper, dom_lo,
                     dom_hi, reference, max_iter, xtol, ftol, lambda0, residual_tol,
                     border_shift, full_hessian));
             })
        .def("tabulate_starts", &psom::PreparedCompletion::tabulate_starts,
             nb::call_guard<nb::gil_scoped_release>(),
             "Tabulate w and the Jacobian at every default start (psom::PreparedCompletion).")
        .def_prop_ro("has_start_table", &psom::PreparedCompletion::has_start_table)
        .def_prop_ro("width", &psom::PreparedCompletion::width)
        .def_prop_ro("m", &psom::PreparedCompletion::dims)
        .def_prop_ro("k", &psom::PreparedCompletion::searched)
        .def_prop_ro("d", &psom::PreparedCompletion::components)
        // outputs are taken as they are (noconvert): a converted copy would take the results
        .def("run", &run, nb::arg("x"), nb::arg("p"), nb::arg("out").noconvert(),
             nb::arg("workers") = 1,
             "Complete the queries x (B, k) with metric p (B, k) or (1, k) into out "
             "(B, width), over `workers` threads with the GIL released.");

    nb::class_<MappingRunner>(m, "MappingRunner")
        .def(nb::init<nb::object, const CArray1&, const IArray1&, const IArray1&, int, index_t,
                      index_t>(),
             nb::arg("prepared"), nb::arg("p"), nb::arg("order"), nb::arg("columns"),
             nb::arg("workers") = 1, nb::arg("parallel_from") = 1, nb::arg("query_width") = -1,
             "psom.Mapping's prepared call on a PreparedCompletion: metric p (k), order (query "
             "column of each searched component), the result columns returned, the threads "
             "(workers) of batches of at least parallel_from queries, and the columns of a "
             "query (query_width; -1: k).")
        .def("one", &MappingRunner::one, nb::arg("values"), nb::arg("out").noconvert(),
             "One query (k,) into out (len(columns),): its status code (0: MATCHED), or -1 "
             "(nothing done) for non-finite values.")
        .def("many", &MappingRunner::many, nb::arg("values"), nb::arg("out").noconvert(),
             nb::arg("status").noconvert().none() = nb::none(),
             "Queries (B, k) into out (B, len(columns)) (and each status code into status, "
             "int8 (B,), unless None): the number not MATCHED, or -1 (nothing done) for "
             "non-finite values.")
        .def_prop_ro("prepared", &MappingRunner::prepared)
        .def_prop_ro("query_width", &MappingRunner::query_width);

    m.def(
        "ranked_nodes",
        [](const CArray2& WT, const CArray2& X, const CArray2& P, IArray2& index, Array2& dist) {
            const index_t k = WT.shape(0), N = WT.shape(1), B = X.shape(0);
            const index_t count = index.shape(1);
            require(X.shape(1) == static_cast<size_t>(k) && P.shape(0) == X.shape(0) &&
                        P.shape(1) == X.shape(1),
                    "x, p: (B, k)");
            require(index.shape(0) == X.shape(0) && dist.shape(0) == X.shape(0) &&
                        dist.shape(1) == index.shape(1) && count >= 1 && count <= N,
                    "index, dist: (B, count), count in 1..N");
            const double *w = WT.data(), *x = X.data(), *p = P.data();
            std::int64_t* idx = index.data();
            double* out = dist.data();
            nb::gil_scoped_release release;
            for (index_t b = 0; b < B; ++b)
                psom::nearest_nodes(w, k, N, x + b * k, p + b * k, count, idx + b * count,
                                    out + b * count);
        },
        nb::arg("WT"), nb::arg("x"), nb::arg("p"), nb::arg("index").noconvert(),
        nb::arg("dist").noconvert(),
        "The count nodes nearest to each query (distances summed directly, ties to the lower "
        "index), nearest first.");

    m.def(
        "damped_step",
        [](const CArray2& A, const CArray1& g, double lam, Array1& delta) {
            const index_t n = g.shape(0);
            require(A.shape(0) == g.shape(0) && A.shape(1) == g.shape(0) &&
                        delta.shape(0) == g.shape(0),
                    "A (m, m), g (m), delta (m)");
            std::vector<double> M(n * n);
            psom::damped_step(A.data(), g.data(), lam, n, M.data(), delta.data());
        },
        nb::arg("A"), nb::arg("g"), nb::arg("lam"), nb::arg("delta").noconvert(),
        "The search's damped Levenberg-Marquardt step (psom::damped_step) into delta.");

    m.def(
        "evaluate",
        [](const CArray2& nodes, const CArray2& bary, const CArray3& diff, const IArray1& counts,
           const CArray2& packed, index_t k, const CArray2& S, Array2& w, Array2& Jt) {
            const psom::TensorEvaluator ev(axes_from(nodes, bary, diff, counts), packed.data(), k);
            const index_t B = S.shape(0), mm = ev.dims();
            require(packed.size() == static_cast<size_t>(psom::TensorEvaluator::packed_size(ev.axes(), k)),
                    "packed weights: N2 x k N1");
            const bool values_only = Jt.shape(1) == 0;  // Jt (B, 0): w alone
            require(S.shape(1) == static_cast<size_t>(mm) && w.shape(0) == S.shape(0) &&
                        w.shape(1) == static_cast<size_t>(k) && Jt.shape(0) == S.shape(0) &&
                        (values_only || Jt.shape(1) == static_cast<size_t>(mm * k)),
                    "s (B, m), w (B, k), Jt (B, m k) or (B, 0)");
            // a batch in one call with the GIL released: Completion.error's values and
            // Jacobians at s* (PSOM._value_and_jacobian), and the tests' reference
            nb::gil_scoped_release release;
            std::vector<double> work(ev.work_size());
            for (index_t b = 0; b < B; ++b)
                ev.evaluate(S.data() + b * mm, w.data() + b * k,
                            values_only ? nullptr : Jt.data() + b * mm * k, work.data());
        },
        nb::arg("nodes"), nb::arg("bary"), nb::arg("diff"), nb::arg("counts"), nb::arg("packed"),
        nb::arg("k"), nb::arg("s"), nb::arg("w").noconvert(), nb::arg("Jt").noconvert(),
        "w(s) (B, k) and the transposed Jacobian (B, m k; a (B, 0) Jt: values only) of the "
        "tensor-product manifold (psom::TensorEvaluator), every point in one call with the "
        "GIL released (PSOM._value_and_jacobian: Completion.error's Jacobians at s*).");

    m.def(
        "answer_error",
        [](const CArray2& sigma, const CArray2& Jt, const CArray2& P, index_t mm, Array2& e,
           BArray1& ok) {
            const index_t B = sigma.shape(0), d = sigma.shape(1);
            require(mm >= 1 && Jt.shape(0) == sigma.shape(0) &&
                        Jt.shape(1) == static_cast<size_t>(mm * d) && P.shape(0) == sigma.shape(0) &&
                        P.shape(1) == sigma.shape(1) && e.shape(0) == sigma.shape(0) &&
                        e.shape(1) == sigma.shape(1) && ok.shape(0) == sigma.shape(0),
                    "sigma, p, e (B, d), Jt (B, m d), ok (B)");
            nb::gil_scoped_release release;
            std::vector<double> work(psom::answer_error_work(mm, d));  // once per batch
            for (index_t b = 0; b < B; ++b)
                ok.data()[b] = psom::answer_error(mm, d, sigma.data() + b * d,
                                                  Jt.data() + b * mm * d, P.data() + b * d,
                                                  e.data() + b * d, work.data());
        },
        nb::arg("sigma"), nb::arg("Jt"), nb::arg("p"), nb::arg("m"), nb::arg("e").noconvert(),
        nb::arg("ok").noconvert(),
        "The error bars e (B, d) of inverse answers from the forward sigma (B, d), the "
        "transposed Jacobian Jt (B, m d) at s* and the metric p (B, d) "
        "(psom::answer_error: the implicit function theorem), every query in one call with "
        "the GIL released; ok[b] is False (row b untouched) where J^T P J is singular or "
        "ill-conditioned (psom._error_bars.answer_error's pseudo-inverse takes those).");

    m.def(
        "evaluate_hessian",
        [](const CArray2& nodes, const CArray2& bary, const CArray3& diff, const CArray3& diff2,
           const IArray1& counts, const CArray2& packed, index_t k, const CArray2& S, Array2& w,
           Array2& Jt, Array2& H) {
            const psom::TensorEvaluator ev(axes_from(nodes, bary, diff, counts, &diff2),
                                           packed.data(), k);
            const index_t B = S.shape(0), mm = ev.dims();
            require(packed.size() == static_cast<size_t>(psom::TensorEvaluator::packed_size(ev.axes(), k)),
                    "packed weights: N2 x k N1");
            require(S.shape(1) == static_cast<size_t>(mm) && w.shape(0) == S.shape(0) &&
                        w.shape(1) == static_cast<size_t>(k) && Jt.shape(0) == S.shape(0) &&
                        Jt.shape(1) == static_cast<size_t>(mm * k) && H.shape(0) == S.shape(0) &&
                        H.shape(1) == static_cast<size_t>(mm * mm * k),
                    "s (B, m), w (B, k), Jt (B, m k), H (B, m m k)");
            std::vector<double> work(ev.hessian_work_size());
            for (index_t b = 0; b < B; ++b)
                ev.evaluate_hessian(S.data() + b * mm, w.data() + b * k, Jt.data() + b * mm * k,
                                    H.data() + b * mm * mm * k, work.data());
        },
        nb::arg("nodes"), nb::arg("bary"), nb::arg("diff"), nb::arg("diff2"), nb::arg("counts"),
        nb::arg("packed"), nb::arg("k"), nb::arg("s"), nb::arg("w").noconvert(),
        nb::arg("Jt").noconvert(), nb::arg("H").noconvert(),
        "w, Jt and the second derivatives (B, m m k) of the tensor-product manifold, for tests.");

    bind_local(m);
}
