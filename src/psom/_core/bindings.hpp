// The parts of the extension module psom._core, each bound in its own translation unit
// (bind_completion.cpp: ENGINE, bind_robotics.cpp: ROBOTICS, bind_model.cpp: CPPAPI).
#pragma once

#include <nanobind/nanobind.h>

void bind_completion(nanobind::module_& m);
void bind_robotics(nanobind::module_& m);
void bind_model(nanobind::module_& m);
void bind_kernel(nanobind::module_& m);  // bind_kernel.cpp: the kernel manifold (issue 21)
