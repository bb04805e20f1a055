// The parts of the extension module psom._core, each bound in its own translation unit
// (bind_completion.cpp: ENGINE, bind_robotics.cpp: ROBOTICS, bind_model.cpp: CPPAPI).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <vector>

#include <psom/completion.hpp>

void bind_completion(nanobind::module_& m);
void bind_robotics(nanobind::module_& m);
void bind_model(nanobind::module_& m);
void bind_kernel(nanobind::module_& m);  // bind_kernel.cpp: the kernel manifold (issue 21)

namespace psom_bind {

using SpecArray = nanobind::ndarray<const double, nanobind::ndim<1>, nanobind::c_contig,
                                    nanobind::device::cpu>;

// A CompletionSpec's search box (spans, lower, upper per axis), domain, default metric and
// options, copied from the caller's arrays: the one place both completion bindings
// (bind_completion.cpp, bind_kernel.cpp) fill them.
inline void set_box(psom::CompletionSpec& spec, const SpecArray& spans, const SpecArray& lower,
                    const SpecArray& upper, const SpecArray& domain_lo,
                    const SpecArray& domain_hi, const SpecArray& reference,
                    const psom::CompletionOptions& options) {
    const auto copy = [](const SpecArray& a) {
        return std::vector<double>(a.data(), a.data() + a.shape(0));
    };
    spec.spans = copy(spans);
    spec.lower = copy(lower);
    spec.upper = copy(upper);
    spec.domain_lo = copy(domain_lo);
    spec.domain_hi = copy(domain_hi);
    spec.reference = copy(reference);
    spec.options = options;
}

}  // namespace psom_bind
