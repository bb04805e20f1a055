// psom._core: the C++ model loader (cpp/include/psom/model.hpp) is not bound on purpose.
//
// Python reads model files with psom.persistence; C++ programs with psom::load_model. The
// C++ loader is tested as C++ users call it, from a plain C++ program
// (tests/cpp/model_probe.cpp, built by tests/test_cpp_api.py), against files Python saved,
// hostile files and randomly damaged ones, compared with psom.load. This translation unit
// keeps the slot in psom._core's module definition (module.cpp calls bind_model).
#include "bindings.hpp"

void bind_model(nanobind::module_&) {}
