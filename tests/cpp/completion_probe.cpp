// Loads a model saved by Python and completes queries with the C++ API, for the tests that
// compare them with Python's answers: tests/test_core.py (a Local-PSOM, through
// psom::Model::local_completion) and tests/test_cpp_kernel.py (a KernelPSOM, through
// psom::Model::kernel_completion).
//
//   completion_probe local|kernel MODEL K C0 .. C(K-1) < queries
//
// reads one line of K values (the given components C0..C(K-1)) per query and prints one
// result row per query (psom::RowLayout, %.17g). Both kinds share the reading, the metric
// weights of the given components and the printing: only the prepared completion differs.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include <psom/model.hpp>

namespace {

// Answers the queries on standard input with `completion` (a psom::LocalCompletion or a
// psom::PreparedCompletion: the same complete / workspace / width interface).
template <class Completion>
int answer(const Completion& completion, const std::vector<double>& metric,
           const std::vector<psom::index_t>& inputs) {
    const std::size_t k = inputs.size();
    psom::Workspace ws = completion.workspace();
    std::vector<double> x(k), p(k), row(static_cast<std::size_t>(completion.width()));
    for (std::size_t i = 0; i < k; ++i) p[i] = metric[static_cast<std::size_t>(inputs[i])];
    while (true) {
        for (std::size_t i = 0; i < k; ++i)
            if (std::scanf("%lf", &x[i]) != 1) return 0;
        completion.complete(x.data(), p.data(), row.data(), ws);
        for (std::size_t j = 0; j < row.size(); ++j) std::printf(j ? " %.17g" : "%.17g", row[j]);
        std::printf("\n");
    }
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 4) return 2;
    const bool local = std::strcmp(argv[1], "local") == 0;
    if (!local && std::strcmp(argv[1], "kernel") != 0) return 2;
    const psom::Model model = psom::load_model(argv[2]);
    const int k = std::atoi(argv[3]);
    if (k < 1 || argc < 4 + k) return 2;
    std::vector<psom::index_t> inputs;
    for (int i = 0; i < k; ++i) inputs.push_back(std::atoi(argv[4 + i]));
    if (local) {
        // a Local-PSOM's metric weights are those of its whole lattice
        const psom::Manifold lattice(model.nodes, model.weights, static_cast<psom::index_t>(model.d));
        return answer(model.local_completion(inputs), lattice.metric_weights(), inputs);
    }
    return answer(model.kernel_completion(inputs), model.metric_weights(), inputs);
}
