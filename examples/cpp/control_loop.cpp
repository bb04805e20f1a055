// A robot control loop in C++ on a PSOM that Python trained and saved: load the
// model once, then solve one inverse-kinematics target per cycle with the
// completion engine (no Python, no allocation inside the loop), and report the
// latency percentiles and the accuracy against the model's own forward map.
//
//   psom_control_loop MODEL.npz [--cycles N] [--seed S] [--warmup N]
//                     [--given a,b,c] [--answers FILE]
//
// The targets are poses of the model's own forward map w(s) at joint angles s
// drawn uniformly in the model's domain (deterministically from --seed), so the
// exact answer is known: the loop must recover s (and it reports how well). The
// given components default to every component that is not a joint (parameter)
// coordinate of the model, e.g. the 9 pose components of the Puma pose model.
// --answers writes, per cycle, the drawn s, the target x, the answer s*, the
// status and the iterations (%.17g), for tests/test_cpp_api.py to compare with
// Python's model.complete.
#include <psom/psom.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

// splitmix64: a generator whose stream is the same on every platform (the
// standard distributions are implementation-defined), so a seed names a target set
struct SplitMix64 {
    std::uint64_t state;
    std::uint64_t next() {
        std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
};

std::vector<std::string> split(const std::string& text) {
    std::vector<std::string> out;
    std::size_t start = 0;
    while (start <= text.size()) {
        const std::size_t comma = text.find(',', start);
        const std::size_t stop = comma == std::string::npos ? text.size() : comma;
        if (stop > start) out.push_back(text.substr(start, stop - start));
        if (comma == std::string::npos) break;
        start = comma + 1;
    }
    return out;
}

double percentile(std::vector<double> sorted_values, double q) {
    // nearest rank on the sorted sample
    const std::size_t n = sorted_values.size();
    std::size_t rank = static_cast<std::size_t>(std::ceil(q / 100.0 * static_cast<double>(n)));
    rank = std::min(std::max<std::size_t>(rank, 1), n);
    return sorted_values[rank - 1];
}

[[noreturn]] void usage(const char* why) {
    std::fprintf(stderr,
                 "error: %s\nusage: psom_control_loop MODEL.npz [--cycles N] [--seed S] "
                 "[--warmup N] [--given a,b,c] [--answers FILE]\n",
                 why);
    std::exit(2);
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) usage("no model file given");
    const std::string path = argv[1];
    long cycles = 2000, warmup = 200;
    std::uint64_t seed = 1;
    std::string given_arg, answers_path;
    for (int i = 2; i < argc; ++i) {
        const std::string opt = argv[i];
        if (i + 1 >= argc) usage(("option " + opt + " needs a value").c_str());
        const std::string value = argv[++i];
        if (opt == "--cycles") cycles = std::atol(value.c_str());
        else if (opt == "--warmup") warmup = std::atol(value.c_str());
        else if (opt == "--seed") seed = std::strtoull(value.c_str(), nullptr, 10);
        else if (opt == "--given") given_arg = value;
        else if (opt == "--answers") answers_path = value;
        else usage(("unknown option " + opt).c_str());
    }
    if (cycles < 1 || warmup < 0) usage("--cycles must be >= 1 and --warmup >= 0");

    // ---------------------------------------------------------------- set-up (allocates)
    psom::Model model;
    try {
        model = psom::load_model(path);
    } catch (const psom::Error& e) {
        std::fprintf(stderr, "cannot load the model: %s\n", e.what());
        return 1;
    }
    const std::size_t m = model.m;
    std::vector<std::string> given;
    if (!given_arg.empty()) {
        given = split(given_arg);
    } else {
        for (std::size_t j = 0; j < model.d; ++j) {
            const bool joint = std::find(model.parameter_components.begin(),
                                         model.parameter_components.end(),
                                         static_cast<std::ptrdiff_t>(j)) !=
                               model.parameter_components.end();
            if (!joint) given.push_back(model.has_names() ? model.names[j] : std::to_string(j));
        }
    }
    std::vector<psom::index_t> columns;
    try {
        if (model.has_names()) {
            columns = model.columns(given);
        } else {
            for (const auto& g : given) columns.push_back(std::stol(g));
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bad --given: %s\n", e.what());
        return 1;
    }
    const std::size_t k = columns.size();
    const psom::Manifold manifold = model.manifold();
    const psom::PreparedCompletion ik = manifold.prepare(columns);  // Python's defaults
    psom::Workspace ws = ik.workspace();
    const psom::RowLayout L = ik.layout();
    std::vector<double> p(k);  // the default metric of the given components (Eq. 8.3)
    for (std::size_t kk = 0; kk < k; ++kk) p[kk] = manifold.metric_weights()[columns[kk]];

    // the targets: the forward map w(s) of the model at random s in its domain
    std::vector<psom::LagrangeAxis> bases;
    for (const auto& axis : model.nodes)
        bases.push_back(psom::LagrangeAxis::from_nodes(axis.data(),
                                                       static_cast<psom::index_t>(axis.size())));
    const psom::TensorEvaluator forward = psom::TensorEvaluator::from_lattice(
        bases, model.weights.data(), static_cast<psom::index_t>(model.d), columns);
    std::vector<double> fwork(forward.work_size());
    const long total = warmup + cycles;
    std::vector<double> S(static_cast<std::size_t>(total) * m), X(static_cast<std::size_t>(total) * k);
    SplitMix64 rng{seed};
    for (long c = 0; c < total; ++c) {
        double* s = S.data() + c * m;
        for (std::size_t v = 0; v < m; ++v)
            s[v] = model.domain[2 * v] + (model.domain[2 * v + 1] - model.domain[2 * v]) * rng.uniform();
        forward.evaluate(s, X.data() + c * k, nullptr, fwork.data());
    }
    std::vector<double> R(static_cast<std::size_t>(total) * ik.width());
    std::vector<double> latency(static_cast<std::size_t>(cycles));

    // ---------------------------------------------------------------- the loop (no allocation)
    using clock = std::chrono::steady_clock;
    for (long c = 0; c < total; ++c) {
        const double* x = X.data() + c * k;
        double* row = R.data() + c * ik.width();
        const auto t0 = clock::now();
        ik.complete(x, p.data(), row, ws);
        const auto t1 = clock::now();
        if (c >= warmup)
            latency[static_cast<std::size_t>(c - warmup)] =
                std::chrono::duration<double, std::micro>(t1 - t0).count();
    }

    // ---------------------------------------------------------------- report
    std::vector<double> sorted = latency;
    std::sort(sorted.begin(), sorted.end());
    double mean = 0.0;
    for (double t : latency) mean += t / static_cast<double>(cycles);
    long counts[4] = {0, 0, 0, 0};
    double worst_joint = 0.0, worst_fit = 0.0, sum_joint = 0.0, iterations = 0.0;
    std::vector<double> fit(k);
    std::vector<double> span(k, 0.0);  // each given component's span over the nodes
    for (std::size_t kk = 0; kk < k; ++kk) span[kk] = 1.0 / std::sqrt(p[kk]);
    for (long c = warmup; c < total; ++c) {
        const double* row = R.data() + c * ik.width();
        const double* s_true = S.data() + c * m;
        const double* x = X.data() + c * k;
        counts[static_cast<int>(row[L.stats() + 5])] += 1;
        iterations += row[L.stats() + 1] / static_cast<double>(cycles);
        double joint = 0.0;  // largest joint-angle error, as a fraction of the axis' domain
        for (std::size_t v = 0; v < m; ++v)
            joint = std::max(joint, std::abs(row[L.s() + v] - s_true[v]) /
                                        (model.domain[2 * v + 1] - model.domain[2 * v]));
        // the answer through the forward map: how far its pose is from the target
        forward.evaluate(row + L.s(), fit.data(), nullptr, fwork.data());
        double misfit = 0.0;
        for (std::size_t kk = 0; kk < k; ++kk)
            misfit = std::max(misfit, std::abs(fit[kk] - x[kk]) / span[kk]);
        worst_joint = std::max(worst_joint, joint);
        worst_fit = std::max(worst_fit, misfit);
        sum_joint += joint / static_cast<double>(cycles);
    }
    std::printf("model: %s %s, m = %zu, d = %zu, %zu nodes; given %zu components\n", path.c_str(),
                model.class_name.c_str(), m, model.d, model.node_count(), k);
    std::printf("cycles: %ld (after %ld warm-up), one IK target per cycle\n", cycles, warmup);
    std::printf("latency us: p50 %.2f  p90 %.2f  p99 %.2f  max %.2f  mean %.2f\n",
                percentile(sorted, 50), percentile(sorted, 90), percentile(sorted, 99),
                sorted.back(), mean);
    std::printf("status: matched %ld  extrapolated %ld  nearest %ld  not_converged %ld; "
                "mean iterations %.2f\n",
                counts[0], counts[1], counts[2], counts[3], iterations);
    std::printf("accuracy: forward-map misfit max %.3g (of each component's span); joint error "
                "mean %.3g max %.3g (of each axis' domain)\n",
                worst_fit, sum_joint, worst_joint);

    if (!answers_path.empty()) {
        std::FILE* out = std::fopen(answers_path.c_str(), "w");
        if (!out) {
            std::fprintf(stderr, "cannot write %s: %s\n", answers_path.c_str(), std::strerror(errno));
            return 1;
        }
        std::fprintf(out, "# m %zu k %zu; per line: s_true (m), x (k), s* (m), status, iterations\n",
                     m, k);
        for (long c = warmup; c < total; ++c) {
            const double* row = R.data() + c * ik.width();
            for (std::size_t v = 0; v < m; ++v) std::fprintf(out, "%.17g ", S[c * m + v]);
            for (std::size_t kk = 0; kk < k; ++kk) std::fprintf(out, "%.17g ", X[c * k + kk]);
            for (std::size_t v = 0; v < m; ++v) std::fprintf(out, "%.17g ", row[L.s() + v]);
            std::fprintf(out, "%d %d\n", static_cast<int>(row[L.stats() + 5]),
                         static_cast<int>(row[L.stats() + 1]));
        }
        std::fclose(out);
    }
    return 0;
}
