// psom C++ API, the umbrella header: everything public in one include.
//
//     #include <psom/psom.hpp>
//
//     psom::Model model = psom::load_model("arm.npz");          // saved by Python
//     psom::PreparedCompletion ik =
//         model.manifold().prepare(model.columns({"rx", "ry", "rz"}));
//     psom::Workspace ws = ik.workspace();                        // once per thread
//     std::vector<double> row(ik.width());
//     ik.complete(x, p, row.data(), ws);                          // allocation-free
//
// Header-only C++17, no dependencies besides the standard library (and threads
// for the batch driver). Find it with CMake: find_package(psom CONFIG) and
// target_link_libraries(app PRIVATE psom::psom), psom_DIR from
// `python -c "import psom; print(psom.get_cmake_dir())"`.
#pragma once

#include "basis.hpp"
#include "completion.hpp"
#include "error_bars.hpp"
#include "errors.hpp"
#include "evaluation.hpp"
#include "linalg.hpp"
#include "local.hpp"
#include "model.hpp"
#include "robotics.hpp"
#include "rules.hpp"
#include "threads.hpp"

