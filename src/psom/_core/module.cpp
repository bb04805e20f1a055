// psom._core: the compiled engine of psom (the headers in cpp/include/psom, bound with
// nanobind). Built when the package is installed; nothing compiles at run time.
#include "bindings.hpp"

NB_MODULE(_core, m) {
    m.doc() = "psom's compiled core: evaluation, Levenberg-Marquardt completion, robot chains";
    m.attr("abi") = 1;
    bind_completion(m);
    bind_robotics(m);
    bind_model(m);
    bind_kernel(m);
}
