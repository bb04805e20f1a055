#include "bindings.hpp"

void bind_completion(nanobind::module_&) {}
