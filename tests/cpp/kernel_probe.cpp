// Loads a KernelPSOM saved by Python and completes queries with psom::Model::kernel_completion,
// for tests/test_cpp_api.py: kernel_probe MODEL K C0 .. C(K-1) < queries (one line of K values
// each) prints one result row per query (psom::RowLayout, %.17g).
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <psom/model.hpp>

int main(int argc, char** argv) {
    if (argc < 3) return 2;
    const psom::Model model = psom::load_model(argv[1]);
    const int k = std::atoi(argv[2]);
    std::vector<psom::index_t> inputs;
    for (int i = 0; i < k; ++i) inputs.push_back(std::atoi(argv[3 + i]));
    const psom::PreparedCompletion completion = model.kernel_completion(inputs);
    psom::Workspace ws = completion.workspace();
    std::vector<double> x(k), p(k), row(static_cast<std::size_t>(completion.width()));
    const std::vector<double> metric = model.metric_weights();
    for (int i = 0; i < k; ++i) p[i] = metric[static_cast<std::size_t>(inputs[i])];
    while (true) {
        for (int i = 0; i < k; ++i)
            if (std::scanf("%lf", &x[i]) != 1) return 0;
        completion.complete(x.data(), p.data(), row.data(), ws);
        for (std::size_t j = 0; j < row.size(); ++j) std::printf(j ? " %.17g" : "%.17g", row[j]);
        std::printf("\n");
    }
}
