// Placeholder until its owner writes it (see /work/notes/layout20.md).
#include "bindings.hpp"

void bind_model(nanobind::module_&) {}
