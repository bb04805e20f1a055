// Python bindings of psom/kernel.hpp (psom._core.KernelEvaluator, kernel_completion):
// the kernel manifold of psom._kernel evaluated and searched by the same C++ engine as a
// lattice PSOM. psom._kernel validates what users pass; these check shapes and release the
// GIL around every batch.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/shared_ptr.h>

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <psom/completion.hpp>
#include <psom/kernel.hpp>
#include <psom/threads.hpp>

#include "bindings.hpp"

namespace nb = nanobind;
using psom::index_t;

namespace {

using CArray1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using CArray2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Array2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Array3 = nb::ndarray<double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
using IArray1 = nb::ndarray<const std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

void require(bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
}

std::vector<index_t> ivec(const IArray1& a) { return {a.data(), a.data() + a.shape(0)}; }

using KernelPtr = std::shared_ptr<const psom::KernelEvaluator>;

KernelPtr make_kernel(int family, const CArray2& centres, const CArray1& scales,
                      const CArray2& coefficients, const CArray2& poly, const CArray1& offset,
                      const CArray1& half, const IArray1& axis_of, bool tensor) {
    require(family >= 0 && family <= 4, "family: a code 0..4");
    const index_t N = centres.shape(0), m = centres.shape(1), k = coefficients.shape(1);
    const index_t q = poly.shape(0);
    require(coefficients.shape(0) == centres.shape(0), "coefficients: (N, k)");
    require(scales.shape(0) == static_cast<size_t>(m) && offset.shape(0) == scales.shape(0) &&
                half.shape(0) == scales.shape(0),
            "scales, offset, half: (m,)");
    require(q == 0 || poly.shape(1) == static_cast<size_t>(k), "poly: (q, k)");
    require(axis_of.shape(0) == static_cast<size_t>(k), "axis_of: (k,)");
    std::vector<index_t> axes = ivec(axis_of);
    return std::make_shared<const psom::KernelEvaluator>(
        static_cast<psom::KernelFamily>(family), N, m, k, centres.data(), scales.data(),
        coefficients.data(), q, q == 0 ? nullptr : poly.data(), offset.data(), half.data(),
        axes.data(), tensor);
}

// w (B, k) and, unless J has no rows, the Jacobian J (B, k, m) at the points S (B, m)
void evaluate(const KernelPtr& ev, const CArray2& S, Array2& W, Array3& J, int workers) {
    const index_t B = S.shape(0), m = ev->dims(), k = ev->components();
    const bool jac = J.shape(0) != 0;
    require(S.shape(1) == static_cast<size_t>(m), "s: (B, m)");
    require(W.shape(0) == S.shape(0) && W.shape(1) == static_cast<size_t>(k), "w: (B, k)");
    require(!jac || (J.shape(0) == S.shape(0) && J.shape(1) == static_cast<size_t>(k) &&
                     J.shape(2) == static_cast<size_t>(m)),
            "jacobian: (B, k, m) or (0, k, m)");
    const double* s = S.data();
    double* w = W.data();
    double* jout = J.data();
    nb::gil_scoped_release release;
    psom::parallel_slices(B, workers, [&](index_t lo, index_t hi) {
        std::vector<double> work(ev->work_size() + static_cast<std::size_t>(m * k));
        double* Jt = work.data() + ev->work_size();
        for (index_t b = lo; b < hi; ++b) {
            ev->evaluate(s + b * m, w + b * k, jac ? Jt : nullptr, work.data());
            if (jac)  // Jt is m x k (row u = dw/ds_u); the Python side wants k x m
                for (index_t j = 0; j < k; ++j)
                    for (index_t u = 0; u < m; ++u) jout[(b * k + j) * m + u] = Jt[u * k + j];
        }
    });
}

}  // namespace

void bind_kernel(nb::module_& m) {
    // psom::kernel_rules (the C++ loader's solvability checks), mirrored from psom._kernel
    nb::dict rules;
    rules["JITTER"] = psom::kernel_rules::JITTER;
    rules["SOLVE_TOL"] = psom::kernel_rules::SOLVE_TOL;
    rules["GROWTH_MAX"] = psom::kernel_rules::GROWTH_MAX;
    m.attr("kernel_rules") = rules;
    nb::class_<psom::KernelEvaluator>(m, "KernelEvaluator")
        .def_prop_ro("m", &psom::KernelEvaluator::dims)
        .def_prop_ro("k", &psom::KernelEvaluator::components)
        .def_prop_ro("centres", &psom::KernelEvaluator::centres)
        .def_prop_ro("lattice", &psom::KernelEvaluator::lattice,
                     "Whether it evaluates in tensor form (a Gaussian over a lattice of centres).");
    m.def("kernel_evaluator", &make_kernel, nb::arg("family"), nb::arg("centres"),
          nb::arg("scales"), nb::arg("coefficients"), nb::arg("poly"), nb::arg("offset"),
          nb::arg("half"), nb::arg("axis_of"), nb::arg("tensor") = true,
          "A psom::KernelEvaluator: centres (N, m), scales (m,), coefficients (N, k), "
          "poly (q, k) with q in {0, 1, 1 + m}, offset and half (m,), axis_of (k,); "
          "tensor=False: summed over the centres even where they form a lattice.");
    m.def("kernel_evaluate", &evaluate, nb::arg("evaluator"), nb::arg("s"),
          nb::arg("w").noconvert(), nb::arg("jacobian").noconvert(), nb::arg("workers") = 1,
          "w (B, k) and the Jacobian (B, k, m; or shape (0, k, m): none) at s (B, m).");
    m.def(
        "kernel_completion",
        [](const KernelPtr& search, const KernelPtr& output, index_t d, const IArray1& position,
           const IArray1& evaluated, const IArray1& parameter, const CArray1& spans,
           const CArray1& lower, const CArray1& upper, const CArray1& dom_lo,
           const CArray1& dom_hi, const CArray1& reference, const CArray2& node_weights,
           const CArray2& start_nodes, int max_iter, double xtol, double ftol, double lambda0,
           double residual_tol, bool gain_ratio) {
            psom::CompletionSpec spec;
            spec.search = search;
            spec.output = output;
            spec.d = d;
            spec.position = ivec(position);
            spec.evaluated = ivec(evaluated);
            spec.parameter = ivec(parameter);
            // no node lattice: the axes only give the (unused) border shifts. The start is
            // the nearest centre (node_weights: the centres' samples of the searched
            // components, start_nodes: the centres), or, with no centres given, the point
            // in each query's row (psom._kernel's restarts)
            for (size_t v = 0; v < dom_lo.shape(0); ++v)
                spec.axes.push_back({dom_lo.data()[v], dom_hi.data()[v]});
            const index_t k = search->components(), m = search->dims();
            require(node_weights.shape(0) == start_nodes.shape(0) &&
                        node_weights.shape(1) == static_cast<size_t>(k) &&
                        start_nodes.shape(1) == static_cast<size_t>(m),
                    "node_weights (N, k) and start_nodes (N, m), N = 0 for given starts");
            spec.node_weights.assign(node_weights.data(), node_weights.data() + node_weights.size());
            spec.start_nodes.assign(start_nodes.data(), start_nodes.data() + start_nodes.size());
            psom_bind::set_box(spec, spans, lower, upper, dom_lo, dom_hi, reference,
                                psom::CompletionOptions{max_iter, xtol, ftol, lambda0,
                                                        residual_tol, false, false,
                                                        gain_ratio});
            return psom::PreparedCompletion(std::move(spec));
        },
        nb::arg("search"), nb::arg("output"), nb::arg("d"), nb::arg("position"),
        nb::arg("evaluated"), nb::arg("parameter"), nb::arg("spans"), nb::arg("lower"),
        nb::arg("upper"), nb::arg("domain_lo"), nb::arg("domain_hi"), nb::arg("reference"),
        nb::arg("node_weights"), nb::arg("start_nodes"), nb::arg("max_iter"), nb::arg("xtol"), nb::arg("ftol"), nb::arg("lambda0"),
        nb::arg("residual_tol"), nb::arg("gain_ratio") = true,
        "A psom._core.PreparedCompletion over kernel evaluators, starting from the nearest "
        "of the start_nodes (N, m) by their node_weights (N, k); with N = 0 its run() reads "
        "each query's start point from the row's s slot. gain_ratio: the kernel search's "
        "damping update (CompletionOptions::gain_ratio); False: the lattice's factor rule.");
}
